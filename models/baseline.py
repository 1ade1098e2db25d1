"""The thresholded-SSI baseline: the paper's way, with no learning beyond thresholds.

1. Reference: on healthy training drives, the median and the robust scatter
   (1.4826 x median absolute deviation) of the four wheel-hop frequencies.
2. Deviation: per corner, the wheel-hop frequency drop below its reference in
   units of its healthy scatter, ``z_c = (ref_c - f_c) / scatter_c`` (a mode not
   found gives no evidence, ``z_c = 0``). The body modes do not vote: they move
   ~0.1 % per 10 % deflation, far inside their scatter
   (docs/paper-reproduction.md), and cannot say which tyre.
3. Decision: a fault when ``max_c z_c`` exceeds the threshold chosen on the
   training split (the value of a grid that maximises the training macro-F1); the
   wheel is the corner with the largest ``z_c``.
4. Deflation: a straight line from the relative frequency drop of the declared
   corner to the deflation, least squares on the faulty training drives.
"""

from __future__ import annotations

import json
import os
import warnings
from pathlib import Path

import numpy as np
from sklearn.base import BaseEstimator
from sklearn.metrics import f1_score
from sklearn.utils.validation import check_is_fitted

from common.io import atomic_write_bytes
from features.vector import SCHEMA, FeatureSchema
from generator.params import CORNERS
from generator.scenario import FAULT_CLASSES
from models.classifier import declared_deflation, split_targets

WHEEL_F = tuple(f"wheel_{c}.f_hz" for c in CORNERS)
_THRESHOLDS = np.round(np.arange(-2.0, 8.01, 0.1), 2)
"""Candidate thresholds on ``max_c z_c`` (-). Until 2026-12-17 the grid began at 0.5,
where the default training split's macro-F1 still rose (0.5 was chosen)."""
MIN_HEALTHY_TRAIN = 5
"""Fewest healthy training drives the references (median and MAD) are taken from."""


class ThresholdBaseline(BaseEstimator):
    """Thresholded SSI parameters (a scikit-learn estimator without parameters).

    Attributes
    ----------
    classes_ : ndarray of int
        The labels :meth:`predict` returns, 0-4 (names: :data:`FAULT_CLASSES`).
    reference_ : dict of str to float
        Healthy median of each wheel-hop frequency (Hz).
    scatter_ : dict of str to float
        Healthy robust standard deviation of each wheel-hop frequency (Hz).
    threshold_ : float
        Decision threshold on the largest per-corner z-score (-).
    calibration_ : (float, float)
        Slope and intercept of deflation (%) versus relative frequency drop (-).
    schema_ : FeatureSchema
    """

    def _columns(self, X: np.ndarray, names: tuple[str, ...]) -> np.ndarray:
        check_is_fitted(self, ("schema_", "reference_"))
        X = np.asarray(X, dtype=np.float64)
        if X.ndim != 2 or X.shape[1] != len(self.schema_.names):
            raise ValueError(
                f"X has shape {X.shape}, but the baseline takes {len(self.schema_.names)} "
                f"features per row (feature schema {self.schema_.version})"
            )
        return X[:, [self.schema_.index(n) for n in names]]

    def deviations(self, X: np.ndarray) -> np.ndarray:
        """Per-corner z-scores of the wheel-hop frequency drop (N, 4)."""
        f = self._columns(X, WHEEL_F)
        ref = np.array([self.reference_[n] for n in WHEEL_F])
        scatter = np.array([self.scatter_[n] for n in WHEEL_F])
        with np.errstate(invalid="ignore"):
            return np.nan_to_num((ref - f) / scatter, nan=0.0)

    def _decide(self, z: np.ndarray, threshold: float) -> np.ndarray:
        return np.where(z.max(axis=1) > threshold, np.argmax(z, axis=1) + 1, 0)

    def fit(
        self, X: np.ndarray, y: np.ndarray, schema: FeatureSchema = SCHEMA
    ) -> ThresholdBaseline:
        """Learn references on the healthy rows, the threshold and the calibration line."""
        label, deflation = split_targets(y)
        self.schema_ = schema
        self.classes_ = np.arange(len(FAULT_CLASSES))
        healthy = np.asarray(X, dtype=np.float64)[label == 0]
        if len(healthy) < MIN_HEALTHY_TRAIN:
            raise ValueError(
                f"the baseline needs at least {MIN_HEALTHY_TRAIN} healthy training drives"
            )
        self.reference_, self.scatter_ = {}, {}
        for name in WHEEL_F:
            col = healthy[:, schema.index(name)]
            col = col[np.isfinite(col)]
            if col.size == 0:  # never found on healthy drives: no reference, no evidence
                self.reference_[name], self.scatter_[name] = float("nan"), float("nan")
                continue
            med = float(np.median(col))
            mad = float(np.median(np.abs(col - med))) * 1.4826
            self.reference_[name], self.scatter_[name] = med, max(mad, 1e-6 * max(abs(med), 1.0))
        z = self.deviations(X)
        scores = [f1_score(label, self._decide(z, t), average="macro") for t in _THRESHOLDS]
        best = int(np.argmax(scores))
        if best in (0, len(_THRESHOLDS) - 1):
            warnings.warn(
                f"the baseline's best threshold lies on the edge of its grid "
                f"({_THRESHOLDS[best]:g}): the training macro-F1 may rise beyond it",
                stacklevel=2,
            )
        self.threshold_ = float(_THRESHOLDS[best])
        faulty = label > 0
        drop = self._relative_drop(X)[faulty, label[faulty] - 1]
        ok = np.isfinite(drop)
        if ok.sum() >= 2:
            slope, intercept = np.polyfit(drop[ok], deflation[faulty][ok], 1)
        else:
            slope, intercept = 0.0, float(np.mean(deflation[faulty])) if faulty.any() else 0.0
        self.calibration_ = (float(slope), float(intercept))
        return self

    def _relative_drop(self, X: np.ndarray) -> np.ndarray:
        f = self._columns(X, WHEEL_F)
        ref = np.array([self.reference_[n] for n in WHEEL_F])
        with np.errstate(invalid="ignore", divide="ignore"):
            return (ref - f) / ref

    def predict(self, X: np.ndarray) -> np.ndarray:
        """0 none, 1 fl, 2 fr, 3 rl, 4 rr."""
        return self._decide(self.deviations(X), self.threshold_)

    def predict_proba(self, X: np.ndarray) -> np.ndarray:
        """A calibrated-looking score, not a probability model: a logistic of the
        margin over the threshold for the declared corner, the rest to "none"."""
        z = self.deviations(X)
        p_fault = 1.0 / (1.0 + np.exp(-(z.max(axis=1) - self.threshold_)))
        out = np.zeros((len(z), len(FAULT_CLASSES)))
        out[:, 0] = 1.0 - p_fault
        out[np.arange(len(z)), np.argmax(z, axis=1) + 1] = p_fault
        return out

    def fault_score(self, X: np.ndarray) -> np.ndarray:
        """Log-odds of :meth:`predict_proba`'s fault, ``max_c z_c - threshold_`` (N,)."""
        return self.deviations(X).max(axis=1) - self.threshold_

    def predict_wheel_deflations(self, X: np.ndarray) -> np.ndarray:
        """Each corner's deflation from the calibration line (N, 4), fl ... rr (%)."""
        drop = np.nan_to_num(self._relative_drop(X), nan=0.0)
        slope, intercept = self.calibration_
        return np.clip(slope * drop + intercept, 0.0, 100.0)

    def predict_deflation(self, X: np.ndarray) -> np.ndarray:
        """Deflation of the declared wheel from the calibration line (%), 0 for none."""
        return declared_deflation(self.predict(X), self.predict_wheel_deflations(X))

    def to_dict(self) -> dict[str, object]:
        """JSON view of the fitted state."""
        return {
            "format": "tyre-ssi-baseline/1",
            "feature_schema": self.schema_.to_dict(),
            "reference": self.reference_,
            "scatter": self.scatter_,
            "threshold": self.threshold_,
            "calibration": list(self.calibration_),
        }

    def save(self, path: str | os.PathLike[str]) -> None:
        """Write the fitted baseline as JSON, atomically."""
        atomic_write_bytes(path, json.dumps(self.to_dict(), indent=2).encode())

    @classmethod
    def load(
        cls, path: str | os.PathLike[str], schema: FeatureSchema = SCHEMA
    ) -> ThresholdBaseline:
        """Read a baseline written by :meth:`save`.

        Raises
        ------
        CheckpointError
            For a missing, damaged or foreign file, or one fitted on features of
            another schema than ``schema``.
        """
        from models.checkpoint import CheckpointError

        path = Path(path)
        try:
            data = json.loads(path.read_text())
            if data.get("format") != "tyre-ssi-baseline/1":
                raise KeyError("format")
            self = cls()
            self.schema_ = FeatureSchema.from_dict(data["feature_schema"])
            self.classes_ = np.arange(len(FAULT_CLASSES))
            self.reference_ = dict(data["reference"])
            self.scatter_ = dict(data["scatter"])
            self.threshold_ = float(data["threshold"])
            self.calibration_ = tuple(data["calibration"])
            for name in WHEEL_F:  # every wheel's reference and scatter, as numbers
                self.reference_[name] = float(self.reference_[name])
                self.scatter_[name] = float(self.scatter_[name])
        except FileNotFoundError:
            raise CheckpointError(f"{path}: no such file") from None
        except (OSError, ValueError, KeyError, TypeError, AttributeError) as exc:
            raise CheckpointError(f"{path}: not a baseline file of this project ({exc})") from None
        if self.schema_ != schema:
            raise CheckpointError(
                f"{path}: fitted on feature schema {self.schema_.version} "
                f"({len(self.schema_.names)} features), but this version computes "
                f"{schema.version} ({len(schema.names)}); rerun train.py"
            )
        return self
