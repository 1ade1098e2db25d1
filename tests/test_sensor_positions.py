"""Sensors mounted away from the wheel centres: simulator, self-calibration, corners."""

import numpy as np
import pytest

from features.axle import axle_forces
from features.errors import IdentificationError
from features.identify import identify
from features.preprocess import WHEEL, BodyGeometry, band_signal, remove_trend
from generator import ParameterError, SensorSpec, presets, simulate_drives
from models.diagnosis import gain_warnings

FS = 200.0
DX = (0.10, 0.15, -0.20, -0.25)  # forward of the wheel centre (m)
DY = (0.30, 0.35, 0.25, 0.20)  # inboard (m)
GAINS = (1.03, 0.98, 1.01, 0.99)


def _drive(noise=0.0, dx=DX, dy=DY, gains=GAINS, seed=3):
    sensors = SensorSpec(gain=gains, dx_m=dx, dy_m=dy, noise=noise)
    return simulate_drives(
        presets.paper(), 1, sensors=sensors, duration_s=60, outputs=("body_acc",), seed=seed
    )[0]


def test_sensors_on_the_wheel_centres_are_todays_geometry():
    # Explicit zero offsets take today's path; the general path (null vector and
    # rigid map of the sensor matrix) reduces to it: warp up to 1e-12, identity map.
    today, zero = BodyGeometry(), BodyGeometry(sensor_dx_m=(0.0,) * 4, sensor_dy_m=(0.0,) * 4)
    assert zero.sensors_on_corners
    np.testing.assert_array_equal(zero.rigid_constraint(), today.warp())
    null = np.linalg.svd(today.sensor_matrix().T)[2][-1]
    np.testing.assert_allclose(
        null * np.sign(null[0]) / np.mean(np.abs(null)), today.warp(), atol=1e-12
    )
    np.testing.assert_allclose(today.sensor_to_corners(), np.eye(4), atol=1e-12)
    drive = _drive(noise=0.01, dx=(0.0,) * 4, dy=(0.0,) * 4)
    a, b = identify(drive.acc, FS), identify(drive.acc, FS, geometry=zero)
    np.testing.assert_array_equal(a.gains, b.gains)
    np.testing.assert_array_equal(a.detrended, b.detrended)


def test_known_inboard_positions_give_the_gains_and_the_corners():
    # 1 % sensor noise: the gains within 0.1 % (the target); noise-free, the
    # record mapped to the corners is the corners' record, and so are its axle forces.
    geometry = BodyGeometry(sensor_dx_m=DX, sensor_dy_m=DY)
    truth = np.array(GAINS) / np.exp(np.mean(np.log(GAINS)))
    noisy = identify(_drive(noise=0.01).acc, FS, geometry=geometry)
    np.testing.assert_allclose(noisy.gains, truth, rtol=1e-3)
    clean = _drive()
    ident = identify(clean.acc, FS, geometry=geometry)
    np.testing.assert_allclose(ident.gains, truth, rtol=1e-9)
    common = np.exp(np.mean(np.log(GAINS)))  # the factor no self-calibration can see
    corners = remove_trend(clean.outputs["body_acc"]) * common
    scale = corners.std()
    np.testing.assert_allclose(ident.detrended, corners, atol=1e-9 * scale)
    expected = axle_forces(band_signal(corners, FS, WHEEL))
    forces = axle_forces(band_signal(ident.detrended, FS, WHEEL))
    np.testing.assert_allclose(forces, expected, atol=1e-9 * np.abs(expected).max())
    # ... where the sensors' own record, taken for the corners', is 10-40 % off.
    raw = axle_forces(band_signal(remove_trend(clean.acc), FS, WHEEL))
    assert np.abs(raw - expected).max() > 0.1 * np.abs(expected).max()


def test_wrong_positions_give_a_gain_warning_not_a_silent_result():
    drive = _drive(noise=0.01, gains=(1.0,) * 4)
    right = identify(drive.acc, FS, geometry=BodyGeometry(sensor_dx_m=DX, sensor_dy_m=DY))
    wrong = identify(drive.acc, FS)  # taken for sensors above the wheels
    assert gain_warnings([right.gains]) == []
    assert gain_warnings([wrong.gains]), wrong.gains


def test_sensors_on_one_line_are_refused():
    # All four on the car's centreline: no roll.
    inboard = (0.7, 0.7, 0.7, 0.7)
    with pytest.raises(IdentificationError, match="one line"):
        BodyGeometry(sensor_dy_m=inboard)
    with pytest.raises(ParameterError, match="one line"):
        simulate_drives(presets.paper(), 1, sensors=SensorSpec(dy_m=inboard), duration_s=10)
