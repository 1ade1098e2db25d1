"""Dampers as they are, tyres that can lift off, and the time-domain path they need.

Real dampers are not linear: they pull harder in rebound (extension) than they
push in compression, and above a knee velocity their blow-off valves open and the
slope falls (a digressive characteristic). A tyre cannot pull the wheel down to
the road. Each of these makes the car nonlinear, so the exact spectral simulator
of :mod:`generator.simulate` no longer applies; this module integrates such cars
in time, and gives their equivalent-linear car for fast training drives.

Damper characteristic
---------------------
With ``v`` the suspension's extension rate (m/s; positive in rebound) and ``c``
the car's nominal damping (``VehicleParams.damper_ns_per_m``), the damper force
resisting ``v`` is::

    F(v) = c (1 + a tanh(v / v_t)) (beta v + (1 - beta) v_k tanh(v / v_k)),
    a = (r - 1) / (r + 1),

``r`` the rebound-to-compression ratio, ``v_t`` the width of the change-over
from the compression to the rebound coefficient, ``v_k`` the knee and ``beta``
the slope above the knee over the slope below it. The low-speed coefficients
are ``c (1 - a)`` in compression and ``c (1 + a)`` in rebound, so their mean is
``c``, and ``r = 1`` with an infinite knee is the linear damper exactly. Every
term is smooth, as a real valve's is, which is also what lets a fixed-step
integrator keep its order.

A tyre that lifts off carries no force: its total force, static load included,
is ``W + f`` with ``f`` the linear tyre force, bounded below by zero through a
softplus ``eps log(1 + exp((W + f) / eps))`` of width ``eps = 1 %`` of the
static load ``W``: within ``1e-30 W`` of the linear tyre while the tyre carries
more than 70 % of its load, and below ``1e-17 W`` once the linear tyre would pull
with 40 % of it.

Time-domain path
----------------
:func:`correction` integrates only the departure from the linear car: the linear
car's response to the periodic road is exact in the frequency domain, and the
difference ``e = q - q_lin`` obeys the linear equations driven by the nonlinear
forces ``F(v) - c v`` and the tyres' departure, evaluated on the full car. All
drives of a block step together, with the classical fourth-order Runge-Kutta
method at :data:`SUBSTEPS` steps per sample, the linear car's damper rates and
tyre forces taken exactly at every stage from an inverse FFT at twice that rate.
The departure is stepped in single precision: it is a fraction of each output, so
its rounding stays far below the integration error, and float32 cuts the two
``tanh`` per damper and stage that dominate the step to a sixth of their cost.
The departure starts from zero (the linear car's steady state) ``warmup_s`` before
the record, on the end of the periodic road, so that the record begins in the
road's steady state as a spectral drive does. For a linear car it is zero and
costs nothing.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.fft

from generator.model import (
    N_DOF,
    WHEEL_DOFS,
    StateSpace,
    matrices,
    state_space,
    transfer_function,
)
from generator.params import ParameterError, VehicleParams
from generator.road import RoadSpec

OUTPUT_ROWS = ("body_acc", "wheel_acc", "susp_defl")
GRAVITY_MPS2 = 9.80665
SUBSTEPS = 3
"""Runge-Kutta steps per sample of the time-domain path. Against ``solve_ivp``
(``tests/test_nonlinear.py``) at 200 Hz the path's RMS error is below 1e-4 of each
output's RMS (5e-5 on road C at 60 km/h with rebound ratio 2 and a knee at
0.15 m/s), its worst sample 2e-3. A tyre leaving the road is a sharper event: at 3
steps the RMS error reaches 4.6e-4 (road E, 90 km/h), at 6 steps 7e-5, so lift-off
takes twice as many."""
LIFTOFF_WIDTH = 0.01
"""Width of the tyre's softplus as a fraction of its static load (-)."""


@dataclass(frozen=True)
class DamperSpec:
    """How the dampers and tyres depart from the linear model.

    Parameters
    ----------
    rebound_ratio : float
        Low-speed rebound over compression coefficient (-), 1 to 3; 1 is symmetric.
    knee_mps : float
        Damper velocity of the blow-off knee (m/s); infinite: no knee.
    blowoff_slope : float
        Slope above the knee over the slope below it (-), in (0, 1].
    transition_mps : float
        Width of the change-over between the compression and rebound
        coefficients around zero velocity (m/s).
    tyre_liftoff : bool
        Let the tyres leave the road (no tensile tyre force).

    Examples
    --------
    >>> spec = DamperSpec(rebound_ratio=2.0)
    >>> [round(float(f), 1) for f in spec.force(1000.0, np.array([-0.5, 0.5]))]
    [-333.3, 666.7]
    """

    rebound_ratio: float = 1.0
    knee_mps: float = float("inf")
    blowoff_slope: float = 1.0
    transition_mps: float = 0.03
    tyre_liftoff: bool = False

    def __post_init__(self) -> None:
        if not 1.0 <= self.rebound_ratio <= 3.0:
            raise ParameterError(f"rebound_ratio must lie in [1, 3], got {self.rebound_ratio}")
        if not self.knee_mps > 0:
            raise ParameterError(f"knee_mps must be positive (inf: no knee), got {self.knee_mps}")
        if not 0.0 < self.blowoff_slope <= 1.0:
            raise ParameterError(f"blowoff_slope must lie in (0, 1], got {self.blowoff_slope}")
        if not (np.isfinite(self.transition_mps) and self.transition_mps > 0):
            raise ParameterError(f"transition_mps must be positive, got {self.transition_mps}")

    @property
    def digressive(self) -> bool:
        """Whether a knee bends the characteristic (a finite knee, a slope below 1)."""
        return math.isfinite(self.knee_mps) and self.blowoff_slope < 1.0

    @property
    def linear(self) -> bool:
        """Whether the car stays exactly linear (the spectral simulator applies)."""
        return self.rebound_ratio == 1.0 and not self.digressive and not self.tyre_liftoff

    def force(self, damping_ns_per_m: np.ndarray | float, v_mps: np.ndarray) -> np.ndarray:
        """Damper force ``F(v)`` (N) resisting the extension rate ``v_mps`` (m/s)."""
        c = np.asarray(damping_ns_per_m, dtype=float)
        v = np.asarray(v_mps, dtype=float)
        return c * v + self.departure(c, v)

    def departure(self, damping_ns_per_m: np.ndarray, v_mps: np.ndarray) -> np.ndarray:
        """``F(v) - c v`` (N), the departure from the linear damper, in few operations."""
        v = v_mps
        if self.digressive:  # g(v) - v = (1 - beta) (v_k tanh(v / v_k) - v)
            g = np.multiply(v, 1.0 / self.knee_mps)
            np.tanh(g, out=g)
            g *= self.knee_mps
            g -= v
            g *= 1.0 - self.blowoff_slope
        else:
            g = np.zeros_like(v)
        if self.rebound_ratio != 1.0:  # (1 + a tanh(v / v_t)) g(v) - v
            out = np.multiply(v, 1.0 / self.transition_mps)
            np.tanh(out, out=out)
            out *= (self.rebound_ratio - 1.0) / (self.rebound_ratio + 1.0)
            out *= g + v
            out += g
        else:
            out = g
        out *= damping_ns_per_m
        return out


def static_tyre_loads(params: VehicleParams) -> np.ndarray:
    """Static vertical load on each tyre (N), fl, fr, rl, rr.

    The body's centre of mass lies on its centreline, ``cg_to_front_m`` behind
    the front axle.
    """
    axle = params.sprung_mass_kg * np.array([params.cg_to_rear_m, params.cg_to_front_m])
    sprung = np.repeat(axle / params.wheelbase_m / 2.0, 2)
    return GRAVITY_MPS2 * (sprung + np.asarray(params.unsprung_mass_kg))


@dataclass(frozen=True)
class _Correction:
    """What :func:`correction` steps: ``M e'' + C e' + K e = -D^T phi(v) + E psi(f_t)``.

    ``e = q - q_lin`` is the departure of the coordinates from the linear car's
    exact response, ``phi(v) = F(v) - c v`` the dampers' departure from linear,
    ``psi`` the tyres', and ``v``, ``f_t`` the full car's damper extension rates
    and linear tyre forces. All rows act on batch-last arrays: the state
    ``x = [e, e']``, shape (14, drives).
    """

    probe: np.ndarray  # (15, 14) on x: e'' of the linear part, the damper rates, the tyre forces
    inject: np.ndarray  # (7, 8): -M^-1 D^T for phi, M^-1 on the wheels for psi
    damping: np.ndarray  # (4, 1): nominal suspension damping (N s/m)
    loads: np.ndarray  # (4, 1): static tyre loads (N)
    defl: np.ndarray  # (4, 7): suspension deflections from e (m)
    corners: np.ndarray  # (4, 7): body-corner heights from e (m)


def _correction_system(params: VehicleParams) -> tuple[_Correction, StateSpace]:
    """The correction's matrices and the linear car from road to damper rates and tyre forces."""
    m = matrices(params)
    D = m.G.copy()
    D[:, WHEEL_DOFS] = -np.eye(4)
    minv = 1.0 / np.diag(m.M)
    k_t = np.asarray(params.tyre_stiffness_actual_n_per_m)
    c_t = np.asarray(params.tyre_damping_actual_ns_per_m)
    wheels = np.eye(N_DOF)[WHEEL_DOFS]
    tyre_q, tyre_v = -k_t[:, None] * wheels, -c_t[:, None] * wheels
    probe = np.block(
        [
            [-minv[:, None] * m.K, -minv[:, None] * m.C],
            [np.zeros((4, N_DOF)), D],
            [tyre_q, tyre_v],
        ]
    )
    system = _Correction(
        probe=probe,
        inject=np.hstack([-minv[:, None] * D.T, minv[:, None] * wheels.T]),
        damping=np.asarray(params.damper_ns_per_m, dtype=float)[:, None],
        loads=static_tyre_loads(params)[:, None],
        defl=D,
        corners=m.G,
    )
    # The linear car's damper rates D q' and tyre forces k_t (z_r - z_u) + c_t (z_r' - z_u').
    lin = state_space(params)
    probe = np.vstack([np.hstack([np.zeros((4, N_DOF)), D]), np.hstack([tyre_q, tyre_v])])
    probe_u = np.vstack([np.zeros((4, 8)), np.hstack([np.diag(k_t), np.diag(c_t)])])
    return system, StateSpace(lin.A, lin.B, probe, probe_u, "road_disp_vel", ("probe",))


def _oversampled(
    h_probe: np.ndarray, road_in: np.ndarray, n: int, factor: int, block: int = 32
) -> np.ndarray:
    """The linear car's probe signals at ``factor`` x the sample rate.

    ``h_probe`` (nf, 8, 8) applied to the real-FFT road ``road_in`` (b, 8, nf),
    then inverse-transformed, ``block`` drives at a time to keep the complex
    intermediates small. Returns float32 samples of shape (n factor, 8, b):
    single precision halves the largest array of the integration and is far
    finer than its error.
    """
    nf, n_drives = road_in.shape[-1], road_in.shape[0]
    out = np.empty((n * factor, h_probe.shape[1], n_drives), dtype=np.float32)
    big = np.zeros((min(block, n_drives), h_probe.shape[1], n * factor // 2 + 1), np.complex64)
    for j in range(0, n_drives, block):
        part = big[: min(block, n_drives - j)]
        part[..., :nf] = np.einsum("fpm,bmf->bpf", h_probe, road_in[j : j + block])
        part[..., :nf] *= factor
        if n % 2 == 0:  # the Nyquist bin of n samples is a cosine: split it over +-f
            part[..., nf - 1] *= 0.5
        out[..., j : j + block] = scipy.fft.irfft(part, n=n * factor, axis=-1).transpose(2, 1, 0)
    return out


def correction(
    params: VehicleParams,
    dampers: DamperSpec,
    road_spectra: np.ndarray,
    n: int,
    fs_hz: float,
    *,
    outputs: tuple[str, ...] = ("body_acc",),
    substeps: int | None = None,
    warmup_s: float = 10.0,
) -> np.ndarray:
    """What the dampers' and tyres' nonlinearity adds to the linear car's outputs.

    The linear car's response to the periodic road is exact in the frequency
    domain (:mod:`generator.simulate`); only the departure ``e = x - x_lin`` is
    integrated in time, driven by the nonlinear forces ``phi`` and ``psi``
    evaluated on the full state. It starts from zero, i.e. from the linear car's
    steady state, ``warmup_s`` before the record.

    Parameters
    ----------
    params : VehicleParams
        The car; its dampers' nominal coefficients are ``c`` of the characteristic.
    dampers : DamperSpec
        The dampers' characteristic and the tyres' lift-off.
    road_spectra : ndarray, shape (drives, 4, n // 2 + 1), complex
        Road heights under fl, fr, rl, rr as real-FFT spectra (``irfft`` gives
        metres at the sample instants), as :func:`generator.road.track_weights`
        makes them.
    n : int
        Samples per drive; the road repeats after ``n / fs_hz`` seconds.
    fs_hz : float
        Sample rate (Hz).
    outputs : tuple of str
        Output groups, as :func:`generator.model.state_space` names them.
    substeps : int, optional
        Runge-Kutta steps per sample; by default :data:`SUBSTEPS`, twice that
        with tyre lift-off (see there).
    warmup_s : float
        Time driven before the record begins (s).

    Returns
    -------
    ndarray, shape (drives, 4 len(outputs), n)
        The outputs' corrections at the sample instants, 4 channels per group,
        zero for a linear ``dampers``.
    """
    unknown = [name for name in outputs if name not in OUTPUT_ROWS]
    if unknown or not outputs:
        raise ParameterError(f"outputs must be a non-empty subset of {OUTPUT_ROWS}, got {outputs}")
    if substeps is None:
        substeps = 2 * SUBSTEPS if dampers.tyre_liftoff else SUBSTEPS
    if substeps < 1:
        raise ParameterError(f"substeps must be at least 1, got {substeps}")
    if not (np.isfinite(warmup_s) and warmup_s >= 0):
        raise ParameterError(f"warmup_s must be >= 0, got {warmup_s}")
    n_drives = road_spectra.shape[0]
    if dampers.linear:
        return np.zeros((n_drives, 4 * len(outputs), n))
    sys, to_probe = _correction_system(params)
    f = np.fft.rfftfreq(n, 1.0 / fs_hz)
    h_probe = transfer_function(to_probe, f)  # (nf, 8, 8) on [z_r, z_r']
    road_in = np.concatenate([road_spectra, road_spectra * (2j * np.pi * f)], axis=1)
    factor = 2 * substeps
    base = _oversampled(h_probe, road_in, n, factor)  # (n f, 8, b)
    liftoff = dampers.tyre_liftoff
    # Without lift-off the tyre rows and forces are not needed.
    used = N_DOF + (8 if liftoff else 4)
    probe = sys.probe[:used].astype(np.float32)
    inject = sys.inject[:, : used - N_DOF].astype(np.float32)
    damping, loads = sys.damping.astype(np.float32), sys.loads.astype(np.float32)
    eps = np.float32(LIFTOFF_WIDTH) * loads
    forces = np.zeros((used - N_DOF, n_drives), dtype=np.float32)  # phi, then psi

    def rate(x: np.ndarray, lin: np.ndarray) -> np.ndarray:
        """x' = [e', e'']."""
        y = probe @ x
        v = y[7:11]
        v += lin[:4]
        forces[:4] = dampers.departure(damping, v)
        if liftoff:
            total = y[11:]
            total += lin[4:]
            total += loads
            total /= eps
            # Off the road's last 1e-17 of the load the softplus is the identity.
            if total.min() < 40.0:
                forces[4:] = (np.logaddexp(0.0, total) - total) * eps
            else:
                forces[4:] = 0.0
        k = np.empty_like(x)
        k[:N_DOF] = x[N_DOF:]
        np.matmul(inject, forces, out=k[N_DOF:])
        k[N_DOF:] += y[:N_DOF]
        return k

    h = np.float32(1.0 / (fs_hz * substeps))
    half, sixth = np.float32(0.5) * h, h / np.float32(6.0)
    warm = round(warmup_s * fs_hz)
    x = np.zeros((2 * N_DOF, n_drives), dtype=np.float32)
    q_rec = np.empty((n, N_DOF, n_drives), dtype=np.float32)
    a_rec = np.empty((n, N_DOF, n_drives), dtype=np.float32)
    period = n * factor
    for step in range((warm + n) * substeps):
        i0 = ((step - warm * substeps) * 2) % period
        b0, bh, b1 = base[i0], base[(i0 + 1) % period], base[(i0 + 2) % period]
        k1 = rate(x, b0)
        sample, within = divmod(step - warm * substeps, substeps)
        if sample >= 0 and within == 0:
            q_rec[sample], a_rec[sample] = x[:N_DOF], k1[N_DOF:]
        k2 = rate(x + half * k1, bh)
        k3 = rate(x + half * k2, bh)
        k4 = rate(x + h * k3, b1)
        k2 += k3
        k2 *= 2.0
        k2 += k1
        k2 += k4
        k2 *= sixth
        x += k2
    groups = {
        "body_acc": lambda: sys.corners @ a_rec,
        "wheel_acc": lambda: a_rec[:, WHEEL_DOFS],
        "susp_defl": lambda: sys.defl @ q_rec,
    }
    return np.concatenate([groups[name]() for name in outputs], axis=1).transpose(2, 1, 0)


def damper_rate_rms(params: VehicleParams, road: RoadSpec, fs_hz: float, n: int) -> np.ndarray:
    """RMS of each damper's extension rate on ``road`` (m/s), fl, fr, rl, rr.

    From the linear car's transfer function and the road's cross-spectral
    density, on the harmonics of a drive of ``n`` samples at ``fs_hz`` below the
    Nyquist frequency, which is what :func:`generator.simulate.simulate_drives`
    puts into a drive.
    """
    f = np.fft.rfftfreq(n, 1.0 / fs_hz)[1:]
    f = f[f < fs_hz / 2]
    h = transfer_function(state_space(params, outputs=("susp_defl",), inputs="road_disp"), f)
    h = h * (2j * np.pi * f)[:, None, None]
    track = params.half_track_front_m + params.half_track_rear_m
    s = road.input_psd(f, params.wheelbase_m, track)
    power = np.einsum("fim,fmk,fik->fi", h, s, h.conj()).real
    return np.sqrt(power.sum(axis=0) * fs_hz / n)


def equivalent_linear(
    params: VehicleParams,
    dampers: DamperSpec,
    road: RoadSpec,
    fs_hz: float = 200.0,
    duration_s: float = 60.0,
    iterations: int = 20,
) -> VehicleParams:
    """The linear car whose dampers dissipate as the nonlinear ones do on ``road``.

    Statistical linearisation: for a damper rate ``v`` that is Gaussian with
    the RMS ``sigma`` of :func:`damper_rate_rms`, the coefficient minimising the
    mean-square force error is ``c_eq = E[v F(v)] / sigma^2`` (Gauss-Hermite
    quadrature, 40 nodes). ``sigma`` depends on ``c_eq``, so the two are
    iterated to a fixed point. The mean force an asymmetric damper adds (it
    pulls the body down) only offsets the deflections and is left out; so is the
    tyres' lift-off, which the equivalent car cannot have.

    Returns
    -------
    VehicleParams
        ``params`` with ``damper_ns_per_m`` replaced by ``c_eq``.

    Examples
    --------
    >>> from generator import presets
    >>> car = presets.paper()
    >>> eq = equivalent_linear(car, DamperSpec(knee_mps=0.05, blowoff_slope=0.3), RoadSpec("C", 90))
    >>> bool(all(e < c for e, c in zip(eq.damper_ns_per_m, car.damper_ns_per_m)))
    True
    """
    if dampers.linear:
        return params
    nodes, weights = np.polynomial.hermite_e.hermegauss(40)
    weights = weights / weights.sum()
    c = np.asarray(params.damper_ns_per_m, dtype=float)
    n = round(duration_s * fs_hz)
    eq = params
    for _ in range(iterations):
        sigma = damper_rate_rms(eq, road, fs_hz, n)
        v = sigma[:, None] * nodes[None, :]
        c_eq = (weights * v * dampers.force(c[:, None], v)).sum(axis=1) / sigma**2
        done = np.allclose(c_eq, eq.damper_ns_per_m, rtol=1e-9, atol=0.0)
        eq = params.replace(damper_ns_per_m=tuple(float(x) for x in c_eq))
        if done:
            break
    return eq
