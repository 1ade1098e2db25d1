"""The run configuration: every train.py option a field, saved whole, read back by one reader."""

import dataclasses

import numpy as np
from conftest import run_in_process

from models.config import SPLIT_SEEDS, TRAIN_DEFAULTS, TrainConfig, TrainedSetup, run_record
from models.scorecard import default_splits


def test_split_seeds_are_distinct():
    assert len(set(SPLIT_SEEDS.values())) == len(SPLIT_SEEDS)


def test_train_py_options_are_the_config_fields():
    import train

    config = train.parse_args(["--out-dir", "/tmp/x", "--train", "a.npz", "--val", "b.npz"])
    assert isinstance(config, TrainConfig)
    expected = dataclasses.replace(TRAIN_DEFAULTS, out_dir="/tmp/x", train="a.npz", val="b.npz")
    assert config == expected
    help_text = run_in_process("train.py", "--help").stdout
    for f in dataclasses.fields(TrainConfig):
        assert "--" + f.name.replace("_", "-") in help_text


def test_a_run_record_is_read_back_whole():
    config = dataclasses.replace(TRAIN_DEFAULTS, epochs=7, duration_s=40.0, fs=100.0, workers=3)
    data = {"train": "t.npz", "val": "v.npz", "train_meta": None, "code_fingerprint": "ab"}
    record = run_record(config, data, {"epochs_run": 5})
    setup = TrainedSetup.from_config(record)
    assert setup.run == dataclasses.replace(config, train="t.npz", val="v.npz")
    assert (setup.duration_s, setup.fs_hz, setup.code_fingerprint) == (40.0, 100.0, "ab")
    assert record["epochs_run"] == 5


def test_default_test_splits_take_the_training_window_and_the_seed_table(monkeypatch):
    made = {}

    def fake_cached(config, cache_dir, name, workers=1):
        made[name] = config
        return name

    monkeypatch.setattr("models.scorecard.cached", fake_cached)
    setup = TrainedSetup.from_config({"duration_s": 40.0, "fs": 100.0})
    default_splits(setup, 10, "cache")
    assert {n: c.seed for n, c in made.items()} == {n: SPLIT_SEEDS[n] for n in made}
    assert {(c.duration_s, c.fs_hz) for c in made.values()} == {(40.0, 100.0)}
    assert made["unseen_cars"].ranges.car_ids != made["test"].ranges.car_ids
    assert made["road_E"].ranges.road_classes == ("E",)
    assert np.all([c.episodes for n, c in made.items() if n != "test"])


def test_a_switch_field_is_an_on_off_option_and_the_realistic_fleet_has_every_effect():
    import train
    from generator.calibration import REALISTIC_EFFECTS, FleetRanges, realistic_fleet

    assert train.parse_args(["--realistic-effects"]).realistic_effects is True
    assert train.parse_args(["--no-realistic-effects"]).realistic_effects is False
    assert train.parse_args([]).realistic_effects is False
    fleet, plain = realistic_fleet(), FleetRanges()
    for effect in REALISTIC_EFFECTS.values():
        for name, value in effect.items():
            assert getattr(fleet, name) == value != getattr(plain, name), name
