"""The fixed-length feature vector of a recording, and its schema.

Per labelled mode (``bounce, pitch, roll, wheel_fl, wheel_fr, wheel_rl,
wheel_rr``, in this order) eight values:

==============  ====================================================  =====
name            meaning                                               unit
==============  ====================================================  =====
``found``       1 if SSI found the mode, else 0 (the mask)            -
``f_hz``        natural frequency abs(lambda) / 2 pi                  Hz
``zeta``        damping ratio                                         -
``shape_fl``    real mode shape at each corner, largest entry +1      -
``shape_fr``
``shape_rl``
``shape_rr``
``energy_pct``  share of the record's vibration energy                %
==============  ====================================================  =====

named ``<label>.<quantity>`` (``wheel_fl.f_hz``), then five record-level values:
``rms_fl ... rms_rr`` (RMS of each detrended channel, m/s^2) and
``energy_residual_pct`` (energy in no identified mode, %). A mode that was not
found has ``found = 0`` and NaN in its other seven values: consumers impute
(the models use the training mean) and keep the mask as an input.

:data:`SCHEMA` (version + names) is stored with every dataset and checkpoint;
a model refuses features of another schema.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from features.analysis import Analysis, analyse
from features.labels import LABELS
from features.recording import CHANNELS

PER_MODE = ("found", "f_hz", "zeta", *(f"shape_{c}" for c in CHANNELS), "energy_pct")
RECORD_LEVEL = (*(f"rms_{c}" for c in CHANNELS), "energy_residual_pct")


@dataclass(frozen=True)
class FeatureSchema:
    """Names and order of the feature vector, with a version tag."""

    version: str
    names: tuple[str, ...]

    def to_dict(self) -> dict[str, object]:
        """JSON view (stored in datasets and checkpoints)."""
        return {"version": self.version, "names": list(self.names)}

    @classmethod
    def from_dict(cls, data: dict[str, object]) -> FeatureSchema:
        """Inverse of :meth:`to_dict`."""
        return cls(version=str(data["version"]), names=tuple(data["names"]))  # type: ignore[arg-type]

    def index(self, name: str) -> int:
        """Position of feature ``name``."""
        return self.names.index(name)


SCHEMA = FeatureSchema(
    version="ssi-modes/1",
    names=tuple(f"{label}.{q}" for label in LABELS for q in PER_MODE) + RECORD_LEVEL,
)


def feature_vector(analysis: Analysis) -> np.ndarray:
    """The :data:`SCHEMA` vector of an analysed recording (float64, NaN where not found)."""
    out = np.full(len(SCHEMA.names), np.nan)
    found = analysis.by_label()
    for k, label in enumerate(LABELS):
        base = k * len(PER_MODE)
        mode = found.get(label)
        out[base] = 0.0 if mode is None else 1.0
        if mode is not None:
            out[base + 1 : base + len(PER_MODE)] = [
                mode.f_hz,
                mode.zeta,
                *mode.shape,
                mode.energy_pct,
            ]
    tail = len(LABELS) * len(PER_MODE)
    out[tail : tail + 4] = analysis.rms
    out[tail + 4] = analysis.residual_pct
    return out


def extract_features(acc: np.ndarray, fs_hz: float, method: str = "cov") -> np.ndarray:
    """Analyse a record and return its :data:`SCHEMA` feature vector.

    Parameters
    ----------
    acc : ndarray, shape (n, 4)
        Body-corner accelerations at fl, fr, rl, rr (m/s^2).
    fs_hz : float
        Sample rate (Hz).
    method : {"cov", "data"}
        SSI variant.
    """
    return feature_vector(analyse(acc, fs_hz, method=method))
