"""Simulator throughput: 60 s drives at 200 Hz, 4 body-acceleration outputs, one core.

Baseline, measured in the same run: ``scipy.signal.lsim`` on the same state-space
system and the same sampled road, per drive.

    python benchmarks/bench_simulator.py [--drives 512] [--repeats 5]
"""

from __future__ import annotations

import argparse

import numpy as np
import scipy.signal
from _common import median_seconds

from generator import RoadSpec, SensorSpec, presets, simulate_drives
from generator.model import state_space


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--drives", type=int, default=512)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    params = presets.paper().with_deflation(fl=20)
    fs, duration = 200.0, 60.0
    road = RoadSpec(road_class="B", speed_kmh=40.0)

    rows = []
    for noise in (0.0, 0.01):
        sensors = SensorSpec(fs_hz=fs, noise=noise)
        t = median_seconds(
            lambda s=sensors: simulate_drives(
                params, args.drives, road=road, sensors=s, duration_s=duration, seed=1
            ),
            args.repeats,
        )
        rows.append((f"simulate_drives (noise {noise:g})", args.drives / t))

    drive = simulate_drives(params, 1, road=road, duration_s=duration, keep_road=True)[0]
    ss = state_space(params, inputs="road_disp")
    time_s = np.arange(drive.road_m.shape[0]) / fs
    t_lsim = median_seconds(
        lambda: scipy.signal.lsim((ss.A, ss.B, ss.C, ss.D), drive.road_m, time_s),
        args.repeats,
    )
    lsim_rate = 1.0 / t_lsim
    print(f"60 s drives at {fs:g} Hz, 4 outputs, 1 thread, median of {args.repeats}")
    print(f"{'method':32s} {'drives/s':>10s} {'x lsim':>8s}")
    for name, rate in rows:
        print(f"{name:32s} {rate:10.0f} {rate / lsim_rate:8.1f}")
    print(f"{'scipy.signal.lsim (baseline)':32s} {lsim_rate:10.1f} {1.0:8.1f}")


if __name__ == "__main__":
    main()
