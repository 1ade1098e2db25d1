"""Scores of a diagnosis: what evaluate.py reports and train.py prints."""

from __future__ import annotations

from typing import Any

import numpy as np
from sklearn.metrics import confusion_matrix, f1_score

from generator.calibration import HEALTHY_PCT, LOW_PCT
from generator.scenario import FAULT_CLASSES

DEFLATION_BINS = ((10.0, 20.0), (20.0, 30.0), (30.0, 40.0), (40.0, 50.0))
"""Deflation bins (%) of the detection and localisation rates; upper edge included in the last."""


def scores(
    label: np.ndarray,
    deflation: np.ndarray,
    predicted: np.ndarray,
    predicted_deflation: np.ndarray,
    wheel_deflations: np.ndarray | None = None,
) -> dict[str, Any]:
    """Accuracy, macro-F1, confusion matrix, false alarms, per-bin rates, deflation MAE.

    Parameters
    ----------
    label, deflation : ndarray
        True class (0 none, 1-4 wheel) and pressure loss (%).
    predicted, predicted_deflation : ndarray
        The diagnosis.
    wheel_deflations : ndarray, shape (N, 4), optional
        Every wheel's estimated deflation (%), for ``deflation_mae_true_wheel_pct``:
        the estimate at the true wheel against the truth over every faulty drive,
        the regression alone, whatever the wheel declared.

    Returns
    -------
    dict
        Plain JSON values (see the keys). ``deflation_mae_pct`` is over the faults
        put on the right wheel only (a missed or misplaced fault has no deflation
        to compare), so two diagnoses' MAEs rest on different drives. ``macro_f1``
        averages all five classes; one that neither the truth nor the diagnosis
        holds counts 0 (scikit-learn's convention, stated here rather than warned
        about on every small split).
    """
    label, predicted = np.asarray(label), np.asarray(predicted)
    deflation = np.asarray(deflation, dtype=np.float64)
    predicted_deflation = np.asarray(predicted_deflation, dtype=np.float64)
    healthy, faulty = label == 0, label > 0
    correct_wheel = faulty & (predicted == label)
    bins = []
    for lo, hi in DEFLATION_BINS:
        inside = faulty & (deflation >= lo) & ((deflation < hi) | (hi == DEFLATION_BINS[-1][1]))
        n = int(inside.sum())
        bins.append(
            {
                "bin_pct": [lo, hi],
                "n": n,
                "detection_rate": float(np.mean(predicted[inside] > 0)) if n else None,
                "localisation_accuracy": float(np.mean(predicted[inside] == label[inside]))
                if n
                else None,
            }
        )
    errors = np.abs(predicted_deflation[correct_wheel] - deflation[correct_wheel])
    return {
        "n": int(label.size),
        "accuracy": float(np.mean(predicted == label)),
        "macro_f1": float(
            f1_score(
                label,
                predicted,
                average="macro",
                labels=range(len(FAULT_CLASSES)),
                zero_division=0.0,
            )
        ),
        "confusion_matrix": confusion_matrix(
            label, predicted, labels=range(len(FAULT_CLASSES))
        ).tolist(),
        "classes": list(FAULT_CLASSES),
        "false_alarm_rate": float(np.mean(predicted[healthy] > 0)) if healthy.any() else None,
        "detection_rate": float(np.mean(predicted[faulty] > 0)) if faulty.any() else None,
        "bins": bins,
        "deflation_mae_pct": float(np.mean(errors)) if errors.size else None,
        "deflation_mae_true_wheel_pct": _true_wheel_mae(label, deflation, wheel_deflations),
    }


def _true_wheel_mae(
    label: np.ndarray, deflation: np.ndarray, wheel_deflations: np.ndarray | None
) -> float | None:
    faulty = label > 0
    if wheel_deflations is None or not faulty.any():
        return None
    estimate = np.asarray(wheel_deflations)[faulty, label[faulty] - 1]
    return float(np.mean(np.abs(estimate - np.asarray(deflation)[faulty])))


FALSE_ALARM_BUDGETS = (0.02, 0.05, 0.10)
"""False-alarm rates at which :func:`operating_points` reports the detection rate."""


def alarm_threshold(healthy_scores: np.ndarray, budget: float) -> float:
    """The fault-score threshold that ``budget`` of the healthy drives exceed.

    With ``n`` healthy scores, exactly ``floor(budget * n)`` of them (ties aside)
    lie strictly above the threshold returned, which is the rule ``score >
    threshold`` of every alarm in this project.
    """
    ordered = np.sort(np.asarray(healthy_scores, dtype=np.float64))
    allowed = int(np.floor(budget * ordered.size + 1e-9))
    return float(ordered[ordered.size - allowed - 1]) if allowed < ordered.size else -np.inf


def operating_points(label: np.ndarray, deflation: np.ndarray, score: np.ndarray) -> list[dict]:
    """Detection rates when the alarm threshold is set for a given false-alarm rate.

    ``score`` is a fault score, larger for a likelier fault (the estimators'
    ``fault_score``); for each budget in :data:`FALSE_ALARM_BUDGETS` the threshold
    is the healthy drives' score quantile that lets at most that share of them
    raise an alarm, and the detection rate is the share of faulty drives (overall
    and per deflation bin) whose score exceeds it. This separates what a model
    knows from where its default decision rule sits. ``false_alarm_rate`` is the
    share of healthy drives that the threshold lets alarm: below the budget when
    ``budget x healthy drives`` is not a whole number (0 for a 2 % budget and
    fewer than 50 healthy drives).
    """
    label, score = np.asarray(label), np.asarray(score, dtype=np.float64)
    deflation = np.asarray(deflation, dtype=np.float64)
    healthy, faulty = score[label == 0], label > 0
    out = []
    for budget in FALSE_ALARM_BUDGETS:
        if healthy.size == 0 or not faulty.any():
            break
        threshold = alarm_threshold(healthy, budget)
        alarm = score > threshold
        bins = []
        for lo, hi in DEFLATION_BINS:
            inside = faulty & (deflation >= lo) & ((deflation < hi) | (hi == DEFLATION_BINS[-1][1]))
            bins.append(float(np.mean(alarm[inside])) if inside.any() else None)
        out.append(
            {
                "false_alarm_budget": budget,
                "false_alarm_rate": float(np.mean(healthy > threshold)),
                "threshold": threshold,
                "detection_rate": float(np.mean(alarm[faulty])),
                "bins_detection_rate": bins,
            }
        )
    return out


def confirmed_warnings(labels: np.ndarray, confirm: int) -> list[tuple[int, int]]:
    """Warnings of a monitor that waits for ``confirm`` consecutive windows to agree.

    Parameters
    ----------
    labels : ndarray of int, shape (n,)
        Per-window diagnoses of one drive in time order (0 none, 1 fl ... 4 rr).
    confirm : int
        Consecutive windows that must name the same faulty wheel (at least 1);
        after a warning the count starts again.

    Returns
    -------
    list of (int, int)
        ``(window, label)`` of every warning, ``window`` the index of the window
        that completes it.
    """
    if confirm < 1:
        raise ValueError(f"confirm must be at least 1, got {confirm}")
    warnings, run, previous = [], 0, 0
    for k, label in enumerate(np.asarray(labels, dtype=int).tolist()):
        run = run + 1 if label and label == previous else int(label > 0)
        previous = label
        if run == confirm:
            warnings.append((k, label))
            run, previous = 0, 0
    return warnings


def table(named: dict[str, dict[str, Any]]) -> str:
    """Side-by-side text table of :func:`scores` results, one column per name."""
    rows = [("drives", lambda s: f"{s['n']}")]
    rows += [
        ("accuracy", lambda s: f"{s['accuracy']:.3f}"),
        ("macro-F1", lambda s: f"{s['macro_f1']:.3f}"),
        ("false alarms (healthy)", lambda s: _pct(s["false_alarm_rate"])),
        ("detection (all faults)", lambda s: _pct(s["detection_rate"])),
    ]
    for k, (lo, hi) in enumerate(DEFLATION_BINS):
        rows.append((f"detect / locate {lo:.0f}-{hi:.0f} %", lambda s, k=k: _bin(s["bins"][k])))
    rows.append(("deflation MAE, located (pp)", lambda s: _num(s["deflation_mae_pct"])))
    rows.append(
        ("deflation MAE, true wheel", lambda s: _num(s.get("deflation_mae_true_wheel_pct")))
    )
    width = max(len(r[0]) for r in rows) + 2
    cols = list(named)
    lines = ["".ljust(width) + "".join(f"{c:>18s}" for c in cols)]
    for name, fmt in rows:
        lines.append(name.ljust(width) + "".join(f"{fmt(named[c]):>18s}" for c in cols))
    return "\n".join(lines)


def _pct(x: float | None) -> str:
    return "-" if x is None else f"{100 * x:.1f} %"


def _num(x: float | None) -> str:
    return "-" if x is None else f"{x:.2f}"


def _bin(b: dict[str, Any]) -> str:
    if not b["n"]:
        return "-"
    return f"{100 * b['detection_rate']:.0f} / {100 * b['localisation_accuracy']:.0f} %"


def healthy_drives(loss_pct: np.ndarray, healthy_pct: float = HEALTHY_PCT) -> np.ndarray:
    """Rows of tyre losses (N, 4, %) with every tyre healthy (below ``healthy_pct``,
    :data:`~generator.calibration.HEALTHY_PCT`), as a mask: the drives that set an
    alarm threshold, which a tyre leaking to just below :data:`LOW_PCT` must not."""
    return (np.asarray(loss_pct) < healthy_pct).all(axis=1)


def tyre_scores(
    loss_pct: np.ndarray,
    low_pred: np.ndarray,
    loss_pred: np.ndarray | None = None,
    low_pct: float = LOW_PCT,
    healthy_pct: float = HEALTHY_PCT,
) -> dict[str, Any]:
    """Per-tyre scores of a diagnosis that may name one to four low tyres.

    Parameters
    ----------
    loss_pct : ndarray, shape (N, 4)
        Each tyre's true pressure loss against the reset (%).
    low_pred : ndarray of bool, shape (N, 4)
        The tyres judged low.
    loss_pred : ndarray, shape (N, 4), optional
        The estimated losses (%), for the per-tyre MAE.
    low_pct : float
        A tyre is truly low from this loss on (%).
    healthy_pct : float
        A tyre is healthy below this loss (%); between the two it is *marginal*
        (:data:`generator.calibration.HEALTHY_PCT`): naming it is neither a hit nor
        an error, and a drive whose worst tyre is marginal is neither healthy nor
        faulty.

    Returns
    -------
    dict
        ``n``, ``healthy`` (drives with every tyre healthy), ``false_alarm_rate``
        (healthy drives with any tyre judged low); ``marginal`` and
        ``marginal_alarm_rate`` (drives whose worst tyre is marginal, and the share
        that alarm: not scored); one low tyre: ``one_tyre`` per loss bin (``10-20``,
        ``20-30``, ``30+``) with ``n``, ``detected`` (any alarm) and ``right_tyre``
        (that tyre judged low and no other but marginal ones); ``multi_exact_set``
        (two to four low tyres: the low set named, marginal tyres either way) and its
        ``n``; ``diffuse_detected`` (all four low by 20 % or more: any alarm) and its
        ``n``; ``loss_mae_pp`` over every tyre of every drive.
    """
    loss = np.asarray(loss_pct, dtype=np.float64)
    truth = loss >= low_pct
    marginal = (loss >= healthy_pct) & ~truth
    low_pred = np.asarray(low_pred, dtype=bool)
    count = truth.sum(axis=1)
    alarm = low_pred.any(axis=1)
    exact = ((low_pred == truth) | marginal).all(axis=1)
    healthy = healthy_drives(loss, healthy_pct)
    marginal_drive = (count == 0) & ~healthy

    def rate(mask: np.ndarray, hit: np.ndarray) -> float | None:
        return float(hit[mask].mean()) if mask.any() else None

    one = count == 1
    worst = loss.max(axis=1)
    bins = {}
    for name, lo, hi in (("10-20", 10.0, 20.0), ("20-30", 20.0, 30.0), ("30+", 30.0, np.inf)):
        m = one & (worst >= lo) & (worst < hi)
        bins[name] = {"n": int(m.sum()), "detected": rate(m, alarm), "right_tyre": rate(m, exact)}
    multi = count >= 2
    diffuse = (loss >= 20.0).all(axis=1)
    out: dict[str, Any] = {
        "n": len(loss),
        "healthy": int(healthy.sum()),
        "false_alarm_rate": rate(healthy, alarm),
        "marginal": int(marginal_drive.sum()),
        "marginal_alarm_rate": rate(marginal_drive, alarm),
        "one_tyre": bins,
        "multi_n": int(multi.sum()),
        "multi_exact_set": rate(multi, exact),
        "diffuse_n": int(diffuse.sum()),
        "diffuse_detected": rate(diffuse, alarm),
        "diffuse_all_four": rate(diffuse, low_pred.all(axis=1)),
    }
    if loss_pred is not None:
        out["loss_mae_pp"] = float(np.mean(np.abs(np.asarray(loss_pred) - loss)))
    return out


def right_tyre_rate(scores: dict[str, Any], bins: tuple[str, ...] = ("20-30", "30+")) -> float:
    """Share of the one-low-tyre drives of ``bins`` (:func:`tyre_scores`) on which that
    tyre alone was named; 0 when there are none (-)."""
    picked = [scores["one_tyre"][b] for b in bins]
    n = sum(b["n"] for b in picked)
    return sum((b["right_tyre"] or 0) * b["n"] for b in picked) / max(n, 1)


def tyre_table(named: dict[str, dict[str, Any]]) -> str:
    """Side-by-side text table of :func:`tyre_scores` results."""
    rows = [
        ("false alarms (healthy)", lambda s: _pct(s["false_alarm_rate"])),
        ("alarms, a tyre 5-10 % low", lambda s: _pct(s["marginal_alarm_rate"])),
    ]
    for b in ("10-20", "20-30", "30+"):
        rows.append(
            (
                f"one tyre {b} %: det / tyre",
                lambda s, b=b: (
                    f"{_pct(s['one_tyre'][b]['detected'])} / {_pct(s['one_tyre'][b]['right_tyre'])}"
                ),
            )
        )
    rows += [
        ("2-4 low: exact set", lambda s: _pct(s["multi_exact_set"])),
        ("all four >= 20 %: detected", lambda s: _pct(s["diffuse_detected"])),
        ("per-tyre loss MAE (pp)", lambda s: _num(s.get("loss_mae_pp"))),
    ]
    lines = [f"{'':28s}" + "".join(f"{name:>22s}" for name in named)]
    for label, cell in rows:
        lines.append(f"{label:28s}" + "".join(f"{cell(s):>22s}" for s in named.values()))
    return "\n".join(lines)
