"""The project's recording format: body-corner accelerations in a CSV file.

Format
------
Comma-separated UTF-8 text (a byte-order mark is accepted), LF or CRLF line
ends, ``.csv.gz`` read transparently. One header row with a ``time`` column in
seconds and the four body-corner channels ``fl``, ``fr``, ``rl``, ``rr`` in
m/s^2; names are case-insensitive and may come in any order, other columns are
ignored. Samples must be uniformly spaced.

Example (what ``python -m generator simulate`` writes)::

    time,fl,fr,rl,rr
    0,0.0123,0.0111,-0.0051,-0.0049
    0.005,...
"""

from __future__ import annotations

import gzip
import io
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from features.errors import RecordingError
from features.io import atomic_path

CHANNELS: tuple[str, ...] = ("fl", "fr", "rl", "rr")
MIN_DURATION_S = 20.0
"""Shortest record SSI is run on (s): 20 cycles of the 1.1 Hz bounce mode and 20x
the 1 s block-row length of the body band."""
MIN_FS_HZ = 50.0
"""Lowest sample rate accepted (Hz): 2.5x the 20 Hz top of the wheel-hop band."""
_JITTER_RTOL = 0.01


@dataclass(frozen=True)
class Recording:
    """Body-corner accelerations of one drive.

    Attributes
    ----------
    acc : ndarray, shape (n, 4)
        Vertical accelerations (m/s^2) at fl, fr, rl, rr.
    fs_hz : float
        Sample rate (Hz).
    source : str
        Where the data came from (a file name, or ``"<memory>"``).
    """

    acc: np.ndarray
    fs_hz: float
    source: str = "<memory>"

    @property
    def duration_s(self) -> float:
        """Record length n / fs (s)."""
        return self.acc.shape[0] / self.fs_hz

    @property
    def time_s(self) -> np.ndarray:
        """Sample times from 0 (s)."""
        return np.arange(self.acc.shape[0]) / self.fs_hz

    def validate(self, min_duration_s: float = MIN_DURATION_S) -> Recording:
        """Check the data is fit for identification; raise :class:`RecordingError` if not.

        Refuses non-finite samples, records shorter than ``min_duration_s``, sample
        rates below :data:`MIN_FS_HZ` and constant channels. Returns ``self``.
        """
        acc = self.acc
        where = self.source
        if acc.ndim != 2 or acc.shape[1] != len(CHANNELS):
            raise RecordingError(f"{where}: expected samples x 4 channels, got shape {acc.shape}")
        if not (np.isfinite(self.fs_hz) and self.fs_hz >= MIN_FS_HZ):
            raise RecordingError(
                f"{where}: sample rate {self.fs_hz:g} Hz is too low for the wheel-hop band "
                f"(6-20 Hz); at least {MIN_FS_HZ:g} Hz is needed"
            )
        bad = ~np.isfinite(acc)
        if bad.any():
            row, col = np.argwhere(bad)[0]
            raise RecordingError(
                f"{where}: non-finite value in channel {CHANNELS[col]} at sample {row}"
            )
        if self.duration_s < min_duration_s:
            raise RecordingError(
                f"{where}: record is {self.duration_s:.1f} s long; SSI needs at least "
                f"{min_duration_s:g} s"
            )
        spread = np.ptp(acc, axis=0)
        for name, value, scale in zip(CHANNELS, spread, np.abs(acc).max(axis=0), strict=True):
            if value <= 1e-12 * max(scale, 1e-300):
                raise RecordingError(f"{where}: channel {name} is constant (a dead sensor?)")
        return self


def _open_text(path: Path) -> str:
    raw = path.read_bytes()
    if path.suffix == ".gz":
        try:
            raw = gzip.decompress(raw)
        except (OSError, EOFError) as exc:
            raise RecordingError(f"{path}: not a valid gzip file ({exc})") from None
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise RecordingError(f"{path}: not UTF-8 text (byte {exc.start})") from None


def read_recording(path: str | os.PathLike[str], validate: bool = True) -> Recording:
    """Read a recording file (see the module docstring for the format).

    Parameters
    ----------
    path : path-like
        A ``.csv`` or ``.csv.gz`` file. It is only read, never modified.
    validate : bool
        Run :meth:`Recording.validate` on the result.

    Raises
    ------
    RecordingError
        With the file name, and the line or column where it can, for anything
        that does not follow the format.
    """
    path = Path(path)
    if not path.is_file():
        raise RecordingError(f"{path}: no such file")
    lines = _open_text(path).splitlines()
    while lines and not lines[-1].strip():
        lines.pop()
    if len(lines) < 2:
        raise RecordingError(f"{path}: needs a header row and data rows")
    header = [name.strip().lower() for name in lines[0].split(",")]
    columns = {}
    for name in ("time", *CHANNELS):
        if name not in header:
            raise RecordingError(f"{path}: missing column {name!r} in the header")
        columns[name] = header.index(name)
    try:
        table = np.loadtxt(
            io.StringIO("\n".join(lines[1:])),
            delimiter=",",
            usecols=[columns[name] for name in ("time", *CHANNELS)],
            ndmin=2,
        )
    except ValueError as exc:
        raise RecordingError(f"{path}: {exc}") from None
    time = table[:, 0]
    steps = np.diff(time)
    if steps.size == 0 or not np.all(np.isfinite(steps)) or np.any(steps <= 0):
        raise RecordingError(f"{path}: the time column must increase strictly")
    dt = float(np.median(steps))
    if np.max(np.abs(steps - dt)) > _JITTER_RTOL * dt:
        raise RecordingError(f"{path}: sampling is not uniform (time steps vary by more than 1 %)")
    recording = Recording(acc=table[:, 1:], fs_hz=1.0 / dt, source=str(path))
    return recording.validate() if validate else recording


def write_recording(recording: Recording, path: str | os.PathLike[str]) -> None:
    """Write ``recording`` in the project's format, atomically.

    Times are written with 12 significant digits and accelerations with 9, so
    the same data always gives the same bytes.
    """
    table = np.column_stack([recording.time_s, recording.acc])
    buf = io.StringIO()
    buf.write("time," + ",".join(CHANNELS) + "\n")
    np.savetxt(buf, table, delimiter=",", fmt=["%.12g"] + ["%.9g"] * len(CHANNELS))
    with atomic_path(path) as tmp:
        if Path(path).suffix == ".gz":
            tmp.write_bytes(gzip.compress(buf.getvalue().encode("utf-8"), mtime=0))
        else:
            tmp.write_text(buf.getvalue(), encoding="utf-8", newline="\n")
