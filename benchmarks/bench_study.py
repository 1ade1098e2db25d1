"""Wall time of the default paper-reproduction study with one and with two workers.

The default study is 5 deflations x 20 drives x 120 s (plus the 30 s and 60 s
analyses of every drive for the sensitivity table, three stabilization diagrams
and all figures), exactly what ``python -m features study`` runs. Target: under
2 minutes on 2 cores. Also printed: the CPU time of this process and its workers
(about equal for W = 1 and W = 2 when the pool costs nothing) and the load
average before each run (other jobs on the machine make the speed-up smaller).
The study pins BLAS to one thread per worker itself.

    python benchmarks/bench_study.py [--seeds 20]
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time

from study import StudyConfig, run_study


def _cpu_s() -> float:
    t = os.times()
    return t.user + t.system + t.children_user + t.children_system


def _timed_study(config: StudyConfig) -> tuple[float, float]:
    """Wall and CPU time (s) of one study, report included."""
    with tempfile.TemporaryDirectory(prefix="bench-study-") as folder:
        wall, cpu = time.perf_counter(), _cpu_s()
        run_study(config, folder)
        return time.perf_counter() - wall, _cpu_s() - cpu


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--seeds", type=int, default=20)
    args = parser.parse_args()
    walls = {}
    for workers in (1, 2):
        load = os.getloadavg()[0]
        walls[workers], cpu = _timed_study(StudyConfig(seeds=args.seeds, workers=workers))
        print(
            f"workers={workers}: {walls[workers]:.1f} s wall, {cpu:.1f} s CPU "
            f"(load average before: {load:.2f})",
            flush=True,
        )
    print(f"speed-up with 2 workers: {walls[1] / walls[2]:.2f}x")


if __name__ == "__main__":
    main()
