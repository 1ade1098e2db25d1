"""Time to diagnose a recorded drive: read + check + resample + SSI + predict.

A 120 s, 500 Hz, four-channel CSV made by the simulator is diagnosed with a
loaded model (``--model``, default ``runs/default/model.pt``; run ``python
train.py`` first). Target: under 1 s per file once the model is loaded. The
baseline printed beside it is the reading step alone.

    python benchmarks/bench_csv.py [--model runs/default/model.pt] [--repeats 5]
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

from _common import median_seconds

from common.cli import ArgumentParser, run_main, whole_number
from features.errors import FeaturesError
from features.recording import Recording, read_recording, write_recording
from generator import presets, simulate_drive
from generator.params import ParameterError
from models.checkpoint import load_checkpoint
from models.diagnosis import diagnose


def main(argv: list[str] | None = None) -> int:
    parser = ArgumentParser(prog="benchmarks/bench_csv.py", description=__doc__.split("\n\n")[0])
    parser.add_argument("--model", default="runs/default/model.pt")
    parser.add_argument("--repeats", type=whole_number(1), default=5)
    args = parser.parse_args(argv)
    model = load_checkpoint(args.model)
    drive = simulate_drive(
        presets.paper().with_deflation(rl=35), duration_s=120, fs_hz=500.0, noise=0.01, seed=0
    )
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "drive.csv"
        write_recording(Recording(acc=drive.acc, fs_hz=500.0), path)
        t_read = median_seconds(lambda: read_recording(path), args.repeats)
        t_all = median_seconds(lambda: diagnose(read_recording(path), model, model), args.repeats)
        verdict = diagnose(read_recording(path), model, model)
    print(f"120 s, 500 Hz, 4 channels ({path.name}), median of {args.repeats}, one thread")
    print(f"read and check:                   {1e3 * t_read:7.1f} ms")
    print(f"read, resample, SSI and predict:  {1e3 * t_all:7.1f} ms  (target < 1000 ms)")
    print(f"verdict: {verdict['wheel']}, {verdict['deflation_pct']:.1f} % (truth rl, 35 %)")
    return 0


if __name__ == "__main__":
    sys.exit(
        run_main("benchmarks/bench_csv.py", main, None, (ParameterError, FeaturesError, OSError))
    )
