"""Vehicle parameters, the tyre pressure law and the corner naming convention.

Corners are always ordered ``fl, fr, rl, rr`` (the paper's wheels 1-4). Every
per-corner quantity is a 4-tuple in that order.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field

from common.errors import ProjectError

CORNERS: tuple[str, ...] = ("fl", "fr", "rl", "rr")

Quad = tuple[float, float, float, float]


class ParameterError(ProjectError, ValueError):
    """A vehicle, tyre, road or sensor parameter is outside its physical range."""


def corner_index(name: str) -> int:
    """Index of a corner name (``fl``, ``fr``, ``rl``, ``rr``; case-insensitive)."""
    key = name.strip().lower()
    if key not in CORNERS:
        raise ParameterError(f"unknown wheel {name!r}: expected one of {', '.join(CORNERS)}")
    return CORNERS.index(key)


@dataclass(frozen=True)
class MagicFormulaPressureLaw:
    """Tyre vertical stiffness and damping as functions of inflation pressure.

    Stiffness follows the Magic Formula (MF-Tyre 6.x) pressure dependence of the
    vertical stiffness, ``C_z(p) = C_z0 (1 + PFZ1 (p - p_nom) / p_nom)``, as
    implemented for instance in Project Chrono's MF tyre (see
    ``shared/reference/facts.md``). With ``PFZ1 = 0.7098`` (a 205/60R15-class
    passenger tyre, MF 6.1 data set) about 71 % of the stiffness is carried by the
    air and 29 % by the carcass, so a 10 % pressure loss lowers it by 7.1 %. The
    MF data set is valid for 1.86-2.55 bar; deeper deflations extrapolate the
    linear law.

    No published law for tyre damping versus pressure was found; we hold the
    tyre's own damping ratio constant, i.e. ``c_t ∝ sqrt(k_t)``, a common
    modelling choice.

    Parameters
    ----------
    pfz1 : float
        Magic Formula pressure coefficient of vertical stiffness (-).
    """

    pfz1: float = 0.7098

    def __post_init__(self) -> None:
        if not 0.0 <= self.pfz1 < 1.0:
            raise ParameterError(f"pfz1 must lie in [0, 1), got {self.pfz1}")

    def stiffness_factor(self, deflation_pct: float) -> float:
        """Vertical stiffness relative to nominal at ``deflation_pct`` % pressure loss (-)."""
        return 1.0 - self.pfz1 * deflation_pct / 100.0

    def damping_factor(self, deflation_pct: float) -> float:
        """Vertical damping relative to nominal (constant damping ratio: sqrt of stiffness) (-)."""
        return math.sqrt(self.stiffness_factor(deflation_pct))


def _quad(value: float | Quad, name: str) -> Quad:
    values = (value,) * 4 if isinstance(value, int | float) else tuple(value)
    if len(values) != 4:
        raise ParameterError(f"{name} needs 4 values (fl, fr, rl, rr), got {len(values)}")
    return tuple(float(v) for v in values)  # type: ignore[return-value]


@dataclass(frozen=True)
class VehicleParams:
    """Parameters of the 7-DOF full-vehicle model (paper, equations 1-11).

    All values in SI units. Per-corner values are 4-tuples ordered ``fl, fr, rl,
    rr``; a scalar is accepted and broadcast. Tyre stiffness and damping are the
    values at nominal pressure; ``deflation_pct`` lowers them through ``tyre_law``.

    Parameters
    ----------
    sprung_mass_kg : float
        Body (sprung) mass m_s (kg).
    pitch_inertia_kgm2, roll_inertia_kgm2 : float
        Body moments of inertia about the lateral and longitudinal axes (kg m^2).
    unsprung_mass_kg : 4-tuple of float
        Wheel (unsprung) masses (kg).
    spring_n_per_m, damper_ns_per_m : 4-tuple of float
        Suspension stiffness (N/m) and damping (N s/m) per corner.
    tyre_stiffness_n_per_m, tyre_damping_ns_per_m : 4-tuple of float
        Tyre vertical stiffness (N/m) and damping (N s/m) at nominal pressure.
    cg_to_front_m, cg_to_rear_m : float
        Longitudinal distances l1, l2 from the centre of gravity to the axles (m).
    half_track_front_m, half_track_rear_m : float
        Lateral distance from the centre line to the wheels, the roll moment arm
        (m); the paper's w_f/2 and w_r/2.
    nominal_pressure_bar : float
        Placard inflation pressure (bar).
    deflation_pct : 4-tuple of float
        Pressure loss per tyre, percent of nominal, below 100; negative values
        are over-inflation (healthy tyres scatter a few percent either way).
    tyre_law : MagicFormulaPressureLaw
        Pressure -> tyre stiffness/damping law (swappable: any object with
        ``stiffness_factor`` and ``damping_factor`` methods).
    """

    sprung_mass_kg: float
    pitch_inertia_kgm2: float
    roll_inertia_kgm2: float
    unsprung_mass_kg: Quad
    spring_n_per_m: Quad
    damper_ns_per_m: Quad
    tyre_stiffness_n_per_m: Quad
    tyre_damping_ns_per_m: Quad
    cg_to_front_m: float
    cg_to_rear_m: float
    half_track_front_m: float
    half_track_rear_m: float
    nominal_pressure_bar: float = 2.2
    deflation_pct: Quad = (0.0, 0.0, 0.0, 0.0)
    tyre_law: MagicFormulaPressureLaw = field(default_factory=MagicFormulaPressureLaw)

    _POSITIVE_SCALARS = (
        "sprung_mass_kg",
        "pitch_inertia_kgm2",
        "roll_inertia_kgm2",
        "cg_to_front_m",
        "cg_to_rear_m",
        "half_track_front_m",
        "half_track_rear_m",
        "nominal_pressure_bar",
    )
    _POSITIVE_QUADS = (
        "unsprung_mass_kg",
        "spring_n_per_m",
        "damper_ns_per_m",
        "tyre_stiffness_n_per_m",
    )

    def __post_init__(self) -> None:
        for name in (*self._POSITIVE_QUADS, "tyre_damping_ns_per_m", "deflation_pct"):
            object.__setattr__(self, name, _quad(getattr(self, name), name))
        for name in self._POSITIVE_SCALARS:
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ParameterError(f"{name} must be positive and finite, got {value}")
        for name in self._POSITIVE_QUADS:
            for corner, value in zip(CORNERS, getattr(self, name), strict=True):
                if not (math.isfinite(value) and value > 0):
                    raise ParameterError(
                        f"{name}[{corner}] must be positive and finite, got {value}"
                    )
        for corner, value in zip(CORNERS, self.tyre_damping_ns_per_m, strict=True):
            if not (math.isfinite(value) and value >= 0):
                raise ParameterError(
                    f"tyre_damping_ns_per_m[{corner}] must be >= 0 and finite, got {value}"
                )
        for corner, value in zip(CORNERS, self.deflation_pct, strict=True):
            if not (math.isfinite(value) and -100 < value < 100):
                raise ParameterError(
                    f"deflation_pct[{corner}] must lie in (-100, 100) percent, got {value}"
                )
            if self.tyre_law.stiffness_factor(value) <= 0:
                raise ParameterError(
                    f"deflation_pct[{corner}] = {value} leaves no tyre stiffness under the tyre law"
                )

    def with_deflation(
        self, deflation: Mapping[str, float] | None = None, **corners: float
    ) -> VehicleParams:
        """A copy with the given tyres deflated (percent of nominal pressure).

        Corners not named keep their current deflation; a mapping works as well as
        keywords: ``params.with_deflation({"rl": 20, "rr": 20})``.

        Examples
        --------
        >>> from generator import presets
        >>> presets.paper().with_deflation(fl=30).deflation_pct
        (30.0, 0.0, 0.0, 0.0)
        """
        values = list(self.deflation_pct)
        for name, pct in {**(deflation or {}), **corners}.items():
            values[corner_index(name)] = float(pct)
        return dataclasses.replace(self, deflation_pct=tuple(values))

    def replace(self, **changes: object) -> VehicleParams:
        """A validated copy with some fields changed (``dataclasses.replace``)."""
        return dataclasses.replace(self, **changes)

    @property
    def pressure_bar(self) -> Quad:
        """Inflation pressure of each tyre (bar)."""
        return tuple(self.nominal_pressure_bar * (1 - d / 100) for d in self.deflation_pct)  # type: ignore[return-value]

    @property
    def tyre_stiffness_actual_n_per_m(self) -> Quad:
        """Tyre vertical stiffness at the actual pressures (N/m)."""
        law = self.tyre_law
        return tuple(  # type: ignore[return-value]
            k * law.stiffness_factor(d)
            for k, d in zip(self.tyre_stiffness_n_per_m, self.deflation_pct, strict=True)
        )

    @property
    def tyre_damping_actual_ns_per_m(self) -> Quad:
        """Tyre vertical damping at the actual pressures (N s/m)."""
        law = self.tyre_law
        return tuple(  # type: ignore[return-value]
            c * law.damping_factor(d)
            for c, d in zip(self.tyre_damping_ns_per_m, self.deflation_pct, strict=True)
        )

    @property
    def wheelbase_m(self) -> float:
        """Distance between the axles l1 + l2 (m)."""
        return self.cg_to_front_m + self.cg_to_rear_m

    def to_dict(self) -> dict[str, object]:
        """Plain-JSON view of every field (for metadata and reports)."""
        out: dict[str, object] = {}
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            out[f.name] = dataclasses.asdict(value) if dataclasses.is_dataclass(value) else value
        return out
