"""How close SSI-cov comes to an efficient estimator on one heavily damped mode.

One mode with the ``paper`` car's bounce pole (``f_hz`` and ``zeta`` from
:func:`generator.modal_analysis`), driven by white noise and sampled at the
body band's 10 Hz (exact zero-order-hold discretisation, displacement output,
no noise and no coloured input: the easiest case there is). For each record
length and seed the natural frequency ``|lambda| / 2 pi`` is estimated by

- SSI-cov (:func:`features.ssi.ssi_cov`) at the matched order 2 with the body
  band's 8 block rows, and with 4 and 16, unweighted and with CVA weighting;
- Whittle maximum likelihood with the true model structure (frequency and
  damping free), started at the SSI-cov estimate;

and compared with the asymptotic scatter of an efficient estimator, the AR(2)
covariance of the coefficients of ``1 + a1 z^-1 + a2 z^-2``,
``[[1 - a2^2, a1 (1 - a2)], [a1 (1 - a2), 1 - a2^2]] / N``, carried
to the frequency by the delta method (close to ``sqrt(zeta / (2 pi f T))``); its
median absolute error is 0.674 of that standard deviation. The gap between the
rows is the estimator's, not the data's (docs/ssi-accuracy.md).

    python benchmarks/ssi_efficiency.py [--seeds 200] [--durations 120 600]
"""

from __future__ import annotations

import argparse

import numpy as np
from _common import median_seconds  # noqa: F401  (pins BLAS threads before numpy)
from scipy.optimize import minimize
from scipy.signal import cont2discrete, dlsim, ss2tf

from features.ssi import WEIGHTINGS, ssi_cov
from generator import modes_by_label, presets

FS = 10.0
BLOCK_ROWS = (8, 4, 16)
WHITTLE_BAND_HZ = 3.0
"""Upper end of the Whittle fit, the body band's selection window (Hz): above it the
rectangular window's leakage from the peak swamps the falling spectrum (fitted to
the Nyquist frequency, the 120 s estimate is biased by +1.2 %)."""
MEDIAN_OF_ABS_NORMAL = 0.6745
"""Median of ``|x|`` for a standard normal ``x``."""


def pole_hz(a1: float, a2: float) -> float:
    """``|lambda| / 2 pi`` of the pole of ``1 + a1 z^-1 + a2 z^-2`` at sample rate FS (Hz)."""
    mu = np.roots([1.0, a1, a2])
    return float(np.abs(np.log(mu[np.argmax(mu.imag)]) * FS) / (2 * np.pi))


def efficient_sigma(f_hz: float, zeta: float, duration_s: float) -> float:
    """Relative standard deviation of an efficient frequency estimate (AR(2) asymptotics)."""
    w = 2 * np.pi * f_hz
    mu = np.exp((-zeta * w + 1j * w * np.sqrt(1 - zeta**2)) / FS)
    a1, a2 = -2 * mu.real, abs(mu) ** 2
    cov = np.array([[1 - a2**2, a1 * (1 - a2)], [a1 * (1 - a2), 1 - a2**2]]) / (duration_s * FS)
    step = 1e-7
    grad = np.array(
        [
            (pole_hz(a1 + step, a2) - pole_hz(a1 - step, a2)) / (2 * step),
            (pole_hz(a1, a2 + step) - pole_hz(a1, a2 - step)) / (2 * step),
        ]
    )
    return float(np.sqrt(grad @ cov @ grad)) / pole_hz(a1, a2)


def one_mode(f_hz: float, zeta: float) -> tuple:
    """The mode driven by white noise through a zero-order hold at FS, displacement out."""
    w = 2 * np.pi * f_hz  # |lambda| of this one mode
    a = np.array([[0.0, 1.0], [-(w**2), -2 * zeta * w]])
    b, c, d = np.array([[0.0], [1.0]]), np.array([[1.0, 0.0]]), np.zeros((1, 1))
    return cont2discrete((a, b, c, d), 1 / FS)


def whittle_hz(y: np.ndarray, start_hz: float, start_zeta: float) -> float:
    """Frequency of the Whittle-likelihood fit of ``y`` with the true model structure
    (:func:`one_mode`; frequency and damping free, the input variance profiled out)
    over the Fourier frequencies below :data:`WHITTLE_BAND_HZ`, started at the given
    pole (Hz)."""
    n = y.size
    inside = slice(1, 1 + int(np.ceil(WHITTLE_BAND_HZ * n / FS)))
    periodogram = np.abs(np.fft.rfft(y)[inside]) ** 2 / n
    z = np.exp(2j * np.pi * np.fft.rfftfreq(n)[inside])

    def nll(theta: np.ndarray) -> float:
        if not (0 < theta[0] < FS / 2 and 0 < theta[1] < 1):
            return np.inf
        num, den = ss2tf(*one_mode(*theta)[:4])
        shape = np.abs(np.polyval(num[0], z) / np.polyval(den, z)) ** 2
        return float(np.sum(np.log(shape)) + z.size * np.log(np.mean(periodogram / shape)))

    fit = minimize(nll, [start_hz, start_zeta], method="Nelder-Mead", options={"xatol": 1e-8})
    return float(fit.x[0])


def drive(system: tuple, duration_s: float, seed: int) -> np.ndarray:
    """Zero-mean output of ``system`` under unit white noise (``duration_s`` at FS)."""
    u = np.random.default_rng(seed).standard_normal(round(duration_s * FS))
    y = dlsim(system, u)[1][:, 0]
    return y - y.mean()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=int, default=200)
    parser.add_argument("--durations", type=float, nargs="+", default=[120.0, 600.0])
    args = parser.parse_args()
    bounce = modes_by_label(presets.paper())["bounce"]
    f_hz, zeta = bounce.f_hz, bounce.zeta
    system = one_mode(f_hz, zeta)
    print(f"one mode, f = {f_hz:.4f} Hz, zeta = {zeta:.4f} (the paper car's bounce), {FS:g} Hz")
    print("median absolute (signed) relative frequency error")
    for duration in args.durations:
        runs = [(i, weighting) for weighting in WEIGHTINGS for i in BLOCK_ROWS]
        names = {run: f"SSI-cov{' CVA' * (run[1] == 'cva')}, {run[0]} block rows" for run in runs}
        errors: dict[str, list[float]] = {name: [] for name in names.values()}
        errors["Whittle ML, true structure"] = []
        for seed in range(args.seeds):
            y = drive(system, duration, seed)
            poles = {}  # (block rows, weighting) -> (f_hz, zeta) of the order-2 model's pole
            for run in runs:
                model = ssi_cov(y[:, None], FS, run[0], orders=(2,), weighting=run[1]).models[0]
                k = int(np.argmax(model.mu.imag))
                poles[run] = (model.f_hz[k], float(np.clip(model.zeta[k], 0.02, 0.9)))
                errors[names[run]].append(poles[run][0] / f_hz - 1)
            start = poles[runs[0]]
            errors["Whittle ML, true structure"].append(whittle_hz(y, *start) / f_hz - 1)
        print(f"\n{duration:g} s records, {args.seeds} seeds")
        for name, e in errors.items():
            e = 100 * np.array(e)
            print(f"{name:28s} {np.median(np.abs(e)):6.2f} % ({np.median(e):+.2f} %)")
        sigma = efficient_sigma(f_hz, zeta, duration)
        print(f"{'efficient (AR(2) asymptotic)':28s} {100 * MEDIAN_OF_ABS_NORMAL * sigma:6.2f} %")


if __name__ == "__main__":
    main()
