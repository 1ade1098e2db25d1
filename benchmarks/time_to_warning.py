"""Time to a tyre warning, and false warnings per hour, in the regulations' tests.

UN R141 asks for a warning within 10 minutes once a tyre has lost 20 % of its
pressure (from 40 km/h), US FMVSS 138 within 20 minutes at 25 % (50-100 km/h)
(``shared/reference/facts.md``). Here a drive is one car, drawn once from the
model's training randomisation (a car of the training fleet, tolerances,
payload, sensors, road class, speed within the test's range), driving
consecutive windows of the model's length, each on a new stretch of road; the
faulty tyre is deflated from the start, as in those tests. The model diagnoses
every window, and a warning is raised when ``--confirm`` consecutive windows
name the same faulty wheel (:func:`models.metrics.confirmed_warnings`).
Printed for each rule: per test, the drives warned in time with the right
wheel, those warned first for another wheel, and the times to the warning; for
healthy drives as long as the longer test, the drives with a false warning
(Wilson's 95 % interval) and the false warnings per hour of driving.

With ``--calibrated`` the monitor is the calibrated model beside ``--model``
(``calibrated.pt``): each drive is a car of the wide fleet, never seen in training,
learnt from its reference drives at the reset, then driven with the tyre deflated
against the reset (all four also moved by the temperature), and every window is
judged against the references.

    python benchmarks/time_to_warning.py --model runs/default/model.pt [--drives 25]
        [--seed 3600] [--confirm 1 2 3] [--workers 2] [--calibrated]
"""

from __future__ import annotations

import dataclasses
import math
import os
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np
from _common import median_seconds  # noqa: F401  (pins BLAS threads before numpy)
from false_alarms import wilson_interval

from common.cli import ArgumentParser, run_main, whole_number
from common.workers import prepare_worker
from features.errors import FeaturesError
from features.vector import extract_features
from generator.calibration import (
    CalibratedCar,
    CalibratedConfig,
    FleetRanges,
    draw_drift,
    with_drift,
)
from generator.env import TyreFaultEnv
from generator.params import CORNERS, ParameterError
from generator.scenario import ScenarioRanges, draw_scenario
from models.calibrated import five_class, load_calibrated
from models.checkpoint import load_checkpoint
from models.config import TrainedSetup
from models.metrics import confirmed_warnings

PROG = "benchmarks/time_to_warning.py"
TESTS = (
    # name, deflation (%), speed range (km/h), time limit (min)
    ("UN R141", 20.0, (40.0, None), 10.0),
    ("FMVSS 138", 25.0, (50.0, 100.0), 20.0),
)
"""The regulations' warning tests; a speed limit of None keeps the training range's."""


@dataclasses.dataclass(frozen=True)
class DriveSpec:
    """What one simulated drive needs (picklable, for the worker processes)."""

    preset: str
    ranges: ScenarioRanges
    pinned: dict
    windows: int
    window_s: float
    fs_hz: float


def drive_features(spec: DriveSpec, seed: np.random.SeedSequence) -> np.ndarray:
    """Feature vectors of the consecutive windows of one drive, shape (windows, features)."""
    env = TyreFaultEnv(
        preset=spec.preset, ranges=spec.ranges, duration_s=spec.window_s, fs_hz=spec.fs_hz
    )
    rng = np.random.default_rng(seed)
    scenario = draw_scenario(rng, spec.ranges, spec.pinned)
    windows = [env.simulate_window(scenario, rng) for _ in range(spec.windows)]
    return np.array([extract_features(w.astype(np.float64), spec.fs_hz) for w in windows])


@dataclasses.dataclass(frozen=True)
class CalibratedSpec:
    """One calibrated drive: a fleet car, its references, then ``windows`` test windows."""

    ranges: FleetRanges
    wheel: str
    deflation_pct: float
    windows: int
    reference_drives: int
    window_s: float
    fs_hz: float


def calibrated_drive_features(
    spec: CalibratedSpec, seed: np.random.SeedSequence
) -> tuple[np.ndarray, np.ndarray]:
    """Feature vectors of the test windows (windows, F) and of the references (K, F).

    The car, its reset, payload, road class, speed, noise and the tyres' losses
    (the deflated one's and every tyre's temperature shift) are drawn once per drive;
    every window is a new stretch of road.
    """
    rng = np.random.default_rng(seed)
    r = spec.ranges
    config = CalibratedConfig(
        episodes=1,
        seed=0,
        reference_drives=spec.reference_drives,
        duration_s=spec.window_s,
        fs_hz=spec.fs_hz,
        ranges=r,
    )
    car = CalibratedCar.draw(rng, r)
    refs = car.references(config, rng)
    loss = np.zeros(4)
    if spec.wheel != "none":
        loss[CORNERS.index(spec.wheel)] = spec.deflation_pct
    loss = with_drift(loss, *draw_drift(rng, r))
    drive = car.test_drive(loss, rng, r)
    windows = np.array([car.features(drive, config, rng) for _ in range(spec.windows)])
    return windows, refs


def report(labels: dict, args: Any, window_s: float, longest: float) -> None:
    """Per confirmation count: per test, the drives warned in time for the right wheel,
    those warned first for another, the times; the healthy drives' false warnings."""
    for confirm in args.confirm:
        print(f"\nwarning after {confirm} consecutive window(s) name the same wheel")
        for name, deflation, _, minutes in TESTS:
            in_time, wrong, times = 0, 0, []
            for wheel in CORNERS:
                for k in range(args.drives):
                    warned = confirmed_warnings(labels[(name, wheel, k)], confirm)
                    if not warned:
                        continue
                    window, label = warned[0]
                    if label != CORNERS.index(wheel) + 1:
                        wrong += 1
                        continue
                    times.append((window + 1) * window_s / 60.0)
                    in_time += times[-1] <= minutes
            n = len(CORNERS) * args.drives
            spread = f", {min(times):.0f}-{max(times):.0f} min" if times else ""
            print(
                f"  {name} ({deflation:g} %, within {minutes:g} min): {in_time} of {n} drives "
                f"warned in time for the right wheel, {wrong} first for another wheel; "
                f"median time {np.median(times) if times else math.nan:.0f} min{spread}"
            )
        healthy = [labels[("healthy", "none", k)] for k in range(args.healthy)]
        counts = [len(confirmed_warnings(x, confirm)) for x in healthy]
        warned = sum(c > 0 for c in counts)
        low, high = wilson_interval(warned, args.healthy)
        hours = args.healthy * len(healthy[0]) * window_s / 3600.0
        print(
            f"  healthy ({longest:g} min drives): {warned} of {args.healthy} with a false "
            f"warning (95 % interval {100 * low:.0f}-{100 * high:.0f} %), "
            f"{sum(counts) / hours:.2f} false warnings per hour"
        )


def calibrated_main(args: Any) -> int:
    """The regulations' tests with the calibrated model on cars of the wide fleet."""
    calibrated = load_calibrated(Path(args.model).parent / "calibrated.pt")
    run = calibrated.config_
    window_s, fs_hz = float(run.get("duration_s", 60.0)), float(run.get("fs", 200.0))
    references = int(run.get("reference_drives", 3))
    base = FleetRanges()

    def spec(wheel: str, deflation: float, speed: tuple, minutes: float) -> CalibratedSpec:
        lo, hi = max(speed[0], base.speed_kmh[0]), speed[1] or base.speed_kmh[1]
        ranges = dataclasses.replace(base, speed_kmh=(lo, hi))
        windows = math.ceil(60.0 * minutes / window_s)
        return CalibratedSpec(ranges, wheel, deflation, windows, references, window_s, fs_hz)

    longest = max(minutes for *_, minutes in TESTS)
    jobs = {
        ("healthy", "none", k): spec("none", 0.0, (0.0, None), longest) for k in range(args.healthy)
    }
    for name, deflation, speed, minutes in TESTS:
        for wheel in CORNERS:
            for k in range(args.drives):
                jobs[(name, wheel, k)] = spec(wheel, deflation, speed, minutes)
    seeds = np.random.SeedSequence(args.seed).spawn(len(jobs))
    with ProcessPoolExecutor(max_workers=args.workers, initializer=prepare_worker) as pool:
        drives = dict(
            zip(jobs, pool.map(calibrated_drive_features, jobs.values(), seeds), strict=True)
        )
    labels = {}
    for key, (x, refs) in drives.items():
        r = np.broadcast_to(refs, (len(x), *refs.shape))
        labels[key] = five_class(calibrated.predict_low(x, r), calibrated.predict_loss(x, r))
    print(
        f"{args.model} (calibrated, {references} reference drives a car of the wide fleet): "
        f"{window_s:g} s windows, master seed {args.seed}"
    )
    report(labels, args, window_s, longest)
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = ArgumentParser(prog=PROG, description=__doc__.split("\n\n")[0])
    parser.add_argument("--model", required=True)
    parser.add_argument("--drives", type=whole_number(1), default=25, help="per wheel and test")
    parser.add_argument("--healthy", type=whole_number(1), default=100, help="healthy drives")
    parser.add_argument("--seed", type=whole_number(0), default=3600)
    parser.add_argument("--confirm", type=whole_number(1), nargs="+", default=[1, 2, 3])
    parser.add_argument("--workers", type=whole_number(1), default=os.cpu_count() or 1)
    parser.add_argument(
        "--calibrated", action="store_true", help="the calibrated model, cars of the wide fleet"
    )
    args = parser.parse_args(argv)
    if args.calibrated:
        return calibrated_main(args)
    model = load_checkpoint(args.model)
    setup = TrainedSetup.from_config(model.config_)
    preset, window_s, fs_hz = setup.preset, setup.duration_s, setup.fs_hz
    base = setup.ranges or ScenarioRanges()

    def spec(pinned: dict, speed: tuple[float, float | None], minutes: float) -> DriveSpec:
        lo, hi = max(speed[0], base.speed_kmh[0]), speed[1] or base.speed_kmh[1]
        ranges = dataclasses.replace(base, speed_kmh=(lo, hi))
        windows = math.ceil(60.0 * minutes / window_s)
        return DriveSpec(preset, ranges, pinned, windows, window_s, fs_hz)

    longest = max(minutes for *_, minutes in TESTS)
    jobs = {
        ("healthy", "none", k): spec({"wheel": "none"}, (0.0, None), longest)
        for k in range(args.healthy)
    }
    for name, deflation, speed, minutes in TESTS:
        for wheel in CORNERS:
            pinned = {"wheel": wheel, "deflation_pct": deflation}
            for k in range(args.drives):
                jobs[(name, wheel, k)] = spec(pinned, speed, minutes)
    seeds = np.random.SeedSequence(args.seed).spawn(len(jobs))
    with ProcessPoolExecutor(max_workers=args.workers, initializer=prepare_worker) as pool:
        features = dict(zip(jobs, pool.map(drive_features, jobs.values(), seeds), strict=True))
    labels = {key: model.predict(x) for key, x in features.items()}

    print(f"{args.model}: {window_s:g} s windows, master seed {args.seed}")
    report(labels, args, window_s, longest)
    return 0


if __name__ == "__main__":
    sys.exit(run_main(PROG, main, None, (ParameterError, FeaturesError, OSError, ValueError)))
