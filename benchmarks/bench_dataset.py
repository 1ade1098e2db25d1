"""End-to-end dataset throughput: simulation + SSI features of 60 s drives at 200 Hz.

Reports episodes per second with 1 and 2 local workers (one BLAS thread each)
and the size of a 10,000-episode features file, extrapolated from the measured
file. The baseline is the 1-worker run of the same command.

    python benchmarks/bench_dataset.py [--episodes 200]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from _common import median_seconds  # noqa: F401  (pins BLAS threads before numpy)

from generator.dataset import DatasetConfig, generate, save


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--episodes", type=int, default=200)
    parser.add_argument("--duration-s", type=float, default=60.0)
    args = parser.parse_args()
    config = DatasetConfig(episodes=args.episodes, seed=123, duration_s=args.duration_s)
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


if __name__ == "__main__":
    main()
