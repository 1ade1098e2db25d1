"""Does the SSI pipeline see a deflated tyre in its wheel-hop modes?

For every wheel, deflation (20 and 40 % by default), sensor-noise level (0 and
1 %) and seed, a 60 s drive of the ``paper`` vehicle (ISO 8608 class B,
40 km/h, 200 Hz) with that tyre deflated, and the healthy drive on the same
road (same seed), are analysed with :func:`features.analysis.analyse`. Printed
per row:

``found``
    share of seeds whose deflated drive has a mode labelled ``wheel_W``;
``lowered``
    share of seeds where that mode's frequency is below 0.95 x the healthy
    drive's ``wheel_W`` frequency (a seed without either mode counts as a miss);
``median f``
    median identified ``wheel_W`` frequency of the deflated drives (Hz), next to
    the model's damped pole ``|lambda| / 2 pi`` (Hz) and the healthy drives'
    median.

    python benchmarks/wheel_detection.py [--seeds 10] [--speeds 40 90]
        [--deflations 20 40] [--noise 0 0.01] [--duration 60]
"""

from __future__ import annotations

import argparse

import numpy as np
from _common import median_seconds  # noqa: F401  (pins BLAS threads before numpy)

from features.analysis import analyse
from generator import modes_by_label, presets, simulate_drive

WHEELS = ("fl", "fr", "rl", "rr")
FS = 200.0


def wheel_frequency(acc: np.ndarray, wheel: str) -> float:
    """Identified frequency of the mode labelled ``wheel_<wheel>`` (Hz), NaN if not found."""
    mode = analyse(acc, FS).by_label().get(f"wheel_{wheel}")
    return float("nan") if mode is None else mode.f_hz


def main() -> None:
    """Command-line entry point: print the detection table."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--speeds", type=float, nargs="+", default=[40.0, 90.0])
    parser.add_argument("--deflations", type=float, nargs="+", default=[20.0, 40.0])
    parser.add_argument("--noise", type=float, nargs="+", default=[0.0, 0.01])
    parser.add_argument("--duration", type=float, default=60.0)
    parser.add_argument("--wheels", nargs="+", default=list(WHEELS), choices=WHEELS)
    args = parser.parse_args()
    print(
        f"paper preset, class B, {args.duration:g} s, 200 Hz, {args.seeds} seeds; "
        "lowered = f(wheel_W) < 0.95 f_healthy(wheel_W)"
    )
    print(
        f"{'speed':>5s} {'noise':>5s} {'wheel':>5s} {'defl':>5s} {'found':>6s} {'lowered':>8s} "
        f"{'median f':>9s} {'model f':>8s} {'healthy f':>10s}"
    )
    totals = []
    for speed in args.speeds:
        for noise in args.noise:
            kw = {"speed_kmh": speed, "duration_s": args.duration, "noise": noise}
            healthy = {
                seed: analyse(simulate_drive(presets.paper(), seed=seed, **kw).acc, FS).by_label()
                for seed in range(args.seeds)
            }
            for wheel in args.wheels:
                label = f"wheel_{wheel}"
                f_ok = np.array(
                    [healthy[s][label].f_hz if label in healthy[s] else np.nan for s in healthy]
                )
                for pct in args.deflations:
                    params = presets.paper().with_deflation(**{wheel: pct})
                    f_model = modes_by_label(params)[label].f_hz
                    f_bad = np.array(
                        [
                            wheel_frequency(simulate_drive(params, seed=s, **kw).acc, wheel)
                            for s in range(args.seeds)
                        ]
                    )
                    found = np.isfinite(f_bad).mean()
                    with np.errstate(invalid="ignore"):
                        lowered = np.mean(f_bad < 0.95 * f_ok)
                    totals.append((pct, found, lowered))
                    med = np.nanmedian(f_bad) if np.isfinite(f_bad).any() else np.nan
                    med_ok = np.nanmedian(f_ok) if np.isfinite(f_ok).any() else np.nan
                    print(
                        f"{speed:5g} {noise:5.0%} {wheel:>5s} {pct:4g}% {found:6.0%} "
                        f"{lowered:8.0%} {med:9.3f} {f_model:8.3f} {med_ok:10.3f}",
                        flush=True,
                    )
    for pct in args.deflations:
        rows = np.array([(f, lo) for p, f, lo in totals if p == pct])
        print(
            f"all rows, {pct:g} %: found {rows[:, 0].mean():.0%}, lowered {rows[:, 1].mean():.0%}"
        )


if __name__ == "__main__":
    main()
