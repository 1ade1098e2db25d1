"""The body modes by four SSI-cov tools on the same drives: this project, pyOMA2, koma, strid.

The record families of :mod:`ssi_families` (the paper's car, 120 s at 200 Hz, 1 %
noise): four independent white road velocities through a car assembled apart
(:mod:`independent_car`), and the project's class B road at 40 and 90 km/h. Each
peer gets the body band as this project's identification sees it (the four
corners decimated to 10 Hz, 8 block rows = 0.8 s, model orders 4-28 in steps of 2):

- **pyOMA2** (PyPI ``pyoma-2``): its SSI-cov and its own hierarchical clustering, as
  :func:`bench_ssi.pyoma2_band` runs them;
- **koma** (``koma-python``): ``koma.oma.covssi`` (Hankel, shift algorithm);
- **strid**: ``CovarianceDrivenStochasticSID.perform`` per order, the poles of ``A``.

koma's and strid's poles share one stabilisation, written here: a pole is stable
when the previous order has one within 1 % in frequency and 5 % in damping, with
0 < zeta < 0.5 inside 0.5-3 Hz. Each true body mode is looked for within half the
distance to its nearest neighbour (at most 10 %) of its frequency, which tells the
peers where to look; it is found when at least 3 stable poles lie there, and its
estimate is their median. This project is scored as it labels its modes itself
(:func:`features.analysis.analyse`), which knows nothing of the truth.

Printed per family, tool and mode: found, median absolute frequency and damping
errors (%) against the car's poles. The peers are not project dependencies::

    python -m venv /tmp/peers && /tmp/peers/bin/pip install pyoma-2 koma-python strid
    PYTHONPATH=.:benchmarks /tmp/peers/bin/python benchmarks/ssi_peers.py [--seeds 10]
"""

from __future__ import annotations

import importlib.util
import os
import sys
from collections.abc import Callable

import numpy as np

os.environ.setdefault("TQDM_DISABLE", "1")  # pyOMA2's progress bars

from bench_ssi import pyoma2_band
from scipy.signal import decimate
from ssi_families import BODY as BODY_MODES
from ssi_families import FS, _drive

from common.cli import ArgumentParser, run_main, whole_number
from common.errors import ProjectError
from features.analysis import analyse
from features.preprocess import BODY
from generator import modes_by_label, presets

PROG = "benchmarks/ssi_peers.py"
ORDERS = tuple(range(4, 29, 2))
STABLE_F, STABLE_ZETA = 0.01, 0.05

Estimate = dict[str, tuple[float, float]]  # mode -> (f_hz, zeta)


def _body_band(acc: np.ndarray) -> np.ndarray:
    """The four corners at the body band's 10 Hz (FIR decimation by 4, then 5)."""
    return decimate(decimate(acc, 4, ftype="fir", axis=0), 5, ftype="fir", axis=0)


def _windows(truth: Estimate) -> dict[str, tuple[float, float]]:
    """Per true mode the frequency window a peer's poles are looked for in (Hz)."""
    out = {}
    for label, (f, _) in truth.items():
        gap = min(abs(g / f - 1) for other, (g, _) in truth.items() if other != label)
        half = min(0.1, gap / 2)
        out[label] = (f * (1 - half), f * (1 + half))
    return out


def _from_poles(poles_per_order: list[np.ndarray], truth: Estimate) -> Estimate:
    """The shared stabilisation and look-up of koma's and strid's continuous poles,
    one of each conjugate pair per order."""
    stable: list[tuple[float, float]] = []
    previous = np.empty(0, complex)
    for lam in poles_per_order:
        lam = np.where(lam.imag < 0, lam.conj(), lam)
        f, zeta = np.abs(lam) / (2 * np.pi), -lam.real / np.abs(lam)
        pf, pz = np.abs(previous) / (2 * np.pi), -previous.real / np.abs(previous)
        for fi, zi in zip(f, zeta, strict=True):
            if not (BODY.f_lo_hz <= fi <= BODY.f_hi_hz and 0 < zi < 0.5) or not pf.size:
                continue
            close = (np.abs(pf / fi - 1) <= STABLE_F) & (np.abs(pz / zi - 1) <= STABLE_ZETA)
            if close.any():
                stable.append((fi, zi))
        previous = lam
    poles = np.array(stable).reshape(-1, 2)
    out = {}
    for label, (lo, hi) in _windows(truth).items():
        inside = poles[(poles[:, 0] >= lo) & (poles[:, 0] <= hi)]
        if len(inside) >= 3:
            out[label] = (float(np.median(inside[:, 0])), float(np.median(inside[:, 1])))
    return out


def ours(acc: np.ndarray, truth: Estimate) -> Estimate:
    return {m.label: (m.f_hz, m.zeta) for m in analyse(acc, FS).modes if m.label in truth}


def pyoma2(acc: np.ndarray, truth: Estimate) -> Estimate:
    f, zeta = pyoma2_band(acc, FS, BODY)
    out = {}
    for label, (lo, hi) in _windows(truth).items():
        inside = np.flatnonzero((f >= lo) & (f <= hi))
        if inside.size:
            k = inside[np.argmin(np.abs(f[inside] - truth[label][0]))]
            out[label] = (float(f[k]), float(zeta[k]))
    return out


def koma(acc: np.ndarray, truth: Estimate) -> Estimate:
    from koma.oma import covssi

    lambd, _ = covssi(
        _body_band(acc),
        BODY.fs_hz,
        BODY.block_rows(),
        list(ORDERS),
        showinfo=False,
        return_flat=False,
    )
    return _from_poles([np.asarray(lam, complex) for lam in lambd], truth)


def strid(acc: np.ndarray, truth: Estimate) -> Estimate:
    from strid import CovarianceDrivenStochasticSID

    ssid = CovarianceDrivenStochasticSID(_body_band(acc).T, BODY.fs_hz)
    poles = []
    for order in ORDERS:
        a, *_ = ssid.perform(order, BODY.block_rows())
        lam = np.log(np.linalg.eigvals(a).astype(complex)) * BODY.fs_hz
        poles.append(lam[lam.imag > 0])
    return _from_poles(poles, truth)


TOOLS: dict[str, tuple[str | None, Callable[[np.ndarray, Estimate], Estimate]]] = {
    "this project": (None, ours),
    "pyOMA2": ("pyoma2", pyoma2),
    "koma": ("koma", koma),
    "strid": ("strid", strid),
}


def main(argv: list[str] | None = None) -> int:
    parser = ArgumentParser(prog=PROG, description=__doc__.split("\n")[0])
    parser.add_argument("--seeds", type=whole_number(1), default=10)
    parser.add_argument("--duration-s", type=float, default=120.0)
    args = parser.parse_args(argv)
    truth = {k: (m.f_hz, m.zeta) for k, m in modes_by_label(presets.paper()).items()}
    truth = {k: truth[k] for k in BODY_MODES}
    tools = {
        name: fn
        for name, (module, fn) in TOOLS.items()
        if module is None or importlib.util.find_spec(module) is not None
    }
    missing = sorted(set(TOOLS) - set(tools))
    if missing:
        print(f"not installed, left out: {', '.join(missing)} (see the docstring)\n")
    print("| family | tool | " + " | ".join(BODY_MODES) + " |")
    print("|---|---|" + "---|" * len(BODY_MODES))
    for family in ("white", "road 40", "road 90"):
        found: dict[str, dict[str, list[tuple[float, float]]]] = {
            t: {m: [] for m in BODY_MODES} for t in tools
        }
        for seed in range(args.seeds):
            acc = _drive(family, seed, args.duration_s)
            for name, fn in tools.items():
                for label, (f, zeta) in fn(acc, truth).items():
                    f0, z0 = truth[label]
                    found[name][label].append((abs(f / f0 - 1), abs(zeta / z0 - 1)))
        for name in tools:
            cells = []
            for label in BODY_MODES:
                errors = np.array(found[name][label]).reshape(-1, 2)
                if not len(errors):
                    cells.append(f"0/{args.seeds}")
                    continue
                f_err, z_err = 100 * np.median(errors, axis=0)
                cells.append(f"{len(errors)}/{args.seeds}, f {f_err:.1f} %, zeta {z_err:.0f} %")
            print(f"| {family} | {name} | " + " | ".join(cells) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(run_main(PROG, main, None, (ProjectError,)))
