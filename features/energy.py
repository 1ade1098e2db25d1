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
outside the bands (above 25 Hz, between 5 and 6 Hz) and unidentified modes. The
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
from features.stabilization import Stabilization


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
    poles of its group in the stabilization diagram ((m/s^2)^2); one solve per model order.

    A pole in the groups of several modes (a healthy axle's in-phase wheel hop, which
    both wheels' modes hold) contributes its variance divided by their number, so
    that no energy is counted twice.
    """
    claims = np.zeros(stabilization.order.size, dtype=int)
    for group in stabilization.members:
        claims[group] += 1
    members = np.flatnonzero(claims)
    per_pole = np.zeros((stabilization.order.size, ssi.r0.shape[0]))
    for model in ssi.models:
        here = members[stabilization.order[members] == model.order]
        if here.size:
            per_pole[here] = _pole_variances(model, stabilization.index[here]) / claims[here, None]
    return [np.median(per_pole[group], axis=0) for group in stabilization.members]


def energy_shares(variances: list[np.ndarray], total_variance: float) -> tuple[np.ndarray, float]:
    """Percent shares of the modes' variances (summed over channels) and the residual.

    Parameters
    ----------
    variances : list of ndarray, shape (l,)
        :func:`mode_variance` of each identified mode.
    total_variance : float
        Sum over channels of the detrended record's variance ((m/s^2)^2).

    Returns
    -------
    shares : ndarray
        Percent of the total per mode.
    residual : float
        ``100 - shares.sum()`` (%).
    """
    shares = np.array([100.0 * float(np.sum(v)) / total_variance for v in variances])
    return shares, 100.0 - float(shares.sum())
