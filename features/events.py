"""Discrete road events (potholes, joints, kerbs) in an acceleration record, to leave out.

SSI and every feature built on it assume a stationary response to a random road.
A pothole is an impulse: for a few seconds the car rings in its own modes, far
above the road's level, and a window that holds one is read as another car. So
the record is searched for samples beyond ``threshold`` robust standard
deviations of their channel (``1.4826`` times the median absolute deviation, which
the event itself barely moves), and the stretch from ``before_s`` before such a
sample to ``after_s`` after it is left out. The response to a random road is
close to Gaussian, for which 7 standard deviations come once in 4e11 samples;
a 3 cm pothole at 40 km/h reaches 10.

Examples
--------
>>> import numpy as np
>>> acc = np.random.default_rng(0).standard_normal((12000, 4))
>>> acc[6000] += 20.0
>>> [(round(e.start_s, 2), round(e.end_s, 2)) for e in find_events(acc, 200.0)]
[(29.5, 33.0)]
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

THRESHOLD_SIGMA = 7.0
"""Samples beyond this many robust standard deviations of their channel are an event (-)."""
BEFORE_S = 0.5
"""Left out before an event's first sample (s): the anti-alias filters' and SSI's lag reach."""
AFTER_S = 3.0
"""Left out after its last sample (s): six decay times of a body mode with 25 % damping at
1 Hz; wheel hops ring down ten times faster."""


@dataclass(frozen=True)
class Event:
    """A stretch of the record left out (s from its first sample), with its peak (sigma)."""

    start_s: float
    end_s: float
    peak_sigma: float


def find_events(
    acc: np.ndarray,
    fs_hz: float,
    threshold: float = THRESHOLD_SIGMA,
    before_s: float = BEFORE_S,
    after_s: float = AFTER_S,
) -> list[Event]:
    """Stretches of ``acc`` (n, channels; m/s^2) around samples beyond ``threshold`` sigma.

    Overlapping stretches merge; the stretches are clipped to the record.
    """
    x = np.asarray(acc, dtype=float)
    centred = x - np.median(x, axis=0)
    sigma = 1.4826 * np.median(np.abs(centred), axis=0)
    sigma[sigma <= 0] = np.inf  # a constant channel holds no event
    z = np.abs(centred) / sigma
    peak = z.max(axis=1)
    hits = np.flatnonzero(peak > threshold)
    events: list[Event] = []
    duration = x.shape[0] / fs_hz
    for k in hits:
        t = float(k) / fs_hz
        start, end = max(t - before_s, 0.0), min(t + after_s, duration)
        if events and start <= events[-1].end_s:
            last = events[-1]
            events[-1] = Event(last.start_s, end, max(last.peak_sigma, float(peak[k])))
        else:
            events.append(Event(start, end, float(peak[k])))
    return events


def clean_segments(n: int, fs_hz: float, events: list[Event]) -> list[tuple[int, int]]:
    """Sample ranges ``(start, stop)`` of a record of ``n`` samples between ``events``."""
    segments, start = [], 0
    for e in events:
        stop = int(np.floor(e.start_s * fs_hz))
        if stop > start:
            segments.append((start, stop))
        start = max(start, int(np.ceil(e.end_s * fs_hz)))
    if n > start:
        segments.append((start, n))
    return segments
