"""The scorecard: the classifier and the thresholded-SSI baseline on the same drives.

    python evaluate.py --model runs/default/model.pt [--data data/test.npz] [--report DIR] [--json]
    python evaluate.py --model runs/default/model.pt --csv drive1.csv [drive2.csv ...] [--json]
    python evaluate.py --model runs/default/model.pt --reference r1.csv r2.csv r3.csv \
        --csv test.csv [--save-profile car.json] [--json]
    python evaluate.py --model runs/default/model.pt --profile car.json --csv test.csv

Dataset mode scores both models on a test split neither has seen. With no
``--data`` it scores three default splits, generated once and cached: the
in-distribution test split (master seed 3000, the training fleet), ``unseen_cars``
(cars from a pool held out of training) and ``road_E`` (ISO 8608 class E, a
rougher road than any in training). With ``calibrated.pt`` beside the model it
also scores the calibrated split: ``--calibrated-cars`` cars of every class never
seen in training, each test drive judged against its car's reference drives, beside
the calibrated baseline and the uncalibrated model on the same drives. It prints
side-by-side tables and writes ``metrics.json`` and PNG plots (confusion matrices,
detection rate vs deflation, predicted vs true deflation, the calibrated per-tyre
scorecard) to ``--report`` (default: ``report/`` beside the model).

CSV mode runs the model (or, with ``--baseline``, the baseline) on recordings in
the project's format and prints one line per file, or JSON with ``--json``. With
the car's healthy reference drives (``--reference``, or a profile made from them
with ``--save-profile`` and read back with ``--profile``) each tyre is judged
against the car's own reset by the calibrated model (``calibrated.pt`` beside the
model); without them the verdict is against the training fleet, and says so.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path
from typing import Any

import numpy as np

from common.cli import (
    CORRECTED,
    SENSOR_HIGHPASS_HELP,
    SENSOR_POSITIONS_HELP,
    ArgumentParser,
    UsageError,
    corner_hz,
    output_file,
    output_folder,
    parse_corner_values,
    run_main,
    sensor_positions,
    warn,
    whole_number,
)
from common.errors import ProjectError
from common.io import atomic_write_bytes
from common.workers import keep_freed_memory
from features.preprocess import BodyGeometry
from features.recording import CHANNELS
from features.vector import SCHEMA
from generator.dataset import code_fingerprint, load
from models.baseline import ThresholdBaseline
from models.calibrated import load_calibrated
from models.checkpoint import load_checkpoint
from models.config import CACHE_DIR, TrainedSetup
from models.diagnosis import build_profile, diagnose_files
from models.metrics import right_tyre_rate, table, tyre_table
from models.plots import plot_tyre_scores
from models.profile import CarProfile, model_fingerprint
from models.scorecard import (
    CALIBRATED_PNG,
    CALIBRATED_TEST_CARS,
    METRICS,
    REPORT_FILES,
    calibrated_test_split,
    default_splits,
    other_code,
    score_calibrated,
    score_splits,
    shared_episodes,
    split_warnings,
)

TEST_EPISODES = 1000
"""Drives of the default in-distribution test split."""
CALIBRATED = "calibrated.pt"
"""The calibrated model's file, beside ``--model``."""
PROG = "evaluate.py"
ERRORS = (ProjectError, OSError, ValueError)  # user-input errors: one line each


def _pct(x: float) -> str:
    return f"{100 * x:.1f} %"


def _operating(point: dict[str, Any]) -> str:
    """Detection rate, with the false-alarm rate the threshold really allows."""
    return f"{_pct(point['detection_rate'])} ({_pct(point['false_alarm_rate'])})"


def print_scorecard(report: dict[str, Any]) -> None:
    """The report of :func:`models.scorecard.score_splits` as tables on stdout."""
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
    if "calibrated" in report:
        print_calibrated(report["calibrated"])


def print_calibrated(result: dict[str, Any]) -> None:
    """The calibrated scorecard of :func:`models.scorecard.score_calibrated`."""
    print(
        f"\ncalibrated: cars never seen in training, every class ({result['n']} test drives, "
        f"{result['path']}), each judged against its car's reference drives"
    )
    print(tyre_table(result["scores"]))
    print("\nper vehicle class: false alarms / one tyre >= 20 % on the right tyre")
    for vehicle_class, named in result["per_class"].items():
        cells = []
        for name, s in named.items():
            hit = right_tyre_rate(s)
            cells.append(f"{name} {100 * (s['false_alarm_rate'] or 0):.1f} % / {100 * hit:.0f} %")
        print(f"  {vehicle_class:8s} " + ";  ".join(cells))
    print("\ncalibrated model, a feature group's deviation shuffled across drives:")
    for group, change in result["importance"].items():
        print(
            f"  {group:24s} false alarms {100 * change['false_alarm_rise']:+.1f} pp, "
            f"one tyre >= 20 % found {-100 * change['detection_drop_20pct']:+.1f} pp"
        )


def print_diagnoses(results: list[dict[str, Any]], modes: bool) -> None:
    """One line per file (errors on stderr), its warnings, and with ``modes`` its modes."""
    for r in results:
        if r["error"]:
            print(f"{r['file']}: error: {r['error']}", file=sys.stderr)
            continue
        confidence = r["probabilities"][r["wheel"]]
        flag = "  [out of distribution]" if r["out_of_distribution"] else ""
        print(
            f"{r['file']}: {r['wheel']}, deflation {r['deflation_pct']:.1f} %, "
            f"confidence {confidence:.2f} over {r['windows']} window(s){flag}"
        )
        if r["calibrated"]:
            losses = " ".join(f"{c} {v:+.1f}" for c, v in r["deflations_pct"].items())
            low = ", ".join(r["low_tyres"]) or "none"
            print(f"  low tyres: {low}; losses against the reset (%): {losses}")
        for w in r["warnings"]:
            print(f"  warning: {w}")
        if modes:
            for m in r["modes"]:
                shape = " ".join(f"{m['shape'][c]:+.2f}" for c in CHANNELS)
                print(
                    f"    {m['label'] or '-':9s} {m['f_hz']:7.3f} Hz  zeta {m['zeta']:.3f}"
                    f"  energy {m['energy_pct']:6.2f} %  shape {shape}"
                )


def evaluate_datasets(args: argparse.Namespace, model: Any, baseline: ThresholdBaseline) -> int:
    setup = TrainedSetup.from_config(model.config_)
    splits = (
        {"test": load(args.data)}
        if args.data
        else default_splits(setup, args.episodes, args.cache_dir, args.workers)
    )
    for data in splits.values():
        data.require_schema(SCHEMA)
        if shared := shared_episodes(setup, data, "train"):
            raise UsageError(
                f"{data.path}: {shared} of its {len(data)} episodes are in the model's training "
                "data; score it on a split made with another --seed"
            )
        for message in split_warnings(setup, data):
            warn(data.path, message)
    report = {"model_path": str(args.model), **score_splits(model, baseline, splits, args.report)}
    calibrated_path = Path(args.model).parent / CALIBRATED
    if not args.data and calibrated_path.is_file():
        calibrated = load_calibrated(calibrated_path)
        data = calibrated_test_split(
            calibrated.config_, args.calibrated_cars, args.cache_dir, args.workers
        )
        data.require_schema(SCHEMA)
        report["calibrated"] = score_calibrated(calibrated, model, data)
        plot_tyre_scores(report["calibrated"]["scores"], Path(args.report) / CALIBRATED_PNG)
    folder = Path(args.report)
    atomic_write_bytes(folder / METRICS, json.dumps(report, indent=2).encode())
    if args.json:
        print(json.dumps(report, indent=2))
        return 0
    print_scorecard(report)
    print(f"wrote {folder / METRICS} and plots")
    return 0


def read_options(args: argparse.Namespace) -> dict[str, Any]:
    """How ``--csv`` and ``--reference`` files are read."""
    return {
        "fs_hz": args.fs,
        "units": args.units,
        "scale": args.scale_factors,
        "sensor_highpass_hz": args.sensor_highpass_hz,
        "sensor_offsets_m": args.sensor_offsets_m,
    }


def diagnose_csv(args: argparse.Namespace, model: Any) -> int:
    if other_code(TrainedSetup.from_config(model.config_).code_fingerprint, code_fingerprint()):
        warn(
            args.model,
            "trained on features of other generator/features code than this version's: "
            "retrain for verdicts you can rely on",
        )
    calibrated, profile = (
        car_profile(args, model) if args.reference or args.profile else (None, None)
    )
    if not args.csv:
        return 0
    baseline_path = Path(args.model).parent / "baseline.json"
    predictor = ThresholdBaseline.load(baseline_path) if args.baseline else model
    results = diagnose_files(
        args.csv, predictor, model, calibrated=calibrated, profile=profile, **read_options(args)
    )
    if args.json:
        print(json.dumps(results, indent=2))
    else:
        print_diagnoses(results, args.modes)
    return 1 if any(r["error"] for r in results) else 0


def car_profile(args: argparse.Namespace, model: Any) -> tuple[Any, CarProfile]:
    """The calibrated model beside ``--model`` and the car's profile, from ``--profile``
    or learnt from ``--reference`` (and written to ``--save-profile``)."""
    path = Path(args.model).parent / CALIBRATED
    if not path.is_file():
        raise UsageError(
            f"{path}: no calibrated model beside --model; train.py writes one unless "
            "--calibrated-cars 0"
        )
    calibrated = load_calibrated(path)
    fingerprint = model_fingerprint(path)
    if args.profile:
        return calibrated, CarProfile.load(args.profile, fingerprint)
    profile, notes = build_profile(
        args.reference, model, calibrated, fingerprint, **read_options(args)
    )
    for note in notes:
        warn("references", note)
    if args.save_profile:
        profile.save(args.save_profile)
        print(f"wrote {args.save_profile}", file=sys.stderr)
    return calibrated, profile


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
        "--sensor-positions",
        help="CSV mode: " + SENSOR_POSITIONS_HELP,
    )
    parser.add_argument(
        "--reference",
        nargs="+",
        help="healthy reference drives of the car (CSV, at least 2 minutes in all): "
        "diagnose --csv against them",
    )
    parser.add_argument("--profile", help="a car profile (--save-profile) instead of --reference")
    parser.add_argument("--save-profile", help="write the car's profile (JSON) from --reference")
    parser.add_argument(
        "--episodes", type=whole_number(1), default=TEST_EPISODES, help="default test split size"
    )
    parser.add_argument(
        "--calibrated-cars",
        type=whole_number(1),
        default=CALIBRATED_TEST_CARS,
        help="cars of the default calibrated test split (when calibrated.pt is beside --model)",
    )
    parser.add_argument("--workers", type=whole_number(1), default=os.cpu_count() or 1)
    parser.add_argument("--cache-dir", default=CACHE_DIR)
    args = parser.parse_args(argv)
    if args.csv and args.data:
        raise UsageError("give either --data or --csv, not both")
    if args.reference and args.profile:
        raise UsageError("give either --reference or --profile, not both")
    if args.save_profile and not args.reference:
        raise UsageError("--save-profile needs --reference: the drives the profile is made of")
    if (args.reference or args.profile) and args.data:
        raise UsageError("--reference and --profile go with --csv, not with --data")
    if args.reference and not (args.csv or args.save_profile):
        raise UsageError("--reference needs --csv (files to diagnose) or --save-profile")
    if args.profile and not args.csv:
        raise UsageError("--profile needs --csv: the files to diagnose against it")
    if (args.reference or args.profile) and args.baseline:
        raise UsageError("--baseline is the uncalibrated baseline: not with --reference/--profile")
    if args.save_profile:
        output_file(args.save_profile, "--save-profile")
    if args.fs is not None and not 0 < args.fs < np.inf:
        raise UsageError(f"--fs must be a positive number of Hz, got {args.fs:g}")
    args.scale_factors = parse_corner_values([args.scale], "--scale") if args.scale else {}
    for name, factor in args.scale_factors.items():
        if not (np.isfinite(factor) and factor != 0):
            raise UsageError(f"--scale: the factor of {name} must be finite and non-zero")
    args.sensor_offsets_m = None
    if args.sensor_positions:
        args.sensor_offsets_m = sensor_positions(args.sensor_positions)
        try:
            BodyGeometry(sensor_dx_m=args.sensor_offsets_m[0], sensor_dy_m=args.sensor_offsets_m[1])
        except ProjectError as exc:
            raise UsageError(f"--sensor-positions: {exc}") from None
    if not (args.csv or args.save_profile):
        csv_only = {
            "--units": args.units != "m/s2",
            "--fs": args.fs is not None,
            "--scale": bool(args.scale),
            "--sensor-highpass-hz": args.sensor_highpass_hz > 0,
            "--sensor-positions": bool(args.sensor_positions),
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
    if args.csv or args.save_profile:
        return diagnose_csv(args, model)
    baseline = ThresholdBaseline.load(Path(args.model).parent / "baseline.json")
    return evaluate_datasets(args, model, baseline)


if __name__ == "__main__":
    sys.exit(run_main(PROG, main, None, ERRORS))
