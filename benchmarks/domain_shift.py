"""What each realistic effect costs the calibrated diagnosis, and what training on it buys.

Trains the calibrated model (:class:`models.calibrated.CalibratedTyreModel`) on the
plain wide fleet, as ``train.py`` does, and a second one on a fleet whose every car
and drive has the effects below randomised; then scores both on test fleets of
other cars with each effect switched on alone and all together:

- ``dampers``: rebound/compression ratio 1-2, blow-off knee 0.1-0.3 m/s with
  slope 0.3-0.6 above it, per car (equivalent-linear on each drive's road,
  :func:`generator.nonlinear.equivalent_linear`);
- ``noise floor``: the sensors' own white noise, 0.005-0.03 m/s^2 RMS per drive
  (a MEMS accelerometer's 50-300 ug/sqrt(Hz) over 100 Hz);
- ``1/f drift``: 0.01-0.05 m/s^2 RMS per drive;
- ``12-bit ADC``: +-2 g range in 4096 steps (9.6e-3 m/s^2), clipping at 2 g;
- ``sensor positions``: each sensor 0.1-0.4 m inboard of its wheel and up to
  0.15 m before or behind it, per car, and the diagnosis not told;
- ``road coherence``: the exponential left/right coherence instead of Ammon's;
- ``changing speed``: the speed changing by up to 40 km/h within a drive;
- ``wider road waviness``: each drive's road waviness within 2 +- 0.5 (the plain
  fleet's: 2 +- 0.3).

    python benchmarks/domain_shift.py [--train-cars 600] [--test-cars 150]

Printed per training fleet and test fleet: false alarms on healthy drives and
the right tyre named for one low tyre of 10-20 % and of 20-50 %, each with its
95 % Wilson interval, and the per-tyre loss MAE; in brackets the shift against
the plain test fleet.
"""

from __future__ import annotations

import os
import sys
from typing import Any

from _common import median_seconds  # noqa: F401  (pins BLAS threads before numpy)
from false_alarms import wilson_interval

from common.cli import ArgumentParser, run_main, whole_number
from common.errors import ProjectError
from generator.calibration import (
    REALISTIC_EFFECTS,
    CalibratedConfig,
    FleetRanges,
    cached_calibrated,
)
from models.calibrated import CalibratedTyreModel
from models.config import SPLIT_SEEDS
from models.metrics import healthy_drives, tyre_scores

PROG = "benchmarks/domain_shift.py"
EFFECTS = REALISTIC_EFFECTS
ALL = {k: v for effect in EFFECTS.values() for k, v in effect.items()}
TEST_FLEETS = {"plain": {}, **EFFECTS, "all together": ALL}


def _rates(scores: dict[str, Any]) -> list[tuple[int, int]]:
    """(hits, drives) of false alarms, right tyre at 10-20 % and at 20-50 %."""
    bins = scores["one_tyre"]

    def hits(names: tuple[str, ...]) -> tuple[int, int]:
        n = sum(bins[b]["n"] for b in names)
        return round(sum((bins[b]["right_tyre"] or 0.0) * bins[b]["n"] for b in names)), n

    alarms = round(scores["false_alarm_rate"] * scores["healthy"])
    return [(alarms, scores["healthy"]), hits(("10-20",)), hits(("20-30", "30+"))]


def _cells(rates: list[tuple[int, int]], plain: list[tuple[int, int]] | None) -> list[str]:
    cells = []
    for (k, n), base in zip(rates, plain or rates, strict=True):
        lo, hi = wilson_interval(k, max(n, 1))
        cell = f"{100 * k / max(n, 1):.1f} ({100 * lo:.1f}-{100 * hi:.1f})"
        if plain is not None:
            cell += f" [{100 * (k / max(n, 1) - base[0] / max(base[1], 1)):+.1f}]"
        cells.append(cell)
    return cells


def main(argv: list[str] | None = None) -> int:
    parser = ArgumentParser(prog=PROG, description=__doc__.split("\n")[0])
    parser.add_argument("--train-cars", type=whole_number(1), default=600)
    parser.add_argument("--val-cars", type=whole_number(1), default=150)
    parser.add_argument("--test-cars", type=whole_number(1), default=150)
    parser.add_argument("--epochs", type=whole_number(1), default=200)
    parser.add_argument(
        "--time-domain-cars",
        type=whole_number(0),
        default=100,
        help="cars of the dampers' test fleet simulated again in time, to pair with the "
        "equivalent-linear drives (0: none)",
    )
    parser.add_argument("--workers", type=whole_number(1), default=os.cpu_count() or 1)
    parser.add_argument("--cache-dir", default=".cache/datasets")
    args = parser.parse_args(argv)

    def split(name: str, cars: int, effects: dict[str, Any]) -> Any:
        config = CalibratedConfig(
            episodes=cars * 4, seed=SPLIT_SEEDS[name], ranges=FleetRanges(**effects)
        )
        return cached_calibrated(config, args.cache_dir, name, workers=args.workers)

    def arrays(data: Any) -> tuple[Any, Any, Any]:
        a = data.arrays
        return a["features"], a["ref_features"], a["tyre_loss_pct"]

    models = {}
    for name, effects in (("plain fleet", {}), ("effects randomised", ALL)):
        train = arrays(split("cal_train", args.train_cars, effects))
        val = arrays(split("cal_val", args.val_cars, effects))
        models[name] = CalibratedTyreModel(max_epochs=args.epochs).fit(*train, *val)
    tests = {
        name: arrays(split("cal_test", args.test_cars, fx)) for name, fx in TEST_FLEETS.items()
    }
    print(
        "| trained on | test fleet | false alarms % | right tyre 10-20 % | right tyre 20-50 % "
        "| MAE (pp) |"
    )
    print("|---|---|---|---|---|---|")
    for model_name, model in models.items():
        scores = {
            fleet: tyre_scores(loss, model.predict_low(x, r), model.predict_loss(x, r))
            for fleet, (x, r, loss) in tests.items()
        }
        plain = _rates(scores["plain"])
        for fleet, score in scores.items():
            cells = _cells(_rates(score), None if fleet == "plain" else plain)
            mae = score["loss_mae_pp"]
            print(f"| {model_name} | {fleet} | " + " | ".join(cells) + f" | {mae:.1f} |")
    n_healthy = int(healthy_drives(tests["plain"][2]).sum())
    print(
        f"\n{args.test_cars} test cars per fleet ({4 * args.test_cars} test drives, about "
        f"{n_healthy} healthy); right tyre = that low tyre alone named; (95 % interval); "
        "[shift against the plain test fleet, points]."
    )
    print("effects (FleetRanges): " + "; ".join(f"{k} {v}" for k, v in EFFECTS.items()))
    if args.time_domain_cars:
        _equivalent_against_time_domain(args, split, arrays, models)
    return 0


def _equivalent_against_time_domain(args: Any, split: Any, arrays: Any, models: dict) -> None:
    """The same cars and drives with the dampers equivalent-linear and integrated in time."""
    cars = min(args.time_domain_cars, args.test_cars)
    timed = {**EFFECTS["dampers"], "time_domain_dampers": True}
    paths = {
        "equivalent-linear": arrays(split("cal_test", cars, EFFECTS["dampers"])),
        "time domain": arrays(split("cal_test", cars, timed)),
    }
    print(f"\nThe dampers' first {cars} test cars, the same drives on both paths:\n")
    print("| trained on | dampers | false alarms % | right tyre 10-20 % | right tyre 20-50 % |")
    print("|---|---|---|---|---|")
    for model_name, model in models.items():
        for path, (x, r, loss) in paths.items():
            score = tyre_scores(loss, model.predict_low(x, r), model.predict_loss(x, r))
            print(f"| {model_name} | {path} | " + " | ".join(_cells(_rates(score), None)) + " |")


if __name__ == "__main__":
    sys.exit(run_main(PROG, main, None, (ProjectError, OSError)))
