"""A 7-DOF car assembled apart from ``generator``, driven by four independent white inputs.

The reference of the identification on records the project did not make: its
matrices come from the forces on each corner written out here (not from
:mod:`generator.model`'s energy assembly), by differentiating them with unit
displacements and velocities, and its drives from ``scipy.signal.lsim`` on a
1 kHz grid, not from the spectral simulator. Only the parameter values are the
project's (``generator.presets.paper()``, Table 1 of the paper).

Input: an independent white road velocity under each tyre (the road height its
running integral), no left/right coherence and no wheelbase delay: what
output-only SSI assumes. Output: the body-corner accelerations fl, fr, rl, rr,
brought to the sample rate by a zero-phase anti-alias FIR, plus white sensor
noise of a given fraction of each channel's RMS.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.signal import StateSpace, lsim, resample_poly

FINE_HZ = 1000.0
"""Rate of the input grid lsim integrates on (Hz)."""
WARMUP_S = 10.0
"""Driven before (and after) the record (s)."""


@dataclass(frozen=True)
class Car:
    """Parameter values, corners fl, fr, rl, rr (SI units)."""

    m_s: float
    i_pitch: float
    i_roll: float
    m_u: tuple[float, ...]
    k_s: tuple[float, ...]
    c_s: tuple[float, ...]
    k_t: tuple[float, ...]
    c_t: tuple[float, ...]
    l_front: float
    l_rear: float
    half_track_front: float
    half_track_rear: float

    @classmethod
    def paper(cls) -> Car:
        """The project's ``paper`` preset, numbers only."""
        from generator import presets

        return cls.of(presets.paper())

    @classmethod
    def of(cls, p: Any) -> Car:
        """The numbers of a :class:`generator.VehicleParams` (its tyres at their pressures)."""
        return cls(
            p.sprung_mass_kg,
            p.pitch_inertia_kgm2,
            p.roll_inertia_kgm2,
            p.unsprung_mass_kg,
            p.spring_n_per_m,
            p.damper_ns_per_m,
            p.tyre_stiffness_actual_n_per_m,
            p.tyre_damping_actual_ns_per_m,
            p.cg_to_front_m,
            p.cg_to_rear_m,
            p.half_track_front_m,
            p.half_track_rear_m,
        )

    def arms(self) -> tuple[np.ndarray, np.ndarray]:
        """Each corner's longitudinal (rearward) and lateral (leftward) lever arm (m)."""
        x = np.array([-self.l_front, -self.l_front, self.l_rear, self.l_rear])
        y = np.array(
            [
                self.half_track_front,
                -self.half_track_front,
                self.half_track_rear,
                -self.half_track_rear,
            ]
        )
        return x, y

    def accelerations(self, q, qd, z, zd) -> np.ndarray:
        """Generalised accelerations from the forces at each corner (Newton, Euler)."""
        x, y = self.arms()
        corner, corner_v = q[0] + x * q[1] + y * q[2], qd[0] + x * qd[1] + y * qd[2]
        strut = np.array(self.k_s) * (corner - q[3:]) + np.array(self.c_s) * (corner_v - qd[3:])
        tyre = np.array(self.k_t) * (z - q[3:]) + np.array(self.c_t) * (zd - qd[3:])
        return np.concatenate(
            [
                [-strut.sum() / self.m_s, -(x * strut).sum() / self.i_pitch],
                [-(y * strut).sum() / self.i_roll],
                (strut + tyre) / np.array(self.m_u),
            ]
        )

    def state_space(self) -> StateSpace:
        """``x = [q, q']``, ``u = [z_r, z_r']``, ``y`` the body-corner accelerations."""
        zero7, zero4 = np.zeros(7), np.zeros(4)
        cols_q = [self.accelerations(e, zero7, zero4, zero4) for e in np.eye(7)]
        cols_v = [self.accelerations(zero7, e, zero4, zero4) for e in np.eye(7)]
        cols_z = [self.accelerations(zero7, zero7, e, zero4) for e in np.eye(4)]
        cols_zd = [self.accelerations(zero7, zero7, zero4, e) for e in np.eye(4)]
        acc_x = np.column_stack([*cols_q, *cols_v])
        acc_u = np.column_stack([*cols_z, *cols_zd])
        a = np.block([[np.zeros((7, 7)), np.eye(7)], [acc_x]])
        b = np.vstack([np.zeros((7, 8)), acc_u])
        x, y = self.arms()
        corners = np.column_stack([np.ones(4), x, y, np.zeros((4, 4))])
        return StateSpace(a, b, corners @ acc_x, corners @ acc_u)

    def poles(self) -> np.ndarray:
        """The damped poles with positive imaginary part (rad/s), by frequency."""
        lam = np.linalg.eigvals(self.state_space().A)
        lam = lam[lam.imag > 0]
        return lam[np.argsort(np.abs(lam))]


def white_drive(
    car: Car,
    duration_s: float,
    fs_hz: float,
    seed: int,
    noise: float = 0.01,
    velocity_rms_mps: float = 0.05,
) -> np.ndarray:
    """Body-corner accelerations (n, 4; m/s^2) under four independent white road velocities.

    ``velocity_rms_mps`` is the inputs' RMS on the 1 kHz grid (white to 500 Hz).
    """
    rng = np.random.default_rng(seed)
    factor = round(FINE_HZ / fs_hz)
    warm = round(WARMUP_S * fs_hz)  # from rest: the body modes' transient is gone
    n_fine = (round(duration_s * fs_hz) + 2 * warm) * factor
    zd = velocity_rms_mps * rng.standard_normal((n_fine, 4))
    z = np.cumsum(zd, axis=0) / FINE_HZ
    t = np.arange(n_fine) / FINE_HZ
    _, y, _ = lsim(car.state_space(), np.hstack([z, zd]), t)
    acc = resample_poly(y, 1, factor, axis=0)[warm : warm + round(duration_s * fs_hz)]
    return acc + noise * acc.std(axis=0) * rng.standard_normal(acc.shape)
