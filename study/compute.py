"""The study's computation: configuration, the model's exact modes, the drives, statistics.

:func:`compute` runs a :class:`StudyConfig` and returns a :class:`StudyResult`
whose ``summary`` is what ``study.json`` holds; :mod:`study.report` and
:mod:`study.figures` turn it into files.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from common.workers import prepare_worker
from features.analysis import Analysis, analyse
from features.energy import mode_variance
from features.errors import FeaturesError
from features.identify import min_duration_s
from features.labels import LABELS, BodyGeometry
from features.preprocess import DEFAULT_BANDS
from features.recording import CHANNELS
from features.ssi import METHODS
from generator import RoadSpec, modes_by_label, presets, simulate_drive, state_space
from generator.params import CORNERS, ParameterError, VehicleParams

SCHEMA_VERSION = "tyre-ssi-study/1"
SCALARS = ("f_hz", "zeta", "energy_pct", "rms_mps2", "corner_share")
"""Per-mode scalar quantities with statistics and sensitivities in ``study.json``."""


PAPER_SSI_BASELINE: dict[str, tuple[float, float]] = {
    "bounce": (1.043, 0.2021),
    "pitch": (1.285, 0.2437),
    "roll": (1.587, 0.3032),
}
"""SSI-identified baseline modes of the paper's simulation (text under Figure 3): Hz, -."""

DEFAULT_SENSITIVITY_DURATIONS_S = (30.0, 60.0)
FAILED = "failed"
"""Key of a drive record whose identification raised (holds the message)."""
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
        _check(math.isfinite(self.noise) and self.noise >= 0, "noise must be a finite number >= 0")
        _check(self.method in METHODS, f"method must be one of {', '.join(METHODS)}")
        fs_min = 2 * max(band.lowpass_hz for band in DEFAULT_BANDS)
        _check(
            math.isfinite(self.fs_hz) and self.fs_hz > fs_min,
            f"fs must exceed {fs_min:g} Hz (twice the SSI bands' highest frequency)",
        )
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

    def geometry(self) -> BodyGeometry:
        """The car's body inertia and corner geometry, as the SSI's mode labelling uses it."""
        return BodyGeometry.of(self.vehicle(0.0))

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
    """Per label: its group of upper poles in ``lam``, the basis change within it, its column.

    A body mode is its own group. The two wheel-hop modes of an axle form one
    group expressed in the basis localised on the axle's two wheels (each basis
    vector moves one wheel only), and each wheel label gets its column. For a
    symmetric axle, whose two modes are near-degenerate, this is the split that
    :func:`generator.modal_analysis` reports; when one tyre is deflated the
    natural modes localise by themselves and the basis tends to them. The split
    is exact for the pair's sum and continuous in the deflation (the natural
    modes' individual energies are not: with heavily overlapping poles their
    cross terms are large).
    """
    pole_of = {
        lab: int(np.argmin(np.abs(lam - m.eigenvalue))) for lab, m in modes_by_label(params).items()
    }
    groups: dict[str, tuple] = {lab: ((p,), np.eye(1), 0) for lab, p in pole_of.items()}
    for left, right in (("wheel_fl", "wheel_fr"), ("wheel_rl", "wheel_rr")):
        rows = 3 + np.array([CORNERS.index(left[-2:]), CORNERS.index(right[-2:])])
        poles = (pole_of[left], pole_of[right])
        basis = np.linalg.inv(vec[rows][:, poles])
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
        :func:`analysis_record` per analysed duration (s); ``{FAILED: message}``
        if the identification raised (the drive then counts as finding no mode).
    """
    deflation_pct, k = task
    acc = _simulate(config, deflation_pct, k)
    out: dict[float, dict] = {}
    for t in config.durations_s:
        n = round(t * config.fs_hz)
        try:
            out[t] = analysis_record(_analyse(config, acc[:n]))
        except (FeaturesError, np.linalg.LinAlgError) as exc:
            out[t] = {FAILED: f"{type(exc).__name__}: {exc}".splitlines()[0]}
    return out


def _analyse(config: StudyConfig, acc: np.ndarray) -> Analysis:
    return analyse(acc, config.fs_hz, method=config.method, geometry=config.geometry())


class InProcess:
    """The part of :class:`concurrent.futures.Executor` used here, run in this process."""

    def __enter__(self) -> InProcess:
        from threadpoolctl import threadpool_limits

        self._limits = threadpool_limits(1)
        return self

    def __exit__(self, *exc: object) -> None:
        self._limits.unregister()

    def map(self, fn: Callable, items: Iterable, chunksize: int = 1) -> Iterable:
        return map(fn, items)


def worker_pool(workers: int) -> Any:
    """A process pool of ``workers`` (BLAS pinned to one thread each), or this process."""
    if workers <= 1:
        return InProcess()
    return ProcessPoolExecutor(max_workers=workers, initializer=prepare_worker)


def _run_drives(
    config: StudyConfig, pool: Any, progress: Callable[[int], object] | None
) -> list[dict]:
    tasks = [(d, k) for d in config.deflations_pct for k in range(config.seeds)]
    chunk = max(1, len(tasks) // (8 * config.workers))
    results = []
    for result in pool.map(partial(run_drive, config), tasks, chunksize=chunk):
        results.append(result)
        if progress:
            progress(1)
    return results


def _stabilization_case(config: StudyConfig, deflation_pct: float) -> Analysis:
    """The full analysis of drive 0 at ``deflation_pct`` (for the stabilization diagrams)."""
    return _analyse(config, _simulate(config, deflation_pct, 0))


# ----------------------------------------------------------------------------- statistics


def value_stats(values: Sequence[float]) -> dict[str, float | int | None]:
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


def corner_share(shape: Sequence[float], wheel: str) -> float:
    """Share of the deflated corner in a shape, ``|phi_w| / ||phi||`` (-).

    Independent of how the shape is scaled; 0.5 for every corner of a shape with
    four equal components.
    """
    s = np.asarray(shape, dtype=float)
    return float(abs(s[CORNERS.index(wheel)]) / np.linalg.norm(s))


def drive_value(record: dict[str, Any], quantity: str, wheel: str) -> float:
    """One of :data:`SCALARS` of a mode in one drive (an :func:`analysis_record` entry)."""
    if quantity == "corner_share":
        return corner_share(record["shape"], wheel)
    return float(record[quantity])


def model_value(model: ModelMode, quantity: str, wheel: str) -> float:
    """One of :data:`SCALARS` (or ``mac``, 1 by definition) of a model mode."""
    if quantity == "corner_share":
        return corner_share(model.shape, wheel)
    if quantity == "mac":
        return 1.0
    return float(getattr(model, quantity))


def mode_statistics(
    found: list[dict[str, Any]], n_drives: int, model: ModelMode, wheel: str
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
    wheel : str
        The deflated corner (for ``corner_share``).

    Returns
    -------
    dict
        ``detection_rate``, ``merged_rate`` (share of the detections that stand
        for both wheels of an axle), statistics (:func:`value_stats`) of every
        :data:`SCALARS` and of ``mac`` (with the model's shape), and per-corner
        statistics of ``shape`` (aligned to the model's shape by least squares)
        and of ``energy_by_corner``.
    """
    out: dict[str, object] = {
        "detection_rate": len(found) / n_drives,
        "merged_rate": (sum(r["merged"] for r in found) / len(found)) if found else None,
    }
    ref = model.shape
    for q in SCALARS:
        out[q] = value_stats([drive_value(r, q, wheel) for r in found])
    shapes = np.array([_aligned_shape(r["shape"], ref) for r in found]).reshape(-1, 4)
    macs = [float((s @ ref) ** 2 / ((s @ s) * (ref @ ref))) for s in shapes]
    out["mac"] = value_stats(macs)
    out["shape"] = {c: value_stats(shapes[:, j]) for j, c in enumerate(CORNERS)}
    corners = np.array([r["energy_by_corner"] for r in found]).reshape(-1, 4)
    out["energy_by_corner"] = {c: value_stats(corners[:, j]) for j, c in enumerate(CORNERS)}
    return out


def _slope_per_10(x: np.ndarray, y: np.ndarray) -> tuple[float, float]:
    """Least-squares slope of ``y`` over ``x`` (%), per 10 %, and its standard error.

    NaN when ``x`` does not vary; the standard error needs three points or more.
    """
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    sxx = float(((x - x.mean()) ** 2).sum()) if x.size else 0.0
    if sxx == 0:
        return math.nan, math.nan
    slope = float(((x - x.mean()) * (y - y.mean())).sum()) / sxx
    if x.size < 3:
        return 10.0 * slope, math.nan
    resid = y - y.mean() - slope * (x - x.mean())
    return 10.0 * slope, 10.0 * math.sqrt(float(resid @ resid) / (x.size - 2) / sxx)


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


def _scatter(groups: list[list[float]], slope: float, n_drives: int) -> dict[str, float]:
    """Single-drive scatter of one feature at one duration against its change per 10 %.

    ``groups`` holds the feature's values per deflation, over the drives where the
    mode was found; ``n_drives`` drives were analysed per deflation.
    """
    std, robust = _pooled_std(groups), _pooled_robust_std(groups)
    ratio = abs(slope) / std if std > 0 else math.nan
    ratio_robust = abs(slope) / robust if robust > 0 else math.nan
    return {
        "std": std,
        "robust_std": robust,
        "ratio": ratio,
        "ratio_robust": ratio_robust,
        "detectable_deflation_pct": 20.0 / ratio if ratio > 0 else math.inf,
        "detectable_deflation_pct_robust": 20.0 / ratio_robust if ratio_robust > 0 else math.inf,
        "detection_rate": float(np.mean([len(g) for g in groups]) / n_drives),
    }


def sensitivity(
    config: StudyConfig,
    models: dict[float, dict[str, ModelMode]],
    per_drive: dict[float, dict[float, list[dict]]],
) -> dict[str, dict[str, dict[str, object]]]:
    """Change per 10 % deflation against the single-drive SSI scatter, per label and quantity.

    Parameters
    ----------
    config : StudyConfig
        The study.
    models : dict
        :func:`model_modes` per deflation (%).
    per_drive : dict
        Per deflation (%) and duration (s), the :func:`run_drive` records.

    Returns
    -------
    dict
        ``[label][quantity]`` for every :data:`SCALARS`, with
        ``model_change_per_10pct`` (slope of the model's values over the
        deflations, per 10 %), ``model_change_per_10pct_rel`` (the same relative to
        the least deflated case, %), ``ssi_change_per_10pct`` and its standard
        error ``ssi_change_per_10pct_se`` (slope of the individual SSI estimates at
        ``duration_s``), and ``by_duration[T]`` per duration ``T`` (s): ``std``
        (pooled over the deflations) and ``robust_std`` (1.4826 MAD), the ratios
        ``|model slope| / std`` and ``/ robust_std``, the deflation that moves the
        feature by two single-drive std (``detectable_deflation_pct``, and
        ``..._robust``) and the mean detection rate.
    """
    d = np.asarray(config.deflations_pct)
    w = config.wheel

    def values(label: str, q: str, t: float) -> list[list[float]]:
        return [[drive_value(r[label], q, w) for r in per_drive[v][t] if label in r] for v in d]

    out: dict[str, dict[str, dict[str, object]]] = {}
    for label in LABELS:
        out[label] = {}
        for q in SCALARS:
            model = np.array([model_value(models[v][label], q, w) for v in d])
            slope = _slope_per_10(d, model)[0]
            found = values(label, q, config.duration_s)
            x = np.concatenate([np.full(len(g), v) for v, g in zip(d, found, strict=True)])
            ssi_slope, ssi_se = _slope_per_10(x, np.concatenate([np.asarray(g) for g in found]))
            out[label][q] = {
                "model_change_per_10pct": slope,
                "model_change_per_10pct_rel": 100.0 * slope / model[0] if model[0] else math.nan,
                "ssi_change_per_10pct": ssi_slope,
                "ssi_change_per_10pct_se": ssi_se,
                "by_duration": {
                    duration_key(t): _scatter(values(label, q, t), slope, config.seeds)
                    for t in config.durations_s
                },
            }
    return out


def duration_key(t: float) -> str:
    """Key of an analysed duration ``t`` (s) in ``study.json``'s per-duration tables."""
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
        f_paper, z_paper = presets.PAPER_TABLE2[label]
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
        ssi = healthy["ssi"][duration_key(duration)][label]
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
        ssi[duration_key(t)] = {
            label: mode_statistics(
                [r[label] for r in records if label in r], len(records), m, config.wheel
            )
            for label, m in model.items()
        }
    return {
        "deflation_pct": deflation,
        "pressure_bar": config.pressure_bar(deflation),
        "failed_analyses": {
            duration_key(t): sum(FAILED in r for r in drives[t]) for t in config.durations_s
        },
        "model": {
            label: m.to_dict() | {"corner_share": corner_share(m.shape, config.wheel)}
            for label, m in model.items()
        },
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


def compute(
    config: StudyConfig, pool: Any, progress: Callable[[int], object] | None
) -> StudyResult:
    """The model's modes, every drive's analysis, their statistics and the stabilization cases.

    ``pool`` runs the drives and the cases (:func:`worker_pool`); ``progress`` is
    called with 1 after every drive. Nothing is written (:func:`study.run_study`).
    """
    models = {
        d: model_modes(
            config.vehicle(d), config.road, config.fs_hz, config.duration_s, config.noise
        )
        for d in config.deflations_pct
    }
    results = _run_drives(config, pool, progress)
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
    cases = config.stabilization_deflations_pct
    stab = dict(zip(cases, pool.map(partial(_stabilization_case, config), cases), strict=True))
    return StudyResult(config, _json_ready(summary), models, per_drive, stab)  # type: ignore[arg-type]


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


def study_title(cfg: StudyConfig) -> str:
    """One line naming the study's car, fault, road, drives and method (figure titles)."""
    return (
        f"'{cfg.preset}' car, {cfg.wheel} tyre deflated; road class {cfg.road_class}, "
        f"{cfg.speed_kmh:g} km/h; {cfg.seeds} drives of {cfg.duration_s:g} s per point, "
        f"{cfg.noise:.0%} sensor noise, SSI-{cfg.method}"
    )


def nan_if_none(value: float | None) -> float:
    """A JSON statistic as a float: NaN where ``study.json`` holds null."""
    return math.nan if value is None else float(value)
