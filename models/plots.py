"""Scorecard figures: confusion matrices, detection rate vs deflation, deflation scatter."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from features.plots import pyplot, save_png
from models.metrics import DEFLATION_BINS

UN_R141_PCT = 20.0  # UN R141 / R64: warn at a 20 % pressure loss
FMVSS_138_PCT = 25.0  # FMVSS 138: warn at 25 % below placard


def plot_confusion(named: dict[str, dict[str, Any]], path: str | Path) -> Path:
    """Row-normalised confusion matrices side by side, counts in the cells."""
    plt = pyplot()
    fig, axes = plt.subplots(1, len(named), figsize=(4.6 * len(named), 4.2), squeeze=False)
    for ax, (name, s) in zip(axes[0], named.items(), strict=True):
        cm = np.asarray(s["confusion_matrix"], dtype=float)
        rates = cm / np.maximum(cm.sum(axis=1, keepdims=True), 1)
        ax.imshow(rates, cmap="Blues", vmin=0, vmax=1)
        for i in range(cm.shape[0]):
            for j in range(cm.shape[1]):
                colour = "white" if rates[i, j] > 0.6 else "black"
                ax.text(
                    j, i, f"{int(cm[i, j])}", ha="center", va="center", color=colour, fontsize=8
                )
        ticks = range(len(s["classes"]))
        ax.set_xticks(ticks, s["classes"])
        ax.set_yticks(ticks, s["classes"])
        ax.set_xlabel("predicted")
        ax.set_ylabel("true")
        ax.set_title(f"{name}: macro-F1 {s['macro_f1']:.3f}")
    fig.tight_layout()
    return save_png(fig, path)


def plot_detection(named: dict[str, dict[str, Any]], path: str | Path) -> Path:
    """Detection rate and wheel localisation per deflation bin, with the rules' thresholds."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    centres = [0.5 * (lo + hi) for lo, hi in DEFLATION_BINS]
    for (name, s), colour in zip(
        named.items(), ("tab:blue", "tab:orange", "tab:green"), strict=False
    ):
        det = [b["detection_rate"] for b in s["bins"]]
        loc = [b["localisation_accuracy"] for b in s["bins"]]
        ax.plot(centres, det, "o-", color=colour, label=f"{name}: detected")
        ax.plot(centres, loc, "s--", color=colour, label=f"{name}: right wheel")
        far = s.get("false_alarm_rate")
        if far is not None:
            ax.plot([0], [far], "x", color=colour, ms=8, label=f"{name}: false alarms (healthy)")
    ax.axvline(UN_R141_PCT, color="0.3", ls=":", lw=1)
    ax.text(UN_R141_PCT, 0.02, " UN R141: 20 %", rotation=90, fontsize=7, va="bottom")
    ax.axvline(FMVSS_138_PCT, color="0.3", ls="-.", lw=1)
    ax.text(FMVSS_138_PCT, 0.02, " FMVSS 138: 25 %", rotation=90, fontsize=7, va="bottom")
    ax.set_xlim(-2, 52)
    ax.set_ylim(0, 1.02)
    ax.set_xlabel("pressure loss of the faulty tyre (%), bin centres")
    ax.set_ylabel("rate (-)")
    ax.set_title("Detection and localisation vs deflation")
    ax.legend(fontsize=7, loc="lower right")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    return save_png(fig, path)


def plot_deflation(named: dict[str, tuple[np.ndarray, np.ndarray]], path: str | Path) -> Path:
    """Predicted vs true deflation on correctly localised faults, one panel per model."""
    plt = pyplot()
    fig, axes = plt.subplots(1, len(named), figsize=(4.4 * len(named), 4.2), squeeze=False)
    for ax, (name, (true, pred)) in zip(axes[0], named.items(), strict=True):
        ax.plot(true, pred, ".", ms=3, alpha=0.5)
        ax.plot([0, 55], [0, 55], "k-", lw=0.8)
        mae = float(np.mean(np.abs(pred - true))) if len(true) else float("nan")
        ax.set_title(f"{name}: MAE {mae:.2f} pp (n = {len(true)})")
        ax.set_xlabel("true deflation (%)")
        ax.set_ylabel("predicted deflation (%)")
        ax.set_xlim(0, 55)
        ax.set_ylim(0, 55)
        ax.grid(alpha=0.3)
    fig.tight_layout()
    return save_png(fig, path)


def plot_tyre_scores(named: dict[str, dict[str, Any]], path: str | Path) -> Path:
    """Grouped bars of :func:`models.metrics.tyre_scores` results: false alarms, one
    low tyre named alone per loss bin, the exact set of 2-4, a diffuse loss detected."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7.2, 4.2))
    groups = {
        "false alarms\n(healthy)": lambda s: s["false_alarm_rate"],
        "1 tyre 10-20 %\nthat tyre": lambda s: s["one_tyre"]["10-20"]["right_tyre"],
        "1 tyre 20-30 %\nthat tyre": lambda s: s["one_tyre"]["20-30"]["right_tyre"],
        "1 tyre 30-50 %\nthat tyre": lambda s: s["one_tyre"]["30+"]["right_tyre"],
        "2-4 low\nexact set": lambda s: s["multi_exact_set"],
        "all four >= 20 %\ndetected": lambda s: s["diffuse_detected"],
    }
    width = 0.8 / max(len(named), 1)
    colours = ("tab:blue", "tab:orange", "tab:green", "tab:red")
    for k, ((name, s), colour) in enumerate(zip(named.items(), colours, strict=False)):
        values = [fn(s) or 0.0 for fn in groups.values()]
        x = np.arange(len(groups)) + (k - (len(named) - 1) / 2) * width
        ax.bar(x, values, width, color=colour, label=name)
        for xi, v in zip(x, values, strict=True):
            ax.text(xi, v + 0.01, f"{100 * v:.0f}", ha="center", fontsize=6)
    ax.set_xticks(np.arange(len(groups)), list(groups), fontsize=7)
    ax.set_ylim(0, 1.08)
    ax.set_ylabel("rate (-)")
    ax.set_title("Per-tyre diagnosis on cars never seen in training")
    ax.legend(fontsize=7, loc="upper left")
    ax.grid(alpha=0.3, axis="y")
    fig.tight_layout()
    return save_png(fig, path)
