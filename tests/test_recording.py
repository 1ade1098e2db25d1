"""Reading and writing the recording format."""

import gzip
from pathlib import Path

import numpy as np
import pytest

from features.analysis import analyse
from features.errors import RecordingError
from features.identify import min_duration_s
from features.preprocess import DEFAULT_BANDS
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
        _recording(n=5000).validate()  # 25 s: the body band's 8 block rows need 27.2 s
    with pytest.raises(RecordingError, match="too low for the wheel-hop band"):
        _recording(n=2000, fs=40.0).validate()
    with pytest.raises(RecordingError, match="more than 80 Hz"):
        _recording(n=4000, fs=80.0).validate()  # 50 s, but no room for the 40 Hz content


def test_the_shortest_accepted_record_can_be_analysed():
    # MIN_DURATION_S must cover every default band, or a record passes the
    # loader and then fails in SSI.
    needed = max(min_duration_s(band, 4) for band in DEFAULT_BANDS)
    assert needed <= MIN_DURATION_S < needed + 1.0
    drive = simulate_drive(presets.paper(), duration_s=MIN_DURATION_S, noise=0.01, seed=3)
    rec = Recording(acc=drive.acc, fs_hz=drive.fs_hz).validate()
    assert analyse(rec.acc, rec.fs_hz).axle is not None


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
