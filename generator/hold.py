"""Exact simulation of a linear model driven by sampled inputs (first-order hold).

For an input known only at its samples (a measured profile, a kerb),
:func:`run` takes it as piecewise linear between samples (first-order hold, as
``scipy.signal.lsim`` does), with the realisation whose only input is the road
height (``inputs="road_disp"`` in :func:`generator.model.state_space`), so the
road velocity is the derivative of that same piecewise-linear height. For such
an input the recursion below is the exact solution of the differential
equations at the sample instants. In the modal coordinates ``eta = V^-1 x`` of
the continuous system every mode ``lambda`` evolves on its own::

    eta[k+1] = E eta[k] + g0 (b u[k]) + g1 (b u[k+1]),   E = exp(lambda h),
    g1 = (E - 1 - lambda h) / (lambda^2 h),   g0 = (E - 1) / lambda - g1,

which is a first-order complex IIR filter, run by ``scipy.signal.lfilter`` in
compiled code, 10-100x faster than ``lsim``, which steps the full 14-state
system. The hold is not exact for a multisine: it attenuates a harmonic at ``f``
by about ``sinc^2(f / fs)`` (1 % at 11 Hz and 7 % at 30 Hz when sampled at
200 Hz), which is why drives at a constant speed are simulated in the frequency
domain (:mod:`generator.simulate`) and drives of changing speed on a grid 8 times
the sample rate (:mod:`generator.driven`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.signal import lfilter

from generator.model import StateSpace
from generator.params import ParameterError


@dataclass(frozen=True)
class ModalDiscretisation:
    """Exact first-order-hold discretisation of a state-space model in modal form.

    Attributes
    ----------
    dt_s : float
        Sample interval (s).
    decay : ndarray, shape (r,)
        ``exp(lambda dt)`` of the retained eigenvalues (one per conjugate pair).
    in_now, in_next : ndarray, shape (r, m)
        Modal input weights of the current and the next input sample.
    out : ndarray, shape (p, r)
        Output weights (conjugate pairs counted twice), ``y = Re(out @ eta) + D u``.
    feed_vel : ndarray, shape (p, m)
        Feedthrough of the input rate, ``D_vel`` of :class:`~generator.model.StateSpace`
        (zero when the model has none).
    feed : ndarray, shape (p, m)
        Direct feedthrough ``D``.
    to_modal : ndarray, shape (r, n)
        Rows of ``V^-1`` of the retained modes, for initial states.
    """

    dt_s: float
    decay: np.ndarray
    in_now: np.ndarray
    in_next: np.ndarray
    out: np.ndarray
    feed: np.ndarray
    feed_vel: np.ndarray
    to_modal: np.ndarray


def discretise(ss: StateSpace, dt_s: float) -> ModalDiscretisation:
    """Exact first-order-hold discretisation of ``ss`` at step ``dt_s`` (s)."""
    if not (np.isfinite(dt_s) and dt_s > 0):
        raise ParameterError(f"the time step must be positive, got {dt_s}")
    lam, vec = np.linalg.eig(ss.A)
    inv = np.linalg.inv(vec)
    # Keep one eigenvalue of each complex-conjugate pair (weight 2) and every real one.
    keep = lam.imag >= 0
    weight = np.where(lam.imag > 0, 2.0, 1.0)[keep]
    lam, vec, inv = lam[keep], vec[:, keep], inv[keep]
    z = lam * dt_s
    em1 = np.expm1(z)
    g1 = (em1 - z) / (z * lam)
    g0 = em1 / lam - g1
    b = inv @ ss.B
    return ModalDiscretisation(
        dt_s=float(dt_s),
        decay=np.exp(z),
        in_now=g0[:, None] * b,
        in_next=g1[:, None] * b,
        out=(ss.C @ vec) * weight[None, :],
        feed=ss.D,
        feed_vel=np.zeros_like(ss.D) if ss.D_vel is None else ss.D_vel,
        to_modal=inv,
    )


def run(
    disc: ModalDiscretisation,
    u: np.ndarray,
    x0: np.ndarray | None = None,
    periodic: bool = False,
) -> np.ndarray:
    """Response of a discretised system to sampled inputs.

    Parameters
    ----------
    disc : ModalDiscretisation
        The system.
    u : ndarray, shape ([batch,] n, m)
        Inputs at the sample instants, linear in between.
    x0 : ndarray, shape (n_states,), optional
        Initial state (zero by default). Ignored when ``periodic``.
    periodic : bool
        Treat ``u`` as one period of a periodic input (``u[n] = u[0]``) and start
        from the periodic steady state.

    Returns
    -------
    ndarray, shape ([batch,] n, p)
        Outputs at the sample instants. An output with a feedthrough of the
        input rate (``feed_vel``: ``wheel_acc`` takes the tyre damper's force)
        jumps wherever the hold's slope changes; at a sample instant it is given
        for the mean of the slopes before and after it.
    """
    u = np.asarray(u, dtype=float)
    single = u.ndim == 2
    if single:
        u = u[None]
    n = u.shape[1]
    u_next = np.roll(u, -1, axis=1) if periodic else u[:, 1:]
    forcing = u[:, : u_next.shape[1]] @ disc.in_now.T + u_next @ disc.in_next.T  # (b, n', r)
    eta = np.empty((u.shape[0], n, disc.decay.size), dtype=complex)
    for r, e in enumerate(disc.decay):
        seq = np.zeros((u.shape[0], forcing.shape[1] + 1), dtype=complex)
        seq[:, 1:] = forcing[:, :, r]
        if not periodic and x0 is not None:
            seq[:, 0] = disc.to_modal[r] @ x0
        resp = lfilter([1.0], [1.0, -e], seq, axis=1)
        if periodic:
            # eta = zero-state response + e^k eta0, with eta0 = e^n eta0 + resp[n].
            eta0 = resp[:, n] / (1.0 - e**n)
            resp = resp[:, :n] + eta0[:, None] * e ** np.arange(n)[None, :]
        eta[:, :, r] = resp[:, :n]
    if periodic:
        rate = (np.roll(u, -1, axis=1) - np.roll(u, 1, axis=1)) / (2.0 * disc.dt_s)
    else:
        rate = np.gradient(u, disc.dt_s, axis=1)
    y = (eta @ disc.out.T).real + u @ disc.feed.T + rate @ disc.feed_vel.T
    return y[0] if single else y
