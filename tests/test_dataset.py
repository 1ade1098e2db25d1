"""Dataset generation: reproducible whatever the workers, atomic, loadable, disjoint splits."""

import json
import platform
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from conftest import assert_one_line_error, run_cli

from features.vector import SCHEMA
from generator import dataset as ds
from generator.dataset import DatasetConfig, DatasetError, episode_seeds, generate, load, save
from models.data import TyreFaultDataset


def _equal(a, b):
    assert a.keys() == b.keys()
    for key in a:
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)


@pytest.fixture(scope="module")
def small():
    return generate(DatasetConfig(episodes=30, seed=4, duration_s=40.0, store="both"), workers=1)


def test_same_seed_same_contents_whatever_the_workers(small):
    config = DatasetConfig(episodes=30, seed=4, duration_s=40.0, store="both")
    _equal(small, generate(config, workers=2))


def test_one_worker_leaves_the_callers_thread_settings_alone():
    # train.py trains torch in the process that made its datasets
    from threadpoolctl import threadpool_info, threadpool_limits

    def threads():
        return sorted((lib["user_api"], lib["num_threads"]) for lib in threadpool_info())

    with threadpool_limits(2):
        before = threads()
        generate(DatasetConfig(episodes=2, seed=1, duration_s=30.0), workers=1)
        assert threads() == before


def test_contents_and_labels(small):
    assert small["features"].shape == (30, len(SCHEMA.names))
    assert small["raw"].shape == (30, 8000, 4) and small["raw"].dtype == np.float32
    healthy = small["label"] == 0
    assert np.all(small["deflation_pct"][healthy] == 0)
    assert np.all(
        (small["deflation_pct"][~healthy] >= 10) & (small["deflation_pct"][~healthy] <= 50)
    )
    names = np.array(["none", "fl", "fr", "rl", "rr"])
    np.testing.assert_array_equal(names[small["label"]], small["wheel"])


def test_save_load_round_trip_and_torch_dataset(small, tmp_path):
    path = tmp_path / "d.npz"
    save(small, path)
    assert [p.name for p in tmp_path.iterdir()] == ["d.npz"]
    loaded = load(path)
    assert len(loaded) == 30
    assert loaded.meta["seed"] == 4 and loaded.meta["feature_schema"]["names"] == list(SCHEMA.names)
    loaded.require_schema(SCHEMA)
    torch_ds = TyreFaultDataset(path)
    x, label, deflation = torch_ds[3]
    assert x.dtype == torch.float32 and x.shape == (len(SCHEMA.names),)
    assert int(label) == small["label"][3]
    assert float(deflation) == pytest.approx(small["deflation_pct"][3])
    raw = TyreFaultDataset(loaded, inputs="raw")
    assert raw[0][0].shape == (8000, 4)


def test_an_interrupted_save_leaves_the_old_file_and_no_partial_one(tmp_path, monkeypatch):
    def half_then_interrupt(file, *args, **kwargs):
        partial = b"PK\x03\x04 half a zip"
        if hasattr(file, "write"):
            file.write(partial)
        else:
            Path(file).write_bytes(partial)
        raise KeyboardInterrupt

    monkeypatch.setattr(np, "savez", half_then_interrupt)
    target = tmp_path / "d.npz"
    with pytest.raises(KeyboardInterrupt):
        save({"label": np.zeros(3)}, target)
    assert list(tmp_path.iterdir()) == []  # no partial file, no temporary one
    target.write_bytes(b"the previous dataset")
    with pytest.raises(KeyboardInterrupt):
        save({"label": np.zeros(3)}, target)
    assert list(tmp_path.iterdir()) == [target]
    assert target.read_bytes() == b"the previous dataset"


def test_splits_with_different_master_seeds_share_no_episode():
    train, val, test = (set(episode_seeds(s, 0, 2000).tolist()) for s in (1000, 2000, 3000))
    assert not (train & val) and not (train & test) and not (val & test)
    # Shards draw the same seeds as one pass.
    np.testing.assert_array_equal(
        np.concatenate([episode_seeds(7, 0, 25), episode_seeds(7, 25, 60)]), episode_seeds(7, 0, 60)
    )


def test_episode_seeds_are_the_master_seed_sequences_children():
    # The seeds every published dataset was made with: child i of SeedSequence(seed).spawn().
    children = np.random.SeedSequence(1000).spawn(8000)[7975:]
    expected = [c.generate_state(1, dtype=np.uint64)[0] for c in children]
    np.testing.assert_array_equal(episode_seeds(1000, 7975, 8000), expected)


def test_a_file_of_raw_windows_is_refused_where_features_are_needed(tmp_path):
    save(
        generate(DatasetConfig(episodes=2, seed=5, duration_s=40.0, store="raw")),
        tmp_path / "r.npz",
    )
    raw = load(tmp_path / "r.npz")
    with pytest.raises(DatasetError, match="holds no features"):
        raw.require_schema(SCHEMA)


def test_wrong_files_are_refused(tmp_path):
    with pytest.raises(DatasetError, match="no such file"):
        load(tmp_path / "missing.npz")
    with pytest.raises(DatasetError, match="is a directory"):
        load(tmp_path)
    (tmp_path / "bad.npz").write_text("not a zip")
    with pytest.raises(DatasetError, match="not a readable dataset"):
        load(tmp_path / "bad.npz")
    np.save(tmp_path / "features.npy", np.zeros((10, len(SCHEMA.names))))
    with pytest.raises(DatasetError, match="not a readable dataset"):
        load(tmp_path / "features.npy")
    np.savez(tmp_path / "other.npz", x=np.zeros(3))
    with pytest.raises(DatasetError, match="not a dataset of this project"):
        load(tmp_path / "other.npz")
    n = 3
    arrays = {"label": np.zeros(n, int), "deflation_pct": np.zeros(n), "features": np.zeros((n, 2))}
    np.savez(tmp_path / "nometa.npz", **arrays, meta=np.array(json.dumps({"config": {}})))
    with pytest.raises(DatasetError, match="lacks the feature schema"):
        load(tmp_path / "nometa.npz")
    meta = np.array(json.dumps({"config": {}, "feature_schema": SCHEMA.to_dict()}))
    np.savez(tmp_path / "ragged.npz", **{**arrays, "label": np.zeros(n - 1, int)}, meta=meta)
    with pytest.raises(DatasetError, match="one row per episode"):
        load(tmp_path / "ragged.npz")
    np.savez(tmp_path / "narrow.npz", **arrays, meta=meta)  # 2 feature columns
    with pytest.raises(DatasetError, match="do not match"):
        load(tmp_path / "narrow.npz")
    bad_schema = np.array(json.dumps({"config": {}, "feature_schema": {}}))
    np.savez(tmp_path / "schema.npz", **arrays, meta=bad_schema)
    with pytest.raises(DatasetError, match="schema is malformed"):
        load(tmp_path / "schema.npz")


HAND_EDITED = [
    ({"label": np.array(["0", "1", "2"])}, {}, "label must hold integers 0-4"),
    (
        {"label": np.array([0, 5, 1])},
        {},
        "label must hold integers 0-4 (none, fl, fr, rl, rr), got values 0 to 5",
    ),
    ({"deflation_pct": np.array(["0", "20", "30"])}, {}, "deflation_pct must hold numbers"),
    ({"features": np.zeros((3, len(SCHEMA.names)), int)}, {}, "features must hold numbers"),
    ({}, {"duration_s": None}, "its config lacks a positive duration_s (got None)"),
    ({}, {"fs_hz": "fast"}, "its config lacks a positive fs_hz (got 'fast')"),
]
"""Edits of a valid file's arrays and config, and what the refusal must say."""


@pytest.mark.parametrize("arrays, config, message", HAND_EDITED)
def test_hand_edited_files_are_refused_naming_the_problem(tmp_path, arrays, config, message):
    valid = {
        "label": np.array([0, 1, 4]),
        "deflation_pct": np.array([0.0, 20.0, 30.0]),
        "features": np.zeros((3, len(SCHEMA.names))),
    }
    meta = {"config": {"duration_s": 60.0, "fs_hz": 200.0}, "feature_schema": SCHEMA.to_dict()}
    np.savez(tmp_path / "valid.npz", **valid, meta=np.array(json.dumps(meta)))
    assert len(load(tmp_path / "valid.npz")) == 3
    meta["config"].update(config)
    np.savez(tmp_path / "edited.npz", **{**valid, **arrays}, meta=np.array(json.dumps(meta)))
    with pytest.raises(DatasetError, match=re.escape(f"{tmp_path / 'edited.npz'}: {message}")):
        load(tmp_path / "edited.npz")


def test_cli_writes_a_dataset_and_refuses_bad_arguments(cli, tmp_path):
    out = tmp_path / "train.npz"
    args = ["-m", "generator", "dataset", "--episodes", "4", "--seed", "9", "--duration-s", "40"]
    result = cli(*args, "--out", str(out), "--workers", "2")
    assert result.returncode == 0, result.stderr
    assert len(load(out)) == 4
    assert_one_line_error(cli(*args, "--out", str(out), "--store", "all"), "--store")
    assert_one_line_error(cli(*args[:-2], "--duration-s", "-1", "--out", str(out)), "duration")
    bad = cli(
        "-m",
        "generator",
        "dataset",
        "--episodes",
        "4",
        "--seed",
        "9",
        "--out",
        str(out),
        "--workers",
        "0",
    )
    assert_one_line_error(bad, "workers")
    assert_one_line_error(cli(*args[:-2], "--duration-s", "inf", "--out", str(out)), "finite")
    assert_one_line_error(cli(*args, "--out", str(out), "--scheduler", "tcp://x:1"), "--backend")
    assert_one_line_error(cli(*args, "--out", str(tmp_path)), "--out", "is a folder")


def test_cli_car_ids_make_train_py_split(cli, tmp_path):
    from models.config import default_ranges

    out = tmp_path / "fleet.npz"
    args = ["-m", "generator", "dataset", "--episodes", "3", "--seed", "1000", "--duration-s", "40"]
    result = cli(*args, "--car-ids", "0", "50", "--out", str(out))
    assert result.returncode == 0, result.stderr
    config = DatasetConfig(episodes=3, seed=1000, duration_s=40.0, ranges=default_ranges())
    made = load(out)
    expected = generate(config, workers=1)
    expected.pop("meta")
    _equal(made.arrays, expected)
    assert (made.arrays["car_id"] >= 0).all()
    assert made.meta["config"]["ranges"]["car_ids"] == [0, 50]
    assert_one_line_error(cli(*args, "--car-ids", "5", "5", "--out", str(out)), "car_ids")


def test_dask_backend_matches_local_when_installed():
    pytest.importorskip("dask.distributed")
    config = DatasetConfig(episodes=6, seed=2, duration_s=40.0)
    _equal(generate(config, workers=1), generate(config, workers=1, backend="dask"))


def test_a_dask_scheduler_without_workers_is_refused(monkeypatch):
    distributed = pytest.importorskip("dask.distributed")
    monkeypatch.setattr(ds, "DASK_WORKER_WAIT_S", 1.0)
    with distributed.LocalCluster(n_workers=0, processes=False, dashboard_address=":0") as empty:
        config = DatasetConfig(episodes=2, seed=1, duration_s=40.0)
        with pytest.raises(ds.ParameterError, match="no Dask worker joined it within 1 s"):
            generate(config, backend="dask", scheduler=empty.scheduler_address)


def test_shards_cover_all_episodes():
    assert ds._shards(60) == [(0, 25), (25, 50), (50, 60)]


def test_an_unreachable_dask_scheduler_is_one_line(tmp_path):
    pytest.importorskip("dask.distributed")
    out = str(tmp_path / "d.npz")
    args = ("--episodes", "2", "--seed", "1", "--out", out, "--backend", "dask")
    result = run_cli("-m", "generator", "dataset", *args, "--scheduler", "notanaddress")
    assert_one_line_error(result, "--scheduler notanaddress: cannot reach a Dask scheduler")
    assert not (tmp_path / "d.npz").exists()


def test_workers_keep_freed_memory_on_glibc():
    # A fresh interpreter, so that the setting does not leak into the test process.
    # glibc takes both mallopt settings; elsewhere nothing changes and it says so.
    code = "from common.workers import keep_freed_memory; print(keep_freed_memory())"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    glibc = sys.platform.startswith("linux") and platform.libc_ver()[0] == "glibc"
    assert out.stdout.strip() == str(glibc)


def test_the_cache_key_changes_with_the_randomisation():
    # Cache file names hold the split's name, seed and size, and this key: a dataset
    # made with other ranges must not be reused.
    from generator.scenario import ScenarioRanges

    a = DatasetConfig(episodes=10, seed=1, duration_s=40.0)
    b = DatasetConfig(episodes=10, seed=1, duration_s=40.0, ranges=ScenarioRanges(noise=(0, 0)))
    assert ds.config_key(a) != ds.config_key(b)
    assert ds.config_key(a) == ds.config_key(DatasetConfig(episodes=10, seed=1, duration_s=40.0))
