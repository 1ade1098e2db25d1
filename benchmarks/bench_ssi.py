"""Time per-record SSI-cov identification, and compare with pyOMA2 when it is installed.

Times :func:`features.identify.identify` (detrending, band pre-processing, SSI-cov
over all orders, stabilization and mode selection, both bands) on a 120 s,
200 Hz, four-channel drive of the ``paper`` vehicle, on one thread, as the
median of several runs (target: <= 30 ms per record).

If ``pyoma2`` (PyPI ``pyoma-2``) is importable, its SSI-cov plus its automatic
hierarchical clustering run on the same record and body band (decimated to
10 Hz, 8 block rows = 0.8 s, orders up to 28, damping cap raised to 0.5), and
both methods' time and body-mode errors are printed. pyOMA2 is not a project
dependency; to run the comparison, install it into a separate environment::

    python -m venv /tmp/bench-venv && /tmp/bench-venv/bin/pip install pyoma-2
    PYTHONPATH=. /tmp/bench-venv/bin/python benchmarks/bench_ssi.py
"""

from __future__ import annotations

import argparse
import logging
from collections.abc import Callable

import numpy as np
from _common import median_seconds

from features.identify import identify
from features.preprocess import BODY
from generator import modal_analysis, presets, simulate_drive

BODY_LABELS = ("bounce", "pitch", "roll")


def median_ms(fn: Callable[[], object], repeats: int) -> float:
    """Median wall time of ``fn()`` over ``repeats`` runs after one warm-up (ms)."""
    return 1e3 * median_seconds(fn, repeats)


def body_errors(f_hz: np.ndarray, zeta: np.ndarray) -> str:
    """Relative frequency/damping errors of the nearest identified mode per body mode."""
    truth = {m.label: m for m in modal_analysis(presets.paper())}
    parts = []
    for label in BODY_LABELS:
        ref = truth[label]
        if f_hz.size == 0:
            parts.append(f"{label} -")
            continue
        k = int(np.argmin(np.abs(f_hz / ref.f_hz - 1)))
        df, dz = f_hz[k] / ref.f_hz - 1, zeta[k] / ref.zeta - 1
        parts.append(f"{label} " + (f"{df:+.1%}/{dz:+.0%}" if abs(df) <= 0.05 else "-"))
    return ", ".join(parts)


def pyoma2_body(acc: np.ndarray, fs_hz: float) -> tuple[np.ndarray, np.ndarray]:
    """pyOMA2 SSI-cov + hierarchical clustering on the body band; (f_hz, zeta) of its modes."""
    from pyoma2.algorithms import SSI
    from pyoma2.algorithms.data.run_params import Clustering, Step1, Step2, Step3
    from pyoma2.setup import SingleSetup

    logging.getLogger("pyoma2").setLevel(logging.WARNING)

    setup = SingleSetup(acc.copy(), fs=fs_hz)
    setup.decimate_data(q=round(fs_hz / BODY.fs_hz))
    hard = {"xi_max": 0.5, "mpc_lim": 0.0, "mpd_lim": 1.0, "CoV_max": np.inf}
    ssi = SSI(
        name="ssicov",
        method="cov",
        br=BODY.block_rows(),
        ordmin=min(BODY.orders),
        ordmax=max(BODY.orders),
        step=2,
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
                Step3(freqlim=(BODY.f_lo_hz, BODY.f_hi_hz)),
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
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    drive = simulate_drive(
        presets.paper(),
        speed_kmh=40.0,
        road_class="B",
        duration_s=120.0,
        fs_hz=200.0,
        noise=0.01,
        seed=args.seed,
    )
    acc, fs = drive.acc, drive.fs_hz
    ours_ms = median_ms(lambda: identify(acc, fs, method="cov"), args.repeats)
    ident = identify(acc, fs, method="cov")
    body = [m for m in ident.modes if m.band == "body"]
    f_ours = np.array([m.f_hz for m in body])
    z_ours = np.array([m.zeta for m in body])
    print(f"120 s, 200 Hz, 4 channels, one thread, median of {args.repeats} runs")
    print(f"features.identify (SSI-cov, both bands): {ours_ms:.1f} ms per record (target 30 ms)")
    print(f"  body modes: {body_errors(f_ours, z_ours)}")
    try:
        import pyoma2  # noqa: F401
    except ImportError:
        print("pyOMA2 comparison skipped: pyoma2 is not importable (pip install pyoma-2)")
        return
    theirs_ms = median_ms(lambda: pyoma2_body(acc, fs), max(3, args.repeats // 3))
    f_theirs, z_theirs = pyoma2_body(acc, fs)
    print(f"pyOMA2 SSIcov + clustering (body band only): {theirs_ms:.1f} ms per record")
    print(f"  body modes: {body_errors(f_theirs, z_theirs)}")
    print(f"ratio pyOMA2 / ours: {theirs_ms / ours_ms:.1f}x")


if __name__ == "__main__":
    main()
