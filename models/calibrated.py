"""Diagnosis against the car's own healthy reference drives: per-tyre outputs.

A stiffer spring at one corner, a sensor mounted inboard or another tyre's pressure
law move the same features a pressure loss does; a reference of the same car takes
them out. Both estimators here take a test drive's feature vector ``X`` (N, F) and
its car's reference drives ``R`` (N, K, F) (:data:`features.vector.SCHEMA`), and
say for each tyre whether it is low and by how much it has lost pressure against
the reset:

- :class:`CalibratedTyreModel`, a torch MLP on the test drive's deviation from its
  references (in units of the fleet's within-car scatter), the references
  themselves and the test drive, with 4 low-tyre logits and 4 loss outputs;
- :class:`CalibratedBaseline`, the paper's method against the references: each
  wheel-hop frequency's drop below its reference mean, in units of the fleet's
  within-car scatter of that drop, thresholded.

Both set their alarm threshold on healthy drives so that ``false_alarm_budget`` of
them raise one, and give the 5-class view (none, fl, fr, rl, rr: the most deflated
low tyre) that the uncalibrated models give.
"""

from __future__ import annotations

import io
import os
import warnings
from collections.abc import Callable
from typing import Any

import numpy as np
import torch
from sklearn.base import BaseEstimator
from sklearn.utils.validation import check_is_fitted
from torch import nn

from common.io import atomic_write_bytes
from features.vector import SCHEMA, FeatureSchema
from generator.calibration import LOW_PCT
from generator.params import CORNERS
from models.checkpoint import CheckpointError, read_checkpoint
from models.metrics import alarm_threshold, healthy_drives

FORMAT = "tyre-ssi-calibrated/1"
"""Format tag of a calibrated model's checkpoint."""
WHEEL_F = tuple(SCHEMA.names.index(f"wheel_{c}.f_hz") for c in CORNERS)
"""Columns of the four wheel-hop frequencies."""


def reference_stats(references: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mean and standard deviation over each car's reference drives, NaN-aware.

    ``references`` (N, K, F) -> two (N, F) arrays; a feature no reference found is
    NaN in both, one found once has scatter 0.
    """
    r = np.asarray(references, dtype=np.float64)
    found = np.isfinite(r)
    count = found.sum(axis=1)
    total = np.where(found, r, 0.0).sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = total / count
        var = np.where(found, (r - mean[:, None, :]) ** 2, 0.0).sum(axis=1) / count
    return mean, np.sqrt(var)


def _nan_to_zero(a: np.ndarray) -> np.ndarray:
    return np.where(np.isfinite(a), a, 0.0)


class _Net(nn.Module):
    def __init__(self, n_in: int, width: int, depth: int, dropout: float) -> None:
        super().__init__()
        layers: list[nn.Module] = []
        for k in range(depth):
            layers += [nn.Linear(n_in if k == 0 else width, width), nn.GELU(), nn.Dropout(dropout)]
        self.body = nn.Sequential(*layers)
        self.low = nn.Linear(width, 4)
        self.loss = nn.Linear(width, 4)

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        h = self.body(x)
        return self.low(h), self.loss(h)


def augmented(
    X: np.ndarray, R: np.ndarray, loss_pct: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Training drives with more reference noise and more healthy drives, at no cost.

    Beside every test drive with its K references: the same drive against each set of
    K - 1 of them (the missing one NaN, which :func:`reference_stats` skips), so that
    the model sees the noise of other reference means; and every reference drive of
    every car as a healthy test drive (losses 0: it was driven at the reset) against
    the car's other references. Cars are told apart by their reference drives.
    """
    X, R, loss = (np.asarray(a, dtype=np.float64) for a in (X, R, loss_pct))
    k = R.shape[1]
    if k < 2:
        return X, R, loss
    gap = np.full_like(R[:, :1], np.nan)
    xs, rs, ls = [X], [R], [loss]
    for drop in range(k):
        xs.append(X)
        rs.append(np.concatenate([np.delete(R, drop, axis=1), gap], axis=1))
        ls.append(loss)
    _, first = np.unique(np.nan_to_num(R.reshape(len(R), -1), nan=-1e9), axis=0, return_index=True)
    cars = R[np.sort(first)]
    for drop in range(k):
        xs.append(cars[:, drop])
        rs.append(np.concatenate([np.delete(cars, drop, axis=1), gap[: len(cars)]], axis=1))
        ls.append(np.zeros((len(cars), loss.shape[1])))
    return np.concatenate(xs), np.concatenate(rs), np.concatenate(ls)


class CalibratedTyreModel(BaseEstimator):
    """Each tyre low or not, and its loss against the reset, from test and reference drives.

    The network sees only the test drive's deviation from its car's reference mean,
    in units of the fleet's typical within-car reference scatter (:attr:`scatter_`),
    NaN (a mode found in one but not the other) as 0: nothing of the car itself, so
    that what it learns carries over to cars it never saw. (On 1,000 training cars,
    adding the reference mean and the test drive, standardised over the fleet, found
    fewer 10-20 % losses at 1 % false alarms: ``docs/models.md``.) Outputs: 4 low-tyre
    logits (binary cross-entropy) and 4 losses (Huber, in units of 10 %), every tyre's,
    healthy ones included.

    Parameters
    ----------
    width, depth, dropout : int, int, float
        Hidden units per layer, hidden layers, dropout after each.
    lr, weight_decay : float
        AdamW settings.
    batch_size, max_epochs, patience : int
        Mini-batch size, most epochs, epochs without a better validation loss
        before stopping (the best weights are kept).
    loss_weight : float
        Weight of the loss regression against the classification (-).
    false_alarm_budget : float
        Share of healthy drives allowed to raise an alarm (-).
    seed : int
        Seed of every random draw of the fit.
    device : str
        ``"cpu"`` or ``"cuda"``.
    feature_prefixes : tuple of str, optional
        Use only the features whose names start with one of these (the modal
        parameters alone, say); None: all.
    augment : bool
        Train on :func:`augmented` drives (the validation drives stay as they are).
        On 600 training cars it found 82 % of the one-tyre losses of 10-20 % at 1 %
        false alarms instead of 50 % (``docs/calibration.md``).
    """

    def __init__(
        self,
        width: int = 256,
        depth: int = 3,
        dropout: float = 0.3,
        lr: float = 1e-3,
        weight_decay: float = 1e-3,
        batch_size: int = 128,
        max_epochs: int = 200,
        patience: int = 20,
        loss_weight: float = 1.0,
        false_alarm_budget: float = 0.01,
        seed: int = 0,
        device: str = "cpu",
        feature_prefixes: tuple[str, ...] | None = None,
        augment: bool = True,
    ) -> None:
        self.width = width
        self.depth = depth
        self.dropout = dropout
        self.lr = lr
        self.weight_decay = weight_decay
        self.batch_size = batch_size
        self.max_epochs = max_epochs
        self.patience = patience
        self.loss_weight = loss_weight
        self.false_alarm_budget = false_alarm_budget
        self.seed = seed
        self.device = device
        self.feature_prefixes = feature_prefixes
        self.augment = augment

    def _columns(self) -> list[int]:
        if self.feature_prefixes is None:
            return list(range(len(SCHEMA.names)))
        return [k for k, n in enumerate(SCHEMA.names) if n.startswith(tuple(self.feature_prefixes))]

    # -- inputs ------------------------------------------------------------------------------
    def _inputs(self, X: np.ndarray, R: np.ndarray) -> torch.Tensor:
        mean, _ = reference_stats(R)
        deviation = _nan_to_zero((np.asarray(X, dtype=np.float64) - mean) / self.scatter_)
        return torch.as_tensor(deviation[:, self._columns()].clip(-50, 50), dtype=torch.float32)

    def _fit_scatter(self, X: np.ndarray, R: np.ndarray) -> None:
        """:attr:`scatter_`: the median over the training cars of each feature's
        scatter between a car's reference drives; where none has any (a mode always
        found), the fleet's scatter of the test drives, or 1."""
        _, std = reference_stats(R)
        with warnings.catch_warnings():  # a feature no car scatters in: NaN, replaced below
            warnings.simplefilter("ignore", RuntimeWarning)
            scatter = np.nan_to_num(np.nanmedian(np.where(std > 0, std, np.nan), axis=0))
            spread = np.nan_to_num(np.nanstd(np.asarray(X, dtype=np.float64), axis=0))
        self.scatter_ = np.where(scatter > 0, scatter, np.where(spread > 0, spread, 1.0))

    # -- fit ---------------------------------------------------------------------------------
    def fit(
        self,
        X: np.ndarray,
        R: np.ndarray,
        loss_pct: np.ndarray,
        X_val: np.ndarray,
        R_val: np.ndarray,
        loss_val: np.ndarray,
        progress: Callable[[int, float, float], None] | None = None,
    ) -> CalibratedTyreModel:
        """Train on test drives ``X`` (N, F), their references ``R`` (N, K, F) and each
        tyre's loss against the reset ``loss_pct`` (N, 4, %); early-stop on the
        validation drives, whose healthy ones then set the alarm threshold."""
        gen = torch.Generator().manual_seed(self.seed)
        self._fit_scatter(X, R)
        if self.augment:
            X, R, loss_pct = augmented(X, R, loss_pct)
        self.schema_ = SCHEMA
        self.n_features_in_ = np.asarray(X).shape[1]
        xt, xv = self._inputs(X, R), self._inputs(X_val, R_val)
        lt = torch.as_tensor(np.asarray(loss_pct), dtype=torch.float32)
        lv = torch.as_tensor(np.asarray(loss_val), dtype=torch.float32)
        torch.manual_seed(self.seed)  # nn.Linear's initialisation draws from the global one
        with torch.random.fork_rng():
            torch.manual_seed(int(torch.randint(2**31, (1,), generator=gen)))
            self.net_ = _Net(xt.shape[1], self.width, self.depth, self.dropout)
        opt = torch.optim.AdamW(self.net_.parameters(), lr=self.lr, weight_decay=self.weight_decay)

        def objective(x: torch.Tensor, loss: torch.Tensor) -> torch.Tensor:
            low_logits, loss_hat = self.net_(x)
            low = (loss >= LOW_PCT).float()
            bce = nn.functional.binary_cross_entropy_with_logits(low_logits, low)
            huber = nn.functional.huber_loss(loss_hat, loss / 10.0)
            return bce + self.loss_weight * huber

        best, best_state, waited = np.inf, None, 0
        self.history_: list[tuple[float, float]] = []
        for epoch in range(self.max_epochs):
            self.net_.train()
            order = torch.randperm(len(xt), generator=gen)
            total = 0.0
            for k in range(0, len(xt), self.batch_size):
                idx = order[k : k + self.batch_size]
                with torch.random.fork_rng():
                    torch.manual_seed(int(torch.randint(2**31, (1,), generator=gen)))
                    value = objective(xt[idx], lt[idx])
                opt.zero_grad()
                value.backward()
                opt.step()
                total += value.item() * len(idx)
            self.net_.eval()
            with torch.no_grad():
                val = float(objective(xv, lv))
            self.history_.append((total / len(xt), val))
            if progress:
                progress(epoch, total / len(xt), val)
            if val < best - 1e-6:
                best, waited = val, 0
                best_state = {k: v.clone() for k, v in self.net_.state_dict().items()}
            else:
                waited += 1
                if waited >= self.patience:
                    break
        self.net_.load_state_dict(best_state)
        self.net_.eval()
        healthy = healthy_drives(loss_val)
        self.calibrate(np.asarray(X_val)[healthy], np.asarray(R_val)[healthy])
        return self

    def calibrate(self, X: np.ndarray, R: np.ndarray) -> CalibratedTyreModel:
        """Set :attr:`threshold_` on healthy drives: ``false_alarm_budget`` of them alarm."""
        if len(X) == 0:
            warnings.warn("no healthy drive to set the alarm threshold: 0 used", stacklevel=2)
            self.threshold_ = 0.0
            return self
        self.threshold_ = alarm_threshold(self.fault_score(X, R), self.false_alarm_budget)
        return self

    # -- predict -----------------------------------------------------------------------------
    def _outputs(self, X: np.ndarray, R: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        check_is_fitted(self, "net_")
        with torch.no_grad():
            logits, loss = self.net_(self._inputs(X, R))
        return logits.double().numpy(), 10.0 * loss.double().numpy()

    def fault_score(self, X: np.ndarray, R: np.ndarray) -> np.ndarray:
        """The largest low-tyre logit of each drive (N,): an alarm above :attr:`threshold_`."""
        return self._outputs(X, R)[0].max(axis=1)

    def predict_low_proba(self, X: np.ndarray, R: np.ndarray) -> np.ndarray:
        """Probability that each tyre is low (N, 4), fl ... rr."""
        return 1.0 / (1.0 + np.exp(-self._outputs(X, R)[0]))

    def predict_low(self, X: np.ndarray, R: np.ndarray) -> np.ndarray:
        """Each tyre judged low (N, 4) bool: its logit above the alarm threshold, or,
        once a tyre of the drive is, its estimated loss at least ``LOW_PCT``.

        The threshold is set for the drive's false alarms, so it holds the first tyre
        to a high standard; the others of a drive that alarms are named as their
        estimated loss says, so that ``low_tyres`` and ``deflations_pct`` agree
        (``docs/calibration.md``: more exact sets of 2-4 low tyres, a few one-tyre
        losses named with a second tyre).
        """
        logits, loss = self._outputs(X, R)
        first = logits > self.threshold_
        return first | (first.any(axis=1, keepdims=True) & (loss >= LOW_PCT))

    def predict_loss(self, X: np.ndarray, R: np.ndarray) -> np.ndarray:
        """Each tyre's estimated loss against the reset (N, 4, %; negative when above)."""
        return self._outputs(X, R)[1]

    def predict(self, X: np.ndarray, R: np.ndarray) -> np.ndarray:
        """5-class view (0 none, 1-4 fl ... rr): the most deflated low tyre."""
        return five_class(self.predict_low(X, R), self.predict_loss(X, R))


def five_class(low: np.ndarray, loss: np.ndarray) -> np.ndarray:
    """The most deflated of the low tyres (1-4), 0 where none is low."""
    masked = np.where(low, loss, -np.inf)
    return np.where(low.any(axis=1), np.argmax(masked, axis=1) + 1, 0)


class CalibratedBaseline(BaseEstimator):
    """The paper's method against the car's own references: wheel-hop frequency drops.

    Per corner, the test drive's wheel-hop frequency against its reference mean,
    ``drop_c = 1 - f_c / mean(f_ref,c)``, in units of the fleet's within-car scatter
    of that ratio between reference drives (:attr:`scatter_`). A tyre is low when
    its z-score passes :attr:`threshold_`, set on healthy drives for
    ``false_alarm_budget`` alarms; its loss is ``slope_ * drop_c`` (least squares
    on low training tyres). A mode not found gives no evidence (z = 0).

    Parameters
    ----------
    false_alarm_budget : float
        Share of healthy drives allowed to raise an alarm (-).
    """

    def __init__(self, false_alarm_budget: float = 0.01) -> None:
        self.false_alarm_budget = false_alarm_budget

    @staticmethod
    def _drops(X: np.ndarray, R: np.ndarray) -> np.ndarray:
        mean, _ = reference_stats(np.asarray(R)[:, :, WHEEL_F])
        with np.errstate(invalid="ignore", divide="ignore"):
            return 1.0 - np.asarray(X, dtype=np.float64)[:, WHEEL_F] / mean

    def fit(self, X: np.ndarray, R: np.ndarray, loss_pct: np.ndarray) -> CalibratedBaseline:
        """Fit the scatter, the loss line and the threshold on training drives."""
        r = np.asarray(R, dtype=np.float64)[:, :, WHEEL_F]
        mean, _ = reference_stats(r)
        with np.errstate(invalid="ignore", divide="ignore"):
            ratio = (1.0 - r / mean[:, None, :]).ravel()
        ratio = ratio[np.isfinite(ratio) & (ratio != 0)]
        # Robust (a mislabelled mode is an outlier), and corrected for the references'
        # own mean, which takes 1/K of the scatter out of their deviations from it.
        mad = 1.4826 * float(np.median(np.abs(ratio - np.median(ratio))))
        self.scatter_ = float(mad * np.sqrt(r.shape[1] / max(r.shape[1] - 1, 1)))
        drops = self._drops(X, R)
        loss = np.asarray(loss_pct, dtype=np.float64)
        low = (loss >= LOW_PCT) & np.isfinite(drops)
        self.slope_ = float(np.sum(drops[low] * loss[low]) / np.sum(drops[low] ** 2))
        healthy = healthy_drives(loss)
        scores = self.fault_score(X[healthy], R[healthy])
        self.threshold_ = alarm_threshold(scores, self.false_alarm_budget)
        return self

    def _z(self, X: np.ndarray, R: np.ndarray) -> np.ndarray:
        check_is_fitted(self, "scatter_")
        return _nan_to_zero(self._drops(X, R) / self.scatter_)

    def fault_score(self, X: np.ndarray, R: np.ndarray) -> np.ndarray:
        """The largest per-corner z-score of each drive (N,)."""
        return self._z(X, R).max(axis=1)

    def predict_low(self, X: np.ndarray, R: np.ndarray) -> np.ndarray:
        """Each tyre judged low (N, 4) bool."""
        return self._z(X, R) > self.threshold_

    def predict_loss(self, X: np.ndarray, R: np.ndarray) -> np.ndarray:
        """Each tyre's estimated loss against the reset (N, 4, %)."""
        return self.slope_ * _nan_to_zero(self._drops(X, R))

    def predict(self, X: np.ndarray, R: np.ndarray) -> np.ndarray:
        """5-class view (0 none, 1-4 fl ... rr)."""
        return five_class(self.predict_low(X, R), self.predict_loss(X, R))


_ARRAYS = ("scatter_",)
_BASELINE = ("scatter_", "slope_", "threshold_", "false_alarm_budget")


def save_calibrated(
    model: CalibratedTyreModel,
    path: str | os.PathLike[str],
    config: dict[str, Any] | None = None,
    baseline: CalibratedBaseline | None = None,
) -> None:
    """Write a fitted :class:`CalibratedTyreModel`, and the :class:`CalibratedBaseline`
    fitted beside it, atomically (weights-only loadable)."""
    fitted = None if baseline is None else {k: float(getattr(baseline, k)) for k in _BASELINE}
    payload = {
        "format": FORMAT,
        "state_dict": {k: v.detach().cpu() for k, v in model.net_.state_dict().items()},
        "arrays": {k: torch.from_numpy(getattr(model, k).copy()) for k in _ARRAYS},
        "feature_schema": model.schema_.to_dict(),
        "hyperparameters": model.get_params(),
        "threshold": model.threshold_,
        "baseline": fitted,
        "config": config or {},
    }
    buf = io.BytesIO()
    torch.save(payload, buf)
    atomic_write_bytes(path, buf.getvalue())


def load_calibrated(
    path: str | os.PathLike[str], schema: FeatureSchema = SCHEMA
) -> CalibratedTyreModel:
    """Read :func:`save_calibrated`'s file; :class:`CheckpointError` for anything else."""
    payload = read_checkpoint(path, FORMAT)
    try:
        stored = FeatureSchema.from_dict(payload["feature_schema"])
        if stored != schema:
            raise CheckpointError(
                f"{path}: trained on feature schema {stored.version}, this version computes "
                f"{schema.version}; retrain the model"
            )
        params = dict(payload["hyperparameters"])
        params.pop("device", None)
        model = CalibratedTyreModel(**params)
        for k in _ARRAYS:
            setattr(model, k, payload["arrays"][k].numpy().astype(np.float64))
        model.schema_ = stored
        model.n_features_in_ = len(stored.names)
        if model.feature_prefixes is not None:
            model.feature_prefixes = tuple(model.feature_prefixes)
        model.net_ = _Net(len(model._columns()), model.width, model.depth, model.dropout)
        model.net_.load_state_dict(payload["state_dict"])
        model.net_.eval()
        model.threshold_ = float(payload["threshold"])
        model.config_ = payload.get("config", {})
        model.baseline_ = None
        if payload.get("baseline"):
            model.baseline_ = CalibratedBaseline()
            for k in _BASELINE:
                setattr(model.baseline_, k, float(payload["baseline"][k]))
    except CheckpointError:
        raise
    except (KeyError, TypeError, ValueError, RuntimeError) as exc:
        message = f"{path}: damaged calibrated checkpoint ({exc})".splitlines()[0]
        raise CheckpointError(message) from None
    return model
