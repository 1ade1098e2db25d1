"""The scorecard: the classifier and the thresholded-SSI baseline on the same drives.

    python evaluate.py --model runs/default/model.pt [--data data/test.npz] [--report DIR] [--json]
    python evaluate.py --model runs/default/model.pt --csv drive1.csv [drive2.csv ...] [--json]

Dataset mode scores both models on a test split neither has seen. With no
``--data`` it scores three default splits, generated once and cached: the
in-distribution test split (master seed 3000, the training fleet), ``unseen_cars``
(cars from a pool held out of training) and ``road_E`` (ISO 8608 class E, a
rougher road than any in training). It prints a side-by-side table and writes
``metrics.json`` and PNG plots (confusion matrices, detection rate vs deflation,
predicted vs true deflation) to ``--report`` (default: ``report/`` beside the
model).

CSV mode runs the model (or, with ``--baseline``, the baseline) on recordings in
the project's format and prints one line per file, or JSON with ``--json``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from features.cli_support import (
    CORRECTED,
    SENSOR_HIGHPASS_HELP,
    ArgumentParser,
    UsageError,
    corner_hz,
    output_folder,
    parse_corner_values,
    run_main,
    warn,
    whole_number,
)
from features.errors import FeaturesError
from features.io import atomic_write_bytes
from features.vector import SCHEMA
from features.workers import keep_freed_memory
from generator.dataset import (
    Dataset,
    DatasetConfig,
    cached,
    code_fingerprint,
    episode_seeds,
    load,
)
from generator.params import ParameterError
from models.baseline import ThresholdBaseline
from models.checkpoint import load_checkpoint, training_setup
from models.metrics import operating_points, scores, table
from models.plots import plot_confusion, plot_deflation, plot_detection
from train import CACHE_DIR, default_ranges

# -- defaults -----------------------------------------------------------------------------------
TEST_EPISODES = 1000
HARD_EPISODES = 500
TEST_SEED = 3000  # disjoint from train.py's 1000 and 2000
UNSEEN_CARS_SEED = 4000
ROAD_E_SEED = 5000
UNSEEN_CARS = (10_000, 10_050)  # car ids never in train.py's pool
# ------------------------------------------------------------------------------------------------

PROG = "evaluate.py"
METRICS, CONFUSION, DETECTION, DEFLATION = (
    "metrics.json",
    "confusion_matrices.png",
    "detection_vs_deflation.png",
    "deflation_pred_vs_true.png",
)
REPORT_FILES = (METRICS, CONFUSION, DETECTION, DEFLATION)
"""What ``--report`` receives."""
ERRORS = (ParameterError, FeaturesError, OSError, ValueError)  # user-input errors: one line each
FEATURE_GROUPS = {
    "body modes": ("bounce.", "pitch.", "roll."),
    "wheel-hop modes": ("wheel_",),
    "record level (rms, residual)": ("rms_", "energy_residual"),
    "axle forces": ("axle.", "axle_", "front_axle.", "rear_axle."),
    "sensor gains": ("gain_",),
}
"""Feature groups of the shuffle test (name prefixes); every feature is in one group."""


def default_splits(args: argparse.Namespace, train_config: dict[str, Any]) -> dict[str, Dataset]:
    """The three default test splits, with the training run's window, sample rate,
    base vehicle and randomisation."""
    preset, trained, duration, fs = training_setup(train_config)
    base = trained or default_ranges()
    unseen = dataclasses.replace(base, car_ids=UNSEEN_CARS)
    road_e = dataclasses.replace(base, road_classes=("E",))
    specs = {
        "test": (args.episodes, TEST_SEED, base),
        "unseen_cars": (HARD_EPISODES, UNSEEN_CARS_SEED, unseen),
        "road_E": (HARD_EPISODES, ROAD_E_SEED, road_e),
    }
    return {
        name: cached(
            DatasetConfig(
                episodes=n, seed=seed, duration_s=duration, fs_hz=fs, preset=preset, ranges=ranges
            ),
            args.cache_dir,
            name,
            workers=args.workers,
        )
        for name, (n, seed, ranges) in specs.items()
    }


def score(model: Any, data: Dataset) -> tuple[dict[str, Any], np.ndarray, np.ndarray]:
    """Metrics of ``model`` on ``data``, with its predicted labels and deflations."""
    x = data.features
    start = time.perf_counter()
    label, deflation = model.predict(x), model.predict_deflation(x)
    elapsed = time.perf_counter() - start
    wheels = model.predict_wheel_deflations(x)
    result = scores(data.arrays["label"], data.arrays["deflation_pct"], label, deflation, wheels)
    result["inference_ms_per_drive"] = 1e3 * elapsed / max(len(x), 1)
    result["operating_points"] = operating_points(
        data.arrays["label"], data.arrays["deflation_pct"], model.fault_score(x)
    )
    return result, label, deflation


def _pct(x: float) -> str:
    return f"{100 * x:.1f} %"


def _operating(point: dict[str, Any]) -> str:
    """Detection rate, with the false-alarm rate the threshold really allows."""
    return f"{_pct(point['detection_rate'])} ({_pct(point['false_alarm_rate'])})"


def permutation_importance(model: Any, data: Dataset, seed: int = 0) -> dict[str, float]:
    """Drop of macro-F1 when a feature group's columns are shuffled across drives."""
    x = data.features
    truth = data.arrays["label"]
    base = scores(truth, data.arrays["deflation_pct"], model.predict(x), model.predict_deflation(x))
    rng = np.random.default_rng(seed)
    out = {}
    for group, prefixes in FEATURE_GROUPS.items():
        cols = [k for k, name in enumerate(SCHEMA.names) if name.startswith(prefixes)]
        shuffled = x.copy()
        shuffled[:, cols] = x[rng.permutation(len(x))][:, cols]
        f1 = scores(
            truth,
            data.arrays["deflation_pct"],
            model.predict(shuffled),
            model.predict_deflation(shuffled),
        )["macro_f1"]
        out[group] = base["macro_f1"] - f1
    return out


def ssi_ms_per_window(duration_s: float, fs_hz: float, n: int = 5) -> float:
    """Time to compute the SSI features of one simulated window (ms, median of ``n``).

    ``analyse`` runs on one BLAS thread itself (:mod:`features.blas`).
    """
    from features.vector import extract_features
    from generator.env import TyreFaultEnv

    env = TyreFaultEnv(duration_s=duration_s, fs_hz=fs_hz)
    times = []
    for seed in range(n):
        raw, _ = env.reset(seed=seed)
        start = time.perf_counter()
        extract_features(raw.astype(np.float64), fs_hz)
        times.append(time.perf_counter() - start)
    return 1e3 * float(np.median(times))


def shared_episodes(config: dict[str, Any], data: Dataset, split: str) -> int:
    """Episodes of ``data`` that were in the model's ``split`` ("train", "val" or "calibration").

    Episode seeds depend on a dataset's master seed and index alone
    (:func:`generator.dataset.episode_seeds`), so the checkpoint's record of the
    split's seed and size is enough to rebuild them; 0 when it holds none.
    """
    meta = config.get(f"{split}_meta")
    seeds = data.arrays.get("episode_seed")
    if not meta or seeds is None:
        return 0
    return np.intersect1d(seeds, episode_seeds(meta["seed"], 0, meta["episodes"])).size


def other_code(trained: str | None, used: str | None) -> bool:
    """True if both code fingerprints are known and differ: the features of the model's
    training data and the ones it is given were made by different code."""
    return None not in (trained, used) and trained != used


def evaluate_datasets(args: argparse.Namespace, model: Any, baseline: ThresholdBaseline) -> int:
    splits = {"test": load(args.data)} if args.data else default_splits(args, model.config_)
    report: dict[str, Any] = {"model_path": str(args.model), "splits": {}}
    for name, data in splits.items():
        data.require_schema(SCHEMA)
        if shared := shared_episodes(model.config_, data, "train"):
            raise UsageError(
                f"{data.path}: {shared} of its {len(data)} episodes are in the model's training "
                "data; score it on a split made with another --seed"
            )
        window = (data.meta["config"].get("duration_s"), data.meta["config"].get("fs_hz"))
        trained = (model.config_.get("duration_s"), model.config_.get("fs"))
        if None not in (*window, *trained) and window != trained:
            warn(
                data.path,
                f"windows of {window[0]:g} s at {window[1]:g} Hz, the model was trained on "
                f"{trained[0]:g} s at {trained[1]:g} Hz: scores not comparable",
            )
        if other_code(model.config_.get("code_fingerprint"), data.meta.get("code_fingerprint")):
            warn(
                data.path,
                "made by other generator/features code than the model's training data: "
                "retrain, or score data of the training code, for comparable scores",
            )
        roles = {
            "val": "validation drives (early stopping, alarm threshold)",
            "calibration": "calibration drives (alarm threshold)",
        }
        for split, role in roles.items():
            if shared := shared_episodes(model.config_, data, split):
                warn(
                    data.path,
                    f"{shared} of its {len(data)} episodes are the model's {role}: "
                    "its scores are optimistic",
                )
        m, _, m_defl = score(model, data)
        b, _, b_defl = score(baseline, data)
        report["splits"][name] = {"path": data.path, "model": m, "baseline": b}
        if name == "test":
            folder = Path(args.report)
            named = {"model": m, "baseline": b}
            plot_confusion(named, folder / CONFUSION)
            plot_detection(named, folder / DETECTION)
            truth, label = data.arrays["deflation_pct"], data.arrays["label"]
            pairs = {}
            for key, mdl, defl in (("model", model, m_defl), ("baseline", baseline, b_defl)):
                ok = (label > 0) & (mdl.predict(data.features) == label)
                pairs[key] = (truth[ok], defl[ok])
            plot_deflation(pairs, folder / DEFLATION)
            report["importance_macro_f1_drop"] = {
                "model": permutation_importance(model, data),
                "baseline": permutation_importance(baseline, data),
            }
    meta = next(iter(splits.values())).meta["config"]
    report["ssi_features_ms_per_window"] = ssi_ms_per_window(meta["duration_s"], meta["fs_hz"])
    folder = Path(args.report)
    atomic_write_bytes(folder / METRICS, json.dumps(report, indent=2).encode())
    if args.json:
        print(json.dumps(report, indent=2))
        return 0
    for name, result in report["splits"].items():
        print(f"\n{name} ({result['model']['n']} drives, {result['path']})")
        print(table({"model": result["model"], "baseline": result["baseline"]}))
        ms = [result[k]["inference_ms_per_drive"] for k in ("model", "baseline")]
        print(f"{'inference per drive (ms)':24s}{ms[0]:18.3f}{ms[1]:18.3f}")
        for k, point in enumerate(result["model"]["operating_points"]):
            base = result["baseline"]["operating_points"][k]
            label = f"detected, <= {100 * point['false_alarm_budget']:.0f} % FA"
            print(f"{label:24s}{_operating(point):>18s}{_operating(base):>18s}")
    if "importance_macro_f1_drop" in report:
        print("\nmacro-F1 drop when a feature group is shuffled (test split):")
        for group, drop in report["importance_macro_f1_drop"]["model"].items():
            base_drop = report["importance_macro_f1_drop"]["baseline"][group]
            print(f"  {group:30s} model {drop:+.3f}   baseline {base_drop:+.3f}")
    print(f"\nSSI features per window: {report['ssi_features_ms_per_window']:.1f} ms")
    print(f"wrote {folder / METRICS} and plots")
    return 0


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    parser = ArgumentParser(prog=PROG, description=__doc__.split("\n\n")[0])
    parser.add_argument("--model", required=True, help="checkpoint written by train.py")
    parser.add_argument("--data", help="test dataset (.npz); default: the three default splits")
    parser.add_argument("--csv", nargs="+", help="recordings to diagnose instead of a dataset")
    parser.add_argument("--report", help="folder for metrics.json and plots")
    parser.add_argument("--json", action="store_true", help="print JSON")
    parser.add_argument("--baseline", action="store_true", help="CSV mode: use the baseline")
    parser.add_argument("--units", choices=("m/s2", "g"), default="m/s2")
    parser.add_argument("--fs", type=float, help="sample rate (Hz) of CSVs without a time column")
    parser.add_argument("--scale", help="per-channel factors, e.g. fl=0.31,fr=0.27,rl=0.28,rr=0.27")
    parser.add_argument("--modes", action="store_true", help="CSV mode: print the modal table")
    parser.add_argument(
        "--sensor-highpass-hz",
        type=corner_hz,
        default=0.0,
        help="CSV mode: " + SENSOR_HIGHPASS_HELP + CORRECTED,
    )
    parser.add_argument(
        "--episodes", type=whole_number(1), default=TEST_EPISODES, help="default test split size"
    )
    parser.add_argument("--workers", type=whole_number(1), default=os.cpu_count() or 1)
    parser.add_argument("--cache-dir", default=CACHE_DIR)
    args = parser.parse_args(argv)
    if args.csv and args.data:
        raise UsageError("give either --data or --csv, not both")
    if args.fs is not None and not 0 < args.fs < np.inf:
        raise UsageError(f"--fs must be a positive number of Hz, got {args.fs:g}")
    args.scale_factors = parse_corner_values([args.scale], "--scale") if args.scale else {}
    for name, factor in args.scale_factors.items():
        if not (np.isfinite(factor) and factor != 0):
            raise UsageError(f"--scale: the factor of {name} must be finite and non-zero")
    if not args.csv:
        csv_only = {
            "--units": args.units != "m/s2",
            "--fs": args.fs is not None,
            "--scale": bool(args.scale),
            "--sensor-highpass-hz": args.sensor_highpass_hz > 0,
            "--baseline": args.baseline,
            "--modes": args.modes,
        }
        ignored = [name for name, given in csv_only.items() if given]
        if ignored:
            warn(PROG, f"{', '.join(ignored)} apply to --csv files only; ignored")
        option = "--report" if args.report else "--report (default beside --model)"
        args.report = args.report or str(Path(args.model).parent / "report")
        output_folder(args.report, option, REPORT_FILES)
        if not args.data:
            output_folder(args.cache_dir, "--cache-dir")
    return args


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    keep_freed_memory()  # this process makes the datasets with --workers 1
    model = load_checkpoint(args.model)
    baseline_path = Path(args.model).parent / "baseline.json"
    if args.csv:
        from models.recordings import diagnose_files

        if other_code(model.config_.get("code_fingerprint"), code_fingerprint()):
            warn(
                args.model,
                "trained on features of other generator/features code than this version's: "
                "retrain for verdicts you can rely on",
            )
        predictor = ThresholdBaseline.load(baseline_path) if args.baseline else model
        return diagnose_files(args, predictor, model)
    return evaluate_datasets(args, model, ThresholdBaseline.load(baseline_path))


if __name__ == "__main__":
    sys.exit(run_main(PROG, main, None, ERRORS))
