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

Discrete road events (potholes, joints) are found first
(:func:`features.events.find_events`), reported in the warnings and left out:
windows are laid over the stretches between them (:func:`clean_windows`).
"""

from __future__ import annotations

import dataclasses
import os
import warnings as warnings_module
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from features.analysis import Analysis, analyse
from features.errors import FeaturesError, RecordingError
from features.events import BEFORE_S, clean_segments, find_events
from features.recording import (
    CHANNELS,
    MIN_DURATION_S,
    Recording,
    analysis_samples,
    read_recording,
)
from features.vector import SCHEMA, feature_vector
from generator.scenario import FAULT_CLASSES
from models.config import TrainedSetup
from models.profile import CarProfile

OOD_SIGMA = 6.0
"""A standardised feature beyond this many training standard deviations is out of distribution."""

USUALLY_FOUND = 0.9
"""A mode found in at least this share of the training drives is one a drive usually has (-)."""

GAIN_WARNING = 0.1
"""A sensor whose estimated relative gain is off by more than this fraction gets a warning (-)."""

GAIN_MATCH = 0.1
"""A record whose relative sensor gains differ from the references' by more than this
fraction was not measured by the same sensors (-)."""

FAR_FROM_REFERENCES = 11.0
"""A test window whose RMS deviation from the references exceeds this many within-car
scatters lies beyond what the car's own drives give (-). Measured on 1,200 test drives
of 300 cars never seen in training: the same car's healthy drives reach 3.7 (99th
percentile), its faulty ones 9.3; another car's drive lies beyond 11 in 90 % of
pairs (median 18)."""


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


def clean_windows(
    acc: np.ndarray, fs_hz: float, window_s: float
) -> tuple[list[np.ndarray], list[str]]:
    """:func:`windows` of the stretches of ``acc`` between road events, and a warning per event.

    A stretch shorter than the shortest record accepted
    (:data:`features.recording.MIN_DURATION_S`) is dropped; when events leave no
    stretch that long, the whole record is analysed, with a warning that its
    verdict includes them.
    """
    events = find_events(acc, fs_hz)
    if not events:
        return windows(acc, fs_hz, window_s), []
    notes = [
        f"road event (pothole, joint or kerb?) at {e.start_s + BEFORE_S:.1f} s, "
        f"{e.peak_sigma:.0f} sigma: {e.end_s - e.start_s:.1f} s left out"
        for e in events
    ]
    keep = [
        (a, b)
        for a, b in clean_segments(acc.shape[0], fs_hz, events)
        if b - a >= MIN_DURATION_S * fs_hz
    ]
    if not keep:
        return windows(acc, fs_hz, window_s), [
            *notes,
            "road events leave no stretch long enough to analyse: diagnosed with them in",
        ]
    return [w for a, b in keep for w in windows(acc[a:b], fs_hz, window_s)], notes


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


def window_features(
    recording: Recording, setup: TrainedSetup
) -> tuple[list[Analysis], np.ndarray, list[str]]:
    """Analyses and feature vectors of the windows of ``recording`` (module docstring),
    with the reading's warnings and the resampling's."""
    acc, fs, resampled = analysis_samples(recording, setup.fs_hz, "the model's")
    warnings = list(recording.warnings)
    if resampled:
        warnings.append(resampled)
    pieces, notes = clean_windows(acc, fs, setup.duration_s)
    warnings.extend(notes)
    geometry = recording.geometry()
    analyses = [analyse(w, fs, geometry=geometry) for w in pieces]
    return analyses, np.array([feature_vector(a) for a in analyses]), warnings


def _ood_warnings(model: Any, x: np.ndarray) -> list[str]:
    """Out-of-distribution warnings of feature vectors ``x`` against ``model``'s training."""
    odd = sorted({name for row in x for name in out_of_distribution(model, row)})
    lost = sorted({name for row in x for name in missing_modes(model, row)})
    out = []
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
            out.append(
                f"out of distribution: {len(names)} {what} ({listed}); "
                f"{hint} treat the verdict with caution"
            )
    return out


def diagnose(recording: Recording, predictor: Any, model: Any) -> dict[str, Any]:
    """Verdict, probabilities, modes, spread and warnings for one recording, uncalibrated.

    ``predictor`` gives the verdict (the classifier or the baseline); ``model`` is the
    classifier, whose checkpoint says the window and rate and whose training
    distribution the out-of-distribution checks use. The per-tyre keys name the one
    wheel the 5-class view can name: ``deflations_pct`` holds its deflation and 0
    for the others, ``low_tyres`` it alone.
    """
    analyses, x, warnings = window_features(recording, TrainedSetup.from_config(model.config_))
    proba = predictor.predict_proba(x)
    labels = predictor.predict(x)
    deflation = predictor.predict_deflation(x)
    mean = proba.mean(axis=0)
    verdict = majority(labels, proba)
    agree = labels == verdict
    ood = _ood_warnings(model, x)
    warnings.extend(ood)
    warnings.extend(gain_warnings([a.identification.gains for a in analyses]))
    if len(analyses) > 1 and agree.mean() < 1:
        warnings.append(f"windows disagree: {agree.sum()} of {len(analyses)} support the verdict")
    loss = float(np.median(deflation[agree])) if verdict else 0.0
    return {
        "file": recording.source,
        "wheel": FAULT_CLASSES[verdict],
        "deflation_pct": loss,
        "probabilities": {c: float(p) for c, p in zip(FAULT_CLASSES, mean, strict=True)},
        "windows": len(analyses),
        "spread": {
            "agreeing_windows": float(agree.mean()),
            "deflation_std_pct": float(np.std(deflation[agree])) if verdict else 0.0,
            "probability_std": float(np.std(proba[:, verdict])),
        },
        "out_of_distribution": bool(ood),
        "modes": [m.to_dict() for m in analyses[0].modes],
        "warnings": warnings,
        "error": None,
        "deflations_pct": {c: loss if FAULT_CLASSES[verdict] == c else 0.0 for c in CHANNELS},
        "low_tyres": [FAULT_CLASSES[verdict]] if verdict else [],
        "calibrated": False,
    }


def _deviation_rms(x: np.ndarray, reference: np.ndarray, scatter: np.ndarray) -> np.ndarray:
    """RMS over the features found in both of ``(x - reference) / scatter`` per row (-)."""
    z = (np.atleast_2d(x) - reference) / scatter
    with warnings_module.catch_warnings():  # no feature found in both: NaN
        warnings_module.simplefilter("ignore", RuntimeWarning)
        return np.sqrt(np.nanmean(z**2, axis=1))


def reference_distance(x: np.ndarray, windows: np.ndarray, scatter: np.ndarray) -> float:
    """How far feature vectors ``x`` (W, F) lie from reference windows (K, F): the
    largest RMS deviation from their mean, in within-car scatters ``scatter`` (-)."""
    with warnings_module.catch_warnings():  # a feature no reference found: NaN
        warnings_module.simplefilter("ignore", RuntimeWarning)
        mean = np.nanmean(windows, axis=0)
    return float(np.nanmax(_deviation_rms(x, mean, scatter)))


def diagnose_calibrated(
    recording: Recording, model: Any, calibrated: Any, profile: CarProfile
) -> dict[str, Any]:
    """Each tyre's verdict against the car's healthy reference drives (``profile``).

    Every window of the record is diagnosed by ``calibrated`` against all the
    reference windows; a tyre is low when most windows judge it so, its loss is
    the windows' median. ``probabilities`` holds the windows' mean probability that
    each tyre is low, and under ``"none"`` one minus the largest of them. Raises
    :class:`~features.errors.RecordingError` when the record's sensors cannot be
    matched to the references'.
    """
    setup = TrainedSetup.from_config(model.config_)
    analyses, x, warnings = window_features(recording, setup)
    gains = [a.identification.gains for a in analyses]
    mismatch = sensor_mismatch(profile.gains, gains)
    if mismatch:
        raise RecordingError(f"{recording.source}: {mismatch}")
    refs = np.broadcast_to(profile.windows, (len(x), *profile.windows.shape))
    proba = calibrated.predict_low_proba(x, refs)
    low_windows = calibrated.predict_low(x, refs)
    losses = calibrated.predict_loss(x, refs)
    low = low_windows.mean(axis=0) > 0.5
    loss = np.median(losses, axis=0)
    worst = int(np.argmax(np.where(low, loss, -np.inf))) if low.any() else -1
    verdict = worst + 1
    agree = (low_windows == low).all(axis=1)
    far = reference_distance(x, profile.windows, calibrated.scatter_)
    if far > FAR_FROM_REFERENCES:
        warnings.append(
            f"far from the reference drives (RMS deviation {far:.1f} within-car "
            "scatters): another car or sensor mounting, or a road or speed unlike the "
            "references'? treat the verdict with caution"
        )
    warnings.extend(gain_warnings(gains))
    if len(analyses) > 1 and agree.mean() < 1:
        warnings.append(f"windows disagree: {agree.sum()} of {len(analyses)} support the verdict")
    p_none = 1 - proba.max(axis=1)
    return {
        "file": recording.source,
        "wheel": FAULT_CLASSES[verdict],
        "deflation_pct": float(loss[worst]) if verdict else 0.0,
        "probabilities": {
            "none": float(p_none.mean()),
            **{c: float(p) for c, p in zip(CHANNELS, proba.mean(axis=0), strict=True)},
        },
        "windows": len(analyses),
        "spread": {
            "agreeing_windows": float(agree.mean()),
            "deflation_std_pct": float(np.std(losses[:, worst])) if verdict else 0.0,
            "probability_std": float(np.std(p_none if not verdict else proba[:, worst])),
        },
        "out_of_distribution": bool(far > FAR_FROM_REFERENCES),
        "modes": [m.to_dict() for m in analyses[0].modes],
        "warnings": warnings,
        "error": None,
        "deflations_pct": {c: float(v) for c, v in zip(CHANNELS, loss, strict=True)},
        "low_tyres": [c for c, is_low in zip(CHANNELS, low, strict=True) if is_low],
        "calibrated": True,
    }


def sensor_mismatch(reference: np.ndarray | None, gains: list[np.ndarray | None]) -> str | None:
    """Why a record's sensors cannot be the references' (relative gains apart by more
    than :data:`GAIN_MATCH`), or None."""
    found = [g for g in gains if g is not None]
    if reference is None or not found:
        return None
    ratio = np.log(np.median(found, axis=0)) - np.log(reference)
    ratio -= ratio.mean()
    k = int(np.argmax(np.abs(ratio)))
    if abs(np.expm1(ratio[k])) <= GAIN_MATCH:
        return None
    return (
        f"its sensors do not match the reference drives' (sensor {CHANNELS[k]} reads "
        f"{100 * np.expm1(ratio[k]):+.0f} % against them): the same sensors, mounting and "
        "channel order are needed"
    )


UNCALIBRATED = (
    "not calibrated: judged against the training fleet, which assumes a car like it; "
    "give this car's healthy reference drives (--reference or --profile) for a verdict "
    "against its own reset"
)
"""The warning of every verdict made without references."""

MIN_REFERENCE_S = 120.0
"""Shortest total length of the reference drives (s): three drives of 60 s, say."""

REFERENCE_DISAGREEMENT = 6.0
"""A reference window whose RMS deviation from the other references' mean exceeds this
many within-car scatters disagrees with them beyond their expected scatter (-): on the
same 300 cars, 99 % of reference drives lie within 4.3 of the other two."""

FAULTY_REFERENCE_PCT = 25.0
"""A reference drive the uncalibrated model reads as this low or lower gets a warning (%)."""


def _read(path: str | os.PathLike[str], options: Mapping[str, Any]) -> Recording:
    recording = read_recording(
        path,
        fs_hz=options.get("fs_hz"),
        units=options.get("units", "m/s2"),
        scale=dict(options.get("scale") or {}),
        sensor_highpass_hz=options.get("sensor_highpass_hz", 0.0),
    )
    offsets = options.get("sensor_offsets_m")
    return (
        recording if offsets is None else dataclasses.replace(recording, sensor_offsets_m=offsets)
    )


def build_profile(
    paths: Sequence[str | os.PathLike[str]],
    model: Any,
    calibrated: Any,
    fingerprint: str,
    **options: Any,
) -> tuple[CarProfile, list[str]]:
    """Learn a car's profile from its healthy reference drives; with the warnings.

    ``options`` are :func:`diagnose_files`' reading options. Warned about: a
    reference whose windows disagree with the other references' beyond their
    expected scatter, one the uncalibrated ``model`` reads as a low tyre (a tyre low
    at the reset would be learnt as normal) or, for references unlike that model's
    training fleet, that this cannot be checked; and the warnings of reading each file.

    Raises
    ------
    RecordingError
        For a reference that cannot be read or analysed, references shorter than
        :data:`MIN_REFERENCE_S` in total, or references measured by different sensors.
    """
    setup = TrainedSetup.from_config(model.config_)
    rows, references, gains, warnings = [], [], [], []
    unchecked = 0
    for path in paths:
        recording = _read(path, options)
        analyses, x, notes = window_features(recording, setup)
        warnings.extend(f"reference {recording.source}: {w}" for w in notes)
        labels = model.predict(x)
        verdict = majority(labels, model.predict_proba(x))
        loss = float(np.median(model.predict_deflation(x)[labels == verdict])) if verdict else 0.0
        unlike = bool(_ood_warnings(model, x))
        unchecked += unlike
        if verdict and loss >= FAULTY_REFERENCE_PCT and not unlike:
            warnings.append(
                f"reference {recording.source} looks like a drive with the "
                f"{FAULT_CLASSES[verdict]} tyre {loss:.0f} % low (uncalibrated model): a tyre "
                "low at the reset is learnt as normal; check the pressures and reset again"
            )
        rows.append(x)
        gains.append([a.identification.gains for a in analyses])
        references.append(
            {
                "file": recording.source,
                "fs_hz": recording.fs_hz,
                "duration_s": recording.duration_s,
                "windows": len(x),
                "verdict": FAULT_CLASSES[verdict],
            }
        )
    if unchecked:
        warnings.append(
            f"{unchecked} of {len(references)} reference drive(s) are unlike the uncalibrated "
            "model's training fleet: whether a tyre was already low at the reset cannot be "
            "checked; make sure the pressures were at placard when the references were driven"
        )
    total = sum(r["duration_s"] for r in references)
    if total < MIN_REFERENCE_S:
        raise RecordingError(
            f"the reference drives hold {total:.0f} s; at least {MIN_REFERENCE_S:.0f} s in total "
            "are needed (for example 3 drives of 60 s at different speeds)"
        )
    found = [g for per_file in gains for g in per_file if g is not None]
    reference_gains = np.median(found, axis=0) if found else None
    for r, per_file in zip(references, gains, strict=True):
        mismatch = sensor_mismatch(reference_gains, per_file)
        if mismatch:
            raise RecordingError(
                f"reference {r['file']}: "
                + mismatch.replace("the reference drives'", "the other references'")
            )
    windows_all = np.concatenate(rows)
    if len(rows) > 1:
        for r, x in zip(references, rows, strict=True):
            others = np.concatenate([y for y in rows if y is not x])
            far = reference_distance(x, others, calibrated.scatter_)
            if far > REFERENCE_DISAGREEMENT:
                warnings.append(
                    f"reference {r['file']} disagrees with the other references (RMS deviation "
                    f"{far:.1f} within-car scatters): the same car, sensors and tyres "
                    "at the reset pressures are needed"
                )
    profile = CarProfile(
        windows=windows_all,
        references=tuple(references),
        gains=reference_gains,
        window_s=setup.duration_s,
        fs_hz=setup.fs_hz,
        model_fingerprint=fingerprint,
        sensor_offsets_m=options.get("sensor_offsets_m"),
    )
    return profile, warnings


def _offsets(offsets: Any) -> tuple[tuple[float, ...], ...]:
    """Sensor offsets as plain floats, the corners as zeros, for comparison."""
    if offsets is None:
        return ((0.0,) * 4, (0.0,) * 4)
    return tuple(tuple(float(v) for v in part) for part in offsets)


def diagnose_files(
    paths: Sequence[str | os.PathLike[str]],
    predictor: Any,
    model: Any,
    *,
    fs_hz: float | None = None,
    units: str = "m/s2",
    scale: Mapping[str, float] | None = None,
    sensor_highpass_hz: float = 0.0,
    calibrated: Any = None,
    profile: CarProfile | None = None,
    sensor_offsets_m: tuple[tuple[float, ...], tuple[float, ...]] | None = None,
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
    calibrated, profile : optional
        A calibrated model (:class:`models.calibrated.CalibratedTyreModel`) and the
        car's profile (:func:`build_profile`): each file is then diagnosed against
        the car's references (:func:`diagnose_calibrated`); without them, against
        the training fleet, with the :data:`UNCALIBRATED` warning.
    sensor_offsets_m : (4-tuple, 4-tuple), optional
        Where the sensors sat, forward of and inboard of each wheel centre (m,
        fl, fr, rl, rr; :attr:`features.recording.Recording.sensor_offsets_m`).
        None: on the corners. Positions far from the true ones show as sensor
        gains off by more than :data:`GAIN_WARNING` (a warning).

    Returns
    -------
    list of dict
        :func:`diagnose`'s (or :func:`diagnose_calibrated`'s) result per file; a file
        that cannot be read or analysed gets ``"error"`` (one line) and None for its
        verdict, so one bad file does not stop the others.
    """
    options = {
        "fs_hz": fs_hz,
        "units": units,
        "scale": scale,
        "sensor_highpass_hz": sensor_highpass_hz,
        "sensor_offsets_m": sensor_offsets_m,
    }
    moved = None
    if profile is not None and sensor_offsets_m is None:
        options["sensor_offsets_m"] = profile.sensor_offsets_m  # the references' sensors
    elif profile is not None and _offsets(sensor_offsets_m) != _offsets(profile.sensor_offsets_m):
        moved = (
            "the sensor positions given differ from the references': the diagnosis compares "
            "records of sensors in different places"
        )
    trained_corner = TrainedSetup.from_config(model.config_).sensor_highpass_hz
    results = []
    for path in paths:
        try:
            recording = _read(path, options)
            if profile is not None and calibrated is not None:
                result = diagnose_calibrated(recording, model, calibrated, profile)
            else:
                result = diagnose(recording, predictor, model)
                result["warnings"].append(UNCALIBRATED)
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
                    "deflations_pct": None,
                    "low_tyres": None,
                    "calibrated": profile is not None and calibrated is not None,
                }
            )
            continue
        if moved:
            result["warnings"].append(moved)
        if trained_corner and sensor_highpass_hz:
            result["warnings"].append(
                f"the model was trained on sensors AC-coupled at {trained_corner:g} Hz, "
                "and --sensor-highpass-hz made this record flat: give it only for "
                "models trained on flat sensors"
            )
        results.append(result)
    return results
