"""``python -m generator``: the modal table and drive recordings."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import assert_one_line_error

from features.recording import read_recording
from generator import (
    DamperSpec,
    RoadSpec,
    SensorSpec,
    modes_by_label,
    presets,
    simulate_drive,
    simulate_drives,
)
from generator.road import RoadEvent


def test_modes_json_schema_and_values(cli):
    result = cli("-m", "generator", "modes", "--preset", "paper", "--json")
    assert result.returncode == 0, result.stderr
    modes = json.loads(result.stdout)["modes"]
    assert [m["f_hz"] for m in modes] == sorted(m["f_hz"] for m in modes)
    bounce = next(m for m in modes if m["label"] == "bounce")
    assert bounce["f_hz"] == pytest.approx(1.091, abs=1e-3)
    assert bounce["f_undamped_hz"] == pytest.approx(1.079, abs=1e-3)
    assert bounce["zeta"] == pytest.approx(0.213, abs=1e-3)
    assert set(bounce["shape"]) == {"fl", "fr", "rl", "rr"}


def test_modes_with_deflation_matches_library(cli):
    result = cli("-m", "generator", "modes", "--deflate", "fl=30", "--deflate", "rr=10", "--json")
    assert result.returncode == 0, result.stderr
    modes = {m["label"]: m for m in json.loads(result.stdout)["modes"]}
    ref = modes_by_label(presets.paper().with_deflation(fl=30, rr=10))
    for label, mode in ref.items():
        assert modes[label]["f_hz"] == pytest.approx(mode.f_hz, rel=1e-12)


def test_modes_table_is_human_readable(cli):
    result = cli("-m", "generator", "modes", "--preset", "table1")
    assert result.returncode == 0
    assert "bounce" in result.stdout and "wheel_rr" in result.stdout


def test_simulate_writes_reproducible_recording(cli, tmp_path):
    args = ["-m", "generator", "simulate", "--preset", "paper", "--speed-kmh", "40", "--road", "B"]
    args += ["--duration-s", "30", "--fs", "200", "--deflate", "fl=30", "--noise", "0.01"]
    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    assert cli(*args, "--seed", "0", "--out", str(a)).returncode == 0
    assert cli(*args, "--seed", "0", "--out", str(b)).returncode == 0
    assert a.read_bytes() == b.read_bytes()
    assert a.read_text().splitlines()[0] == "time,fl,fr,rl,rr"
    rec = read_recording(a)
    assert rec.fs_hz == pytest.approx(200.0)
    assert rec.acc.shape == (6000, 4)
    ref = simulate_drive(
        presets.paper().with_deflation(fl=30), duration_s=30, noise=0.01, seed=0
    ).acc
    np.testing.assert_allclose(rec.acc, ref, rtol=1e-8, atol=1e-9)
    c = tmp_path / "c.csv"
    assert cli(*args, "--seed", "1", "--out", str(c)).returncode == 0
    assert c.read_bytes() != a.read_bytes()


def test_simulate_takes_the_realistic_effects_as_the_library_does(cli, tmp_path):
    out = tmp_path / "real.csv"
    effects = ["--rebound-ratio", "1.5", "--knee-mps", "0.2", "--blowoff-slope", "0.4"]
    effects += ["--noise-mps2", "0.01", "--lsb-mps2", "0.005", "--coherence", "exponential"]
    effects += ["--sensor-positions", "fl=0.1/0.3,fr=0.1/0.3,rl=-0.2/0.2,rr=-0.2/0.2"]
    effects += ["--pothole", "10/-0.04/0.5/right", "--duration-s", "30", "--seed", "2"]
    assert cli("-m", "generator", "simulate", *effects, "--out", str(out)).returncode == 0
    drive = simulate_drives(
        presets.paper(),
        1,
        road=RoadSpec(
            "B", 40.0, coherence_model="exponential", events=(RoadEvent(10.0, -0.04, 0.5, "right"),)
        ),
        sensors=SensorSpec(
            noise_mps2=0.01, lsb_mps2=0.005, dx_m=(0.1, 0.1, -0.2, -0.2), dy_m=(0.3, 0.3, 0.2, 0.2)
        ),
        dampers=DamperSpec(1.5, 0.2, 0.4),
        duration_s=30,
        seed=2,
    )[0]
    np.testing.assert_allclose(read_recording(out).acc, drive.acc, rtol=1e-8, atol=1e-9)


@pytest.mark.parametrize(
    ("args", "fragments"),
    [
        (["modes", "--deflate", "fx=10"], ["--deflate", "fx=10"]),
        (["modes", "--deflate", "fl=100"], ["deflation_pct[fl]"]),
        (["modes", "--deflate", "fl=ten"], ["--deflate", "'ten'"]),
        (["modes", "--preset", "sedan"], ["--preset", "sedan"]),
        (["simulate", "--out", "x.csv", "--road", "Z"], ["road_class", "'Z'"]),
        (["simulate", "--out", "x.csv", "--fs", "-5"], ["fs_hz"]),
        (["simulate", "--out", "x.csv", "--duration-s", "0"], ["duration_s"]),
        (["simulate", "--out", "x.csv", "--duration-s", "1e12"], ["1e+12 s", "samples"]),
        (["simulate", "--road", "A"], ["--out"]),
        (["simulate", "--out", "x.csv", "--seed", "-1"], ["--seed", "at least 0"]),
        (["simulate", "--out", "x.csv", "--noise", "inf"], ["noise", "must lie in [0, 10]"]),
        (["simulate", "--out", "x.csv", "--noise", "1e308"], ["noise", "must lie in [0, 10]"]),
        (["simulate", "--out", "x.csv", "--seed", str(2**64)], ["--seed", "at most 2^63 - 1"]),
        (["simulate", "--out", "x.csv", "--sensor-highpass-hz", "-1"], ["--sensor-highpass-hz"]),
        (["simulate", "--out", "x.csv", "--sensor-highpass-hz", "x"], ["--sensor-highpass-hz"]),
        (["simulate", "--out", "x.csv", "--pothole", "30/x"], ["--pothole", "'30/x'"]),
        (
            ["dataset", "--out", "x.npz", "--seed", "1", "--episodes", "2", "--realistic-effects"],
            ["--realistic-effects goes with --reference-drives"],
        ),
        (["simulate", "--out", "x.csv", "--pothole", "30/0"], ["--pothole", "depth_m"]),
        (["simulate", "--out", "x.csv", "--rebound-ratio", "5"], ["rebound_ratio"]),
        (["simulate", "--out", "x.csv", "--sensor-positions", "fl=0/0"], ["no position for fr"]),
        (
            ["simulate", "--out", "x.csv", "--sensor-positions", "fl=0/.7,fr=0/.7,rl=0/.7,rr=0/.7"],
            ["one line"],
        ),
        (
            [
                "dataset",
                "--out",
                "x.npz",
                "--seed",
                "1",
                "--episodes",
                "2",
                "--sensor-highpass-hz",
                "150",
            ],
            ["--sensor-highpass-hz 150", "below half the sample rate (--fs 200: 100 Hz)"],
        ),
        (
            ["dataset", "--out", "x.npz", "--seed", "1", "--episodes", "99999999999"],
            ["episodes", "10,000,000"],
        ),
        (
            ["dataset", "--out", "x.npz", "--seed", "1", "--episodes", "2", "--duration-s", "14"],
            ["duration_s = 14 s is too short for SSI features (at least 14.6 s)"],
        ),
        (["simulate", "--out", "."], ["--out", "is a folder"]),
        (["launch"], ["launch"]),
    ],
)
def test_bad_arguments_give_one_line_errors(cli, tmp_path, args, fragments):
    result = cli("-m", "generator", *args, cwd=tmp_path)
    assert_one_line_error(result, *fragments)
    assert not (tmp_path / "x.csv").exists()


def test_a_reader_that_goes_away_ends_the_output_quietly():
    read, write = os.pipe()
    os.close(read)  # as `| head` does once it has its lines
    try:
        result = subprocess.run(
            [sys.executable, "-m", "generator", "modes", "--json"],
            cwd=Path(__file__).parents[1],
            stdout=write,
            stderr=subprocess.PIPE,
            text=True,
            timeout=120,
        )
    finally:
        os.close(write)
    assert result.returncode == 1
    assert result.stderr == ""
