"""End-to-end dataset throughput: simulation + SSI features of 60 s drives at 200 Hz.

Reports episodes per second with 1 and 2 local workers (one BLAS thread each and
:func:`common.workers.keep_freed_memory`, in this process for the 1-worker run too),
the size of a 10,000-episode features file, extrapolated from the measured
file, and where one worker's time goes (simulation of a drive against its SSI
features, medians over 20 episodes). The baseline is the 1-worker run of the
same command.

    python benchmarks/bench_dataset.py [--episodes 200]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np
from _common import median_seconds  # noqa: F401  (pins BLAS threads before numpy)

from common.workers import keep_freed_memory
from features.vector import extract_features
from generator.dataset import DatasetConfig, generate, save
from generator.env import TyreFaultEnv


def stage_ms(duration_s: float, n: int = 20) -> tuple[float, float]:
    """Median time of one episode's simulation and of its features (ms)."""
    env = TyreFaultEnv(duration_s=duration_s)
    env.reset(seed=0)
    sim, feat = [], []
    for seed in range(1, n + 1):
        start = time.perf_counter()
        raw, _ = env.reset(seed=seed)
        middle = time.perf_counter()
        extract_features(raw.astype(np.float64), env.unwrapped.fs_hz)
        sim.append(middle - start)
        feat.append(time.perf_counter() - middle)
    return 1e3 * float(np.median(sim)), 1e3 * float(np.median(feat))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--episodes", type=int, default=200)
    parser.add_argument("--duration-s", type=float, default=60.0)
    args = parser.parse_args()
    config = DatasetConfig(episodes=args.episodes, seed=123, duration_s=args.duration_s)
    keep_freed_memory()  # as the dataset command line does for --workers 1
    rates = {}
    for workers in (1, 2):
        start = time.perf_counter()
        arrays = generate(config, workers=workers)
        rates[workers] = args.episodes / (time.perf_counter() - start)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "d.npz"
        save(arrays, path)
        size_10k = path.stat().st_size / args.episodes * 10_000
    print(f"{args.episodes} episodes of {args.duration_s:g} s at 200 Hz, features (SSI-cov)")
    print(f"{'workers':>8s} {'episodes/s':>11s} {'x 1 worker':>11s}")
    for workers, rate in rates.items():
        print(f"{workers:8d} {rate:11.1f} {rate / rates[1]:11.2f}")
    print(f"10,000-episode features file: {size_10k / 1e6:.1f} MB")
    sim, feat = stage_ms(args.duration_s)
    print(f"one episode on one worker: simulation {sim:.1f} ms, SSI features {feat:.1f} ms")


if __name__ == "__main__":
    main()
