"""A training run's configuration, the default splits' seeds, and reading both back.

:class:`TrainConfig` is everything ``train.py`` takes (each field is one of its
options); a checkpoint's ``config`` holds it whole, beside the provenance of the
data it was trained on. :meth:`TrainedSetup.from_config` is the one reader of
that record, for ``evaluate.py``, the CSV diagnosis and the benchmarks.

Examples
--------
>>> setup = TrainedSetup.from_config({})  # a checkpoint that recorded nothing
>>> setup.preset, setup.duration_s, setup.fs_hz, setup.ranges
('paper', 60.0, 200.0, None)
>>> SPLIT_SEEDS["train"], SPLIT_SEEDS["test"]
(1000, 3000)
"""

from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass, field
from typing import Any

from generator.scenario import ScenarioRanges, ranges_from_dict

SPLIT_SEEDS: dict[str, int] = {
    "train": 1000,
    "val": 2000,
    "calibration": 2500,
    "test": 3000,
    "unseen_cars": 4000,
    "road_E": 5000,
    "cal_train": 6000,
    "cal_val": 6500,
    "cal_calibration": 6700,
    "cal_test": 7000,
}
"""Master seed of every default split. Episode seeds are children of a split's master
seed (:func:`generator.dataset.episode_seeds`), so distinct master seeds give splits
that share no scenario."""

CAR_POOL = (0, 50)
"""The default training fleet: car ids 0-49 of the pool (:func:`generator.scenario.car_factors`)."""
UNSEEN_CARS = (10_000, 10_050)
"""Car ids of the ``unseen_cars`` test split: never in :data:`CAR_POOL`."""
CACHE_DIR = ".cache/datasets"
"""Where the default splits are cached (relative to the working folder)."""


def default_ranges(car_pool: tuple[int, int] = CAR_POOL) -> ScenarioRanges:
    """Randomisation of the default splits: the environment's ranges over a pool of cars."""
    return ScenarioRanges(car_ids=car_pool)


def _cores() -> int:
    return os.cpu_count() or 1


@dataclass
class TrainConfig:
    """One run of ``train.py``; every field is the command-line option of its name."""

    train: str | None = None
    """training dataset (.npz); default: generated and cached"""
    val: str | None = None
    """validation dataset (.npz); default: generated and cached"""
    calibration: str | None = None
    """dataset (.npz) whose healthy drives set the alarm threshold with the validation
    split's; default: generated and cached when --val is not given"""
    out_dir: str = "runs"
    """folder of the runs"""
    name: str = "default"
    """run name: writes OUT_DIR/NAME/"""
    epochs: int = field(default=300, metadata={"minimum": 1})
    """maximum epochs"""
    seed: int = 0
    """seed of the network's training"""
    device: str = field(default="cpu", metadata={"choices": ("cpu", "cuda")})
    """cpu or cuda (if available)"""
    train_episodes: int = field(default=8000, metadata={"minimum": 1})
    """drives of the default training split"""
    val_episodes: int = field(default=1000, metadata={"minimum": 1})
    """drives of the default validation split (early stopping, alarm threshold)"""
    calibration_episodes: int = 3000
    """healthy drives of the default calibration split (0: none)"""
    duration_s: float = 60.0
    """window length of one drive (s); a given --train sets it"""
    fs: float = 200.0
    """sample rate (Hz); a given --train sets it"""
    workers: int = field(default_factory=_cores, metadata={"minimum": 1})
    """worker processes that make the default splits (default: all cores)"""
    cache_dir: str = CACHE_DIR
    """folder of the cached default splits"""
    calibrated_cars: int = 600
    """cars of the calibrated model's training fleet, of every vehicle class (0: no
    calibrated model)"""
    calibrated_val_cars: int = field(default=150, metadata={"minimum": 1})
    """cars of its validation fleet (early stopping, alarm threshold)"""
    calibrated_healthy_cars: int = 100
    """cars of its healthy-only calibration fleet (alarm threshold; 0: none)"""
    reference_drives: int = field(default=3, metadata={"minimum": 1})
    """healthy reference drives of every car of the calibrated fleets"""
    tests_per_car: int = field(default=4, metadata={"minimum": 1})
    """test drives of every car of the calibrated fleets"""
    realistic_effects: bool = False
    """train the calibrated model on fleets with nonlinear dampers, sensor noise floor,
    drift, ADC, sensor positions and road coherence randomised: false alarms stay
    near 1 % under each, at the price of most 10-20 % detection (docs/calibration.md)"""


TRAIN_DEFAULTS = TrainConfig()
"""The configuration of ``python train.py`` with no arguments (``workers`` is the host's)."""


@dataclass(frozen=True)
class TrainedSetup:
    """What a checkpoint's ``config`` says of the model's training data.

    Attributes
    ----------
    run : TrainConfig
        The training run's configuration (defaults where an older checkpoint kept none).
    preset : str
        Base vehicle of the training data (a :mod:`generator.presets` name).
    ranges : ScenarioRanges or None
        Its randomisation; None if not recorded.
    duration_s, fs_hz : float
        The window (s) and sample rate (Hz) the model was trained on: what
        recordings are cut into and resampled to.
    code_fingerprint : str or None
        :func:`generator.dataset.code_fingerprint` of the training data's code.
    split_meta : dict
        ``{"train": ..., "val": ..., "calibration": ...}``: each split's dataset
        configuration (``DatasetConfig.to_dict()``), or None.
    """

    run: TrainConfig
    preset: str
    ranges: ScenarioRanges | None
    duration_s: float
    fs_hz: float
    code_fingerprint: str | None
    split_meta: dict[str, dict[str, Any] | None]

    @property
    def sensor_highpass_hz(self) -> float:
        """Corner of the training sensors' AC coupling (Hz; 0: flat)."""
        return 0.0 if self.ranges is None else float(self.ranges.sensor_highpass_hz)

    @classmethod
    def from_config(cls, config: dict[str, Any]) -> TrainedSetup:
        """Read a checkpoint's ``config`` (see :func:`run_record`)."""
        known = {f.name for f in dataclasses.fields(TrainConfig)}
        run = TrainConfig(**{k: v for k, v in config.items() if k in known})
        trained = config.get("train_meta") or {}
        return cls(
            run=run,
            preset=trained.get("preset", "paper"),
            ranges=ranges_from_dict(trained["ranges"]) if trained.get("ranges") else None,
            duration_s=float(run.duration_s),
            fs_hz=float(run.fs),
            code_fingerprint=config.get("code_fingerprint"),
            split_meta={s: config.get(f"{s}_meta") for s in ("train", "val", "calibration")},
        )


def run_record(config: TrainConfig, data: dict[str, Any], fit: dict[str, Any]) -> dict[str, Any]:
    """A checkpoint's ``config``: the data's provenance, the fit's facts and the run's
    configuration, whole.

    ``data`` holds the splits' paths and dataset configurations (``train``, ``val``,
    ``train_meta``, ...) and the code fingerprint, ``fit`` what the training did
    (epochs run, best epoch, threads); the run's dataset options give way to the
    paths that were used.
    """
    run = {k: v for k, v in dataclasses.asdict(config).items() if k not in data}
    return {**data, **fit, **run}
