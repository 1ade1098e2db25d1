"""Modal analysis of the continuous-time vehicle model.

Per mode we report three quantities, because they differ and each has a user:

- ``f_undamped_hz = sqrt(eig(M^-1 K)) / (2 pi)``: the undamped natural frequency,
  the quantity the paper's Table 2 lists;
- ``f_hz = |lambda| / (2 pi)`` of the damped system's eigenvalue ``lambda``: what
  output-only SSI identifies (1-2.4 % above the undamped value for the body modes);
- ``zeta = -Re(lambda) / |lambda|``: the damping ratio (Table 2's second row).

Modes are labelled ``bounce``, ``pitch``, ``roll`` or ``wheel_fl`` ... ``wheel_rr``
from the kinetic-energy distribution of their shapes. A left/right symmetric
axle has a near-degenerate pair of wheel-hop modes (in phase and in anti-phase;
undamped frequencies about 1e-3 Hz apart, damped poles 0.002 Hz at the front and
0.013 Hz at the rear of the ``paper`` car); any combination of the pair is a
mode, so its shapes are reported in the basis localised on the individual
wheels, and deflating one tyre moves the mode labelled with that wheel.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg
from scipy.optimize import linear_sum_assignment

from generator.model import BODY_DOFS, N_DOF, WHEEL_DOFS, matrices, state_space
from generator.params import CORNERS, ParameterError, VehicleParams

BODY_LABELS = ("bounce", "pitch", "roll")
WHEEL_LABELS = tuple(f"wheel_{c}" for c in CORNERS)
LABELS = BODY_LABELS + WHEEL_LABELS

# A wheel-hop mode whose dominant wheel carries less than this share of its
# axle's wheel energy is a mixed (in-phase/anti-phase) mode of a symmetric axle.
_LOCALISED_SHARE = 0.8


@dataclass(frozen=True)
class Mode:
    """One mode of the vehicle model.

    Attributes
    ----------
    label : str
        ``bounce``, ``pitch``, ``roll``, or ``wheel_fl`` ... ``wheel_rr``.
    f_hz : float
        Damped-pole frequency |lambda| / (2 pi) (Hz).
    f_undamped_hz : float
        Undamped natural frequency (Hz).
    zeta : float
        Damping ratio -Re(lambda)/|lambda| (-).
    shape : dict of str to float
        Real mode shape at the four body corners (fl, fr, rl, rr), largest
        component +1.
    eigenvalue : complex
        Continuous-time pole lambda (1/s), positive imaginary part.
    dof_shape : ndarray, shape (7,)
        Complex displacement shape in the generalised coordinates (m, rad),
        largest body-corner component real and positive.
    """

    label: str
    f_hz: float
    f_undamped_hz: float
    zeta: float
    shape: dict[str, float]
    eigenvalue: complex
    dof_shape: np.ndarray

    def to_dict(self) -> dict[str, object]:
        """JSON view: label, f_hz, f_undamped_hz, zeta and shape."""
        return {
            "label": self.label,
            "f_hz": self.f_hz,
            "f_undamped_hz": self.f_undamped_hz,
            "zeta": self.zeta,
            "shape": dict(self.shape),
        }


def undamped_frequencies_hz(params: VehicleParams) -> np.ndarray:
    """The seven undamped natural frequencies sqrt(eig(M^-1 K)) / (2 pi), ascending (Hz)."""
    m = matrices(params)
    return np.sqrt(scipy.linalg.eigh(m.K, m.M, eigvals_only=True)) / (2 * np.pi)


def _damped_pairs(params: VehicleParams) -> tuple[np.ndarray, np.ndarray]:
    """Eigenvalues with positive imaginary part and their displacement shapes (7 x 7)."""
    ss = state_space(params)
    lam, vec = np.linalg.eig(ss.A)
    upper = lam.imag > 0
    if upper.sum() != N_DOF:
        raise ParameterError(
            f"{N_DOF - int(upper.sum())} mode(s) of this vehicle are overdamped (zeta >= 1); "
            "check the damper and tyre damping values"
        )
    lam, vec = lam[upper], vec[:N_DOF, upper]
    order = np.argsort(np.abs(lam))
    return lam[order], vec[:, order]


def _assign(score: np.ndarray) -> np.ndarray:
    """Column assigned to each row maximising the total score (Hungarian method)."""
    rows, cols = linear_sum_assignment(-score)
    out = np.empty(score.shape[0], dtype=int)
    out[rows] = cols
    return out


def _energy_shares(shapes: np.ndarray, masses: np.ndarray) -> np.ndarray:
    """Kinetic-energy share of each generalised coordinate per mode (7 x n_modes)."""
    energy = masses[:, None] * np.abs(shapes) ** 2
    return energy / energy.sum(axis=0, keepdims=True)


def _localise_axle_pairs(shapes: np.ndarray, wheel_of: dict[int, int], masses: np.ndarray) -> None:
    """Replace the shapes of mixed symmetric-axle pairs by the wheel-localised basis (in place)."""
    for axle in ((0, 1), (2, 3)):
        pair = [mode for mode, wheel in wheel_of.items() if wheel in axle]
        if len(pair) != 2:
            continue
        shares = _energy_shares(shapes[:, pair], masses)[3:][list(axle)]
        own = [
            shares[list(axle).index(wheel_of[mode]), k] / shares[:, k].sum()
            for k, mode in enumerate(pair)
        ]
        if min(own) >= _LOCALISED_SHARE:
            continue
        basis = shapes[:, pair]
        wheel_rows = basis[[3 + wheel_of[mode] for mode in pair]]
        shapes[:, pair] = basis @ np.linalg.inv(wheel_rows)


def _real_corner_shape(corner: np.ndarray) -> tuple[np.ndarray, complex]:
    """Rotate a complex corner shape so its largest component is real and positive."""
    k = int(np.argmax(np.abs(corner)))
    rotation = np.abs(corner[k]) / corner[k]
    real = (corner * rotation).real
    return real / np.max(np.abs(real)), rotation


def modal_analysis(params: VehicleParams) -> list[Mode]:
    """Modes of the vehicle at its current tyre pressures, sorted by ``f_hz``.

    Parameters
    ----------
    params : VehicleParams
        The vehicle.

    Returns
    -------
    list of Mode
        Seven modes, each labelled once with one of :data:`LABELS`.

    Examples
    --------
    >>> from generator import presets
    >>> modes = modal_analysis(presets.paper())
    >>> [m.label for m in modes][:3]
    ['bounce', 'pitch', 'roll']
    >>> round(modes[0].f_hz, 3), round(modes[0].zeta, 3)  # damped pole (Hz), damping ratio
    (1.091, 0.214)
    """
    m = matrices(params)
    masses = np.diag(m.M)
    omega2, phi = scipy.linalg.eigh(m.K, m.M)
    lam, shapes = _damped_pairs(params)

    # Pair each damped mode with the undamped mode it resembles most (mass-weighted MAC).
    cross = np.abs(phi.T @ m.M @ shapes) ** 2
    norms = np.real(np.einsum("ij,i,ij->j", shapes.conj(), masses, shapes))
    undamped_of = _assign(cross / norms[None, :]).tolist()  # rows: undamped, cols: damped
    f_undamped = np.empty(N_DOF)
    for j_undamped, j_damped in enumerate(undamped_of):
        f_undamped[j_damped] = np.sqrt(omega2[j_undamped]) / (2 * np.pi)

    shares = _energy_shares(shapes, masses)
    body_share = shares[BODY_DOFS].sum(axis=0)
    body_modes = np.argsort(-body_share)[:3]
    wheel_modes = np.argsort(-body_share)[3:]
    # Each body mode takes the label of the body coordinate (heave, pitch, roll) that
    # holds most of its kinetic energy; each wheel mode that of its dominant wheel.
    body_labels = _assign(shares[BODY_DOFS][:, body_modes].T)
    wheel_labels = _assign(shares[WHEEL_DOFS][:, wheel_modes].T)
    label_of = {int(mode): BODY_LABELS[k] for mode, k in zip(body_modes, body_labels, strict=True)}
    wheel_of = {int(mode): int(k) for mode, k in zip(wheel_modes, wheel_labels, strict=True)}
    label_of |= {mode: WHEEL_LABELS[k] for mode, k in wheel_of.items()}
    _localise_axle_pairs(shapes, wheel_of, masses)

    modes = []
    for j in range(N_DOF):
        corner, rotation = _real_corner_shape(m.G @ shapes[:, j])
        scale = np.max(np.abs((m.G @ shapes[:, j] * rotation).real))
        modes.append(
            Mode(
                label=label_of[j],
                f_hz=float(np.abs(lam[j]) / (2 * np.pi)),
                f_undamped_hz=float(f_undamped[j]),
                zeta=float(-lam[j].real / np.abs(lam[j])),
                shape={c: float(v) for c, v in zip(CORNERS, corner, strict=True)},
                eigenvalue=complex(lam[j]),
                dof_shape=shapes[:, j] * rotation / scale,
            )
        )
    return sorted(modes, key=lambda mode: mode.f_hz)


def modes_by_label(params: VehicleParams) -> dict[str, Mode]:
    """:func:`modal_analysis` as a mapping from label to mode."""
    return {mode.label: mode for mode in modal_analysis(params)}
