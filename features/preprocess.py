"""Detrending, frequency bands and per-band pre-processing for SSI.

The body modes (bounce, pitch, roll: 1.09-1.63 Hz, damping ratios 0.21-0.31)
and the wheel-hop modes (10.7-11.4 Hz, damping ratios 0.23-0.26) of the
``paper`` vehicle (``shared/reference/facts.md``) are identified separately,
each band with its own filter, sample rate and block rows: in a single
identification over 0-20 Hz the body modes carry most of the correlation energy
and the fast-decaying wheel-hop correlations (gone after about 0.07 s) are lost.

Any filter in front of SSI becomes part of the identified system: the anti-alias
FIR has no poles but ``z = 0`` and the wheel band's Butterworth high-pass puts its
poles at its cut-off, below the selection window, so neither makes a mode. The
wheel band is identified in *wheel space*, the generalised suspension forces, where
the four wheels' templates are nearly orthogonal (:meth:`BodyGeometry.to_wheel_space`),
with the front and rear axles' cross-correlations removed (:func:`axle_decoupled`),
which hold the rear wheels' delayed copy of the front road. The reasoning in full:
``docs/identification.md``, "Pre-processing".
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
    sensor_dx_m, sensor_dy_m : 4-tuple of float
        Where the four accelerometers sit, fl, fr, rl, rr: forward of and inboard
        of their wheel centre (m); zero (the default) puts them on the corners.
        Any four positions not on one line will do: the records are mapped to the
        corners by the rigid body's motion (:meth:`sensor_to_corners`) after the
        gains are estimated from the rigid-body constraint at the sensors
        (:meth:`rigid_constraint`).
    """

    sprung_mass_kg: float = 1598.0
    pitch_inertia_kgm2: float = 2200.0
    roll_inertia_kgm2: float = 360.0
    cg_to_front_m: float = 1.4
    cg_to_rear_m: float = 1.4
    half_track_front_m: float = 0.7
    half_track_rear_m: float = 0.7
    sensor_dx_m: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    sensor_dy_m: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        offsets = np.array([self.sensor_dx_m, self.sensor_dy_m], dtype=float)
        if offsets.shape != (2, 4) or not np.all(np.isfinite(offsets)):
            raise IdentificationError(
                "sensor positions need 4 finite forward and 4 inboard offsets (m), got "
                f"{self.sensor_dx_m} and {self.sensor_dy_m}"
            )
        if np.linalg.matrix_rank(self.sensor_matrix(), tol=1e-6) < 3:
            raise IdentificationError(
                "the four sensors lie on one line: their records cannot separate heave, "
                "pitch and roll"
            )

    @classmethod
    def of(cls, vehicle: object) -> BodyGeometry:
        """The geometry of a vehicle (:class:`generator.VehicleParams`), sensors on its corners."""
        return cls(
            **{f.name: getattr(vehicle, f.name) for f in fields(cls) if hasattr(vehicle, f.name)}
        )

    @property
    def sensors_on_corners(self) -> bool:
        """Whether the sensors sit on the wheel centres' corners."""
        return not any(self.sensor_dx_m) and not any(self.sensor_dy_m)

    def sensor_matrix(self) -> np.ndarray:
        """Like :meth:`corner_matrix`, at the sensors: their heights from heave, pitch, roll."""
        g = self.corner_matrix()
        g[:, 1] -= np.asarray(self.sensor_dx_m, dtype=float)
        g[:, 2] -= np.sign(g[:, 2]) * np.asarray(self.sensor_dy_m, dtype=float)
        return g

    def sensor_to_corners(self) -> np.ndarray:
        """``T`` (4 x 4): the corners' accelerations from the sensors'.

        The rigid-body part moves by ``G pinv(G_s)`` (:meth:`corner_matrix`,
        :meth:`sensor_matrix`); the one pattern a rigid body cannot make (noise,
        body flexure) is carried from the sensors' to the corners' (:meth:`warp`),
        unit vector to unit vector, so that ``T`` is invertible and the identity
        for sensors on the corners.
        """
        to_corners = self.corner_matrix() @ np.linalg.pinv(self.sensor_matrix())
        warp, constraint = self.warp(), self.rigid_constraint()
        unit = np.outer(warp / np.linalg.norm(warp), constraint / np.linalg.norm(constraint))
        return to_corners + unit

    def rigid_constraint(self) -> np.ndarray:
        """The sensor pattern a rigid body cannot move in: :meth:`warp` on the corners.

        Elsewhere the null vector of :meth:`sensor_matrix`'s transpose, signed and
        scaled like :meth:`warp` (its first entry positive, mean magnitude 1).
        """
        if self.sensors_on_corners:
            return self.warp()
        null = np.linalg.svd(self.sensor_matrix().T)[2][-1]
        return null * np.sign(null[0]) / np.mean(np.abs(null))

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
axle (:data:`SYMMETRIC`; the roll comes from :data:`ROLL`).

Decimated to 10 Hz (FIR pass band to 3.5 Hz, stop band from 5 Hz, so the wheel hop
near 11 Hz cannot alias into the band). Block rows 0.8 s: the lags reach 1.6 s,
about 1.7 bounce periods, by which time the correlations of the zeta 0.2-0.3 body
modes have sunk to the estimation noise of a 120 s record. The sums hold no roll
for a car symmetric left to right, so the two modes are identified from the two
signals that carry them. Orders 2-14: two modes need 4 states, the rest models the
wheelbase delay and the wheel-hop skirt. A mode needs poles from 2 of the 7 orders
(``min_support=0.2``). How each setting was measured: ``docs/ssi-accuracy.md``.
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

Kept at 200 Hz, high-passed at 4 Hz (Butterworth, order 4: the body modes lose
about 45 dB, the filter's poles sit at 4 Hz, outside the window). Block rows 0.12 s:
the wheel-hop correlations (zeta about 0.25 at 11 Hz) are gone after about 0.15 s,
and the lags stay below the 0.25 s wheelbase delay at 40 km/h. Orders 8-60 in steps
of 4: two near-degenerate pairs need 8 states, the delayed rear input many more.
Identified in wheel space and grouped by wheel (module docstring), with the axles
decoupled (:func:`axle_decoupled`) so that the rear wheels' delayed copy of the
front road does not mix the front and rear hops. A wheel's mode needs poles from
20 % of the orders; poles damped less than ``zeta_min = 0.1`` are no wheel hop (the
car's are damped 0.24-0.28) but narrow features of the road. How each setting was
measured: ``docs/ssi-accuracy.md``.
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
differences (:data:`ANTISYMMETRIC`), orders 2-14 like :data:`BODY`; its band name is
``body``, as its mode is a body mode.

The differences hold no heave or pitch. The first two lags (0.2 s) are skipped: the
left-right difference of the road heights is itself a coloured input (a first-order
process with its corner near the roll at 40 km/h), whose own decay fills the first
lags. Unweighted (CVA helps the roll only near 40 km/h). How each setting was
measured, and what the lag offset costs under other inputs: ``docs/ssi-accuracy.md``."""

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
