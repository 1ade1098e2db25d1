"""The torch classifier/regressor on SSI feature vectors.

Architecture and choices
------------------------
- Inputs: the values of :data:`features.vector.SCHEMA`, standardised with the
  training split's mean and standard deviation (stored with the model). Values
  of modes that were not found (NaN) become 0 after standardisation, i.e. the
  training mean; their ``found`` masks stay inputs.
- Body: an MLP, ``depth`` hidden layers of ``width`` units (default 3 x 128) with
  GELU and dropout 0.3: the inputs are few, tabular and noisy, so the net is small
  and regularised. The settings were chosen on the validation split alone
  (``docs/models.md`` has the search).
- Heads: 5 class logits (none, fl, fr, rl, rr) and 4 deflation outputs, one per
  wheel (%). The deflation reported is that of the predicted wheel (0 for
  "none"); only the true wheel's output is trained, on faulty drives.
- Loss: cross-entropy, with class weights inverse to the class frequencies when
  ``class_balance`` (the healthy class is rarer than all faults together), plus
  ``deflation_weight`` x Huber loss of the deflation in units of 10 %.
- Decision: a fault is declared when the fault score, the log-odds ``log((1 - p(none))
  / p(none))`` computed from the logits (:meth:`fault_score`; ``1 - p(none)`` itself
  rounds to 1 in single precision once ``p(none)`` falls below 6e-8), exceeds a
  threshold set on healthy drives the network was not trained on so that
  ``false_alarm_budget`` (1 %) of them raise an alarm: :meth:`fit` sets it on the
  validation split's, :meth:`calibrate` on any others. The budget is half the 2 %
  target because the rate a quantile gives on other drives scatters
  (``docs/models.md``). ``false_alarm_budget=None`` restores the most-probable-class
  rule (more detections, about 5 % false alarms).
- Training: AdamW, mini-batches, early stopping on the validation loss with
  ``patience`` epochs and the best weights restored. All randomness (weight
  initialisation, shuffling, dropout, the internal validation split) comes from
  ``seed`` through a private torch generator: the same seed gives the same model,
  bit for bit at the same number of torch threads (``torch.get_num_threads()``,
  which ``train.py`` records; with another, torch's reductions round differently,
  by about 1e-7 in the probabilities).
"""

from __future__ import annotations

import warnings
from collections.abc import Callable

import numpy as np
import torch
from sklearn.base import BaseEstimator
from sklearn.utils.validation import check_is_fitted
from torch import nn

from features.vector import SCHEMA, FeatureSchema
from generator.scenario import FAULT_CLASSES
from models.metrics import alarm_threshold


class Standardiser:
    """Feature standardisation with NaN imputation (scikit-learn style).

    ``fit`` learns ``mean_`` and ``scale_`` ignoring NaN; ``transform`` returns
    ``(x - mean_) / scale_`` with NaN replaced by 0.
    """

    def fit(self, x: np.ndarray) -> Standardiser:
        x = np.asarray(x, dtype=np.float64)
        finite = np.where(np.isfinite(x), x, np.nan)
        with warnings.catch_warnings():  # all-NaN columns (a mode never found) are expected
            warnings.simplefilter("ignore", RuntimeWarning)
            mean = np.nanmean(finite, axis=0)
            scale = np.nanstd(finite, axis=0)
        self.mean_ = np.nan_to_num(mean, nan=0.0)
        self.scale_ = np.where(np.isfinite(scale) & (scale > 1e-9), scale, 1.0)
        return self

    def transform(self, x: np.ndarray) -> np.ndarray:
        z = (np.asarray(x, dtype=np.float64) - self.mean_) / self.scale_
        return np.nan_to_num(z, nan=0.0, posinf=0.0, neginf=0.0).astype(np.float32)


class TyreNet(nn.Module):
    """MLP with a class head and a per-wheel deflation head."""

    def __init__(self, n_features: int, width: int = 128, depth: int = 2, dropout: float = 0.1):
        super().__init__()
        layers: list[nn.Module] = []
        size = n_features
        for _ in range(depth):
            layers += [nn.Linear(size, width), nn.GELU(), nn.Dropout(dropout)]
            size = width
        self.body = nn.Sequential(*layers)
        self.classes = nn.Linear(size, len(FAULT_CLASSES))
        self.deflation = nn.Linear(size, len(FAULT_CLASSES) - 1)

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        h = self.body(x)
        return self.classes(h), self.deflation(h)


def split_targets(y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``y`` as (N, 2) ``[label, deflation_pct]`` -> integer labels and float deflations."""
    y = np.asarray(y, dtype=np.float64)
    if y.ndim != 2 or y.shape[1] != 2:
        raise ValueError(f"y must have shape (n, 2): [label, deflation_pct], got {y.shape}")
    return y[:, 0].astype(np.int64), y[:, 1]


def declared_deflation(label: np.ndarray, wheel_deflations: np.ndarray) -> np.ndarray:
    """The deflation (%) of each row's declared wheel (``label`` 1-4), 0 for "none" (0)."""
    out = np.zeros(len(label))
    faulty = label > 0
    out[faulty] = wheel_deflations[faulty, label[faulty] - 1]
    return out


def _fault_log_odds(logits: torch.Tensor) -> np.ndarray:
    """``log(sum_k>0 exp(l_k)) - l_0`` of class logits (N, 5), in double precision."""
    logits = logits.double()
    return (torch.logsumexp(logits[:, 1:], dim=1) - logits[:, 0]).numpy()


class TyreFaultClassifier(BaseEstimator):
    """Faulty wheel and deflation from SSI features (a scikit-learn estimator).

    ``get_params``, ``set_params`` and ``sklearn.base.clone`` work as for any
    scikit-learn estimator; the choices behind the defaults are in the module
    docstring.

    Parameters
    ----------
    width, depth : int
        Hidden units per layer and number of hidden layers.
    dropout : float
        Dropout probability after every hidden layer (-).
    lr, weight_decay : float
        AdamW learning rate and decoupled weight decay.
    batch_size, max_epochs, patience : int
        Mini-batch size; most epochs; epochs without a better validation loss
        before stopping.
    deflation_weight : float
        Weight of the deflation (Huber) loss against the cross-entropy (-).
    class_balance : bool
        Weight classes inversely to their training frequencies.
    val_fraction : float
        Share of the training rows held out for early stopping when ``fit`` gets
        no validation split (-).
    false_alarm_budget : float or None
        Share of the validation split's healthy drives allowed to raise an alarm,
        which sets :attr:`alarm_threshold_` (-); None for the most-probable-class
        rule.
    seed : int
        Seed of every random draw of the training.
    device : str
        ``cpu`` or ``cuda``.

    Attributes
    ----------
    classes_ : ndarray of int
        The labels :meth:`predict` returns, 0 none, 1 fl, 2 fr, 3 rl, 4 rr (the
        column order of :meth:`predict_proba`); their names are
        :data:`generator.scenario.FAULT_CLASSES`.
    standardiser_ : Standardiser
        Training statistics.
    net_ : TyreNet
        The trained network.
    history_ : list of dict
        Per-epoch training and validation losses.
    best_epoch_ : int
        Epoch whose weights were kept.
    alarm_threshold_ : float or None
        Threshold on :meth:`fault_score` (log-odds, -) that lets
        ``false_alarm_budget`` of the validation split's healthy drives raise an
        alarm; None for the plain most-probable-class rule, or when the validation
        split has no healthy drive (with a warning).
    schema_ : FeatureSchema
        Feature schema of the training data.
    n_features_in_ : int
        Number of features (-), that of :attr:`schema_`.
    """

    def __init__(
        self,
        width: int = 128,
        depth: int = 3,
        dropout: float = 0.3,
        lr: float = 5e-4,
        weight_decay: float = 1e-3,
        batch_size: int = 256,
        max_epochs: int = 300,
        patience: int = 50,
        deflation_weight: float = 1.0,
        class_balance: bool = True,
        val_fraction: float = 0.15,
        false_alarm_budget: float | None = 0.01,
        seed: int = 0,
        device: str = "cpu",
    ) -> None:
        self.width = width
        self.depth = depth
        self.dropout = dropout
        self.lr = lr
        self.weight_decay = weight_decay
        self.batch_size = batch_size
        self.max_epochs = max_epochs
        self.patience = patience
        self.deflation_weight = deflation_weight
        self.class_balance = class_balance
        self.val_fraction = val_fraction
        self.false_alarm_budget = false_alarm_budget
        self.seed = seed
        self.device = device

    def _loss(
        self,
        logits: torch.Tensor,
        defl: torch.Tensor,
        label: torch.Tensor,
        target: torch.Tensor,
        weight: torch.Tensor | None,
    ) -> torch.Tensor:
        loss = nn.functional.cross_entropy(logits, label, weight=weight)
        faulty = label > 0
        if faulty.any():
            pred = defl[faulty].gather(1, (label[faulty] - 1)[:, None])[:, 0]
            loss = loss + self.deflation_weight * nn.functional.huber_loss(
                pred / 10.0, target[faulty] / 10.0
            )
        return loss

    def fit(
        self,
        X: np.ndarray,
        y: np.ndarray,
        X_val: np.ndarray | None = None,
        y_val: np.ndarray | None = None,
        schema: FeatureSchema = SCHEMA,
        progress: Callable[[int, float, float], None] | None = None,
    ) -> TyreFaultClassifier:
        """Train on features ``X`` (N, F) and targets ``y`` (N, 2) = [label, deflation_pct].

        Without ``X_val``, ``val_fraction`` of the training rows (seeded) serve for
        early stopping. ``progress(epoch, train_loss, val_loss)`` is called per epoch.
        """
        budget = self.false_alarm_budget
        if budget is not None and not 0.0 <= budget < 1.0:
            raise ValueError(
                f"false_alarm_budget must lie in [0, 1) (a share of healthy drives) or be "
                f"None, got {budget}"
            )
        X = np.asarray(X, dtype=np.float64)
        label, deflation = split_targets(y)
        if X.shape[1] != len(schema.names):
            raise ValueError(f"X has {X.shape[1]} features, the schema {len(schema.names)}")
        rng = np.random.default_rng(self.seed)
        if X_val is None:
            order = rng.permutation(len(X))
            n_val = max(1, round(self.val_fraction * len(X)))
            val_idx, train_idx = order[:n_val], order[n_val:]
            X_val, y_val = X[val_idx], np.column_stack([label[val_idx], deflation[val_idx]])
            X, label, deflation = X[train_idx], label[train_idx], deflation[train_idx]
        val_label, val_deflation = split_targets(y_val)
        self.schema_ = schema
        self.n_features_in_ = len(schema.names)
        self.classes_ = np.arange(len(FAULT_CLASSES))
        self.standardiser_ = Standardiser().fit(X)
        tensors = [
            torch.from_numpy(self.standardiser_.transform(X)),
            torch.from_numpy(label),
            torch.from_numpy(deflation.astype(np.float32)),
        ]
        val = [
            torch.from_numpy(self.standardiser_.transform(X_val)).to(self.device),
            torch.from_numpy(val_label).to(self.device),
            torch.from_numpy(val_deflation.astype(np.float32)).to(self.device),
        ]
        weight = None
        if self.class_balance:
            counts = np.bincount(label, minlength=len(FAULT_CLASSES)).astype(np.float64)
            w = np.where(counts > 0, counts.sum() / np.maximum(counts, 1) / len(counts), 0.0)
            weight = torch.tensor(w, dtype=torch.float32, device=self.device)
        # The whole training draws from torch's generator seeded with ``seed``, inside
        # fork_rng so that the caller's global random state is left untouched.
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(self.seed)
            self._train(tensors, val, weight, progress)
        self.net_.eval()
        self.alarm_threshold_ = None
        healthy = val_label == 0
        if self.false_alarm_budget is not None and not healthy.any():
            warnings.warn(
                "the validation split has no healthy drive, so no alarm threshold can be "
                "set: the classifier falls back to the most probable class",
                stacklevel=2,
            )
        else:
            self.calibrate(X_val[healthy])
        return self

    def calibrate(self, X_healthy: np.ndarray) -> TyreFaultClassifier:
        """Set :attr:`alarm_threshold_` so that ``false_alarm_budget`` of these healthy
        drives raise an alarm (:func:`fit` does it on the validation split's).

        The more healthy drives, the steadier the threshold: a 1 % quantile of 200
        drives rests on the two highest scores. Does nothing when
        ``false_alarm_budget`` is None.

        Raises
        ------
        ValueError
            If ``X_healthy`` holds no drive.
        """
        if self.false_alarm_budget is None:
            return self
        X_healthy = np.asarray(X_healthy, dtype=np.float64)
        if len(X_healthy) == 0:
            raise ValueError("calibrate needs at least one healthy drive")
        self.alarm_threshold_ = alarm_threshold(
            self.fault_score(X_healthy), self.false_alarm_budget
        )
        return self

    def _train(
        self,
        tensors: list[torch.Tensor],
        val: list[torch.Tensor],
        weight: torch.Tensor | None,
        progress: Callable[[int, float, float], None] | None,
    ) -> None:
        self.net_ = TyreNet(tensors[0].shape[1], self.width, self.depth, self.dropout)
        self.net_.to(self.device)
        optimiser = torch.optim.AdamW(
            self.net_.parameters(), lr=self.lr, weight_decay=self.weight_decay
        )
        best, best_state, waited = np.inf, None, 0
        self.history_: list[dict[str, float]] = []
        self.best_epoch_ = 0
        for epoch in range(self.max_epochs):
            self.net_.train()
            perm = torch.randperm(len(tensors[0]))
            total = 0.0
            for start in range(0, len(perm), self.batch_size):
                idx = perm[start : start + self.batch_size]
                xb, lb, db = (t[idx].to(self.device) for t in tensors)
                logits, defl = self.net_(xb)
                loss = self._loss(logits, defl, lb, db, weight)
                optimiser.zero_grad()
                loss.backward()
                optimiser.step()
                total += float(loss.detach()) * len(idx)
            self.net_.eval()
            with torch.no_grad():
                val_loss = float(self._loss(*self.net_(val[0]), val[1], val[2], weight))
            train_loss = total / len(perm)
            self.history_.append({"epoch": epoch, "train_loss": train_loss, "val_loss": val_loss})
            if progress:
                progress(epoch, train_loss, val_loss)
            if val_loss < best - 1e-6:
                best, waited, self.best_epoch_ = val_loss, 0, epoch
                best_state = {k: v.detach().clone() for k, v in self.net_.state_dict().items()}
            else:
                waited += 1
                if waited >= self.patience:
                    break
        if best_state is not None:
            self.net_.load_state_dict(best_state)

    def _forward(self, X: np.ndarray) -> tuple[torch.Tensor, np.ndarray]:
        check_is_fitted(self, ("net_", "standardiser_"))
        X = np.asarray(X, dtype=np.float64)
        if X.ndim != 2 or X.shape[1] != self.n_features_in_:
            raise ValueError(
                f"X has shape {X.shape}, but the model takes {self.n_features_in_} features "
                f"per row (feature schema {self.schema_.version})"
            )
        x = torch.from_numpy(self.standardiser_.transform(X)).to(self.device)
        with torch.no_grad():
            logits, defl = self.net_(x)
        return logits.cpu(), defl.cpu().numpy()

    def predict_proba(self, X: np.ndarray) -> np.ndarray:
        """Class probabilities (N, 5), columns in :attr:`classes_` order."""
        return torch.softmax(self._forward(X)[0], dim=1).numpy()

    def fault_score(self, X: np.ndarray) -> np.ndarray:
        """Log-odds of a fault, ``log((1 - p(none)) / p(none))`` (N,), from the logits.

        Ranks drives as ``1 - p(none)`` does, without its rounding to 1 for
        confident faults; the alarm threshold is on this score.
        """
        return _fault_log_odds(self._forward(X)[0])

    def _decide(self, logits: torch.Tensor) -> np.ndarray:
        if self.alarm_threshold_ is None:
            return np.argmax(logits.numpy(), axis=1)
        alarm = _fault_log_odds(logits) > self.alarm_threshold_
        return np.where(alarm, 1 + np.argmax(logits[:, 1:].numpy(), axis=1), 0)

    def predict(self, X: np.ndarray) -> np.ndarray:
        """Diagnosis per row (0 none, 1 fl, 2 fr, 3 rl, 4 rr).

        With :attr:`alarm_threshold_` set, a fault is declared when
        :meth:`fault_score` exceeds it, and the wheel is the most probable faulty
        one; otherwise the most probable class.
        """
        return self._decide(self._forward(X)[0])

    def predict_wheel_deflations(self, X: np.ndarray) -> np.ndarray:
        """Every wheel's deflation head (N, 4), fl ... rr (%): its deflation if it were faulty."""
        return np.clip(self._forward(X)[1], 0.0, 100.0)

    def predict_deflation(self, X: np.ndarray) -> np.ndarray:
        """Deflation of the predicted wheel (%), 0 where the prediction is "none"."""
        logits, defl = self._forward(X)
        return declared_deflation(self._decide(logits), np.clip(defl, 0.0, 100.0))
