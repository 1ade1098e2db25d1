"""Stabilization diagram, spurious-pole rejection and automatic mode selection.

Per band, the poles of all model orders of an :class:`~features.ssi.SsiResult`
go through three steps:

1. **Physical filter**: one pole per complex-conjugate pair is kept (``Im(mu) >
   0``; real eigenvalues of ``A`` have no conjugate and are dropped) if its
   damping ratio lies in ``(zeta_min, zeta_max]`` (``zeta_min`` is 0, 0.1 for the
   wheel band) and its frequency in the band's selection window.
   ``zeta_max = 0.5`` (not the usual 0.15-0.2) because the car's body modes have
   damping ratios 0.21-0.31.
2. **Stability**: a pole is stable if a pole of the previous order agrees
   within the tolerances of :class:`Criteria` in frequency, damping ratio and
   MAC.
3. **Grouping**, by the band's ``grouping``. ``"cluster"`` (the axle forces):
   stable poles of all orders are grouped by hierarchical clustering (average
   linkage) on ``d = |f_a - f_b| / max(f_a, f_b) + w (1 - MAC(a, b))``.
   ``"rigid_body"`` and ``"wheel"`` (the body and wheel bands) group the
   *physical* poles by the pattern that dominates their shape and then by
   frequency density (:func:`_pattern_groups`): the heavily damped modes' poles
   wander too much from one order to the next to pass the stability check
   reliably, so there the stability flags only draw the diagram. A group is a
   mode if it holds poles from enough orders (at most ``band.n_modes`` groups,
   the best supported). The mode's frequency and damping ratio are the medians
   of its poles, its shape the mean of its poles' phase-aligned shapes.

:func:`features.plots.plot_stabilization` draws the diagram of every band over
the power spectral density of the band signal.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from scipy.cluster.hierarchy import fcluster, linkage
from scipy.spatial.distance import squareform

from features.preprocess import RIGID_BODY_PATTERN_NAMES, Band, BodyGeometry, Criteria
from features.ssi import SsiResult


@dataclass(frozen=True)
class Mode:
    """A physical mode selected from a stabilization diagram.

    Attributes
    ----------
    band : str
        Name of the band it was found in.
    f_hz : float
        Natural frequency ``|lambda| / (2 pi)``, median over the cluster (Hz).
    zeta : float
        Damping ratio ``-Re(lambda) / |lambda|``, median over the cluster (-).
    shape : ndarray, shape (l,)
        Complex mode shape at the channels, largest-modulus entry 1 (-).
    n_poles : int
        Number of poles in the group (-): stable poles for ``grouping="cluster"``,
        physical ones (one per order) for the pattern groupings.
    f_spread_hz : float
        Standard deviation of the cluster's frequencies (Hz).
    zeta_spread : float
        Standard deviation of the cluster's damping ratios (-).
    order : int
        Model order of the cluster's pole nearest to the medians (-).
    index : int
        Index of that pole in ``models[...].mu`` of that order, so that its
        ``(A, C, G)`` and eigenvector can be used for modal energy.
    f_std_hz, zeta_std : float
        Standard deviations of the frequency (Hz) and damping ratio (-) estimates
        (:func:`features.uncertainty.with_uncertainty`); NaN when not asked for.
    """

    band: str
    f_hz: float
    zeta: float
    shape: np.ndarray
    n_poles: int
    f_spread_hz: float
    zeta_spread: float
    order: int
    index: int
    f_std_hz: float = float("nan")
    zeta_std: float = float("nan")


@dataclass(frozen=True)
class Stabilization:
    """Stabilization diagram of one band and the modes selected from it.

    Attributes
    ----------
    band : Band
        The band.
    criteria : Criteria
        Tolerances used.
    order, index : ndarray of int, shape (k,)
        Model order of each pole with ``Im(mu) > 0`` and its index in that model.
    f_hz, zeta : ndarray, shape (k,)
        Frequency (Hz) and damping ratio (-) of each pole.
    shapes : ndarray, shape (k, l), complex
        Shape of each pole at the band's output channels (largest entry 1).
    physical : ndarray of bool, shape (k,)
        Passed the physical filter.
    members : tuple of ndarray of int
        Per selected mode, the poles (indices into the arrays above) it was
        estimated from. The wheel band's groups may share poles
        (:func:`_wheel_groups`); the other groupings' do not.
    modes : tuple of Mode
        Selected modes, ascending in frequency.
    """

    band: Band
    criteria: Criteria
    order: np.ndarray
    index: np.ndarray
    f_hz: np.ndarray
    zeta: np.ndarray
    shapes: np.ndarray
    physical: np.ndarray
    members: tuple[np.ndarray, ...]
    modes: tuple[Mode, ...]

    @cached_property
    def stable(self) -> np.ndarray:
        """Physical and stable (:func:`_stable_flags`), bool, shape (k,).

        Computed when first asked for: only the ``"cluster"`` grouping selects
        from it, the pattern groupings use it to draw the diagram only.
        """
        return _stable_flags(
            self.order, self.f_hz, self.zeta, self.shapes, self.physical, self.criteria
        )


def mac(a: np.ndarray, b: np.ndarray) -> np.ndarray | float:
    """Modal assurance criterion of complex mode shapes.

    ``MAC(a, b) = |a^H b|^2 / ((a^H a) (b^H b))``, 1 for collinear shapes (any
    complex scale), 0 for orthogonal ones.

    Parameters
    ----------
    a : ndarray, shape (l,) or (k, l)
        Shape(s), one per row.
    b : ndarray, shape (l,) or (m, l)
        Shape(s), one per row.

    Returns
    -------
    float or ndarray, shape (k, m)
        A float for two vectors, otherwise the matrix of all pairs (-).
    """
    a2, b2 = np.atleast_2d(a), np.atleast_2d(b)
    num = np.abs(a2.conj() @ b2.T) ** 2
    den = np.outer(np.sum(np.abs(a2) ** 2, axis=1), np.sum(np.abs(b2) ** 2, axis=1))
    out = num / np.where(den == 0, 1.0, den)
    return float(out[0, 0]) if np.ndim(a) == 1 and np.ndim(b) == 1 else out


def median(values: np.ndarray) -> np.ndarray:
    """``numpy.median(values, axis=0)``, bit for bit, by a full sort.

    The groups of a stabilization diagram hold a handful of poles, and
    ``numpy.median``'s fixed cost (about 30 us a call, against 5 us for this)
    made up 8 % of a 60 s record's features. NaN anywhere gives NaN, as there.
    """
    ordered = np.sort(values, axis=0)
    k = ordered.shape[0] // 2
    middle = ordered[k] if ordered.shape[0] % 2 else (ordered[k - 1] + ordered[k]) / 2
    return np.where(np.isnan(ordered[-1]), np.nan, middle)


def _pole_table(ssi: SsiResult) -> tuple[np.ndarray, ...]:
    order, index, f_hz, zeta, shapes = [], [], [], [], []
    for model in ssi.models:
        keep = np.flatnonzero(model.mu.imag > 0)
        order.append(np.full(keep.size, model.order))
        index.append(keep)
        f_hz.append(model.f_hz[keep])
        zeta.append(model.zeta[keep])
        shapes.append(model.shapes[:, keep].T)
    n_ch = ssi.r0.shape[0]
    return (
        np.concatenate(order),
        np.concatenate(index),
        np.concatenate(f_hz),
        np.concatenate(zeta),
        np.concatenate(shapes) if shapes else np.empty((0, n_ch), complex),
    )


def span_mac(shape: np.ndarray, basis: np.ndarray) -> np.ndarray | float:
    """Share of a shape's squared norm in the span of other shapes (-).

    Equals :func:`mac` for a single basis vector; for the two shapes of a
    near-degenerate pair (e.g. the in-phase and anti-phase wheel hop of one axle),
    whose individual shapes rotate freely within their plane from one model
    order to the next, it is 1 for any shape in that plane. Computed as
    ``g^H W^+ g / (s^H s)`` with ``g = B^* s`` and the Gram matrix ``W = B^* B^T``,
    so zero rows of ``basis`` add nothing: batches of different basis sizes are
    padded with zeros.

    Parameters
    ----------
    shape : ndarray, shape (..., l)
        The shape(s).
    basis : ndarray, shape (..., k, l)
        Spanning shapes, one per row, for each shape; all-zero rows are ignored.

    Returns
    -------
    float or ndarray, shape (...)
        A float for a single shape.
    """
    shape, basis = np.asarray(shape), np.asarray(basis)
    g = np.einsum("...kl,...l->...k", basis.conj(), shape)
    gram = basis.conj() @ np.swapaxes(basis, -1, -2)
    inside = np.einsum("...k,...kj,...j->...", g.conj(), np.linalg.pinv(gram, hermitian=True), g)
    share = inside.real / np.sum(np.abs(shape) ** 2, axis=-1)
    return float(share) if shape.ndim == 1 else share


def _stable_flags(
    order: np.ndarray,
    f_hz: np.ndarray,
    zeta: np.ndarray,
    shapes: np.ndarray,
    physical: np.ndarray,
    criteria: Criteria,
) -> np.ndarray:
    """A physical pole is stable if the span MAC with its neighbours of the previous order
    (poles within ``tol_f`` and ``tol_zeta``) reaches ``mac_min``; one batch per band."""
    current, neighbours = [], []
    for prev, cur in itertools.pairwise(np.unique(order)):
        p = np.flatnonzero((order == prev) & physical)
        c = np.flatnonzero((order == cur) & physical)
        near = (np.abs(f_hz[p][None, :] / f_hz[c][:, None] - 1) <= criteria.tol_f) & (
            np.abs(zeta[p][None, :] / zeta[c][:, None] - 1) <= criteria.tol_zeta
        )
        for row in np.flatnonzero(near.any(axis=1)):
            current.append(c[row])
            neighbours.append(p[near[row]])
    stable = np.zeros(order.size, dtype=bool)
    if current:
        basis = np.zeros((len(current), max(map(len, neighbours)), shapes.shape[1]), complex)
        for row, members in enumerate(neighbours):
            basis[row, : members.size] = shapes[members]
        stable[current] = span_mac(shapes[current], basis) >= criteria.mac_min
    return stable


def _aligned_mean_shape(shapes: np.ndarray, reference: np.ndarray) -> np.ndarray:
    scale = shapes.conj() @ reference
    aligned = shapes * (scale / np.where(scale == 0, 1.0, np.abs(scale)))[:, None]
    mean = aligned.mean(axis=0)
    return mean / mean[np.argmax(np.abs(mean))]


def _clusters(f_hz: np.ndarray, shapes: np.ndarray, criteria: Criteria) -> np.ndarray:
    if f_hz.size < 2:
        return np.zeros(f_hz.size, dtype=int)
    dist = np.abs(np.subtract.outer(f_hz, f_hz)) / np.maximum.outer(f_hz, f_hz)
    dist += criteria.mac_weight * (1.0 - mac(shapes, shapes))
    np.fill_diagonal(dist, 0.0)
    tree = linkage(squareform(np.clip(dist, 0.0, None), checks=False), method="average")
    return fcluster(tree, t=criteria.cluster_distance, criterion="distance") - 1


def _mode_of(
    members: np.ndarray,
    band: Band,
    order: np.ndarray,
    index: np.ndarray,
    f_hz: np.ndarray,
    zeta: np.ndarray,
    shapes: np.ndarray,
) -> Mode:
    f_med, z_med = float(median(f_hz[members])), float(median(zeta[members]))
    nearest = members[
        np.argmin(np.abs(f_hz[members] / f_med - 1) + np.abs(zeta[members] / z_med - 1))
    ]
    return Mode(
        band=band.name,
        f_hz=f_med,
        zeta=z_med,
        shape=_aligned_mean_shape(shapes[members], shapes[nearest]),
        n_poles=int(members.size),
        f_spread_hz=float(np.std(f_hz[members])),
        zeta_spread=float(np.std(zeta[members])),
        order=int(order[nearest]),
        index=int(index[nearest]),
    )


RIGID_BODY_PATTERNS = 0.5 * np.array(
    [[1, 1, 1, 1], [1, 1, -1, -1], [1, -1, 1, -1], [1, -1, -1, 1]], dtype=float
)
"""Orthonormal corner patterns (rows; fl, fr, rl, rr): heave, pitch, roll and warp."""
RIGID_BODY_WINDOW = 0.08
"""Poles of a rigid-body group lie within this relative distance of its median frequency."""


def rigid_body_shares(shapes: np.ndarray) -> np.ndarray:
    """Shares of heave, pitch, roll and warp in corner shapes (rows sum to 1) (-)."""
    proj = np.abs(np.atleast_2d(shapes) @ RIGID_BODY_PATTERNS.T) ** 2
    return proj / np.maximum(proj.sum(axis=1, keepdims=True), np.finfo(float).tiny)


def _pattern_groups(
    candidates: np.ndarray,
    dominant: np.ndarray,
    patterns: Sequence[int],
    window: float,
    order: np.ndarray,
    f_hz: np.ndarray,
    min_orders: int,
) -> list[np.ndarray]:
    """Group poles by the pattern that dominates their shape, then by frequency density.

    Among each pattern's poles (``dominant == pattern``), the frequency window of
    relative half-width ``window`` that holds poles from the most model orders (a
    one-dimensional density mode; spurious poles scatter, physical ones pile up)
    is found, re-centred on its median, and its poles, one per order (the one
    nearest the centre), form that pattern's mode if they come from at least
    ``min_orders`` orders.
    """
    groups = []
    for pattern in patterns:
        members = candidates[dominant == pattern]
        if members.size == 0:
            continue
        near = np.abs(f_hz[members][:, None] / f_hz[members][None, :] - 1) <= window
        # support[k]: how many orders hold a pole within the window around pole k
        codes = np.unique(order[members], return_inverse=True)[1]
        one_hot = codes[:, None] == np.arange(codes.max() + 1)[None, :]
        support = ((near.T.astype(np.int64) @ one_hot) > 0).sum(axis=1)
        centre = float(median(f_hz[members[near[:, int(np.argmax(support))]]]))
        members = members[np.abs(f_hz[members] / centre - 1) <= window]
        if members.size:
            centre = float(median(f_hz[members]))
        best: dict[int, int] = {}
        for k in members:
            o = int(order[k])
            if o not in best or abs(f_hz[k] - centre) < abs(f_hz[best[o]] - centre):
                best[o] = int(k)
        if len(best) >= min_orders:
            groups.append(np.array(sorted(best.values())))
    return groups


def _rigid_body_groups(
    candidates: np.ndarray,
    order: np.ndarray,
    f_hz: np.ndarray,
    shapes: np.ndarray,
    min_orders: int,
    patterns: Sequence[str],
) -> list[np.ndarray]:
    """Group poles by the rigid-body pattern that dominates their shape.

    A heavily damped body mode's pole wanders by several percent from one model
    order to the next, more than frequency clustering tolerates, but its shape
    keeps its pattern: heave (all corners in phase), pitch (front against rear)
    or roll (left against right). Each pattern's mode is the density mode of
    :func:`_pattern_groups` within :data:`RIGID_BODY_WINDOW`, for the ``patterns``
    asked for. Poles dominated by warp, which a rigid body cannot do, are dropped.
    """
    dominant = np.argmax(rigid_body_shares(shapes[candidates]), axis=1)
    wanted = [RIGID_BODY_PATTERN_NAMES.index(p) for p in patterns]
    return _pattern_groups(candidates, dominant, wanted, RIGID_BODY_WINDOW, order, f_hz, min_orders)


WHEEL_WINDOW = 0.04
"""Poles of a wheel group lie within this relative distance of its median frequency.

Half the 8 % by which a 20 % deflation lowers a wheel's hop frequency, so that
a deflated wheel's poles and its healthy neighbours' are not pooled.
"""

WHEEL_SCORE_RATIO = 0.5
"""A wheel-band pole counts for every wheel whose template it matches at least this
fraction as well as its best one (ratio of :func:`wheel_scores`, -).

A healthy axle's in-phase hop moves the body like both of its wheels at once
(MAC 2/3 with each template), so its poles should count for both; assigned to
their best-matching wheel alone, they went to one side or the other by noise,
and one label lost the support. A hop localised on one wheel scores 1/9 on the
others and stays with its own; a roll-dominated pole, which either axle's
anti-phase hop makes, scores about 1/3 on all four and counts for all of them.
On 100 drives of 120 s (``benchmarks/ssi_accuracy.py``, before the wheel band's
axle decoupling) this found the front wheels' modes in 95 / 91 % of the drives
instead of 86 / 72 %.

Until the wheel band's correlations were decoupled between the axles
(:func:`features.preprocess.axle_decoupled`), roll-dominated poles had to be
kept out (their wheel-space roll share above 0.8): counted for the rear wheels,
the front's anti-phase poles pulled the rear modes several percent low. With
the decoupling that limit no longer helped the healthy modes (on 100 drives of
120 s, wheel_fl ... rr found in 97 / 96 / 100 / 100 % within 1.06 / 0.97 / 1.03 /
0.90 %, against 97 / 95 / 100 / 100 % and 1.07 / 1.15 / 0.94 / 0.86 % with it),
and it kept the identified shapes of deflated wheels, which mix with the
anti-phase hops, out: a deflated wheel was found in 98 / 93 % of 60 s drives
at 20 / 40 % deflation without it, 91 / 88 % with it
(``benchmarks/wheel_detection.py --seeds 40 --speeds 40 --noise 0.01``).
"""


def wheel_scores(shapes: np.ndarray, geometry: BodyGeometry | None = None) -> np.ndarray:
    """MAC of corner shapes with the four wheel templates, computed in wheel space (-).

    Parameters
    ----------
    shapes : ndarray, shape (k, 4) or (4,)
        Corner shapes (fl, fr, rl, rr).
    geometry : BodyGeometry, optional
        Vehicle geometry (the paper's car by default).

    Returns
    -------
    ndarray, shape (k, 4)
        Columns wheel fl ... rr. For a symmetric car two different templates
        score 1/9 against each other (in corner coordinates up to 0.55).
    """
    geometry = geometry or BodyGeometry()
    ws = np.atleast_2d(shapes) @ geometry.to_wheel_space().T
    return np.atleast_2d(mac(ws, geometry.wheel_vertices()))


def _wheel_groups(
    candidates: np.ndarray,
    order: np.ndarray,
    f_hz: np.ndarray,
    shapes: np.ndarray,
    min_orders: int,
    geometry: BodyGeometry,
) -> list[np.ndarray]:
    """Group poles by the wheel whose template dominates their shape (in wheel space).

    The four wheel-hop modes overlap in frequency (half-power bandwidth
    ``2 zeta f`` of about 5 Hz, against 0.7-1.5 Hz between them), so they are
    told apart by shape: a pole counts for every wheel it matches within
    :data:`WHEEL_SCORE_RATIO` of its best :func:`wheel_scores` (both wheels of
    an axle for its in-phase hop), and each wheel's mode is the density mode of
    :func:`_pattern_groups` within :data:`WHEEL_WINDOW`. The groups may share
    poles: the in-phase hop of a healthy axle, whose two wheels' modes coincide,
    gives both of them a mode (:func:`features.energy.own_fractions` counts a
    shared pole's energy once in the residual).
    """
    if candidates.size == 0:
        return []
    scores = wheel_scores(shapes[candidates], geometry)
    counts = scores >= WHEEL_SCORE_RATIO * scores.max(axis=1, keepdims=True)
    groups = []
    for wheel in range(4):
        dominant = np.where(counts[:, wheel], wheel, -1)
        groups += _pattern_groups(
            candidates, dominant, [wheel], WHEEL_WINDOW, order, f_hz, min_orders
        )
    return groups


def stabilize(
    ssi: SsiResult,
    band: Band,
    criteria: Criteria | None = None,
    geometry: BodyGeometry | None = None,
) -> Stabilization:
    """Build the stabilization diagram of one band and select its physical modes.

    Parameters
    ----------
    ssi : SsiResult
        Models of all orders of the band.
    band : Band
        Supplies the selection window, the number of expected modes and the
        tolerances (``band.criteria``).
    criteria : Criteria, optional
        Tolerances overriding ``band.criteria``.
    geometry : BodyGeometry, optional
        Vehicle geometry for ``grouping="wheel"`` (the paper's car by default).

    Returns
    -------
    Stabilization
        At most ``band.n_modes`` modes, chosen by support (number of orders), then
        sorted by frequency.
    """
    criteria = criteria or band.criteria
    order, index, f_hz, zeta, shapes = _pole_table(ssi)
    physical = (
        (zeta > criteria.zeta_min)
        & (zeta <= criteria.zeta_max)
        & (f_hz >= band.f_lo_hz)
        & (f_hz <= band.f_hi_hz)
    )
    min_orders = max(2, int(np.ceil(criteria.min_support * len(ssi.models))))
    if band.grouping == "rigid_body" and shapes.shape[1] == 4:
        groups = _rigid_body_groups(
            np.flatnonzero(physical), order, f_hz, shapes, min_orders, band.patterns
        )
    elif band.grouping == "wheel" and shapes.shape[1] == 4:
        groups = _wheel_groups(
            np.flatnonzero(physical), order, f_hz, shapes, min_orders, geometry or BodyGeometry()
        )
    else:
        candidates = np.flatnonzero(_stable_flags(order, f_hz, zeta, shapes, physical, criteria))
        labels = _clusters(f_hz[candidates], shapes[candidates], criteria)
        groups = [candidates[labels == k] for k in np.unique(labels)]
        groups = [g for g in groups if np.unique(order[g]).size >= min_orders]
    groups.sort(key=lambda g: (-np.unique(order[g]).size, float(median(f_hz[g]))))
    groups = sorted(groups[: band.n_modes], key=lambda g: float(median(f_hz[g])))
    modes = tuple(_mode_of(g, band, order, index, f_hz, zeta, shapes) for g in groups)
    return Stabilization(
        band, criteria, order, index, f_hz, zeta, shapes, physical, tuple(groups), modes
    )
