"""Reading and writing the recording format."""

import gzip
import os
from pathlib import Path

import numpy as np
import pytest
from conftest import assert_one_line_error

from features.analysis import analyse
from features.errors import IdentificationError, RecordingError
from features.identify import identify, min_duration_s
from features.preprocess import BODY, DEFAULT_BANDS, ROLL, remove_trend, undo_ac_coupling
from features.recording import MIN_DURATION_S, Recording, read_recording, write_recording
from generator import presets, simulate_drive


def _recording(n=6000, fs=200.0, seed=0):
    rng = np.random.default_rng(seed)
    return Recording(acc=rng.standard_normal((n, 4)) * 0.1, fs_hz=fs)


def test_round_trip_csv_and_gzip(tmp_path):
    rec = _recording()
    for name in ("r.csv", "r.csv.gz"):
        write_recording(rec, tmp_path / name)
        back = read_recording(tmp_path / name)
        np.testing.assert_allclose(back.acc, rec.acc, rtol=1e-8)
        assert back.fs_hz == pytest.approx(rec.fs_hz)
    with gzip.open(tmp_path / "r.csv.gz", "rt") as fh:
        assert fh.readline().strip() == "time,fl,fr,rl,rr"


def test_reader_accepts_reordered_columns_bom_crlf_and_trailing_blank_lines(tmp_path):
    rec = _recording()
    write_recording(rec, tmp_path / "r.csv")
    lines = (tmp_path / "r.csv").read_text().splitlines()
    cols = [line.split(",") for line in lines]
    order = [3, 0, 4, 2, 1]  # rl, time, rr, fr, fl
    text = "\r\n".join(",".join(row[k] for k in order) for row in cols)
    text = text.replace("rl,time,rr,fr,fl", "RL,Time,RR,Fr,FL", 1)
    (tmp_path / "x.csv").write_bytes(b"\xef\xbb\xbf" + (text + "\r\n\r\n").encode())
    back = read_recording(tmp_path / "x.csv")
    np.testing.assert_allclose(back.acc, rec.acc, rtol=1e-8)


@pytest.mark.parametrize(
    ("mutate", "message"),
    [
        (lambda a: a.__setitem__((100, 2), np.nan), "non-finite value in channel rl at sample 100"),
        (lambda a: a.__setitem__((slice(None), 1), 0.3), "column .fr. is constant"),
    ],
)
def test_validation_refuses_bad_data(mutate, message):
    rec = _recording()
    acc = rec.acc.copy()
    mutate(acc)
    with pytest.raises(RecordingError, match=message):
        Recording(acc=acc, fs_hz=200.0).validate()


def test_validation_refuses_short_records_and_low_sample_rates():
    with pytest.raises(RecordingError, match="SSI needs at least 28 s"):
        _recording(n=2000).validate()
    with pytest.raises(RecordingError, match="SSI needs at least 28 s"):
        _recording(n=5000).validate()  # 25 s: the loader asks for 28 s
    with pytest.raises(RecordingError, match="too low for the wheel-hop band"):
        _recording(n=2000, fs=40.0).validate()
    with pytest.raises(RecordingError, match="more than 80 Hz"):
        _recording(n=4000, fs=80.0).validate()  # 50 s, but no room for the 40 Hz content


def test_the_shortest_accepted_record_can_be_analysed():
    # MIN_DURATION_S must cover every default band, or a record passes the
    # loader and then fails in SSI.
    assert max(min_duration_s(band, 4) for band in DEFAULT_BANDS) <= MIN_DURATION_S
    drive = simulate_drive(presets.paper(), duration_s=MIN_DURATION_S, noise=0.01, seed=3)
    rec = Recording(acc=drive.acc, fs_hz=drive.fs_hz).validate()
    assert analyse(rec.acc, rec.fs_hz).axle is not None


@pytest.mark.parametrize("band", DEFAULT_BANDS, ids=lambda band: band.title())
def test_each_band_runs_on_its_shortest_record_and_refuses_a_shorter_one(band):
    # min_duration_s counts the outputs SSI sees in the band's space (two for the
    # left-right sums and differences, three in wheel space), and identify checks
    # every band, also one that shares its pre-processed signal with another.
    needed = min_duration_s(band, 4)
    drive = simulate_drive(presets.paper(), duration_s=needed, noise=0.01, seed=3)
    assert drive.acc.shape[0] == round(needed * drive.fs_hz)
    identify(drive.acc, drive.fs_hz, bands=(band,))
    with pytest.raises(IdentificationError, match=f"needs at least {needed:.1f} s"):
        identify(drive.acc[:-20], drive.fs_hz, bands=(BODY, band) if band is ROLL else (band,))


def test_reader_refuses_missing_channel_and_bad_time(tmp_path):
    (tmp_path / "a.csv").write_text("time,fl,fr,rl\n0,1,2,3\n0.005,1,2,3\n")
    with pytest.raises(RecordingError, match=r"missing channel column .rr."):
        read_recording(tmp_path / "a.csv")
    (tmp_path / "b.csv").write_text("time,fl,fr,rl,rr\n0,1,2,3,4\n0,1,2,3,4\n")
    with pytest.raises(RecordingError, match="is duplicated"):
        read_recording(tmp_path / "b.csv")
    with pytest.raises(RecordingError, match="no such file"):
        read_recording(tmp_path / "missing.csv")


def test_an_interrupted_write_leaves_no_partial_recording(tmp_path, monkeypatch):
    real_write = Path.write_text

    def half_then_interrupt(self, data, *args, **kwargs):
        real_write(self, data[: len(data) // 2], *args, **kwargs)
        raise KeyboardInterrupt

    monkeypatch.setattr(Path, "write_text", half_then_interrupt)
    target = tmp_path / "r.csv"
    with pytest.raises(KeyboardInterrupt):
        write_recording(_recording(), target)
    assert list(tmp_path.iterdir()) == []


def test_writer_is_atomic_and_leaves_no_temporary_files(tmp_path):
    write_recording(_recording(), tmp_path / "out" / "r.csv")
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["r.csv"]


def test_writer_writes_through_a_link_and_refuses_a_pipe(tmp_path):
    # A rename onto the path would replace the link itself (leaving its target
    # stale) or a pipe or device node (as root, /dev/null) with a regular file.
    (tmp_path / "real.csv").write_text("old\n")
    (tmp_path / "link.csv").symlink_to("real.csv")
    write_recording(_recording(), tmp_path / "link.csv")
    assert (tmp_path / "link.csv").is_symlink()
    assert read_recording(tmp_path / "real.csv").acc.shape == (6000, 4)
    os.mkfifo(tmp_path / "pipe")
    with pytest.raises(OSError, match="is a pipe, socket or device"):
        write_recording(_recording(), tmp_path / "pipe")
    assert (tmp_path / "pipe").is_fifo()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["link.csv", "pipe", "real.csv"]


def test_rewriting_a_file_keeps_its_permissions_and_a_folder_is_refused(tmp_path):
    path = tmp_path / "private.csv"
    write_recording(_recording(), path)
    path.chmod(0o600)
    write_recording(_recording(), path)
    assert path.stat().st_mode & 0o777 == 0o600
    (tmp_path / "folder.csv").mkdir()
    with pytest.raises(OSError, match="is a folder, in the way of the file"):
        write_recording(_recording(), tmp_path / "folder.csv")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["folder.csv", "private.csv"]


def test_a_pipe_as_input_is_named_as_such(tmp_path):
    os.mkfifo(tmp_path / "pipe")
    with pytest.raises(RecordingError, match="is a pipe, socket or device, not a file"):
        read_recording(tmp_path / "pipe")


def test_cli_refuses_a_pipe_as_output_before_any_work(cli, tmp_path):
    os.mkfifo(tmp_path / "pipe")
    args = ("-m", "generator", "dataset", "--episodes", "2", "--seed", "1", "--out")
    assert_one_line_error(cli(*args, str(tmp_path / "pipe")), "is a pipe, socket or device")
    assert (tmp_path / "pipe").is_fifo()


def test_the_shortest_records_are_the_block_rows_arithmetic():
    # min_duration_s from its rule, written out: k0 + 2 i lags plus 4 Hankel columns per
    # row of the 2 i l-row matrix, at the band's rate (10 Hz body, 200 Hz wheel):
    # BODY 8 rows, 2 outputs: 16 + 4 * 16 * 2 = 144 samples; ROLL the same after its
    # 2 skipped lags: 146; WHEEL 24 rows, 3 outputs: 48 + 4 * 48 * 3 = 624.
    from features.preprocess import WHEEL

    assert min_duration_s(BODY, 4) == pytest.approx(14.4)
    assert min_duration_s(ROLL, 4) == pytest.approx(14.6)
    assert min_duration_s(WHEEL, 4) == pytest.approx(3.12)


def test_trend_removal_is_scipys_linear_detrend():
    from scipy.signal import detrend

    from features.preprocess import remove_trend

    rng = np.random.default_rng(1)
    t = np.arange(3000)[:, None]
    acc = rng.standard_normal((3000, 4)) + 0.01 * t * [1, -2, 3, 0.5] + [5, -1, 0, 2]
    np.testing.assert_allclose(remove_trend(acc), detrend(acc, axis=0), atol=1e-10)


@pytest.mark.parametrize("fs_hz", [200.0, 256.0, 500.0])
def test_the_wheel_bands_high_pass_is_the_butterworth_of_its_docstring(fs_hz):
    # Below the 4 Hz corner a 2 Hz tone keeps the analytic gain of the fourth-order
    # Butterworth high-pass at the band's 200 Hz, whatever the input rate.
    from scipy.signal import butter, sosfreqz

    from features.preprocess import WHEEL, band_signal

    gain = abs(sosfreqz(butter(4, 4.0, "highpass", fs=200.0, output="sos"), [2.0], fs=200.0)[1][0])
    t = np.arange(int(40 * fs_hz)) / fs_hz
    tone = np.sin(2 * np.pi * 2.0 * t)[:, None] * np.ones(4)
    out = band_signal(tone, fs_hz, WHEEL)[-2000:, 0]  # steady state
    assert np.sqrt(2 * np.mean(out**2)) == pytest.approx(gain, rel=0.02)


def test_dividing_out_the_ac_coupling_gives_back_the_flat_sensors_record(tmp_path):
    # The same drive measured by flat and by 0.5 Hz AC-coupled sensors: divided out,
    # the coupled record is the flat one up to what lies below the 0.2 Hz fade (0.45-
    # 0.53 % of the RMS on four drives; 20 % as measured). The paper's fault signal,
    # the bounce's energy share, falls from 10.0 to 7.6 % through the coupling and
    # comes back within 0.1 points (10.06 %); the bounce frequency within 0.1 %.
    flat = simulate_drive(presets.paper(), duration_s=120, noise=0.01, seed=0).acc
    coupled = simulate_drive(
        presets.paper(), duration_s=120, noise=0.01, highpass_hz=0.5, seed=0
    ).acc
    undone = undo_ac_coupling(coupled, 200.0, 0.5)
    scale = np.std(remove_trend(flat))
    assert np.std(undone - remove_trend(flat)) < 0.01 * scale
    assert np.std(remove_trend(coupled) - remove_trend(flat)) > 0.15 * scale
    bounce = [analyse(x, 200.0).by_label()["bounce"] for x in (flat, coupled, undone)]
    assert bounce[1].energy_pct < bounce[0].energy_pct - 1.5
    assert bounce[2].energy_pct == pytest.approx(bounce[0].energy_pct, abs=0.2)
    assert bounce[2].f_hz == pytest.approx(bounce[0].f_hz, rel=2e-3)
    # Reading the file with the sensors' corner does the same.
    write_recording(Recording(acc=coupled, fs_hz=200.0), tmp_path / "coupled.csv")
    read = read_recording(tmp_path / "coupled.csv", sensor_highpass_hz=0.5)
    np.testing.assert_allclose(read.acc, undone, rtol=0, atol=1e-7 * scale)


def test_ac_coupling_is_divided_out_of_offset_drifting_and_odd_length_records():
    # A record's offset and linear drift do not enter the correction (the inverse's
    # gain at low frequencies would spread them); an odd number of samples (12001)
    # comes back as long, and as close to the flat sensors' record.
    flat = simulate_drive(presets.paper(), duration_s=60.005, seed=2).acc
    coupled = simulate_drive(presets.paper(), duration_s=60.005, highpass_hz=0.5, seed=2).acc
    assert coupled.shape == (12001, 4)
    undone = undo_ac_coupling(coupled, 200.0, 0.5)
    assert undone.shape == coupled.shape
    scale = np.std(flat)
    assert np.std(undone - remove_trend(flat)) < 0.02 * scale
    t = np.arange(12001)[:, None] / 200.0
    drifting = undo_ac_coupling(coupled + 0.3 + 0.05 * t, 200.0, 0.5)
    np.testing.assert_allclose(drifting, undone, atol=1e-9 * scale)


def test_a_dead_channel_is_refused_before_the_ac_coupling_is_divided_out(tmp_path):
    # Detrended and filtered, a constant column would look like noise of 1e-33.
    acc = _recording().acc
    acc[:, 1] = 0.1
    write_recording(Recording(acc=acc, fs_hz=200.0), tmp_path / "dead.csv")
    with pytest.raises(RecordingError, match="'fr' is constant"):
        read_recording(tmp_path / "dead.csv", sensor_highpass_hz=0.5)


@pytest.mark.parametrize("corner_hz", [0.0, -0.5, 100.0, np.inf])
def test_an_ac_coupling_corner_outside_the_band_is_refused(tmp_path, corner_hz):
    with pytest.raises(IdentificationError, match="AC-coupling corner"):
        undo_ac_coupling(np.ones((2000, 4)), 200.0, corner_hz)
    if corner_hz:
        write_recording(_recording(), tmp_path / "r.csv")
        with pytest.raises(RecordingError, match=r"r\.csv: the sensors' AC-coupling corner"):
            read_recording(tmp_path / "r.csv", sensor_highpass_hz=corner_hz)
