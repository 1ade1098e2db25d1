"""``python -m features ssi``: the modal table, JSON and plots of a recording."""

import json

from conftest import assert_one_line_error

from features.recording import Recording, write_recording
from generator import presets, simulate_drive


def _drive(tmp_path, seconds=60.0):
    drive = simulate_drive(presets.paper(), duration_s=seconds, noise=0.01, seed=3)
    path = tmp_path / "drive.csv"
    write_recording(Recording(acc=drive.acc, fs_hz=200.0), path)
    return path


def test_json_output_and_plots(cli, tmp_path):
    path = _drive(tmp_path)
    plots = tmp_path / "plots"
    result = cli("-m", "features", "ssi", str(path), "--json", "--plot-dir", str(plots))
    assert result.returncode == 0, result.stderr
    out = json.loads(result.stdout)
    assert out["fs"] == 200.0 and out["duration_s"] == 60.0
    freqs = [m["f_hz"] for m in out["modes"]]
    assert freqs == sorted(freqs) and len(freqs) >= 3
    labels = {m["label"] for m in out["modes"]}
    assert {"bounce", "pitch"} <= labels
    for mode in out["modes"]:
        assert set(mode["shape"]) == {"fl", "fr", "rl", "rr"}
        assert 0 < mode["zeta"] < 0.6
    total = sum(m["energy_pct"] for m in {m["f_hz"]: m for m in out["modes"]}.values())
    assert abs(total + out["energy_residual_pct"] - 100.0) < 1e-6
    for name in ("stabilization.png", "mode_shapes.png"):
        assert (plots / name).stat().st_size > 20_000


def test_table_and_data_method(cli, tmp_path):
    path = _drive(tmp_path)
    result = cli("-m", "features", "ssi", str(path), "--method", "data")
    assert result.returncode == 0, result.stderr
    assert "bounce" in result.stdout and "residual" in result.stdout


def test_bad_input_is_one_line(cli, tmp_path):
    assert_one_line_error(cli("-m", "features", "ssi", str(tmp_path / "none.csv")), "no such file")
    short = _drive(tmp_path, seconds=10.0)
    assert_one_line_error(cli("-m", "features", "ssi", str(short)), "SSI needs at least 28 s")
    path = _drive(tmp_path)
    assert_one_line_error(cli("-m", "features", "ssi", str(path), "--method", "pca"), "--method")
