"""The round trip the README shows: default training, a simulated CSV, a diagnosis.

This trains with ``python train.py``'s built-in defaults (8,000 training, 1,000
validation and 3,000 healthy calibration drives, about 4 minutes on 2 cores), so
it is the slowest test; it is what issue 6 asks:
a drive written by ``python -m generator simulate --deflate rl=35`` is
predicted as rl with a deflation within 10 percentage points.
"""

import json

import pytest
from conftest import run_cli


@pytest.mark.parametrize("seed", ["0"])
def test_default_model_diagnoses_a_simulated_rl35_drive(tmp_path, seed):
    trained = run_cli(
        "train.py",
        "--out-dir",
        str(tmp_path / "runs"),
        "--cache-dir",
        str(tmp_path / "cache"),
        timeout=900,
    )
    assert trained.returncode == 0, trained.stderr[-2000:]
    drive = tmp_path / "drive.csv"
    simulate = ("simulate", "--deflate", "rl=35", "--duration-s", "120", "--noise", "0.01")
    made = run_cli("-m", "generator", *simulate, "--seed", seed, "--out", str(drive))
    assert made.returncode == 0, made.stderr
    model = tmp_path / "runs" / "default" / "model.pt"
    result = run_cli("evaluate.py", "--model", str(model), "--csv", str(drive), "--json")
    assert result.returncode == 0, result.stderr
    (verdict,) = json.loads(result.stdout)
    assert verdict["error"] is None
    assert verdict["wheel"] == "rl"
    assert abs(verdict["deflation_pct"] - 35.0) <= 10.0
