"""TyreFault-v1 and TyreFaultOnline-v1: a car of the wide fleet, its reference drives, then
one test drive or a long drive that may leak."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import generator  # noqa: F401  (registers the environments)
from features.vector import SCHEMA
from generator.calibrated_env import TyreFaultCalibratedEnv, TyreFaultCalibratedOnlineEnv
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


ONLINE = {**FAST, "max_windows": 3}
LEAK = {"leak_wheel": "rl", "leak_start_s": 10.0, "leak_rate_pct_per_min": 60.0}
"""A fast leak: 1 %/s from 10 s on, so the 20 % alarm falls at 30 s, in the second window."""


@pytest.mark.parametrize(
    ("env_id", "kwargs", "wait"),
    [("TyreFault-v1", FAST, (True, False)), ("TyreFaultOnline-v1", ONLINE, (False, False))],
)
@pytest.mark.parametrize("mode", ["sync", "async"])
def test_make_vec_matches_single_envs(mode, env_id, kwargs, wait):
    vec = gym.make_vec(env_id, num_envs=2, vectorization_mode=mode, **kwargs)
    obs, info = vec.reset(seed=[11, 12])
    for k, seed in enumerate((11, 12)):
        single, single_info = gym.make(env_id, **kwargs).reset(seed=seed)
        np.testing.assert_array_equal(obs[k], single)
        assert info["vehicle_class"][k] == single_info["vehicle_class"]
    _, reward, terminated, truncated, _ = vec.step(np.zeros((2, 4), dtype=np.int8))
    # All zeros: TyreFault-v1 takes it as "none low" and ends; the online one waits.
    assert reward.shape == (2,) and (terminated.all(), truncated.any()) == wait
    vec.close()


@pytest.mark.parametrize(
    "env", [TyreFaultCalibratedEnv(**FAST), TyreFaultCalibratedOnlineEnv(**ONLINE)]
)
def test_stable_baselines3_accepts_them(env):
    checker = pytest.importorskip("stable_baselines3.common.env_checker")
    checker.check_env(env)


def test_online_check_env_and_the_calibration_phase_is_v1s_car():
    env = gym.make("TyreFaultOnline-v1", **ONLINE)
    check_env(env.unwrapped)
    obs, info = env.reset(seed=4)
    first = TyreFaultCalibratedEnv.split_observation(obs)[1]
    v1, v1_info = TyreFaultCalibratedEnv(**FAST).reset(seed=4)
    # The same draws in the same order: the same car, at the same reset, the same references.
    np.testing.assert_array_equal(first, TyreFaultCalibratedEnv.split_observation(v1)[1])
    assert info["vehicle_class"] == v1_info["vehicle_class"]
    obs, *_ = env.step(np.zeros(4, dtype=np.int8))
    np.testing.assert_array_equal(TyreFaultCalibratedEnv.split_observation(obs)[1], first)


def test_online_leak_grows_on_one_tyre_and_the_reward_follows_the_alarm():
    env = TyreFaultCalibratedOnlineEnv(**ONLINE)
    wait = np.zeros(4, dtype=np.int8)
    _, first = env.reset(seed=2, options=LEAK)
    _, _, _, _, second = env.step(wait)
    _, _, _, truncated, third = env.step(wait)
    assert not truncated and (first["t_s"], second["t_s"], third["t_s"]) == (20.0, 40.0, 60.0)
    # Mid-windows at 10, 30 and 50 s: the leak has taken 0, 20 and 40 %, under the drift.
    losses = np.array([first["tyre_loss_pct"], second["tyre_loss_pct"], third["tyre_loss_pct"]])
    np.testing.assert_array_equal(losses[:, [0, 1, 3]], np.tile(losses[0, [0, 1, 3]], (3, 1)))
    kept = (1 - losses[:, 2] / 100) / (1 - losses[0, 2] / 100)
    np.testing.assert_allclose(kept, [1.0, 0.8, 0.6], rtol=1e-12)
    assert third["low"] == (False, False, True, False)
    # Declared 60 s into a 60 s drive, 30 s after the alarm: 1 - 0.5 * 30 / 60.
    _, reward, terminated, _, info = env.step(np.array([0, 0, 1, 0]))
    assert (reward, terminated, info["correct"]) == (0.75, True, True)
    env.reset(seed=2, options=LEAK)
    assert env.step(np.array([0, 0, 1, 1]))[1] == -1.0  # not the set
    env.reset(seed=2, options={**LEAK, "leak_start_s": 100.0})
    assert env.step(np.array([0, 0, 1, 0]))[1] == -1.0  # before the leak has begun
    env.reset(seed=2, options={**LEAK, "leak_start_s": 0.0, "leak_rate_pct_per_min": 6.0})
    assert env.step(np.array([0, 0, 1, 0]))[1] == 1.0  # early: 2 % lost, leak begun


def test_online_healthy_car_truncates_and_any_declaration_is_a_false_alarm():
    env = TyreFaultCalibratedOnlineEnv(**ONLINE)
    _, info = env.reset(seed=6, options={"leak_wheel": "none"})
    assert info["leak_wheel"] == "none" and info["leak_start_s"] == np.inf
    steps = [env.step(np.zeros(4, dtype=np.int8)) for _ in range(3)]
    assert [s[3] for s in steps] == [False, False, True] and not any(s[2] for s in steps)
    assert all(s[4]["tyre_loss_pct"] == info["tyre_loss_pct"] for s in steps)
    env.reset(seed=6, options={"leak_wheel": "none"})
    assert env.step(np.array([1, 0, 0, 0]))[1] == -1.0
    with pytest.raises(ParameterError, match="leak_wheel"):
        env.reset(seed=1, options={"leak_wheel": "front"})
    with pytest.raises(ParameterError, match="cannot pin"):
        env.reset(seed=1, options={"tyre_loss_pct": (0, 0, 0, 0)})
    with pytest.raises(ParameterError, match="action"):
        env.reset(seed=1)
        env.step(np.array([2, 0, 0, 0]))
