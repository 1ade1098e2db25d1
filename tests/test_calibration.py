"""Diagnosis against the car's own reference drives: the fleet, the episodes, the
calibrated model on cars it never saw, profiles and the command line."""

import dataclasses
import json

import numpy as np
import pytest
from conftest import assert_one_line_error, run_cli, run_in_process

from features.recording import Recording, write_recording
from features.vector import SCHEMA
from generator import modes_by_label, simulate_drives
from generator.calibration import (
    CalibratedConfig,
    FleetRanges,
    draw_test_losses,
    generate_calibrated,
    labels,
    run_cars,
)
from generator.dataset import load
from generator.fleet import VEHICLE_CLASSES, draw_car
from generator.params import ParameterError
from generator.road import RoadEvent, RoadSpec
from generator.scenario import with_payload
from generator.simulate import SensorSpec
from models.calibrated import CalibratedTyreModel, load_calibrated
from models.checkpoint import load_checkpoint
from models.diagnosis import (
    FAR_FROM_REFERENCES,
    build_profile,
    diagnose_calibrated,
    diagnose_files,
    reference_distance,
)
from models.metrics import tyre_scores
from models.profile import CarProfile, ProfileError, model_fingerprint

# -- the fleet -----------------------------------------------------------------------------


@pytest.mark.parametrize("vehicle_class", sorted(VEHICLE_CLASSES))
def test_every_class_has_a_passenger_cars_modes(vehicle_class):
    # facts.md: bounce 1.0-1.5 Hz, wheel hop 10-15 Hz, body damping 0.2-0.4. The
    # damped pole sits up to 3 % above the undamped one, and tolerances of +-10 % move
    # a corner's wheel hop a few percent: 0.95-1.65 and 9.5-15.5 Hz allowed.
    rng = np.random.default_rng(0)
    for _ in range(20):
        modes = modes_by_label(draw_car(rng, vehicle_class))
        assert 0.95 <= modes["bounce"].f_hz <= 1.65
        assert 0.18 <= modes["bounce"].zeta <= 0.42
        for corner in ("fl", "fr", "rl", "rr"):
            assert 9.5 <= modes[f"wheel_{corner}"].f_hz <= 15.5


def test_a_classes_cars_span_its_ranges_and_differ_by_corner():
    rng = np.random.default_rng(1)
    cars = [draw_car(rng, "van") for _ in range(50)]
    masses = [c.sprung_mass_kg for c in cars]
    assert min(masses) >= 1900 and max(masses) <= 2600 and np.ptp(masses) > 400
    springs = np.array([c.spring_n_per_m for c in cars])
    assert np.all(springs[:, 0] != springs[:, 1])  # per-corner tolerance
    assert np.all(np.abs(springs[:, 0] / springs[:, 1] - 1) <= 0.23)  # +-10 % each
    with pytest.raises(ParameterError, match="unknown vehicle class"):
        draw_car(rng, "truck")


# -- episodes ------------------------------------------------------------------------------


def test_labels_name_the_low_tyres_and_the_worst_of_them():
    out = labels(np.array([[0.0, 2.0, -3.0, 1.0], [25.0, 12.0, 0.0, 9.9], [20, 20, 21, 20]]))
    assert out["low"].tolist() == [[0, 0, 0, 0], [1, 1, 0, 0], [1, 1, 1, 1]]
    assert out["wheel"].tolist() == ["none", "fl", "rl"]
    assert out["deflation_pct"].tolist() == [0.0, 25.0, 21.0]


def test_test_losses_cover_every_count_and_temperature_moves_all_four():
    rng = np.random.default_rng(2)
    ranges = FleetRanges()
    losses = np.array([draw_test_losses(rng, ranges) for _ in range(4000)])
    counts = np.bincount((losses >= 10).sum(axis=1), minlength=5) / len(losses)
    np.testing.assert_allclose(counts, ranges.low_count_shares, atol=0.03)
    healthy = losses[(losses < 10).all(axis=1)]
    # Temperature (+-3 %) and each tyre's scatter (+-1 %) keep a healthy tyre within
    # 4.1 %, and move all four together; the few beyond are leaks of 10 % that a warm
    # day took below the 10 % line.
    assert np.mean(np.abs(healthy) <= 4.1) > 0.98
    assert np.corrcoef(healthy[:, 0], healthy[:, 1])[0, 1] > 0.7


def test_calibrated_datasets_share_each_cars_references_and_ignore_the_worker_count():
    config = CalibratedConfig(episodes=6, seed=5, tests_per_car=3, duration_s=30.0)
    one, two = generate_calibrated(config, workers=1), generate_calibrated(config, workers=2)
    for key in one:
        if one[key].dtype.kind == "f":
            np.testing.assert_array_equal(one[key], two[key])
        else:
            assert (one[key] == two[key]).all(), key
    assert one["ref_features"].shape == (6, 3, one["features"].shape[1])
    assert one["car_index"].tolist() == [0, 0, 0, 1, 1, 1]
    np.testing.assert_array_equal(one["ref_features"][0], one["ref_features"][2])
    assert not np.array_equal(one["ref_features"][0], one["ref_features"][3], equal_nan=True)


def test_the_dataset_command_line_makes_calibrated_files(cli, tmp_path):
    out = tmp_path / "cal.npz"
    args = ["-m", "generator", "dataset", "--episodes", "3", "--seed", "4", "--duration-s", "30"]
    made = cli(*args, "--reference-drives", "2", "--tests-per-car", "2", "--out", str(out))
    assert made.returncode == 0, made.stderr
    data = load(out)
    expected = generate_calibrated(
        CalibratedConfig(episodes=3, seed=4, reference_drives=2, tests_per_car=2, duration_s=30.0)
    )
    np.testing.assert_array_equal(data.arrays["ref_features"], expected["ref_features"])
    assert data.arrays["car_index"].tolist() == [0, 0, 1]
    assert data.meta["config"]["calibrated"] is True
    refused = cli(*args, "--reference-drives", "2", "--store", "raw", "--out", str(out))
    assert_one_line_error(refused, "--reference-drives")


# -- the calibrated model on cars it never saw ----------------------------------------------


def _drive(car, seed, speed, payload, road="B", deflation=(0, 0, 0, 0), duration_s=60.0, events=()):
    params = with_payload(
        car.with_deflation(dict(zip(["fl", "fr", "rl", "rr"], deflation, strict=True))), payload
    )
    drive = simulate_drives(
        params,
        1,
        road=RoadSpec(road_class=road, speed_kmh=speed, events=events),
        sensors=SensorSpec(noise=0.01),
        duration_s=duration_s,
        seed=seed,
    )[0]
    return Recording(acc=drive.acc, fs_hz=200.0, source=f"drive{seed}")


@pytest.fixture(scope="module")
def calibrated_car(reduced_run, tmp_path_factory):
    """A compact car never seen in training, its fl spring 10 % stiffer, with the
    profile of three healthy reference drives (files, as a user has them)."""
    car = draw_car(np.random.default_rng(123), "compact")
    springs = list(car.spring_n_per_m)
    springs[0] *= 1.10
    car = car.replace(spring_n_per_m=tuple(springs))
    folder = tmp_path_factory.mktemp("car")
    refs = []
    for k, (speed, payload, road) in enumerate(((40, 0, "B"), (70, 90, "A"), (100, 160, "C"))):
        refs.append(folder / f"ref{k}.csv")
        write_recording(_drive(car, 100 + k, speed, payload, road), refs[-1])
    model = load_checkpoint(reduced_run / "model.pt")
    calibrated = load_calibrated(reduced_run / "calibrated.pt")
    fingerprint = model_fingerprint(reduced_run / "calibrated.pt")
    profile, notes = build_profile(refs, model, calibrated, fingerprint)
    return car, model, calibrated, profile, refs, notes


def _low(calibrated_car, seed, speed, payload, deflation):
    """The calibrated diagnosis of a 3-minute drive (three windows, a majority each tyre)."""
    car, model, calibrated, profile, *_ = calibrated_car
    recording = _drive(car, seed, speed, payload, deflation=deflation, duration_s=180.0)
    return diagnose_calibrated(recording, model, calibrated, profile)


def test_a_stiffer_spring_alone_raises_no_alarm_and_its_tyre_20_low_is_named(calibrated_car):
    healthy = [_low(calibrated_car, 200 + k, 60 + 10 * k, 120, (1, 1, 1, 1)) for k in range(3)]
    assert [r["low_tyres"] for r in healthy] == [[], [], []]
    low = [_low(calibrated_car, 210 + k, 60 + 10 * k, 120, (20, 0, 0, 0)) for k in range(3)]
    assert [r["low_tyres"] for r in low] == [["fl"]] * 3
    for r in low:
        assert r["wheel"] == "fl" and r["calibrated"] is True
        assert abs(r["deflations_pct"]["fl"] - 20) <= 8


def test_a_pothole_is_flagged_and_left_out_not_diagnosed_as_a_fault(calibrated_car, monkeypatch):
    # A 4 cm pothole under the left tyres at 45 s of a healthy 2-minute drive on a
    # smooth road: the car rings at 10 times the road's level for a few seconds.
    car, model, calibrated, profile, *_ = calibrated_car
    pothole = (RoadEvent(45.0, -0.04, 0.5, "left"),)
    recording = _drive(car, 240, 40, 60, road="A", duration_s=120.0, events=pothole)
    result = diagnose_calibrated(recording, model, calibrated, profile)
    assert [w for w in result["warnings"] if w.startswith("road event")], result["warnings"]
    assert "at 45.0 s" in " ".join(result["warnings"])
    assert result["low_tyres"] == [] and result["wheel"] == "none"
    # Not left out, the same pothole pushes the verdict towards a fault (measured: the
    # probability of "none" falls from 0.61 to 0.28 and two tyres' rise to 0.6-0.7,
    # just short of the alarm).
    monkeypatch.setattr("models.diagnosis.find_events", lambda acc, fs: [])
    blind = diagnose_calibrated(recording, model, calibrated, profile)
    assert blind["probabilities"]["none"] < result["probabilities"]["none"] - 0.2, blind


def test_all_four_tyres_3_percent_warmer_is_no_fault(calibrated_car):
    warm = _low(calibrated_car, 221, 70, 60, (-3, -3, -3, -3))
    assert warm["low_tyres"] == [] and warm["wheel"] == "none"


def test_four_tyres_25_low_are_all_named(calibrated_car):
    # Only the axle forces' spectral resonances see a loss common to all four tyres
    # (features.axle.resonance); with the SSI frequencies alone (ssi-modes/4) this
    # car's diffuse loss went unnamed: they scatter by +-10 % between its references.
    diffuse = _low(calibrated_car, 220, 70, 60, (25, 25, 25, 25))
    assert sorted(diffuse["low_tyres"]) == ["fl", "fr", "rl", "rr"]


def test_a_profile_read_back_diagnoses_as_the_references_and_another_model_is_refused(
    calibrated_car, tmp_path
):
    car, model, calibrated, profile, *_ = calibrated_car
    profile.save(tmp_path / "car.json")
    again = CarProfile.load(tmp_path / "car.json", profile.model_fingerprint)
    np.testing.assert_array_equal(again.windows, profile.windows)
    recording = _drive(car, 230, 80, 50, deflation=(0, 0, 30, 0))
    assert diagnose_calibrated(recording, model, calibrated, again) == diagnose_calibrated(
        recording, model, calibrated, profile
    )
    with pytest.raises(ProfileError, match="made for another model"):
        CarProfile.load(tmp_path / "car.json", "0" * 64)
    (tmp_path / "bad.json").write_text("{")
    with pytest.raises(ProfileError, match="not JSON"):
        CarProfile.load(tmp_path / "bad.json", profile.model_fingerprint)


def test_references_of_another_car_give_the_warning(reduced_run):
    # Each test drive judged against the references of its own car and of the next car:
    # measured on 300 cars, the same car's drives (faulty ones included) stay within 9.3
    # scatters in 99 % of drives, another car's lie beyond the threshold in 90 % of pairs.
    data = generate_calibrated(CalibratedConfig(episodes=80, seed=7200), workers=2)
    x, r, car = data["features"], data["ref_features"], data["car_index"]
    scatter = load_calibrated(reduced_run / "calibrated.pt").scatter_
    own = [reference_distance(x[i : i + 1], r[i], scatter) for i in range(len(x))]
    other = [reference_distance(x[i : i + 1], r[(i + 4) % len(x)], scatter) for i in range(len(x))]
    assert all(car[(i + 4) % len(x)] != car[i] for i in range(len(x)))
    assert np.mean(np.array(own) > FAR_FROM_REFERENCES) <= 0.05
    assert np.mean(np.array(other) > FAR_FROM_REFERENCES) >= 0.7


def test_once_a_drive_alarms_its_other_tyres_are_named_by_their_estimated_loss(monkeypatch):
    model = CalibratedTyreModel()
    model.threshold_ = 2.0
    logits = np.array([[3.0, -2.0, -2.0, -2.0], [1.9, 1.0, -1.0, -3.0], [2.5, 2.1, 0.0, 0.0]])
    loss = np.array([[25.0, 12.0, 9.9, 0.0], [30.0, 30.0, 0.0, 0.0], [11.0, 3.0, 0.0, 0.0]])
    monkeypatch.setattr(model, "_outputs", lambda x, r: (logits, loss))
    low = model.predict_low(None, None)
    # The first drive alarms: fl by its logit, fr by its 12 % loss, rl (9.9 %) is not
    # low. The second does not alarm, whatever its losses say. In the third, fr's
    # logit names it though its loss reads 3 %.
    assert low.tolist() == [
        [True, True, False, False],
        [False, False, False, False],
        [True, True, False, False],
    ]


def test_a_tyre_between_healthy_and_low_is_neither_a_false_alarm_nor_a_miss():
    # Losses (%): a healthy drive, a marginal one (a tyre 8 % down, below LOW_PCT), one
    # tyre 15 % low beside a marginal one, and two tyres 25 % low. Every drive names fl.
    loss = np.array([[3.0, 0, 0, -2], [8.0, 0, 0, 0], [15.0, 8.0, 0, 0], [0, 25.0, 25.0, 0]])
    named = np.zeros((4, 4), dtype=bool)
    named[:, 0] = True
    named[2, 1] = True  # the marginal fr named too: no error
    named[3, 1:3] = True  # fl named beside the low set: an error
    s = tyre_scores(loss, named)
    assert (s["healthy"], s["false_alarm_rate"]) == (1, 1.0)
    assert (s["marginal"], s["marginal_alarm_rate"]) == (1, 1.0)
    assert s["one_tyre"]["10-20"] == {"n": 1, "detected": 1.0, "right_tyre": 1.0}
    assert (s["multi_n"], s["multi_exact_set"]) == (1, 0.0)
    named[0, 0] = False
    assert tyre_scores(loss, named)["false_alarm_rate"] == 0.0


def test_calibration_takes_out_what_the_fleet_scatter_hides(reduced_run):
    # On cars never seen in training (seed 7100: no training seed), the calibrated model
    # raises far fewer false alarms than the uncalibrated one on the same drives, and
    # finds one-tyre losses of 20 % or more.
    data = generate_calibrated(CalibratedConfig(episodes=160, seed=7100), workers=2)
    x, r, loss = data["features"], data["ref_features"], data["tyre_loss_pct"]
    calibrated = load_calibrated(reduced_run / "calibrated.pt")
    cal = tyre_scores(loss, calibrated.predict_low(x, r), calibrated.predict_loss(x, r))
    plain = load_checkpoint(reduced_run / "model.pt").predict(x)
    low = np.zeros((len(x), 4), dtype=bool)
    low[plain > 0, plain[plain > 0] - 1] = True
    uncal = tyre_scores(loss, low)
    assert cal["false_alarm_rate"] <= 0.1 < uncal["false_alarm_rate"]
    big = [cal["one_tyre"][b] for b in ("20-30", "30+")]
    assert sum(b["right_tyre"] * b["n"] for b in big) / sum(b["n"] for b in big) >= 0.8


# -- the command line ----------------------------------------------------------------------


def test_evaluate_with_references_and_with_the_saved_profile_agree(
    calibrated_car, reduced_run, tmp_path
):
    car, _, _, _, refs, _ = calibrated_car
    test = tmp_path / "test.csv"
    write_recording(_drive(car, 250, 60, 100, deflation=(0, 0, 0, 30)), test)
    model = str(reduced_run / "model.pt")
    profile = tmp_path / "car.json"
    with_refs = run_in_process(
        "evaluate.py",
        "--model",
        model,
        "--reference",
        *map(str, refs),
        "--csv",
        str(test),
        "--save-profile",
        str(profile),
        "--json",
    )
    assert with_refs.returncode == 0, with_refs.stderr
    with_profile = run_in_process(
        "evaluate.py", "--model", model, "--profile", str(profile), "--csv", str(test), "--json"
    )
    (a,), (b,) = json.loads(with_refs.stdout), json.loads(with_profile.stdout)
    assert a == b
    assert a["calibrated"] is True and a["low_tyres"] == ["rr"] and a["wheel"] == "rr"
    assert set(a["deflations_pct"]) == {"fl", "fr", "rl", "rr"}
    plain = run_in_process("evaluate.py", "--model", model, "--csv", str(test), "--json")
    (c,) = json.loads(plain.stdout)
    assert c["calibrated"] is False
    assert sum("not calibrated" in w for w in c["warnings"]) == 1


def test_reference_options_refuse_bad_combinations_in_one_line(reduced_run, tmp_path):
    model = str(reduced_run / "model.pt")
    short = tmp_path / "short.csv"
    car = draw_car(np.random.default_rng(3), "small")
    write_recording(_drive(car, 1, 50, 0), short)
    cases = [
        (("--reference", str(short), "--profile", "p.json", "--csv", str(short)), "not both"),
        (("--save-profile", str(tmp_path / "p.json"), "--csv", str(short)), "needs --reference"),
        (("--reference", str(short)), "needs --csv"),
        (("--reference", str(short), "--csv", str(short)), "at least 120 s"),
        (("--profile", str(tmp_path / "none.json"), "--csv", str(short)), "no such file"),
    ]
    for options, fragment in cases:
        assert_one_line_error(run_cli("evaluate.py", "--model", model, *options), fragment)
    lonely = tmp_path / "lonely"
    lonely.mkdir()
    (lonely / "model.pt").write_bytes((reduced_run / "model.pt").read_bytes())
    refused = run_cli(
        "evaluate.py",
        "--model",
        str(lonely / "model.pt"),
        "--reference",
        str(short),
        "--csv",
        str(short),
    )
    assert_one_line_error(refused, "no calibrated model beside --model")


def test_library_and_command_line_give_the_same_calibrated_verdicts(
    calibrated_car, reduced_run, tmp_path
):
    car, model, calibrated, profile, refs, _ = calibrated_car
    test = tmp_path / "t.csv"
    write_recording(_drive(car, 260, 90, 30, deflation=(0, 22, 0, 0)), test)
    library = diagnose_files([test], model, model, calibrated=calibrated, profile=profile)
    cli = run_in_process(
        "evaluate.py",
        "--model",
        str(reduced_run / "model.pt"),
        "--reference",
        *map(str, refs),
        "--csv",
        str(test),
        "--json",
    )
    assert json.loads(cli.stdout) == library


def test_a_reference_with_a_low_tyre_is_warned_about(reduced_run, tmp_path):
    # A paper-family car (the uncalibrated model's own): two healthy references and one
    # driven with the front left tyre 35 % low, which the reset would learn as normal.
    from generator import presets

    car = presets.paper()
    refs = []
    for k, deflation in enumerate(((0, 0, 0, 0), (0, 0, 0, 0), (35, 0, 0, 0))):
        refs.append(tmp_path / f"ref{k}.csv")
        write_recording(_drive(car, 300 + k, 40 + 20 * k, 0, deflation=deflation), refs[-1])
    model = load_checkpoint(reduced_run / "model.pt")
    calibrated = load_calibrated(reduced_run / "calibrated.pt")
    _, notes = build_profile(refs, model, calibrated, "x")
    flagged = [n for n in notes if "looks like a drive with the fl tyre" in n]
    assert len(flagged) == 1 and "ref2.csv" in flagged[0]


def test_the_calibrated_scorecard_scores_three_predictors_and_plots_them(reduced_run, tmp_path):
    from generator.calibration import cached_calibrated
    from models.plots import plot_tyre_scores
    from models.scorecard import CALIBRATED_GROUPS, score_calibrated

    groups = [[g for g, p in CALIBRATED_GROUPS.items() if n.startswith(p)] for n in SCHEMA.names]
    assert all(len(g) == 1 for g in groups)
    data = cached_calibrated(CalibratedConfig(episodes=24, seed=7300), tmp_path, "cal", workers=2)
    calibrated = load_calibrated(reduced_run / "calibrated.pt")
    result = score_calibrated(calibrated, load_checkpoint(reduced_run / "model.pt"), data)
    assert list(result["scores"]) == [
        "calibrated model",
        "calibrated baseline",
        "uncalibrated model",
    ]
    assert result["n"] == 24 and set(result["importance"]) == set(CALIBRATED_GROUPS)
    own = tyre_scores(
        data.arrays["tyre_loss_pct"],
        calibrated.predict_low(data.arrays["features"], data.arrays["ref_features"]),
        calibrated.predict_loss(data.arrays["features"], data.arrays["ref_features"]),
    )
    assert result["scores"]["calibrated model"] == own
    png = plot_tyre_scores(result["scores"], tmp_path / "scores.png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_realistic_effects_switched_off_leave_the_fleet_as_it_was_and_on_change_it():
    def features(**ranges):
        config = CalibratedConfig(episodes=2, seed=6000, ranges=FleetRanges(**ranges))
        return run_cars(config, 0, 1)["features"]

    plain = features()
    off = features(
        rebound_ratio=(1.0, 1.0), noise_mps2=(0.0, 0.0), lsb_mps2=0.0, full_scale_mps2=np.inf
    )
    np.testing.assert_array_equal(plain, off)
    dampers = features(rebound_ratio=(1.0, 2.0), knee_mps=(0.1, 0.3), blowoff_slope=(0.3, 0.6))
    assert np.nanmax(np.abs(dampers - plain)) > 0


@pytest.mark.parametrize(
    "change",
    [{"rebound_ratio": (2.0, 1.0)}, {"knee_mps": (0.0, 0.1)}, {"drift_mps2": (0.0, -1.0)}],
)
def test_bad_effect_ranges_are_refused(change):
    with pytest.raises(ParameterError):
        FleetRanges(**change)


def test_a_profile_keeps_its_sensor_positions(tmp_path):
    reference = {"file": "r.csv", "fs_hz": 200.0, "duration_s": 60.0, "windows": 1}
    profile = CarProfile(
        windows=np.zeros((1, len(SCHEMA.names))),
        references=(reference,),
        gains=None,
        window_s=60.0,
        fs_hz=200.0,
        model_fingerprint="f" * 64,
        sensor_offsets_m=((0.1, 0.1, -0.2, -0.2), (0.3, 0.3, 0.25, 0.25)),
    )
    profile.save(tmp_path / "car.json")
    again = CarProfile.load(tmp_path / "car.json", "f" * 64)
    assert again.sensor_offsets_m == profile.sensor_offsets_m
    corners = dataclasses.replace(profile, sensor_offsets_m=None)
    corners.save(tmp_path / "plain.json")
    assert CarProfile.load(tmp_path / "plain.json", "f" * 64).sensor_offsets_m is None
