"""The round trip the README shows: train, simulate a CSV, diagnose it.

``train.py`` runs as a real process on a reduced configuration
(``conftest.REDUCED``: about a fifth of the default drives), so the test takes a
minute or two, not five; the
full-size run and its timing are ``benchmarks/train_default.py``. A drive
written by ``python -m generator simulate --deflate rl=35`` must come out as rl,
with a deflation within 10 percentage points.
"""

import json

import pytest
from conftest import run_cli


@pytest.mark.parametrize("seed", ["0"])
def test_trained_model_diagnoses_a_simulated_rl35_drive(reduced_run, tmp_path, seed):
    drive = tmp_path / "drive.csv"
    simulate = ("simulate", "--deflate", "rl=35", "--duration-s", "120", "--noise", "0.01")
    made = run_cli("-m", "generator", *simulate, "--seed", seed, "--out", str(drive))
    assert made.returncode == 0, made.stderr
    model = str(reduced_run / "model.pt")
    result = run_cli("evaluate.py", "--model", model, "--csv", str(drive), "--json")
    assert result.returncode == 0, result.stderr
    (verdict,) = json.loads(result.stdout)
    assert verdict["error"] is None
    assert verdict["wheel"] == "rl"
    assert abs(verdict["deflation_pct"] - 35.0) <= 10.0
