"""TyreFault-v1: a car of the wide fleet, its reference drives, then a test drive."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import generator  # noqa: F401  (registers the environments)
from features.vector import SCHEMA
from generator.calibrated_env import TyreFaultCalibratedEnv
from generator.params import ParameterError

FAST = {"duration_s": 20.0, "reference_drives": 2}
"""Short drives: the layout and the bookkeeping do not depend on the length."""


def test_check_env_passes_and_the_layout_is_test_then_references():
    env = gym.make("TyreFault-v1", **FAST)
    check_env(env.unwrapped)
    obs, info = env.reset(seed=3, options={"tyre_loss_pct": (0.0, 30.0, 0.0, 30.0)})
    assert obs.shape == (3 * len(SCHEMA.names),) and obs.dtype == np.float32
    test, refs = TyreFaultCalibratedEnv.split_observation(obs)
    assert refs.shape == (2, len(SCHEMA.names))
    assert not np.array_equal(refs[0], refs[1]) and not np.array_equal(test, refs[0])
    assert info["low"] == (False, True, False, True)
    _, reward, terminated, truncated, step_info = env.step(np.array([0, 1, 0, 1]))
    assert (reward, terminated, truncated, step_info["correct"]) == (1.0, True, False, True)
    env.reset(seed=3, options={"tyre_loss_pct": (0.0, 30.0, 0.0, 30.0)})
    assert env.step(np.array([0, 1, 0, 0]))[1] == 0.0  # one of the two: not the set


def test_same_seed_same_car_and_drives_and_the_pin_leaves_the_car_alone():
    env = TyreFaultCalibratedEnv(**FAST)
    a, info_a = env.reset(seed=5)
    b, info_b = env.reset(seed=5)
    np.testing.assert_array_equal(a, b)
    assert info_a == info_b
    c, info_c = env.reset(seed=5, options={"tyre_loss_pct": (25.0, 25.0, 25.0, 25.0)})
    # The references are the same car's at the same reset; only the test drive changes.
    np.testing.assert_array_equal(
        TyreFaultCalibratedEnv.split_observation(a)[1],
        TyreFaultCalibratedEnv.split_observation(c)[1],
    )
    assert info_c["vehicle_class"] == info_a["vehicle_class"] and all(info_c["low"])
    with pytest.raises(ParameterError, match="tyre_loss_pct"):
        env.reset(seed=1, options={"tyre_loss_pct": (1.0, 2.0)})
    with pytest.raises(ParameterError, match="cannot pin"):
        env.reset(seed=1, options={"wheel": "fl"})


@pytest.mark.parametrize("mode", ["sync", "async"])
def test_make_vec_matches_single_envs(mode):
    vec = gym.make_vec("TyreFault-v1", num_envs=2, vectorization_mode=mode, **FAST)
    obs, info = vec.reset(seed=[11, 12])
    for k, seed in enumerate((11, 12)):
        single, single_info = gym.make("TyreFault-v1", **FAST).reset(seed=seed)
        np.testing.assert_array_equal(obs[k], single)
        assert info["vehicle_class"][k] == single_info["vehicle_class"]
    _, reward, terminated, truncated, _ = vec.step(np.zeros((2, 4), dtype=np.int8))
    assert reward.shape == (2,) and terminated.all() and not truncated.any()
    vec.close()


def test_stable_baselines3_accepts_it():
    checker = pytest.importorskip("stable_baselines3.common.env_checker")
    checker.check_env(TyreFaultCalibratedEnv(**FAST))
