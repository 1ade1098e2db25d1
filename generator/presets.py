"""Named vehicle parameter sets.

``table1``
    The paper's Table 1 exactly as printed (m_s = 1480 kg, I_p = 360 kg m^2,
    I_r = 2200 kg m^2, 40.5 kg wheels, no tyre damping). It does not reproduce
    the paper's Table 2: the inertias are swapped and the masses differ.

``paper``
    A parameter set that reproduces Table 2 (see ``shared/reference/facts.md``):

    - sprung mass 1598 kg: the test car's 1448 kg curb weight plus the 150 kg test
      load of the paper's experiment, which sets the bounce mode (1.0793 Hz);
    - pitch inertia 2200 kg m^2 and roll inertia 360 kg m^2: Table 1's values
      swapped, which gives Table 2's pitch (1.294 Hz) and roll (1.595 Hz) modes with
      the half-track 0.7 m as the roll moment arm;
    - unsprung masses 45.9 kg front (front wheel hop 10.840 Hz) and 40.1 kg rear
      (rear wheel hop 11.532 Hz; 40.5 kg would leave it 0.5 % low);
    - springs, dampers, tyre stiffness and geometry as Table 1; tyre damping
      50 N s/m per tyre, the vertical damping of a 205/60R15 Magic Formula data
      set (the paper adds tyre damping but does not print its value).

    Residuals against Table 2 (undamped frequency, damping ratio), checked by
    ``tests/test_vehicle_equations.py``::

        mode      Table 2          paper preset      difference
        bounce    1.0793 / 0.212   1.0793 / 0.2135   -0.00 % / +0.7 %
        pitch     1.294  / 0.2474  1.2945 / 0.2506   +0.04 % / +1.3 %
        roll      1.595  / 0.3079  1.5958 / 0.3137   +0.05 % / +1.9 %
        wheel_fl  10.840 / 0.2314  10.834 / 0.2419   -0.06 % / +4.5 %
        wheel_fr  10.840 / 0.232   10.834 / 0.2405   -0.05 % / +3.7 %
        wheel_rl  11.532 / 0.2438  11.534 / 0.2538   +0.02 % / +4.1 %
        wheel_rr  11.532 / 0.2439  11.535 / 0.2572   +0.02 % / +5.5 %

    The wheel-hop damping ratios sit 3.7-5.5 % above Table 2 because of the tyre
    damping, which Table 2 evidently leaves out (without it every mode's damping
    ratio is 0.2-1.9 % above).
"""

from __future__ import annotations

from collections.abc import Callable

from generator.params import ParameterError, VehicleParams


def table1() -> VehicleParams:
    """The paper's Table 1 as printed."""
    return VehicleParams(
        sprung_mass_kg=1480.0,
        pitch_inertia_kgm2=360.0,
        roll_inertia_kgm2=2200.0,
        unsprung_mass_kg=(40.5, 40.5, 40.5, 40.5),
        spring_n_per_m=(21500.0, 21500.0, 19500.0, 19500.0),
        damper_ns_per_m=(1400.0, 1400.0, 1400.0, 1400.0),
        tyre_stiffness_n_per_m=(190900.0,) * 4,
        tyre_damping_ns_per_m=(0.0,) * 4,
        cg_to_front_m=1.4,
        cg_to_rear_m=1.4,
        half_track_front_m=0.7,
        half_track_rear_m=0.7,
    )


def paper() -> VehicleParams:
    """Parameters that reproduce the paper's Table 2 (derivation in the module docstring)."""
    return table1().replace(
        sprung_mass_kg=1598.0,
        pitch_inertia_kgm2=2200.0,
        roll_inertia_kgm2=360.0,
        unsprung_mass_kg=(45.9, 45.9, 40.1, 40.1),
        tyre_damping_ns_per_m=(50.0,) * 4,
    )


PAPER_TABLE2: dict[str, tuple[float, float]] = {
    "bounce": (1.0793, 0.212),
    "pitch": (1.294, 0.2474),
    "roll": (1.595, 0.3079),
    "wheel_fl": (10.840, 0.2314),
    "wheel_fr": (10.840, 0.232),
    "wheel_rl": (11.532, 0.2438),
    "wheel_rr": (11.532, 0.2439),
}
"""The paper's Table 2: undamped natural frequency (Hz) and damping ratio (-) per mode."""

PRESETS: dict[str, Callable[[], VehicleParams]] = {"paper": paper, "table1": table1}


def preset(name: str) -> VehicleParams:
    """The parameter set called ``name`` (one of :data:`PRESETS`)."""
    try:
        return PRESETS[name]()
    except KeyError:
        raise ParameterError(
            f"unknown preset {name!r}: expected one of {', '.join(PRESETS)}"
        ) from None
