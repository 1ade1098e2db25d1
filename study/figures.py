"""The study's figures: analogues of the paper's Figures 4-7 and a sensitivity chart."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from features.analysis import Analysis
from features.labels import BODY_LABELS, LABELS, WHEEL_LABELS
from features.plots import draw_stabilization, plot_mode_shapes, pyplot, save_png
from generator import presets
from generator.params import CORNERS
from study.compute import (
    PAPER_SSI_BASELINE,
    InProcess,
    ModelMode,
    StudyConfig,
    StudyResult,
    duration_key,
    model_modes,
    model_value,
    nan_if_none,
    study_title,
    value_stats,
)

SSI_COLOR = "tab:blue"
MODEL_COLOR = "black"
PAPER_COLOR = "tab:red"
QUANTITY_AXES = {
    "f_hz": "frequency (Hz)",
    "zeta": "damping ratio (-)",
    "rms_mps2": "RMS modal response (m/s$^2$)",
    "energy_pct": "modal energy (%)",
    "corner_share": "{wheel} corner's share of the shape (-)",
}


def _draw(result: StudyResult, job: tuple[str, Path]) -> Path:
    """Draw figure ``job = (file name, folder)`` of :data:`FIGURES`."""
    name, folder = job
    function, extra = FIGURES[name]
    return function(result, *extra, folder / name)


def write_figures(result: StudyResult, folder: Path, pool: Any = None) -> list[Path]:
    """Draw every figure of :data:`FIGURES` into ``folder``; returns the PNG paths.

    Without stabilization cases (``stabilization_deflations_pct=()``) there are no
    stabilization diagrams to draw.
    """
    skip = set() if result.stabilization else {"fig5_stabilization.png"}
    jobs = [(name, folder) for name in FIGURES if name not in skip]
    return list((pool or InProcess()).map(partial(_draw, result), jobs))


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


def series(result: StudyResult, label: str, quantity: str, corners: Sequence[str] = ()) -> Series:
    """Values of ``quantity`` of ``label`` at every deflation, at the study's full duration.

    With ``corners``, the quantity is ``energy_pct`` summed over those corners
    (``energy_by_corner``), for the model and for every drive.
    """
    cfg = result.config
    model, stats, rate = [], [], []
    for d, row in zip(cfg.deflations_pct, result.summary["deflations"], strict=True):  # type: ignore[arg-type]
        st = row["ssi"][duration_key(cfg.duration_s)][label]
        rate.append(st["detection_rate"])
        if corners:
            idx = [CORNERS.index(c) for c in corners]
            model.append(float(result.models[d][label].energy_by_corner[idx].sum()))
            drives = result.per_drive[d][cfg.duration_s]
            values = [
                sum(r[label]["energy_by_corner"][i] for i in idx) for r in drives if label in r
            ]
            stats.append(value_stats(values))
        else:
            model.append(model_value(result.models[d][label], quantity, cfg.wheel))
            stats.append(st[quantity])
    return Series(
        pressure_bar=np.array([cfg.pressure_bar(d) for d in cfg.deflations_pct]),
        model=np.array(model),
        mean=np.array([nan_if_none(s["mean"]) for s in stats]),
        std=np.array([nan_if_none(s["std"]) for s in stats]),
        median=np.array([nan_if_none(s["median"]) for s in stats]),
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
        presets.PAPER_TABLE2[label][column],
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
    """Figure 4 analogue: frequency, damping ratio and shape magnitude vs pressure.

    Rows: frequency, damping ratio, RMS modal response and the deflated corner's
    share of the mode shape (:func:`corner_share`), the two readings of "shape
    magnitude". One column per label; the model's exact values as lines (the undamped
    frequency dashed), the SSI mean +- std and median over the drives, the
    paper's Table 2 and SSI baseline values as markers at nominal pressure.
    """
    plt = pyplot()
    cfg = result.config
    rows = ("f_hz", "zeta", "rms_mps2", "corner_share")
    fig, axes = plt.subplots(4, len(labels), figsize=(3.0 * len(labels), 9.8), squeeze=False)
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
                    f"{label}: model f {nan_if_none(rel):+.2f} % per 10 %\nfound in {found}",
                    fontsize=8,
                )
            if j == 0:
                ax.set_ylabel(QUANTITY_AXES[q].format(wheel=cfg.wheel), fontsize=8)
            if i == len(rows) - 1:
                ax.set_xlabel(f"{cfg.wheel} tyre pressure (bar)", fontsize=8)
    handles, names = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, names, loc="lower center", ncol=len(names), fontsize=8, frameon=False)
    fig.suptitle(study_title(cfg), fontsize=9)
    fig.tight_layout(rect=(0, 0.035, 1, 0.97))
    return save_png(fig, path, dpi=100)


def _stabilization_panel(
    ax: Any, band: Any, analysis: Analysis, model: dict[str, ModelMode], xlim: tuple[float, float]
) -> None:
    """One band's stabilization diagram, with the model's modes and the selected ones marked."""
    twin = draw_stabilization(ax, band, xlim)
    twin.tick_params(axis="y", labelsize=6)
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
    ax.tick_params(labelsize=7)


def plot_stabilization_cases(result: StudyResult, path: Path) -> Path:
    """Figure 5 analogue: stabilization diagrams of drive 0 at the chosen deflations.

    Rows are the deflations, columns the bands (body, its left-right differences
    where the roll is found, wheel hop); selected modes
    red (listed with their labels), the model's damped poles dotted black, the
    band signal's mean PSD grey behind (right axis, (m/s^2)^2/Hz).
    """
    plt = pyplot()
    cfg = result.config
    cases = sorted(result.stabilization)
    n_bands = len(result.stabilization[cases[0]].identification.bands)
    fig, axes = plt.subplots(
        len(cases), n_bands, figsize=(5 * n_bands, 2.5 * len(cases) + 0.9), squeeze=False
    )
    limits = {"body": (0.0, 3.5), "wheel": (6.0, 16.0)}
    for i, d in enumerate(cases):
        analysis = result.stabilization[d]
        model = model_modes(cfg.vehicle(d), cfg.road, cfg.fs_hz, cfg.duration_s, cfg.noise)
        for j, band in enumerate(analysis.identification.bands):
            ax = axes[i, j]
            xlim = limits.get(band.band.name, (band.band.f_lo_hz, band.band.f_hi_hz))
            _stabilization_panel(ax, band, analysis, model, xlim)
            state = "healthy" if d == 0 else f"{cfg.wheel} -{d:g} %"
            ax.set_title(
                f"{cfg.pressure_bar(d):.2f} bar ({state}): {band.band.title()}",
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
        plt.Line2D([], [], color="0.8", lw=1),
    ]
    names += ["selected mode", "model pole", "mean PSD (right axis, (m/s$^2$)$^2$/Hz)"]
    fig.legend(handles, names, loc="lower center", ncol=6, fontsize=7, frameon=False)
    fig.suptitle(f"Stabilization diagrams of drive 0; {study_title(cfg)}", fontsize=8)
    fig.tight_layout(rect=(0, 0.035, 1, 0.97))
    return save_png(fig, path, dpi=100)


def _mean_shape(result: StudyResult, d: float, label: str) -> tuple[np.ndarray, np.ndarray]:
    """SSI mean and std of a label's corner shape at deflation ``d`` (model-aligned)."""
    row = result.summary["deflations"][result.config.deflations_pct.index(d)]
    shape = row["ssi"][duration_key(result.config.duration_s)][label]["shape"]
    mean = np.array([nan_if_none(shape[c]["mean"]) for c in CORNERS])
    std = np.array([nan_if_none(shape[c]["std"]) for c in CORNERS])
    return mean, std


def plot_body_shapes(result: StudyResult, path: Path) -> Path:
    """Figure 6 analogue: body mode shapes (model and SSI) and the energy distribution.

    Left: per body mode, the corner components of the model's shape and of the
    SSI shapes (mean and std, each scaled onto the model's shape by least
    squares) at the least and the most deflated case, signs as at the first.
    Right: each mode's share of the vibration energy, model and SSI mean +- std.
    """
    plt = pyplot()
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
    fig.suptitle(f"Body mode shapes and energy distribution; {study_title(cfg)}", fontsize=8)
    fig.tight_layout(rect=(0, 0, 1, 0.95))
    return save_png(fig, path, dpi=100)


def _energy_distribution(ax: Any, result: StudyResult, cases: Sequence[float]) -> None:
    cfg = result.config
    x = np.arange(len(LABELS))
    width = 0.8 / (2 * len(cases))
    colours = (("0.3", SSI_COLOR), (PAPER_COLOR, "tab:orange"))
    for k, d in enumerate(cases):
        row = result.summary["deflations"][cfg.deflations_pct.index(d)]
        st = row["ssi"][duration_key(cfg.duration_s)]
        model = [result.models[d][lab].energy_pct for lab in LABELS]
        mean = [nan_if_none(st[lab]["energy_pct"]["mean"]) for lab in LABELS]
        std = [nan_if_none(st[lab]["energy_pct"]["std"]) for lab in LABELS]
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

    cfg = result.config
    d = cfg.deflations_pct[0]
    st = result.summary["deflations"][0]["ssi"][duration_key(cfg.duration_s)]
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
                    nan_if_none(s["energy_pct"]["mean"]),
                )
            )
    title = (
        f"SSI mean body mode shapes at {cfg.pressure_bar(d):.2f} bar, {cfg.seeds} drives "
        "(energy: mean share of the vibration energy)"
    )
    return plot_mode_shapes(views, path, title=title)


def plot_modal_energy(result: StudyResult, path: Path) -> Path:
    """Figure 7 analogue: change of modal energy with pressure, front against rear.

    Panels: the roll, bounce and pitch modes' energy at the deflated axle's
    corners and at the other axle's; the wheel-hop modes of the deflated axle and
    of the other axle; bounce and pitch in total. Each curve is the change from
    the least deflated case, in percentage points of the vibration energy (the
    paper plots energy differences); model lines and SSI mean +- std
    (single-drive scatter).
    """
    plt = pyplot()
    cfg = result.config
    axle = cfg.wheel[0]
    near = tuple(c for c in CORNERS if c[0] == axle)
    far = tuple(c for c in CORNERS if c[0] != axle)
    panels = [
        (f"({k}) {label} mode, by axle", [(label, near), (label, far)])
        for k, label in zip("abc", BODY_LABELS, strict=True)
    ]
    panels += [
        ("(d) wheel hop, deflated axle", [(f"wheel_{c}", ()) for c in near]),
        ("(e) wheel hop, other axle", [(f"wheel_{c}", ()) for c in far]),
        ("(f) bounce and pitch, whole mode", [("bounce", ()), ("pitch", ())]),
    ]
    fig, axes = plt.subplots(2, 3, figsize=(16, 9.6))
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
        changes = [series(result, lab, "energy_pct", c).model for lab, c in curves]
        text = " / ".join(f"{m[-1] - m[0]:+.2f}" for m in changes)
        ax.text(
            0.02,
            0.97,
            f"model change at {cfg.pressure_bar(cfg.deflations_pct[-1]):.2f} bar: {text} pp",
            transform=ax.transAxes,
            va="top",
            fontsize=7,
        )
        ax.axhline(0, color="0.5", lw=0.8)
        _pressure_axis(ax, cfg)
        ax.set_title(title, fontsize=9)
        ax.set_xlabel(f"{cfg.wheel} tyre pressure (bar)", fontsize=8)
        ax.set_ylabel("change from healthy (percentage points)", fontsize=8)
        ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=2)
    fig.suptitle(f"Modal energy vs pressure; {study_title(cfg)}", fontsize=8)
    fig.tight_layout(rect=(0, 0, 1, 0.97))
    return save_png(fig, path, dpi=100)


def plot_sensitivity(result: StudyResult, path: Path) -> Path:
    """Detectability: |model change per 10 % deflation| over the single-drive SSI std."""
    plt = pyplot()
    cfg = result.config
    table = result.summary["sensitivity"]
    fig, axes = plt.subplots(1, 4, figsize=(16, 3.9), sharey=True)
    x = np.arange(len(LABELS))
    width = 0.8 / len(cfg.durations_s)
    for ax, q in zip(axes, ("f_hz", "zeta", "energy_pct", "corner_share"), strict=True):
        for k, t in enumerate(cfg.durations_s):
            rows = [table[lab][q]["by_duration"][duration_key(t)] for lab in LABELS]
            pos = x + (k - (len(cfg.durations_s) - 1) / 2) * width
            ax.bar(
                pos, [nan_if_none(r["ratio"]) for r in rows], width * 0.9, label=f"{t:g} s (std)"
            )
            ax.plot(
                pos,
                [nan_if_none(r["ratio_robust"]) for r in rows],
                "k_",
                ms=7,
                label="robust std (1.4826 MAD)" if k == 0 else None,
            )
        ax.axhline(1.0, color=PAPER_COLOR, lw=1, ls="--")
        ax.set_yscale("log")
        ax.set_xticks(x, [lab.replace("wheel_", "wheel\n") for lab in LABELS])
        ax.set_title(QUANTITY_AXES[q].format(wheel=cfg.wheel).split(" (")[0], fontsize=9)
        ax.tick_params(labelsize=7)
    axes[0].set_ylabel("|change per 10 % deflation| / SSI std (-)", fontsize=8)
    axes[-1].legend(fontsize=6, loc="upper right")
    fig.suptitle(
        f"Single-drive detectability (dashed: one std per 10 %); {study_title(cfg)}", fontsize=8
    )
    fig.tight_layout(rect=(0, 0, 1, 0.93))
    return save_png(fig, path, dpi=100)


FIGURES: dict[str, tuple[Callable[..., Path], tuple[Any, ...]]] = {
    "fig4_body_modes.png": (plot_modes_vs_pressure, (BODY_LABELS,)),
    "fig4_wheel_modes.png": (plot_modes_vs_pressure, (WHEEL_LABELS,)),
    "fig5_stabilization.png": (plot_stabilization_cases, ()),
    "fig6_body_shapes.png": (plot_body_shapes, ()),
    "fig6_body_shapes_3d.png": (plot_body_shapes_3d, ()),
    "fig7_modal_energy.png": (plot_modal_energy, ()),
    "sensitivity.png": (plot_sensitivity, ()),
}
"""Every figure of a report: file name, drawing function and its extra arguments."""
