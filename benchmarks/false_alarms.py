"""False-alarm rate of a trained model on fresh healthy drives, with a 95 % interval.

A test split of 1,000 drives holds about 180 healthy ones, too few to tell a
false-alarm rate of 1 % from one of 2 % (at 1 %, 4 or more of 181 alarm in 11 %
of such splits). This draws ``--episodes`` healthy drives (master seed 3500,
which no split of ``train.py`` or ``evaluate.py`` uses) with the windows and the
randomisation of the model's training data, counts the drives the model raises
an alarm on, and gives Wilson's 95 % interval of the rate. The baseline is the
target: at most 2 % false alarms.

    python benchmarks/false_alarms.py --model runs/default/model.pt [--episodes 2000]
        [--seed 3500] [--workers 2]
"""

from __future__ import annotations

import dataclasses
import math
import os
import sys

import numpy as np
from _common import median_seconds  # noqa: F401  (pins BLAS threads before numpy)

from common.cli import ArgumentParser, run_main, whole_number
from features.errors import FeaturesError
from generator.dataset import DatasetConfig, generate
from generator.params import ParameterError
from generator.scenario import ScenarioRanges
from models.checkpoint import load_checkpoint
from models.config import TrainedSetup

PROG = "benchmarks/false_alarms.py"
TARGET = 0.02
"""Largest false-alarm rate allowed (issue 5) (-)."""


def wilson_interval(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """Wilson score interval of a binomial rate ``k / n`` (-)."""
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    # clipped: at k = 0 (or n) the bounds are 0 (or 1) up to round-off
    return max(0.0, centre - half), min(1.0, centre + half)


def main(argv: list[str] | None = None) -> int:
    parser = ArgumentParser(prog=PROG, description=__doc__.split("\n\n")[0])
    parser.add_argument("--model", required=True)
    parser.add_argument("--episodes", type=whole_number(1), default=2000)
    parser.add_argument("--seed", type=whole_number(0), default=3500)
    parser.add_argument("--workers", type=whole_number(1), default=os.cpu_count() or 1)
    args = parser.parse_args(argv)
    model = load_checkpoint(args.model)
    setup = TrainedSetup.from_config(model.config_)
    preset, window_s, fs_hz = setup.preset, setup.duration_s, setup.fs_hz
    base = setup.ranges or ScenarioRanges()
    config = DatasetConfig(
        episodes=args.episodes,
        seed=args.seed,
        duration_s=window_s,
        fs_hz=fs_hz,
        preset=preset,
        ranges=dataclasses.replace(base, healthy_share=1.0),
    )
    features = generate(config, workers=args.workers)["features"]
    alarms = int(np.sum(model.predict(features) > 0))
    low, high = wilson_interval(alarms, args.episodes)
    print(f"{args.model}: {args.episodes} healthy drives (master seed {args.seed})")
    print(
        f"false alarms: {alarms} ({100 * alarms / args.episodes:.2f} %), 95 % interval "
        f"{100 * low:.2f}-{100 * high:.2f} %; target at most {100 * TARGET:.0f} %"
    )
    return 0


if __name__ == "__main__":
    sys.exit(run_main(PROG, main, None, (ParameterError, FeaturesError, OSError, ValueError)))
