"""Diagnosing recorded drives: CSV files in, one verdict per file out.

:func:`diagnose_files` is the library entry of ``evaluate.py --csv``: plain
arguments in, one result dict per file out (nothing printed). A recording is read
and checked (:func:`features.recording.read_recording`), resampled to the rate the
model was trained at (:func:`features.recording.analysis_samples`), and cut into windows of the
training length that cover it (:func:`windows`; a record shorter than one window
but at least :data:`features.recording.MIN_DURATION_S` long is analysed whole).
Each window is identified by SSI and diagnosed by the predictor's own rule
(``predict``: the classifier's alarm threshold); the verdict is the windows'
majority (:func:`majority`), the deflation the median over the windows that
agree with it, and the spread across windows is reported. Features far outside the training
distribution raise an out-of-distribution warning instead of a confident answer,
and so does a sensor whose gain, checked against the rigid-body constraint of the
body (:mod:`features.gains`), is off by more than :data:`GAIN_WARNING`.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from features.analysis import analyse
from features.errors import FeaturesError
from features.recording import CHANNELS, Recording, analysis_samples, read_recording
from features.vector import SCHEMA, feature_vector
from generator.scenario import FAULT_CLASSES
from models.config import TrainedSetup

OOD_SIGMA = 6.0
"""A standardised feature beyond this many training standard deviations is out of distribution."""

USUALLY_FOUND = 0.9
"""A mode found in at least this share of the training drives is one a drive usually has (-)."""

GAIN_WARNING = 0.1
"""A sensor whose estimated relative gain is off by more than this fraction gets a warning (-)."""


def windows(acc: np.ndarray, fs_hz: float, window_s: float) -> list[np.ndarray]:
    """Windows of ``window_s`` that cover the whole record; the record itself if shorter.

    A record of ``N >= n`` samples gets ``ceil(N / n)`` windows of ``n`` samples,
    spread evenly from its start to its end: consecutive when ``N`` is a multiple
    of ``n``, overlapping otherwise, so that every window is as long as the
    model's training windows and no sample is left out.
    """
    n = round(window_s * fs_hz)
    if acc.shape[0] <= n:
        return [acc]
    count = -(-acc.shape[0] // n)
    starts = np.round(np.linspace(0, acc.shape[0] - n, count)).astype(int)
    return [acc[k : k + n] for k in starts]


def out_of_distribution(model: Any, features: np.ndarray) -> list[str]:
    """Names of found features beyond :data:`OOD_SIGMA` of the training distribution."""
    std = getattr(model, "standardiser_", None)
    if std is None:
        return []
    z = (features - std.mean_) / std.scale_
    far = np.isfinite(z) & (np.abs(z) > OOD_SIGMA)
    # Found masks are binary: a rarely found mode being found is no distribution shift.
    return [SCHEMA.names[k] for k in np.flatnonzero(far) if not SCHEMA.names[k].endswith(".found")]


def missing_modes(model: Any, features: np.ndarray) -> list[str]:
    """Modes the training drives usually had that this window lacks, if half or more are missing.

    A missing mode is no outlier feature (its values are NaN), so a record in which
    SSI finds nothing a car has would pass :func:`out_of_distribution` unflagged.
    One or two missing modes are normal (the default model's training drives have
    each of the nine in 94-99 % of them); half of them missing is not.
    """
    std = getattr(model, "standardiser_", None)
    if std is None:
        return []
    usual = [
        k
        for k, name in enumerate(SCHEMA.names)
        if name.endswith(".found") and std.mean_[k] >= USUALLY_FOUND
    ]
    missing = [SCHEMA.names[k].removesuffix(".found") for k in usual if not features[k] > 0.5]
    return missing if usual and 2 * len(missing) >= len(usual) else []


def gain_warnings(gains: list[np.ndarray | None]) -> list[str]:
    """Warnings from the rigid-body gain check of each window (:mod:`features.gains`)."""
    if any(g is None for g in gains):
        return [
            "the channels do not move like the corners of a rigid body (fl - fr - rl + rr "
            "should vanish in the wheel band): check the channel order and signs; "
            "analysed as measured"
        ]
    log_gain = np.log(np.median(gains, axis=0))
    # Each sensor against the geometric mean of the other three (the estimates are
    # relative to all four, which would hide a quarter of one sensor's error).
    others = (log_gain.sum() - log_gain) / (log_gain.size - 1)
    relative = np.exp(log_gain - others) - 1.0
    k = int(np.argmax(np.abs(relative)))
    if abs(relative[k]) <= GAIN_WARNING:
        return []
    return [
        f"sensor {CHANNELS[k]} reads {100 * relative[k]:+.0f} % against the others "
        "(rigid-body check): check its sensitivity or --scale; divided out"
    ]


def majority(labels: np.ndarray, proba: np.ndarray) -> int:
    """The windows' verdict: their most frequent diagnosis, ties to the larger mean probability.

    ``labels`` are the predictor's own per-window diagnoses (``predict``: the
    classifier's alarm threshold, as on the scorecard), not the most probable
    classes of ``proba``.
    """
    counts = np.bincount(np.asarray(labels, dtype=int), minlength=len(FAULT_CLASSES))
    tied = np.flatnonzero(counts == counts.max())
    return int(tied[np.argmax(np.asarray(proba).mean(axis=0)[tied])])


def diagnose(recording: Recording, predictor: Any, model: Any) -> dict[str, Any]:
    """Verdict, probabilities, modes, spread and warnings for one recording.

    ``predictor`` gives the verdict (the classifier or the baseline); ``model`` is the
    classifier, whose checkpoint says the window and rate and whose training
    distribution the out-of-distribution checks use.
    """
    setup = TrainedSetup.from_config(model.config_)
    acc, fs, resampled = analysis_samples(recording, setup.fs_hz, "the model's")
    warnings = list(recording.warnings)
    if resampled:
        warnings.append(resampled)
    parts = windows(acc, fs, setup.duration_s)
    analyses = [analyse(w, fs) for w in parts]
    x = np.array([feature_vector(a) for a in analyses])
    proba = predictor.predict_proba(x)
    labels = predictor.predict(x)
    deflation = predictor.predict_deflation(x)
    mean = proba.mean(axis=0)
    verdict = majority(labels, proba)
    agree = labels == verdict
    odd = sorted({name for row in x for name in out_of_distribution(model, row)})
    lost = sorted({name for row in x for name in missing_modes(model, row)})
    for names, what, hint in (
        (
            odd,
            f"feature(s) beyond {OOD_SIGMA:g} sigma of the training data",
            "another vehicle or a sensor fault?",
        ),
        (
            lost,
            "mode(s) that the training drives had are missing",
            "is this a car's body vibration?",
        ),
    ):
        if names:
            listed = ", ".join(names[:4]) + (", ..." if len(names) > 4 else "")
            warnings.append(
                f"out of distribution: {len(names)} {what} ({listed}); "
                f"{hint} treat the verdict with caution"
            )
    warnings.extend(gain_warnings([a.identification.gains for a in analyses]))
    if len(parts) > 1 and agree.mean() < 1:
        warnings.append(f"windows disagree: {agree.sum()} of {len(parts)} support the verdict")
    return {
        "file": recording.source,
        "wheel": FAULT_CLASSES[verdict],
        "deflation_pct": float(np.median(deflation[agree])) if verdict else 0.0,
        "probabilities": {c: float(p) for c, p in zip(FAULT_CLASSES, mean, strict=True)},
        "windows": len(parts),
        "spread": {
            "agreeing_windows": float(agree.mean()),
            "deflation_std_pct": float(np.std(deflation[agree])) if verdict else 0.0,
            "probability_std": float(np.std(proba[:, verdict])),
        },
        "out_of_distribution": bool(odd or lost),
        "modes": [m.to_dict() for m in analyses[0].modes],
        "warnings": warnings,
        "error": None,
    }


def diagnose_files(
    paths: Sequence[str | os.PathLike[str]],
    predictor: Any,
    model: Any,
    *,
    fs_hz: float | None = None,
    units: str = "m/s2",
    scale: Mapping[str, float] | None = None,
    sensor_highpass_hz: float = 0.0,
) -> list[dict[str, Any]]:
    """Diagnose every recording of ``paths``: one result dict per file, in order.

    Parameters
    ----------
    paths : sequence of path-like
        CSV recordings in the project's format (:mod:`features.recording`).
    predictor, model
        As in :func:`diagnose`.
    fs_hz : float, optional
        Sample rate (Hz) of files without a time column.
    units : {"m/s2", "g"}
        Units of the files' accelerations.
    scale : mapping, optional
        Per-channel factors (``{"fl": 0.31, ...}``) the samples are multiplied by.
    sensor_highpass_hz : float
        Corner (Hz) of the sensors' AC coupling, divided out of each file; 0: none.

    Returns
    -------
    list of dict
        :func:`diagnose`'s result per file; a file that cannot be read or analysed
        gets ``"error"`` (one line) and None for its verdict, so one bad file does
        not stop the others.
    """
    trained_corner = TrainedSetup.from_config(model.config_).sensor_highpass_hz
    results = []
    for path in paths:
        try:
            recording = read_recording(
                path,
                fs_hz=fs_hz,
                units=units,
                scale=dict(scale or {}),
                sensor_highpass_hz=sensor_highpass_hz,
            )
            result = diagnose(recording, predictor, model)
        except (FeaturesError, OSError) as exc:
            message = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            message = message.removeprefix(f"{path}: ")  # the file is named once, below
            results.append(
                {
                    "file": str(path),
                    "wheel": None,
                    "deflation_pct": None,
                    "probabilities": None,
                    "modes": [],
                    "warnings": [],
                    "error": message,
                }
            )
            continue
        if trained_corner and sensor_highpass_hz:
            result["warnings"].append(
                f"the model was trained on sensors AC-coupled at {trained_corner:g} Hz, "
                "and --sensor-highpass-hz made this record flat: give it only for "
                "models trained on flat sensors"
            )
        results.append(result)
    return results
