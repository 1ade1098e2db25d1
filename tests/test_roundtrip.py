"""The round trip the README shows: train, simulate a CSV, diagnose it.

``train.py`` runs as a real process on a reduced configuration (:data:`REDUCED`:
about a sixth of the default drives), so the test takes a minute, not five; the
full-size run and its timing are ``benchmarks/train_default.py``. A drive
written by ``python -m generator simulate --deflate rl=35`` must come out as rl,
with a deflation within 10 percentage points.
"""

import json

import pytest
from conftest import run_cli

REDUCED = ("--train-episodes", "1500", "--val-episodes", "300", "--calibration-episodes", "500")
"""train.py's options for the reduced round trip (drives of each default split)."""


@pytest.fixture(scope="module")
def reduced_model(tmp_path_factory):
    folder = tmp_path_factory.mktemp("roundtrip")
    trained = run_cli(
        "train.py",
        *REDUCED,
        "--out-dir",
        str(folder / "runs"),
        "--cache-dir",
        str(folder / "cache"),
        timeout=600,
    )
    assert trained.returncode == 0, trained.stderr[-2000:]
    return folder / "runs" / "default" / "model.pt"


@pytest.mark.parametrize("seed", ["0"])
def test_trained_model_diagnoses_a_simulated_rl35_drive(reduced_model, tmp_path, seed):
    drive = tmp_path / "drive.csv"
    simulate = ("simulate", "--deflate", "rl=35", "--duration-s", "120", "--noise", "0.01")
    made = run_cli("-m", "generator", *simulate, "--seed", seed, "--out", str(drive))
    assert made.returncode == 0, made.stderr
    result = run_cli("evaluate.py", "--model", str(reduced_model), "--csv", str(drive), "--json")
    assert result.returncode == 0, result.stderr
    (verdict,) = json.loads(result.stdout)
    assert verdict["error"] is None
    assert verdict["wheel"] == "rl"
    assert abs(verdict["deflation_pct"] - 35.0) <= 10.0
