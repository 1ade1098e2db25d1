"""Modal energy: each identified mode's share of the measured vibration energy.

The paper detects faults from "modal energy" without defining it. We use the
modal decomposition of the output correlation functions of the identified SSI
model (SSI-cov correlation synthesis; Peeters 1999, Reynders et al. 2012): with
``A = Psi diag(mu) Psi^-1``, the model's correlations are

    R_k = C A^(k-1) G = sum_j phi_j mu_j^(k-1) g_j^T,   k >= 1,

with ``phi_j = C psi_j`` and ``g_j^T`` row ``j`` of ``Psi^-1 G``. Mode ``j``'s
correlation function, extrapolated to lag 0, gives its contribution to the
output variance of each channel, ``diag(phi_j g_j^T / mu_j)`` plus the same for
its complex conjugate, i.e. ``2 Re(...)`` per pair ((m/s^2)^2). Its energy share
is the sum over the four channels divided by the total variance of the
detrended record (all frequencies), in percent. Because each band is filtered
only outside its modes, band models keep the modes' absolute variances, and
modes from different bands compare directly. The shares of all identified modes
plus an explicit residual sum to 100 %; the residual holds sensor noise, energy
outside the bands (above 25 Hz, between 5 and 6 Hz) and unidentified modes. One
exception: the two wheels of a healthy axle have near-degenerate hop modes, and
their modes may both come from the same poles (the in-phase hop,
:data:`features.stabilization.WHEEL_SCORE_RATIO`); each reports those poles'
energy (the model's basis localised on each wheel gives each wheel about half of
the pair's energy, and the in-phase hop carries about half when the left and
right road inputs are incoherent, as they are at the wheel hop), and the
residual counts it once (:func:`own_fractions`). The
decomposition is not a partition: when close, heavily damped modes' correlation
functions interfere, a share can be negative and a band's modes can add up to
more than its variance, which drives the residual below zero (on 100 randomised
60 s drives: a negative residual in 15 %, down to -34 %; a negative share in
13 %, down to -7 %). Values are reported as they are.

A single pole's decomposition is sensitive to which model order it comes from
(a spurious pole next to a physical one can take part of its energy), so a
selected mode's variance is the median over all the poles of its group
in the stabilization diagram (:func:`cluster_variances`).
"""

from __future__ import annotations

import numpy as np

from features.ssi import SsiModel, SsiResult
from features.stabilization import Stabilization, median


def _pole_variances(model: SsiModel, indices: np.ndarray) -> np.ndarray:
    """:func:`mode_variance` of several poles of one model, one solve, shape (k, l)."""
    phi = model.C @ model.psi[:, indices]  # (l, k)
    g = np.linalg.solve(model.psi, model.G)[indices]  # (k, l)
    return 2.0 * np.real(phi.T * g / model.mu[indices, None])


def mode_variance(ssi: SsiResult, order: int, index: int) -> np.ndarray:
    """Per-channel output variance carried by pole ``index`` of the model of ``order``.

    Parameters
    ----------
    ssi : SsiResult
        The band's models.
    order, index : int
        Model order and pole index (``mu.imag > 0``), as stored on a selected mode.

    Returns
    -------
    ndarray, shape (l,)
        Variance contributed by the pole and its conjugate, per channel ((m/s^2)^2).
    """
    model = next(m for m in ssi.models if m.order == order)
    return _pole_variances(model, np.array([index]))[0]


def cluster_variances(ssi: SsiResult, stabilization: Stabilization) -> list[np.ndarray]:
    """Per selected mode, the channel-wise median of :func:`mode_variance` over the
    poles of its group in the stabilization diagram ((m/s^2)^2); one solve per model order."""
    members = np.unique(np.concatenate([np.empty(0, int), *stabilization.members]))
    per_pole = np.zeros((stabilization.order.size, ssi.r0.shape[0]))
    for model in ssi.models:
        here = members[stabilization.order[members] == model.order]
        if here.size:
            per_pole[here] = _pole_variances(model, stabilization.index[here])
    return [median(per_pole[group]) for group in stabilization.members]


def own_fractions(stabilization: Stabilization) -> np.ndarray:
    """Per selected mode, the mean over its poles of 1 / (number of selected modes whose
    groups hold the pole) (-): 1 for a mode with poles of its own, 1/2 for each of two
    modes estimated from the same poles (a healthy axle's in-phase wheel hop)."""
    claims = np.zeros(stabilization.order.size)
    for group in stabilization.members:
        claims[group] += 1
    return np.array([np.mean(1.0 / claims[group]) for group in stabilization.members])


def energy_shares(
    variances: list[np.ndarray], total_variance: float, own: np.ndarray | None = None
) -> tuple[np.ndarray, float]:
    """Percent shares of the modes' variances (summed over channels) and the residual.

    Parameters
    ----------
    variances : list of ndarray, shape (l,)
        :func:`mode_variance` of each identified mode.
    total_variance : float
        Sum over channels of the detrended record's variance ((m/s^2)^2).
    own : ndarray, optional
        :func:`own_fractions` of the modes (default all 1): energy that several
        modes share enters the residual once.

    Returns
    -------
    shares : ndarray
        Percent of the total per mode.
    residual : float
        ``100 - sum(shares * own)`` (%).
    """
    shares = np.array([100.0 * float(np.sum(v)) / total_variance for v in variances])
    own = np.ones(shares.size) if own is None else np.asarray(own, dtype=float)
    return shares, 100.0 - float(np.sum(shares * own))
