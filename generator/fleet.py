"""A fleet as wide as real passenger cars: vehicle classes and cars drawn from them.

Each class gives ranges for what a car designer fixes (mass, wheelbase, track,
front axle load share, radii of gyration, ride and wheel-hop design, damping
ratios, tyres); :func:`draw_car` draws one car and derives its springs, dampers
and tyre stiffness from those design targets, so that every car's modes lie where
passenger cars' do (body bounce 1.0-1.5 Hz, wheel hop 10-15 Hz, body damping
ratios 0.2-0.4; ``shared/reference/facts.md``, "Passenger-car parameter ranges").
Production tolerances of springs and dampers (+- ``tolerance_pct`` per corner)
and of the unsprung masses (half of it) are part of the car: a car keeps them
from its reset drive to its test drive.

Examples
--------
>>> import numpy as np
>>> car = draw_car(np.random.default_rng(0), "suv")
>>> 1700 <= car.sprung_mass_kg <= 2300, 2.7 <= car.wheelbase_m <= 3.0
(True, True)
>>> sorted(VEHICLE_CLASSES)
['compact', 'midsize', 'small', 'suv', 'van']
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from generator.params import MagicFormulaPressureLaw, ParameterError, VehicleParams

Range = tuple[float, float]


@dataclass(frozen=True)
class VehicleClass:
    """Design ranges of one class of passenger car (uniform draws).

    Parameters
    ----------
    sprung_mass_kg : (float, float)
        Body mass, unladen (kg).
    wheelbase_m, track_m : (float, float)
        Axle distance and track width (m); both axles get the same track.
    front_load_share : (float, float)
        Share of the body weight on the front axle (-).
    pitch_gyration, roll_gyration : (float, float)
        Radius of gyration about the pitch axis as a fraction of the wheelbase, about
        the roll axis as a fraction of the track (-).
    ride_hz : (float, float)
        Undamped ride frequency of each axle's sprung mass on its springs and tyres
        in series (Hz); the rear is drawn up to 15 % above the front (flat ride).
    damping_ratio : (float, float)
        Body damping ratio of each corner, ``c / (2 sqrt(k m))`` (-).
    unsprung_mass_kg : (float, float)
        Front unsprung mass per corner (kg); the rear is 80-100 % of it.
    tyre_stiffness_n_per_m : (float, float)
        Tyre vertical stiffness at placard pressure (N/m).
    nominal_pressure_bar : (float, float)
        Placard pressure (bar).
    pfz1 : (float, float)
        Magic Formula pressure coefficient of the vertical stiffness (-).
    """

    sprung_mass_kg: Range
    wheelbase_m: Range
    track_m: Range
    front_load_share: Range
    pitch_gyration: Range
    roll_gyration: Range
    ride_hz: Range
    damping_ratio: Range
    unsprung_mass_kg: Range
    tyre_stiffness_n_per_m: Range
    nominal_pressure_bar: Range
    pfz1: Range = (0.5, 0.9)


VEHICLE_CLASSES: dict[str, VehicleClass] = {
    "small": VehicleClass(
        sprung_mass_kg=(950.0, 1200.0),
        wheelbase_m=(2.3, 2.5),
        track_m=(1.40, 1.48),
        front_load_share=(0.58, 0.65),
        pitch_gyration=(0.38, 0.45),
        roll_gyration=(0.30, 0.38),
        ride_hz=(1.2, 1.5),
        damping_ratio=(0.26, 0.42),
        unsprung_mass_kg=(30.0, 38.0),
        tyre_stiffness_n_per_m=(150e3, 190e3),
        nominal_pressure_bar=(2.1, 2.4),
    ),
    "compact": VehicleClass(
        sprung_mass_kg=(1150.0, 1450.0),
        wheelbase_m=(2.55, 2.7),
        track_m=(1.48, 1.56),
        front_load_share=(0.56, 0.63),
        pitch_gyration=(0.38, 0.45),
        roll_gyration=(0.30, 0.38),
        ride_hz=(1.1, 1.4),
        damping_ratio=(0.26, 0.42),
        unsprung_mass_kg=(34.0, 44.0),
        tyre_stiffness_n_per_m=(170e3, 220e3),
        nominal_pressure_bar=(2.2, 2.5),
    ),
    "midsize": VehicleClass(
        sprung_mass_kg=(1400.0, 1700.0),
        wheelbase_m=(2.7, 2.9),
        track_m=(1.40, 1.62),
        front_load_share=(0.50, 0.58),
        pitch_gyration=(0.38, 0.45),
        roll_gyration=(0.30, 0.38),
        ride_hz=(1.0, 1.3),
        damping_ratio=(0.26, 0.42),
        unsprung_mass_kg=(38.0, 50.0),
        tyre_stiffness_n_per_m=(180e3, 240e3),
        nominal_pressure_bar=(2.2, 2.6),
    ),
    "suv": VehicleClass(
        sprung_mass_kg=(1700.0, 2300.0),
        wheelbase_m=(2.7, 3.0),
        track_m=(1.58, 1.68),
        front_load_share=(0.50, 0.57),
        pitch_gyration=(0.38, 0.45),
        roll_gyration=(0.30, 0.38),
        ride_hz=(1.0, 1.3),
        damping_ratio=(0.27, 0.45),
        unsprung_mass_kg=(45.0, 60.0),
        tyre_stiffness_n_per_m=(220e3, 300e3),
        nominal_pressure_bar=(2.3, 2.8),
    ),
    "van": VehicleClass(
        sprung_mass_kg=(1900.0, 2600.0),
        wheelbase_m=(2.9, 3.1),
        track_m=(1.62, 1.70),
        front_load_share=(0.48, 0.55),
        pitch_gyration=(0.38, 0.45),
        roll_gyration=(0.30, 0.38),
        ride_hz=(1.1, 1.4),
        damping_ratio=(0.27, 0.45),
        unsprung_mass_kg=(48.0, 62.0),
        tyre_stiffness_n_per_m=(240e3, 300e3),
        nominal_pressure_bar=(2.5, 2.8),
    ),
}
"""The fleet's classes, from small cars to vans (sprung mass 950-2,600 kg,
wheelbase 2.3-3.1 m, track 1.4-1.7 m)."""


def draw_car(
    rng: np.random.Generator, vehicle_class: str, tolerance_pct: float = 10.0
) -> VehicleParams:
    """One car of ``vehicle_class``, its production tolerances included.

    The springs follow from each axle's ride frequency (the sprung mass on spring
    and tyre in series), the dampers from the corner damping ratio; then every
    corner's spring and damper is scaled within +- ``tolerance_pct`` % and its
    unsprung mass within +- half of it.

    Raises
    ------
    ParameterError
        For an unknown class or a tolerance outside [0, 50) %.
    """
    if vehicle_class not in VEHICLE_CLASSES:
        raise ParameterError(
            f"unknown vehicle class {vehicle_class!r}: expected one of {', '.join(VEHICLE_CLASSES)}"
        )
    if not 0 <= tolerance_pct < 50:
        raise ParameterError(f"tolerance_pct must lie in [0, 50), got {tolerance_pct}")
    c = VEHICLE_CLASSES[vehicle_class]

    def u(r: Range) -> float:
        return float(rng.uniform(*r))

    mass, wheelbase, track = u(c.sprung_mass_kg), u(c.wheelbase_m), u(c.track_m)
    front_share = u(c.front_load_share)
    ride_front = u(c.ride_hz)
    ride_rear = ride_front * float(rng.uniform(1.0, 1.15))
    zeta = u(c.damping_ratio)
    m_unsprung_front = u(c.unsprung_mass_kg)
    m_unsprung_rear = m_unsprung_front * float(rng.uniform(0.8, 1.0))
    k_tyre = u(c.tyre_stiffness_n_per_m)
    corner_mass = (mass * front_share / 2, mass * (1 - front_share) / 2)
    springs, dampers = [], []
    for m, f in zip(corner_mass, (ride_front, ride_rear), strict=True):
        k_ride = m * (2 * math.pi * f) ** 2
        k_spring = k_ride * k_tyre / (k_tyre - k_ride)  # spring and tyre in series
        springs.append(k_spring)
        dampers.append(2 * zeta * math.sqrt(k_spring * m))
    tol = tolerance_pct / 100

    def toleranced(front: float, rear: float, spread: float) -> tuple[float, ...]:
        factors = rng.uniform(1 - spread, 1 + spread, 4)
        return tuple(float(v * f) for v, f in zip((front, front, rear, rear), factors, strict=True))

    return VehicleParams(
        sprung_mass_kg=mass,
        pitch_inertia_kgm2=mass * (u(c.pitch_gyration) * wheelbase) ** 2,
        roll_inertia_kgm2=mass * (u(c.roll_gyration) * track) ** 2,
        unsprung_mass_kg=toleranced(m_unsprung_front, m_unsprung_rear, tol / 2),
        spring_n_per_m=toleranced(*springs, tol),
        damper_ns_per_m=toleranced(*dampers, tol),
        tyre_stiffness_n_per_m=(k_tyre,) * 4,
        tyre_damping_ns_per_m=(float(rng.uniform(50.0, 150.0)),) * 4,
        cg_to_front_m=wheelbase * (1 - front_share),
        cg_to_rear_m=wheelbase * front_share,
        half_track_front_m=track / 2,
        half_track_rear_m=track / 2,
        nominal_pressure_bar=u(c.nominal_pressure_bar),
        tyre_law=MagicFormulaPressureLaw(pfz1=u(c.pfz1)),
    )
