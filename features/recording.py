"""The project's recording format: body-corner accelerations in a CSV file.

Format
------
Comma-separated UTF-8 text (a byte-order mark is accepted), LF or CRLF line
ends, optional trailing blank lines, RFC 4180 quoted fields (a quoted header
too), ``.csv.gz`` read transparently. One header
row with a ``time`` column in seconds and the four body-corner channels ``fl``,
``fr``, ``rl``, ``rr`` in m/s^2 (or g, or raw units with per-channel factors);
names are case-insensitive and may come in any order, other columns are ignored
with a warning. Without a time column the sample rate must be given. Every time
stamp must lie within 1 % of a step of a uniform grid (jittered stamps are
resampled onto the grid, with a warning); gaps, repeated or backward times,
non-numeric, NaN or infinite cells, missing, constant or all-zero channels, records shorter than
:data:`MIN_DURATION_S` and sample rates up to :data:`MIN_FS_HZ` are refused with
one line naming the file and, where it can, the line and column.

Example (what ``python -m generator simulate`` writes)::

    time,fl,fr,rl,rr
    0,0.0123,0.0111,-0.0051,-0.0049
    0.005,...
"""

from __future__ import annotations

import csv
import dataclasses
import gzip
import io
import os
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.signal import resample_poly

from common.io import atomic_path, existing_file
from features.errors import IdentificationError, RecordingError
from features.preprocess import BodyGeometry, rate_fits_bands, rational_ratio, undo_ac_coupling

CHANNELS: tuple[str, ...] = ("fl", "fr", "rl", "rr")
MIN_DURATION_S = 28.0
"""Shortest record the loader accepts (s): about 30 cycles of the 1.1 Hz bounce.
SSI itself runs on shorter ones (the roll band's 8 block rows of two outputs at
10 Hz need ``k0 + 2 i + 4 (2 i l)`` = 146 samples, 14.6 s;
:func:`features.identify.min_duration_s`), but the body modes are poor by then:
on 30 s drives the bounce is found in 96 % within 4.6 % (``docs/identification.md``,
"SSI accuracy")."""
MIN_FS_HZ = 80.0
"""Sample rates must exceed this (Hz): twice the 40 Hz low-pass of the wheel-hop band,
whose axle-force statistics reach 35 Hz (:data:`features.axle.SPECTRAL_BANDS_HZ`)."""
_JITTER_RTOL = 0.01
"""Time stamps may lie this far from a uniform grid (fraction of a step)."""
_GRID_FIT_RTOL = 0.001
"""Allowance for the least-squares grid's own error (fraction of a step)."""
_RATE_SNAP_RTOL = 1e-4
MAX_ABS_M_S2 = 1e5
"""Largest magnitude accepted (m/s^2, about 10,000 g): beyond it the units are wrong."""
UNITS = {"m/s2": 1.0, "g": 9.80665}
"""Accepted acceleration units and their factor to m/s^2."""
PLAUSIBLE_RMS_M_S2 = (0.01, 5.0)
"""Body-acceleration RMS range of a driving car (m/s^2); outside it a unit problem is likely
(facts.md: 0.05-0.5 m/s^2 on class A-B roads at 40 km/h, a few m/s^2 on rough roads)."""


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
    warnings : tuple of str
        What the reader repaired or found suspicious.
    sensor_offsets_m : (4-tuple, 4-tuple) or None
        Where the sensors sat: forward of and inboard of each wheel centre, fl,
        fr, rl, rr (m); None: on the corners above the wheels
        (:class:`features.preprocess.BodyGeometry`).
    """

    acc: np.ndarray
    fs_hz: float
    source: str = "<memory>"
    warnings: tuple[str, ...] = ()
    sensor_offsets_m: tuple[tuple[float, ...], tuple[float, ...]] | None = None

    def geometry(self) -> BodyGeometry | None:
        """The body geometry with these sensor positions; None on the corners."""
        if self.sensor_offsets_m is None:
            return None
        dx, dy = self.sensor_offsets_m
        return BodyGeometry(sensor_dx_m=tuple(dx), sensor_dy_m=tuple(dy))  # type: ignore[arg-type]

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

        Refuses non-finite samples, magnitudes above :data:`MAX_ABS_M_S2`, records
        shorter than ``min_duration_s``, sample rates up to :data:`MIN_FS_HZ` and
        constant channels. Returns ``self``.
        """
        acc = self.acc
        where = self.source
        if acc.ndim != 2 or acc.shape[1] != len(CHANNELS):
            raise RecordingError(f"{where}: expected samples x 4 channels, got shape {acc.shape}")
        if not (np.isfinite(self.fs_hz) and self.fs_hz > MIN_FS_HZ):
            raise RecordingError(
                f"{where}: sample rate {self.fs_hz:g} Hz is too low for the wheel-hop band, "
                f"which keeps content up to {MIN_FS_HZ / 2:g} Hz: sample at more than "
                f"{MIN_FS_HZ:g} Hz"
            )
        bad = ~np.isfinite(acc)
        if bad.any():
            row, col = np.argwhere(bad)[0]
            raise RecordingError(
                f"{where}: non-finite value in channel {CHANNELS[col]} at sample {row}"
            )
        peak = float(np.max(np.abs(acc)))
        if peak > MAX_ABS_M_S2:
            raise RecordingError(
                f"{where}: values up to {peak:.3g} m/s^2 are no body accelerations "
                f"(limit {MAX_ABS_M_S2:g}): check the units (--units) and factors (--scale)"
            )
        if self.duration_s < min_duration_s:
            raise RecordingError(
                f"{where}: record is {self.duration_s:.1f} s long; SSI needs at least "
                f"{min_duration_s:g} s"
            )
        spread = np.ptp(acc, axis=0)
        for name, value, scale in zip(CHANNELS, spread, np.abs(acc).max(axis=0), strict=True):
            if scale == 0:
                raise RecordingError(f"{where}: column {name!r} is all zero (a dead sensor?)")
            if value <= 1e-12 * scale:
                raise RecordingError(f"{where}: column {name!r} is constant (a dead sensor?)")
        return self


def _open_text(path: Path) -> str:
    raw = path.read_bytes()
    if path.suffix == ".gz" or raw[:2] == b"\x1f\x8b":
        try:
            raw = gzip.decompress(raw)
        except (OSError, EOFError, zlib.error) as exc:
            raise RecordingError(f"{path}: not a valid gzip file ({exc})") from None
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise RecordingError(f"{path}: not UTF-8 text (byte {exc.start})") from None


def _unquoted(lines: list[str]) -> list[str]:
    """Lines with RFC 4180 quoting undone: ``"fl"`` is ``fl``, a doubled quote one quote.

    A comma inside a quoted field becomes ``;``: such a field is text (of an
    ignored column, or not a number), and the column count stays the header's.
    """
    return [
        ",".join(cell.replace(",", ";") for cell in row) for row in csv.reader(lines, strict=False)
    ]


def _header(path: Path, line: str, fs_hz: float | None) -> tuple[list[int], list[str], list[str]]:
    names = [name.strip().lower() for name in line.split(",")]
    seen = set()
    for name in names:
        if name in seen and name in ("time", *CHANNELS):
            raise RecordingError(f"{path}: line 1: column {name!r} appears twice")
        seen.add(name)
    wanted = ["time", *CHANNELS] if "time" in names else list(CHANNELS)
    for name in CHANNELS:
        if name not in names:
            raise RecordingError(
                f"{path}: line 1: missing channel column {name!r} (header: {line.strip()!r})"
            )
    if "time" not in names and fs_hz is None:
        raise RecordingError(f"{path}: no 'time' column: give the sample rate (--fs HZ)")
    extra = [n for n in names if n not in ("time", *CHANNELS)]
    return [names.index(n) for n in wanted], wanted, extra


def _is_number(cell: str) -> bool:
    """Whether ``numpy.loadtxt`` reads ``cell`` as a float.

    Python's ``float`` also reads digit-group underscores (``1_000``) and
    non-ASCII digits, which numpy's parser refuses.
    """
    text = cell.strip()
    if not text.isascii() or "_" in text:
        return False
    try:
        float(text)
    except ValueError:
        return False
    return True


def _locate_bad_cell(path: Path, rows: list[str], cols: list[int], wanted: list[str], width: int):
    """Find the first malformed row or cell (slow path, only after a fast parse failed)."""
    for k, row in enumerate(rows):
        cells = row.split(",")
        if len(cells) != width:
            raise RecordingError(
                f"{path}: line {k + 2}: {len(cells)} fields where the header has {width}"
            )
        for c, name in zip(cols, wanted, strict=True):
            if not _is_number(cells[c]):
                raise RecordingError(
                    f"{path}: line {k + 2}, column {name!r}: {cells[c].strip()!r} is not a number"
                )
    raise RecordingError(f"{path}: the data rows cannot be parsed")


def _uniform(
    path: Path, time: np.ndarray, acc: np.ndarray, warnings: list[str]
) -> tuple[np.ndarray, float]:
    """Check the time column and return samples on a uniform grid with their rate."""
    steps = np.diff(time)
    bad = np.flatnonzero(steps <= 0)
    if bad.size:
        k = int(bad[0])
        what = "is duplicated" if steps[k] == 0 else "goes backwards"
        raise RecordingError(f"{path}: line {k + 3}: time {time[k + 1]:g} s {what}")
    # The grid's step is the mean one, so that it spans the record exactly: a median
    # step above the mean would run the grid past the last sample.
    mean_dt = float(time[-1] - time[0]) / (time.size - 1)
    grid = time[0] + mean_dt * np.arange(time.size)
    resolution = _stamp_resolution(time)
    if resolution <= 0.4 * mean_dt and np.max(np.abs(time - grid)) <= 1.001 * resolution:
        # Uniform samples whose stamps were rounded (300 Hz in milliseconds): the steps
        # alternate 3 and 4 ms, but every stamp lies within its last digit of the grid.
        # A missing sample puts some stamp at least half a step off the grid.
        return acc, _snapped_rate(1.0 / mean_dt)
    # Each stamp is judged by its distance from the uniform grid that fits all of them
    # best (least squares); two neighbours 1 % off either way make a step 2 % off, so
    # a step beyond that, or beyond what the stamps' rounding explains, is a gap.
    rounding = 1.001 * resolution / mean_dt
    deviation = np.abs(steps - mean_dt) / mean_dt
    if np.any(deviation > 2 * _JITTER_RTOL + rounding):
        first = int(np.flatnonzero(deviation > 2 * _JITTER_RTOL + rounding)[0])
        raise RecordingError(
            f"{path}: line {first + 3}: time step {steps[first]:.6g} s differs by "
            f"{100 * deviation[first]:.1f} % from the mean {mean_dt:.6g} s (a gap or non-uniform "
            "sampling; stamps within 1 % of a step of a uniform grid are accepted)"
        )
    index = np.arange(time.size)
    slope, offset = np.polyfit(index, time, 1)
    off_grid = np.abs(time - (offset + slope * index)) / slope
    worst = int(np.argmax(off_grid))
    if off_grid[worst] > _JITTER_RTOL + _GRID_FIT_RTOL + rounding:
        raise RecordingError(
            f"{path}: line {worst + 2}: time {time[worst]:.6g} s lies "
            f"{100 * off_grid[worst]:.1f} % of a step off the uniform grid (non-uniform "
            "sampling; stamps within 1 % of a step of a uniform grid are accepted)"
        )
    if np.max(deviation) > 1e-6:
        acc = np.column_stack([np.interp(grid, time, acc[:, c]) for c in range(acc.shape[1])])
        warnings.append(
            f"sampling jitter up to {100 * off_grid[worst]:.2f} % of a step: resampled onto "
            "a uniform grid"
        )
    return acc, _snapped_rate(1.0 / mean_dt)


def _stamp_resolution(time: np.ndarray) -> float:
    """The unit of the time stamps' last digit (s): 0.001 for milliseconds, 0 for
    stamps with more than nine decimals."""
    for digits in range(10):
        scaled = time * 10.0**digits
        if np.all(np.abs(scaled - np.round(scaled)) < 1e-3):
            return 10.0**-digits
    return 0.0


def _snapped_rate(rate_hz: float) -> float:
    """A rate within :data:`_RATE_SNAP_RTOL` of a whole number of Hz, as that number.

    The rate comes from rounded time stamps (milliseconds, or a few significant
    digits of a large epoch time), so 300 Hz reads as 300.000003 Hz or 200 Hz as
    199.9954 Hz; taken literally, such a rate has no small resampling ratio to the
    bands' rates. Snapping changes every identified frequency by less than 0.01 %.
    """
    whole = round(rate_hz)
    if whole > 0 and abs(rate_hz / whole - 1) <= _RATE_SNAP_RTOL:
        return float(whole)
    return float(f"{rate_hz:.9g}")


def _magnitude_warning(acc: np.ndarray) -> str | None:
    rms = float(np.sqrt(np.mean((acc - acc.mean(axis=0)) ** 2)))
    if rms > PLAUSIBLE_RMS_M_S2[1]:
        return (
            f"body-acceleration RMS is {rms:.3g} m/s^2, far above what a car body produces "
            f"({PLAUSIBLE_RMS_M_S2[0]:g}-{PLAUSIBLE_RMS_M_S2[1]:g}): is the file in mm/s^2?"
        )
    if rms < PLAUSIBLE_RMS_M_S2[0]:
        return (
            f"body-acceleration RMS is {rms:.3g} m/s^2, far below what a driving car produces "
            f"({PLAUSIBLE_RMS_M_S2[0]:g}-{PLAUSIBLE_RMS_M_S2[1]:g}): is the file in g "
            "(use --units g) or the car standing still?"
        )
    return None


def read_recording(
    path: str | os.PathLike[str],
    fs_hz: float | None = None,
    units: str = "m/s2",
    scale: dict[str, float] | None = None,
    validate: bool = True,
    sensor_highpass_hz: float = 0.0,
) -> Recording:
    """Read a recording file (see the module docstring for the format).

    Parameters
    ----------
    path : path-like
        A ``.csv`` or ``.csv.gz`` file. It is only read, never modified.
    fs_hz : float, optional
        Sample rate (Hz) for a file without a ``time`` column (ignored otherwise).
    units : {"m/s2", "g"}
        Unit of the acceleration columns; ``g`` is converted with 9.80665 m/s^2.
    scale : dict, optional
        Per-channel factors (e.g. sensor sensitivities), applied after ``units``.
    validate : bool
        Run :meth:`Recording.validate` on the result.
    sensor_highpass_hz : float
        Corner of the sensors' first-order AC coupling (Hz), divided out after
        ``scale`` and the validation (:func:`features.preprocess.undo_ac_coupling`:
        the record comes back detrended, with nothing below ``0.2`` of the corner);
        0 (the default) reads the record as flat sensors measured it.

    Returns
    -------
    Recording
        With :attr:`Recording.warnings` for what was repaired or looks suspicious.

    Raises
    ------
    RecordingError
        One line naming the file, and the line or column where it can, for anything
        that does not follow the format, and for a sensor corner outside ``(0,
        fs / 2)``.
    """
    path = existing_file(path, RecordingError)
    if units not in UNITS:
        raise RecordingError(f"units must be one of {', '.join(UNITS)}, got {units!r}")
    lines = _open_text(path).splitlines()
    if any('"' in line for line in lines):
        lines = _unquoted(lines)
    while lines and not lines[-1].strip():
        lines.pop()
    if len(lines) < 2:
        raise RecordingError(f"{path}: needs a header row and data rows")
    cols, wanted, extra = _header(path, lines[0], fs_hz)
    warnings = [f"ignored columns: {', '.join(extra)}"] if extra else []
    rows = lines[1:]
    width = len(lines[0].split(","))
    try:
        # loadtxt returns usecols in file order: read sorted, then reorder.
        ordered = sorted(cols)
        table = np.loadtxt(
            rows, delimiter=",", usecols=ordered, ndmin=2, dtype=np.float64, comments=None
        )
        table = table[:, [ordered.index(c) for c in cols]]
        if any(row.count(",") != width - 1 for row in rows):
            raise ValueError("ragged rows")
    except ValueError:
        _locate_bad_cell(path, rows, cols, wanted, width)
    bad = ~np.isfinite(table)
    if bad.any():
        row, col = np.argwhere(bad)[0]
        value = table[row, col]
        raise RecordingError(
            f"{path}: line {row + 2}, column {wanted[col]!r}: {value} is not a finite number"
        )
    acc = table[:, -4:]
    if "time" in wanted:
        if table.shape[0] < 2:
            raise RecordingError(f"{path}: needs at least two data rows")
        acc, rate = _uniform(path, table[:, 0], acc, warnings)
    else:
        if not (fs_hz and np.isfinite(fs_hz) and fs_hz > 0):
            raise RecordingError(f"{path}: the sample rate must be positive, got {fs_hz}")
        rate = float(fs_hz)
    acc = acc * UNITS[units]
    for name, factor in (scale or {}).items():
        acc[:, CHANNELS.index(name)] *= factor
    recording = Recording(acc=acc, fs_hz=rate, source=str(path), warnings=tuple(warnings))
    if validate:
        recording.validate()  # as measured: a dead channel is refused before any filtering
    note = _magnitude_warning(acc)
    if note:
        recording = dataclasses.replace(recording, warnings=(*recording.warnings, note))
    if sensor_highpass_hz:
        try:
            flat = undo_ac_coupling(acc, rate, sensor_highpass_hz)
        except IdentificationError as exc:
            raise RecordingError(f"{path}: {exc}") from None
        recording = dataclasses.replace(recording, acc=flat)
    return recording


MAX_RESAMPLING_FACTOR = 100_000
"""Largest up- or down-sampling integer of :func:`resample` (-): 204.8 kHz to 200 Hz
is 1/1024, 333.3 Hz to 200 Hz 2000/3333."""
RESAMPLING_RTOL = 1e-6
"""Largest relative error of the rate :func:`resample` reaches (-)."""


def resample(recording: Recording, fs_hz: float) -> np.ndarray:
    """The recording's samples at another rate (polyphase, anti-aliased).

    Parameters
    ----------
    recording : Recording
        The record, at ``recording.fs_hz``.
    fs_hz : float
        The rate wanted (Hz).

    Returns
    -------
    ndarray, shape (m, 4)
        Accelerations at ``fs_hz`` (m/s^2); the record itself at its own rate.

    Raises
    ------
    RecordingError
        If no ratio of integers up to :data:`MAX_RESAMPLING_FACTOR` reaches ``fs_hz``
        within :data:`RESAMPLING_RTOL`.
    """
    if abs(recording.fs_hz - fs_hz) < 1e-9 * fs_hz:
        return recording.acc
    ratio = rational_ratio(fs_hz / recording.fs_hz, MAX_RESAMPLING_FACTOR, RESAMPLING_RTOL)
    if ratio is None or ratio.numerator > MAX_RESAMPLING_FACTOR:
        raise RecordingError(
            f"{recording.source}: cannot resample {recording.fs_hz:g} Hz to {fs_hz:g} Hz "
            f"by a ratio of integers up to {MAX_RESAMPLING_FACTOR}; resample the record "
            "to a rate nearer it first"
        )
    return resample_poly(recording.acc, ratio.numerator, ratio.denominator, axis=0)


BANDS_FS_HZ = 200.0
"""Rate (Hz) a record is resampled to when the bands cannot use its own (333.3 Hz)."""


def analysis_samples(
    recording: Recording, fs_hz: float | None = None, rate_owner: str = ""
) -> tuple[np.ndarray, float, str | None]:
    """The record's samples at the rate its analysis runs at: the one place that decides.

    Parameters
    ----------
    recording : Recording
        The record.
    fs_hz : float, optional
        The rate wanted (Hz), for instance the rate a model was trained at. None: the
        record's own rate if every band can use it (:func:`~features.preprocess.rate_fits_bands`),
        else :data:`BANDS_FS_HZ`.
    rate_owner : str
        Whose rate ``fs_hz`` is, for the warning ("the model's"); empty for none.

    Returns
    -------
    acc : ndarray, shape (m, 4)
        Accelerations (m/s^2) at ``rate``.
    rate : float
        Their sample rate (Hz).
    warning : str or None
        ``"resampled from X Hz to Y Hz"`` if the record was resampled.

    Examples
    --------
    >>> rec = Recording(acc=np.zeros((3333, 4)), fs_hz=333.3)
    >>> acc, rate, warning = analysis_samples(rec)
    >>> acc.shape, rate, warning
    ((2000, 4), 200.0, 'resampled from 333.3 Hz to 200 Hz')
    """
    if fs_hz is None:
        fs_hz = recording.fs_hz if rate_fits_bands(recording.fs_hz) else BANDS_FS_HZ
    if abs(recording.fs_hz - fs_hz) <= 1e-9 * fs_hz:
        return recording.acc, recording.fs_hz, None
    owner = f"{rate_owner} " if rate_owner else ""
    warning = f"resampled from {recording.fs_hz:g} Hz to {owner}{fs_hz:g} Hz"
    return resample(recording, fs_hz), float(fs_hz), warning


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
