"""The study's report: ``study.json``, ``summary.md`` and the figures."""

from __future__ import annotations

import json
import os
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from common.io import atomic_write_bytes
from features.labels import LABELS
from study.compute import StudyResult, duration_key, nan_if_none, study_title
from study.figures import QUANTITY_AXES, write_figures


def write_report(
    result: StudyResult, report_dir: str | os.PathLike[str], pool: Any = None
) -> list[Path]:
    """Write ``study.json``, ``summary.md`` and every figure into ``report_dir`` (atomically).

    Parameters
    ----------
    result : StudyResult
        The study.
    report_dir : path
        Output folder (created).
    pool : Executor, optional
        Draws the figures in parallel (in this process if omitted).

    Returns
    -------
    list of Path
        The files written.
    """
    folder = Path(report_dir)
    folder.mkdir(parents=True, exist_ok=True)
    text = json.dumps(result.summary, indent=1, allow_nan=False)
    atomic_write_bytes(folder / "study.json", (text + "\n").encode())
    atomic_write_bytes(folder / "summary.md", format_summary(result).encode())
    result.figures = write_figures(result, folder, pool)
    return [folder / "study.json", folder / "summary.md", *result.figures]


def format_summary(result: StudyResult) -> str:
    """The study as Markdown tables (what ``summary.md`` holds and the CLI prints).

    Table 2 against the model, the SSI baseline against the paper's, per mode
    and deflation the model's value and the SSI mean +- std (detection rate) of
    frequency, damping ratio, modal energy and corner share, and the sensitivity.
    """
    cfg = result.config
    parts = [
        f"# Study: {study_title(cfg)}",
        "## Table 2 against the model (undamped natural frequency, damping ratio)",
        _table2_markdown(result.summary["table2"]),  # type: ignore[arg-type]
        f"## SSI baseline at {cfg.pressure_bar(cfg.deflations_pct[0]):.2f} bar",
        _baseline_markdown(result.summary["ssi_baseline"]),  # type: ignore[arg-type]
    ]
    for q, digits in (("f_hz", 3), ("zeta", 3), ("energy_pct", 2), ("corner_share", 3)):
        title = QUANTITY_AXES[q].format(wheel=cfg.wheel)
        parts += [
            f"## {title}: model / SSI mean +- std (detection rate)",
            _by_pressure(result, q, digits),
        ]
    parts += [
        "## Sensitivity: model change per 10 % deflation against the single-drive SSI std",
        sensitivity_table(result.summary["sensitivity"], cfg.durations_s),  # type: ignore[arg-type]
    ]
    return "\n\n".join(parts) + "\n"


def _markdown(header: Sequence[str], rows: Iterable[Sequence[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return "\n".join(lines)


def _table2_markdown(rows: list[dict]) -> str:
    return _markdown(
        (
            "mode",
            "Table 2 f_n (Hz)",
            "model f_n (Hz)",
            "diff",
            "Table 2 zeta",
            "model zeta",
            "diff",
            "model damped pole f (Hz)",
        ),
        [
            (
                r["label"],
                f"{r['paper_f_undamped_hz']:.4g}",
                f"{r['model_f_undamped_hz']:.4f}",
                f"{r['f_diff_pct']:+.2f} %",
                f"{r['paper_zeta']:.4g}",
                f"{r['model_zeta']:.4f}",
                f"{r['zeta_diff_pct']:+.1f} %",
                f"{r['model_f_hz']:.3f}",
            )
            for r in rows
        ],
    )


def _pm(stats: dict, digits: int) -> str:
    if stats["mean"] is None:
        return "-"
    return f"{stats['mean']:.{digits}f} +- {nan_if_none(stats['std']):.{digits}f}"


def _baseline_markdown(rows: list[dict]) -> str:
    return _markdown(
        (
            "mode",
            "paper SSI f (Hz)",
            "model pole f (Hz)",
            "SSI f mean +- std (median)",
            "paper SSI zeta",
            "model zeta",
            "SSI zeta mean +- std (median)",
            "found",
        ),
        [
            (
                r["label"],
                f"{r['paper_f_hz']:.3f}",
                f"{r['model_f_hz']:.3f}",
                f"{_pm(r['ssi_f_hz'], 3)} ({nan_if_none(r['ssi_f_hz']['median']):.3f})",
                f"{r['paper_zeta']:.4f}",
                f"{r['model_zeta']:.4f}",
                f"{_pm(r['ssi_zeta'], 3)} ({nan_if_none(r['ssi_zeta']['median']):.3f})",
                f"{r['ssi_detection_rate']:.0%}",
            )
            for r in rows
        ],
    )


def _by_pressure(result: StudyResult, quantity: str, digits: int) -> str:
    cfg = result.config
    rows = result.summary["deflations"]
    header = ["mode"] + [f"{r['pressure_bar']:.2f} bar (-{r['deflation_pct']:g} %)" for r in rows]
    body = []
    for label in LABELS:
        cells = [label]
        for r in rows:  # type: ignore[union-attr]
            st = r["ssi"][duration_key(cfg.duration_s)][label]
            model = r["model"][label][quantity]
            cells.append(
                f"{model:.{digits}f} / {_pm(st[quantity], digits)} ({st['detection_rate']:.0%})"
            )
        body.append(cells)
    return _markdown(header, body)


def sensitivity_table(table: dict, durations_s: Sequence[float]) -> str:
    """Markdown table: per mode and quantity, model change per 10 % and |change| / std.

    Columns: the model's change per 10 % deflation (absolute and relative), the
    SSI estimates' fitted change (+- its standard error), the pooled single-drive
    SSI std and the ratio |model change| / std at every duration, the ratio with
    the robust std and the deflation that moves the feature by two single-drive
    std (and two robust std), both at the longest duration.
    """
    longest = duration_key(max(durations_s))
    header = ["mode", "quantity", "model change / 10 %", "SSI change / 10 %"]
    header += [f"std {t:g} s" for t in durations_s]
    header += [f"ratio {t:g} s" for t in durations_s]
    header += [f"ratio (robust std) {longest} s", f"2-std deflation {longest} s (robust)"]
    rows = []
    for label, per_q in table.items():
        for q in ("f_hz", "zeta", "energy_pct", "corner_share"):
            e = per_q[q]
            by = e["by_duration"]
            cells = [
                label,
                q,
                f"{_fmt(e['model_change_per_10pct'], 3)} "
                f"({_fmt(e['model_change_per_10pct_rel'], 2)} %)",
                f"{_fmt(e['ssi_change_per_10pct'], 3)} +- {_fmt(e['ssi_change_per_10pct_se'], 2)}",
            ]
            cells += [_fmt(by[duration_key(t)]["std"], 3) for t in durations_s]
            cells += [_fmt(by[duration_key(t)]["ratio"], 2) for t in durations_s]
            cells += [
                _fmt(by[longest]["ratio_robust"], 2),
                f"{_pct(by[longest]['detectable_deflation_pct'])} "
                f"({_pct(by[longest]['detectable_deflation_pct_robust'])})",
            ]
            rows.append(cells)
    return _markdown(header, rows)


def _pct(value: float | None) -> str:
    return "> 100 %" if value is None or not value <= 100 else f"{value:.0f} %"


def _fmt(value: float | None, digits: int = 4) -> str:
    if value is None or not np.isfinite(value):
        return "-"
    return f"{value:.{digits}g}"
