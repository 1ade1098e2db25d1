"""Axle forces in the wheel-hop band: where a deflated tyre shows at any speed.

Far above the body modes the body is a rigid mass, so its four corner
accelerations give, through its equations of motion, the total suspension force
of each axle and the roll moment (:meth:`BodyGeometry.to_axle_space`):

* ``F_front = F_fl + F_fr`` and ``F_rear = F_rl + F_rr`` (N), each driven by its
  own axle's wheels only (the body moves about 3 % as much as a hopping wheel
  at 11 Hz, so the coupling through the body is small);
* ``M_roll / h = (F_fl - F_fr) + (F_rl - F_rr)`` (N), both axles together: the
  warp pattern that would separate them carries no rigid-body motion.

Why the axle forces and not the four corners: the rear wheels ride on the
front wheels' road ``tau = wheelbase / speed`` later (0.11 s at 90 km/h, inside
the 0.15 s the wheel-hop correlations last). Every corner channel mixes front
and rear responses, so its correlation function holds the rear response to the
road the front wheels met ``tau`` earlier: a term that is not a free decay and
that output-only SSI cannot fit (on 600 s drives at 90 km/h the corner-space
wheel band lost the front wheel hop altogether). Each axle force sees one
axle only, driven by a white road velocity with no delayed copy, so its
correlation function is the free decay SSI assumes, at every speed. The
same observation lets the wheel band remove the delayed term from its own
correlations (:func:`features.preprocess.axle_decoupled`).

Quantities, all from the wheel band's pre-processed signal (4-40 Hz):

``balance_db``
    ``10 log10(var F_front / var F_rear)`` (dB). Both axles roll over the same
    road, and a tyre passes a road force proportional to its vertical stiffness,
    so a deflated tyre lowers its axle's force: the balance falls for a front
    and rises for a rear deflation (about -0.35 dB and +0.4 dB at 20 % on the
    ``paper`` car, against a scatter of 0.03 dB over 60 s drives of one car).
``front_side``, ``rear_side``
    Correlation coefficients of ``F_front`` and ``F_rear`` with ``M_roll`` (-).
    For a left/right symmetric axle the sum and difference of the two tracks'
    road velocities are uncorrelated, so the coefficient is 0 whatever the
    road's left/right coherence; a deflated left tyre passes less force on the
    left and makes it negative (right: positive), with the other axle's roll
    content uncorrelated to it (-0.06 / +0.06 at 20 %, scatter 0.013).
``front``, ``rear``
    The axle's wheel-hop mode from single-channel SSI of its force
    (:data:`AXLE_BAND`): frequency and damping ratio. A healthy axle's two
    wheels share one pole; a deflated wheel's mode (15 % lower at 40 %) lies
    within the half-power bandwidth of its partner's (``2 zeta f`` of about
    5 Hz), so the axle shows one pole between the two, pulled down.

``resonance``
    Each axle's wheel-hop resonance read from its force's Welch spectrum over
    :data:`RESONANCE_BAND_HZ` (:func:`resonance`): the spectral centroid, and the
    frequency and damping ratio of a resonance fitted to the spectrum with a
    power-law tilt of its own. A loss common to both tyres of an axle, or to all
    four, leaves the ratios above unchanged and lowers these: on 12 cars of the
    wide fleet a 25 % loss of all four tyres lowered each axle's centroid by 5.6 %
    against a scatter of 1.0 % between healthy drives of the same car (the axle's
    SSI frequency: about 10 %). The centroid follows the road's spectral tilt too
    (a waviness varying by +-0.3 doubles its scatter); the fitted frequency does
    not (3-4 %).
``bands``
    The three statistics per frequency band (:data:`SPECTRAL_BANDS_HZ`), from the
    Welch cross-spectra of the axle forces. The force a tyre passes depends on
    its stiffness mostly above the wheel hop, while unsprung-mass and damper
    tolerances act around it, so the band pattern tells a deflation from those
    nuisances: on 4,500 randomised drives a gradient-boosted tree ensemble on the
    band statistics reached macro-F1 0.98 (deflation MAE 2.2 pp), on the three
    whole-band values 0.95 (2.9 pp).

The statistics are second-order statistics of the same band signal SSI-cov
factorises (``R_0`` and its spectrum in axle coordinates), not modal
parameters; they travel in the feature vector (:mod:`features.vector`).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, replace

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view
from scipy.optimize import least_squares
from scipy.signal import get_window

from features.preprocess import WHEEL, BodyGeometry, Criteria
from features.ssi import run_ssi
from features.stabilization import Mode, stabilize

AXLE_BAND = replace(
    WHEEL,
    name="axle",
    orders=tuple(range(2, 23, 2)),
    n_modes=1,
    criteria=Criteria(cluster_distance=0.05),
    grouping="cluster",
    space="corner",
    decouple_axles=False,
)
"""Settings of the single-channel SSI of an axle force: the wheel band's pre-processing,
window and 24 block rows, orders 2-22 (a single channel allows ``(i - 1)`` states), one
mode per axle: the best-supported cluster of poles within 5 % in frequency (the two
wheels' poles of a deflated axle wander between their frequencies from order to
order)."""


SPECTRAL_BANDS_HZ = (5.0, 8.0, 10.0, 12.0, 14.0, 17.0, 21.0, 27.0, 35.0)
"""Edges of the frequency bands of the band-wise statistics (Hz): two below the
wheel hop, two across it, four above, where the force a tyre passes grows with its
stiffness (a 40 % deflated front tyre lowers the balance by about 0.3 dB below
10 Hz and 1.4 dB above 12 Hz)."""

WELCH_SEGMENT_S = 2.56
"""Segment length of the Welch cross-spectra (s): 0.39 Hz resolution, 46 averages
(Hann window, half overlap) in a 60 s record."""


@dataclass(frozen=True)
class AxleSummary:
    """Second-order statistics and wheel-hop modes of the two axle forces.

    Attributes
    ----------
    balance_db : float
        ``10 log10(var F_front / var F_rear)`` (dB).
    front_side, rear_side : float
        Correlation of each axle force with the roll moment (-); negative when the
        left tyre passes less force than the right.
    front, rear : Mode or None
        Wheel-hop mode of each axle force (one channel), None if SSI found none.
    resonance : ndarray, shape (2, 3)
        Per axle (front, rear) the force spectrum's centroid (Hz) and its fitted
        resonance frequency (Hz) and damping ratio (-) (:func:`resonance`).
    bands : ndarray, shape (len(SPECTRAL_BANDS_HZ) - 1, 3)
        The same three statistics per band of :data:`SPECTRAL_BANDS_HZ`, from the
        cross-spectra summed over the band (balance in dB, the sides as
        co-spectral correlations, -).
    """

    balance_db: float
    front_side: float
    rear_side: float
    front: Mode | None
    rear: Mode | None
    bands: np.ndarray
    resonance: np.ndarray

    def to_dict(self) -> dict[str, object]:
        """JSON view: the statistics, each axle's ``f_hz`` and ``zeta`` (null if none), bands."""
        whole = (self.balance_db, self.front_side, self.rear_side)
        out: dict[str, object] = dict(zip(STATISTICS, whole, strict=True))
        for name, mode in (("front", self.front), ("rear", self.rear)):
            out[name] = None if mode is None else {"f_hz": mode.f_hz, "zeta": mode.zeta}
        for name, row in zip(("front", "rear"), self.resonance, strict=True):
            out[f"{name}_resonance"] = dict(zip(RESONANCE, map(float, row), strict=True))
        out["bands"] = [
            {"f_lo_hz": lo, "f_hi_hz": hi, **dict(zip(STATISTICS, map(float, row), strict=True))}
            for (lo, hi), row in zip(itertools.pairwise(SPECTRAL_BANDS_HZ), self.bands, strict=True)
        ]
        return out


STATISTICS = ("balance_db", "front_side", "rear_side")
"""Names of the three statistics, in the order of :attr:`AxleSummary.bands` columns."""

RESONANCE = ("centroid_hz", "psd_f_hz", "psd_zeta")
"""Names of the resonance values, in the order of :attr:`AxleSummary.resonance` columns."""

RESONANCE_BAND_HZ = (6.0, 25.0)
"""Band of the axle forces' resonance estimates (Hz): the wheel hops of passenger
cars (9.7-14.6 Hz in the fleet) with their half-power skirts."""


def _statistics(cov: np.ndarray) -> np.ndarray:
    """Balance (dB) and the two side correlations (-) of a 3 x 3 axle-force (co)variance."""
    sd = np.sqrt(np.diag(cov))
    return np.array(
        [
            10.0 * np.log10(cov[0, 0] / cov[1, 1]),
            cov[0, 2] / (sd[0] * sd[2]),
            cov[1, 2] / (sd[1] * sd[2]),
        ]
    )


def _segment_spectra(forces: np.ndarray, fs_hz: float) -> tuple[np.ndarray, np.ndarray]:
    """Frequencies (Hz) and the FFTs of the Hann-windowed, half-overlapping segments
    of :data:`WELCH_SEGMENT_S`, shape (segments, channels, frequencies)."""
    n = min(forces.shape[0], round(WELCH_SEGMENT_S * fs_hz))
    segments = sliding_window_view(forces, n, axis=0)[:: max(1, n // 2)]
    spectra = np.fft.rfft(segments * get_window("hann", n), axis=-1)
    return np.fft.rfftfreq(n, 1.0 / fs_hz), spectra


def band_statistics(forces: np.ndarray, fs_hz: float) -> np.ndarray:
    """:func:`_statistics` of the axle forces per band of :data:`SPECTRAL_BANDS_HZ`.

    Parameters
    ----------
    forces : ndarray, shape (n, 3)
        Axle forces from :func:`axle_forces` (N), band-limited (no DC).
    fs_hz : float
        Sample rate (Hz).

    Returns
    -------
    ndarray, shape (len(SPECTRAL_BANDS_HZ) - 1, 3)
        Per band: the real part of the Welch cross-spectral matrix (Hann segments of
        :data:`WELCH_SEGMENT_S`, half overlap) summed over the band, the band's
        co-variance, reduced like the whole-band covariance. The statistics are
        ratios, so the spectra need no scaling.
    """
    return _band_statistics(*_segment_spectra(forces, fs_hz))


def _band_statistics(f: np.ndarray, spectra: np.ndarray) -> np.ndarray:
    out = []
    for lo, hi in itertools.pairwise(SPECTRAL_BANDS_HZ):
        x = spectra[:, :, (f >= lo) & (f < hi)]
        out.append(_statistics(np.einsum("kaf,kbf->ab", x, x.conj()).real))
    return np.array(out)


def resonance(forces: np.ndarray, fs_hz: float) -> np.ndarray:
    """Each axle force's wheel-hop resonance from its Welch spectrum.

    Over :data:`RESONANCE_BAND_HZ`, from the Welch power spectrum ``P`` (Hann
    segments of :data:`WELCH_SEGMENT_S`, half overlap): the centroid
    ``sum(f P) / sum(P)``, and ``f0``, ``zeta`` of the least-squares fit of
    ``log P = c + a log f - log((f0^2 - f^2)^2 + (2 zeta f0 f)^2)``, a resonance
    under a power law that takes up the road's spectral tilt and the
    suspension's numerator.

    Parameters
    ----------
    forces : ndarray, shape (n, >= 2)
        Axle forces from :func:`axle_forces` (N); the first two columns are used.
    fs_hz : float
        Sample rate (Hz).

    Returns
    -------
    ndarray, shape (2, 3)
        Per axle (front, rear): centroid (Hz), fitted frequency (Hz), fitted
        damping ratio (-); NaN where the spectrum is empty.

    Examples
    --------
    >>> from scipy.signal import lfilter, iirpeak
    >>> rng = np.random.default_rng(0)
    >>> b, a = iirpeak(12.0, Q=2.0, fs=200.0)
    >>> x = lfilter(b, a, rng.standard_normal((60_000, 2)), axis=0)
    >>> f_hz = resonance(x, 200.0)[:, 1]
    >>> bool(np.all(np.abs(f_hz / 12.0 - 1) < 0.03))
    True
    """
    return _resonance(*_segment_spectra(np.asarray(forces[:, :2], dtype=float), fs_hz))


def _resonance(f: np.ndarray, spectra: np.ndarray) -> np.ndarray:
    """:func:`resonance` of segment spectra whose first two channels are the axles."""
    inside = (f >= RESONANCE_BAND_HZ[0]) & (f <= RESONANCE_BAND_HZ[1])
    f, p = f[inside], np.mean(np.abs(spectra[:, :2, inside]) ** 2, axis=0).T  # (nf, 2)
    log_f, f2 = np.log(f), f**2
    out = np.full((2, 3), np.nan)
    for k in range(2):
        pk = p[:, k]
        if f.size < 5 or not np.all(np.isfinite(pk)) or not np.all(pk > 0):
            continue
        centroid = float(np.sum(f * pk) / np.sum(pk))

        def misfit(x: np.ndarray, pk: np.ndarray = pk) -> np.ndarray:
            c, a, f0, zeta = x
            return c + a * log_f - np.log((f0**2 - f2) ** 2 + 4 * zeta**2 * f0**2 * f2) - np.log(pk)

        def jacobian(x: np.ndarray) -> np.ndarray:
            _, _, f0, zeta = x
            d = (f0**2 - f2) ** 2 + 4 * zeta**2 * f0**2 * f2
            d_f0 = 4 * f0 * (f0**2 - f2) + 8 * zeta**2 * f0 * f2
            d_zeta = 8 * zeta * f0**2 * f2
            return np.column_stack([np.ones_like(f), log_f, -d_f0 / d, -d_zeta / d])

        start = np.array([0.0, 2.0, centroid, 0.3])
        start[0] = -np.mean(misfit(start))
        fit = least_squares(misfit, start, jac=jacobian, method="lm")
        f0, zeta = fit.x[2], abs(fit.x[3])
        if fit.success and f[0] <= f0 <= f[-1] and zeta < 1.5:
            out[k, 1:] = f0, zeta
        out[k, 0] = centroid
    return out


def axle_forces(y: np.ndarray, geometry: BodyGeometry | None = None) -> np.ndarray:
    """Axle forces ``(F_front, F_rear, M_roll / h)`` of corner accelerations.

    Parameters
    ----------
    y : ndarray, shape (n, 4)
        Body-corner accelerations at fl, fr, rl, rr (m/s^2), band-limited to where
        the body is mass-controlled (the wheel band).
    geometry : BodyGeometry, optional
        Body inertia and geometry (the paper's car by default).

    Returns
    -------
    ndarray, shape (n, 3)
        Forces (N).
    """
    return np.asarray(y, dtype=float) @ (geometry or BodyGeometry()).to_axle_space().T


def axle_summary(
    y: np.ndarray, fs_hz: float, method: str = "cov", geometry: BodyGeometry | None = None
) -> AxleSummary:
    """Axle statistics and per-axle wheel-hop modes of a wheel-band signal.

    Parameters
    ----------
    y : ndarray, shape (n, 4)
        Corner accelerations after the wheel band's pre-processing (m/s^2), as in
        :attr:`features.identify.BandIdentification.data`.
    fs_hz : float
        Sample rate of ``y`` (Hz).
    method : {"cov", "data"}
        SSI variant for the per-axle modes.
    geometry : BodyGeometry, optional
        Body inertia and geometry (the paper's car by default).

    Returns
    -------
    AxleSummary
    """
    forces = axle_forces(y, geometry)
    f, spectra = _segment_spectra(forces, fs_hz)
    balance, front_side, rear_side = _statistics(np.cov(forces, rowvar=False))
    modes = []
    for k in (0, 1):
        ssi = run_ssi(forces[:, k : k + 1], fs_hz, method, AXLE_BAND.block_rows(), AXLE_BAND.orders)
        found = stabilize(ssi, AXLE_BAND).modes
        modes.append(found[0] if found else None)
    return AxleSummary(
        balance_db=float(balance),
        front_side=float(front_side),
        rear_side=float(rear_side),
        front=modes[0],
        rear=modes[1],
        bands=_band_statistics(f, spectra),
        resonance=_resonance(f, spectra),
    )
