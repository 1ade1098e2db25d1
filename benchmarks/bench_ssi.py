"""Time per-record SSI-cov identification, and compare with pyOMA2 when it is installed.

Times :func:`features.identify.identify` (detrending, band pre-processing, SSI-cov
over all orders, stabilization and mode selection) on a 120 s, 200 Hz,
four-channel drive of the ``paper`` vehicle, on one thread, as the median of
several runs: all bands together (target: <= 30 ms per record) and each band
alone (the body band with its left-right differences, where the roll is found).

If ``pyoma2`` (PyPI ``pyoma-2``) is importable, its SSI-cov plus its automatic
hierarchical clustering run on the same record, band by band with our settings
(body: the four corners decimated to 10 Hz, 8 block rows = 0.8 s, orders 4-28,
:data:`PYOMA2_ORDERS`; wheel: Butterworth band-pass 4-40 Hz at 200 Hz, 24 block
rows = 0.12 s, orders 8-60 in steps of 4; damping cap raised to 0.5, frequency
window of the band), and each tool's time and errors per band are printed with
the ratio, like for like. pyOMA2 is not a
project dependency; to run the comparison, install it into a separate environment::

    python -m venv /tmp/bench-venv && /tmp/bench-venv/bin/pip install pyoma-2
    PYTHONPATH=. /tmp/bench-venv/bin/python benchmarks/bench_ssi.py
"""

from __future__ import annotations

import argparse
import importlib.util
import logging
from collections.abc import Callable
from dataclasses import replace

import numpy as np
from _common import median_seconds

from features.identify import identify
from features.preprocess import BODY, ROLL, WHEEL, Band
from generator import modal_analysis, presets, simulate_drive

OUR_BANDS = {"body": (BODY, ROLL), "wheel": (WHEEL,)}
"""What we identify for each band pyOMA2 gets: the body band's signal also through its
left-right differences (the roll)."""
PYOMA2_ORDERS = {"body": tuple(range(4, 29, 2))}
"""pyOMA2 sees the four corners of the body band, where 8 block rows allow orders up
to 28 (ours sees the two left-right sums, orders 2-14); with 2-14 its hierarchical
clustering fails (no distance minimum among so few poles)."""
BAND_LABELS = {
    "body": ("bounce", "pitch", "roll"),
    "wheel": ("wheel_fl", "wheel_rl"),
}
"""Modes scored per band: the wheel-hop modes come in near-degenerate left/right pairs,
so one mode per axle is scored, by nearest frequency."""


def median_ms(fn: Callable[[], object], repeats: int) -> float:
    """Median wall time of ``fn()`` over ``repeats`` runs after one warm-up (ms)."""
    return 1e3 * median_seconds(fn, repeats)


def mode_errors(band: str, found: list[tuple[np.ndarray, np.ndarray]]) -> str:
    """Per model mode: share of records with an identified mode within 5 % in frequency,
    and the median absolute frequency/damping errors of the nearest such mode.

    ``found`` holds one ``(f_hz, zeta)`` pair of arrays per record.
    """
    truth = {m.label: m for m in modal_analysis(presets.paper())}
    parts = []
    for label in BAND_LABELS[band]:
        ref = truth[label]
        errors = []
        for f_hz, zeta in found:
            if f_hz.size:
                k = int(np.argmin(np.abs(f_hz / ref.f_hz - 1)))
                if abs(f_hz[k] / ref.f_hz - 1) <= 0.05:
                    errors.append((f_hz[k] / ref.f_hz - 1, zeta[k] / ref.zeta - 1))
        if not errors:
            parts.append(f"{label} 0%")
            continue
        df, dz = np.abs(np.array(errors)).T
        parts.append(
            f"{label} {len(errors) / len(found):.0%} {np.median(df):.1%}/{np.median(dz):.0%}"
        )
    return ", ".join(parts)


def pyoma2_band(acc: np.ndarray, fs_hz: float, band: Band) -> tuple[np.ndarray, np.ndarray]:
    """pyOMA2 SSI-cov + hierarchical clustering with a band's settings; (f_hz, zeta)."""
    from pyoma2.algorithms import SSI
    from pyoma2.algorithms.data.run_params import Clustering, Step1, Step2, Step3
    from pyoma2.setup import SingleSetup

    logging.getLogger("pyoma2").setLevel(logging.WARNING)

    setup = SingleSetup(acc.copy(), fs=fs_hz)
    if band.fs_hz < fs_hz:
        setup.decimate_data(q=round(fs_hz / band.fs_hz))
    if band.highpass_hz is not None:
        setup.filter_data(Wn=(band.highpass_hz, band.lowpass_hz), order=4, btype="bandpass")
    hard = {"xi_max": 0.5, "mpc_lim": 0.0, "mpd_lim": 1.0, "CoV_max": np.inf}
    band = replace(band, orders=PYOMA2_ORDERS.get(band.name, band.orders))
    orders = np.diff(band.orders)
    ssi = SSI(
        name="ssicov",
        method="cov",
        br=band.block_rows(),
        ordmin=min(band.orders),
        ordmax=max(band.orders),
        step=int(orders[0]) if orders.size else 1,
        hc=hard,
    )
    setup.add_algorithms(ssi)
    setup.run_by_name("ssicov")
    ssi.add_clustering(
        Clustering(
            name="hier",
            steps=(
                Step1(hc=True, hc_dict=hard, sc=False),
                Step2(distance=["dfn", "dMAC"], algo="hierarc", linkage="average"),
                Step3(freqlim=(band.f_lo_hz, band.f_hi_hz)),
            ),
        )
    )
    ssi.run_all_clustering()
    res = ssi.result.clustering_results["hier"]
    return np.asarray(res.Fn, float), np.asarray(res.Xi, float)


def main() -> None:
    """Command-line entry point."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=15, help="timed runs per method")
    parser.add_argument("--seeds", type=int, default=10, help="records scored for errors")
    args = parser.parse_args()
    records = [
        simulate_drive(
            presets.paper(),
            speed_kmh=40.0,
            road_class="B",
            duration_s=120.0,
            fs_hz=200.0,
            noise=0.01,
            seed=seed,
        ).acc
        for seed in range(args.seeds)
    ]
    acc, fs = records[0], 200.0
    print(
        f"120 s, 200 Hz, 4 channels, one thread; times: median of {args.repeats} runs on "
        f"seed 0; errors: {args.seeds} seeds (found within 5 %, median |df|/|dzeta|)"
    )
    both_ms = median_ms(lambda: identify(acc, fs, method="cov"), args.repeats)
    print(f"features.identify (SSI-cov, all bands): {both_ms:.1f} ms per record (target 30 ms)")
    have_pyoma2 = importlib.util.find_spec("pyoma2") is not None
    if not have_pyoma2:
        print("pyOMA2 comparison skipped: pyoma2 is not importable (pip install pyoma-2)")

    def ours(record: np.ndarray, fs_hz: float, band: Band) -> tuple[np.ndarray, np.ndarray]:
        modes = identify(record, fs_hz, bands=OUR_BANDS[band.name]).modes
        return np.array([m.f_hz for m in modes]), np.array([m.zeta for m in modes])

    tools = {"ours": ours, "pyOMA2": pyoma2_band} if have_pyoma2 else {"ours": ours}
    totals = dict.fromkeys(tools, 0.0)
    print(f"{'band':6s} {'tool':7s} {'ms':>7s}  modes: found, frequency/damping error")
    for band in (BODY, WHEEL):
        for name, tool in tools.items():
            repeats = args.repeats if name == "ours" else max(3, args.repeats // 3)
            ms = median_ms(lambda b=band, t=tool: t(acc, fs, b), repeats)
            totals[name] += ms
            found = [tool(record, fs, band) for record in records]
            print(f"{band.name:6s} {name:7s} {ms:7.1f}  {mode_errors(band.name, found)}")
    if have_pyoma2:
        print(
            f"sum of bands: ours {totals['ours']:.1f} ms, pyOMA2 {totals['pyOMA2']:.1f} ms, "
            f"ratio pyOMA2 / ours {totals['pyOMA2'] / totals['ours']:.1f}x"
        )


if __name__ == "__main__":
    main()
