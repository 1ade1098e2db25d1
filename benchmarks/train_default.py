"""The main job end to end: ``python train.py`` with its defaults, timed, then used.

Runs ``train.py`` with no options but its output and cache folders (a fresh cache
unless ``--cache-dir`` names one, so the 12,000 default drives are made), in a
child process as a newcomer would, and prints its wall time against the target of
5 minutes on 2 cores. Then the README's round trip: a drive written by ``python -m
generator simulate --deflate rl=35 --duration-s 120 --noise 0.01 --seed 0`` is
diagnosed with the trained model; the verdict must be rl within 10 percentage
points of 35 %. The tests run the same round trip on a reduced training
configuration (``tests/test_roundtrip.py``); this is the full-size one.

    python benchmarks/train_default.py [--out-dir DIR] [--cache-dir DIR]
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
import time
from pathlib import Path

from common.cli import ArgumentParser, run_main
from common.errors import ProjectError
from models.checkpoint import load_checkpoint
from models.diagnosis import diagnose_files

PROG = "benchmarks/train_default.py"
ROOT = Path(__file__).resolve().parents[1]
TARGET_S = 300.0
"""``python train.py`` with no arguments, on 2 cores (s)."""


def main(argv: list[str] | None = None) -> int:
    parser = ArgumentParser(prog=PROG, description=__doc__.split("\n\n")[0])
    parser.add_argument("--out-dir", help="runs folder (default: a temporary one)")
    parser.add_argument("--cache-dir", help="dataset cache (default: a fresh temporary one)")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        out_dir = Path(args.out_dir or Path(tmp) / "runs")
        cache_dir = Path(args.cache_dir or Path(tmp) / "cache")
        command = [sys.executable, "train.py", "--out-dir", str(out_dir)]
        command += ["--cache-dir", str(cache_dir)]
        start = time.perf_counter()
        done = subprocess.run(command, cwd=ROOT, capture_output=True, text=True)
        elapsed = time.perf_counter() - start
        if done.returncode != 0:
            tail = done.stderr.strip().splitlines()[-1:] or ["no output"]
            raise ProjectError(f"train.py failed ({done.returncode}): {tail[0]}")
        print(done.stdout.strip())
        print(
            f"\npython train.py: {elapsed:.0f} s wall, {elapsed / TARGET_S:.2f} x the "
            f"{TARGET_S:.0f} s target"
        )
        model = load_checkpoint(out_dir / "default" / "model.pt")
        path = Path(tmp) / "drive.csv"
        simulate = ["-m", "generator", "simulate", "--deflate", "rl=35", "--duration-s", "120"]
        simulate += ["--noise", "0.01", "--seed", "0", "--out", str(path)]
        subprocess.run([sys.executable, *simulate], cwd=ROOT, check=True, capture_output=True)
        (verdict,) = diagnose_files([path], model, model)
    ok = verdict["wheel"] == "rl" and abs(verdict["deflation_pct"] - 35.0) <= 10.0
    print(
        f"round trip: rl 35 % drive diagnosed as {verdict['wheel']}, "
        f"{verdict['deflation_pct']:.1f} % ({'ok' if ok else 'WRONG'}: rl within 10 pp)"
    )
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(run_main(PROG, main, None, (ProjectError, OSError)))
