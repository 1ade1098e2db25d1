"""How sure each identified frequency and damping ratio is: a delete-one-block jackknife.

The record of a band is cut into :data:`BLOCKS` contiguous blocks. SSI-cov runs
again on the record without each block in turn, at the band's orders, and each
mode takes the median over the orders of the pole nearest its own (in frequency
relative to it and in damping ratio), as its own estimate is the median of its
cluster of poles over the orders. Over the ``J`` estimates
``theta_j`` with mean ``theta_bar`` the jackknife variance is

    var = (J - 1) / J * sum_j (theta_j - theta_bar)^2,

the variance of the full-record estimate (Efron and Stein 1981): each
leave-one-out record is ``(J - 1) / J`` of the full one, so the spread of the
``theta_j`` is ``1 / (J - 1)`` of the estimate's and the factor restores it. It
needs no model of the estimator, as the first-order perturbation of the SVD of
Reynders et al. (2008) does, costs ``J`` extra SSI runs per band, and sees what
the record holds: noise, a short record, a weakly excited mode. It does not see a
bias common to every block (a coloured road input shifts every block alike), so
an interval from it covers the truth only as well as the estimate is unbiased
(``docs/ssi-accuracy.md``).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence

import numpy as np

from features.ssi import SsiResult
from features.stabilization import Mode

BLOCKS = 8
"""Contiguous blocks of the jackknife (-): 8 leave-one-out records of 7/8 the length."""
WINDOW = 0.15
"""A leave-one-out pole further than this from the mode's frequency is another mode's (-)."""


def _median_nearest(result: SsiResult, f_hz: float, zeta: float) -> tuple[float, float]:
    """Median over the model orders of the pole nearest ``(f_hz, zeta)``, as a mode's
    estimate is the median of its cluster; orders without a pole within
    :data:`WINDOW` of ``f_hz`` are left out."""
    found = []
    for model in result.models:
        keep = (model.poles.imag > 0) & (np.abs(model.f_hz / f_hz - 1) <= WINDOW)
        if keep.any():
            f, z = model.f_hz[keep], model.zeta[keep]
            k = int(np.argmin(np.abs(f / f_hz - 1) + np.abs(z - zeta)))
            found.append((f[k], z[k]))
    if not found:
        return np.nan, np.nan
    f, z = np.median(np.array(found), axis=0)
    return float(f), float(z)


def with_uncertainty(
    modes: Sequence[Mode],
    y: np.ndarray,
    ssi: Callable[[np.ndarray], SsiResult],
    blocks: int = BLOCKS,
) -> tuple[Mode, ...]:
    """``modes`` with :attr:`Mode.f_std_hz` and :attr:`Mode.zeta_std` from the jackknife.

    Parameters
    ----------
    modes : sequence of Mode
        The modes selected from the whole band signal.
    y : ndarray, shape (m, l)
        That band signal.
    ssi : callable
        ``ssi(y_part)``: the band's own SSI-cov, at its orders, on a part of ``y``
        (:func:`features.identify.band_ssi_cov`).
    blocks : int
        Number of blocks ``J`` (at least 3).

    Returns
    -------
    tuple of Mode
        The same modes; a leave-one-out record too short for the band's SSI, or a
        mode without a pole at its order, leaves NaN.
    """
    edges = np.linspace(0, y.shape[0], blocks + 1).astype(int)
    estimates = np.full((blocks, len(modes), 2), np.nan)
    for j in range(blocks):
        part = np.concatenate([y[: edges[j]], y[edges[j + 1] :]])
        try:
            result = ssi(part)
        except (ValueError, np.linalg.LinAlgError):  # IdentificationError is a ValueError
            continue
        for k, mode in enumerate(modes):
            estimates[j, k] = _median_nearest(result, mode.f_hz, mode.zeta)
    spread = np.sqrt(
        (blocks - 1) / blocks * np.sum((estimates - estimates.mean(axis=0)) ** 2, axis=0)
    )
    return tuple(
        dataclasses.replace(mode, f_std_hz=float(spread[k, 0]), zeta_std=float(spread[k, 1]))
        for k, mode in enumerate(modes)
    )
