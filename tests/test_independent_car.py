"""The vehicle model against a car assembled apart from it (benchmarks/independent_car.py)."""

import sys
from pathlib import Path

import numpy as np
import pytest

from generator import modal_analysis, presets
from generator.fleet import draw_car

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
from independent_car import Car, white_drive


@pytest.mark.parametrize(
    "params",
    [
        presets.paper(),
        presets.paper().with_deflation(fl=30, rr=15),
        draw_car(np.random.default_rng(5), "van"),
    ],
    ids=["paper", "deflated", "van"],
)
def test_the_independent_car_has_the_models_poles(params):
    # Two assemblies of the same physics (energy and matrices in generator.model, the
    # corner forces differentiated by unit motions here): the same 7 damped poles to
    # rounding (1e-10 relative), and the damping ratios too.
    lam = Car.of(params).poles()
    modes = sorted(modal_analysis(params), key=lambda m: m.f_hz)
    np.testing.assert_allclose(np.abs(lam) / (2 * np.pi), [m.f_hz for m in modes], rtol=1e-10)
    np.testing.assert_allclose(-lam.real / np.abs(lam), [m.zeta for m in modes], rtol=1e-9)


def test_a_white_input_drive_is_stationary_and_has_its_noise():
    acc = white_drive(Car.paper(), 40.0, 200.0, seed=1, noise=0.0)
    halves = acc[:4000].std(axis=0) / acc[4000:].std(axis=0)
    np.testing.assert_allclose(halves, 1.0, atol=0.15)  # no start-up transient left
    noisy = white_drive(Car.paper(), 40.0, 200.0, seed=1, noise=0.1)
    np.testing.assert_allclose((noisy - acc).std(axis=0) / acc.std(axis=0), 0.1, rtol=0.05)
