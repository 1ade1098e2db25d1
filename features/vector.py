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
``energy_residual_pct`` (energy in no identified mode, %), then nine axle
values of the wheel band (:mod:`features.axle`), fifteen in all:

=========================  ==========================================  =====
``axle.balance_db``        10 log10 of the front/rear axle-force ratio  dB
                           of variances
``axle.front_side``        correlation of front-axle force and roll     -
``axle.rear_side``         correlation of rear-axle force and roll      -
``front_axle.found``       1 if the front-axle force has a wheel-hop    -
                           mode, else 0
``front_axle.f_hz``        its frequency                                Hz
``front_axle.zeta``        its damping ratio                            -
``front_axle.centroid_hz`` centroid of the front-axle force spectrum    Hz
                           over 6-25 Hz
``front_axle.psd_f_hz``    frequency of the resonance fitted to it      Hz
``front_axle.psd_zeta``    its damping ratio                            -
``rear_axle.*``            the same for the rear axle
=========================  ==========================================  =====

then the same three statistics per band of :data:`features.axle.SPECTRAL_BANDS_HZ`
(``axle_5_8hz.balance_db``, ``axle_5_8hz.front_side``, ``axle_5_8hz.rear_side``,
``axle_8_10hz.balance_db``, ... up to ``axle_27_35hz.rear_side``: 24 values),
and last the four relative sensor gains ``gain_fl ... gain_rr`` that were divided out
of the record (geometric mean 1; NaN when the rigid-body self-calibration of
:mod:`features.gains` was not plausible and the record was used as measured).

A mode that was not found has ``found = 0`` and NaN in its other values:
consumers impute (the models use the training mean) and keep the mask as an
input. Version ``ssi-modes/2`` appended the axle values and the gains to
``ssi-modes/1``; ``ssi-modes/3`` has the same names, with the roll identified in
the left-right differences of the body band (:data:`features.preprocess.ROLL`)
and band signals of the right amplitude at rates that are not a multiple of 10 Hz;
``ssi-modes/4`` has the same names, with the roll band skipping its first lags
(:attr:`features.preprocess.Band.lag_offset_s`); ``ssi-modes/5`` adds each axle's
resonance read from its force spectrum (``centroid_hz``, ``psd_f_hz``, ``psd_zeta``),
which a loss common to an axle's or all four tyres moves.

:data:`SCHEMA` (version + names) is stored with every dataset and checkpoint;
a model refuses features of another schema.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from features.analysis import Analysis, analyse
from features.axle import RESONANCE, SPECTRAL_BANDS_HZ, STATISTICS, AxleSummary
from features.labels import LABELS
from features.recording import CHANNELS

PER_MODE = ("found", "f_hz", "zeta", *(f"shape_{c}" for c in CHANNELS), "energy_pct")
RECORD_LEVEL = (*(f"rms_{c}" for c in CHANNELS), "energy_residual_pct")
AXLE = (
    "axle.balance_db",
    "axle.front_side",
    "axle.rear_side",
    *(
        f"{axle}_axle.{q}"
        for axle in ("front", "rear")
        for q in ("found", "f_hz", "zeta", *RESONANCE)
    ),
)
AXLE_BANDS = tuple(
    f"axle_{lo:g}_{hi:g}hz.{q}"
    for lo, hi in itertools.pairwise(SPECTRAL_BANDS_HZ)
    for q in STATISTICS
)
GAINS = tuple(f"gain_{c}" for c in CHANNELS)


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
    version="ssi-modes/5",
    names=tuple(f"{label}.{q}" for label in LABELS for q in PER_MODE)
    + RECORD_LEVEL
    + AXLE
    + AXLE_BANDS
    + GAINS,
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
    gains = analysis.identification.gains
    out[len(LABELS) * len(PER_MODE) :] = np.concatenate(
        [
            analysis.rms,
            [analysis.residual_pct],
            _axle_values(analysis.axle),
            np.full(len(GAINS), np.nan) if gains is None else gains,
        ]
    )
    return out


def _axle_values(axle: AxleSummary | None) -> np.ndarray:
    """The :data:`AXLE` and :data:`AXLE_BANDS` values; without an axle summary NaN,
    with the axle modes' ``found`` masks 0."""
    modes = (None, None) if axle is None else (axle.front, axle.rear)
    fits = np.full((2, len(RESONANCE)), np.nan) if axle is None else axle.resonance
    per_axle = [
        np.concatenate(
            [[0.0, np.nan, np.nan] if mode is None else [1.0, mode.f_hz, mode.zeta], fit]
        )
        for mode, fit in zip(modes, fits, strict=True)
    ]
    if axle is None:
        whole, bands = np.full(3, np.nan), np.full(len(AXLE_BANDS), np.nan)
    else:
        whole, bands = [axle.balance_db, axle.front_side, axle.rear_side], axle.bands.ravel()
    return np.concatenate([whole, *per_axle, bands])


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

    Examples
    --------
    >>> from generator import presets, simulate_drive
    >>> drive = simulate_drive(presets.paper(), duration_s=60, noise=0.01, seed=0)
    >>> x = extract_features(drive.acc, 200.0)
    >>> x.shape == (len(SCHEMA.names),), SCHEMA.version
    (True, 'ssi-modes/5')
    """
    return feature_vector(analyse(acc, fs_hz, method=method))
