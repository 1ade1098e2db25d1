"""The Gymnasium environments: API conformance, reproducibility, ground truth."""

import dataclasses
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import generator  # noqa: F401  (registers the environments)
from features.vector import SCHEMA
from generator.dataset import DatasetConfig
from generator.env import TyreFaultEnv, TyreFaultOnlineEnv, shortest_record_s
from generator.params import ParameterError
from generator.scenario import ScenarioRanges, car_factors, draw_scenario


@pytest.mark.parametrize(
    "make",
    [
        lambda: gym.make("TyreFault-v0", duration_s=5.0),
        lambda: gym.make("TyreFault-v0", duration_s=40.0, observation="features"),
        lambda: gym.make("TyreFaultOnline-v0", duration_s=5.0, max_windows=3),
    ],
)
def test_check_env_passes_without_warnings(make):
    env = make()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped)
    env.close()


@pytest.mark.parametrize("mode", ["sync", "async"])
def test_make_vec_matches_single_envs(mode):
    vec = gym.make_vec("TyreFault-v0", num_envs=2, vectorization_mode=mode, duration_s=4.0)
    obs, info = vec.reset(seed=[11, 12])
    for k, seed in enumerate((11, 12)):
        single, single_info = gym.make("TyreFault-v0", duration_s=4.0).reset(seed=seed)
        np.testing.assert_array_equal(obs[k], single)
        assert info["wheel"][k] == single_info["wheel"]
    _, reward, terminated, truncated, _ = vec.step(np.array([0, 1]))
    assert reward.shape == (2,) and terminated.all() and not truncated.any()
    vec.close()


def test_same_seed_same_episode_and_different_seed_different_scenario():
    env = TyreFaultEnv(duration_s=4.0)
    a, info_a = env.reset(seed=5)
    b, info_b = env.reset(seed=5)
    c, info_c = env.reset(seed=6)
    np.testing.assert_array_equal(a, b)
    assert info_a == info_b
    assert info_a["speed_kmh"] != info_c["speed_kmh"]
    assert not np.array_equal(a, c)
    # With every scenario value pinned, the seed still draws the road and the noise.
    pins = {k: info_a[k] for k in ("wheel", "deflation_pct", "speed_kmh", "road_class", "noise")}
    pins.update(payload_kg=info_a["payload_kg"])
    d, info_d = env.reset(seed=6, options=pins)
    assert all(info_d[k] == v for k, v in pins.items())
    assert not np.allclose(a, d)


def test_pinned_options_are_honoured():
    env = TyreFaultEnv(duration_s=4.0)
    pins = {"wheel": "fl", "deflation_pct": 30.0, "speed_kmh": 40.0, "road_class": "B"}
    _, info = env.reset(seed=1, options=pins)
    for key, value in pins.items():
        assert info[key] == value
    assert info["tyre_deflation_pct"][0] == 30.0
    assert info["pressures_bar"][0] == pytest.approx(2.2 * 0.7)
    assert info["label"] == 1
    _, info = env.reset(seed=1, options={"wheel": "none"})
    assert info["deflation_pct"] == 0.0 and info["label"] == 0
    assert all(abs(d) <= 5.0 for d in info["tyre_deflation_pct"])
    with pytest.raises(ParameterError, match="cannot pin"):
        env.reset(seed=1, options={"colour": "red"})


def test_info_carries_ground_truth_and_reward_scores_the_wheel():
    env = TyreFaultEnv(duration_s=4.0, healthy_share=0.0)
    _, info = env.reset(seed=3)
    for key in (
        "wheel",
        "deflation_pct",
        "pressures_bar",
        "speed_kmh",
        "road_class",
        "payload_kg",
        "noise",
        "gain",
        "spring_factor",
        "damper_factor",
        "unsprung_factor",
        "tyre_deflation_pct",
        "label",
    ):
        assert key in info
    assert 10.0 <= info["deflation_pct"] <= 50.0
    env.unwrapped.predicted_deflation_pct = info["deflation_pct"] + 4.0
    _, reward, terminated, truncated, step_info = env.step(info["label"])
    assert reward == 1.0 and terminated is True and truncated is False
    assert step_info["deflation_error_pct"] == pytest.approx(4.0)
    env.reset(seed=3)  # clears the previous episode's deflation estimate
    _, reward, _, _, step_info = env.step((info["label"] % 4) + 1)
    assert reward == 0.0 and step_info["deflation_error_pct"] is None


def test_randomised_ranges_are_constructor_arguments():
    env = TyreFaultEnv(
        duration_s=2.0, speed_kmh=(50.0, 50.0), road_classes=("C",), healthy_share=1.0
    )
    for seed in range(5):
        _, info = env.reset(seed=seed)
        assert info["speed_kmh"] == 50.0 and info["road_class"] == "C" and info["wheel"] == "none"


def test_ac_coupled_sensors_change_the_window_and_no_draw():
    # The sensors' AC-coupling corner is fixed, not drawn: the same seed gives the
    # same scenario (and road) with flat and AC-coupled sensors, and only the window
    # differs, by the high-pass (tested against lsim in test_simulate.py).
    flat, flat_info = TyreFaultEnv(duration_s=2.0).reset(seed=3)
    coupled, info = TyreFaultEnv(duration_s=2.0, sensor_highpass_hz=0.5).reset(seed=3)
    assert flat_info["sensor_highpass_hz"] == 0.0 and info["sensor_highpass_hz"] == 0.5
    assert {**info, "sensor_highpass_hz": 0.0} == flat_info
    assert not np.allclose(coupled, flat, atol=1e-3)
    assert np.std(coupled) < np.std(flat)
    with pytest.raises(ParameterError, match="highpass_hz"):
        TyreFaultEnv(duration_s=2.0, fs_hz=200.0, sensor_highpass_hz=100.0)
    with pytest.raises(ParameterError, match="sensor_highpass_hz must be >= 0"):
        ScenarioRanges(sensor_highpass_hz=-1.0)
    with pytest.raises(ParameterError, match="highpass_hz"):
        DatasetConfig(episodes=2, seed=0, ranges=ScenarioRanges(sensor_highpass_hz=150.0))


def test_each_car_of_the_pool_is_its_own_vehicle():
    # Same seed, same draws: only the pinned car differs, so the windows must differ,
    # and the base car (-1) must be the preset itself.
    env = TyreFaultEnv(duration_s=2.0, car_ids=(0, 50))
    windows = [env.reset(seed=4, options={"car_id": car})[0] for car in (3, 7, 3)]
    assert not np.array_equal(windows[0], windows[1])
    np.testing.assert_array_equal(windows[0], windows[2])
    scenario = env.scenario
    assert scenario.vehicle(env.vehicle).sprung_mass_kg != pytest.approx(
        env.vehicle.sprung_mass_kg + scenario.payload_kg
    )
    base = dataclasses.replace(scenario, car_id=-1)
    assert base.vehicle(env.vehicle).sprung_mass_kg == pytest.approx(
        env.vehicle.sprung_mass_kg + scenario.payload_kg
    )


@pytest.mark.parametrize(
    "ranges",
    [{"deflation_pct": (10.0, 150.0)}, {"noise": (-0.5, -0.1)}, {"payload_kg": (-50.0, 0.0)}],
)
def test_out_of_range_scenario_ranges_are_refused_upfront(ranges):
    with pytest.raises(ParameterError, match=next(iter(ranges))):
        TyreFaultEnv(duration_s=2.0, **ranges)


@pytest.mark.parametrize(
    ("kwargs", "fragment"),
    [
        ({"fs_hz": 50.0}, "fs_hz"),
        ({"duration_s": 10.0}, "duration_s"),
        ({"fs_hz": 199.9, "duration_s": 30.0}, "cannot resample 199.9 Hz"),
    ],
)
def test_features_mode_refuses_windows_ssi_cannot_analyse(kwargs, fragment):
    with pytest.raises(ParameterError, match=fragment):
        TyreFaultEnv(observation="features", **kwargs)


def test_features_observation_follows_schema():
    # The observation is the feature vector with NaN (modes not found) as 0.
    from features.vector import extract_features

    env = TyreFaultEnv(duration_s=40.0, observation="features")
    obs, _ = env.reset(seed=0)
    assert obs.shape == (len(SCHEMA.names),) and obs.dtype == np.float32
    raw = TyreFaultEnv(duration_s=40.0).reset(seed=0)[0]
    expected = np.nan_to_num(extract_features(raw.astype(np.float64), 200.0), nan=0.0)
    np.testing.assert_allclose(obs, expected.astype(np.float32), rtol=1e-6)


def test_the_shortest_window_the_features_mode_accepts_can_be_analysed():
    # The check (check_feature_window) and SSI (min_duration_s) agree: 14.6 s, the
    # roll band's 8 block rows of two outputs after its 0.2 s lag offset.
    shortest = shortest_record_s()
    assert shortest == pytest.approx(14.6)
    env = TyreFaultEnv(duration_s=shortest, observation="features")
    for seed in range(3):
        obs, _ = env.reset(seed=seed)
        assert np.all(np.isfinite(obs))
    with pytest.raises(ParameterError, match="too short for SSI features"):
        TyreFaultEnv(duration_s=shortest - 0.1, observation="features")


@pytest.mark.parametrize("wheel", ["fl", "fr", "rl", "rr"])
def test_deflated_wheel_lowers_its_hop_frequency_in_the_features(wheel):
    # Noise off, 40 km/h, class B: over ten road seeds the labelled wheel-hop
    # frequency of a 40 %-deflated wheel (model: -14 %) sits clearly below that of
    # the healthy car on the same roads; single 60 s drives still scatter by a few
    # percent, and corner-space SSI misses a front wheel's mode in about a quarter
    # of the drives (issue 3), so the test compares medians of the drives where it
    # was found.
    env = TyreFaultEnv(duration_s=60.0, observation="features")
    pins = {"speed_kmh": 40.0, "road_class": "B", "noise": 0.0, "payload_kg": 0.0}
    column = SCHEMA.index(f"wheel_{wheel}.f_hz")
    found = SCHEMA.index(f"wheel_{wheel}.found")
    healthy, faulty = [], []
    for seed in range(10):
        h, _ = env.reset(seed=seed, options={**pins, "wheel": "none"})
        f, _ = env.reset(seed=seed, options={**pins, "wheel": wheel, "deflation_pct": 40.0})
        healthy.append(h[column] if h[found] else np.nan)
        faulty.append(f[column] if f[found] else np.nan)
    assert np.sum(np.isfinite(faulty)) >= 7
    assert np.nanmedian(faulty) < 0.95 * np.nanmedian(healthy)


@pytest.mark.parametrize("wheel", ["fl", "fr", "rl", "rr"])
@pytest.mark.parametrize("speed_kmh", [40.0, 100.0])
def test_deflated_wheel_shows_at_its_corner_in_the_axle_features(wheel, speed_kmh):
    # Noise off, class B, 40 % deflation: the labelled wheel's axle passes less road
    # force (balance down for a front, up for a rear wheel; paper car about 0.7 dB)
    # and the deflated side less than the other (side correlation of that axle
    # down for a left, up for a right wheel; about 0.13), at low and high speed.
    # Thresholds at half the model effect, against a scatter of 0.03 dB and 0.013
    # over 60 s drives of one car. The axle's wheel-hop pole, one pole for both
    # wheels, moves down by 2-3 % (the deflated wheel's own mode, 14 % lower, lies
    # within its partner's half-power bandwidth); threshold 1 %.
    env = TyreFaultEnv(duration_s=60.0, observation="features")
    pins = {"speed_kmh": speed_kmh, "road_class": "B", "noise": 0.0, "payload_kg": 0.0}
    axle = "front" if wheel[0] == "f" else "rear"
    names = ("axle.balance_db", f"axle.{axle}_side", f"{axle}_axle.f_hz")
    columns = [SCHEMA.index(name) for name in names]
    healthy, faulty = [], []
    for seed in range(3):
        h, _ = env.reset(seed=seed, options={**pins, "wheel": "none"})
        f, _ = env.reset(seed=seed, options={**pins, "wheel": wheel, "deflation_pct": 40.0})
        healthy.append(h[columns])
        faulty.append(f[columns])
    balance, side, _ = np.median(np.subtract(faulty, healthy), axis=0)
    axle_sign, side_sign = (-1 if wheel[0] == "f" else 1), (-1 if wheel[1] == "l" else 1)
    assert axle_sign * balance > 0.35
    assert side_sign * side > 0.06
    assert np.median(faulty, axis=0)[2] < 0.99 * np.median(healthy, axis=0)[2]


def test_pinned_faults_and_cars_make_consistent_labels():
    env = TyreFaultEnv(duration_s=4.0)
    for seed in range(12):  # some of these seeds draw a healthy car
        _, info = env.reset(seed=seed, options={"deflation_pct": 30.0})
        assert info["wheel"] != "none" and info["deflation_pct"] == 30.0
        assert info["tyre_deflation_pct"][info["label"] - 1] == 30.0
    _, info = env.reset(seed=0, options={"tyre_deflation_pct": (0.0, 1.0, 35.0, -2.0)})
    assert (info["wheel"], info["label"], info["deflation_pct"]) == ("rl", 3, 35.0)
    _, info = env.reset(seed=0, options={"tyre_deflation_pct": (3.0, 1.0, 0.0, -2.0)})
    assert (info["wheel"], info["deflation_pct"]) == ("none", 0.0)
    with pytest.raises(ParameterError, match="tyre_deflation_pct"):
        env.reset(seed=0, options={"wheel": "fl", "tyre_deflation_pct": (0.0, 0.0, 35.0, 0.0)})
    for contradiction in (
        {"wheel": "none", "deflation_pct": 30.0},
        {"wheel": "fl", "deflation_pct": 0},
    ):
        with pytest.raises(ParameterError, match="lost pressure"):
            env.reset(seed=0, options=contradiction)
    # A pinned pool car is that car, even when the ranges draw no pool.
    _, info = env.reset(seed=0, options={"car_id": 5, "payload_kg": 0.0})
    pool_car = env.unwrapped.scenario.vehicle(env.unwrapped.vehicle)
    assert info["car_spread_pct"] > 0
    assert pool_car.sprung_mass_kg != env.unwrapped.vehicle.sprung_mass_kg


def test_online_episode_leaks_and_rewards_a_timely_declaration():
    env = TyreFaultOnlineEnv(duration_s=5.0, max_windows=6)
    pins = {"wheel": "rl", "leak_start_s": 0.0, "leak_rate_pct_per_min": 120.0}
    _, info = env.reset(seed=2, options=pins)
    deflations = [info["deflation_pct"]]
    for _ in range(3):
        _, reward, terminated, truncated, info = env.step(0)
        assert reward == 0.0 and not terminated and not truncated
        deflations.append(info["deflation_pct"])
    assert deflations == sorted(deflations) and deflations[-1] > 20.0
    _, reward, terminated, _, _ = env.step(3)  # declare rl
    assert terminated and 0.5 < reward <= 1.0
    env.reset(seed=2, options=pins)
    _, reward, terminated, _, _ = env.step(1)  # declare fl: false alarm
    assert terminated and reward == -1.0


def test_online_labels_name_the_leaking_tyre_only_once_it_leaks():
    env = TyreFaultOnlineEnv(duration_s=5.0, max_windows=6)
    pins = {"wheel": "fl", "leak_start_s": 12.0, "leak_rate_pct_per_min": 120.0}
    _, info = env.reset(seed=0, options=pins)
    assert (info["label"], info["wheel"], info["leak_wheel"]) == (0, "none", "fl")
    env.unwrapped.predicted_deflation_pct = 5.0
    _, info = env.reset(seed=0, options=pins)
    assert env.unwrapped.predicted_deflation_pct is None  # cleared on reset
    labels = [info["label"]] + [env.step(0)[4]["label"] for _ in range(2)]
    assert labels == [0, 0, 1]  # windows end at 5, 10, 15 s; the leak starts at 12 s
    _, reward, _, _, info = env.step(1)
    assert reward > 0 and info["correct"] and info["deflation_error_pct"] is None


def test_online_leaking_tyre_starts_within_the_healthy_scatter():
    # Before its leak the tyre is one of the healthy ones, within +-5 % of nominal
    # (drawn per episode, not exactly nominal); from the leak on it loses
    # rate x time from there, and the alarm time counts from where it started.
    env = TyreFaultOnlineEnv(duration_s=5.0, max_windows=6)
    pins = {"wheel": "fl", "leak_start_s": 12.0, "leak_rate_pct_per_min": 120.0}
    starts = []
    for seed in range(5):
        _, info = env.reset(seed=seed, options=pins)
        start = info["tyre_deflation_pct"][0]
        assert abs(start) <= 5.0 and info["deflation_pct"] == 0.0
        starts.append(start)
        for _ in range(2):
            info = env.step(0)[4]
        # The third window's mid-point, 12.5 s: 0.5 s into the leak at 2 %/s.
        assert info["tyre_deflation_pct"][0] == pytest.approx(start + 1.0)
        assert info["deflation_pct"] == pytest.approx(max(0.0, start + 1.0))
        for _ in range(2):
            env.step(0)  # windows end at 20 and 25 s: start + 26 % > 20 % at 25 s
        reward = env.step(1)[1]
        crossed = 12.0 + (20.0 - start) / 2.0  # s
        assert reward == pytest.approx(1.0 - 0.5 * (25.0 - crossed) / 30.0)
    assert len(set(starts)) == 5


def test_online_episode_truncates_at_drive_length():
    env = TyreFaultOnlineEnv(duration_s=2.0, max_windows=3)
    env.reset(seed=0, options={"wheel": "none"})
    flags = [env.step(0)[3] for _ in range(3)]
    assert flags == [False, False, True]


def test_online_episode_refuses_a_pinned_deflation():
    env = TyreFaultOnlineEnv(duration_s=2.0, max_windows=3)
    with pytest.raises(ParameterError, match="leak"):
        env.reset(seed=0, options={"wheel": "fl", "deflation_pct": 30.0})


def test_stable_baselines3_trains_ppo_and_round_trips(tmp_path, monkeypatch):
    sb3 = pytest.importorskip("stable_baselines3")
    # Without a log folder SB3 makes an empty SB3-<time> folder in the system's temp.
    monkeypatch.setenv("SB3_LOGDIR", str(tmp_path / "sb3-log"))
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = TyreFaultEnv(duration_s=40.0, observation="features")
    sb3_check_env(env)
    model = sb3.PPO("MlpPolicy", env, n_steps=64, batch_size=32, n_epochs=2, seed=0, device="cpu")
    model.learn(total_timesteps=192)
    model.save(tmp_path / "ppo")
    loaded = sb3.PPO.load(tmp_path / "ppo", device="cpu")
    obs, _ = env.reset(seed=4)
    a, _ = model.predict(obs, deterministic=True)
    b, _ = loaded.predict(obs, deterministic=True)
    assert a == b


def test_online_leak_stops_at_the_top_of_the_deflation_range():
    env = TyreFaultOnlineEnv(duration_s=5.0, max_windows=6)
    pins = {"wheel": "rr", "leak_start_s": 0.0, "leak_rate_pct_per_min": 600.0}
    _, info = env.reset(seed=1, options=pins)
    for _ in range(5):
        info = env.step(0)[4]
    assert info["deflation_pct"] == env.unwrapped.ranges.deflation_pct[1] == 50.0


def test_payload_sits_on_the_seats_at_its_radii_of_gyration():
    # m r^2 by hand: 0.6 m about the pitch axis, 0.4 m about the roll axis.
    env = TyreFaultEnv(duration_s=2.0)
    env.reset(seed=0, options={"payload_kg": 100.0})
    car, base = env.scenario.vehicle(env.vehicle), env.vehicle
    assert car.sprung_mass_kg == pytest.approx(base.sprung_mass_kg + 100.0)
    assert car.pitch_inertia_kgm2 == pytest.approx(base.pitch_inertia_kgm2 + 100 * 0.6**2)
    assert car.roll_inertia_kgm2 == pytest.approx(base.roll_inertia_kgm2 + 100 * 0.4**2)


def test_every_wheel_is_drawn_faulty_and_healthy_tyres_scatter_both_ways():
    # 800 faulty scenarios: 200 per wheel expected (binomial sd 12); the other tyres
    # uniform within +-5 %: mean 0 (sd of the mean 0.06), reaching below -4.5 %.
    rng = np.random.default_rng(0)
    ranges = ScenarioRanges(healthy_share=0.0)
    drawn = [draw_scenario(rng, ranges) for _ in range(800)]
    counts = np.bincount([d.label for d in drawn], minlength=5)
    assert counts[0] == 0 and counts[1:].min() > 150
    others = [t for d in drawn for k, t in enumerate(d.tyre_deflation_pct) if k != d.label - 1]
    assert abs(np.mean(others)) < 0.3 and min(others) < -4.5 and max(others) > 4.5


def test_pool_cars_differ_within_their_spread_and_car_zero_is_one_of_them():
    factors = np.array([list(car_factors(i, 10.0).values()) for i in range(200)])
    assert factors.min() >= 0.9 and factors.max() <= 1.1 and np.abs(factors - 1).max() > 0.099
    env = TyreFaultEnv(duration_s=2.0, car_ids=(0, 10))
    env.reset(seed=0, options={"car_id": 0, "payload_kg": 0.0})
    assert env.scenario.vehicle(env.vehicle).sprung_mass_kg != env.vehicle.sprung_mass_kg


def test_the_deflation_error_is_absolute():
    env = TyreFaultEnv(duration_s=2.0, healthy_share=0.0)
    _, info = env.reset(seed=3)
    env.unwrapped.predicted_deflation_pct = info["deflation_pct"] - 4.0
    assert env.step(info["label"])[4]["deflation_error_pct"] == pytest.approx(4.0)


def test_declaring_the_leaking_tyre_before_its_leak_is_a_false_alarm():
    env = TyreFaultOnlineEnv(duration_s=5.0, max_windows=6)
    pins = {"wheel": "fl", "leak_start_s": 12.0, "leak_rate_pct_per_min": 120.0}
    env.reset(seed=0, options=pins)
    assert env.step(1)[1] == -1.0  # at 5 s, 7 s before the leak


def test_a_healthy_online_drive_never_deflates():
    env = TyreFaultOnlineEnv(duration_s=2.0, max_windows=5, leak_start_max=0.1)
    _, info = env.reset(seed=0, options={"wheel": "none"})
    infos = [info] + [env.step(0)[4] for _ in range(4)]
    assert all(i["deflation_pct"] == 0.0 and i["label"] == 0 for i in infos)
    assert infos[0]["leak_start_s"] == np.inf


def test_a_tyre_at_the_alarm_level_from_the_start_rewards_a_declaration_without_error():
    # A healthy scatter of 30 % can start the leaking tyre beyond the 20 % alarm; a
    # pinned leak rate of 0 then divided 0 by 0.
    env = TyreFaultOnlineEnv(duration_s=5.0, max_windows=4, healthy_scatter_pct=30.0)
    pins = {"wheel": "fl", "leak_start_s": 0.0, "leak_rate_pct_per_min": 0.0}
    for seed in range(20):
        _, info = env.reset(seed=seed, options=pins)
        if info["deflation_pct"] >= env.unwrapped.alarm_pct:
            break
    else:
        pytest.fail("no seed started the tyre beyond the alarm level")
    assert env.step(1)[1] == pytest.approx(1.0 - 0.5 * 5.0 / 20.0)
