"""One call from a four-corner acceleration record to its physical modes.

:func:`identify` runs, for each band, detrending and band pre-processing
(:mod:`features.preprocess`), the sensors' relative gains from the rigid-body
constraint (:mod:`features.gains`), SSI over all model orders (:mod:`features.ssi`)
and the stabilization diagram with automatic mode selection
(:mod:`features.stabilization`). Everything is deterministic: the same input
gives the same modes.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from features.blas import one_blas_thread
from features.errors import IdentificationError
from features.gains import relative_gains
from features.preprocess import (
    DEFAULT_BANDS,
    Band,
    BodyGeometry,
    Criteria,
    axle_decoupled,
    band_signal,
    output_maps,
    remove_trend,
)
from features.ssi import (
    METHODS,
    MIN_COLUMNS_PER_ROW,
    SsiResult,
    biased_correlations,
    map_outputs,
    output_correlations,
    run_ssi,
    ssi_cov_from_correlations,
)
from features.stabilization import Mode, Stabilization, stabilize
from features.uncertainty import with_uncertainty


@dataclass(frozen=True)
class BandIdentification:
    """Everything identified in one band.

    Attributes
    ----------
    band : Band
        The band and its settings.
    fs_hz : float
        Sample rate of :attr:`data` (Hz).
    data : ndarray, shape (m, l)
        The pre-processed band signal that SSI saw (m/s^2).
    ssi : SsiResult
        Models of all orders (``A``, ``C``, ``G``, poles, shapes).
    stabilization : Stabilization
        Stabilization diagram and selected modes.
    """

    band: Band
    fs_hz: float
    data: np.ndarray
    ssi: SsiResult
    stabilization: Stabilization

    @property
    def modes(self) -> tuple[Mode, ...]:
        """Modes selected in this band, ascending in frequency."""
        return self.stabilization.modes


@dataclass(frozen=True)
class Identification:
    """Physical modes of one record and the per-band results behind them.

    Attributes
    ----------
    method : str
        ``"cov"`` or ``"data"``.
    fs_hz : float
        Sample rate of the input record (Hz).
    modes : tuple of Mode
        All selected modes of all bands, ascending in frequency.
    bands : tuple of BandIdentification
        Per-band results, in the order of the ``bands`` argument.
    detrended : ndarray, shape (n, l)
        The whole record after :func:`~features.preprocess.remove_trend`, the gains
        divided out, before any band-limiting (m/s^2).
    gains : ndarray, shape (4,) or None
        Relative sensor gains divided out of the band signals (geometric mean 1),
        None if the record was used as measured.
    """

    method: str
    fs_hz: float
    modes: tuple[Mode, ...]
    bands: tuple[BandIdentification, ...]
    detrended: np.ndarray
    gains: np.ndarray | None = None

    def rigid_band(self) -> BandIdentification | None:
        """The band the gains and the axle forces come from (:func:`rigid_band_index`)."""
        k = rigid_band_index([b.band for b in self.bands], self.bands[0].data.shape[1])
        return None if k is None else self.bands[k]


def rigid_band_index(bands: Sequence[Band], n_channels: int) -> int | None:
    """Index of the first wheel-space band, if the record has the four corner channels.

    In that band the body moves as a rigid mass: it gives the sensor gains
    (:mod:`features.gains`) and the axle forces (:mod:`features.axle`).
    """
    if n_channels != 4:
        return None
    return next((k for k, band in enumerate(bands) if band.space == "wheel"), None)


MIN_RMS = 1e-100
"""Smallest channel RMS :func:`identify` accepts (in the record's unit): the
correlations are its square, and LAPACK fails on values near the smallest normal
double (1e-308)."""


def _validated(acc: np.ndarray, fs_hz: float, method: str) -> np.ndarray:
    if method not in METHODS:
        raise IdentificationError(f"unknown SSI method {method!r}: use one of {METHODS}")
    if not (np.isfinite(fs_hz) and fs_hz > 0):
        raise IdentificationError(f"fs_hz must be a positive number of Hz, got {fs_hz!r}")
    acc = np.asarray(acc, dtype=float)
    if acc.ndim != 2 or acc.shape[1] < 1 or acc.shape[0] < 2:
        raise IdentificationError(
            f"expected accelerations of shape (n_samples, n_channels), got {acc.shape}"
        )
    bad = ~np.isfinite(acc)
    if bad.any():
        first = int(np.argwhere(bad)[0, 0])
        raise IdentificationError(
            f"{int(bad.sum())} NaN/inf samples (first at sample {first}, "
            f"t = {first / fs_hz:.3f} s): interpolate or cut them before identification"
        )
    rms = np.std(acc, axis=0)
    dead = np.flatnonzero(~(rms > MIN_RMS))
    if dead.size:
        raise IdentificationError(
            f"channel {int(dead[0])} carries no signal (RMS {rms[dead[0]]:.3g} about its "
            f"mean, at most {MIN_RMS:g}): a constant or dead sensor cannot be identified"
        )
    return acc


def min_duration_s(band: Band, n_channels: int) -> float:
    """Shortest record (s) that :func:`identify` accepts for a band.

    SSI needs ``2 i`` lags plus ``MIN_COLUMNS_PER_ROW`` Hankel columns per row
    of the ``2 i l``-row block matrix, at the band's sample rate, where ``l`` is
    the number of outputs SSI sees: the record's channels, or, for four corner
    channels, the band's space (2 left-right sums or differences, 3 wheel-space
    forces).
    """
    i = band.block_rows()
    samples = band.lag_offset() + 2 * i + MIN_COLUMNS_PER_ROW * 2 * i * band.n_outputs(n_channels)
    return samples / band.fs_hz


def _check_duration(acc: np.ndarray, fs_hz: float, band: Band) -> None:
    duration = acc.shape[0] / fs_hz
    needed = min_duration_s(band, acc.shape[1])
    if duration < needed:
        raise IdentificationError(
            f"the record lasts {duration:.1f} s, but band {band.name!r} needs at least "
            f"{needed:.1f} s for {band.block_rows()} block rows at {band.fs_hz:g} Hz: "
            "use a longer record or a band with shorter block rows"
        )


def _identify_band(
    y: np.ndarray,
    method: str,
    band: Band,
    criteria: Criteria | None,
    geometry: BodyGeometry,
    uncertainty: bool = False,
) -> BandIdentification:
    corners = y.shape[1] == 4
    maps = output_maps(band.space, geometry) if corners else None
    i = band.block_rows()
    if method == "cov":
        ssi = band_ssi_cov(y, band, geometry, band.orders)
    else:
        ssi = run_ssi(y if maps is None else y @ maps[0].T, band.fs_hz, method, i, band.orders)
    if maps is not None:
        ssi = map_outputs(ssi, maps[1])
    stabilization = stabilize(ssi, band, criteria, geometry=geometry)
    if uncertainty and method == "cov" and stabilization.modes:
        modes = with_uncertainty(
            stabilization.modes, y, lambda part: band_ssi_cov(part, band, geometry, band.orders)
        )
        stabilization = replace(stabilization, modes=modes)
    return BandIdentification(band, band.fs_hz, y, ssi, stabilization)


def band_ssi_cov(
    y: np.ndarray, band: Band, geometry: BodyGeometry, orders: Sequence[int]
) -> SsiResult:
    """SSI-cov of a band signal ``y`` (m, l) in the band's output space, at ``orders``.

    One correlation of the corner channels, mapped to the band's outputs (the same
    numbers as the outputs' own correlations; for three outputs of four channels
    2.5x faster: OpenBLAS multiplies 4 x m by m x 4 matrices much faster than
    3 x m by m x 3).
    """
    corners = y.shape[1] == 4
    maps = output_maps(band.space, geometry) if corners else None
    i = band.block_rows()
    r = output_correlations(y, band.lag_offset() + 2 * i)
    if band.decouple_axles and corners:
        r = axle_decoupled(r, geometry)
    if maps is not None:
        r = maps[0] @ r @ maps[0].T
    weights = None
    if band.weighting == "cva":
        weights = biased_correlations(y if maps is None else y @ maps[0].T, i - 1)
    return ssi_cov_from_correlations(r, band.fs_hz, i, orders, band.lag_offset(), weights)


@one_blas_thread
def identify(
    acc: np.ndarray,
    fs_hz: float,
    method: str = "cov",
    bands: Sequence[Band] = DEFAULT_BANDS,
    criteria: Criteria | None = None,
    geometry: BodyGeometry | None = None,
    self_calibrate: bool = True,
    uncertainty: bool = False,
) -> Identification:
    """Identify the physical modes of an acceleration record, band by band.

    Parameters
    ----------
    acc : ndarray, shape (n, l)
        Accelerations (m/s^2), one column per channel (fl, fr, rl, rr for the car).
    fs_hz : float
        Sample rate (Hz); must exceed twice every band's ``lowpass_hz`` (80 Hz for
        the default bands).
    method : {"cov", "data"}
        SSI-cov (default, fast) or SSI-data.
    bands : sequence of Band
        Bands to identify, default ``(BODY, ROLL, WHEEL)``
        (:data:`features.preprocess.DEFAULT_BANDS`).
    criteria : Criteria, optional
        Stabilization and selection tolerances for every band; if omitted, each
        band's own ``band.criteria``.
    geometry : BodyGeometry, optional
        Vehicle geometry for bands identified in wheel space and grouped by wheel
        (the paper's car by default).
    self_calibrate : bool
        Estimate the four sensors' relative gains from the rigid-body constraint
        in the first wheel-space band's signal (:func:`features.gains.relative_gains`)
        and divide them out of every band before SSI; a record whose estimate is
        implausible is used as measured.
    uncertainty : bool
        Give every mode of an SSI-cov band the standard deviations of its
        frequency and damping ratio (:mod:`features.uncertainty`; 8 more SSI runs
        a band).

    Returns
    -------
    Identification
        All modes sorted by frequency, with the per-band data, SSI models and
        stabilization diagrams.

    Raises
    ------
    IdentificationError
        For an unknown method, a bad sample rate, NaN/inf samples, a malformed
        array, a record too short for a band's block rows or a sample rate too low
        for a band.
    """
    acc = remove_trend(_validated(acc, fs_hz, method))
    geometry = geometry or BodyGeometry()
    # Bands that differ only in how they look at the signal (e.g. BODY and ROLL) share it.
    prepared: dict[tuple[float, float, float | None], np.ndarray] = {}
    signals = []
    for band in bands:
        _check_duration(acc, fs_hz, band)
        key = (band.fs_hz, band.lowpass_hz, band.highpass_hz)
        if key not in prepared:
            prepared[key] = band_signal(acc, fs_hz, band)
        signals.append(prepared[key])
    rigid = rigid_band_index(bands, acc.shape[1])
    calibrate = self_calibrate and rigid is not None
    gains = relative_gains(signals[rigid], geometry) if calibrate else None
    detrended = acc
    if gains is not None:
        signals = [y / gains for y in signals]
        detrended = acc / gains
    if acc.shape[1] == 4 and not geometry.sensors_on_corners:
        # Everything downstream (mode shapes, labels, axle forces) reads the corners.
        to_corners = geometry.sensor_to_corners().T
        signals = [y @ to_corners for y in signals]
        detrended = detrended @ to_corners
    results = tuple(
        _identify_band(y, method, band, criteria, geometry, uncertainty)
        for y, band in zip(signals, bands, strict=True)
    )
    modes = tuple(sorted((m for r in results for m in r.modes), key=lambda m: m.f_hz))
    return Identification(method, float(fs_hz), modes, results, detrended, gains)
