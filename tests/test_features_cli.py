"""``python -m features ssi``: the modal table, JSON and plots of a recording."""

import json

import pytest
from conftest import assert_one_line_error

from features.analysis import analyse
from features.recording import Recording, read_recording, write_recording
from generator import presets, simulate_drive


def _drive(tmp_path, seconds=60.0, fs_hz=200.0, name="drive.csv"):
    drive = simulate_drive(presets.paper(), duration_s=seconds, fs_hz=fs_hz, noise=0.01, seed=3)
    path = tmp_path / name
    write_recording(Recording(acc=drive.acc, fs_hz=fs_hz), path)
    return path


def test_json_output_and_plots(cli, tmp_path):
    path = _drive(tmp_path)
    plots = tmp_path / "plots"
    result = cli("-m", "features", "ssi", str(path), "--json", "--plot-dir", str(plots))
    assert result.returncode == 0, result.stderr
    assert "resampled" not in result.stderr  # 200 Hz suits every band
    out = json.loads(result.stdout)
    assert out["fs"] == 200.0 and out["duration_s"] == 60.0
    freqs = [m["f_hz"] for m in out["modes"]]
    assert freqs == sorted(freqs) and len(freqs) >= 3
    labels = {m["label"] for m in out["modes"]}
    assert {"bounce", "pitch"} <= labels
    for mode in out["modes"]:
        assert set(mode["shape"]) == {"fl", "fr", "rl", "rr"}
        assert 0 < mode["zeta"] < 0.6
        # Per-mode uncertainty (jackknife): a few per cent of the frequency, at 60 s.
        assert 0 < mode["f_std_hz"] < 0.3 * mode["f_hz"] and 0 < mode["zeta_std"] < 0.5
    # The JSON carries the analysis of the file itself: the same shares in-process.
    recording = read_recording(path)
    direct = {m.label: m.energy_pct for m in analyse(recording.acc, 200.0).modes if m.label}
    for mode in out["modes"]:
        if mode["label"]:
            assert mode["energy_pct"] == direct[mode["label"]], mode["label"]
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
    assert_one_line_error(cli("-m", "features", "ssi", str(tmp_path)), "is a directory")
    huge = tmp_path / "huge.csv"
    lines = path.read_text().splitlines()
    time, *values = lines[5].split(",")
    lines[5] = ",".join([time, "1e200", *values[1:]])
    huge.write_text("\n".join(lines) + "\n")
    assert_one_line_error(cli("-m", "features", "ssi", str(huge)), "huge.csv", "--units")
    for corner in ("-1", "nan", "fast"):
        result = cli("-m", "features", "ssi", str(path), "--sensor-highpass-hz", corner)
        assert_one_line_error(result, "--sensor-highpass-hz", corner)
    result = cli("-m", "features", "ssi", str(path), "--sensor-highpass-hz", "150")
    assert_one_line_error(result, "drive.csv", "AC-coupling corner", "(0, 100) Hz")
    plot_dir_is_a_file = tmp_path / "plots"
    plot_dir_is_a_file.write_text("x")
    result = cli("-m", "features", "ssi", str(path), "--plot-dir", str(plot_dir_is_a_file))
    assert_one_line_error(result, "--plot-dir")


def test_rates_read_from_rounded_time_stamps_and_files_without_time(cli, tmp_path):
    # 300 Hz written with 12-digit time stamps reads as 300.000003 Hz; taken
    # literally it has no small resampling ratio to the bands' 10 and 200 Hz.
    path = _drive(tmp_path, 40.0, 300.0, "d300.csv")
    result = cli("-m", "features", "ssi", str(path), "--json")
    assert result.returncode == 0, result.stderr
    assert json.loads(result.stdout)["fs"] == 300.0
    # The same samples without the time column, with the rate given.
    rows = [line.split(",", 1)[1] for line in path.read_text().splitlines()]
    bare = tmp_path / "bare.csv"
    bare.write_text("\n".join(rows) + "\n")
    result = cli("-m", "features", "ssi", str(bare), "--fs", "300", "--json")
    assert result.returncode == 0, result.stderr
    assert json.loads(result.stdout)["duration_s"] == 40.0


def test_a_rate_no_band_can_use_is_resampled_to_200_hz_with_a_warning(cli, tmp_path):
    # 333.3 Hz is no ratio of small integers of the bands' 10 and 200 Hz; the record is
    # resampled (2000/3333, as evaluate.py --csv does) and analysed like a 200 Hz one.
    path = _drive(tmp_path, 60.0, 333.3, "daq.csv")
    result = cli("-m", "features", "ssi", str(path), "--json")
    assert result.returncode == 0, result.stderr
    assert "resampled from 333.3 Hz to 200 Hz" in result.stderr
    out = json.loads(result.stdout)
    assert out["fs"] == pytest.approx(333.3)
    assert {"bounce", "wheel_fl", "wheel_rl"} <= {m["label"] for m in out["modes"]}
