"""The scorecard: the classifier and the thresholded-SSI baseline on the same test drives.

:func:`score_splits` is the library entry of ``evaluate.py``'s dataset mode: it
scores both predictors on each split, writes the plots of the in-distribution
test split and returns the report that ``metrics.json`` holds. The default
splits (:func:`default_splits`) take the training run's window, rate, base
vehicle and randomisation from its checkpoint (:class:`~models.config.TrainedSetup`).
"""

from __future__ import annotations

import dataclasses
import os
import time
from pathlib import Path
from typing import Any

import numpy as np

from features.vector import SCHEMA, extract_features
from generator.dataset import Dataset, DatasetConfig, cached, episode_seeds
from generator.env import TyreFaultEnv
from models.calibrated import reference_stats
from models.config import SPLIT_SEEDS, UNSEEN_CARS, TrainedSetup, default_ranges
from models.metrics import (
    healthy_drives,
    operating_points,
    right_tyre_rate,
    scores,
    tyre_scores,
)
from models.plots import plot_confusion, plot_deflation, plot_detection

HARD_EPISODES = 500
"""Drives of each shifted default split (``unseen_cars``, ``road_E``)."""
METRICS, CONFUSION, DETECTION, DEFLATION, CALIBRATED_PNG = (
    "metrics.json",
    "confusion_matrices.png",
    "detection_vs_deflation.png",
    "deflation_pred_vs_true.png",
    "calibrated_scorecard.png",
)
REPORT_FILES = (METRICS, CONFUSION, DETECTION, DEFLATION, CALIBRATED_PNG)
"""What a report folder receives."""
FEATURE_GROUPS = {
    "body modes": ("bounce.", "pitch.", "roll."),
    "wheel-hop modes": ("wheel_",),
    "record level (rms, residual)": ("rms_", "energy_residual"),
    "axle forces": ("axle.", "axle_", "front_axle.", "rear_axle."),
    "sensor gains": ("gain_",),
}
"""Feature groups of the shuffle test (name prefixes); every feature is in one group."""


def default_splits(
    setup: TrainedSetup, episodes: int, cache_dir: str | os.PathLike[str], workers: int = 1
) -> dict[str, Dataset]:
    """The three default test splits, generated once and cached.

    ``test`` (``episodes`` drives of the training fleet), ``unseen_cars`` (cars of
    :data:`~models.config.UNSEEN_CARS`) and ``road_E`` (ISO 8608 class E, rougher
    than any training road), with the training run's window, sample rate, base
    vehicle and randomisation.
    """
    base = setup.ranges or default_ranges()
    specs = {
        "test": (episodes, base),
        "unseen_cars": (HARD_EPISODES, dataclasses.replace(base, car_ids=UNSEEN_CARS)),
        "road_E": (HARD_EPISODES, dataclasses.replace(base, road_classes=("E",))),
    }
    return {
        name: cached(
            DatasetConfig(
                episodes=n,
                seed=SPLIT_SEEDS[name],
                duration_s=setup.duration_s,
                fs_hz=setup.fs_hz,
                preset=setup.preset,
                ranges=ranges,
            ),
            cache_dir,
            name,
            workers=workers,
        )
        for name, (n, ranges) in specs.items()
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
    env = TyreFaultEnv(duration_s=duration_s, fs_hz=fs_hz)
    times = []
    for seed in range(n):
        raw, _ = env.reset(seed=seed)
        start = time.perf_counter()
        extract_features(raw.astype(np.float64), fs_hz)
        times.append(time.perf_counter() - start)
    return 1e3 * float(np.median(times))


def shared_episodes(setup: TrainedSetup, data: Dataset, split: str) -> int:
    """Episodes of ``data`` that were in the model's ``split`` ("train", "val" or "calibration").

    Episode seeds depend on a dataset's master seed and index alone
    (:func:`generator.dataset.episode_seeds`), so the checkpoint's record of the
    split's seed and size is enough to rebuild them; 0 when it holds none.
    """
    meta = setup.split_meta.get(split)
    seeds = data.arrays.get("episode_seed")
    if not meta or seeds is None:
        return 0
    return np.intersect1d(seeds, episode_seeds(meta["seed"], 0, meta["episodes"])).size


def other_code(trained: str | None, used: str | None) -> bool:
    """True if both code fingerprints are known and differ: the features of the model's
    training data and the ones it is given were made by different code."""
    return None not in (trained, used) and trained != used


def split_warnings(setup: TrainedSetup, data: Dataset) -> list[str]:
    """Why scores of the model on ``data`` would not compare with its test scores."""
    out = []
    window = (data.meta["config"].get("duration_s"), data.meta["config"].get("fs_hz"))
    trained = (setup.duration_s, setup.fs_hz)
    if None not in window and window != trained:
        out.append(
            f"windows of {window[0]:g} s at {window[1]:g} Hz, the model was trained on "
            f"{trained[0]:g} s at {trained[1]:g} Hz: scores not comparable"
        )
    if other_code(setup.code_fingerprint, data.meta.get("code_fingerprint")):
        out.append(
            "made by other generator/features code than the model's training data: "
            "retrain, or score data of the training code, for comparable scores"
        )
    roles = {
        "val": "validation drives (early stopping, alarm threshold)",
        "calibration": "calibration drives (alarm threshold)",
    }
    for split, role in roles.items():
        if shared := shared_episodes(setup, data, split):
            out.append(
                f"{shared} of its {len(data)} episodes are the model's {role}: "
                "its scores are optimistic"
            )
    return out


def score_splits(
    model: Any, baseline: Any, splits: dict[str, Dataset], report_dir: str | os.PathLike[str]
) -> dict[str, Any]:
    """Score both predictors on every split; plot the ``test`` split into ``report_dir``.

    Returns the report (``metrics.json``'s content but for ``model_path``):
    ``{"splits": {name: {"path", "model", "baseline"}}, "importance_macro_f1_drop":
    {...}, "ssi_features_ms_per_window": ...}``; the importance table and the plots
    come from the split named ``test``, if any.
    """
    report: dict[str, Any] = {"splits": {}}
    for name, data in splits.items():
        m, _, m_defl = score(model, data)
        b, _, b_defl = score(baseline, data)
        report["splits"][name] = {"path": data.path, "model": m, "baseline": b}
        if name != "test":
            continue
        folder = Path(report_dir)
        named = {"model": m, "baseline": b}
        plot_confusion(named, folder / CONFUSION)
        plot_detection(named, folder / DETECTION)
        truth, label = data.arrays["deflation_pct"], data.arrays["label"]
        pairs = {}
        for key, predictor, defl in (("model", model, m_defl), ("baseline", baseline, b_defl)):
            ok = (label > 0) & (predictor.predict(data.features) == label)
            pairs[key] = (truth[ok], defl[ok])
        plot_deflation(pairs, folder / DEFLATION)
        report["importance_macro_f1_drop"] = {
            "model": permutation_importance(model, data),
            "baseline": permutation_importance(baseline, data),
        }
    meta = next(iter(splits.values())).meta["config"]
    report["ssi_features_ms_per_window"] = ssi_ms_per_window(meta["duration_s"], meta["fs_hz"])
    return report


CALIBRATED_TEST_CARS = 850
"""Cars of the default calibrated test split: with 4 test drives each, about 1,000
healthy ones (the false-alarm target is measured on at least 1,000)."""
CALIBRATED_GROUPS = {
    "body modes": FEATURE_GROUPS["body modes"],
    "wheel-hop modes": FEATURE_GROUPS["wheel-hop modes"],
    "axle modes": ("front_axle.", "rear_axle."),
    "axle-force statistics": ("axle.", "axle_"),
    "record level and gains": ("rms_", "energy_residual", "gain_"),
}
"""Feature groups of the calibrated model's shuffle test; every feature is in one group."""


def calibrated_test_split(
    run: dict[str, Any], cars: int, cache_dir: str | os.PathLike[str], workers: int = 1
) -> Dataset:
    """The default calibrated test split: ``cars`` cars of the wide fleet never seen in
    training (master seed ``SPLIT_SEEDS["cal_test"]``), with the reference drives, test
    drives per car, window and rate of the calibrated model's training run ``run``."""
    from generator.calibration import CalibratedConfig, cached_calibrated

    config = CalibratedConfig(
        episodes=cars * int(run.get("tests_per_car", 4)),
        seed=SPLIT_SEEDS["cal_test"],
        reference_drives=int(run.get("reference_drives", 3)),
        tests_per_car=int(run.get("tests_per_car", 4)),
        duration_s=float(run.get("duration_s", 60.0)),
        fs_hz=float(run.get("fs", 200.0)),
    )
    return cached_calibrated(config, cache_dir, "cal_test", workers=workers)


def _per_tyre(predictor: Any, x: np.ndarray, r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return predictor.predict_low(x, r), predictor.predict_loss(x, r)


def uncalibrated_per_tyre(model: Any, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The one wheel the 5-class model names, as a low-tyre set, with its deflation."""
    label = model.predict(x)
    low = np.zeros((len(x), 4), dtype=bool)
    low[label > 0, label[label > 0] - 1] = True
    return low, np.where(low, model.predict_wheel_deflations(x), 0.0)


def score_calibrated(calibrated: Any, model: Any, data: Dataset, seed: int = 0) -> dict[str, Any]:
    """The calibrated model, the calibrated baseline and the uncalibrated model on the
    same test drives of unseen cars (:func:`models.metrics.tyre_scores` each), per
    vehicle class, and the calibrated model's shuffle test by feature group (the rise
    of its false alarms and the fall of its one-tyre detection at 20 % or more)."""
    x, r, loss = data.arrays["features"], data.arrays["ref_features"], data.arrays["tyre_loss_pct"]
    predictors = {"calibrated model": _per_tyre(calibrated, x, r)}
    if getattr(calibrated, "baseline_", None) is not None:
        predictors["calibrated baseline"] = _per_tyre(calibrated.baseline_, x, r)
    predictors["uncalibrated model"] = uncalibrated_per_tyre(model, x)
    classes = data.arrays["vehicle_class"]
    out: dict[str, Any] = {"path": data.path, "n": len(x)}
    out["scores"] = {name: tyre_scores(loss, low, est) for name, (low, est) in predictors.items()}
    out["per_class"] = {
        c: {
            name: tyre_scores(loss[classes == c], low[classes == c], est[classes == c])
            for name, (low, est) in predictors.items()
        }
        for c in sorted(set(classes.tolist()))
    }

    def detection(low: np.ndarray) -> float:
        return right_tyre_rate(tyre_scores(loss, low))

    base_low = predictors["calibrated model"][0]
    healthy = healthy_drives(loss)

    def false_alarms(low: np.ndarray) -> float:
        return float(low[healthy].any(axis=1).mean())

    mean = reference_stats(r)[0]
    rng = np.random.default_rng(seed)
    out["importance"] = {}
    for group, prefixes in CALIBRATED_GROUPS.items():
        cols = [k for k, name in enumerate(SCHEMA.names) if name.startswith(prefixes)]
        order = rng.permutation(len(x))
        # Each drive gets another drive's deviation in the group, from its own car's
        # references: the group's information is gone, the rest is intact.
        shuffled = x.copy()
        shuffled[:, cols] = (x[order] - mean[order] + mean)[:, cols]
        low = calibrated.predict_low(shuffled, r)
        out["importance"][group] = {
            "false_alarm_rise": false_alarms(low) - false_alarms(base_low),
            "detection_drop_20pct": detection(base_low) - detection(low),
        }
    return out
