"""Train the calibrated and the uncalibrated tyre-fault models and their baselines.

    python train.py                       # built-in defaults, about 5 minutes on 2 cores
    python train.py --train data/train.npz --val data/val.npz --out-dir runs --name mine

The calibrated model (``runs/<name>/calibrated.pt``, with the calibrated baseline)
judges each tyre against the car's own healthy reference drives. It is trained on
``--calibrated-cars`` cars of every vehicle class of the wide fleet
(:mod:`generator.calibration`), each with ``--reference-drives`` reference drives
and ``--tests-per-car`` test drives, and its alarm threshold is set on the healthy
drives of a validation fleet and a healthy-only fleet (``--calibrated-cars 0``:
none is trained, and one left from an earlier run is removed).

The uncalibrated classifier (``runs/<name>/model.pt``) and the thresholded-SSI
baseline (``baseline.json``) judge a drive against the training fleet. With no
datasets given, their default training and validation splits are made with the
Gymnasium generator (``python -m generator dataset --car-ids 0 50`` with the same
seed and episode count makes the same episodes), and so is a split of healthy drives
that, with the validation split's healthy drives, sets the alarm threshold
(``--calibration`` gives one, ``--calibration-episodes 0`` or a given ``--val``
without it leaves the validation split's alone). With ``--train`` the default
validation and calibration splits drive the training file's fleet and roads (its
randomisation ranges).

Every default split is cached under ``--cache-dir``, so a second run starts training
at once. Splits use disjoint master seeds (:data:`models.config.SPLIT_SEEDS`), so no
scenario is in two of them; the run's configuration is
:class:`models.config.TrainConfig`, an option a field, saved whole in the
checkpoints. Prints the validation scores of every model.
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import sys
import time
import warnings
from pathlib import Path

import numpy as np

from common.cli import (
    ArgumentParser,
    UsageError,
    add_dataclass_options,
    output_folder,
    run_main,
    warn,
)
from common.errors import ProjectError
from common.io import atomic_write_bytes
from common.workers import keep_freed_memory
from features.vector import SCHEMA
from generator.calibration import (
    CalibratedConfig,
    FleetRanges,
    cached_calibrated,
    realistic_fleet,
)
from generator.dataset import Dataset, DatasetConfig, cached, load
from generator.scenario import FAULT_CLASSES, ScenarioRanges, ranges_from_dict
from models.baseline import MIN_HEALTHY_TRAIN, ThresholdBaseline
from models.calibrated import (
    CalibratedBaseline,
    CalibratedTyreModel,
    save_calibrated,
)
from models.checkpoint import save_checkpoint
from models.classifier import TyreFaultClassifier
from models.config import SPLIT_SEEDS, TrainConfig, default_ranges, run_record
from models.metrics import healthy_drives, scores, table, tyre_scores, tyre_table

FLEET = FleetRanges()
"""The calibrated model's fleet: every vehicle class, its default randomisation."""
PROG = "train.py"
ERRORS = (ProjectError, OSError, ValueError)  # user-input errors: one line each


def default_split(name: str, episodes: int, config: TrainConfig, ranges: ScenarioRanges) -> Dataset:
    """A default split (seed :data:`~models.config.SPLIT_SEEDS`), generated once and
    then reused from the cache."""
    data_config = DatasetConfig(
        episodes=episodes,
        seed=SPLIT_SEEDS[name],
        duration_s=config.duration_s,
        fs_hz=config.fs,
        ranges=ranges,
    )
    return cached(data_config, config.cache_dir, name, workers=config.workers)


def calibrated_split(
    name: str, cars: int, config: TrainConfig, ranges: FleetRanges = FLEET
) -> Dataset:
    """A default split of the calibrated model: ``cars`` cars of the wide fleet, each
    with its reference and test drives (seed :data:`~models.config.SPLIT_SEEDS`)."""
    data_config = CalibratedConfig(
        episodes=cars * config.tests_per_car,
        seed=SPLIT_SEEDS[name],
        reference_drives=config.reference_drives,
        tests_per_car=config.tests_per_car,
        duration_s=config.duration_s,
        fs_hz=config.fs,
        ranges=ranges,
    )
    return cached_calibrated(data_config, config.cache_dir, name, workers=config.workers)


def train_calibrated(config: TrainConfig, out: Path) -> dict[str, dict]:
    """Train the calibrated model and fit the calibrated baseline on the wide fleet;
    write ``out/calibrated.pt``; return both one's validation scores."""
    fleet = realistic_fleet() if config.realistic_effects else FLEET
    splits = {
        "cal_train": calibrated_split("cal_train", config.calibrated_cars, config, fleet),
        "cal_val": calibrated_split("cal_val", config.calibrated_val_cars, config, fleet),
    }
    if config.calibrated_healthy_cars:
        healthy_only = dataclasses.replace(fleet, low_count_shares=(1.0, 0.0, 0.0, 0.0, 0.0))
        cars = config.calibrated_healthy_cars
        splits["cal_calibration"] = calibrated_split("cal_calibration", cars, config, healthy_only)
    arrays = {
        name: (d.arrays["features"], d.arrays["ref_features"], d.arrays["tyre_loss_pct"])
        for name, d in splits.items()
    }
    model = CalibratedTyreModel(max_epochs=config.epochs, seed=config.seed, device=config.device)
    model.fit(*arrays["cal_train"], *arrays["cal_val"])
    # The alarm threshold from every healthy drive it was not trained on.
    held_out = [arrays[name] for name in splits if name != "cal_train"]
    healthy = [healthy_drives(loss) for _, _, loss in held_out]
    model.calibrate(
        np.concatenate([x[h] for (x, _, _), h in zip(held_out, healthy, strict=True)]),
        np.concatenate([r[h] for (_, r, _), h in zip(held_out, healthy, strict=True)]),
    )
    baseline = CalibratedBaseline().fit(*arrays["cal_train"])
    record = {
        **{f"{name}_meta": d.meta["config"] for name, d in splits.items()},
        "code_fingerprint": splits["cal_train"].meta.get("code_fingerprint"),
        "epochs_run": len(model.history_),
        **dataclasses.asdict(config),
    }
    save_calibrated(model, out / "calibrated.pt", config=record, baseline=baseline)
    x, r, loss = arrays["cal_val"]
    return {
        name: tyre_scores(loss, p.predict_low(x, r), p.predict_loss(x, r))
        for name, p in (("calibrated model", model), ("calibrated baseline", baseline))
    }


def targets(data: Dataset) -> np.ndarray:
    """(N, 2) array of [label, deflation_pct]."""
    return np.column_stack([data.arrays["label"], data.arrays["deflation_pct"]])


def evaluate_on(model: object, data: Dataset) -> dict:
    x = data.features
    return scores(
        data.arrays["label"],
        data.arrays["deflation_pct"],
        model.predict(x),
        model.predict_deflation(x),
        model.predict_wheel_deflations(x),
    )


def check_disjoint_and_alike(splits: dict[str, Dataset]) -> None:
    """No episode in two splits, and every split cut into the training data's windows.

    ``splits`` maps a description ("training data" first) to its dataset.

    Raises
    ------
    UsageError
        Naming the file and the problem.
    """
    for (name, first), (_, other) in itertools.combinations(splits.items(), 2):
        seeds = [d.arrays.get("episode_seed", np.empty(0, np.uint64)) for d in (first, other)]
        if shared := np.intersect1d(*seeds).size:
            raise UsageError(
                f"{other.path}: {shared} of its episodes are also in the {name} {first.path}: "
                "make the splits with different --seed"
            )
    train, *others = splits.values()
    window = (train.meta["config"]["duration_s"], train.meta["config"]["fs_hz"])
    for data in others:
        if (data.meta["config"]["duration_s"], data.meta["config"]["fs_hz"]) != window:
            raise UsageError(
                f"{data.path}: its windows ({data.meta['config']['duration_s']:g} s at "
                f"{data.meta['config']['fs_hz']:g} Hz) differ from the training data's "
                f"({window[0]:g} s at {window[1]:g} Hz)"
            )


def parse_args(argv: list[str] | None) -> TrainConfig:
    parser = ArgumentParser(prog=PROG, description=__doc__.split("\n\n")[0])
    add_dataclass_options(parser, TrainConfig)
    config = TrainConfig(**vars(parser.parse_args(argv)))
    if not config.name or Path(config.name).name != config.name or config.name in (".", ".."):
        raise UsageError(f"--name must be a plain folder name, got {config.name!r}")
    output_folder(
        str(Path(config.out_dir) / config.name),
        "--out-dir/--name",
        ("model.pt", "baseline.json", "history.json", "calibrated.pt"),
    )
    if not (config.train and config.val):
        output_folder(config.cache_dir, "--cache-dir")
    if config.device == "cuda":
        import torch

        if not torch.cuda.is_available():
            raise UsageError("--device cuda: no CUDA device is available here")
    return config


def main(argv: list[str] | None = None) -> int:
    config = parse_args(argv)
    started = time.perf_counter()
    keep_freed_memory()  # this process makes the datasets with --workers 1

    # 1. Data: the given splits, or the default ones (generated once, then cached), the
    #    default validation and calibration splits drawn from the training data's fleet.
    if config.train:
        train = load(config.train)
        ranges = ranges_from_dict(train.meta["config"]["ranges"])
    else:
        ranges = default_ranges()
        train = default_split("train", config.train_episodes, config, ranges)
    # The windows the model is made for are the training data's (evaluate.py and the
    # CSV diagnosis cut recordings to them), whatever --fs and --duration-s say.
    config.fs, config.duration_s = train.meta["config"]["fs_hz"], train.meta["config"]["duration_s"]
    val = (
        load(config.val)
        if config.val
        else default_split("val", config.val_episodes, config, ranges)
    )
    # Healthy drives for the alarm threshold besides the validation split's: the given
    # ones, or (with the default validation split) a generated split of healthy drives.
    calibration = None
    if config.calibration:
        calibration = load(config.calibration)
    elif not config.val and config.calibration_episodes:
        healthy_only = dataclasses.replace(ranges, healthy_share=1.0)
        calibration = default_split(
            "calibration", config.calibration_episodes, config, healthy_only
        )
    named = {"training data": train, "validation split": val, "calibration split": calibration}
    splits = {name: d for name, d in named.items() if d is not None}
    for data in splits.values():
        data.require_schema(SCHEMA)
    if calibration is not None and not np.any(calibration.arrays["label"] == 0):
        raise UsageError(f"{calibration.path}: no healthy drive to set the alarm threshold")
    counts = np.bincount(train.arrays["label"], minlength=len(FAULT_CLASSES))
    healthy = int(counts[0])
    if healthy < MIN_HEALTHY_TRAIN:
        raise UsageError(
            f"{train.path}: {healthy} healthy drives; the baseline's references need at "
            f"least {MIN_HEALTHY_TRAIN}"
        )
    check_disjoint_and_alike(splits)
    absent = [name for name, n in zip(FAULT_CLASSES[1:], counts[1:], strict=True) if n == 0]
    if absent:
        warn(
            train.path,
            f"no drive with a faulty {', '.join(absent)} tyre: the network cannot learn to name "
            + ("it" if len(absent) == 1 else "them"),
        )

    # 2. The network, with early stopping on the validation loss, and its alarm threshold
    #    from the healthy drives it was not trained on.
    import torch
    from tqdm import tqdm

    model = TyreFaultClassifier(device=config.device, max_epochs=config.epochs, seed=config.seed)
    with tqdm(total=config.epochs, desc="training", unit="epoch", file=sys.stderr) as bar:

        def progress(epoch: int, train_loss: float, val_loss: float) -> None:
            bar.set_postfix(train=f"{train_loss:.3f}", val=f"{val_loss:.3f}")
            bar.update(1)

        with warnings.catch_warnings():  # the CLI says it below, in one line, if it applies
            warnings.filterwarnings("ignore", message="the validation split has no healthy drive")
            model.fit(train.features, targets(train), val.features, targets(val), progress=progress)
    if calibration is None and not np.any(val.arrays["label"] == 0):
        warn(
            val.path,
            "no healthy drive, and no --calibration: no alarm threshold can be set, so the "
            "network declares its most probable class",
        )

    if calibration is not None:
        model.calibrate(
            np.concatenate([d.features[d.arrays["label"] == 0] for d in (val, calibration)])
        )

    # 3. The baseline, on the same training data.
    baseline = ThresholdBaseline().fit(train.features, targets(train))

    # 4. Validation scores, then the artefacts.
    metrics = {"model": evaluate_on(model, val), "baseline": evaluate_on(baseline, val)}
    out = Path(config.out_dir) / config.name
    data = {
        "train": train.path,
        "val": val.path,
        "train_meta": train.meta["config"],
        "val_meta": val.meta["config"],
        "calibration": None if calibration is None else calibration.path,
        "calibration_meta": None if calibration is None else calibration.meta["config"],
        "code_fingerprint": train.meta.get("code_fingerprint"),
    }
    fit = {
        "epochs_run": len(model.history_),
        "best_epoch": model.best_epoch_,
        "torch_threads": torch.get_num_threads(),
    }
    record = run_record(config, data, fit)
    save_checkpoint(model, out / "model.pt", config=record, metrics=metrics)
    baseline.save(out / "baseline.json")
    atomic_write_bytes(out / "history.json", json.dumps(model.history_).encode())

    # 5. The calibrated model, on cars of every class with their own reference drives
    #    (none: a calibrated model of an earlier run would not match this one's).
    if config.calibrated_cars:
        calibrated = train_calibrated(config, out)
    else:
        calibrated = {}
        (out / "calibrated.pt").unlink(missing_ok=True)
    in_sample = "" if calibration is None else " and the calibration split's"
    print(
        f"validation split ({len(val)} drives, {val.path}; its healthy drives{in_sample} set "
        "the alarm threshold, so its false-alarm rate is the budget's, not a test)"
    )
    print(table({"model": metrics["model"], "baseline": metrics["baseline"]}))
    if calibrated:
        print(
            f"\ncalibrated, validation fleet ({config.calibrated_val_cars} cars, "
            f"{config.reference_drives} reference drives each; its healthy drives set the "
            "alarm threshold)"
        )
        print(tyre_table(calibrated))
    elapsed = time.perf_counter() - started
    files = ("model.pt", "baseline.json", *(("calibrated.pt",) if calibrated else ()))
    print(f"wrote {', '.join(str(out / f) for f in files)} in {elapsed:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(run_main(PROG, main, None, ERRORS))
