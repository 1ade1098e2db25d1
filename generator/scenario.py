"""Drive scenarios: what a fleet varies from one drive to the next (domain randomisation)."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from generator.params import CORNERS, ParameterError, VehicleParams
from generator.road import ISO8608_GD_N0_M3, RoadSpec
from generator.simulate import SensorSpec

FAULT_CLASSES: tuple[str, ...] = ("none", *CORNERS)
"""Diagnosis classes, in the order of the environments' actions and the models' outputs."""

# Payload sits on the seats: radii of gyration of its mass about the body's pitch and
# roll axes (m), an estimate for a passenger car's seating layout.
_PAYLOAD_PITCH_RADIUS_M = 0.6
_PAYLOAD_ROLL_RADIUS_M = 0.4


@dataclass(frozen=True)
class ScenarioRanges:
    """Ranges of the randomised quantities (uniform unless stated).

    Parameters
    ----------
    healthy_share : float
        Probability that no tyre is faulty (-).
    deflation_pct : (float, float)
        Pressure loss of the faulty tyre (% of nominal).
    healthy_scatter_pct : float
        Healthy tyres sit within +- this of nominal pressure (%).
    speed_kmh : (float, float)
        Vehicle speed (km/h).
    road_classes : tuple of str
        ISO 8608 classes, drawn with equal probability.
    payload_kg : (float, float)
        Added mass on the seats (kg): raises the sprung mass and its inertias.
    tolerance_pct : float
        Manufacturing tolerance of springs, dampers and unsprung masses, per
        corner, +- this (%).
    noise : (float, float)
        Sensor noise, standard deviation / channel RMS (-).
    gain_error_pct : float
        Per-channel sensor gain error, +- this (%).
    car_ids : (int, int) or None
        Draw the car of each drive from the pool of car ids ``lo .. hi - 1`` (see
        :func:`car_factors`); None drives the base car only. Disjoint id ranges
        give disjoint fleets (the "unseen cars" test).
    car_spread_pct : float
        How much the cars of a pool differ from the base car: masses, inertias,
        springs, dampers and tyre stiffness each scaled by a factor within +- this
        (%), fixed per car id.
    sensor_highpass_hz : float
        Corner of the sensors' AC coupling in every drive (Hz; 0: flat to DC, see
        :class:`~generator.simulate.SensorSpec`). Not drawn (a fleet's sensors are
        one model), so it leaves every other draw as it was.
    """

    healthy_share: float = 0.2
    deflation_pct: tuple[float, float] = (10.0, 50.0)
    healthy_scatter_pct: float = 5.0
    speed_kmh: tuple[float, float] = (20.0, 120.0)
    road_classes: tuple[str, ...] = ("A", "B", "C", "D")
    payload_kg: tuple[float, float] = (0.0, 300.0)
    tolerance_pct: float = 3.0
    noise: tuple[float, float] = (0.005, 0.03)
    gain_error_pct: float = 3.0
    car_ids: tuple[int, int] | None = None
    car_spread_pct: float = 10.0
    sensor_highpass_hz: float = 0.0

    def __post_init__(self) -> None:
        if not 0.0 <= self.healthy_share <= 1.0:
            raise ParameterError(f"healthy_share must lie in [0, 1], got {self.healthy_share}")
        for name in ("deflation_pct", "speed_kmh", "payload_kg", "noise"):
            lo, hi = getattr(self, name)
            if not lo <= hi:
                raise ParameterError(f"{name} range must satisfy low <= high, got {(lo, hi)}")
        if not self.speed_kmh[0] > 0:
            raise ParameterError(f"speed_kmh must be positive, got {self.speed_kmh}")
        if not (self.deflation_pct[0] >= 0 and self.deflation_pct[1] < 100):
            raise ParameterError(f"deflation_pct must lie in [0, 100), got {self.deflation_pct}")
        if not self.noise[0] >= 0:
            raise ParameterError(f"noise must be >= 0, got {self.noise}")
        if not self.payload_kg[0] >= 0:
            raise ParameterError(f"payload_kg must be >= 0, got {self.payload_kg}")
        bad = [c for c in self.road_classes if str(c).upper() not in ISO8608_GD_N0_M3]
        if bad or not self.road_classes:
            raise ParameterError(
                f"road_classes must be ISO 8608 classes A-H, got {self.road_classes}"
            )
        if self.car_ids is not None and not 0 <= self.car_ids[0] < self.car_ids[1]:
            raise ParameterError(f"car_ids must be a range 0 <= lo < hi, got {self.car_ids}")
        for name in ("healthy_scatter_pct", "tolerance_pct", "gain_error_pct", "car_spread_pct"):
            if not 0 <= getattr(self, name) < 50:
                raise ParameterError(f"{name} must lie in [0, 50), got {getattr(self, name)}")
        if not (np.isfinite(self.sensor_highpass_hz) and self.sensor_highpass_hz >= 0):
            raise ParameterError(
                f"sensor_highpass_hz must be >= 0 (0: sensors flat to DC), got "
                f"{self.sensor_highpass_hz}"
            )


def ranges_from_dict(data: Mapping[str, object]) -> ScenarioRanges:
    """Inverse of ``dataclasses.asdict`` for :class:`ScenarioRanges` (lists back to tuples)."""
    fields = {f.name for f in dataclasses.fields(ScenarioRanges)}
    values = {k: tuple(v) if isinstance(v, list) else v for k, v in data.items() if k in fields}
    return ScenarioRanges(**values)  # type: ignore[arg-type]


@dataclass(frozen=True)
class Scenario:
    """One drive's ground truth and nuisance values.

    Attributes
    ----------
    wheel : str
        Faulty tyre (``fl``, ``fr``, ``rl``, ``rr``) or ``none``.
    deflation_pct : float
        Its pressure loss (% of nominal), 0 when healthy.
    tyre_deflation_pct : 4-tuple of float
        Pressure loss of every tyre, healthy scatter included (%).
    speed_kmh : float
        Vehicle speed (km/h).
    road_class : str
        ISO 8608 class.
    payload_kg : float
        Added mass (kg).
    spring_factor, damper_factor, unsprung_factor : 4-tuple of float
        Per-corner multipliers of the base vehicle's values (-).
    noise : float
        Sensor noise / RMS (-).
    gain : 4-tuple of float
        Sensor gains (-).
    car_id : int
        Car of the pool (-1: the base car itself).
    car_spread_pct : float
        Spread of the pool the car comes from (%).
    sensor_highpass_hz : float
        Corner of the sensors' AC coupling (Hz; 0: flat to DC).
    """

    wheel: str
    deflation_pct: float
    tyre_deflation_pct: tuple[float, float, float, float]
    speed_kmh: float
    road_class: str
    payload_kg: float
    spring_factor: tuple[float, float, float, float]
    damper_factor: tuple[float, float, float, float]
    unsprung_factor: tuple[float, float, float, float]
    noise: float
    gain: tuple[float, float, float, float]
    car_id: int = -1
    car_spread_pct: float = 0.0
    sensor_highpass_hz: float = 0.0

    @property
    def label(self) -> int:
        """Index of :attr:`wheel` in :data:`FAULT_CLASSES`."""
        return FAULT_CLASSES.index(self.wheel)

    def vehicle(self, base: VehicleParams) -> VehicleParams:
        """This scenario's car: pool car ``car_id`` of ``base``, toleranced, loaded, inflated."""

        def scaled(values: tuple[float, ...], factors: tuple[float, ...]) -> tuple[float, ...]:
            return tuple(v * f for v, f in zip(values, factors, strict=True))

        base = with_payload(car_variant(base, self.car_id, self.car_spread_pct), self.payload_kg)
        return base.replace(
            spring_n_per_m=scaled(base.spring_n_per_m, self.spring_factor),
            damper_ns_per_m=scaled(base.damper_ns_per_m, self.damper_factor),
            unsprung_mass_kg=scaled(base.unsprung_mass_kg, self.unsprung_factor),
            deflation_pct=self.tyre_deflation_pct,
        )

    def road(self) -> RoadSpec:
        """Road class and speed."""
        return RoadSpec(road_class=self.road_class, speed_kmh=self.speed_kmh)

    def sensors(self, fs_hz: float) -> SensorSpec:
        """Sensor model at ``fs_hz``."""
        return SensorSpec(
            fs_hz=fs_hz, noise=self.noise, gain=self.gain, highpass_hz=self.sensor_highpass_hz
        )

    def pressures_bar(self, base: VehicleParams) -> tuple[float, ...]:
        """Inflation pressure of each tyre (bar)."""
        return tuple(base.nominal_pressure_bar * (1 - d / 100) for d in self.tyre_deflation_pct)

    def to_info(self) -> dict[str, object]:
        """Plain values for ``info`` dictionaries and dataset columns."""
        return dataclasses.asdict(self)


def with_payload(params: VehicleParams, payload_kg: float) -> VehicleParams:
    """``params`` carrying ``payload_kg`` on the seats: a heavier body with larger inertias."""
    return params.replace(
        sprung_mass_kg=params.sprung_mass_kg + payload_kg,
        pitch_inertia_kgm2=params.pitch_inertia_kgm2 + payload_kg * _PAYLOAD_PITCH_RADIUS_M**2,
        roll_inertia_kgm2=params.roll_inertia_kgm2 + payload_kg * _PAYLOAD_ROLL_RADIUS_M**2,
    )


_CAR_GROUPS = (
    "sprung_mass_kg",
    "pitch_inertia_kgm2",
    "roll_inertia_kgm2",
    "unsprung_mass_kg",
    "spring_n_per_m",
    "damper_ns_per_m",
    "tyre_stiffness_n_per_m",
)


def car_factors(car_id: int, spread_pct: float) -> dict[str, float]:
    """Per-parameter-group factors of car ``car_id``: uniform within +- ``spread_pct`` %.

    A car is a function of its id alone (its own ``SeedSequence``), so a pool is
    the same in every dataset and process. Front and rear axles of a group get the
    same factor: a car differs from another, not its left from its right.
    """
    rng = np.random.default_rng(np.random.SeedSequence([car_id, 8608]))
    factors = rng.uniform(1 - spread_pct / 100, 1 + spread_pct / 100, len(_CAR_GROUPS))
    return dict(zip(_CAR_GROUPS, (float(f) for f in factors), strict=True))


def car_variant(base: VehicleParams, car_id: int, spread_pct: float) -> VehicleParams:
    """Car ``car_id`` of a pool around ``base`` (``base`` itself for ``car_id < 0``)."""
    if car_id < 0 or spread_pct == 0:
        return base
    changes: dict[str, object] = {}
    for name, factor in car_factors(car_id, spread_pct).items():
        value = getattr(base, name)
        changes[name] = (
            tuple(v * factor for v in value) if isinstance(value, tuple) else value * factor
        )
    return base.replace(**changes)


PINNABLE = tuple(f.name for f in dataclasses.fields(Scenario))


def draw_scenario(
    rng: np.random.Generator, ranges: ScenarioRanges, pinned: Mapping[str, object] | None = None
) -> Scenario:
    """Draw a scenario; ``pinned`` fixes any of its fields (e.g. ``{"wheel": "fl"}``).

    Every draw is made whether pinned or not, so pinning one value leaves all the
    others as they would have been for the same generator state. The fault labels
    (``wheel``, ``deflation_pct``) always agree with the tyres simulated: see
    :func:`_fault_labels` for how pinned values decide them.

    Raises
    ------
    ParameterError
        For an unknown field, an unknown wheel, or pinned values that contradict
        each other (a healthy car with a deflation, tyre deflations that name
        another wheel or deflation than the pinned ones).
    """
    pinned = dict(pinned or {})
    unknown = sorted(set(pinned) - set(PINNABLE))
    if unknown:
        raise ParameterError(f"cannot pin {unknown}: pinnable fields are {', '.join(PINNABLE)}")
    r = ranges
    tol = r.tolerance_pct / 100

    def quad(lo: float, hi: float) -> tuple[float, ...]:
        return tuple(float(v) for v in rng.uniform(lo, hi, 4))

    healthy = rng.random() < r.healthy_share
    faulty_wheel = CORNERS[int(rng.integers(4))]
    deflation = float(rng.uniform(*r.deflation_pct))
    draws: dict[str, object] = {
        "wheel": "none" if healthy else faulty_wheel,
        "deflation_pct": deflation,
        "tyre_deflation_pct": quad(-r.healthy_scatter_pct, r.healthy_scatter_pct),
        "speed_kmh": float(rng.uniform(*r.speed_kmh)),
        "road_class": str(r.road_classes[int(rng.integers(len(r.road_classes)))]).upper(),
        "payload_kg": float(rng.uniform(*r.payload_kg)),
        "spring_factor": quad(1 - tol, 1 + tol),
        "damper_factor": quad(1 - tol, 1 + tol),
        "unsprung_factor": quad(1 - tol, 1 + tol),
        "noise": float(rng.uniform(*r.noise)),
        "gain": quad(1 - r.gain_error_pct / 100, 1 + r.gain_error_pct / 100),
        "car_id": -1 if r.car_ids is None else int(rng.integers(*r.car_ids)),
        "sensor_highpass_hz": r.sensor_highpass_hz,
    }
    draws.update(pinned)
    if "car_spread_pct" not in pinned:
        # A pinned pool car is a pool car, whether or not the ranges draw from a pool.
        pool_car = int(draws["car_id"]) >= 0  # type: ignore[call-overload]
        draws["car_spread_pct"] = r.car_spread_pct if pool_car else 0.0
    wheel = str(draws["wheel"]).lower()
    if wheel not in FAULT_CLASSES:
        raise ParameterError(f"wheel must be one of {', '.join(FAULT_CLASSES)}, got {wheel!r}")
    draws["wheel"], draws["deflation_pct"] = _fault_labels(
        wheel, faulty_wheel, draws["deflation_pct"], pinned, r.healthy_scatter_pct
    )
    if "tyre_deflation_pct" not in pinned and draws["wheel"] != "none":
        tyres = list(draws["tyre_deflation_pct"])  # type: ignore[arg-type]
        tyres[CORNERS.index(str(draws["wheel"]))] = float(draws["deflation_pct"])  # type: ignore[arg-type]
        draws["tyre_deflation_pct"] = tuple(tyres)
    for name in (
        "speed_kmh",
        "payload_kg",
        "noise",
        "deflation_pct",
        "car_spread_pct",
        "sensor_highpass_hz",
    ):
        draws[name] = float(draws[name])  # type: ignore[arg-type]
    draws["car_id"] = int(draws["car_id"])  # type: ignore[arg-type]
    draws["road_class"] = str(draws["road_class"]).upper()
    return Scenario(**draws)  # type: ignore[arg-type]


def _fault_labels(
    wheel: str,
    drawn_faulty_wheel: str,
    deflation: object,
    pinned: Mapping[str, object],
    healthy_scatter_pct: float,
) -> tuple[str, float]:
    """The labels ``(wheel, deflation_pct)`` that agree with what ``pinned`` asks for.

    A pinned ``deflation_pct`` above 0 makes the car faulty (at the drawn wheel,
    unless ``wheel`` is pinned too), and one of 0 or below healthy; a pinned wheel
    must agree with it. Pinned ``tyre_deflation_pct`` decide the
    labels: the most deflated tyre is the faulty one if it has lost more than the
    healthy scatter, and the car is healthy otherwise; a pinned ``wheel`` or
    ``deflation_pct`` that contradicts them is refused.
    """
    if "tyre_deflation_pct" in pinned:
        tyres = tuple(float(d) for d in pinned["tyre_deflation_pct"])  # type: ignore[attr-defined]
        if len(tyres) != 4:
            raise ParameterError(f"tyre_deflation_pct needs 4 values, got {len(tyres)}")
        worst = int(np.argmax(tyres))
        faulty = tyres[worst] > healthy_scatter_pct
        implied = (CORNERS[worst], tyres[worst]) if faulty else ("none", 0.0)
        if ("wheel" in pinned and wheel != implied[0]) or (
            "deflation_pct" in pinned and float(deflation) != implied[1]  # type: ignore[arg-type]
        ):
            raise ParameterError(
                f"tyre_deflation_pct {tyres} make the labels wheel={implied[0]!r}, "
                f"deflation_pct={implied[1]:g} (a tyre is faulty beyond the "
                f"{healthy_scatter_pct:g} % healthy scatter); pin those or nothing"
            )
        return implied
    if "deflation_pct" in pinned:
        pinned_deflation = float(deflation)  # type: ignore[arg-type]
        if "wheel" not in pinned:
            wheel = drawn_faulty_wheel if pinned_deflation > 0 else "none"
        elif (wheel == "none") != (pinned_deflation <= 0):
            raise ParameterError(
                f"wheel {wheel!r} with deflation_pct={pinned_deflation:g}: a faulty tyre has "
                "lost pressure and a healthy car has none (or pin tyre_deflation_pct)"
            )
    return wheel, 0.0 if wheel == "none" else float(deflation)  # type: ignore[arg-type]
