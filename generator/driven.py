"""Drives whose speed changes: the road laid out in space, each tyre where the car is.

At a constant speed the road is a multisine in time and the spectral simulator
(:mod:`generator.simulate`) is exact. When the car accelerates or brakes, each tyre
sees the profile at the distance it has covered: ``x_f(t) = int v dt`` for the
front tyres, ``x_f(t) - wheelbase`` for the rear ones, so the wheelbase delay
``wheelbase / v`` grows as the car slows and the road's spectrum in time slides
with the speed.

The two tracks are drawn in space as periodic multisines over the distance covered
(ISO 8608 and the left/right coherency of :class:`generator.road.RoadSpec`, by the
same generator, with distance for time: :func:`generator.road.track_weights` at
1 m/s), sampled every :data:`DX_M`. They are evaluated at each tyre's position on
a time grid :data:`OVERSAMPLE` times the sample rate by cubic interpolation (the
profile's shortest wave, 10 cm, spans 20 samples: interpolation error below 1e-5 of
its amplitude), and the linear car responds exactly to that input taken as
piecewise linear (:func:`generator.hold.run`). The car starts at rest
:data:`WARMUP_S` before the record, at the profile's first speed; the outputs come
to the sample rate through a zero-phase anti-alias FIR
(``scipy.signal.resample_poly``), as a measuring system's would.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from scipy.interpolate import CubicSpline
from scipy.signal import resample_poly

from generator.hold import discretise, run
from generator.model import state_space
from generator.params import VehicleParams
from generator.road import RoadSpec, draw_phasors, track_weights

OVERSAMPLE = 8
"""Time grid of the response over the sample rate (-)."""
DX_M = 0.005
"""Spacing of the road's samples in space (m)."""
WARMUP_S = 10.0
"""Driven before the record, from rest (s): the body modes' transient is gone to 1e-5."""
TAIL_S = 1.0
"""Driven after it, so that the anti-alias filter has samples on both sides (s)."""


def distance_m(road: RoadSpec, t_s: np.ndarray, duration_s: float) -> np.ndarray:
    """Distance covered by the front axle at ``t_s`` from the record's start (m).

    The speed is ``road.speed_profile_kmh`` at equally spaced instants from 0 to
    ``duration_s``, linear in between, its first value before and its last after;
    the distance is its exact integral.
    """
    knots_t = np.linspace(0.0, duration_s, len(road.speed_profile_kmh))
    knots_v = np.asarray(road.speed_profile_kmh) / 3.6
    # Integral of a piecewise-linear speed: trapezoids between knots, then within one.
    at_knots = np.concatenate(
        [[0.0], np.cumsum(np.diff(knots_t) * 0.5 * (knots_v[1:] + knots_v[:-1]))]
    )
    t = np.asarray(t_s, dtype=float)
    k = np.clip(np.searchsorted(knots_t, t, side="right") - 1, 0, len(knots_t) - 2)
    v = np.interp(t, knots_t, knots_v)
    inside = at_knots[k] + (t - knots_t[k]) * 0.5 * (knots_v[k] + v)
    before = knots_v[0] * t
    after = at_knots[-1] + knots_v[-1] * (t - duration_s)
    return np.where(t < 0, before, np.where(t > duration_s, after, inside))


def driven_outputs(
    params: VehicleParams,
    road: RoadSpec,
    n_drives: int,
    n: int,
    fs_hz: float,
    names: tuple[str, ...],
    rng: np.random.Generator,
) -> tuple[np.ndarray, np.ndarray]:
    """Outputs and tyre road heights of drives at ``road.speed_profile_kmh``.

    Returns
    -------
    outputs : ndarray, shape (n_drives, 4 len(names), n)
        The model outputs at the sample instants (m/s^2, m), 4 channels per group.
    road_m : ndarray, shape (n_drives, n, 4)
        Road height under fl, fr, rl, rr at the sample instants (m).
    """
    duration = n / fs_hz
    warm, tail = round(WARMUP_S * fs_hz) * OVERSAMPLE, round(TAIL_S * fs_hz) * OVERSAMPLE
    t = (np.arange(-warm, n * OVERSAMPLE + tail)) / (fs_hz * OVERSAMPLE)
    front = distance_m(road, t, duration)
    rear = front - params.wheelbase_m
    start = rear[0]
    length = front[-1] - start + 1.0
    n_space = 2 * int(np.ceil(length / DX_M / 2))
    track = params.half_track_front_m + params.half_track_rear_m
    in_space = dataclasses.replace(road, speed_kmh=3.6, speed_profile_kmh=())  # 1 m/s: t = x
    weights = track_weights(in_space, n_space, 1.0 / DX_M, 0.0, track)[:, :2]
    spectra = np.einsum("fji,bif->bjf", weights, draw_phasors(rng, n_drives, n_space))
    profiles = np.fft.irfft(spectra, n=n_space, axis=-1)  # (b, left/right, n_space)
    x = np.arange(n_space + 1) * DX_M
    closed = np.concatenate([profiles, profiles[..., :1]], axis=-1)
    spline = CubicSpline(x, closed, axis=-1, bc_type="periodic")
    period = n_space * DX_M
    z = np.empty((n_drives, t.size, 4))
    for j, (positions, side) in enumerate(((front, 0), (front, 1), (rear, 0), (rear, 1))):
        z[:, :, j] = spline(np.mod(positions - start, period))[:, side, :]
    disc = discretise(
        state_space(params, outputs=names, inputs="road_disp"), 1.0 / (fs_hz * OVERSAMPLE)
    )
    fine = run(disc, z)  # (b, t, p)
    coarse = resample_poly(fine, 1, OVERSAMPLE, axis=1)[:, warm // OVERSAMPLE :][:, :n]
    road_m = z[:, warm : warm + n * OVERSAMPLE : OVERSAMPLE]
    return coarse.transpose(0, 2, 1), road_m
