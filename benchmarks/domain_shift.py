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
- ``12-bit ADC``: +-2 g range in 4096 steps (9.6e-3 m/s^2), clipping at 2 g.

    python benchmarks/domain_shift.py [--train-cars 600] [--test-cars 150]

Printed per training fleet and test fleet: false alarms on healthy drives, the
right tyre named for one low tyre by loss bin, and the per-tyre loss MAE; then the
shift of each against the plain test fleet.
"""

from __future__ import annotations

import os
import sys
from typing import Any

from _common import median_seconds  # noqa: F401  (pins BLAS threads before numpy)

from common.cli import ArgumentParser, run_main, whole_number
from common.errors import ProjectError
from generator.calibration import CalibratedConfig, FleetRanges, cached_calibrated
from models.calibrated import CalibratedTyreModel, healthy_drives
from models.config import SPLIT_SEEDS
from models.metrics import tyre_scores

PROG = "benchmarks/domain_shift.py"
EFFECTS: dict[str, dict[str, Any]] = {
    "dampers": {"rebound_ratio": (1.0, 2.0), "knee_mps": (0.1, 0.3), "blowoff_slope": (0.3, 0.6)},
    "noise floor": {"noise_mps2": (0.005, 0.03)},
    "1/f drift": {"drift_mps2": (0.01, 0.05)},
    "12-bit ADC": {"lsb_mps2": 4 * 9.80665 / 4096, "full_scale_mps2": 2 * 9.80665},
}
ALL = {k: v for effect in EFFECTS.values() for k, v in effect.items()}
TEST_FLEETS = {"plain": {}, **EFFECTS, "all together": ALL}


def _row(scores: dict[str, Any]) -> list[float]:
    bins = scores["one_tyre"]
    return [
        100 * scores["false_alarm_rate"],
        *(100 * (bins[b]["right_tyre"] or 0.0) for b in ("10-20", "20-30", "30+")),
        scores["loss_mae_pp"],
    ]


def main(argv: list[str] | None = None) -> int:
    parser = ArgumentParser(prog=PROG, description=__doc__.split("\n")[0])
    parser.add_argument("--train-cars", type=whole_number(1), default=600)
    parser.add_argument("--val-cars", type=whole_number(1), default=150)
    parser.add_argument("--test-cars", type=whole_number(1), default=150)
    parser.add_argument("--epochs", type=whole_number(1), default=200)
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
    head = "| trained on | test fleet | false alarms | 10-20 % | 20-30 % | 30+ % | MAE (pp) |"
    print(head)
    print("|---|---|---|---|---|---|---|")
    for model_name, model in models.items():
        rows = {}
        for fleet, (x, r, loss) in tests.items():
            rows[fleet] = _row(tyre_scores(loss, model.predict_low(x, r), model.predict_loss(x, r)))
        for fleet, row in rows.items():
            shift = [v - p for v, p in zip(row, rows["plain"], strict=True)]
            cells = [
                f"{v:.1f}" if fleet == "plain" else f"{v:.1f} ({d:+.1f})"
                for v, d in zip(row, shift, strict=True)
            ]
            print(f"| {model_name} | {fleet} | " + " | ".join(cells) + " |")
    n_healthy = int(healthy_drives(tests["plain"][2]).sum())
    print(
        f"\n{args.test_cars} test cars per fleet ({4 * args.test_cars} test drives, about "
        f"{n_healthy} healthy); right tyre = that low tyre alone named; in brackets the "
        "shift against the plain test fleet (points)."
    )
    print("effects (FleetRanges): " + "; ".join(f"{k} {v}" for k, v in EFFECTS.items()))
    return 0


if __name__ == "__main__":
    sys.exit(run_main(PROG, main, None, (ProjectError, OSError)))
