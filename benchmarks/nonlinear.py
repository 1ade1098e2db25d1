"""Nonlinear cars: the time-domain path's speed and error; what the equivalent-linear car misses.

1. Throughput on one core of 60 s drives at 200 Hz on road B at 70 km/h: the
   exact spectral path of the linear car, the time-domain path of a nonlinear one
   (rebound ratio 1.5, knee 0.2 m/s, slope 0.4 above it), the same with tyre
   lift-off, and ``scipy.integrate.solve_ivp`` (DOP853, rtol 1e-10) on the same
   equations and road, the road evaluated as its cosines; with the ratio of the
   time-domain path to ``solve_ivp`` and its error against it (road C, 60 km/h).
2. The equivalent-linear car (:func:`generator.nonlinear.equivalent_linear`)
   against the time-domain path on the same roads, A to C at 20, 60 and 120 km/h:
   body-acceleration band powers and the SSI-identified body and wheel-hop
   frequencies (paired, median over drives).

    python benchmarks/nonlinear.py [--drives 512] [--pairs 8]
"""

from __future__ import annotations

import sys
import time

import numpy as np
from _common import median_seconds
from scipy.integrate import solve_ivp

from common.cli import ArgumentParser, run_main, whole_number
from common.errors import ProjectError
from features.analysis import analyse
from generator import RoadSpec, presets, simulate_drives
from generator.model import StateSpace, matrices, state_space, transfer_function
from generator.nonlinear import (
    LIFTOFF_WIDTH,
    DamperSpec,
    correction,
    equivalent_linear,
    static_tyre_loads,
)
from generator.road import draw_phasors, track_weights

PROG = "benchmarks/nonlinear.py"
FS = 200.0
DAMPERS = DamperSpec(rebound_ratio=1.5, knee_mps=0.2, blowoff_slope=0.4)
BANDS_HZ = ((0.5, 4.0), (4.0, 8.0), (8.0, 20.0))
OUTPUTS = ("body_acc", "wheel_acc", "susp_defl")


def _reference(car, dampers, spectra, n, warmup_s):
    """solve_ivp on ``x' = A x + B u`` with the dampers' and tyres' nonlinear forces."""
    m = matrices(car)
    D = m.G.copy()
    D[:, 3:] = -np.eye(4)
    minv = 1.0 / np.diag(m.M)
    c_s = np.array(car.damper_ns_per_m)
    k_t, c_t = (
        np.array(car.tyre_stiffness_actual_n_per_m),
        np.array(car.tyre_damping_actual_ns_per_m),
    )
    loads = static_tyre_loads(car)
    eps = LIFTOFF_WIDTH * loads
    f = np.fft.rfftfreq(n, 1.0 / FS)
    weight = np.full(f.size, 2.0 / n)
    weight[0] = 1.0 / n
    C_rest = m.C - D.T @ (c_s[:, None] * D)

    def rhs(t, x):
        q, qd = x[:7], x[7:]
        phase = spectra * (weight * np.exp(2j * np.pi * f * t))
        z, zd = phase.real.sum(-1), (phase * (2j * np.pi * f)).real.sum(-1)
        force = -m.K @ q - C_rest @ qd - D.T @ dampers.force(c_s, D @ qd) + m.F_k @ z + m.F_c @ zd
        if dampers.tyre_liftoff:
            tyre = loads + k_t * (z - q[3:]) + c_t * (zd - qd[3:])
            force[3:] += eps * np.logaddexp(0.0, tyre / eps) - tyre
        return np.concatenate([qd, minv * force])

    ss = state_space(car)
    to_state = StateSpace(ss.A, ss.B, np.eye(14), np.zeros((14, 8)), "road_disp_vel", ("x",))
    u = np.concatenate([spectra, spectra * (2j * np.pi * f)])
    x_spectra = np.einsum("fpm,mf->pf", transfer_function(to_state, f), u)
    x0 = (x_spectra * weight * np.exp(-2j * np.pi * f * warmup_s)).real.sum(-1)
    t = np.arange(n) / FS
    start = time.perf_counter()
    sol = solve_ivp(rhs, (-warmup_s, t[-1]), x0, "DOP853", t_eval=t, rtol=1e-10, atol=1e-12)
    seconds = time.perf_counter() - start
    acc = np.array([rhs(ti, xi)[7:] for ti, xi in zip(sol.t, sol.y.T, strict=True)])
    out = np.concatenate([(acc @ m.G.T).T, acc[:, 3:].T, D @ sol.y[:7]])
    return out, seconds


def _throughput(args) -> None:
    car = presets.paper()
    road = RoadSpec("B", 70)
    rows = {}
    for name, dampers in (
        ("spectral path, linear car", None),
        ("time-domain path, nonlinear dampers", DAMPERS),
        ("time-domain path, + tyre lift-off", DamperSpec(1.5, 0.2, 0.4, tyre_liftoff=True)),
    ):
        t = median_seconds(
            lambda d=dampers: simulate_drives(car, args.drives, road=road, dampers=d, seed=0), 1
        )
        rows[name] = args.drives / t
    n, warmup_s = round(10 * FS), 2.0
    track = car.half_track_front_m + car.half_track_rear_m
    w = track_weights(RoadSpec("C", 60), n, FS, car.wheelbase_m, track)
    spectra = np.einsum("fji,bif->bjf", w, draw_phasors(np.random.default_rng(3), 1, n))
    ref, seconds = _reference(car, DAMPERS, spectra[0], n, warmup_s)
    # solve_ivp's cost per simulated second, scaled to a 60 s drive with 10 s warm-up.
    rows["solve_ivp (DOP853, rtol 1e-10)"] = 1.0 / (seconds * 70.0 / (10.0 + warmup_s))
    for name, rate in rows.items():
        ratio = rate / rows["solve_ivp (DOP853, rtol 1e-10)"]
        print(f"{name:40s} {rate:9.2f} drives/s  ({ratio:7.1f}x solve_ivp)")
    f = np.fft.rfftfreq(n, 1.0 / FS)
    h = transfer_function(state_space(car, outputs=OUTPUTS, inputs="road_disp"), f)
    linear = np.fft.irfft(np.einsum("fpm,mf->pf", h, spectra[0]), n=n, axis=-1)
    path = linear + correction(car, DAMPERS, spectra, n, FS, outputs=OUTPUTS, warmup_s=warmup_s)[0]
    scale = ref.std(axis=-1)
    rms = np.sqrt(np.mean((path - ref) ** 2, axis=-1)) / scale
    worst = np.abs(path - ref).max(axis=-1) / scale
    for k, name in enumerate(OUTPUTS):
        group = slice(4 * k, 4 * k + 4)
        print(
            f"error against solve_ivp, {name:9s}: RMS {rms[group].max():.1e}, worst sample "
            f"{worst[group].max():.1e} of the output's RMS (road C, 60 km/h, 10 s)"
        )


def _band_powers(acc: np.ndarray) -> np.ndarray:
    f = np.fft.rfftfreq(acc.shape[0], 1.0 / FS)
    p = np.abs(np.fft.rfft(acc, axis=0)) ** 2
    return np.array([p[(f >= lo) & (f < hi)].sum(axis=0) for lo, hi in BANDS_HZ])


def _frequencies(acc: np.ndarray) -> dict[str, float]:
    return {m.label: m.f_hz for m in analyse(acc, FS).modes if m.label}


def _equivalent(args) -> None:
    car = presets.paper()
    print(
        "\n| road | km/h | c_eq / c | band power 0.5-4 / 4-8 / 8-20 Hz, equivalent / time "
        "domain - 1 (worst channel) | body modes (median, worst) | wheel hops (median, worst) |"
    )
    print("|---|---|---|---|---|---|")
    for road_class in "ABC":
        for speed in (20, 60, 120):
            road = RoadSpec(road_class, speed)
            nl = simulate_drives(car, args.pairs, road=road, dampers=DAMPERS, seed=11)
            eq_car = equivalent_linear(car, DAMPERS, road)
            eq = simulate_drives(eq_car, args.pairs, road=road, seed=11)
            p_nl = np.mean([_band_powers(d.acc) for d in nl], axis=0)
            p_eq = np.mean([_band_powers(d.acc) for d in eq], axis=0)
            rel = p_eq / p_nl - 1
            band = rel[np.arange(len(BANDS_HZ)), np.abs(rel).argmax(axis=1)]
            shifts: dict[str, list[float]] = {"body": [], "wheel": []}
            for a, b in zip(nl, eq, strict=True):
                fa, fb = _frequencies(a.acc), _frequencies(b.acc)
                for label in set(fa) & set(fb):
                    group = "wheel" if label.startswith("wheel") else "body"
                    shifts[group].append(abs(fb[label] / fa[label] - 1))
            ratio = np.mean(eq_car.damper_ns_per_m) / np.mean(car.damper_ns_per_m)
            cells = [
                f"{100 * np.median(shifts[g]):.2f} %, {100 * np.max(shifts[g]):.2f} %"
                if shifts[g]
                else "-"
                for g in ("body", "wheel")
            ]
            print(
                f"| {road_class} | {speed} | {ratio:.2f} | "
                + " / ".join(f"{100 * b:+.1f} %" for b in band)
                + f" | {cells[0]} | {cells[1]} |"
            )
    print(
        f"\n{args.pairs} pairs of 60 s drives per row on the same roads; dampers: rebound "
        "ratio 1.5, knee 0.2 m/s, slope 0.4 above it; frequencies from features.analysis."
    )


def main(argv: list[str] | None = None) -> int:
    parser = ArgumentParser(prog=PROG, description=__doc__.split("\n")[0])
    parser.add_argument("--drives", type=whole_number(1), default=512)
    parser.add_argument("--pairs", type=whole_number(1), default=8)
    args = parser.parse_args(argv)
    _throughput(args)
    _equivalent(args)
    return 0


if __name__ == "__main__":
    sys.exit(run_main(PROG, main, None, (ProjectError,)))
