"""Calibrated against uncalibrated diagnosis on cars never seen in training.

Makes (or reuses from ``--cache-dir``) calibrated datasets of the wide fleet
(:mod:`generator.calibration`): a training and a validation fleet, and a test
fleet of other cars (other master seeds, so other cars of every class), each car
with ``--references`` healthy reference drives and test drives with zero to four
low tyres. Trains :class:`models.calibrated.CalibratedTyreModel` and fits
:class:`models.calibrated.CalibratedBaseline` on the training fleet, then scores
on the test fleet, beside the uncalibrated model of ``--model`` (if given) on the
same test drives, a calibrated model on the modal parameters alone (body,
wheel-hop and axle modes: the paper's features), and a training-free reference
score: the RMS over the axle-force features of the test drive's deviation from its
references, in units of the fleet's within-car scatter, thresholded on the
validation fleet's healthy drives.

    python benchmarks/calibrated.py [--train-cars 600] [--test-cars 850] \
        [--model runs/default/model.pt]

Printed per predictor: false alarms on the healthy test drives, one-tyre detection
and the exact tyre by loss bin, the exact set of two to four low tyres, the
diffuse four-tyre loss, the per-tyre loss MAE; then false alarms and one-tyre
detection per vehicle class.
"""

from __future__ import annotations

import os
import sys
import time
from typing import Any

import numpy as np
from _common import median_seconds  # noqa: F401  (pins BLAS threads before numpy)
from false_alarms import wilson_interval

from common.cli import ArgumentParser, run_main, whole_number
from common.errors import ProjectError
from features.vector import SCHEMA
from generator.calibration import CalibratedConfig, cached_calibrated
from models.calibrated import (
    CalibratedBaseline,
    CalibratedTyreModel,
    reference_stats,
)
from models.checkpoint import load_checkpoint
from models.metrics import alarm_threshold, healthy_drives, right_tyre_rate, tyre_scores
from models.scorecard import uncalibrated_per_tyre

PROG = "benchmarks/calibrated.py"
AXLE = [k for k, n in enumerate(SCHEMA.names) if n.startswith(("axle.", "axle_"))]
"""Columns of the axle-force band statistics (33)."""
MODAL = ("bounce.", "pitch.", "roll.", "wheel_", "front_axle.", "rear_axle.")
"""The modal parameters: body, wheel-hop and axle modes (the paper's features)."""


class ReferenceScore:
    """Training-free: RMS of the axle features' deviation from the references, in units
    of the fleet's typical within-car scatter; the car as a whole, no tyre named."""

    def fit(self, R: np.ndarray, X_healthy: np.ndarray, R_healthy: np.ndarray) -> ReferenceScore:
        _, std = reference_stats(R[:, :, AXLE])
        self.scatter_ = np.nanmedian(np.where(std > 0, std, np.nan), axis=0)
        self.threshold_ = alarm_threshold(self.score(X_healthy, R_healthy), 0.01)
        return self

    def score(self, X: np.ndarray, R: np.ndarray) -> np.ndarray:
        mean, _ = reference_stats(R[:, :, AXLE])
        z = (X[:, AXLE] - mean) / self.scatter_
        return np.sqrt(np.nanmean(z**2, axis=1))

    def predict_low(self, X: np.ndarray, R: np.ndarray) -> np.ndarray:
        """All four tyres "low" when the car deviates (it cannot say which)."""
        return np.repeat((self.score(X, R) > self.threshold_)[:, None], 4, axis=1)


def _line(name: str, s: dict[str, Any]) -> str:
    def pct(x: float | None) -> str:
        return "   -  " if x is None else f"{100 * x:5.1f}%"

    one = s["one_tyre"]
    k = round((s["false_alarm_rate"] or 0) * s["healthy"])
    lo, hi = wilson_interval(k, max(s["healthy"], 1))
    mae = f"{s['loss_mae_pp']:5.2f}" if "loss_mae_pp" in s else "   - "
    cells = [
        f"{pct(s['false_alarm_rate'])} [{100 * lo:.1f}-{100 * hi:.1f}]",
        *(f"{pct(one[b]['detected'])}/{pct(one[b]['right_tyre'])}" for b in one),
        pct(s["multi_exact_set"]),
        f"{pct(s['diffuse_detected'])}/{pct(s['diffuse_all_four'])}",
        mae,
    ]
    return f"{name:22s} " + "  ".join(cells)


def main(argv: list[str] | None = None) -> int:
    parser = ArgumentParser(prog=PROG, description=__doc__.split("\n\n")[0])
    parser.add_argument("--train-cars", type=whole_number(1), default=600)
    parser.add_argument("--val-cars", type=whole_number(1), default=100)
    parser.add_argument("--test-cars", type=whole_number(1), default=850)
    parser.add_argument("--tests-per-car", type=whole_number(1), default=4)
    parser.add_argument("--references", type=whole_number(1), default=3)
    parser.add_argument("--epochs", type=whole_number(1), default=200)
    parser.add_argument("--model", help="an uncalibrated checkpoint to score beside (train.py's)")
    parser.add_argument("--workers", type=whole_number(1), default=os.cpu_count() or 1)
    parser.add_argument("--cache-dir", default=".cache/datasets")
    args = parser.parse_args(argv)

    def split(name: str, cars: int, seed: int) -> Any:
        config = CalibratedConfig(
            episodes=cars * args.tests_per_car,
            seed=seed,
            reference_drives=args.references,
            tests_per_car=args.tests_per_car,
        )
        return cached_calibrated(config, args.cache_dir, name, workers=args.workers)

    start = time.perf_counter()
    train = split("cal_train", args.train_cars, 6000)
    val = split("cal_val", args.val_cars, 6500)
    test = split("cal_test", args.test_cars, 7000)
    made = time.perf_counter() - start
    xy = {
        n: (d.arrays["features"], d.arrays["ref_features"], d.arrays["tyre_loss_pct"])
        for n, d in (("train", train), ("val", val), ("test", test))
    }
    start = time.perf_counter()
    model = CalibratedTyreModel(max_epochs=args.epochs).fit(*xy["train"], *xy["val"])
    fitted = time.perf_counter() - start
    modal_only = CalibratedTyreModel(max_epochs=args.epochs, feature_prefixes=MODAL).fit(
        *xy["train"], *xy["val"]
    )
    baseline = CalibratedBaseline().fit(*xy["train"])
    xv, rv, lv = xy["val"]
    healthy_val = healthy_drives(lv)
    reference = ReferenceScore().fit(xy["train"][1], xv[healthy_val], rv[healthy_val])
    x, r, loss = xy["test"]
    predictors: dict[str, tuple[np.ndarray, np.ndarray | None]] = {
        "calibrated model": (model.predict_low(x, r), model.predict_loss(x, r)),
        "calibrated, modal only": (modal_only.predict_low(x, r), modal_only.predict_loss(x, r)),
        "calibrated baseline": (baseline.predict_low(x, r), baseline.predict_loss(x, r)),
        "reference score": (reference.predict_low(x, r), None),
    }
    if args.model:
        predictors["uncalibrated model"] = uncalibrated_per_tyre(load_checkpoint(args.model), x)
    print(
        f"{len(train)} / {len(val)} / {len(test)} test drives of {args.train_cars} / "
        f"{args.val_cars} / {args.test_cars} cars ({args.references} references each; made or "
        f"read in {made:.0f} s); calibrated model fitted in {fitted:.0f} s, "
        f"{len(model.history_)} epochs"
    )
    head = "false alarms [95 %]    one tyre det/right 10-20 | 20-30 | 30+    2-4 exact   "
    print(f"{'':22s} {head}diffuse det/all4  MAE pp")
    for name, (low, loss_pred) in predictors.items():
        print(_line(name, tyre_scores(loss, low, loss_pred)))
    classes = test.arrays["vehicle_class"]
    print(
        "\nper vehicle class (calibrated model | uncalibrated model): false alarms, "
        "one tyre >= 20 % on the right tyre"
    )
    for c in sorted(set(classes)):
        m = classes == c
        cells = []
        for name in ("calibrated model", "uncalibrated model"):
            if name not in predictors:
                continue
            low, loss_pred = predictors[name]
            s = tyre_scores(loss[m], low[m], None if loss_pred is None else loss_pred[m])
            hit = right_tyre_rate(s)
            cells.append(f"{100 * (s['false_alarm_rate'] or 0):5.1f} % FA, {100 * hit:5.1f} %")
        print(f"  {c:8s} ({int(m.sum())} drives): " + "  |  ".join(cells))
    return 0


if __name__ == "__main__":
    sys.exit(run_main(PROG, main, None, (ProjectError, OSError)))
