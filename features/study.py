"""Reproduction of the paper's simulation study: modes versus tyre pressure, with error bars.

For each deflation of one tyre (front left by default), :func:`run_study`
simulates many drives (one road seed each, the same seeds at every deflation),
identifies the modes of every drive with SSI (:func:`features.analysis.analyse`)
and compares the statistics of the estimates with the model's exact modes:

* frequency ``f_hz`` (the damped pole ``|lambda| / 2 pi`` that SSI identifies),
  damping ratio ``zeta`` and real corner shape of every labelled mode;
* modal energy ``energy_pct``: the mode's share of the measured vibration
  energy (sum over the four corners of the acceleration variance, %), also split
  by corner (``energy_by_corner``);
* shape magnitude ``rms_mps2``: the RMS modal response, the square root of the
  mode's part of the summed corner variances (m/s^2). The shapes themselves are
  normalised (largest component 1), so this is the quantity that can grow as
  the paper's Figure 4 says "the mode shapes show a gradual increase in their
  response magnitude": ``sqrt(energy_pct / 100 * sum_c var(a_c))``.

The model's modal energy is exact: the corner accelerations are split into the
responses of the modes (the partial fractions of the transfer function from
the four road heights, a near-degenerate wheel-hop pair in its wheel-localised
basis as :func:`generator.modal_analysis` reports it), and mode ``j``'s energy
is its covariance with the whole response, ``sum_c E[y_jc y_c]`` =
``integral Re(H_j S_u H^H)_cc df`` over the one-sided road cross-spectrum
``S_u`` of :meth:`generator.RoadSpec.input_psd`. The modes' energies and the
direct feedthrough sum to the total variance; sensor noise adds ``noise^2`` of
it. This is the model-side counterpart of the SSI-cov correlation synthesis of
:mod:`features.energy` (identical for a white-noise input).

The sensitivity of every feature is its change per 10 % deflation (straight
line fitted to the model's values over the study's deflations) against the
single-drive SSI scatter (standard deviation pooled over the deflations) when
only the first 30, 60 or 120 s of each drive are analysed.

Everything is reproducible from ``StudyConfig.seed``: drive ``k`` of every
deflation uses road and noise seed :func:`drive_seed` ``(seed, k)``, whatever
the number of workers.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from features.analysis import Analysis, analyse
from features.energy import mode_variance
from features.errors import FeaturesError
from features.identify import min_duration_s
from features.io import atomic_path, atomic_write_bytes
from features.labels import BODY_LABELS, LABELS, WHEEL_LABELS
from features.preprocess import DEFAULT_BANDS
from features.recording import CHANNELS
from features.ssi import METHODS
from generator import RoadSpec, modes_by_label, presets, simulate_drive, state_space
from generator.params import CORNERS, ParameterError, VehicleParams

SCHEMA_VERSION = "tyre-ssi-study/1"
QUANTITIES = ("f_hz", "zeta", "energy_pct", "rms_mps2", "mac")
"""Per-mode quantities with statistics in ``study.json``; ``mac`` is with the model's shape."""

PAPER_TABLE2: dict[str, tuple[float, float]] = {
    "bounce": (1.0793, 0.212),
    "pitch": (1.294, 0.2474),
    "roll": (1.595, 0.3079),
    "wheel_fl": (10.840, 0.2314),
    "wheel_fr": (10.840, 0.232),
    "wheel_rl": (11.532, 0.2438),
    "wheel_rr": (11.532, 0.2439),
}
"""The paper's Table 2: undamped natural frequency (Hz) and damping ratio (-) per mode."""

PAPER_SSI_BASELINE: dict[str, tuple[float, float]] = {
    "bounce": (1.043, 0.2021),
    "pitch": (1.285, 0.2437),
    "roll": (1.587, 0.3032),
}
"""SSI-identified baseline modes of the paper's simulation (text under Figure 3): Hz, -."""

DEFAULT_SENSITIVITY_DURATIONS_S = (30.0, 60.0)
ROBUST_SCALE = 1.4826
"""MAD-to-standard-deviation factor of a normal distribution (-)."""


class StudyError(FeaturesError, ValueError):
    """A study cannot run with the given settings; the message names the setting."""


# ----------------------------------------------------------------------------- configuration


def _check(condition: bool, message: str) -> None:
    if not condition:
        raise StudyError(message)


@dataclass(frozen=True)
class StudyConfig:
    """Settings of a study.

    Parameters
    ----------
    preset : str
        Vehicle parameter set (:data:`generator.presets.PRESETS`).
    wheel : str
        Deflated tyre: ``fl``, ``fr``, ``rl`` or ``rr``.
    deflations_pct : tuple of float
        Pressure losses studied, percent of nominal, ascending, in [0, 100).
    seeds : int
        Drives (road realisations) per deflation.
    speed_kmh : float
        Vehicle speed (km/h).
    road_class : str
        ISO 8608 road class A-H.
    duration_s : float
        Length of each drive (s).
    sensitivity_durations_s : tuple of float
        Shorter record lengths (s) at which the first part of every drive is also
        analysed, for the sensitivity table; each at most ``duration_s``.
    fs_hz : float
        Sample rate of the simulated accelerometers (Hz).
    noise : float
        Sensor noise, standard deviation over each channel's RMS (-).
    method : str
        SSI variant, ``cov`` or ``data``.
    seed : int
        Master seed (see :func:`drive_seed`).
    stabilization_deflations_pct : tuple of float
        Deflations (%) whose stabilization diagrams are drawn (drive 0 of each).
    workers : int
        Worker processes (1: run in this process).
    """

    preset: str = "paper"
    wheel: str = "fl"
    deflations_pct: tuple[float, ...] = (0.0, 10.0, 20.0, 30.0, 40.0)
    seeds: int = 20
    speed_kmh: float = 40.0
    road_class: str = "B"
    duration_s: float = 120.0
    sensitivity_durations_s: tuple[float, ...] = DEFAULT_SENSITIVITY_DURATIONS_S
    fs_hz: float = 200.0
    noise: float = 0.01
    method: str = "cov"
    seed: int = 0
    stabilization_deflations_pct: tuple[float, ...] = (0.0, 20.0, 30.0)
    workers: int = 1

    def __post_init__(self) -> None:
        object.__setattr__(self, "wheel", str(self.wheel).strip().lower())
        object.__setattr__(self, "road_class", str(self.road_class).strip().upper())
        for name in ("deflations_pct", "sensitivity_durations_s", "stabilization_deflations_pct"):
            object.__setattr__(self, name, tuple(float(v) for v in getattr(self, name)))
        _check(self.preset in presets.PRESETS, f"unknown preset {self.preset!r}")
        _check(self.wheel in CORNERS, f"wheel must be one of {', '.join(CORNERS)}")
        d = self.deflations_pct
        _check(len(d) >= 1, "give at least one deflation")
        _check(all(0 <= v < 100 for v in d), "deflations must lie in [0, 100) percent")
        _check(list(d) == sorted(set(d)), "deflations must be distinct and ascending")
        _check(
            all(0 <= v < 100 for v in self.stabilization_deflations_pct),
            "stabilization deflations must lie in [0, 100) percent",
        )
        _check(self.seeds >= 2, f"need at least 2 seeds for a standard deviation, got {self.seeds}")
        _check(self.workers >= 1, f"workers must be at least 1, got {self.workers}")
        _check(math.isfinite(self.speed_kmh) and self.speed_kmh > 0, "speed must be positive")
        _check(math.isfinite(self.noise) and self.noise >= 0, "noise must be >= 0")
        _check(self.method in METHODS, f"method must be one of {', '.join(METHODS)}")
        _check(math.isfinite(self.fs_hz) and self.fs_hz > 0, "fs must be positive")
        shortest = max(min_duration_s(band, len(CHANNELS)) for band in DEFAULT_BANDS)
        _check(
            math.isfinite(self.duration_s) and self.duration_s >= shortest,
            f"duration must be at least {shortest:.1f} s (the SSI's shortest record)",
        )
        for t in self.sensitivity_durations_s:
            _check(
                shortest <= t <= self.duration_s,
                f"sensitivity duration {t:g} s must lie in [{shortest:.1f}, {self.duration_s:g}] s",
            )
        try:
            RoadSpec(road_class=self.road_class, speed_kmh=self.speed_kmh)
            self.vehicle(max(d))
        except ParameterError as exc:
            raise StudyError(str(exc)) from None

    @property
    def durations_s(self) -> tuple[float, ...]:
        """All analysed record lengths, ascending, ``duration_s`` last (s)."""
        return tuple(sorted({*self.sensitivity_durations_s, self.duration_s}))

    @property
    def road(self) -> RoadSpec:
        """Road class and speed."""
        return RoadSpec(road_class=self.road_class, speed_kmh=self.speed_kmh)

    def vehicle(self, deflation_pct: float) -> VehicleParams:
        """The vehicle with the studied tyre deflated by ``deflation_pct`` %."""
        return presets.preset(self.preset).with_deflation({self.wheel: deflation_pct})

    def pressure_bar(self, deflation_pct: float) -> float:
        """Inflation pressure of the studied tyre at ``deflation_pct`` % loss (bar)."""
        return self.vehicle(deflation_pct).pressure_bar[CORNERS.index(self.wheel)]

    def to_dict(self) -> dict[str, object]:
        """JSON view."""
        return dataclasses.asdict(self)


def drive_seed(seed: int, k: int) -> int:
    """Road and noise seed of drive ``k`` of a study with master ``seed`` (every deflation)."""
    return int(np.random.SeedSequence([seed, k]).generate_state(1, dtype=np.uint64)[0])


# ----------------------------------------------------------------------------- the model


@dataclass(frozen=True)
class ModelMode:
    """Exact modal parameters of the model, as compared with SSI.

    Attributes
    ----------
    f_hz, f_undamped_hz : float
        Damped-pole and undamped natural frequency (Hz).
    zeta : float
        Damping ratio (-).
    shape : ndarray, shape (4,)
        Real corner shape, fl, fr, rl, rr, largest component +1 (-).
    energy_by_corner : ndarray, shape (4,)
        Share of the measured vibration energy carried by the mode at each corner (%).
    rms_mps2 : float
        RMS modal response: square root of the mode's part of the summed corner
        variances (m/s^2).
    """

    f_hz: float
    f_undamped_hz: float
    zeta: float
    shape: np.ndarray
    energy_by_corner: np.ndarray
    rms_mps2: float

    @property
    def energy_pct(self) -> float:
        """Share of the measured vibration energy (%)."""
        return float(self.energy_by_corner.sum())

    def to_dict(self) -> dict[str, object]:
        """JSON view."""
        return {
            "f_hz": self.f_hz,
            "f_undamped_hz": self.f_undamped_hz,
            "zeta": self.zeta,
            "shape": _corner_dict(self.shape),
            "energy_pct": self.energy_pct,
            "energy_by_corner": _corner_dict(self.energy_by_corner),
            "rms_mps2": self.rms_mps2,
        }


def _corner_dict(values: Iterable[float]) -> dict[str, float]:
    return {c: float(v) for c, v in zip(CORNERS, values, strict=True)}


def _pole_groups(params: VehicleParams, lam: np.ndarray, vec: np.ndarray) -> dict[str, tuple]:
    """Per label: indices of its upper pole(s) in ``lam`` and the basis change within them.

    A wheel-hop mode whose wheel holds less than 80 % of its axle's wheel energy
    belongs to a near-degenerate pair; the pair is then expressed in the basis
    localised on the two wheels (as :func:`generator.modal_analysis` does), and
    each label gets one column of that basis.
    """
    modes = modes_by_label(params)
    masses = np.array([*params.unsprung_mass_kg])
    pole_of = {lab: int(np.argmin(np.abs(lam - m.eigenvalue))) for lab, m in modes.items()}
    groups: dict[str, tuple] = {lab: ((p,), np.eye(1), 0) for lab, p in pole_of.items()}
    for left, right in (("wheel_fl", "wheel_fr"), ("wheel_rl", "wheel_rr")):
        wheels = [CORNERS.index(left[-2:]), CORNERS.index(right[-2:])]
        poles = (pole_of[left], pole_of[right])
        energy = masses[wheels, None] * np.abs(vec[3 + np.array(wheels)][:, poles]) ** 2
        own = np.diag(energy) / energy.sum(axis=0)
        if own.min() < 0.8:
            basis = np.linalg.inv(vec[3 + np.array(wheels)][:, poles])
            groups[left], groups[right] = (poles, basis, 0), (poles, basis, 1)
    return groups


def model_modes(
    params: VehicleParams, road: RoadSpec, fs_hz: float, duration_s: float, noise: float
) -> dict[str, ModelMode]:
    """Exact modes of the vehicle with their modal energies on a given road.

    Parameters
    ----------
    params : VehicleParams
        The vehicle at its tyre pressures.
    road : RoadSpec
        Road class and speed (sets the road cross-spectrum).
    fs_hz, duration_s : float
        Sample rate (Hz) and length (s) of the drives: the frequency grid of the
        simulated roads, ``k / duration_s`` below ``fs_hz / 2``.
    noise : float
        Sensor noise over channel RMS (-); adds ``noise^2`` to the total energy.

    Returns
    -------
    dict of str to ModelMode
        One entry per label of :data:`features.labels.LABELS`.
    """
    ss = state_space(params, outputs=("body_acc",), inputs="road_disp")
    lam, vec = np.linalg.eig(ss.A)
    out_modal, in_modal = ss.C @ vec, np.linalg.solve(vec, ss.B)
    n = round(duration_s * fs_hz)
    f = np.fft.rfftfreq(n, 1.0 / fs_hz)
    f = f[(f > 0) & (f < fs_hz / 2)]
    track = params.half_track_front_m + params.half_track_rear_m
    s_u = road.input_psd(f, params.wheelbase_m, track)  # (nf, 4, 4), m^2/Hz
    resolvent = 1.0 / (2j * np.pi * f[:, None] - lam[None, :])  # (nf, 14)
    h = np.einsum("cp,fp,pm->fcm", out_modal, resolvent, in_modal) + ss.D[None]
    hs_conj = (h @ s_u).conj()  # conj(H S), (nf, 4, 4)
    df = fs_hz / n
    total = float(np.real(np.einsum("fcm,fcm->", h @ s_u, h.conj())) * df) * (1.0 + noise**2)

    def corner_variance(poles: tuple[int, ...], basis: np.ndarray, k: int) -> np.ndarray:
        # Mode k of the group plus its conjugate partner: Re sum_f (H_k S H^H)_cc df.
        var = np.zeros(4)
        for part in (lambda z: z, np.conj):
            idx = [int(np.argmin(np.abs(lam - part(lam[p])))) for p in poles]
            b = part(basis)
            outs = out_modal[:, idx] @ b[:, k]
            ins = np.linalg.solve(b, resolvent[:, idx, None] * in_modal[idx][None])[:, k]
            var += np.real(np.einsum("c,fm,fcm->c", outs, ins, hs_conj)) * df
        return var

    modes = modes_by_label(params)
    out = {}
    for label, (poles, basis, k) in _pole_groups(params, lam, vec).items():
        var = corner_variance(poles, basis, k)
        m = modes[label]
        out[label] = ModelMode(
            f_hz=m.f_hz,
            f_undamped_hz=m.f_undamped_hz,
            zeta=m.zeta,
            shape=np.array([m.shape[c] for c in CORNERS]),
            energy_by_corner=100.0 * var / total,
            rms_mps2=float(np.sqrt(max(var.sum(), 0.0))),
        )
    return out


# ----------------------------------------------------------------------------- drives


def _corner_split(analysis: Analysis) -> dict[tuple[str, float], np.ndarray]:
    """Per (band, f_hz) of a selected mode: the split of its energy over the corners (-).

    From the decomposition of the output variance of the cluster's pole nearest
    to the mode's medians (:func:`features.energy.mode_variance`), normalised to
    sum 1; the mode's total comes from the analysis.
    """
    split = {}
    for band in analysis.identification.bands:
        for mode in band.modes:
            v = mode_variance(band.ssi, mode.order, mode.index)
            split[(band.band.name, mode.f_hz)] = v / v.sum() if v.sum() != 0 else v * np.nan
    return split


def analysis_record(analysis: Analysis) -> dict[str, dict[str, Any]]:
    """The labelled modes of one analysed record as plain numbers.

    Returns
    -------
    dict
        Per label found: ``f_hz``, ``zeta``, ``shape`` (4 floats), ``energy_pct``,
        ``energy_by_corner`` (4 floats, %), ``rms_mps2`` (m/s^2) and ``merged``.
    """
    total = float(np.sum(analysis.rms**2))
    split = _corner_split(analysis)
    record = {}
    for label, mode in analysis.by_label().items():
        corners = mode.energy_pct * split.get((mode.band, mode.f_hz), np.full(4, np.nan))
        record[label] = {
            "f_hz": mode.f_hz,
            "zeta": mode.zeta,
            "shape": [float(v) for v in mode.shape],
            "energy_pct": mode.energy_pct,
            "energy_by_corner": [float(v) for v in corners],
            "rms_mps2": math.sqrt(max(mode.energy_pct, 0.0) / 100.0 * total),
            "merged": bool(mode.merged),
        }
    return record


def _simulate(config: StudyConfig, deflation_pct: float, k: int) -> np.ndarray:
    drive = simulate_drive(
        config.vehicle(deflation_pct),
        speed_kmh=config.speed_kmh,
        road_class=config.road_class,
        duration_s=config.duration_s,
        fs_hz=config.fs_hz,
        noise=config.noise,
        seed=drive_seed(config.seed, k),
    )
    return drive.acc


def run_drive(config: StudyConfig, task: tuple[float, int]) -> dict[float, dict]:
    """Simulate drive ``k`` at ``deflation_pct`` and analyse its first ``T`` s for every T.

    Parameters
    ----------
    config : StudyConfig
        The study.
    task : (float, int)
        ``(deflation_pct, k)``.

    Returns
    -------
    dict of float to dict
        :func:`analysis_record` per analysed duration (s).
    """
    deflation_pct, k = task
    acc = _simulate(config, deflation_pct, k)
    out = {}
    for t in config.durations_s:
        n = round(t * config.fs_hz)
        out[t] = analysis_record(analyse(acc[:n], config.fs_hz, method=config.method))
    return out


def _pin_blas_threads() -> None:
    """One BLAS thread per worker, so that W workers use W cores."""
    from threadpoolctl import threadpool_limits

    threadpool_limits(1)


def _run_drives(config: StudyConfig, progress: Callable[[int], object] | None) -> list[dict]:
    tasks = [(d, k) for d in config.deflations_pct for k in range(config.seeds)]
    work = partial(run_drive, config)
    workers = min(config.workers, len(tasks))
    results = []
    if workers <= 1:
        from threadpoolctl import threadpool_limits

        with threadpool_limits(1):
            for task in tasks:
                results.append(work(task))
                if progress:
                    progress(1)
        return results
    chunk = max(1, len(tasks) // (8 * workers))
    with ProcessPoolExecutor(max_workers=workers, initializer=_pin_blas_threads) as pool:
        for result in pool.map(work, tasks, chunksize=chunk):
            results.append(result)
            if progress:
                progress(1)
    return results


# ----------------------------------------------------------------------------- statistics


def _stats(values: Sequence[float]) -> dict[str, float | int | None]:
    """Mean, sample standard deviation, median, robust std and count of finite values.

    The robust standard deviation is ``1.4826 MAD`` (the median absolute deviation
    scaled to equal the standard deviation of a normal distribution): unlike
    ``std``, a few mislabelled or spurious modes do not inflate it.
    """
    x = np.asarray([v for v in values if v is not None and np.isfinite(v)], dtype=float)
    if x.size == 0:
        return {"mean": None, "std": None, "median": None, "robust_std": None, "n": 0}
    median = float(np.median(x))
    return {
        "mean": float(x.mean()),
        "std": float(x.std(ddof=1)) if x.size > 1 else None,
        "median": median,
        "robust_std": ROBUST_SCALE * float(np.median(np.abs(x - median))) if x.size > 1 else None,
        "n": int(x.size),
    }


def _aligned_shape(shape: Sequence[float], reference: np.ndarray) -> np.ndarray:
    """A shape scaled (sign included) by least squares onto the model's shape (-)."""
    s = np.asarray(shape, dtype=float)
    return s * float(s @ reference) / float(s @ s)


def mode_statistics(
    found: list[dict[str, Any]], n_drives: int, model: ModelMode
) -> dict[str, object]:
    """SSI statistics of one label at one deflation and duration.

    Parameters
    ----------
    found : list of dict
        :func:`analysis_record` entries of the drives in which the label was found.
    n_drives : int
        Drives analysed.
    model : ModelMode
        The model's mode (reference for shape alignment and MAC).

    Returns
    -------
    dict
        ``detection_rate``, ``merged_rate`` (share of the detections that stand
        for both wheels of an axle), statistics of every :data:`QUANTITIES` and
        per-corner statistics of ``shape`` (aligned to the model's shape by least
        squares) and ``energy_by_corner``.
    """
    out: dict[str, object] = {
        "detection_rate": len(found) / n_drives,
        "merged_rate": (sum(r["merged"] for r in found) / len(found)) if found else None,
    }
    ref = model.shape
    for q in ("f_hz", "zeta", "energy_pct", "rms_mps2"):
        out[q] = _stats([r[q] for r in found])
    shapes = np.array([_aligned_shape(r["shape"], ref) for r in found]).reshape(-1, 4)
    macs = [float((s @ ref) ** 2 / ((s @ s) * (ref @ ref))) for s in shapes]
    out["mac"] = _stats(macs)
    out["shape"] = {c: _stats(shapes[:, j]) for j, c in enumerate(CORNERS)}
    corners = np.array([r["energy_by_corner"] for r in found]).reshape(-1, 4)
    out["energy_by_corner"] = {c: _stats(corners[:, j]) for j, c in enumerate(CORNERS)}
    return out


def _model_value(model: ModelMode, quantity: str) -> float:
    return 1.0 if quantity == "mac" else float(getattr(model, quantity))


def _slope_per_10(x: np.ndarray, y: np.ndarray) -> tuple[float, float]:
    """Least-squares slope of ``y`` per 10 % deflation and its standard error."""
    if x.size < 3 or np.ptp(x) == 0:
        slope = float(np.polyfit(x, y, 1)[0]) * 10 if np.ptp(x) > 0 and x.size >= 2 else math.nan
        return slope, math.nan
    coef, cov = np.polyfit(x, y, 1, cov="unscaled")
    resid = y - np.polyval(coef, x)
    sigma2 = float(resid @ resid) / (x.size - 2)
    return 10.0 * float(coef[0]), 10.0 * math.sqrt(sigma2 * float(cov[0, 0]))


def _pooled_std(groups: list[list[float]]) -> float:
    """Standard deviation pooled over groups about their own means."""
    ss, dof = 0.0, 0
    for g in groups:
        x = np.asarray([v for v in g if np.isfinite(v)], dtype=float)
        if x.size > 1:
            ss += float(((x - x.mean()) ** 2).sum())
            dof += x.size - 1
    return math.sqrt(ss / dof) if dof > 0 else math.nan


def _pooled_robust_std(groups: list[list[float]]) -> float:
    """``1.4826 x`` the median absolute deviation of all values from their group's median."""
    dev = []
    for g in groups:
        x = np.asarray([v for v in g if np.isfinite(v)], dtype=float)
        if x.size > 1:
            dev.extend(np.abs(x - np.median(x)))
    return ROBUST_SCALE * float(np.median(dev)) if dev else math.nan


def sensitivity(
    config: StudyConfig,
    models: dict[float, dict[str, ModelMode]],
    per_drive: dict[float, dict[float, list[dict]]],
) -> dict[str, dict[str, dict[str, object]]]:
    """Change per 10 % deflation against the single-drive SSI scatter, per label and quantity.

    Returns
    -------
    dict
        ``[label][quantity]`` with ``model_change_per_10pct`` (model slope),
        ``model_change_per_10pct_rel`` (relative to the least deflated case, %),
        ``ssi_change_per_10pct`` and its standard error (slope of the individual
        estimates at ``duration_s``), and per duration (s): ``std`` (pooled over
        deflations), ``ratio`` = ``|model slope| / std`` and
        ``detectable_deflation_pct`` = ``2 std / |model slope per %|``, the
        deflation that moves the feature by two single-drive standard deviations.
    """
    d = np.asarray(config.deflations_pct)
    out: dict[str, dict[str, dict[str, object]]] = {}
    for label in LABELS:
        out[label] = {}
        for q in ("f_hz", "zeta", "energy_pct", "rms_mps2"):
            y = np.array([getattr(models[v][label], q) for v in d])
            slope = _slope_per_10(d, y)[0] if d.size > 1 else math.nan
            rows = [
                (v, r[label][q]) for v in d for r in per_drive[v][config.duration_s] if label in r
            ]
            xs = np.array([a for a, _ in rows], dtype=float)
            ys = np.array([b for _, b in rows], dtype=float)
            ssi_slope, ssi_se = _slope_per_10(xs, ys) if len(rows) > 2 else (math.nan, math.nan)
            entry: dict[str, object] = {
                "model_change_per_10pct": slope,
                "model_change_per_10pct_rel": 100.0 * slope / y[0] if y[0] else math.nan,
                "ssi_change_per_10pct": ssi_slope,
                "ssi_change_per_10pct_se": ssi_se,
                "by_duration": {},
            }
            for t in config.durations_s:
                groups = [[r[label][q] for r in per_drive[v][t] if label in r] for v in d]
                std, robust = _pooled_std(groups), _pooled_robust_std(groups)
                ratio = abs(slope) / std if std > 0 else math.nan
                ratio_robust = abs(slope) / robust if robust > 0 else math.nan
                entry["by_duration"][_key(t)] = {
                    "std": std,
                    "robust_std": robust,
                    "ratio": ratio,
                    "ratio_robust": ratio_robust,
                    "detectable_deflation_pct": 20.0 / ratio if ratio > 0 else math.inf,
                    "detectable_deflation_pct_robust": (
                        20.0 / ratio_robust if ratio_robust > 0 else math.inf
                    ),
                    "detection_rate": float(np.mean([len(g) for g in groups]) / config.seeds),
                }
            out[label][q] = entry
    return out


def _key(t: float) -> str:
    return f"{t:g}"


# ----------------------------------------------------------------------------- the study


@dataclass
class StudyResult:
    """What :func:`run_study` computed (``summary`` is what ``study.json`` holds)."""

    config: StudyConfig
    summary: dict[str, object]
    models: dict[float, dict[str, ModelMode]]
    per_drive: dict[float, dict[float, list[dict]]]
    stabilization: dict[float, Analysis] = field(repr=False)
    figures: list[Path] = field(default_factory=list)


def _table2(config: StudyConfig, healthy: dict[str, ModelMode]) -> list[dict[str, object]]:
    rows = []
    for label in LABELS:
        f_paper, z_paper = PAPER_TABLE2[label]
        m = healthy[label]
        rows.append(
            {
                "label": label,
                "paper_f_undamped_hz": f_paper,
                "paper_zeta": z_paper,
                "model_f_undamped_hz": m.f_undamped_hz,
                "model_zeta": m.zeta,
                "model_f_hz": m.f_hz,
                "f_diff_pct": 100.0 * (m.f_undamped_hz / f_paper - 1.0),
                "zeta_diff_pct": 100.0 * (m.zeta / z_paper - 1.0),
            }
        )
    return rows


def _baseline(summary_deflations: list[dict], duration: float) -> list[dict[str, object]]:
    healthy = summary_deflations[0]
    rows = []
    for label, (f_paper, z_paper) in PAPER_SSI_BASELINE.items():
        ssi = healthy["ssi"][_key(duration)][label]
        rows.append(
            {
                "label": label,
                "paper_f_hz": f_paper,
                "paper_zeta": z_paper,
                "model_f_hz": healthy["model"][label]["f_hz"],
                "model_zeta": healthy["model"][label]["zeta"],
                "ssi_f_hz": ssi["f_hz"],
                "ssi_zeta": ssi["zeta"],
                "ssi_detection_rate": ssi["detection_rate"],
            }
        )
    return rows


def _deflation_summary(
    config: StudyConfig, deflation: float, model: dict[str, ModelMode], drives: dict[float, list]
) -> dict[str, object]:
    ssi = {}
    for t in config.durations_s:
        records = drives[t]
        ssi[_key(t)] = {
            label: mode_statistics([r[label] for r in records if label in r], len(records), m)
            for label, m in model.items()
        }
    return {
        "deflation_pct": deflation,
        "pressure_bar": config.pressure_bar(deflation),
        "model": {label: m.to_dict() for label, m in model.items()},
        "ssi": ssi,
    }


def _json_ready(value: object) -> object:
    """Plain JSON: NaN and infinities become null, numpy scalars floats."""
    if isinstance(value, dict):
        return {str(k): _json_ready(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_json_ready(v) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def run_study(
    config: StudyConfig,
    report_dir: str | os.PathLike[str] | None = None,
    progress: Callable[[int], object] | None = None,
) -> StudyResult:
    """Run the study; with ``report_dir``, write ``study.json`` and the figures there.

    Parameters
    ----------
    config : StudyConfig
        The study.
    report_dir : path, optional
        Output folder (created); files are written atomically.
    progress : callable, optional
        Called with 1 after every drive.

    Returns
    -------
    StudyResult
    """
    models = {
        d: model_modes(
            config.vehicle(d), config.road, config.fs_hz, config.duration_s, config.noise
        )
        for d in config.deflations_pct
    }
    results = _run_drives(config, progress)
    per_drive: dict[float, dict[float, list[dict]]] = {
        d: {t: [] for t in config.durations_s} for d in config.deflations_pct
    }
    tasks = [(d, k) for d in config.deflations_pct for k in range(config.seeds)]
    for (d, _), result in zip(tasks, results, strict=True):
        for t, record in result.items():
            per_drive[d][t].append(record)
    deflations = [
        _deflation_summary(config, d, models[d], per_drive[d]) for d in config.deflations_pct
    ]
    summary = {
        "schema": SCHEMA_VERSION,
        "config": config.to_dict(),
        "definitions": DEFINITIONS,
        "vehicle": config.vehicle(0.0).to_dict(),
        "table2": _table2(config, models[config.deflations_pct[0]]),
        "ssi_baseline": _baseline(deflations, config.duration_s),
        "deflations": deflations,
        "sensitivity": sensitivity(config, models, per_drive),
    }
    stab = {
        d: analyse(_simulate(config, d, 0), config.fs_hz, method=config.method)
        for d in config.stabilization_deflations_pct
    }
    result = StudyResult(config, _json_ready(summary), models, per_drive, stab)  # type: ignore[arg-type]
    if report_dir is not None:
        write_report(result, report_dir)
    return result


DEFINITIONS = {
    "f_hz": "natural frequency |lambda| / 2 pi of the damped pole (Hz); SSI identifies this",
    "f_undamped_hz": "sqrt(eig(M^-1 K)) / 2 pi (Hz), what the paper's Table 2 lists",
    "zeta": "damping ratio -Re(lambda) / |lambda| (-)",
    "shape": "real corner shape fl, fr, rl, rr (-); model: largest +1; SSI: scaled onto the "
    "model's shape by least squares",
    "mac": "modal assurance criterion of the SSI shape with the model's shape (-)",
    "energy_pct": "share of the measured vibration energy (sum of the corner variances) (%)",
    "energy_by_corner": "energy_pct split over the four corners (%)",
    "rms_mps2": "shape magnitude: RMS modal response, sqrt of the mode's part of the summed "
    "corner variances (m/s^2)",
    "detection_rate": "share of the drives in which SSI found a mode with this label (-)",
    "merged_rate": "share of the detections that stand for both wheels of an axle (-)",
    "stats": "mean, std (sample, ddof 1), median and n over the drives where the mode was found",
    "sensitivity": "model slope per 10 % deflation against the SSI std pooled over deflations; "
    "detectable_deflation_pct = 2 std / |slope per %|",
}


# ----------------------------------------------------------------------------- output


def write_report(result: StudyResult, report_dir: str | os.PathLike[str]) -> list[Path]:
    """Write ``study.json`` and every figure into ``report_dir`` (atomically)."""
    folder = Path(report_dir)
    folder.mkdir(parents=True, exist_ok=True)
    text = json.dumps(result.summary, indent=1, allow_nan=False)
    atomic_write_bytes(folder / "study.json", (text + "\n").encode())
    result.figures = write_figures(result, folder)
    return [folder / "study.json", *result.figures]


def format_summary(result: StudyResult) -> str:
    """Text tables of the study: SSI versus model per deflation, and the sensitivity."""
    cfg = result.config
    s = result.summary
    key = _key(cfg.duration_s)
    lines = [
        f"SSI ({cfg.method}, {cfg.duration_s:g} s, {cfg.seeds} drives) vs model; "
        f"{cfg.wheel} deflated; mean +- std (detection rate)"
    ]
    lines.append(f"{'mode':9s} " + " ".join(f"{d['pressure_bar']:>22.2f}" for d in s["deflations"]))
    for label in LABELS:
        for q, fmt in (("f_hz", "{:.3f}"), ("zeta", "{:.3f}")):
            cells = []
            for d in s["deflations"]:
                st = d["ssi"][key][label]
                mean, std = st[q]["mean"], st[q]["std"]
                model = fmt.format(d["model"][label][q])
                est = "-" if mean is None else fmt.format(mean) + "+-" + fmt.format(std or 0.0)
                cells.append(f"{model}|{est}({st['detection_rate']:.0%})")
            lines.append(f"{label + ' ' + q[0]:9s} " + " ".join(f"{c:>22s}" for c in cells))
    lines.append("")
    lines.append(sensitivity_table(result.summary["sensitivity"], cfg.durations_s))  # type: ignore[arg-type]
    return "\n".join(lines)


def sensitivity_table(table: dict, durations_s: Sequence[float]) -> str:
    """Markdown table: per mode and quantity, model change per 10 % and |change| / std."""
    head = " | ".join(f"std {t:g} s | ratio {t:g} s" for t in durations_s)
    lines = [f"| mode | quantity | model change / 10 % | SSI change / 10 % | {head} |"]
    lines.append("|" + "---|" * (4 + 2 * len(durations_s)))
    for label, per_q in table.items():
        for q in ("f_hz", "zeta", "energy_pct"):
            e = per_q[q]
            rel = _fmt(e["model_change_per_10pct_rel"], 2)
            cells = [f"{_fmt(e['model_change_per_10pct'])} ({rel} %)"]
            cells.append(
                f"{_fmt(e['ssi_change_per_10pct'])} +- {_fmt(e['ssi_change_per_10pct_se'])}"
            )
            for t in durations_s:
                b = e["by_duration"][_key(t)]
                cells += [_fmt(b["std"]), _fmt(b["ratio"], 2)]
            lines.append(f"| {label} | {q} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _fmt(value: float | None, digits: int = 4) -> str:
    if value is None or not np.isfinite(value):
        return "-"
    return f"{value:.{digits}g}"


# ----------------------------------------------------------------------------- figures

SSI_COLOR = "tab:blue"
MODEL_COLOR = "black"
PAPER_COLOR = "tab:red"
QUANTITY_AXES = {
    "f_hz": "frequency (Hz)",
    "zeta": "damping ratio (-)",
    "rms_mps2": "RMS modal response (m/s$^2$)",
    "energy_pct": "modal energy (%)",
}


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def write_figures(result: StudyResult, folder: Path) -> list[Path]:
    """Draw every figure of the report into ``folder``; returns the PNG paths."""
    return [
        plot_modes_vs_pressure(result, BODY_LABELS, folder / "fig4_body_modes.png"),
        plot_modes_vs_pressure(result, WHEEL_LABELS, folder / "fig4_wheel_modes.png"),
        plot_stabilization_cases(result, folder / "fig5_stabilization.png"),
        plot_body_shapes(result, folder / "fig6_body_shapes.png"),
        plot_body_shapes_3d(result, folder / "fig6_body_shapes_3d.png"),
        plot_modal_energy(result, folder / "fig7_modal_energy.png"),
        plot_sensitivity(result, folder / "sensitivity.png"),
    ]


def save_figure(fig: Any, path: Path, dpi: int = 100) -> Path:
    """Save a matplotlib figure as PNG atomically and close it."""
    import matplotlib.pyplot as plt

    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=dpi, format="png")
    plt.close(fig)
    return path


def _study_title(cfg: StudyConfig) -> str:
    return (
        f"'{cfg.preset}' car, {cfg.wheel} tyre deflated; road class {cfg.road_class}, "
        f"{cfg.speed_kmh:g} km/h; {cfg.seeds} drives of {cfg.duration_s:g} s per point, "
        f"{cfg.noise:.0%} sensor noise, SSI-{cfg.method}"
    )


@dataclass(frozen=True)
class Series:
    """One label's quantity across the deflations: model values and SSI statistics.

    Attributes
    ----------
    pressure_bar : ndarray
        Pressure of the deflated tyre (bar).
    model : ndarray
        The model's exact values.
    mean, std, median : ndarray
        SSI statistics over the drives in which the mode was found (NaN if none).
    detection_rate : ndarray
        Share of the drives in which it was found (-).
    """

    pressure_bar: np.ndarray
    model: np.ndarray
    mean: np.ndarray
    std: np.ndarray
    median: np.ndarray
    detection_rate: np.ndarray


def _nan(value: float | None) -> float:
    return math.nan if value is None else float(value)


def series(result: StudyResult, label: str, quantity: str, corners: Sequence[str] = ()) -> Series:
    """Values of ``quantity`` of ``label`` at every deflation, at the study's full duration.

    With ``corners``, the quantity is ``energy_pct`` summed over those corners
    (``energy_by_corner``), for the model and for every drive.
    """
    cfg = result.config
    model, stats, rate = [], [], []
    for d, row in zip(cfg.deflations_pct, result.summary["deflations"], strict=True):  # type: ignore[arg-type]
        st = row["ssi"][_key(cfg.duration_s)][label]
        rate.append(st["detection_rate"])
        if corners:
            idx = [CORNERS.index(c) for c in corners]
            model.append(float(result.models[d][label].energy_by_corner[idx].sum()))
            drives = result.per_drive[d][cfg.duration_s]
            values = [
                sum(r[label]["energy_by_corner"][i] for i in idx) for r in drives if label in r
            ]
            stats.append(_stats(values))
        else:
            model.append(_model_value(result.models[d][label], quantity))
            stats.append(st[quantity])
    return Series(
        pressure_bar=np.array([cfg.pressure_bar(d) for d in cfg.deflations_pct]),
        model=np.array(model),
        mean=np.array([_nan(s["mean"]) for s in stats]),
        std=np.array([_nan(s["std"]) for s in stats]),
        median=np.array([_nan(s["median"]) for s in stats]),
        detection_rate=np.array(rate),
    )


def _pressure_axis(ax: Any, config: StudyConfig, top_label: bool = True) -> None:
    """Pressure (bar) on the x axis, healthy on the left; deflation (%) on a top axis."""
    nominal = config.pressure_bar(0.0)
    pressures = [config.pressure_bar(d) for d in config.deflations_pct]
    pad = 0.05 * max(nominal - min(pressures), 0.2)
    ax.set_xlim(max(pressures) + pad, min(pressures) - pad)
    top = ax.secondary_xaxis(
        "top", functions=(lambda p: 100 * (1 - p / nominal), lambda d: nominal * (1 - d / 100))
    )
    if top_label:
        top.set_xlabel(f"{config.wheel} deflation (%)", fontsize=7)
    top.tick_params(labelsize=6)
    ax.tick_params(labelsize=7)


def _errorbars(ax: Any, s: Series, label: str | None = "SSI mean $\\pm$ std", **kw: Any) -> None:
    kw = {"color": SSI_COLOR, "fmt": "o", "ms": 4, "capsize": 3, "lw": 1.2} | kw
    ax.errorbar(s.pressure_bar, s.mean, yerr=s.std, label=label, **kw)


def _paper_markers(ax: Any, label: str, quantity: str, nominal_bar: float) -> None:
    """The paper's Table 2 (square) and SSI baseline (star) values at nominal pressure."""
    column = {"f_hz": 0, "zeta": 1}.get(quantity)
    if column is None:
        return
    ax.plot(
        nominal_bar,
        PAPER_TABLE2[label][column],
        "s",
        mfc="none",
        color=PAPER_COLOR,
        label="paper Table 2",
    )
    if label in PAPER_SSI_BASELINE:
        ax.plot(
            nominal_bar,
            PAPER_SSI_BASELINE[label][column],
            "*",
            ms=9,
            color=PAPER_COLOR,
            label="paper SSI (baseline)",
        )


def plot_modes_vs_pressure(result: StudyResult, labels: Sequence[str], path: Path) -> Path:
    """Figure 4 analogue: frequency, damping ratio and RMS modal response vs pressure.

    One column per label; the model's exact values as lines (the undamped
    frequency dashed), the SSI mean +- std and median over the drives, the
    paper's Table 2 and SSI baseline values as markers at nominal pressure.
    """
    plt = _pyplot()
    cfg = result.config
    rows = ("f_hz", "zeta", "rms_mps2")
    fig, axes = plt.subplots(3, len(labels), figsize=(3.0 * len(labels), 7.6), squeeze=False)
    for j, label in enumerate(labels):
        for i, q in enumerate(rows):
            ax = axes[i, j]
            s = series(result, label, q)
            ax.plot(s.pressure_bar, s.model, color=MODEL_COLOR, lw=1.5, label="model (exact)")
            if q == "f_hz":
                undamped = [result.models[d][label].f_undamped_hz for d in cfg.deflations_pct]
                ax.plot(
                    s.pressure_bar, undamped, color="0.5", ls="--", lw=1, label="model, undamped"
                )
            _errorbars(ax, s)
            ax.plot(s.pressure_bar, s.median, "x", ms=5, color="0.2", label="SSI median")
            _paper_markers(ax, label, q, cfg.pressure_bar(0.0))
            _pressure_axis(ax, cfg, top_label=i == 0)
            if i == 0:
                rel = result.summary["sensitivity"][label]["f_hz"]["model_change_per_10pct_rel"]
                found = ", ".join(f"{r:.0%}" for r in s.detection_rate)
                ax.set_title(
                    f"{label}: model f {_nan(rel):+.2f} % per 10 %\nfound in {found}", fontsize=8
                )
            if j == 0:
                ax.set_ylabel(QUANTITY_AXES[q], fontsize=8)
            if i == len(rows) - 1:
                ax.set_xlabel(f"{cfg.wheel} tyre pressure (bar)", fontsize=8)
    handles, names = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, names, loc="lower center", ncol=len(names), fontsize=8, frameon=False)
    fig.suptitle(_study_title(cfg), fontsize=9)
    fig.tight_layout(rect=(0, 0.035, 1, 0.97))
    return save_figure(fig, path)


def _stabilization_panel(
    ax: Any, band: Any, analysis: Analysis, model: dict[str, ModelMode], xlim: tuple[float, float]
) -> None:
    """One band's stabilization diagram over its mean PSD, model and selected modes marked."""
    from scipy.signal import welch

    st = band.stabilization
    nperseg = min(
        band.data.shape[0], 2 ** math.ceil(math.log2(10 * band.fs_hz / band.band.f_lo_hz))
    )
    f_psd, psd = welch(band.data, fs=band.fs_hz, nperseg=nperseg, axis=0)
    keep = (f_psd >= xlim[0]) & (f_psd <= xlim[1])
    twin = ax.twinx()
    mean_psd = psd[keep].mean(axis=1)
    twin.semilogy(f_psd[keep], mean_psd, color="0.75", lw=1.0)
    twin.set_ylim(mean_psd.max() * 1e-3, mean_psd.max() * 2)
    twin.tick_params(axis="y", labelsize=6, colors="0.5")
    ax.set_zorder(twin.get_zorder() + 1)
    ax.patch.set_visible(False)
    shown = (st.f_hz >= xlim[0]) & (st.f_hz <= xlim[1])
    kinds = (
        (shown & ~st.physical, ".", "0.7", "rejected pole"),
        (shown & st.physical & ~st.stable, "x", "tab:orange", "physical, not stable"),
        (shown & st.stable, "o", SSI_COLOR, "stable pole"),
    )
    for mask, marker, colour, name in kinds:
        ax.plot(
            st.f_hz[mask],
            st.order[mask],
            marker,
            ms=3 if marker != "." else 2,
            mfc="none",
            color=colour,
            label=name,
        )
    for m in model.values():
        if xlim[0] <= m.f_hz <= xlim[1]:
            ax.axvline(m.f_hz, color=MODEL_COLOR, ls=":", lw=1.0)
    names = {(m.band, m.f_hz): m.label or "unlabelled" for m in analysis.modes}
    lines = []
    for mode in band.modes:
        ax.axvline(mode.f_hz, color=PAPER_COLOR, lw=1.2)
        lines.append(
            f"{names.get((band.band.name, mode.f_hz), '?')}: "
            f"{mode.f_hz:.2f} Hz, \u03b6 {mode.zeta:.2f}"
        )
    ax.text(
        0.99,
        0.03,
        "\n".join(lines) or "no mode selected",
        transform=ax.transAxes,
        ha="right",
        va="bottom",
        fontsize=6,
        color=PAPER_COLOR,
        bbox={"facecolor": "white", "alpha": 0.85, "edgecolor": "0.8"},
    )
    ax.set_xlim(*xlim)
    ax.tick_params(labelsize=7)


def plot_stabilization_cases(result: StudyResult, path: Path) -> Path:
    """Figure 5 analogue: stabilization diagrams of drive 0 at the chosen deflations.

    Rows are the deflations, columns the body and wheel-hop bands; selected modes
    red (listed with their labels), the model's damped poles dotted black, the
    band signal's mean PSD grey behind (right axis, (m/s^2)^2/Hz).
    """
    plt = _pyplot()
    cfg = result.config
    cases = sorted(result.stabilization)
    fig, axes = plt.subplots(len(cases), 2, figsize=(10, 2.5 * len(cases) + 0.9), squeeze=False)
    limits = {"body": (0.0, 3.5), "wheel": (6.0, 16.0)}
    for i, d in enumerate(cases):
        analysis = result.stabilization[d]
        model = model_modes(cfg.vehicle(d), cfg.road, cfg.fs_hz, cfg.duration_s, cfg.noise)
        for j, band in enumerate(analysis.identification.bands[:2]):
            ax = axes[i, j]
            xlim = limits.get(band.band.name, (band.band.f_lo_hz, band.band.f_hi_hz))
            _stabilization_panel(ax, band, analysis, model, xlim)
            state = "healthy" if d == 0 else f"{cfg.wheel} -{d:g} %"
            ax.set_title(
                f"{cfg.pressure_bar(d):.2f} bar ({state}): {band.band.name} band",
                fontsize=8,
                loc="left",
            )
            ax.set_ylabel("model order (-)", fontsize=7)
            if i == len(cases) - 1:
                ax.set_xlabel("frequency (Hz)", fontsize=8)
    handles, names = axes[0, 0].get_legend_handles_labels()
    handles += [
        plt.Line2D([], [], color=PAPER_COLOR, lw=1.2),
        plt.Line2D([], [], color=MODEL_COLOR, ls=":", lw=1),
        plt.Line2D([], [], color="0.75", lw=1),
    ]
    names += ["selected mode", "model pole", "mean PSD (right axis, (m/s$^2$)$^2$/Hz)"]
    fig.legend(handles, names, loc="lower center", ncol=6, fontsize=7, frameon=False)
    fig.suptitle(f"Stabilization diagrams of drive 0; {_study_title(cfg)}", fontsize=8)
    fig.tight_layout(rect=(0, 0.035, 1, 0.97))
    return save_figure(fig, path)


def _mean_shape(result: StudyResult, d: float, label: str) -> tuple[np.ndarray, np.ndarray]:
    """SSI mean and std of a label's corner shape at deflation ``d`` (model-aligned)."""
    row = result.summary["deflations"][result.config.deflations_pct.index(d)]
    shape = row["ssi"][_key(result.config.duration_s)][label]["shape"]
    mean = np.array([_nan(shape[c]["mean"]) for c in CORNERS])
    std = np.array([_nan(shape[c]["std"]) for c in CORNERS])
    return mean, std


def plot_body_shapes(result: StudyResult, path: Path) -> Path:
    """Figure 6 analogue: body mode shapes (model and SSI) and the energy distribution.

    Left: per body mode, the corner components of the model's shape and of the
    SSI shapes (mean and std, each scaled onto the model's shape by least
    squares) at the least and the most deflated case, signs as at the first.
    Right: each mode's share of the vibration energy, model and SSI mean +- std.
    """
    plt = _pyplot()
    cfg = result.config
    cases = (cfg.deflations_pct[0], cfg.deflations_pct[-1])
    fig, axes = plt.subplots(1, 4, figsize=(15, 4.0), gridspec_kw={"width_ratios": [1, 1, 1, 1.6]})
    x = np.arange(4)
    colours = ((SSI_COLOR, MODEL_COLOR), ("tab:orange", PAPER_COLOR))
    for ax, label in zip(axes[:3], BODY_LABELS, strict=True):
        reference = result.models[cases[0]][label].shape
        for k, d in enumerate(cases):
            model = result.models[d][label].shape
            sign = 1.0 if model @ reference >= 0 else -1.0
            mean, std = _mean_shape(result, d, label)
            pos = x + (k - 0.5) * 0.38
            p = f"{cfg.pressure_bar(d):.2f} bar"
            ax.bar(
                pos,
                sign * mean,
                0.36,
                yerr=std,
                color=colours[k][0],
                alpha=0.7,
                capsize=2,
                label=f"SSI, {p}",
            )
            ax.plot(pos, sign * model, "_", ms=14, mew=2, color=colours[k][1], label=f"model, {p}")
        m = result.models[cases[0]][label]
        ax.set_title(f"{label}: model {m.f_hz:.3f} Hz, \u03b6 {m.zeta:.3f}", fontsize=8)
        ax.axhline(0, color="0.5", lw=0.8)
        ax.set_xticks(x, CORNERS)
        ax.set_ylim(-1.5, 1.5)
        ax.tick_params(labelsize=7)
    axes[0].set_ylabel("corner shape (-)", fontsize=8)
    axes[0].legend(fontsize=6, loc="lower left")
    _energy_distribution(axes[3], result, cases)
    fig.suptitle(f"Body mode shapes and energy distribution; {_study_title(cfg)}", fontsize=8)
    fig.tight_layout(rect=(0, 0, 1, 0.95))
    return save_figure(fig, path)


def _energy_distribution(ax: Any, result: StudyResult, cases: Sequence[float]) -> None:
    cfg = result.config
    x = np.arange(len(LABELS))
    width = 0.8 / (2 * len(cases))
    colours = (("0.3", SSI_COLOR), (PAPER_COLOR, "tab:orange"))
    for k, d in enumerate(cases):
        row = result.summary["deflations"][cfg.deflations_pct.index(d)]
        st = row["ssi"][_key(cfg.duration_s)]
        model = [result.models[d][lab].energy_pct for lab in LABELS]
        mean = [_nan(st[lab]["energy_pct"]["mean"]) for lab in LABELS]
        std = [_nan(st[lab]["energy_pct"]["std"]) for lab in LABELS]
        p = f"{cfg.pressure_bar(d):.2f} bar"
        ax.bar(x + (2 * k - 1.5) * width, model, width, color=colours[k][0], label=f"model, {p}")
        ax.bar(
            x + (2 * k - 0.5) * width,
            mean,
            width,
            yerr=std,
            capsize=2,
            color=colours[k][1],
            label=f"SSI, {p}",
        )
    ax.set_xticks(x, [lab.replace("wheel_", "wheel\n") for lab in LABELS])
    ax.set_ylabel("share of vibration energy (%)", fontsize=8)
    ax.set_title("modal energy (a merged wheel pair counts for both labels)", fontsize=8)
    ax.tick_params(labelsize=7)
    ax.legend(fontsize=6, ncol=2)


@dataclass(frozen=True)
class _ShapeView:
    """What :func:`features.plots.plot_mode_shapes` needs of a mode."""

    label: str
    f_hz: float
    zeta: float
    shape: np.ndarray
    energy_pct: float


def plot_body_shapes_3d(result: StudyResult, path: Path) -> Path:
    """SSI mean body mode shapes at the least deflation, drawn on the car (3-D view)."""
    import tempfile

    from features.plots import plot_mode_shapes

    cfg = result.config
    d = cfg.deflations_pct[0]
    st = result.summary["deflations"][0]["ssi"][_key(cfg.duration_s)]
    views = []
    for label in BODY_LABELS:
        mean, _ = _mean_shape(result, d, label)
        s = st[label]
        if np.all(np.isfinite(mean)) and s["f_hz"]["mean"] is not None:
            shape = mean / np.max(np.abs(mean))
            views.append(
                _ShapeView(
                    label,
                    s["f_hz"]["mean"],
                    s["zeta"]["mean"],
                    shape,
                    _nan(s["energy_pct"]["mean"]),
                )
            )
    title = (
        f"SSI mean body mode shapes at {cfg.pressure_bar(d):.2f} bar, {cfg.seeds} drives "
        "(energy: mean share of the vibration energy)"
    )
    # plot_mode_shapes picks the format from the suffix: draw to a .png, then move atomically.
    with tempfile.TemporaryDirectory(prefix="study-") as folder:
        tmp = Path(folder) / "shapes.png"
        plot_mode_shapes(views, tmp, title=title)
        atomic_write_bytes(path, tmp.read_bytes())
    return path


def plot_modal_energy(result: StudyResult, path: Path) -> Path:
    """Figure 7 analogue: change of modal energy with pressure, front against rear.

    Panels: (a) the roll mode's energy at the deflated axle's corners and at the
    other axle's; (b) the deflated axle's wheel-hop modes; (c) the other axle's;
    (d) bounce and pitch. Each curve is the change from the least deflated case,
    in percentage points of the vibration energy (the paper plots energy
    differences); model lines and SSI mean +- std (single-drive scatter).
    """
    plt = _pyplot()
    cfg = result.config
    axle = cfg.wheel[0]
    near = tuple(c for c in CORNERS if c[0] == axle)
    far = tuple(c for c in CORNERS if c[0] != axle)
    panels = (
        ("(a) roll mode, by axle", [("roll", near), ("roll", far)]),
        ("(b) wheel hop, deflated axle", [(f"wheel_{c}", ()) for c in near]),
        ("(c) wheel hop, other axle", [(f"wheel_{c}", ()) for c in far]),
        ("(d) bounce and pitch", [("bounce", ()), ("pitch", ())]),
    )
    fig, axes = plt.subplots(2, 2, figsize=(11, 9.6))
    for ax, (title, curves) in zip(axes.flat, panels, strict=True):
        for k, (label, corners) in enumerate(curves):
            s = series(result, label, "energy_pct", corners)
            name = label + (f" at {'+'.join(corners)}" if corners else "")
            colour = ("tab:blue", "tab:orange")[k]
            ax.plot(
                s.pressure_bar,
                s.model - s.model[0],
                color=colour,
                lw=1.5,
                label=f"{name}: model (healthy {s.model[0]:.1f} %)",
            )
            shifted = dataclasses.replace(
                s, pressure_bar=s.pressure_bar + (k - 0.5) * 0.015, mean=s.mean - s.mean[0]
            )
            _errorbars(
                ax,
                shifted,
                label=f"{name}: SSI (healthy {s.mean[0]:.1f} %)",
                color=colour,
                mfc="white",
            )
        ax.axhline(0, color="0.5", lw=0.8)
        _pressure_axis(ax, cfg)
        ax.set_title(title, fontsize=9)
        ax.set_xlabel(f"{cfg.wheel} tyre pressure (bar)", fontsize=8)
        ax.set_ylabel("change from healthy (percentage points)", fontsize=8)
        ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=2)
    fig.suptitle(f"Modal energy vs pressure; {_study_title(cfg)}", fontsize=8)
    fig.tight_layout(rect=(0, 0, 1, 0.97))
    return save_figure(fig, path)


def plot_sensitivity(result: StudyResult, path: Path) -> Path:
    """Detectability: |model change per 10 % deflation| over the single-drive SSI std."""
    plt = _pyplot()
    cfg = result.config
    table = result.summary["sensitivity"]
    fig, axes = plt.subplots(1, 3, figsize=(14, 3.9), sharey=True)
    x = np.arange(len(LABELS))
    width = 0.8 / len(cfg.durations_s)
    for ax, q in zip(axes, ("f_hz", "zeta", "energy_pct"), strict=True):
        for k, t in enumerate(cfg.durations_s):
            rows = [table[lab][q]["by_duration"][_key(t)] for lab in LABELS]
            pos = x + (k - (len(cfg.durations_s) - 1) / 2) * width
            ax.bar(pos, [_nan(r["ratio"]) for r in rows], width * 0.9, label=f"{t:g} s (std)")
            ax.plot(
                pos,
                [_nan(r["ratio_robust"]) for r in rows],
                "k_",
                ms=7,
                label="robust std (1.4826 MAD)" if k == 0 else None,
            )
        ax.axhline(1.0, color=PAPER_COLOR, lw=1, ls="--")
        ax.set_yscale("log")
        ax.set_xticks(x, [lab.replace("wheel_", "wheel\n") for lab in LABELS])
        ax.set_title(QUANTITY_AXES[q].split(" (")[0], fontsize=9)
        ax.tick_params(labelsize=7)
    axes[0].set_ylabel("|change per 10 % deflation| / SSI std (-)", fontsize=8)
    axes[0].legend(fontsize=6)
    fig.suptitle(
        f"Single-drive detectability (dashed: one std per 10 %); {_study_title(cfg)}", fontsize=8
    )
    fig.tight_layout(rect=(0, 0, 1, 0.93))
    return save_figure(fig, path)
