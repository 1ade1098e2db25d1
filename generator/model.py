"""Equations of motion of the 7-DOF full-vehicle model (paper, equations 1-11).

Generalised coordinates ``q = [z_s, theta, phi, z_u1, z_u2, z_u3, z_u4]``: body
heave (m, up positive), pitch (rad), roll (rad) and the four wheel heights (m),
wheels ordered fl, fr, rl, rr. The body corner above wheel ``i`` moves as
``z_si = z_s + a_i theta + b_i phi`` with ``a = (-l1, -l1, +l2, +l2)`` and
``b = (+w_f/2, -w_f/2, +w_r/2, -w_r/2)`` (equations 8-11).

The matrices are derived from the kinetic and potential energy and Rayleigh's
dissipation function, so ``K`` and ``C`` are symmetric. Equation 2 (pitch) as
printed puts ``+k_f l1`` where the corner geometry of equations 8-11 gives
``-k_f l1``: taken literally, the two give the pitch a negative stiffness, so one
of them is misprinted. The matrices follow equations 8-11 (equation 3, the roll,
agrees with them), which is what Table 2's pitch frequency needs;
``tests/test_vehicle_equations.py`` checks them against the scalar equations of motion, corner
by corner, on a car with every corner different.

Tyres (equations 4-7) act between each wheel and the road height ``z_ri`` under
it: ``M q'' + C q' + K q = F_k z_r + F_c z_r'``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from generator.params import VehicleParams

N_DOF = 7
BODY_DOFS = slice(0, 3)
WHEEL_DOFS = slice(3, 7)


@dataclass(frozen=True)
class Matrices:
    """Second-order model ``M q'' + C q' + K q = F_k z_r + F_c z_r'``.

    Attributes
    ----------
    M, C, K : ndarray, shape (7, 7)
        Mass (kg, kg m^2), damping (N s/m ...) and stiffness (N/m ...) matrices.
    F_k, F_c : ndarray, shape (7, 4)
        Road-displacement (N/m) and road-velocity (N s/m) input matrices.
    G : ndarray, shape (4, 7)
        Body-corner geometry: corner heights ``z_s,corner = G q`` (m).
    """

    M: np.ndarray
    C: np.ndarray
    K: np.ndarray
    F_k: np.ndarray
    F_c: np.ndarray
    G: np.ndarray


def corner_geometry(params: VehicleParams) -> np.ndarray:
    """Matrix ``G`` (4 x 7) mapping ``q`` to the body-corner heights (equations 8-11)."""
    l1, l2 = params.cg_to_front_m, params.cg_to_rear_m
    tf, tr = params.half_track_front_m, params.half_track_rear_m
    G = np.zeros((4, N_DOF))
    G[:, 0] = 1.0
    G[:, 1] = (-l1, -l1, l2, l2)
    G[:, 2] = (tf, -tf, tr, -tr)
    return G


def matrices(params: VehicleParams) -> Matrices:
    """Mass, damping, stiffness and input matrices of the vehicle at its tyre pressures."""
    G = corner_geometry(params)
    # Suspension deflection at corner i: d_i = z_si - z_ui = D[i] @ q.
    D = G.copy()
    D[:, WHEEL_DOFS] = -np.eye(4)
    k_s = np.asarray(params.spring_n_per_m)
    c_s = np.asarray(params.damper_ns_per_m)
    k_t = np.asarray(params.tyre_stiffness_actual_n_per_m)
    c_t = np.asarray(params.tyre_damping_actual_ns_per_m)

    M = np.diag(
        [
            params.sprung_mass_kg,
            params.pitch_inertia_kgm2,
            params.roll_inertia_kgm2,
            *params.unsprung_mass_kg,
        ]
    )
    K = D.T @ (k_s[:, None] * D)
    C = D.T @ (c_s[:, None] * D)
    K[WHEEL_DOFS, WHEEL_DOFS] += np.diag(k_t)
    C[WHEEL_DOFS, WHEEL_DOFS] += np.diag(c_t)
    F_k = np.zeros((N_DOF, 4))
    F_c = np.zeros((N_DOF, 4))
    F_k[WHEEL_DOFS] = np.diag(k_t)
    F_c[WHEEL_DOFS] = np.diag(c_t)
    return Matrices(M=M, C=C, K=K, F_k=F_k, F_c=F_c, G=G)


OUTPUTS = ("body_acc", "wheel_acc", "susp_defl")


@dataclass(frozen=True)
class StateSpace:
    """Continuous-time state-space model ``x' = A x + B u, y = C x + D u``.

    Attributes
    ----------
    A, B, C, D : ndarray
        System matrices.
    inputs : str
        ``"road_disp_vel"``: ``u = [z_r (4, m), z_r' (4, m/s)]``, the paper's
        inputs, with state ``x = [q, q']``. ``"road_disp"``: ``u = z_r`` (4, m)
        alone, with state ``x = [q, M q' - F_c z_r]``; the road velocity is then
        implied by the displacement, which is what makes an exact discretisation
        of a sampled road consistent.
    outputs : tuple of str
        Output groups stacked in ``y``, 4 channels each (fl, fr, rl, rr):
        ``body_acc`` (m/s^2), ``wheel_acc`` (m/s^2), ``susp_defl`` (m, body corner
        minus wheel height).
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    inputs: str
    outputs: tuple[str, ...]
    D_vel: np.ndarray | None = None


def state_space(
    params: VehicleParams,
    outputs: tuple[str, ...] = ("body_acc",),
    inputs: str = "road_disp_vel",
) -> StateSpace:
    """State-space model of the vehicle (see :class:`StateSpace` for the conventions)."""
    unknown = [name for name in outputs if name not in OUTPUTS]
    if unknown or not outputs:
        raise ValueError(f"outputs must be a non-empty subset of {OUTPUTS}, got {outputs}")
    m = matrices(params)
    Minv = np.diag(1.0 / np.diag(m.M))
    n = N_DOF
    # Accelerations q'' = Minv (-K q - C q' + F_k z_r + F_c z_r') in the state x = [q, q'].
    acc_x = np.hstack([-Minv @ m.K, -Minv @ m.C])
    acc_u = np.hstack([Minv @ m.F_k, Minv @ m.F_c])
    defl = m.G.copy()
    defl[:, WHEEL_DOFS] -= np.eye(4)
    rows_x = {
        "body_acc": m.G @ acc_x,
        "wheel_acc": acc_x[WHEEL_DOFS],
        "susp_defl": np.hstack([defl, np.zeros((4, n))]),
    }
    rows_u = {
        "body_acc": m.G @ acc_u,
        "wheel_acc": acc_u[WHEEL_DOFS],
        "susp_defl": np.zeros((4, 8)),
    }
    A = np.block([[np.zeros((n, n)), np.eye(n)], [acc_x]])
    B = np.vstack([np.zeros((n, 8)), acc_u])
    C = np.vstack([rows_x[name] for name in outputs])
    D = np.vstack([rows_u[name] for name in outputs])
    if inputs == "road_disp_vel":
        return StateSpace(A, B, C, D, inputs, tuple(outputs))
    if inputs != "road_disp":
        raise ValueError(f"inputs must be 'road_disp_vel' or 'road_disp', got {inputs!r}")
    # x = T [q, q'] - E z_r with p = M q' - F_c z_r: q' = Minv (p + F_c z_r).
    # Then q' = Minv p + Minv F_c z_r and p' = -K q - C q' + F_k z_r.
    to_qdot_x = np.hstack([np.zeros((n, n)), Minv])
    to_qdot_u = Minv @ m.F_c
    A2 = np.vstack([to_qdot_x, np.hstack([-m.K, np.zeros((n, n))]) - m.C @ to_qdot_x])
    B2 = np.vstack([to_qdot_u, m.F_k - m.C @ to_qdot_u])
    # Map the new state back to [q, q'] for the outputs: [q, q'] = P x + Q z_r.
    P = np.block([[np.eye(n), np.zeros((n, n))], [to_qdot_x]])
    Q = np.vstack([np.zeros((n, 4)), to_qdot_u])
    # y = C [q, q'] + D_z z_r + D_v z_r'. D_v is non-zero only for wheel_acc with tyre
    # damping: that output keeps an explicit road-velocity feedthrough.
    return StateSpace(A2, B2, C @ P, C @ Q + D[:, :4], inputs, tuple(outputs), D_vel=D[:, 4:])


def transfer_function(ss: StateSpace, f_hz: np.ndarray) -> np.ndarray:
    """Continuous transfer function ``H(j 2 pi f)`` of ``ss``, shape (nf, p, m).

    ``H(s) = C (s I - A)^-1 B + D + s D_vel`` is evaluated from the modal partial
    fractions ``sum_r (C v_r)(w_r B) / (s - lambda_r)`` of ``A = V diag(lambda)
    V^-1`` (``w_r`` the rows of ``V^-1``): one matrix product of the (nf, n)
    scalar responses ``1 / (s - lambda_r)`` with the residue matrices, instead of
    one linear solve per frequency.

    Parameters
    ----------
    ss : StateSpace
        The system, with any input realisation.
    f_hz : ndarray, shape (nf,)
        Frequencies (Hz).

    Returns
    -------
    ndarray, shape (nf, p, m), complex
        Outputs per unit input (for ``inputs="road_disp"``: m/s^2 or m per m of
        road height).
    """
    lam, vec = np.linalg.eig(ss.A)
    p, m = ss.C.shape[0], ss.B.shape[1]
    residues = np.einsum("pr,rm->rpm", ss.C @ vec, np.linalg.solve(vec, ss.B)).reshape(-1, p * m)
    s = 2j * np.pi * np.asarray(f_hz, dtype=float)[:, None]
    h = ((1.0 / (s - lam[None, :])) @ residues).reshape(-1, p, m) + ss.D[None]
    if ss.D_vel is not None:
        h += s[:, :, None] * ss.D_vel[None]
    return h
