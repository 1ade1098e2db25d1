"""Experimental CSV recordings: accepted variants, refused files, fuzzing, the CLI."""

import gzip
import json
from types import SimpleNamespace

import numpy as np
import pytest
import torch
from conftest import assert_one_line_error, run_cli, run_in_process
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from features.errors import RecordingError
from features.recording import Recording, read_recording, write_recording
from features.vector import SCHEMA
from generator import SensorSpec, presets, simulate_drive, simulate_drives
from generator.dataset import DatasetConfig, generate
from models.checkpoint import save_checkpoint
from models.classifier import TyreFaultClassifier
from models.diagnosis import gain_warnings, majority, missing_modes, windows


@pytest.fixture(scope="module")
def model_path(tmp_path_factory):
    folder = tmp_path_factory.mktemp("csvmodel")
    data = generate(DatasetConfig(episodes=60, seed=21, duration_s=40.0), workers=2)
    y = np.column_stack([data["label"], data["deflation_pct"]])
    model = TyreFaultClassifier(max_epochs=10, seed=0).fit(data["features"], y)
    save_checkpoint(model, folder / "model.pt", config={"duration_s": 40.0, "fs": 200.0})
    from models.baseline import ThresholdBaseline

    ThresholdBaseline().fit(data["features"], y).save(folder / "baseline.json")
    return folder / "model.pt"


@pytest.fixture(scope="module")
def clean(tmp_path_factory):
    folder = tmp_path_factory.mktemp("csv")
    drive = simulate_drive(presets.paper().with_deflation(fr=30), duration_s=45, noise=0.01, seed=2)
    path = folder / "clean.csv"
    write_recording(Recording(acc=drive.acc, fs_hz=200.0), path)
    return path


def _predict(model_path, *files, extra=()):
    """``evaluate.py --csv FILES --json`` in this process; refusals are checked in a
    real one (:func:`run_cli`)."""
    result = run_in_process(
        "evaluate.py", "--model", str(model_path), "--csv", *map(str, files), "--json", *extra
    )
    return result, json.loads(result.stdout) if result.stdout.strip() else None


def _rows(path):
    lines = path.read_text().splitlines()
    return lines[0].split(","), [line.split(",") for line in lines[1:]]


def _write(path, header, rows, sep="\n"):
    path.write_text(sep.join([",".join(header), *(",".join(r) for r in rows)]) + sep)
    return path


def test_accepted_variants_predict_like_the_clean_file(model_path, clean, tmp_path):
    header, rows = _rows(clean)
    order = [0, 4, 2, 3, 1]
    variants = {
        "crlf_bom.csv": None,
        "reordered.csv": None,
        "extra.csv": None,
        "gz.csv.gz": None,
        "g.csv": None,
    }
    (tmp_path / "crlf_bom.csv").write_bytes(
        b"\xef\xbb\xbf" + clean.read_bytes().replace(b"\n", b"\r\n") + b"\r\n"
    )
    _write(
        tmp_path / "reordered.csv",
        [header[k].upper() for k in order],
        [[r[k] for k in order] for r in rows],
    )
    _write(tmp_path / "extra.csv", [*header, "speed"], [[*r, "40"] for r in rows])
    (tmp_path / "gz.csv.gz").write_bytes(gzip.compress(clean.read_bytes()))
    _write(
        tmp_path / "g.csv",
        header,
        [[r[0], *(repr(float(v) / 9.80665) for v in r[1:])] for r in rows],
    )
    result, ref = _predict(model_path, clean)
    assert result.returncode == 0, result.stderr
    for name in variants:
        extra = ("--units", "g") if name == "g.csv" else ()
        result, out = _predict(model_path, tmp_path / name, extra=extra)
        assert result.returncode == 0, (name, result.stderr)
        # Byte-level variants carry the same numbers; g carries them rounded differently
        # (1e-16 relative), which may move SSI poles by as much.
        tol = (0.5, 0.02) if name == "g.csv" else (1e-9, 1e-9)
        assert out[0]["wheel"] == ref[0]["wheel"], name
        assert out[0]["deflation_pct"] == pytest.approx(ref[0]["deflation_pct"], abs=tol[0]), name
        for c, p in ref[0]["probabilities"].items():
            assert out[0]["probabilities"][c] == pytest.approx(p, abs=tol[1]), name
    _, out = _predict(model_path, tmp_path / "extra.csv")
    assert any("ignored columns: speed" in w for w in out[0]["warnings"])


def test_no_time_column_needs_fs_and_other_rates_are_resampled(model_path, clean, tmp_path):
    header, rows = _rows(clean)
    no_time = _write(tmp_path / "notime.csv", header[1:], [r[1:] for r in rows])
    result, _ = _predict(model_path, no_time)
    assert result.returncode != 0
    result, out = _predict(model_path, no_time, extra=("--fs", "200"))
    assert result.returncode == 0 and out[0]["error"] is None
    drive = simulate_drive(presets.paper(), duration_s=45, fs_hz=256.0, noise=0.01, seed=3)
    write_recording(Recording(acc=drive.acc, fs_hz=256.0), tmp_path / "fs256.csv")
    result, out = _predict(model_path, tmp_path / "fs256.csv")
    assert result.returncode == 0, result.stderr
    assert any("resampled from 256 Hz" in w for w in out[0]["warnings"])


def test_jitter_within_one_percent_is_resampled_with_a_warning(clean, tmp_path):
    header, rows = _rows(clean)
    rng = np.random.default_rng(0)
    jittered = [
        [repr(float(r[0]) + (rng.uniform(-2e-5, 2e-5) if k else 0)), *r[1:]]
        for k, r in enumerate(rows)
    ]
    rec = read_recording(_write(tmp_path / "jitter.csv", header, jittered))
    assert any("jitter" in w for w in rec.warnings)
    np.testing.assert_allclose(rec.fs_hz, 200.0, rtol=1e-4)


def test_millisecond_stamps_of_300_hz_are_a_uniform_grid_and_a_gap_in_them_is_found(tmp_path):
    # 300 Hz stamped in milliseconds: steps of 3 and 4 ms, every stamp within 1 ms of the
    # grid. The samples are uniform; interpolating at the rounded stamps would distort them.
    drive = simulate_drive(presets.paper(), duration_s=30, fs_hz=300.0, noise=0.01, seed=4)
    t = np.arange(drive.acc.shape[0]) / 300.0
    rows = [[f"{tk:.3f}", *map(repr, a)] for tk, a in zip(t, drive.acc.tolist(), strict=True)]
    header = ["time", "fl", "fr", "rl", "rr"]
    rec = read_recording(_write(tmp_path / "ms.csv", header, rows))
    assert rec.fs_hz == 300.0 and rec.warnings == ()
    np.testing.assert_array_equal(rec.acc, drive.acc)
    with pytest.raises(RecordingError, match=r"line 1001: time step 0\.006 s"):
        read_recording(_write(tmp_path / "gap.csv", header, rows[:999] + rows[1000:]))


def test_a_daq_rate_is_resampled_by_its_exact_ratio():
    # 204.8 kHz to 200 Hz is 1/1024; a denominator limited to 1000 made it 1/1000 (a
    # 10 Hz tone came out at 9.77 Hz). Rates no ratio of small integers reaches are refused.
    from features.recording import resample

    fs = 204_800.0
    t = np.arange(int(2 * fs)) / fs
    tone = Recording(acc=np.column_stack([np.sin(2 * np.pi * 10.0 * t)] * 4), fs_hz=fs)
    out = resample(tone, 200.0)
    assert out.shape == (400, 4)
    # In phase; the amplitude within the default polyphase filter's pass-band ripple.
    np.testing.assert_allclose(
        out[50:350, 0], np.sin(2 * np.pi * 10.0 * np.arange(50, 350) / 200), atol=3e-3
    )
    with pytest.raises(RecordingError, match="cannot resample 5e\\+07 Hz"):
        resample(Recording(acc=tone.acc, fs_hz=5e7, source="fast.csv"), 200.0)


def test_a_jittered_grid_spans_the_record_and_holds_no_sample(tmp_path):
    # Steps of 5.00, 5.03, 5.03 ms: the median step (5.03) exceeds the mean (5.02),
    # so a grid at the median step would run past the last time stamp.
    steps = np.resize([0.005, 0.00503, 0.00503], 5999)
    t = np.concatenate([[0.0], np.cumsum(steps)])
    acc = np.sin(2 * np.pi * 3.0 * t)[:, None] * [1.0, 0.9, 0.8, 0.7]
    rows = [[repr(float(v)) for v in (tk, *a)] for tk, a in zip(t, acc, strict=True)]
    rec = read_recording(_write(tmp_path / "clock.csv", ["time", "fl", "fr", "rl", "rr"], rows))
    assert any("jitter" in w for w in rec.warnings)
    np.testing.assert_allclose(rec.fs_hz, 5999 / t[-1])
    np.testing.assert_allclose(rec.acc[-1], acc[-1], atol=1e-12)
    assert not np.allclose(rec.acc[-2], rec.acc[-1])


REFUSED = [
    (lambda h, r: (h, r[:100] + r[140:]), "line 102: time step"),
    (lambda h, r: (h, [*r[:50], r[49], *r[50:]]), "line 52: time 0.245 s is duplicated"),
    (
        lambda h, r: (h, [*r[:10], [r[10][0], "nan", *r[10][2:]], *r[11:]]),
        "line 12, column 'fl'",
    ),
    (
        lambda h, r: (h, [*r[:10], [r[10][0], r[10][1], "inf", *r[10][3:]], *r[11:]]),
        "column 'fr'",
    ),
    (
        lambda h, r: (h, [*r[:7], [r[7][0], "abc", *r[7][2:]], *r[8:]]),
        "line 9, column 'fl': 'abc'",
    ),
    (lambda h, r: (h[:4], [x[:4] for x in r]), "missing channel column 'rr'"),
    (lambda h, r: (h, [[x[0], x[1], x[2], "0", x[4]] for x in r]), "column 'rl' is all zero"),
    (lambda h, r: (h, [[x[0], x[1], x[2], x[3], "0.5"] for x in r]), "column 'rr' is constant"),
    (lambda h, r: (h, r[:2000]), "SSI needs at least 28 s"),
    (
        lambda h, r: (h, [[repr(float(x[0]) * 5), *x[1:]] for x in r]),
        "too low for the wheel-hop",
    ),
    (lambda h, r: (h, [*r[:5], r[5][:3], *r[6:]]), "line 7: 3 fields"),
    (  # "#" is no comment marker: a note in a cell is not a number
        lambda h, r: (h, [*r[:7], [r[7][0], r[7][1] + " # note", *r[7][2:]], *r[8:]]),
        "line 9, column 'fl'",
    ),
    (  # Python's float() reads digit-group underscores, numpy's parser does not
        lambda h, r: (h, [*r[:7], [r[7][0], r[7][1], "1_000", *r[7][3:]], *r[8:]]),
        "line 9, column 'fr': '1_000'",
    ),
]
"""Mutations of the clean file's header and rows, and what the refusal must say."""


@pytest.fixture(scope="module")
def refused(model_path, clean, tmp_path_factory):
    """Every :data:`REFUSED` file, given to one ``evaluate.py --csv`` process."""
    folder = tmp_path_factory.mktemp("refused")
    header, rows = _rows(clean)
    files = [
        _write(folder / f"bad_{k:02d}.csv", *mutate(header, rows))
        for k, (mutate, _) in enumerate(REFUSED)
    ]
    before = [f.read_bytes() for f in files]
    result = run_cli("evaluate.py", "--model", str(model_path), "--csv", *map(str, files))
    return files, before, result


@pytest.mark.parametrize("case", range(len(REFUSED)), ids=[m for _, m in REFUSED])
def test_refused_files_name_the_problem(refused, case):
    files, before, result = refused
    assert result.returncode != 0
    assert "Traceback" not in result.stderr
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(lines) == len(files), result.stderr  # one line per file, nothing else
    (line,) = [line for line in lines if files[case].name in line]
    assert REFUSED[case][1] in line, line
    assert line.count(files[case].name) == 1  # named once
    assert files[case].read_bytes() == before[case]  # inputs are never modified


def test_one_bad_file_does_not_stop_the_others(model_path, clean, tmp_path):
    missing = tmp_path / "missing.csv"
    result, out = _predict(model_path, clean, missing)
    assert result.returncode != 0
    assert out[0]["error"] is None and out[0]["wheel"] in ("none", "fl", "fr", "rl", "rr")
    assert "no such file" in out[1]["error"]
    for key in ("file", "wheel", "deflation_pct", "probabilities", "modes", "warnings", "error"):
        assert key in out[0]


def test_bad_options_name_the_option_and_a_model_alone_is_enough(model_path, clean, tmp_path):
    for scale in ("fl=0", "rr=nan"):
        result = run_in_process(
            "evaluate.py", "--model", str(model_path), "--csv", str(clean), "--scale", scale
        )
        assert_one_line_error(result, "--scale")
    options = ("--csv", str(clean), "--fs", "-5")
    result = run_in_process("evaluate.py", "--model", str(model_path), *options)
    assert_one_line_error(result, "--fs")
    # The classifier needs no baseline.json beside it (only --baseline does).
    alone = tmp_path / "alone"
    alone.mkdir()
    (alone / "model.pt").write_bytes(model_path.read_bytes())
    result, out = _predict(alone / "model.pt", clean)
    assert result.returncode == 0, result.stderr
    assert out[0]["error"] is None
    result = run_cli(
        "evaluate.py", "--model", str(alone / "model.pt"), "--csv", str(clean), "--baseline"
    )
    assert_one_line_error(result, "baseline.json")


def test_implausible_magnitude_warns_about_units(clean, tmp_path):
    header, rows = _rows(clean)
    mm = _write(
        tmp_path / "mm.csv", header, [[r[0], *(repr(float(v) * 1000) for v in r[1:])] for r in rows]
    )
    assert any("mm/s^2" in w for w in read_recording(mm).warnings)
    assert any(
        "--units g" in w
        for w in read_recording(mm, scale={"fl": 1e-6, "fr": 1e-6, "rl": 1e-6, "rr": 1e-6}).warnings
    )


def test_sensor_gain_and_channel_order_problems_are_reported(model_path, clean, tmp_path):
    header, rows = _rows(clean)
    rl = header.index("rl")
    hot = [[*r[:rl], repr(float(r[rl]) * 1.25), *r[rl + 1 :]] for r in rows]
    _, [verdict] = _predict(model_path, _write(tmp_path / "hot.csv", header, hot))
    assert any("sensor rl reads +25 %" in w and "rigid-body" in w for w in verdict["warnings"])
    swapped = [h.replace("fl", "tmp").replace("fr", "fl").replace("tmp", "fr") for h in header]
    _, [verdict] = _predict(model_path, _write(tmp_path / "swapped.csv", swapped, rows))
    assert any("check the channel order and signs" in w for w in verdict["warnings"])
    _, [verdict] = _predict(model_path, clean)
    assert not any("rigid" in w for w in verdict["warnings"])


def test_a_window_missing_half_the_usual_modes_is_out_of_distribution():
    found = [k for k, name in enumerate(SCHEMA.names) if name.endswith(".found")]
    mean = np.zeros(len(SCHEMA.names))
    mean[found] = 0.95  # every mode found in 95 % of the training drives
    model = SimpleNamespace(standardiser_=SimpleNamespace(mean_=mean))
    row = np.zeros(len(SCHEMA.names))
    row[found] = 1.0
    assert missing_modes(model, row) == []
    row[found[:2]] = 0.0  # two missing: normal
    assert missing_modes(model, row) == []
    row[found] = 0.0  # nothing a car has
    assert missing_modes(model, row) == [SCHEMA.names[k].removesuffix(".found") for k in found]


def test_a_record_without_a_cars_modes_is_flagged(model_path, tmp_path):
    # Four isolated impulses, one per channel: SSI finds none of the modes a car has.
    acc = np.zeros((8000, 4))
    acc[[1000, 3000, 5000, 7000], [0, 1, 2, 3]] = 1.0
    write_recording(Recording(acc=acc, fs_hz=200.0), tmp_path / "spikes.csv")
    result, out = _predict(model_path, tmp_path / "spikes.csv")
    assert result.returncode == 0, result.stderr
    assert out[0]["out_of_distribution"]
    assert any("mode(s) that the training drives had are missing" in w for w in out[0]["warnings"])


def test_a_sensor_is_judged_against_the_other_three():
    # Gains are estimated relative to the geometric mean of all four: one sensor 12 %
    # hot shows as 1.12^(3/4) = +8.9 % there, but is 12 % off against the others.
    gains = np.array([1.12, 1.0, 1.0, 1.0]) / 1.12**0.25
    assert gain_warnings([gains])[0].startswith("sensor fl reads +12 % against the others")
    assert gain_warnings([np.array([1.05, 1.0, 1.0, 1.0]) / 1.05**0.25]) == []


def test_long_record_is_analysed_in_windows(model_path, tmp_path):
    drive = simulate_drive(presets.paper(), duration_s=130, noise=0.01, seed=4)
    write_recording(Recording(acc=drive.acc, fs_hz=200.0), tmp_path / "long.csv")
    result, out = _predict(model_path, tmp_path / "long.csv")
    assert result.returncode == 0, result.stderr
    assert out[0]["windows"] == 4  # 40 s windows over 130 s: the last 10 s are not dropped
    assert set(out[0]["spread"]) == {"agreeing_windows", "deflation_std_pct", "probability_std"}


@pytest.mark.parametrize("n_samples", [7000, 8000, 8001, 15999, 16000, 26000, 31999])
def test_windows_cover_the_whole_record(n_samples):
    acc = np.arange(n_samples, dtype=float)[:, None] * np.ones(4)
    parts = windows(acc, 200.0, 40.0)  # 8000 samples per window
    if n_samples <= 8000:
        assert len(parts) == 1 and parts[0].shape[0] == n_samples
        return
    assert len(parts) == -(-n_samples // 8000)
    assert all(p.shape == (8000, 4) for p in parts)
    covered = np.unique(np.concatenate([p[:, 0] for p in parts]))
    np.testing.assert_array_equal(covered, np.arange(n_samples))


def test_baseline_can_be_asked_for(model_path, clean):
    result, out = _predict(model_path, clean, extra=("--baseline",))
    assert result.returncode == 0, result.stderr
    assert out[0]["wheel"] in ("none", "fl", "fr", "rl", "rr")


_CELL = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.text(alphabet="0123456789.-eE+ nai,", max_size=6),
    st.just(""),
)


@settings(
    max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    header=st.lists(
        st.sampled_from(["time", "fl", "fr", "rl", "rr", "x", "TIME", "Fl", ""]),
        min_size=0,
        max_size=7,
    ),
    rows=st.lists(st.lists(_CELL, min_size=0, max_size=7), min_size=0, max_size=30),
    newline=st.sampled_from(["\n", "\r\n"]),
    bom=st.booleans(),
)
def test_reader_never_fails_with_a_foreign_exception(tmp_path, header, rows, newline, bom):
    text = newline.join([",".join(header), *(",".join(r) for r in rows)])
    path = tmp_path / "fuzz.csv"
    path.write_bytes((b"\xef\xbb\xbf" if bom else b"") + text.encode())
    try:
        rec = read_recording(path, fs_hz=200.0)
    except RecordingError:
        return
    assert rec.acc.ndim == 2 and rec.acc.shape[1] == 4 and np.all(np.isfinite(rec.acc))


def test_reader_rejects_random_bytes(tmp_path):
    rng = np.random.default_rng(1)
    for k in range(20):
        path = tmp_path / f"b{k}.csv"
        path.write_bytes(rng.integers(0, 256, 200, dtype=np.uint8).tobytes())
        with pytest.raises(RecordingError):
            read_recording(path)


def test_verdict_follows_the_predictors_rule_not_the_most_probable_class():
    # A window whose most probable class is fl (0.5) but whose 1 - p(none) stays
    # below the alarm threshold is diagnosed "none" by predict(): so is the record.
    proba = np.array([[0.3, 0.5, 0.1, 0.05, 0.05]])
    assert majority(np.array([0]), proba) == 0
    two = np.array([[0.1, 0.6, 0.3, 0.0, 0.0], [0.1, 0.3, 0.5, 0.1, 0.0]])
    assert majority(np.array([1, 2]), two) == 1  # a tie: fl has the larger mean
    assert majority(np.array([2, 2, 1]), np.vstack([two, two[:1]])) == 2


def test_ac_coupled_sensors_are_divided_out_with_their_corner(model_path, clean, tmp_path):
    # The clean drive again, measured by 0.5 Hz AC-coupled sensors. The coupling takes
    # about 2 points off the bounce's energy share (the paper's fault signal); with the
    # sensors' corner given, the share is the flat sensors' within 0.2 points (the
    # correction leaves 0.5 % of the RMS, below 0.2 Hz: test_recording.py).
    drive = simulate_drive(
        presets.paper().with_deflation(fr=30), duration_s=45, noise=0.01, highpass_hz=0.5, seed=2
    )
    coupled = tmp_path / "coupled.csv"
    write_recording(Recording(acc=drive.acc, fs_hz=200.0), coupled)

    def bounce_share(path, extra=()):
        result, out = _predict(model_path, path, extra=extra)
        assert result.returncode == 0, result.stderr
        return next(m["energy_pct"] for m in out[0]["modes"] if m["label"] == "bounce")

    flat = bounce_share(clean)
    assert bounce_share(coupled) < flat - 1.0
    assert bounce_share(coupled, ("--sensor-highpass-hz", "0.5")) == pytest.approx(flat, abs=0.2)


def test_dividing_out_the_coupling_for_a_model_trained_on_coupled_sensors_warns(
    model_path, clean, tmp_path
):
    payload = torch.load(model_path, weights_only=False)
    payload["config"]["train_meta"] = {"ranges": {"sensor_highpass_hz": 0.5}}
    coupled_model = tmp_path / "coupled.pt"
    torch.save(payload, coupled_model)
    _, out = _predict(coupled_model, clean, extra=("--sensor-highpass-hz", "0.5"))
    assert any("trained on sensors AC-coupled at 0.5 Hz" in w for w in out[0]["warnings"])
    _, out = _predict(coupled_model, clean)
    assert not any("AC-coupled" in w for w in out[0]["warnings"])


def test_csv_only_options_given_with_a_dataset_are_named_as_ignored(tmp_path, capsys):
    import evaluate

    argv = ["--model", str(tmp_path / "m.pt"), "--data", str(tmp_path / "d.npz")]
    argv += ["--report", str(tmp_path / "report"), "--units", "g", "--sensor-highpass-hz", "0.5"]
    evaluate.parse_args(argv)
    err = capsys.readouterr().err
    assert "--units, --sensor-highpass-hz apply to --csv files only; ignored" in err
    evaluate.parse_args(argv[:6])
    assert "ignored" not in capsys.readouterr().err


def test_diagnosis_is_a_library_function_that_returns_and_prints_nothing(
    model_path, clean, tmp_path, capsys
):
    from models.checkpoint import load_checkpoint
    from models.diagnosis import diagnose_files

    model = load_checkpoint(model_path)
    results = diagnose_files([clean, tmp_path / "missing.csv"], model, model, units="m/s2")
    assert capsys.readouterr() == ("", "")
    assert [r["file"] for r in results] == [str(clean), str(tmp_path / "missing.csv")]
    assert results[0]["error"] is None and results[0]["wheel"] in ("none", "fl", "fr", "rl", "rr")
    assert "no such file" in results[1]["error"] and results[1]["wheel"] is None
    _, cli_json = _predict(model_path, clean)
    assert cli_json[0] == results[0]


def test_stamps_jittered_by_one_percent_of_a_step_are_accepted(clean, tmp_path):
    # Each stamp within +-1 % of a step of the grid: neighbours can then differ by up to
    # 2 % of a step, which a check of the steps alone refused. 1.5 % off the grid is not
    # uniform sampling.
    header, rows = _rows(clean)
    signs = np.resize([0.0099, -0.0099], len(rows))
    shifted = [[repr(0.005 * (k + float(signs[k]))), *r[1:]] for k, r in enumerate(rows)]
    rec = read_recording(_write(tmp_path / "jitter1.csv", header, shifted))
    assert any("jitter" in w for w in rec.warnings)
    np.testing.assert_allclose(rec.fs_hz, 200.0, rtol=1e-4)
    worse = [list(r) for r in shifted]
    worse[500][0] = repr(0.005 * (500 + 0.015))
    with pytest.raises(RecordingError, match=r"line 502: time .*within 1 % of a step"):
        read_recording(_write(tmp_path / "jitter2.csv", header, worse))
    # A clock that wanders 2 % of a step off the grid and back, in steps no check of
    # neighbours would see.
    wander = 0.02 * np.interp(np.arange(len(rows)), [0, 1000, 1100, 1200], [0, 0, 1, 0])
    drifting = [[repr(0.005 * (k + float(wander[k]))), *r[1:]] for k, r in enumerate(rows)]
    with pytest.raises(RecordingError, match=r"line 1102: time .* off the uniform grid"):
        read_recording(_write(tmp_path / "jitter3.csv", header, drifting))


def test_rfc4180_quoted_fields_and_a_quoted_header_are_read(clean, tmp_path):
    header, rows = _rows(clean)
    quoted = [f'"{h}"' for h in header] + ['"note, free text"']
    body = [
        [f'"{v}"' if k % 2 else v for k, v in enumerate(r)] + ['"left lane, ""wet"""'] for r in rows
    ]
    rec = read_recording(_write(tmp_path / "quoted.csv", quoted, body))
    np.testing.assert_array_equal(rec.acc, read_recording(clean).acc)
    assert rec.warnings == ("ignored columns: note; free text",)


def test_sensor_positions_on_the_command_line_take_the_warning_away(model_path, tmp_path):
    # Sensors 0.2-0.35 m inboard of the wheels and 0.1-0.25 m off the axles: read as if
    # on the corners, the rigid-body constraint fails (gain warning); with their positions,
    # not. (A layout symmetric left to right with equal offsets per axle keeps the corners'
    # constraint, and no record can tell its positions: docs/simulator.md.)
    dx, dy = (0.1, 0.15, -0.2, -0.25), (0.3, 0.35, 0.25, 0.2)
    sensors = SensorSpec(noise=0.01, dx_m=dx, dy_m=dy)
    drive = simulate_drives(presets.paper(), 1, sensors=sensors, duration_s=45, seed=4)[0]
    path = tmp_path / "inboard.csv"
    write_recording(Recording(acc=drive.acc, fs_hz=200.0), path)
    _, [blind] = _predict(model_path, path)
    assert any("rigid-body" in w for w in blind["warnings"]), blind["warnings"]
    where = "fl=0.1/0.3,fr=0.15/0.35,rl=-0.2/0.25,rr=-0.25/0.2"
    result, [placed] = _predict(model_path, path, extra=("--sensor-positions", where))
    assert result.returncode == 0, result.stderr
    assert not any("rigid-body" in w for w in placed["warnings"]), placed["warnings"]
    for bad, problem in (
        ("fl=0.1/0.3,fr=0.1/0.3,rl=-0.2/0.3", "no position for rr"),
        ("fl=0.1,fr=0.1/0.3,rl=-0.2/0.3,rr=-0.2/0.3", "CORNER=FORWARD/INBOARD"),
        ("fl=0/0.7,fr=0/0.7,rl=0/0.7,rr=0/0.7", "one line"),
    ):
        refused = run_in_process(
            "evaluate.py", "--model", str(model_path), "--csv", str(path), "--sensor-positions", bad
        )
        assert_one_line_error(refused, problem)
