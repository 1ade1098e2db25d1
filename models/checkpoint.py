"""Model checkpoints: one file, loadable with ``torch.load(..., weights_only=True)``.

A checkpoint is a dict of tensors and plain Python values only:

=================  ==========================================================
key                value
=================  ==========================================================
format             ``"tyre-ssi-checkpoint/1"``
project_version    version of the package that wrote it
state_dict         the network's weights
standardiser       ``{"mean": tensor, "scale": tensor}`` of the training split
feature_schema     ``{"version": ..., "names": [...]}``
classes            ``["none", "fl", "fr", "rl", "rr"]``
hyperparameters    the classifier's settings
alarm_threshold    fault score above which a fault is declared, or None
alarm_score        ``"log_odds"``: the threshold is on the classifier's
                   ``fault_score``; checkpoints without this key (before
                   2026-12-17) hold it on ``1 - p(none)`` and are converted
config             the training run's configuration
metrics            validation metrics at save time
=================  ==========================================================
"""

from __future__ import annotations

import io
import os
from typing import Any

import numpy as np
import torch

from common.io import atomic_write_bytes, existing_file
from features.vector import SCHEMA, FeatureSchema
from generator import __version__
from generator.params import ParameterError
from generator.scenario import FAULT_CLASSES
from models.classifier import Standardiser, TyreFaultClassifier, TyreNet

FORMAT = "tyre-ssi-checkpoint/1"
ALARM_SCORE = "log_odds"
"""The scale of a checkpoint's ``alarm_threshold``: :meth:`TyreFaultClassifier.fault_score`."""
REQUIRED_KEYS = ("state_dict", "standardiser", "feature_schema", "classes", "hyperparameters")
"""What :func:`load_checkpoint` needs besides the format tag."""


class CheckpointError(ParameterError):
    """A checkpoint is missing, corrupted, foreign or incompatible."""


def save_checkpoint(
    model: TyreFaultClassifier,
    path: str | os.PathLike[str],
    config: dict[str, Any] | None = None,
    metrics: dict[str, Any] | None = None,
) -> None:
    """Write a fitted classifier with its normaliser, schema and run information, atomically."""
    payload = {
        "format": FORMAT,
        "project_version": __version__,
        "state_dict": {k: v.detach().cpu() for k, v in model.net_.state_dict().items()},
        "standardiser": {
            "mean": torch.from_numpy(model.standardiser_.mean_.copy()),
            "scale": torch.from_numpy(model.standardiser_.scale_.copy()),
        },
        "feature_schema": model.schema_.to_dict(),
        "classes": list(FAULT_CLASSES),
        "hyperparameters": model.get_params(),
        "alarm_threshold": model.alarm_threshold_,
        "alarm_score": ALARM_SCORE,
        "config": config or {},
        "metrics": metrics or {},
    }
    buf = io.BytesIO()
    torch.save(payload, buf)
    atomic_write_bytes(path, buf.getvalue())


def read_checkpoint(path: str | os.PathLike[str], fmt: str = FORMAT) -> dict[str, Any]:
    """The raw checkpoint dict of format ``fmt`` (weights-only load), or a clear
    :class:`CheckpointError`."""
    path = existing_file(path, CheckpointError)
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # a corrupted file can fail in any layer (zip, pickle, struct)
        # torch's own message may advise an unsafe full unpickling: not for a foreign file.
        raise CheckpointError(
            f"{path}: not a readable checkpoint ({type(exc).__name__}: not a torch file, "
            "damaged, or holding more than tensors and plain values)"
        ) from None
    if not isinstance(payload, dict) or payload.get("format") != fmt:
        raise CheckpointError(f"{path}: not a checkpoint of this project (format {fmt} expected)")
    return payload


def load_checkpoint(
    path: str | os.PathLike[str], schema: FeatureSchema = SCHEMA, device: str = "cpu"
) -> TyreFaultClassifier:
    """Rebuild a classifier from :func:`save_checkpoint`'s file.

    Raises
    ------
    CheckpointError
        For a missing, corrupted or foreign file, or one whose feature schema is
        not ``schema`` (features made differently cannot be fed to it).
    """
    payload = read_checkpoint(path)
    missing = [key for key in REQUIRED_KEYS if key not in payload]
    if missing:
        raise CheckpointError(f"{path}: damaged checkpoint (missing {', '.join(missing)})")
    try:
        return _rebuild(payload, path, schema, device)
    except CheckpointError:
        raise
    except (KeyError, TypeError, ValueError, AttributeError, RuntimeError) as exc:
        written = payload.get("project_version")
        origin = (
            ""
            if written == __version__
            else f"; written by tyre-ssi {written}, this is {__version__}"
        )
        raise CheckpointError(
            f"{path}: damaged checkpoint ({type(exc).__name__}: {exc}".splitlines()[0]
            + origin
            + ")"
        ) from None


def _rebuild(
    payload: dict[str, Any], path: str | os.PathLike[str], schema: FeatureSchema, device: str
) -> TyreFaultClassifier:
    stored = FeatureSchema.from_dict(payload["feature_schema"])
    if stored != schema:
        raise CheckpointError(
            f"{path}: trained on feature schema {stored.version} ({len(stored.names)} features), "
            f"but this version computes {schema.version} ({len(schema.names)}); retrain the model"
        )
    if tuple(payload["classes"]) != FAULT_CLASSES:
        raise CheckpointError(
            f"{path}: classes {list(payload['classes'])} are not this version's "
            f"{list(FAULT_CLASSES)}"
        )
    for key in ("config", "metrics"):
        if not isinstance(payload.get(key, {}), dict):
            raise CheckpointError(f"{path}: damaged checkpoint ({key} is not a mapping)")
    params = dict(payload["hyperparameters"])
    params.pop("device", None)
    model = TyreFaultClassifier(device=device, **params)
    model.schema_ = stored
    model.classes_ = np.arange(len(FAULT_CLASSES))
    model.n_features_in_ = len(stored.names)
    model.standardiser_ = Standardiser()
    model.standardiser_.mean_ = payload["standardiser"]["mean"].numpy().astype(np.float64)
    model.standardiser_.scale_ = payload["standardiser"]["scale"].numpy().astype(np.float64)
    for name in ("mean_", "scale_"):
        if getattr(model.standardiser_, name).shape != (len(stored.names),):
            raise CheckpointError(
                f"{path}: damaged checkpoint (the standardiser's {name.rstrip('_')} has shape "
                f"{getattr(model.standardiser_, name).shape}, not ({len(stored.names)},))"
            )
    model.net_ = TyreNet(len(stored.names), model.width, model.depth, model.dropout)
    try:
        model.net_.load_state_dict(payload["state_dict"])
    except (RuntimeError, KeyError) as exc:
        raise CheckpointError(f"{path}: weights do not fit the network ({exc})") from None
    model.net_.to(device).eval()
    model.alarm_threshold_ = _alarm_threshold(payload)
    model.config_ = payload.get("config", {})
    model.metrics_ = payload.get("metrics", {})
    return model


def _alarm_threshold(payload: dict[str, Any]) -> float | None:
    """The stored threshold on the fault score's log-odds scale."""
    threshold = payload.get("alarm_threshold")
    if threshold is None:
        return None
    scale = payload.get("alarm_score")
    if scale == ALARM_SCORE:
        if not (isinstance(threshold, float) and not np.isnan(threshold)):
            raise ValueError(f"alarm_threshold must be None or a number, got {threshold!r}")
        return threshold
    if scale is not None:
        raise ValueError(f"alarm_score {scale!r} is not {ALARM_SCORE!r}")
    if not (isinstance(threshold, float) and 0 <= threshold <= 1):
        raise ValueError(f"alarm_threshold must be None or a number in [0, 1], got {threshold!r}")
    with np.errstate(divide="ignore"):  # an older checkpoint's 1 - p(none): to log-odds
        return float(np.log(threshold) - np.log1p(-threshold))
