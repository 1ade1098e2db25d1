"""Physics of the project: the 7-DOF vehicle, its tyres, ISO 8608 roads and the drive simulator.

>>> from generator import presets, simulate_drive, modal_analysis
>>> drive = simulate_drive(presets.paper().with_deflation(fl=30), duration_s=10, seed=0)
>>> drive.acc.shape
(2000, 4)
"""

import gymnasium

from generator import presets
from generator.hold import discretise, run
from generator.modal import LABELS, Mode, modal_analysis, modes_by_label
from generator.model import matrices, state_space
from generator.nonlinear import DamperSpec, equivalent_linear
from generator.params import CORNERS, MagicFormulaPressureLaw, ParameterError, VehicleParams
from generator.road import RoadSpec, draw_phasors, road_profiles, track_weights
from generator.simulate import Drive, SensorSpec, simulate_drive, simulate_drives

__version__ = "0.1.0"

gymnasium.register(id="TyreFault-v0", entry_point="generator.env:TyreFaultEnv")
gymnasium.register(id="TyreFaultOnline-v0", entry_point="generator.env:TyreFaultOnlineEnv")
gymnasium.register(id="TyreFault-v1", entry_point="generator.calibrated_env:TyreFaultCalibratedEnv")
gymnasium.register(
    id="TyreFaultOnline-v1", entry_point="generator.calibrated_env:TyreFaultCalibratedOnlineEnv"
)

__all__ = [
    "CORNERS",
    "LABELS",
    "DamperSpec",
    "Drive",
    "MagicFormulaPressureLaw",
    "Mode",
    "ParameterError",
    "RoadSpec",
    "SensorSpec",
    "VehicleParams",
    "discretise",
    "draw_phasors",
    "equivalent_linear",
    "matrices",
    "modal_analysis",
    "modes_by_label",
    "presets",
    "road_profiles",
    "run",
    "simulate_drive",
    "simulate_drives",
    "state_space",
    "track_weights",
]
