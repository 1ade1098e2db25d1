"""The identification on three record families, the paper's car, 120 s drives.

- ``white``: four independent white road velocities, simulated by a car assembled
  apart from ``generator`` and ``scipy.signal.lsim`` (:mod:`independent_car`): the
  input SSI assumes, on records the project did not make;
- ``road 40`` and ``road 90``: the project's ISO 8608 class B roads at 40 and
  90 km/h (coherent tracks, the wheelbase delay).

All with 1 % sensor noise at 200 Hz, analysed by :func:`features.analysis.analyse`.
Printed per family and mode: found (a mode with its label), the median absolute
frequency and damping errors against the car's poles (``f = |lambda| / 2 pi``,
``zeta = -Re(lambda) / |lambda|``), the wheel-hop modes within 2 %, and the
median time per record.

    python benchmarks/ssi_families.py [--seeds 20] [--duration-s 120]
"""

from __future__ import annotations

import sys
import time

import numpy as np
from _common import median_seconds  # noqa: F401  (pins BLAS threads before numpy)
from independent_car import Car, white_drive

from common.cli import ArgumentParser, run_main, whole_number
from common.errors import ProjectError
from features.analysis import analyse
from generator import modes_by_label, presets, simulate_drive

PROG = "benchmarks/ssi_families.py"
FS = 200.0
BODY = ("bounce", "pitch", "roll")
WHEELS = ("wheel_fl", "wheel_fr", "wheel_rl", "wheel_rr")


def _drive(family: str, seed: int, duration_s: float) -> np.ndarray:
    if family == "white":
        return white_drive(Car.paper(), duration_s, FS, seed)
    speed = float(family.split()[1])
    car = presets.paper()
    return simulate_drive(car, speed_kmh=speed, duration_s=duration_s, noise=0.01, seed=seed).acc


def main(argv: list[str] | None = None) -> int:
    parser = ArgumentParser(prog=PROG, description=__doc__.split("\n")[0])
    parser.add_argument("--seeds", type=whole_number(1), default=20)
    parser.add_argument("--duration-s", type=float, default=120.0)
    args = parser.parse_args(argv)
    truth = modes_by_label(presets.paper())
    poles = Car.paper().poles()
    gap = np.max(
        np.abs(np.sort(np.abs(poles)) / (2 * np.pi) - sorted(m.f_hz for m in truth.values()))
    )
    print(f"independent car's poles against generator.modal_analysis: {gap:.1e} Hz apart\n")
    print("| family | mode | found | median f error | median zeta error |")
    print("|---|---|---|---|---|")
    for family in ("white", "road 40", "road 90"):
        f_err: dict[str, list[float]] = {m: [] for m in (*BODY, *WHEELS)}
        z_err: dict[str, list[float]] = {m: [] for m in (*BODY, *WHEELS)}
        seconds = []
        for seed in range(args.seeds):
            acc = _drive(family, seed, args.duration_s)
            start = time.perf_counter()
            modes = {m.label: m for m in analyse(acc, FS).modes if m.label}
            seconds.append(time.perf_counter() - start)
            for label in f_err:
                if label in modes:
                    f_err[label].append(modes[label].f_hz / truth[label].f_hz - 1)
                    z_err[label].append(modes[label].zeta / truth[label].zeta - 1)
        for label in BODY:
            found = len(f_err[label])
            f_med = 100 * np.median(np.abs(f_err[label])) if found else np.nan
            z_med = 100 * np.median(np.abs(z_err[label])) if found else np.nan
            print(f"| {family} | {label} | {found}/{args.seeds} | {f_med:.1f} % | {z_med:.0f} % |")
        within = sum(int(np.sum(np.abs(f_err[w]) <= 0.02)) for w in WHEELS)
        wheel_f = 100 * np.median(np.abs(np.concatenate([f_err[w] for w in WHEELS])))
        print(
            f"| {family} | wheel hops | {within}/{4 * args.seeds} within 2 % | {wheel_f:.1f} % "
            f"| {1000 * np.median(seconds):.0f} ms a record |"
        )
    return 0


if __name__ == "__main__":
    sys.exit(run_main(PROG, main, None, (ProjectError,)))
