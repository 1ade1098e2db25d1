"""From a recording to labelled modes with energies: what the CLI and the models use.

:func:`analyse` runs :func:`features.identify.identify`, names the modes
(:mod:`features.labels`), computes their modal energy (:mod:`features.energy`)
and the axle-force statistics of the wheel band (:mod:`features.axle`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from features.axle import AxleSummary, axle_summary
from features.blas import one_blas_thread
from features.energy import cluster_variances, energy_shares, own_fractions
from features.identify import Identification, identify
from features.labels import BodyGeometry, label_modes
from features.preprocess import DEFAULT_BANDS, Band
from features.recording import CHANNELS


@dataclass(frozen=True)
class IdentifiedMode:
    """A physical mode of a recording.

    Attributes
    ----------
    label : str or None
        ``bounce``, ``pitch``, ``roll``, ``wheel_fl`` ... ``wheel_rr``, or None.
    band : str
        Band it was identified in (``body`` or ``wheel``).
    f_hz : float
        Natural frequency |lambda| / (2 pi) (Hz).
    zeta : float
        Damping ratio (-).
    shape : ndarray, shape (4,)
        Real mode shape at fl, fr, rl, rr, largest component +1 (-).
    energy_pct : float
        Share of the record's vibration energy (%).
    energy_own_pct : float
        The part of ``energy_pct`` that no other listed mode also reports (%):
        a merged mode listed under two labels splits its share between them,
        and a wheel mode estimated partly from poles another wheel mode uses
        keeps its own poles' part (:func:`features.energy.own_fractions`). The
        own shares of all listed modes plus :attr:`Analysis.residual_pct` sum to
        100 %.
    purity : float
        Body-pattern share or wheel-template MAC behind the label (-); NaN unlabelled.
    merged : bool
        The mode stands for both wheels of an axle (near-degenerate pair).
    f_std_hz, zeta_std : float
        Standard deviations of :attr:`f_hz` (Hz) and :attr:`zeta` (-) from the
        jackknife over blocks (:mod:`features.uncertainty`); NaN unless asked for.
    """

    label: str | None
    band: str
    f_hz: float
    zeta: float
    shape: np.ndarray
    energy_pct: float
    energy_own_pct: float
    purity: float
    merged: bool
    f_std_hz: float = float("nan")
    zeta_std: float = float("nan")

    def to_dict(self) -> dict[str, object]:
        """JSON view with the CLI's keys."""
        return {
            "label": self.label,
            "band": self.band,
            "f_hz": self.f_hz,
            "zeta": self.zeta,
            "shape": {c: float(v) for c, v in zip(CHANNELS, self.shape, strict=True)},
            "energy_pct": self.energy_pct,
            "energy_own_pct": self.energy_own_pct,
            "merged": self.merged,
            "f_std_hz": None if np.isnan(self.f_std_hz) else self.f_std_hz,
            "zeta_std": None if np.isnan(self.zeta_std) else self.zeta_std,
        }


@dataclass(frozen=True)
class Analysis:
    """Labelled modes of one recording.

    Attributes
    ----------
    modes : tuple of IdentifiedMode
        Sorted by frequency; a merged wheel mode appears once per label.
    residual_pct : float
        Energy not carried by any identified mode (%).
    rms : ndarray, shape (4,)
        RMS of each detrended channel, after dividing out the relative sensor
        gains when they were estimated (m/s^2).
    identification : Identification
        The SSI results behind the modes (for plots).
    axle : AxleSummary or None
        Axle-force statistics and per-axle wheel-hop modes of the wheel band
        (:mod:`features.axle`); None without a wheel-space band of four channels.
    """

    modes: tuple[IdentifiedMode, ...]
    residual_pct: float
    rms: np.ndarray
    identification: Identification
    axle: AxleSummary | None = None

    def by_label(self) -> dict[str, IdentifiedMode]:
        """Labelled modes by label."""
        return {m.label: m for m in self.modes if m.label is not None}


def real_shape(shape: np.ndarray) -> np.ndarray:
    """Rotate a complex shape so its largest entry is real positive; real part, max 1."""
    shape = np.asarray(shape, dtype=complex)
    k = int(np.argmax(np.abs(shape)))
    real = (shape * (np.abs(shape[k]) / shape[k])).real
    return real / np.max(np.abs(real))


@one_blas_thread
def analyse(
    acc: np.ndarray,
    fs_hz: float,
    method: str = "cov",
    bands: Sequence[Band] = DEFAULT_BANDS,
    geometry: BodyGeometry | None = None,
    self_calibrate: bool = True,
    uncertainty: bool = False,
) -> Analysis:
    """Identify, label and weigh the modes of a four-corner acceleration record.

    Parameters
    ----------
    acc : ndarray, shape (n, 4)
        Body-corner accelerations at fl, fr, rl, rr (m/s^2).
    fs_hz : float
        Sample rate (Hz).
    method : {"cov", "data"}
        SSI variant.
    bands : sequence of Band
        Bands identified separately (body and wheel-hop by default).
    geometry : BodyGeometry, optional
        Vehicle geometry for the wheel-hop templates.
    self_calibrate : bool
        Divide out the sensors' relative gains estimated from the rigid-body
        constraint (:func:`features.identify.identify`).
    uncertainty : bool
        Give the modes their frequency and damping standard deviations
        (:mod:`features.uncertainty`).

    Returns
    -------
    Analysis

    Examples
    --------
    >>> from generator import presets, simulate_drive
    >>> drive = simulate_drive(presets.paper(), duration_s=60, noise=0.01, seed=0)
    >>> [m.label for m in analyse(drive.acc, 200.0).modes if m.band == "body"]
    ['bounce', 'pitch', 'roll']
    """
    ident = identify(
        acc,
        fs_hz,
        method=method,
        bands=bands,
        geometry=geometry,
        self_calibrate=self_calibrate,
        uncertainty=uncertainty,
    )
    detrended = ident.detrended
    total = float(np.sum(np.var(detrended, axis=0)))
    found = [(band, mode) for band in ident.bands for mode in band.modes]
    variances = [v for band in ident.bands for v in cluster_variances(band.ssi, band.stabilization)]
    own = np.concatenate([own_fractions(band.stabilization) for band in ident.bands])
    shares, residual = energy_shares(variances, total, own)
    labelling = label_modes([m.shape for _, m in found], [b.band.name for b, _ in found], geometry)
    modes = []
    for k, (band, mode) in enumerate(found):
        labels = [lab for lab, idx in labelling.mode_of.items() if idx == k] or [None]
        for label in labels:
            modes.append(
                IdentifiedMode(
                    label=label,
                    band=band.band.name,
                    f_hz=mode.f_hz,
                    zeta=mode.zeta,
                    shape=real_shape(mode.shape),
                    energy_pct=float(shares[k]),
                    energy_own_pct=float(shares[k] * own[k]) / len(labels),
                    purity=labelling.purity.get(label, float("nan")),
                    merged=label in labelling.merged,
                    f_std_hz=mode.f_std_hz,
                    zeta_std=mode.zeta_std,
                )
            )
    modes.sort(key=lambda m: (m.f_hz, m.label or ""))
    wheel = ident.rigid_band()
    return Analysis(
        modes=tuple(modes),
        residual_pct=residual,
        rms=np.sqrt(np.mean(detrended**2, axis=0)),
        identification=ident,
        axle=None if wheel is None else axle_summary(wheel.data, wheel.fs_hz, method, geometry),
    )
