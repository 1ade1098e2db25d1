"""A car's profile: what the calibrated model needs from its healthy reference drives.

Written by ``evaluate.py --reference ... --save-profile car.json`` and read by
``--profile car.json``, so that a car's reset is learnt once. The file is JSON
(written atomically):

==================  ==========================================================
key                 value
==================  ==========================================================
format              ``"tyre-ssi-profile/1"``
model_fingerprint   SHA-256 of the calibrated checkpoint the profile was made for
feature_schema      ``{"version": ..., "names": [...]}``
references          per reference file: ``file``, ``fs_hz``, ``duration_s``,
                    ``windows``, ``verdict`` (the uncalibrated model's)
windows             feature vectors of every reference window (NaN as null)
mean, scatter       their mean and standard deviation per feature (for readers)
gains               relative sensor gains (median over the windows), fl ... rr
window_s, fs_hz     the window and rate the features were made at
==================  ==========================================================

A profile made for another model or feature schema is refused: its features would
not mean what the model expects.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from common.io import atomic_write_bytes, existing_file
from features.vector import SCHEMA, FeatureSchema
from models.checkpoint import CheckpointError

FORMAT = "tyre-ssi-profile/1"


class ProfileError(CheckpointError):
    """A profile is missing, damaged, or made for another model or feature schema."""


def model_fingerprint(path: str | os.PathLike[str]) -> str:
    """SHA-256 of a checkpoint file's bytes: which model a profile belongs to."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def _json_array(a: np.ndarray) -> Any:
    return (
        [_json_array(row) for row in a]
        if a.ndim > 1
        else [None if not math.isfinite(v) else float(v) for v in a]
    )


@dataclass(frozen=True)
class CarProfile:
    """The healthy state of one car, learnt from its reference drives.

    Attributes
    ----------
    windows : ndarray, shape (K, F)
        Feature vectors of the reference windows (:data:`features.vector.SCHEMA`).
    references : tuple of dict
        Per reference file: ``file``, ``fs_hz``, ``duration_s``, ``windows``, ``verdict``.
    gains : ndarray, shape (4,) or None
        Relative sensor gains (median over the windows).
    window_s, fs_hz : float
        The window (s) and rate (Hz) the features were made at.
    model_fingerprint : str
        :func:`model_fingerprint` of the calibrated checkpoint.
    schema : FeatureSchema
    sensor_offsets_m : (4-tuple, 4-tuple) or None
        Where the references' sensors sat (forward and inboard of each wheel
        centre, m); None: on the corners. The car's test drives use them too.
    """

    windows: np.ndarray
    references: tuple[dict[str, Any], ...]
    gains: np.ndarray | None
    window_s: float
    fs_hz: float
    model_fingerprint: str
    schema: FeatureSchema = SCHEMA
    sensor_offsets_m: tuple[tuple[float, ...], tuple[float, ...]] | None = None

    @property
    def duration_s(self) -> float:
        """Total length of the reference drives (s)."""
        return float(sum(r["duration_s"] for r in self.references))

    def to_dict(self) -> dict[str, Any]:
        with warnings.catch_warnings():  # a feature no window found: NaN, said quietly
            warnings.simplefilter("ignore", RuntimeWarning)
            mean = np.nanmean(self.windows, axis=0)
            scatter = np.nanstd(self.windows, axis=0)
        return {
            "format": FORMAT,
            "model_fingerprint": self.model_fingerprint,
            "feature_schema": self.schema.to_dict(),
            "references": list(self.references),
            "windows": _json_array(self.windows),
            "mean": _json_array(mean),
            "scatter": _json_array(scatter),
            "gains": None if self.gains is None else [float(g) for g in self.gains],
            "window_s": self.window_s,
            "fs_hz": self.fs_hz,
            "sensor_offsets_m": None
            if self.sensor_offsets_m is None
            else [list(map(float, part)) for part in self.sensor_offsets_m],
        }

    def save(self, path: str | os.PathLike[str]) -> None:
        """Write the profile as JSON, atomically."""
        atomic_write_bytes(path, json.dumps(self.to_dict(), indent=1).encode())

    @classmethod
    def load(cls, path: str | os.PathLike[str], fingerprint: str) -> CarProfile:
        """Read a profile made for the model of ``fingerprint``.

        Raises
        ------
        ProfileError
            For a missing or damaged file, or one made for another model or schema.
        """
        path = existing_file(path, ProfileError)
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
        except (UnicodeDecodeError, json.JSONDecodeError):
            raise ProfileError(f"{path}: not a car profile (not JSON)") from None
        if not isinstance(data, dict) or data.get("format") != FORMAT:
            raise ProfileError(f"{path}: not a car profile of this project ({FORMAT} expected)")
        try:
            schema = FeatureSchema.from_dict(data["feature_schema"])
            if schema != SCHEMA:
                raise ProfileError(
                    f"{path}: made for feature schema {schema.version}, this version computes "
                    f"{SCHEMA.version}: make the profile again from the reference drives"
                )
            if data["model_fingerprint"] != fingerprint:
                raise ProfileError(
                    f"{path}: made for another model (fingerprint "
                    f"{str(data['model_fingerprint'])[:12]}, this one {fingerprint[:12]}): "
                    "make the profile again from the reference drives"
                )
            windows = np.array(
                [[np.nan if v is None else float(v) for v in row] for row in data["windows"]]
            )
            if windows.ndim != 2 or windows.shape[1] != len(SCHEMA.names) or not len(windows):
                raise ValueError(f"windows of shape {windows.shape}")
            gains = data.get("gains")
            offsets = data.get("sensor_offsets_m")
            if offsets is not None:
                offsets = tuple(tuple(float(v) for v in part) for part in offsets)
                if len(offsets) != 2 or any(len(part) != 4 for part in offsets):
                    raise ValueError(f"sensor_offsets_m of shape {len(offsets)}")
            return cls(
                windows=windows,
                references=tuple(dict(r) for r in data["references"]),
                gains=None if gains is None else np.array(gains, dtype=np.float64),
                window_s=float(data["window_s"]),
                fs_hz=float(data["fs_hz"]),
                model_fingerprint=str(data["model_fingerprint"]),
                schema=schema,
                sensor_offsets_m=offsets,
            )
        except ProfileError:
            raise
        except (KeyError, TypeError, ValueError) as exc:
            raise ProfileError(f"{path}: damaged car profile ({exc})".splitlines()[0]) from None
