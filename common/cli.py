"""What every command line of the project shares: one-line errors, never a traceback."""

from __future__ import annotations

import argparse
import ast
import contextlib
import dataclasses
import inspect
import itertools
import math
import os
import sys
import textwrap
import typing
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import NoReturn

from common.errors import ProjectError


class UsageError(ProjectError):
    """A command-line argument is invalid; the message names it."""


def warn(source: str | os.PathLike[str], message: str) -> None:
    """Print ``warning: <source>: <message>`` on stderr, one line per warning."""
    print(f"warning: {source}: {message}", file=sys.stderr)


class ArgumentParser(argparse.ArgumentParser):
    """An ``argparse`` parser whose errors are one line on stderr and exit status 2."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message}\n")


def run_main(
    prog: str,
    main: Callable[[Sequence[str] | None], int],
    argv: Sequence[str] | None,
    expected: tuple[type[BaseException], ...],
) -> int:
    """Run ``main``; report the ``expected`` errors (and usage errors) as one line.

    Returns the exit status: that of ``main``, 2 for a usage error, 1 for an
    expected error or for a reader of stdout that went away (``| head``; quietly).
    Anything else is a bug and keeps its traceback.
    """
    try:
        status = main(argv)
        sys.stdout.flush()  # a closed pipe shows here, not in Python's flush at exit
        return status
    except UsageError as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:
        # Nothing to report; stdout goes to /dev/null so the flush at exit cannot fail.
        with contextlib.suppress(OSError, ValueError):
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 1
    except expected as exc:
        message = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        print(f"{prog}: error: {message}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return 130


def parse_corner_values(items: Sequence[str], what: str) -> dict[str, float]:
    """Parse ``["fl=30", "rr=10"]`` or ``["fl=30,rr=10"]`` into ``{"fl": 30.0, "rr": 10.0}``."""
    out: dict[str, float] = {}
    for item in items:
        for part in item.split(","):
            name, sep, value = part.partition("=")
            name = name.strip().lower()
            if not sep or name not in ("fl", "fr", "rl", "rr"):
                raise UsageError(
                    f"{what} takes WHEEL=VALUE with WHEEL in fl, fr, rl, rr; got {part!r}"
                )
            try:
                out[name] = float(value)
            except ValueError:
                raise UsageError(f"{what}: {value!r} is not a number (in {part!r})") from None
    return out


MAX_WHOLE_NUMBER = 2**63 - 1
"""Largest whole-number argument (the int64 that numpy and torch take seeds and ids as)."""


CORNERS = ("fl", "fr", "rl", "rr")
SENSOR_POSITIONS_HELP = (
    "where the sensors sit, forward/inboard of each wheel centre (m), e.g. "
    "fl=0.1/0.3,fr=0.1/0.3,rl=-0.2/0.25,rr=-0.2/0.25 (default: above the wheels)"
)


def sensor_positions(text: str) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """``--sensor-positions``: ``fl=DX/DY,...`` for all four corners, to (dx, dy) tuples (m).

    Raises :class:`UsageError` naming the option for a malformed value.
    """
    offsets: dict[str, tuple[float, float]] = {}
    for item in text.split(","):
        name, _, value = item.partition("=")
        try:
            dx, dy = (float(v) for v in value.split("/"))
        except ValueError:
            raise UsageError(
                f"--sensor-positions: {item!r} is not CORNER=FORWARD/INBOARD in metres"
            ) from None
        if name.strip() not in CORNERS or not (math.isfinite(dx) and math.isfinite(dy)):
            raise UsageError(f"--sensor-positions: {item!r} is not CORNER=FORWARD/INBOARD")
        offsets[name.strip()] = (dx, dy)
    missing = [c for c in CORNERS if c not in offsets]
    if missing:
        raise UsageError(f"--sensor-positions: no position for {', '.join(missing)}")
    return tuple(offsets[c][0] for c in CORNERS), tuple(offsets[c][1] for c in CORNERS)


def whole_number(minimum: int) -> Callable[[str], int]:
    """An ``argparse`` type: an integer from ``minimum`` (seeds 0, counts 1) to
    :data:`MAX_WHOLE_NUMBER`."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"must be at least {minimum}, got {value}")
        if value > MAX_WHOLE_NUMBER:
            raise argparse.ArgumentTypeError(f"must be at most 2^63 - 1, got {value}")
        return value

    return parse


def corner_hz(text: str) -> float:
    """An ``argparse`` type for ``--sensor-highpass-hz``: a finite frequency >= 0 (Hz)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number of Hz") from None
    if not (math.isfinite(value) and value >= 0):
        raise argparse.ArgumentTypeError(
            f"must be a frequency >= 0 Hz (0: sensors flat to DC), got {text}"
        )
    return value


SENSOR_HIGHPASS_HELP = (
    "corner of the sensors' AC coupling, a first-order high-pass (Hz; about 0.5 for "
    "piezoelectric accelerometers; 0: flat to DC)"
)
CORRECTED = "; divided out of each record before the analysis"


def _writable_folder(folder: Path, option: str, path: str) -> None:
    ancestor = folder
    while not ancestor.exists() and ancestor != ancestor.parent:
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        raise UsageError(f"{option} {path}: {ancestor} is a file, not a folder")
    if not os.access(ancestor, os.W_OK | os.X_OK):
        raise UsageError(f"{option} {path}: cannot write in {ancestor}")


def output_file(path: str, option: str) -> Path:
    """Check, before any work, that ``path`` can be written as a file (UsageError if not)."""
    target = Path(path)
    if target.is_dir():
        raise UsageError(f"{option} {path}: is a folder; give a file name")
    if target.exists() and not target.is_file():
        raise UsageError(f"{option} {path}: is a pipe, socket or device; give a file name")
    _writable_folder(target.parent, option, path)
    return target


def output_folder(path: str, option: str, files: tuple[str, ...] = ()) -> Path:
    """Check, before any work, that files (among them ``files``) can be written into
    folder ``path``: a folder in the way of one of ``files`` is refused now, not after
    the work."""
    target = Path(path)
    if target.exists() and not target.is_dir():
        raise UsageError(f"{option} {path}: exists and is not a folder")
    _writable_folder(target, option, path)
    for name in files:
        if (target / name).is_dir():
            raise UsageError(f"{option} {path}: {target / name} is a folder, in the way of a file")
    return target


def field_docs(cls: type) -> dict[str, str]:
    """The docstring under each field of dataclass ``cls``, by field name, read from its
    source (Python keeps no attribute docstrings at run time), blanks folded."""
    body = ast.parse(textwrap.dedent(inspect.getsource(cls))).body[0].body
    docs = {}
    for node, after in itertools.pairwise(body):
        if (
            isinstance(node, ast.AnnAssign)
            and isinstance(node.target, ast.Name)
            and isinstance(after, ast.Expr)
            and isinstance(after.value, ast.Constant)
            and isinstance(after.value.value, str)
        ):
            docs[node.target.id] = " ".join(after.value.value.split())
    return docs


def add_dataclass_options(parser: argparse.ArgumentParser, cls: type) -> None:
    """One ``--field-name`` option per field of dataclass ``cls``, in field order.

    The help is the field's docstring (:func:`field_docs`), the default the field's;
    ``int`` fields take :func:`whole_number` (from ``metadata["minimum"]``, default 0),
    ``float`` fields numbers, ``str`` fields text, with ``metadata["choices"]`` if given;
    ``bool`` fields are switches (``--name`` / ``--no-name``).
    """
    docs = field_docs(cls)
    types = typing.get_type_hints(cls)
    defaults = cls()
    for f in dataclasses.fields(cls):
        text = docs.get(f.name)  # argparse %-formats help: a literal % must be doubled
        options: dict = {
            "default": getattr(defaults, f.name),
            "help": None if text is None else text.replace("%", "%%"),
        }
        if types[f.name] is int:
            options["type"] = whole_number(f.metadata.get("minimum", 0))
        elif types[f.name] is float:
            options["type"] = float
        elif types[f.name] is bool:
            options["action"] = argparse.BooleanOptionalAction
        if "choices" in f.metadata:
            options["choices"] = f.metadata["choices"]
        parser.add_argument("--" + f.name.replace("_", "-"), **options)
