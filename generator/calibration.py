"""Calibrated episodes: a car's healthy reference drives, then its test drives.

An indirect TPMS is reset by the driver with the tyres at their placard pressure
and learns the car from the drives that follow; later drives are judged against
what it learnt (``shared/reference/facts.md``, "Indirect TPMS"). A calibrated
episode is that: one car of the wide fleet (:mod:`generator.fleet`), its K
healthy *reference drives* at the reset state (other speeds, roads and payloads),
then test drives of the same car, its sensors included, in which any of the 15
combinations of its tyres may have lost pressure against the reset, and all four
may have moved together by a few percent with temperature (no fault).

Every car is a function of the master seed and its index alone
(``SeedSequence(seed, spawn_key=(car,))``), so a dataset's contents do not depend
on the number of workers; each car's reference features are computed once and
shared by its test drives.

Dataset layout (``.npz``; the keys of :mod:`generator.dataset` where they apply):

====================  ====================  ===========================================
key                   shape, dtype          meaning
====================  ====================  ===========================================
features              (N, F) float64        the test drive's SSI feature vector
ref_features          (N, K, F) float64     its car's K reference drives' vectors
tyre_loss_pct         (N, 4) float64        each tyre's pressure loss against the
                                            reset (%, negative when above)
low                   (N, 4) int64          1 where that loss is at least
                                            :data:`LOW_PCT`
label, wheel          (N,) int64, str       the most deflated low tyre (0 / "none"
                                            when none is low), as in the 5-class view
deflation_pct         (N,) float64          its loss against the reset (%), 0 if none
car_index             (N,) int64            the car within this dataset
vehicle_class         (N,) str              its class (:data:`~generator.fleet.VEHICLE_CLASSES`)
speed_kmh, payload_kg (N,) float64          the test drive's
road_class            (N,) str              ISO 8608 class of the test drive
meta                  () str                JSON: as :mod:`generator.dataset`, with
                                            ``"calibrated": true``
====================  ====================  ===========================================
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from common.workers import prepare_worker
from features.vector import SCHEMA, extract_features
from generator.dataset import (
    Dataset,
    code_fingerprint,
    concatenate_shards,
    dataset_meta,
    load,
    save,
)
from generator.env import ACC_BOUND, check_feature_window
from generator.fleet import VEHICLE_CLASSES, draw_car
from generator.nonlinear import DamperSpec, equivalent_linear
from generator.params import CORNERS, ParameterError, VehicleParams
from generator.road import ISO8608_GD_N0_M3, RoadSpec
from generator.scenario import FAULT_CLASSES, with_payload
from generator.simulate import SensorSpec, simulate_drives

LOW_PCT = 10.0
"""A tyre is low from this pressure loss against the reset on (%)."""
HEALTHY_PCT = 5.0
"""A drive is healthy while every tyre's loss against the reset is below this (%).
A healthy tyre of the default fleet moves by at most 4 % (a 3 % temperature shift
and 1 % of its own), a leak of 10 % or more ends at least 6.4 % below the reset; a
tyre between this and :data:`LOW_PCT` is *marginal*: neither healthy nor low, so a
diagnosis is neither required nor forbidden to name it."""


CARS_PER_SHARD = 8
"""Cars simulated by one worker task."""


@dataclass(frozen=True)
class FleetRanges:
    """What varies between the cars of a fleet and between the drives of one car.

    Parameters
    ----------
    classes : tuple of str
        Vehicle classes, drawn with equal probability.
    tolerance_pct : float
        Per-corner production tolerance of springs and dampers (%, part of the car).
    speed_kmh : (float, float)
        Speed of every drive (km/h).
    road_classes : tuple of str
        ISO 8608 classes of the drives.
    payload_kg : (float, float)
        Payload of every drive, reference and test alike (kg): it changes between them.
    reset_scatter_pct : float
        The tyres at the reset lie within +- this of placard pressure (%).
    temperature_pct : float
        Between reset and test all four tyres move together within +- this (%).
    tyre_scatter_pct : float
        ... and each tyre on its own within +- this (%).
    low_count_shares : 5-tuple of float
        Probabilities of 0, 1, 2, 3 and 4 leaking tyres in a test drive (-).
    deflation_pct : (float, float)
        Loss of a leaking tyre against the reset (%); the four tyres of a diffuse
        loss share one draw, each within +- 2 % of it.
    noise : (float, float)
        Sensor noise of each drive, standard deviation / channel RMS (-).
    gain_error_pct : float
        Each sensor's gain error, +- this (%), fixed per car (the same sensors).
    sensor_highpass_hz : float
        Corner of the sensors' AC coupling (Hz; 0: flat to DC).
    rebound_ratio, knee_mps, blowoff_slope : (float, float)
        The car's dampers (:class:`generator.nonlinear.DamperSpec`), drawn per car;
        the defaults are the linear damper. A nonlinear car's drives take its
        equivalent-linear car on each drive's road
        (:func:`generator.nonlinear.equivalent_linear`): the dampers soften as
        the road gets rougher or the car faster, between references and tests too.
    noise_mps2, drift_mps2 : (float, float)
        The sensors' own noise floor and 1/f drift (m/s^2, RMS), drawn per drive.
    lsb_mps2, full_scale_mps2 : float
        The sensors' ADC step and range (m/s^2).
    sensor_forward_m, sensor_inboard_m : (float, float)
        Where each sensor sits, forward of and inboard of its wheel centre (m),
        drawn per car and sensor; the features read the records as if the sensors
        sat on the corners (a diagnosis that is not told).
    coherence_models : tuple of str
        Left/right road coherence of each drive (:class:`generator.road.RoadSpec`),
        drawn with equal probability.
    speed_change_kmh : (float, float)
        How much the speed changes within a drive (km/h, negative: braking), drawn
        per drive: from the drive's speed to that plus the change, linearly, at
        least 5 km/h (:mod:`generator.driven`).
    waviness : (float, float)
        The road's waviness ``w`` (:attr:`generator.road.RoadSpec.waviness`), drawn
        per drive: reference and test drives of one car on roads of other spectral
        tilts. ISO 8608's 2 +- 0.3 by default (an assumed spread, not a survey's): a
        model trained on roads of waviness 2 alone raised 5.8 % false alarms on such
        roads (``docs/calibration.md``); ``(2.0, 2.0)`` is the fleet before roads
        varied, bit for bit.
    time_domain_dampers : bool
        Integrate nonlinear dampers in time (:func:`generator.nonlinear.correction`)
        instead of taking the equivalent-linear car: exact, about 100 times slower.

    Each of the last group is drawn only when its range is not its default, so a
    fleet without them is bit for bit the fleet before they existed.
    """

    classes: tuple[str, ...] = tuple(VEHICLE_CLASSES)
    tolerance_pct: float = 10.0
    speed_kmh: tuple[float, float] = (20.0, 120.0)
    road_classes: tuple[str, ...] = ("A", "B", "C", "D")
    payload_kg: tuple[float, float] = (0.0, 400.0)
    reset_scatter_pct: float = 2.0
    temperature_pct: float = 3.0
    tyre_scatter_pct: float = 1.0
    low_count_shares: tuple[float, ...] = (0.3, 0.4, 0.1, 0.05, 0.15)
    deflation_pct: tuple[float, float] = (10.0, 50.0)
    noise: tuple[float, float] = (0.005, 0.03)
    gain_error_pct: float = 3.0
    sensor_highpass_hz: float = 0.0
    rebound_ratio: tuple[float, float] = (1.0, 1.0)
    knee_mps: tuple[float, float] = (float("inf"), float("inf"))
    blowoff_slope: tuple[float, float] = (1.0, 1.0)
    noise_mps2: tuple[float, float] = (0.0, 0.0)
    drift_mps2: tuple[float, float] = (0.0, 0.0)
    lsb_mps2: float = 0.0
    full_scale_mps2: float = float("inf")
    sensor_forward_m: tuple[float, float] = (0.0, 0.0)
    sensor_inboard_m: tuple[float, float] = (0.0, 0.0)
    coherence_models: tuple[str, ...] = ("ammon",)
    speed_change_kmh: tuple[float, float] = (0.0, 0.0)
    waviness: tuple[float, float] = (1.7, 2.3)
    time_domain_dampers: bool = False

    def __post_init__(self) -> None:
        for model in self.coherence_models or ("",):
            RoadSpec(coherence_model=model)
        for w in self.waviness:
            RoadSpec(waviness=w)
        spans = ("rebound_ratio", "knee_mps", "blowoff_slope", "noise_mps2", "drift_mps2")
        for name in (
            *spans,
            "sensor_forward_m",
            "sensor_inboard_m",
            "speed_change_kmh",
            "waviness",
        ):
            lo, hi = getattr(self, name)
            if not lo <= hi:
                raise ParameterError(f"{name} must satisfy low <= high, got {(lo, hi)}")
        DamperSpec(self.rebound_ratio[0], self.knee_mps[0], self.blowoff_slope[0])
        DamperSpec(self.rebound_ratio[1], self.knee_mps[1], self.blowoff_slope[1])
        SensorSpec(
            noise_mps2=self.noise_mps2[1],
            drift_mps2=self.drift_mps2[1],
            lsb_mps2=self.lsb_mps2,
            full_scale_mps2=self.full_scale_mps2,
        )
        unknown = [c for c in self.classes if c not in VEHICLE_CLASSES]
        if unknown or not self.classes:
            raise ParameterError(
                f"classes must be among {', '.join(VEHICLE_CLASSES)}, got {self.classes}"
            )
        bad = [c for c in self.road_classes if str(c).upper() not in ISO8608_GD_N0_M3]
        if bad or not self.road_classes:
            raise ParameterError(f"road_classes must be ISO 8608 classes A-H, got {bad}")
        for name in ("speed_kmh", "payload_kg", "deflation_pct", "noise"):
            lo, hi = getattr(self, name)
            if not 0 <= lo <= hi:
                raise ParameterError(f"{name} must satisfy 0 <= low <= high, got {(lo, hi)}")
        shares = np.asarray(self.low_count_shares, dtype=float)
        if shares.shape != (5,) or (shares < 0).any() or not np.isclose(shares.sum(), 1.0):
            raise ParameterError(
                "low_count_shares must be 5 probabilities summing to 1, got "
                f"{self.low_count_shares}"
            )
        if not (self.speed_kmh[0] > 0 and self.deflation_pct[1] < 90):
            raise ParameterError("speed_kmh must be positive and deflation_pct below 90 %")


REALISTIC_EFFECTS: dict[str, dict[str, Any]] = {
    "dampers": {"rebound_ratio": (1.0, 2.0), "knee_mps": (0.1, 0.3), "blowoff_slope": (0.3, 0.6)},
    "noise floor": {"noise_mps2": (0.005, 0.03)},
    "1/f drift": {"drift_mps2": (0.01, 0.05)},
    "12-bit ADC": {"lsb_mps2": 4 * 9.80665 / 4096, "full_scale_mps2": 2 * 9.80665},
    "sensor positions": {"sensor_forward_m": (-0.15, 0.15), "sensor_inboard_m": (0.1, 0.4)},
    "road coherence": {"coherence_models": ("exponential",)},
    "changing speed": {"speed_change_kmh": (-40.0, 40.0)},
    "wider road waviness": {"waviness": (1.5, 2.5)},
}
"""Plausible ranges of the realistic effects, by name, as :class:`FleetRanges` fields:
dampers with rebound ratio 1-2 and a blow-off knee at 0.1-0.3 m/s (slope 0.3-0.6
above it); a MEMS sensor's noise floor (50-300 ug/sqrt(Hz) over 100 Hz) and 1/f
drift; a 12-bit ADC over +-2 g; sensors 0.1-0.4 m inboard of the wheels and up to
0.15 m before or behind them, the diagnosis not told; the exponential left/right
road coherence; the speed changing by up to 40 km/h within a drive; roads whose
waviness lies within +-0.5 of ISO 8608's 2 (the default fleet's: +-0.3)."""


def realistic_fleet(**changes: Any) -> FleetRanges:
    """:class:`FleetRanges` with every one of :data:`REALISTIC_EFFECTS` on, and ``changes``."""
    effects = {k: v for effect in REALISTIC_EFFECTS.values() for k, v in effect.items()}
    return FleetRanges(**{**effects, **changes})


@dataclass(frozen=True)
class CalibratedConfig:
    """Everything that defines a calibrated dataset's contents.

    Parameters
    ----------
    episodes : int
        Test drives (rows); ``ceil(episodes / tests_per_car)`` cars.
    seed : int
        Master seed.
    reference_drives : int
        Healthy reference drives per car (K).
    tests_per_car : int
        Test drives per car (the last car may have fewer).
    duration_s, fs_hz : float
        Window of every drive (s) and sample rate (Hz).
    ranges : FleetRanges
        The fleet's randomisation.
    """

    episodes: int
    seed: int
    reference_drives: int = 3
    tests_per_car: int = 4
    duration_s: float = 60.0
    fs_hz: float = 200.0
    ranges: FleetRanges = field(default_factory=FleetRanges)

    def __post_init__(self) -> None:
        for name in ("episodes", "reference_drives", "tests_per_car"):
            if getattr(self, name) < 1:
                raise ParameterError(f"{name} must be at least 1, got {getattr(self, name)}")
        check_feature_window(self.duration_s, self.fs_hz)
        SensorSpec(fs_hz=self.fs_hz, highpass_hz=self.ranges.sensor_highpass_hz)

    @property
    def cars(self) -> int:
        """Number of cars (-)."""
        return -(-self.episodes // self.tests_per_car)

    def to_dict(self) -> dict[str, Any]:
        """JSON view."""
        return {**dataclasses.asdict(self), "calibrated": True}


@dataclass(frozen=True)
class Drive:
    """What one drive of a car varies: its tyres, load, road and sensor noise."""

    tyre_deflation_pct: tuple[float, ...]
    """Loss of each tyre against placard pressure (%)."""
    payload_kg: float
    speed_kmh: float
    road_class: str
    noise: float
    noise_mps2: float = 0.0
    drift_mps2: float = 0.0
    coherence_model: str = "ammon"
    speed_change_kmh: float = 0.0
    waviness: float = 2.0


def _uniform(rng: np.random.Generator, lo_hi: tuple[float, float]) -> float:
    """A uniform draw from ``lo_hi``; a degenerate range takes its value without a draw."""
    lo, hi = lo_hi
    return float(lo) if lo == hi else float(rng.uniform(lo, hi))


def _drive(rng: np.random.Generator, r: FleetRanges, tyres: tuple[float, ...]) -> Drive:
    return Drive(
        tyre_deflation_pct=tyres,
        payload_kg=float(rng.uniform(*r.payload_kg)),
        speed_kmh=float(rng.uniform(*r.speed_kmh)),
        road_class=str(r.road_classes[int(rng.integers(len(r.road_classes)))]).upper(),
        noise=float(rng.uniform(*r.noise)),
        noise_mps2=_uniform(rng, r.noise_mps2),
        drift_mps2=_uniform(rng, r.drift_mps2),
        coherence_model=_choice(rng, r.coherence_models),
        speed_change_kmh=_uniform(rng, r.speed_change_kmh),
        waviness=_uniform(rng, r.waviness),
    )


def _choice(rng: np.random.Generator, options: tuple[str, ...]) -> str:
    """One of ``options``, drawn only when there is a choice."""
    return options[0] if len(options) == 1 else str(options[int(rng.integers(len(options)))])


def draw_test_losses(rng: np.random.Generator, r: FleetRanges) -> np.ndarray:
    """Each tyre's loss against the reset in one test drive (%, shape (4,)).

    0-4 tyres leak (``r.low_count_shares``); on top of every tyre's loss lie a
    common temperature shift and its own scatter.
    """
    count = int(rng.choice(5, p=np.asarray(r.low_count_shares) / sum(r.low_count_shares)))
    leak = np.zeros(4)
    if count == 4:
        leak[:] = rng.uniform(*r.deflation_pct) + rng.uniform(-2.0, 2.0, 4)
    elif count:
        leak[rng.choice(4, size=count, replace=False)] = rng.uniform(*r.deflation_pct, count)
    return with_drift(leak, *draw_drift(rng, r))


def draw_drift(rng: np.random.Generator, r: FleetRanges) -> tuple[float, np.ndarray]:
    """What moves healthy tyres between reset and test: a common temperature shift
    (%) and each tyre's own scatter (%, shape (4,))."""
    common = float(rng.uniform(-r.temperature_pct, r.temperature_pct))
    return common, rng.uniform(-r.tyre_scatter_pct, r.tyre_scatter_pct, 4)


def with_drift(leak_pct: np.ndarray, common_pct: float, own_pct: np.ndarray) -> np.ndarray:
    """Each tyre's loss against the reset (%): its leak, then the drift on top."""
    kept = (1 - np.asarray(leak_pct) / 100) * (1 - common_pct / 100) * (1 - own_pct / 100)
    return 100 * (1 - kept)


@dataclass(frozen=True)
class CalibratedCar:
    """One car of the fleet at its reset: what stays the same from drive to drive.

    Attributes
    ----------
    vehicle_class : str
    params : VehicleParams
        The car, its tolerances included, tyres at placard pressure.
    gain : 4-tuple of float
        Its sensors' gains (-).
    reset_pct : ndarray, shape (4,)
        Each tyre's loss against placard at the reset (%).
    dampers : DamperSpec
        Its dampers' characteristic (linear by default).
    sensor_offsets_m : (4-tuple, 4-tuple)
        Where its sensors sit, forward of and inboard of each wheel centre (m).
    """

    vehicle_class: str
    params: VehicleParams
    gain: tuple[float, ...]
    reset_pct: np.ndarray
    dampers: DamperSpec = field(default_factory=DamperSpec)
    sensor_offsets_m: tuple[tuple[float, ...], tuple[float, ...]] = ((0.0,) * 4, (0.0,) * 4)

    @classmethod
    def draw(cls, rng: np.random.Generator, r: FleetRanges) -> CalibratedCar:
        """A car of a class drawn from ``r.classes``, its sensors and its reset."""
        vehicle_class = str(r.classes[int(rng.integers(len(r.classes)))])
        params = draw_car(rng, vehicle_class, r.tolerance_pct)
        spread = r.gain_error_pct / 100
        gain = tuple(float(g) for g in rng.uniform(1 - spread, 1 + spread, 4))
        reset = rng.uniform(-r.reset_scatter_pct, r.reset_scatter_pct, 4)
        dampers = DamperSpec(
            rebound_ratio=_uniform(rng, r.rebound_ratio),
            knee_mps=_uniform(rng, r.knee_mps),
            blowoff_slope=_uniform(rng, r.blowoff_slope),
        )
        offsets = tuple(
            tuple(_uniform(rng, span) for _ in range(4))
            for span in (r.sensor_forward_m, r.sensor_inboard_m)
        )
        return cls(vehicle_class, params, gain, reset, dampers, offsets)

    def acc(self, drive: Drive, config: CalibratedConfig, rng: np.random.Generator) -> np.ndarray:
        """Body accelerations of one drive (float32, m/s^2, as the environments give them)."""
        params = with_payload(
            self.params.replace(deflation_pct=drive.tyre_deflation_pct), drive.payload_kg
        )
        r = config.ranges
        sensors = SensorSpec(
            fs_hz=config.fs_hz,
            noise=drive.noise,
            gain=self.gain,
            highpass_hz=r.sensor_highpass_hz,
            noise_mps2=drive.noise_mps2,
            drift_mps2=drive.drift_mps2,
            lsb_mps2=r.lsb_mps2,
            full_scale_mps2=r.full_scale_mps2,
            dx_m=self.sensor_offsets_m[0],
            dy_m=self.sensor_offsets_m[1],
        )
        profile = ()
        if drive.speed_change_kmh:
            profile = (drive.speed_kmh, max(drive.speed_kmh + drive.speed_change_kmh, 5.0))
        road = RoadSpec(
            road_class=drive.road_class,
            speed_kmh=drive.speed_kmh,
            coherence_model=drive.coherence_model,
            speed_profile_kmh=profile,
            waviness=drive.waviness,
        )
        dampers = None
        if r.time_domain_dampers:
            dampers = self.dampers
        else:  # the damper rates' RMS needs no finer frequency grid than a 10 s drive's
            params = equivalent_linear(params, self.dampers, road, config.fs_hz, duration_s=10.0)
        acc = simulate_drives(
            params,
            1,
            road=road,
            sensors=sensors,
            dampers=dampers,
            duration_s=config.duration_s,
            seed=rng,
        )[0].acc
        return np.clip(acc, -ACC_BOUND, ACC_BOUND).astype(np.float32)

    def features(
        self, drive: Drive, config: CalibratedConfig, rng: np.random.Generator
    ) -> np.ndarray:
        """The SSI feature vector of one drive (of its float32 record, as datasets store it)."""
        return extract_features(self.acc(drive, config, rng).astype(np.float64), config.fs_hz)

    def references(self, config: CalibratedConfig, rng: np.random.Generator) -> np.ndarray:
        """Feature vectors of ``config.reference_drives`` healthy drives at the reset (K, F)."""
        return np.array(
            [
                self.features(_drive(rng, config.ranges, tuple(self.reset_pct)), config, rng)
                for _ in range(config.reference_drives)
            ]
        )

    def test_drive(self, loss_pct: np.ndarray, rng: np.random.Generator, r: FleetRanges) -> Drive:
        """A drive with each tyre ``loss_pct`` below its reset pressure (%)."""
        return _drive(rng, r, self.tyres(loss_pct))

    def tyres(self, loss_pct: np.ndarray) -> tuple[float, ...]:
        """Each tyre's loss against placard (%) when ``loss_pct`` below its reset (%)."""
        kept = (1 - self.reset_pct / 100) * (1 - np.asarray(loss_pct) / 100)
        return tuple(float(v) for v in 100 * (1 - kept))


def run_cars(config: CalibratedConfig, start: int, stop: int) -> dict[str, np.ndarray]:
    """Simulate and analyse cars ``start .. stop - 1``: their test rows, keyed as in the file."""
    r = config.ranges
    names = ("features", "ref_features", "tyre_loss_pct", "car_index", "vehicle_class")
    rows: dict[str, list[Any]] = {k: [] for k in (*names, "speed_kmh", "payload_kg", "road_class")}
    for car_index in range(start, stop):
        rng = np.random.default_rng(np.random.SeedSequence(config.seed, spawn_key=(car_index,)))
        car = CalibratedCar.draw(rng, r)
        refs = car.references(config, rng)
        tests = min(config.tests_per_car, config.episodes - car_index * config.tests_per_car)
        for _ in range(tests):
            loss = draw_test_losses(rng, r)
            drive = car.test_drive(loss, rng, r)
            rows["features"].append(car.features(drive, config, rng))
            rows["ref_features"].append(refs)
            rows["tyre_loss_pct"].append(loss)
            rows["car_index"].append(car_index)
            rows["vehicle_class"].append(car.vehicle_class)
            rows["speed_kmh"].append(drive.speed_kmh)
            rows["payload_kg"].append(drive.payload_kg)
            rows["road_class"].append(drive.road_class)
    out = {k: np.asarray(v) for k, v in rows.items()}
    out["car_index"] = out["car_index"].astype(np.int64)
    return out


def labels(tyre_loss_pct: np.ndarray) -> dict[str, np.ndarray]:
    """``low``, ``label``, ``wheel`` and ``deflation_pct`` of tyre losses (N, 4) (%)."""
    loss = np.asarray(tyre_loss_pct, dtype=np.float64)
    low = loss >= LOW_PCT
    worst = np.argmax(np.where(low, loss, -np.inf), axis=1)
    any_low = low.any(axis=1)
    label = np.where(any_low, worst + 1, 0).astype(np.int64)
    return {
        "low": low.astype(np.int64),
        "label": label,
        "wheel": np.array([FAULT_CLASSES[k] for k in label]),
        "deflation_pct": np.where(any_low, loss[np.arange(len(loss)), worst], 0.0),
    }


def generate_calibrated(
    config: CalibratedConfig,
    workers: int = 1,
    progress: Callable[[int], None] | None = None,
) -> dict[str, np.ndarray]:
    """Make a calibrated dataset's arrays (module docstring), cars in index order.

    ``progress`` is called with the number of test drives of each finished shard.
    """
    if workers < 1:
        raise ParameterError(f"workers must be at least 1, got {workers}")
    shards = [
        (a, min(a + CARS_PER_SHARD, config.cars)) for a in range(0, config.cars, CARS_PER_SHARD)
    ]
    parts: dict[int, dict[str, np.ndarray]] = {}

    def done(a: int, arrays: dict[str, np.ndarray]) -> None:
        parts[a] = arrays
        if progress:
            progress(len(arrays["car_index"]))

    if workers == 1:
        from threadpoolctl import threadpool_limits

        with threadpool_limits(1, user_api="blas"):
            for a, b in shards:
                done(a, run_cars(config, a, b))
    else:
        with ProcessPoolExecutor(max_workers=workers, initializer=prepare_worker) as pool:
            futures = {pool.submit(run_cars, config, a, b): a for a, b in shards}
            for future in as_completed(futures):
                done(futures[future], future.result())
    arrays = concatenate_shards(parts)
    arrays.update(labels(arrays["tyre_loss_pct"]))
    meta = {**dataset_meta(config), "corners": list(CORNERS)}
    arrays["meta"] = np.array(json.dumps(meta, sort_keys=True))
    return arrays


def cached_calibrated(
    config: CalibratedConfig, cache_dir: str | os.PathLike[str], name: str, workers: int = 1
) -> Dataset:
    """Load the calibrated dataset of ``config`` from ``cache_dir``, or make and cache it."""
    text = json.dumps(
        {"config": config.to_dict(), "code": code_fingerprint(), "schema": SCHEMA.version},
        sort_keys=True,
    )
    key = hashlib.sha256(text.encode()).hexdigest()[:10]
    path = Path(cache_dir) / f"{name}-seed{config.seed}-n{config.episodes}-cal-{key}.npz"
    if not path.is_file():
        from tqdm import tqdm

        with tqdm(total=config.episodes, desc=f"{name} drives", unit="test drive") as bar:
            save(generate_calibrated(config, workers=workers, progress=bar.update), path)
    return load(path)
