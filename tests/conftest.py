"""Shared test helpers."""

import contextlib
import importlib
import io
import subprocess
import sys
from pathlib import Path

import pytest

from common.cli import run_main

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # train.py and evaluate.py, importable as modules
    sys.path.insert(0, str(ROOT))


def run_cli(
    *args: str, cwd: Path | None = None, timeout: float = 300
) -> subprocess.CompletedProcess:
    """Run ``python *args`` from the repository root and capture its output (timeout in s)."""
    return subprocess.run(
        [sys.executable, *args],
        cwd=cwd or ROOT,
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def run_in_process(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    """What :func:`run_cli` returns, without starting an interpreter (3 s of imports each).

    Runs the command line's ``run_main(PROG, main, argv, ERRORS)``, as its
    ``__main__`` block does, from ``cwd`` (default the repository root), with stdout
    and stderr captured; argparse's ``SystemExit`` gives the status. A bug's
    exception propagates and fails the test. What only a real process shows (the
    interpreter's exit status, Python's own warnings on stderr) is left to the tests
    that use :func:`run_cli`, which cover every command line.
    """
    script = args[0] != "-m"
    name, argv = (Path(args[0]).stem, args[1:]) if script else (f"{args[1]}.__main__", args[2:])
    module = importlib.import_module(name)
    out, err = io.StringIO(), io.StringIO()
    with (
        contextlib.chdir(cwd or ROOT),
        contextlib.redirect_stdout(out),
        contextlib.redirect_stderr(err),
    ):
        try:
            status = run_main(module.PROG, module.main, list(argv), module.ERRORS)
        except SystemExit as exc:
            status = exc.code if isinstance(exc.code, int) else int(exc.code is not None)
    return subprocess.CompletedProcess(list(args), status, out.getvalue(), err.getvalue())


def assert_one_line_error(result: subprocess.CompletedProcess, *fragments: str) -> None:
    """The CLI failed with a single stderr line naming ``fragments`` and no traceback."""
    assert result.returncode != 0
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, result.stderr
    assert "Traceback" not in result.stderr
    for fragment in fragments:
        assert fragment in lines[0], (fragment, lines[0])


@pytest.fixture
def cli():
    """A command line run in this process (:func:`run_in_process`)."""
    return run_in_process


REDUCED = (
    *("--train-episodes", "1500", "--val-episodes", "300", "--calibration-episodes", "500"),
    *("--calibrated-cars", "600", "--calibrated-val-cars", "100"),
    *("--calibrated-healthy-cars", "80"),
)
"""train.py's options for the tests' shared run: a fifth of the uncalibrated model's
default drives; the calibrated model's 600 training cars, as by default, with smaller
validation and healthy-only fleets."""


@pytest.fixture(scope="session")
def reduced_run(tmp_path_factory):
    """``train.py`` on :data:`REDUCED`, as a real process; the run's folder (model.pt,
    baseline.json, calibrated.pt). Shared by every test that needs a trained model."""
    folder = tmp_path_factory.mktemp("reduced")
    trained = run_cli(
        "train.py",
        *REDUCED,
        "--out-dir",
        str(folder / "runs"),
        "--cache-dir",
        str(folder / "cache"),
        timeout=900,
    )
    assert trained.returncode == 0, trained.stderr[-2000:]
    return folder / "runs" / "default"
