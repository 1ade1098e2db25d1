"""Detrending, frequency bands and per-band pre-processing for SSI.

The body modes (bounce, pitch, roll: 1.09-1.63 Hz, damping ratios 0.21-0.31)
and the wheel-hop modes (10.7-11.4 Hz, damping ratios 0.23-0.26) of the
``paper`` vehicle (``shared/reference/facts.md``) are identified separately,
each band with its own filter, sample rate and block rows: in a single
identification over 0-20 Hz the body modes carry most of the correlation energy
and the fast-decaying wheel-hop correlations (gone after about 0.07 s) are lost.

Filters and their poles
-----------------------
Any filter in front of SSI becomes part of the identified system. The choices
below keep that harmless:

* **Anti-alias low-pass + decimation**: a linear-phase FIR (Kaiser window)
  applied polyphase by :func:`scipy.signal.resample_poly`, which compensates
  its delay (zero phase). An FIR filter has no poles other than ``z = 0``
  (continuous ``lambda -> -inf``), so it cannot create a resonance; the poles
  SSI sees at ``z = 0`` come out with damping ratios near 1 or as real poles
  and are rejected by the damping cap.
* **High-pass** (wheel band only, to take the body modes out): a Butterworth
  filter, applied once, causally. All poles of an analogue Butterworth
  prototype lie on the circle ``|lambda| = 2 pi f_c``, so the filter's poles
  sit at the single frequency ``f_c`` (to within the bilinear warping), well
  below the band's selection window, where they are rejected by frequency.
  Zero-phase filtering (``filtfilt``) would buy nothing: SSI-cov sees only the
  power spectrum, and one filter applied to every channel leaves the phases
  between channels, hence the mode shapes, unchanged; ``filtfilt`` would only
  square the response and double every filter pole.

The modes' own poles remain poles of the filtered signal (the filter's output
is the cascade of vehicle and filter), so a model of sufficient order recovers
their frequencies and damping ratios without bias from the filter;
``tests/test_ssi.py`` checks this on an analytic chain (damping ratios with and
without the band filter agree).

Wheel space (wheel band)
------------------------
Far above the body modes the body is mass-controlled: the four corner
accelerations are those of a rigid body, ``y = G q`` (``G`` the 4 x 3 corner
geometry, ``q`` heave, pitch and roll accelerations), so they span only three
dimensions (the warp pattern ``(1, -1, -1, 1)`` carries sensor noise only) and a
hopping wheel ``i`` shows as column ``i`` of the corner mobility ``G M_b^-1
G^T``. These four wheel templates are strongly non-orthogonal in corner
coordinates (MAC up to 0.55; roll, with the smallest inertia, dominates every
one), and ``G M_b^-1 G^T`` has rank 3, so no exact modal filter ``T^-1 y``
exists. The wheel band is therefore identified in *wheel space*: ``W y = S M_b
G^+ y``, the generalised suspension forces (total force, pitch and roll
moments) with each lever-arm coordinate scaled by its RMS arm (``S``). There
the templates become the cube vertices ``(1, +-1, +-1)`` (pairwise MAC 1/9):
every wheel weighs equally in the SVD of SSI-cov instead of the roll pattern
dominating, the noise-only warp channel is dropped, and poles can be grouped
by the wheel that dominates their shape (:mod:`features.stabilization`). The
identified models are mapped back to the corners (``C -> W^+ C``) so that
shapes and energies stay corner quantities. The linear output map leaves the
poles of the system unchanged.

Block rows and the wheelbase delay
----------------------------------
The rear wheels see the front wheels' road ``tau = wheelbase / speed`` later
(0.25 s at 40 km/h, 0.11 s at 90 km/h for the 2.8 m model). The output
correlations at lags longer than ``tau`` have the exact modal form
``C A^(k-1) G`` of a white-noise-driven system; at shorter lags the delayed
input adds a term that is not a free decay. In the wheel band that term lies in
the cross-correlations of the front and the rear axle forces, which each see
one axle's wheels only: the band sets them to zero before SSI
(:func:`axle_decoupled`, ``decouple_axles``). The body modes move both axles
at once; the body band may skip the first lags instead (``lag_offset_s``; see
:class:`Band`).
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace
from fractions import Fraction
from functools import lru_cache

import numpy as np
from scipy.signal import butter, firwin, kaiserord, resample_poly, sosfilt

from features.errors import IdentificationError
from features.ssi import WEIGHTINGS

ANTI_ALIAS_ATTENUATION_DB = 60.0
"""Stop-band attenuation of the decimation FIR (dB)."""

HIGHPASS_ORDER = 4
"""Order of the Butterworth high-pass (-): 24 dB/octave, poles at zeta 0.38 and 0.92."""


@dataclass(frozen=True)
class BodyGeometry:
    """Rigid-body inertia and corner geometry: wheel-hop templates and wheel space.

    Defaults are the paper's car (the ``paper`` preset of :mod:`generator`,
    ``shared/reference/facts.md``); the templates depend on ratios only and change
    little across passenger cars. Re-exported by :mod:`features.labels`.

    Parameters
    ----------
    sprung_mass_kg : float
        Body mass (kg).
    pitch_inertia_kgm2, roll_inertia_kgm2 : float
        Body moments of inertia (kg m^2).
    cg_to_front_m, cg_to_rear_m : float
        Distances from the centre of gravity to the axles (m).
    half_track_front_m, half_track_rear_m : float
        Half track widths (m).
    """

    sprung_mass_kg: float = 1598.0
    pitch_inertia_kgm2: float = 2200.0
    roll_inertia_kgm2: float = 360.0
    cg_to_front_m: float = 1.4
    cg_to_rear_m: float = 1.4
    half_track_front_m: float = 0.7
    half_track_rear_m: float = 0.7

    @classmethod
    def of(cls, vehicle: object) -> BodyGeometry:
        """The geometry of a vehicle with these fields (a :class:`generator.VehicleParams`)."""
        return cls(**{f.name: getattr(vehicle, f.name) for f in fields(cls)})

    def corner_matrix(self) -> np.ndarray:
        """``G`` (4 x 3, m/m and m/rad): corner heights from heave, pitch and roll."""
        a = (-self.cg_to_front_m, -self.cg_to_front_m, self.cg_to_rear_m, self.cg_to_rear_m)
        b = (
            self.half_track_front_m,
            -self.half_track_front_m,
            self.half_track_rear_m,
            -self.half_track_rear_m,
        )
        return np.column_stack([np.ones(4), a, b])

    def warp(self) -> np.ndarray:
        """The corner pattern a rigid body cannot move in (fl, fr, rl, rr; -).

        ``w = (t_r, -t_r, -t_f, t_f) / t_mean``, orthogonal to every column of
        :meth:`corner_matrix`; ``(1, -1, -1, 1)`` for equal tracks.
        """
        tf, tr = self.half_track_front_m, self.half_track_rear_m
        return np.array([tr, -tr, -tf, tf]) / (0.5 * (tf + tr))

    def _inertia(self) -> np.ndarray:
        return np.array([self.sprung_mass_kg, self.pitch_inertia_kgm2, self.roll_inertia_kgm2])

    def _arm_scale(self) -> np.ndarray:
        g = self.corner_matrix()
        return 1.0 / np.sqrt(np.mean(g**2, axis=0))

    def wheel_templates(self) -> np.ndarray:
        """Corner shapes of the four wheel-hop modes, rows wheel fl ... rr, max entry 1."""
        g = self.corner_matrix()
        mobility = g @ np.diag(1.0 / self._inertia()) @ g.T
        return mobility / np.max(np.abs(mobility), axis=1, keepdims=True)

    def to_wheel_space(self) -> np.ndarray:
        """``W`` (3 x 4): corner accelerations to normalised generalised suspension forces.

        ``W y = S M_b G^+ y`` with ``M_b = diag(m_s, I_pitch, I_roll)`` and ``S`` the
        inverse RMS lever arms, so that the four wheel templates become the rows of
        :meth:`wheel_vertices` (``(1, +-1, +-1)`` for a symmetric car, pairwise MAC
        1/9) instead of corner shapes with MACs up to 0.55.
        """
        return (self._arm_scale() * self._inertia())[:, None] * np.linalg.pinv(self.corner_matrix())

    def from_wheel_space(self) -> np.ndarray:
        """``P`` (4 x 3): the corner accelerations of wheel-space coordinates, ``W P = I``."""
        return self.corner_matrix() / (self._arm_scale() * self._inertia())[None, :]

    def to_axle_space(self) -> np.ndarray:
        """``X`` (3 x 4): corner accelerations to the axle forces ``(F_front, F_rear, M_roll / h)``.

        From the body's equations of motion ``M_b G^+ y = (F, M_pitch, M_roll)``:
        ``F_front = (l_r F - M_pitch) / l``, ``F_rear = (l_f F + M_pitch) / l``
        (``l = l_f + l_r``; each the sum of that axle's two suspension forces, N)
        and the roll moment divided by the mean half track (N). See
        :mod:`features.axle`.
        """
        lf, lr = self.cg_to_front_m, self.cg_to_rear_m
        h = 0.5 * (self.half_track_front_m + self.half_track_rear_m)
        split = np.array([[lr, -1.0, 0.0], [lf, 1.0, 0.0], [0.0, 0.0, (lf + lr) / h]]) / (lf + lr)
        return split @ (self._inertia()[:, None] * np.linalg.pinv(self.corner_matrix()))

    def wheel_vertices(self) -> np.ndarray:
        """The wheel templates in wheel space (4 x 3, rows fl ... rr): ``S G[i]``."""
        return self.corner_matrix() * self._arm_scale()[None, :]


@dataclass(frozen=True)
class Criteria:
    """Tolerances of the stabilization diagram and of the mode selection of a band.

    Used by :func:`features.stabilization.stabilize`; every :class:`Band` carries
    its own. The defaults are far looser than the classic 1 % / 5 % / MAC 0.98 of
    lightly damped structures: for damping ratios of 0.2-0.3 and 1-2 minute
    records the poles of a true mode move by several percent in frequency and by
    tens of percent in damping from one model order to the next, so a strict
    stability test rejects the physical poles together with the spurious ones
    (on 120 s drives of the ``paper`` vehicle the strict test found the wheel
    hop of the rear axle in 45 % of the drives, these tolerances in 75 %;
    ``benchmarks/ssi_accuracy.py``). Stability is then only a coarse consistency
    filter; the selection rests on the clustering and on a cluster's support
    across model orders, which spurious poles, wandering from order to order,
    do not gather.

    Parameters
    ----------
    tol_f : float
        Largest relative frequency difference to a pole of the previous order for
        a pole to be stable (-).
    tol_zeta : float
        Largest relative damping-ratio difference to that pole (-).
    mac_min : float
        Smallest MAC between the pole's shape and the shapes of the previous
        order's poles that satisfy ``tol_f`` and ``tol_zeta`` (the share of the
        shape in their span, so that a near-degenerate pair whose two shapes rotate
        from order to order stays stable) (-).
    zeta_max : float
        Damping-ratio cap of physical poles (-); 0.5 because the car's body and
        wheel-hop modes have damping ratios of 0.21-0.31.
    zeta_min : float
        Damping-ratio floor of physical poles (-): 0 accepts any decaying pole.
    mac_weight : float
        Weight ``w`` of the shape term in the clustering distance (-). 0 clusters
        on frequency alone: the shapes of near-degenerate pairs rotate freely, and
        noisy shapes of heavily damped modes split true clusters.
    cluster_distance : float
        Cut-off of the average-linkage clustering distance
        ``|f_a - f_b| / max(f_a, f_b) + w (1 - MAC)`` (-).
    min_support : float
        Fraction of the band's model orders a group must hold poles from to be
        selected as a mode (-): stable poles for ``grouping="cluster"``, physical
        ones for the pattern groupings.
    """

    tol_f: float = 0.05
    tol_zeta: float = 0.5
    mac_min: float = 0.5
    zeta_max: float = 0.5
    zeta_min: float = 0.0
    mac_weight: float = 0.0
    cluster_distance: float = 0.015
    min_support: float = 0.3


SPACES = ("corner", "wheel", "symmetric", "antisymmetric")
"""Output spaces a band can be identified in (:attr:`Band.space`)."""
SPACE_OUTPUTS = {"wheel": 3, "symmetric": 2, "antisymmetric": 2}
"""Outputs SSI sees in each space other than the corners (rows of :func:`output_maps`'s ``W``)."""
RIGID_BODY_PATTERN_NAMES = ("heave", "pitch", "roll")
"""The rigid-body patterns a body mode can follow (``"warp"`` is no rigid-body motion)."""
ANTISYMMETRIC = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]])
"""``P`` (4 x 2): the corner accelerations (fl, fr, rl, rr) of the front and rear
left-right half-differences ``(a_fl - a_fr) / 2`` and ``(a_rl - a_rr) / 2``. For a
car symmetric left to right these see the roll and none of the heave and pitch,
whatever the road; the corner correlations would also hold the sampling noise
of the cross-correlations between the two groups of modes."""
SYMMETRIC = np.array([[1.0, 0.0], [1.0, 0.0], [0.0, 1.0], [0.0, 1.0]])
"""``P`` (4 x 2): the corner accelerations of the front and rear left-right
half-sums ``(a_fl + a_fr) / 2`` and ``(a_rl + a_rr) / 2``: the heave and pitch,
none of the roll (the counterpart of :data:`ANTISYMMETRIC`)."""


def output_maps(space: str, geometry: BodyGeometry) -> tuple[np.ndarray, np.ndarray] | None:
    """``(W, P)``: corner accelerations to a band's SSI outputs and back (``W P = I``).

    None for ``space="corner"`` (identified as they are).
    """
    if space == "wheel":
        return geometry.to_wheel_space(), geometry.from_wheel_space()
    half = {"symmetric": SYMMETRIC, "antisymmetric": ANTISYMMETRIC}.get(space)
    return None if half is None else (np.linalg.pinv(half), half)


def axle_decoupled(r: np.ndarray, geometry: BodyGeometry) -> np.ndarray:
    """Corner correlations without the cross-correlations of the two axle forces.

    In axle coordinates (:meth:`BodyGeometry.to_axle_space`: ``F_front``,
    ``F_rear``, ``M_roll / h``) each axle force is driven by its own axle's
    wheels only, so under the independent white inputs SSI assumes the two
    would be uncorrelated but for the weak coupling through the body. On a road
    they are not: the rear wheels ride the front wheels' road ``wheelbase /
    speed`` later, and ``E[F_rear(t + k) F_front(t)]`` holds that delayed copy,
    a term that is no free decay. Setting the two cross-correlations to zero at
    every lag leaves the correlations of a car whose axles see independent
    roads. The roll moment keeps both axles' anti-phase hops (a rigid body has
    no fourth coordinate to part them).

    Parameters
    ----------
    r : ndarray, shape (k, 4, 4)
        Output correlations of the corner channels fl, fr, rl, rr.
    geometry : BodyGeometry
        Body inertia and geometry.

    Returns
    -------
    ndarray, shape (k, 4, 4)
        The correlations mapped to axle coordinates, decoupled and mapped back;
        the warp pattern, which no rigid-body motion makes, drops out.
    """
    to_axles = geometry.to_axle_space()
    forces = to_axles @ r @ to_axles.T
    forces[:, 0, 1] = 0.0
    forces[:, 1, 0] = 0.0
    back = np.linalg.pinv(to_axles)
    return back @ forces @ back.T


@dataclass(frozen=True)
class Band:
    """A frequency band identified on its own, with its pre-processing and SSI settings.

    Parameters
    ----------
    name : str
        Short name (``"body"``, ``"wheel"``).
    f_lo_hz, f_hi_hz : float
        Selection window (Hz): only poles with ``f_lo_hz <= f <= f_hi_hz`` can be
        physical modes of this band.
    fs_hz : float
        Sample rate after decimation (Hz).
    lowpass_hz : float
        Pass-band edge of the anti-alias FIR (Hz); its stop band starts at the new
        Nyquist frequency ``fs_hz / 2``.
    highpass_hz : float or None
        Cut-off of the Butterworth high-pass (Hz), or None for none (the record is
        then only detrended).
    block_rows_s : float
        Block-row duration (s): ``round(block_rows_s * fs_hz)`` block rows. SSI-cov
        uses lags up to ``2 * block_rows_s``. Rule: at least about half a period of
        the lowest mode, ``1 / (2 f_min)``, so that the lags span a period, but no
        longer than the time after which the slowest mode's correlation envelope
        ``exp(-zeta 2 pi f_min t)`` drops below the estimation noise of a
        correlation, about ``sqrt(t_c / T)`` for a record of ``T`` seconds and a
        correlation time ``t_c``: a few seconds at 120 s for zeta 0.2-0.3 at 1 Hz.
    lag_offset_s : float
        Lags skipped before the block Toeplitz matrix (s): SSI-cov uses lags
        ``k0 + 1 ... k0 + 2 i - 1`` with ``k0 = round(lag_offset_s * fs_hz)``. The
        matrix is then ``O_i A^k0 C_i``, with the same observability matrix.
    orders : tuple of int
        Model orders (state dimensions) of the stabilization diagram, ascending.
    n_modes : int
        Number of physical modes expected in the band (-); selection keeps at most
        this many, the best supported first.
    criteria : Criteria
        Stabilization and selection tolerances of the band.
    grouping : {"cluster", "rigid_body", "wheel"}
        How poles are grouped into modes: hierarchical clustering of the stable
        poles on frequency and MAC, or (four corner channels only) the physical
        poles by the rigid-body pattern - heave, pitch or roll - or by the wheel
        that dominates each pole's shape (see :func:`features.stabilization.stabilize`).
    space : {"corner", "wheel", "symmetric", "antisymmetric"}
        Outputs SSI sees (four corner channels only; other channel counts are
        identified as they are): the corners themselves; wheel space
        (:meth:`BodyGeometry.to_wheel_space`), the three normalised generalised
        suspension forces; the left-right sums of each axle (:data:`SYMMETRIC`),
        which hold the heave and pitch but none of the roll; or their differences
        (:data:`ANTISYMMETRIC`), which hold the roll but none of the heave and
        pitch. The models are mapped back to the corners (:func:`output_maps`).
    patterns : tuple of str
        Rigid-body patterns (``"heave"``, ``"pitch"``, ``"roll"``) a
        ``grouping="rigid_body"`` band looks for.
    decouple_axles : bool
        Remove the cross-correlations of the front and the rear axle forces from
        the corner correlations before SSI-cov (:func:`axle_decoupled`; four
        corner channels only). SSI-data works on the record itself and
        identifies it as it is.
    weighting : {"none", "cva"}
        Weighting of SSI-cov's Toeplitz matrix (:mod:`features.ssi`): none, or CVA,
        whose weights come from the band's own outputs. SSI-data is unweighted.
    """

    name: str
    f_lo_hz: float
    f_hi_hz: float
    fs_hz: float
    lowpass_hz: float
    highpass_hz: float | None
    block_rows_s: float
    lag_offset_s: float
    orders: tuple[int, ...]
    n_modes: int
    criteria: Criteria = Criteria()
    grouping: str = "cluster"
    space: str = "corner"
    patterns: tuple[str, ...] = RIGID_BODY_PATTERN_NAMES
    decouple_axles: bool = False
    weighting: str = "none"

    def __post_init__(self) -> None:
        if not 0 < self.f_lo_hz < self.f_hi_hz <= self.lowpass_hz < self.fs_hz / 2:
            raise ValueError(
                f"band {self.name!r}: need 0 < f_lo_hz < f_hi_hz <= lowpass_hz < fs_hz / 2"
            )
        if self.highpass_hz is not None and not 0 < self.highpass_hz < self.f_lo_hz:
            raise ValueError(f"band {self.name!r}: need 0 < highpass_hz < f_lo_hz")
        if self.space not in SPACES:
            raise ValueError(f"band {self.name!r}: space must be one of {SPACES}")
        if self.weighting not in WEIGHTINGS:
            raise ValueError(f"band {self.name!r}: weighting must be one of {WEIGHTINGS}")
        if not set(self.patterns) <= set(RIGID_BODY_PATTERN_NAMES):
            raise ValueError(f"band {self.name!r}: patterns must be in {RIGID_BODY_PATTERN_NAMES}")
        if not self.orders or min(self.orders) < 1 or list(self.orders) != sorted(self.orders):
            raise ValueError(f"band {self.name!r}: orders must be positive and ascending")

    def n_outputs(self, n_channels: int) -> int:
        """Outputs SSI sees for a record of ``n_channels``: the space's for the four
        corners (:data:`SPACE_OUTPUTS`), otherwise the channels themselves."""
        return SPACE_OUTPUTS.get(self.space, n_channels) if n_channels == 4 else n_channels

    def block_rows(self) -> int:
        """Number of block rows ``i`` at the band's sample rate (-)."""
        return max(2, round(self.block_rows_s * self.fs_hz))

    def title(self) -> str:
        """``"body band"``, or with its space: ``"body band (antisymmetric space)"``."""
        return f"{self.name} band" + ("" if self.space == "corner" else f" ({self.space} space)")

    def lag_offset(self) -> int:
        """Number of skipped lags ``k0`` at the band's sample rate (-)."""
        return round(self.lag_offset_s * self.fs_hz)


BODY = Band(
    name="body",
    f_lo_hz=0.5,
    f_hi_hz=3.0,
    fs_hz=10.0,
    lowpass_hz=3.5,
    highpass_hz=None,
    block_rows_s=0.8,
    lag_offset_s=0.0,
    orders=tuple(range(2, 15, 2)),
    n_modes=2,
    criteria=Criteria(cluster_distance=0.05, min_support=0.2),
    grouping="rigid_body",
    patterns=("heave", "pitch"),
    space="symmetric",
)
"""Bounce and pitch of a passenger car, 0.5-3 Hz, from the left-right sums of each
axle (:data:`SYMMETRIC`; the roll comes from :data:`ROLL`, the same signal seen
through the differences).

Decimated to 10 Hz (FIR pass band to 3.5 Hz, stop band from 5 Hz, so the
wheel hop near 11 Hz cannot alias into the band). Block rows 0.8 s (8 rows):
the lags reach 1.6 s, about 1.7 periods of bounce, by which time the
correlations of the zeta 0.2-0.3 body modes have sunk to the estimation noise
of a 120 s record (about 3 % of ``R_0`` per lag); longer block rows only add
noise (2 s broke every open tool tried; 1.0 s and 0.6 s were worse here too).

Why the sums: in the corner channels the bounce (1.09 Hz) and pitch (1.31 Hz)
overlap the roll (1.63 Hz), and their shapes took up some of it (even on 1,200 s
drives the corner-space bounce shape was left-right lopsided by 10-20 %). The
sums hold no roll for a car symmetric left to right, whatever the road, so the
two modes are identified from the two signals that carry them. On 100 drives of
120 s (``benchmarks/ssi_accuracy.py``) this took the median bounce frequency
error from 2.8 to 2.6 %, the pitch's from 4.9 to 3.8 %, the pitch damping error
from 15 to 13 % and the MAC of bounce and pitch from 0.940 / 0.954 to
0.946 / 0.969; at 60 s the pitch's errors fell from 5.5 to 4.1 % and 33 to 25 %.
The price: the identified bounce and pitch shapes are left-right symmetric by
construction, so a deflated tyre's shape asymmetry in these modes (the
front-left share of the bounce shape rises 1.4 % per 10 % deflation, against a
scatter of about 0.09 in SSI's estimate of it) is not seen; the wheel band
carries it.

No lags are skipped: skipping the first (0.1 s) lowered the bounce frequency
error further but raised the pitch's, and in the corner channels the ``G`` it
then needs from a least-squares fit made the bounce energy share, the paper's
fault signal, noisier (it rose with a 40 % front-left deflation in 80 % of 30
paired drives instead of 97 %).
Orders 2-14: two modes need 4 states, the rest models the wheelbase delay and
the wheel-hop skirt; the Toeplitz matrix (16 x 16) allows up to 14. The
selection window ends at 3 Hz, below the FIR edge. Poles are grouped by their
heave or pitch pattern; a mode needs poles from 2 of the 7 orders
(``min_support=0.2``): at 0.3 (3 orders) the bounce of 30 s drives merged into
the pitch more often and was found in 88 % of them instead of 96 %.
"""

WHEEL = Band(
    name="wheel",
    f_lo_hz=6.0,
    f_hi_hz=20.0,
    fs_hz=200.0,
    lowpass_hz=40.0,
    highpass_hz=4.0,
    block_rows_s=0.12,
    lag_offset_s=0.0,
    orders=tuple(range(8, 61, 4)),
    n_modes=4,
    criteria=Criteria(min_support=0.2, zeta_min=0.1),
    grouping="wheel",
    space="wheel",
    decouple_axles=True,
)
"""Wheel-hop modes of a passenger car, 6-20 Hz.

Kept at 200 Hz (a 200 Hz record is not resampled), high-passed at 4 Hz
(Butterworth, order 4: the body modes lose about 45 dB, the filter's poles sit
at 4 Hz, outside the 6-20 Hz window). Block rows 0.12 s (24 rows): the
wheel-hop correlations (zeta about 0.25 at 11 Hz) are gone after about 0.15 s,
and the lags stay below the 0.25 s wheelbase delay at 40 km/h. Orders 8-60 in
steps of 4: two near-degenerate pairs need 8 states; the delayed rear input
needs many more (with exact correlations the pairs converge from about order 30).

Identified in wheel space (``space="wheel"``, :meth:`BodyGeometry.to_wheel_space`)
and grouped by wheel (``grouping="wheel"``): see the module docstring.

The axles are decoupled (``decouple_axles=True``, :func:`axle_decoupled`): the
cross-correlations of the front and rear axle forces, which hold the rear
wheels' delayed copy of the front road, are set to zero before SSI-cov. Without
it the healthy front and rear hops (10.7 and 11.4 Hz, within each other's
half-power bandwidth) mixed in the identified shapes, and in a third of the
drives a rear label sat on poles at the front's frequency. On 100 drives of
120 s (``benchmarks/ssi_accuracy.py``) wheel_fl ... rr went from found in 94 /
90 / 100 / 100 % with median frequency errors of 1.1 / 1.4 / 2.8 / 2.1 % to 97 /
96 / 100 / 100 % within 1.1 / 1.0 / 1.0 / 0.9 % (99 / 100 / 97 / 100 % within
1.1 / 1.0 / 1.1 / 1.1 % on the held-out seeds 100-199); at 90 km/h, where the
delay (0.11 s) lies inside the wheel hop's correlation time, from 25 / 25 /
100 / 100 % within 8 / 10 / 11 / 11 % to 96-100 % within 1.0-1.3 %. A deflated
wheel is found and lowered more often (``benchmarks/wheel_detection.py --seeds
60 --speeds 40``, 60 s: found in 98 / 94 % of the drives at 20 / 40 %
deflation, lowered below 0.95 x healthy in 53 / 76 %, against 91 / 90 % and 28 /
67 %). The identified shapes of a healthy car's wheel modes match the model's
wheel-localised ones less well (MAC 0.72 / 0.77 / 0.54 / 0.54 against 0.88 /
0.84 / 0.67 / 0.60): the two hops of a healthy axle coincide, so any
combination of them is a mode, and the model's basis is one choice of many.

A wheel's
mode needs poles from 20 % of the orders (``min_support=0.2``): a deflated
wheel's mode, split from its partner, is supported by fewer orders than the
healthy pairs (on 60 s, 40 km/h drives with a 40 % deflation and 1 % noise,
0.3 found the deflated wheel in 80 % of the drives, 0.2 in 90 %;
``benchmarks/wheel_detection.py --seeds 60 --speeds 40 --noise 0.01 --deflations 40``).
Poles damped less than ``zeta_min = 0.1`` are not physical here: the car's wheel
hops are damped 0.24-0.28 (more when a tyre deflates), while a narrow feature
of a road's input makes a lightly damped pole that output-only SSI cannot tell
from a mode (before the axle decoupling, zeta 0.04 at 19.3 Hz, stable over 10
orders, in two of the 20 healthy drives of the default study, where it was
labelled ``wheel_fl``; ``tests/test_ssi.py`` adds such a feature to a drive).
With the decoupling the floor costs 1-2 % of the front wheels' detections (found
in 97 / 96 % of 100 drives of 120 s instead of 99 / 97 %) and brings the rear
ones closer (at 120 s the rear right 0.90 % off instead of 1.02 %, at 60 s the
rear pair 1.25 / 1.35 % instead of 1.38 / 1.39 %).
"""

ROLL = replace(
    BODY,
    lag_offset_s=0.2,
    orders=tuple(range(2, 15, 2)),
    n_modes=1,
    criteria=Criteria(cluster_distance=0.05),
    space="antisymmetric",
    patterns=("roll",),
)
"""The roll mode, from the body band's signal seen through its left-right
differences (:data:`ANTISYMMETRIC`), orders 2-14 like :data:`BODY`.

In the corner channels the roll (1.6 Hz, zeta 0.31 on the paper's car) lies in
the skirts of the stronger bounce and pitch; at 40 km/h the left and right
tracks are still largely coherent there, so the roll is weakly excited, and
corner-space SSI found it in 70-75 % of 120 s drives (MAC 0.85). The
differences hold no heave or pitch: on 40 drives of 120 s the roll was found in
all of them, with the same frequency error (8.0 % median against 8.7 %) and a
smaller damping error (27 % against 38 %). Its band name is ``body``: its
mode is a body mode.

The first two lags (0.2 s) are skipped: the left-right difference of the road
heights is itself a coloured input. With the simulator's coherence
``1 / (1 + (n B / 0.25)^2)`` (``n`` cycles/m, ``B`` the track) it is a
first-order process with its corner at ``0.25 v / B``, 2.0 Hz at 40 km/h, next
to the roll (correlation time 0.08 s), so the first lags hold the input's own
decay on top of the roll's, and the roll came out too lightly damped.
Skipping them took the median damping error of 120 s drives from 28 to 17 %
(seeds 0-99; 32 to 19 % on seeds 100-199, 27 to 14 % without sensor noise) and
the frequency error from 6.1 to 3.6 %; at 0.3 s the roll is lost in 4 % of the
drives. It is a trade tuned for road inputs: with four independent white
inputs the offset leaves 600 s drives' roll damping 17 % low instead of 2 %, a
finite-record bias (+0.2 % at 2,400 s).

Unweighted, although CVA weighting (``weighting="cva"``, :mod:`features.ssi`)
scatters less on one mode with the bounce's pole alone under white noise
(``benchmarks/ssi_efficiency.py``: 1.9 % median frequency error at 120 s against
2.7 %, 1.1 % for an efficient estimator): on the road it helps the roll only
near 40 km/h. Median roll frequency / damping errors of 100 drives of 120 s
(the full pipeline), unweighted 0.8 s block rows against CVA with 1.0 s (10
rows, orders 2-18), the best weighted setting at 40 km/h: 20 km/h 8.3 / 37 %
against 8.5 / 32 %; 40 km/h 3.6 / 17 % against 2.7 / 15 % (seeds 100-199: 5.1 /
19 % against 3.1 / 13 %); 60 km/h 2.5 / 10 % against 2.9 / 7 %; 90 km/h 2.4 /
11 % against 5.0 / 9 %; 120 km/h 2.7 / 10 % against 4.0 / 9 %. With CVA and
the same 0.8 s block rows: 3.3 % at 40 km/h, 4.7 % at 90 km/h. A fleet drives
at every speed, so the band stays unweighted. CVA on :data:`BODY` lost too
(40 km/h: bounce 2.8 %, pitch 4.7 % against 2.6 and 3.8 %)."""

DEFAULT_BANDS: tuple[Band, ...] = (BODY, ROLL, WHEEL)


def remove_trend(acc: np.ndarray) -> np.ndarray:
    """Remove the least-squares straight line from every channel.

    Parameters
    ----------
    acc : ndarray, shape (n, l)
        Accelerations (m/s^2), one column per channel.

    Returns
    -------
    ndarray, shape (n, l)
        Detrended accelerations (m/s^2), float64.
    """
    acc = np.asarray(acc, dtype=float)
    t = np.arange(acc.shape[0]) - (acc.shape[0] - 1) / 2.0
    centred = acc - acc.mean(axis=0)
    slope = (t @ centred) / max(float(t @ t), np.finfo(float).tiny)
    return centred - np.outer(t, slope)


AC_FLOOR = 0.2
""":func:`undo_ac_coupling` is zero below ``AC_FLOOR * corner_hz`` and fades in up to
twice that (-)."""


def undo_ac_coupling(acc: np.ndarray, fs_hz: float, corner_hz: float) -> np.ndarray:
    """Divide a first-order AC coupling out of a record: the response of flat sensors.

    AC-coupled (e.g. piezoelectric) accelerometers measure ``H(f) = (j f / f_c) /
    (1 + j f / f_c)`` times the acceleration (:class:`generator.SensorSpec`), which
    near ``f_c = 0.5`` Hz lowers and advances the body modes. The record's spectrum
    is multiplied by ``1 / H = 1 + f_c / (j f)`` down to ``2 AC_FLOOR f_c`` (0.2 Hz
    for 0.5 Hz sensors), then faded to zero by a raised cosine over the octave below:
    there the inverse's gain ``sqrt(1 + (f_c / f)^2)`` (5 at ``f_c / 5``) would lift
    drift and the leakage of the record's ends, and a car's body accelerations hold
    almost nothing. The record is detrended first and treated as one period (FFT).

    Parameters
    ----------
    acc : ndarray, shape (n, l)
        Accelerations measured by the AC-coupled sensors (m/s^2).
    fs_hz : float
        Sample rate (Hz).
    corner_hz : float
        The sensors' corner frequency ``f_c`` (Hz), positive and below ``fs_hz / 2``.

    Returns
    -------
    ndarray, shape (n, l)
        Accelerations as flat sensors would have measured them above ``2 AC_FLOOR
        f_c`` (m/s^2), float64.
    """
    if not (np.isfinite(corner_hz) and 0 < corner_hz < fs_hz / 2):
        raise IdentificationError(
            f"the sensors' AC-coupling corner must lie in (0, fs / 2) = (0, {fs_hz / 2:g}) Hz, "
            f"got {corner_hz}"
        )
    acc = remove_trend(acc)
    f = np.fft.rfftfreq(acc.shape[0], 1.0 / fs_hz)
    floor = AC_FLOOR * corner_hz
    fade = 0.5 - 0.5 * np.cos(np.pi * np.clip(f / floor - 1.0, 0.0, 1.0))
    inverse = np.zeros(f.size, complex)
    inverse[1:] = (1.0 + corner_hz / (1j * f[1:])) * fade[1:]
    return np.fft.irfft(np.fft.rfft(acc, axis=0) * inverse[:, None], n=acc.shape[0], axis=0)


def rational_ratio(ratio: float, max_denominator: int, rtol: float) -> Fraction | None:
    """The fraction nearest ``ratio`` with a denominator of at most ``max_denominator``,
    or None if it is not positive or more than ``rtol`` (relative) off ``ratio``."""
    fraction = Fraction(ratio).limit_denominator(max_denominator)
    if fraction <= 0 or abs(float(fraction) / ratio - 1) > rtol:
        return None
    return fraction


def resampling_ratio(fs_in_hz: float, fs_out_hz: float) -> tuple[int, int]:
    """Integers ``(up, down)`` with ``fs_in_hz * up / down == fs_out_hz``.

    Raises
    ------
    IdentificationError
        If the ratio is not a fraction with a denominator of at most 1000.
    """
    ratio = rational_ratio(fs_out_hz / fs_in_hz, 1000, rtol=1e-9)
    if ratio is None:
        raise IdentificationError(
            f"cannot resample {fs_in_hz} Hz to {fs_out_hz} Hz by a rational factor; "
            "resample the record to a round sample rate (e.g. 200 Hz) first"
        )
    return ratio.numerator, ratio.denominator


def rate_fits_bands(fs_hz: float, bands: tuple[Band, ...] = DEFAULT_BANDS) -> bool:
    """Whether :func:`band_signal` can bring a record at ``fs_hz`` (Hz) to the rate of
    every one of ``bands`` (:func:`resampling_ratio`)."""
    try:
        for band in bands:
            resampling_ratio(fs_hz, band.fs_hz)
    except IdentificationError:
        return False
    return True


def anti_alias_fir(fs_in_hz: float, band: Band) -> np.ndarray:
    """Kaiser-window FIR low-pass used by :func:`band_signal` at the upsampled rate.

    Pass band up to ``band.lowpass_hz``, stop band (``ANTI_ALIAS_ATTENUATION_DB``)
    from ``min(band.fs_hz, fs_in_hz) / 2``.

    Returns
    -------
    ndarray
        Odd-length, symmetric (linear-phase) taps of unit gain at DC;
        :func:`scipy.signal.resample_poly` multiplies them by ``up`` itself, which
        makes up for the zeros it inserts.
    """
    up, _ = resampling_ratio(fs_in_hz, band.fs_hz)
    fs_work = fs_in_hz * up
    stop_hz = min(band.fs_hz, fs_in_hz) / 2
    width = (stop_hz - band.lowpass_hz) / (fs_work / 2)
    numtaps, beta = kaiserord(ANTI_ALIAS_ATTENUATION_DB, width)
    numtaps |= 1
    cutoff = (band.lowpass_hz + stop_hz) / 2
    return firwin(numtaps, cutoff, window=("kaiser", beta), fs=fs_work)


@lru_cache(maxsize=32)
def _filters(fs_hz: float, band: Band) -> tuple[np.ndarray | None, np.ndarray | None]:
    """The band's anti-alias taps and high-pass sections (None where not needed), designed once."""
    fir = None if resampling_ratio(fs_hz, band.fs_hz) == (1, 1) else anti_alias_fir(fs_hz, band)
    sos = None
    if band.highpass_hz is not None:
        sos = butter(
            HIGHPASS_ORDER, band.highpass_hz, btype="highpass", fs=band.fs_hz, output="sos"
        )
    return fir, sos


def band_signal(acc: np.ndarray, fs_hz: float, band: Band) -> np.ndarray:
    """Band-limit and resample a detrended record for one band.

    Parameters
    ----------
    acc : ndarray, shape (n, l)
        Detrended accelerations (m/s^2) sampled at ``fs_hz``.
    fs_hz : float
        Sample rate of ``acc`` (Hz).
    band : Band
        The band; its ``lowpass_hz`` must lie below the Nyquist frequency of ``fs_hz``.

    Returns
    -------
    ndarray, shape (m, l)
        The band signal (m/s^2) at ``band.fs_hz``, zero mean.

    Raises
    ------
    IdentificationError
        If ``fs_hz`` is too low to hold the band.
    """
    if band.lowpass_hz >= fs_hz / 2:
        raise IdentificationError(
            f"band {band.name!r} needs content up to {band.lowpass_hz} Hz, but the record's "
            f"Nyquist frequency is {fs_hz / 2} Hz: sample at more than {2 * band.lowpass_hz} Hz "
            "or drop that band"
        )
    up, down = resampling_ratio(fs_hz, band.fs_hz)
    fir, sos = _filters(fs_hz, band)
    y = acc
    if (up, down) != (1, 1):
        y = resample_poly(acc, up, down, axis=0, window=fir)
    if sos is not None:
        y = sosfilt(sos, y, axis=0)
    return y - y.mean(axis=0)
