"""Figures: headless matplotlib, atomic PNG files, and the body modes drawn on the car's corners.

Every figure of the project (stabilization diagrams, mode shapes, the study's
figures, the models' scorecards) is drawn with :func:`pyplot` and written with
:func:`save_png`.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from features.io import atomic_path


def pyplot() -> Any:
    """``matplotlib.pyplot`` on the non-interactive Agg backend (no display needed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_png(fig: Any, path: str | Path, dpi: int = 110) -> Path:
    """Write a matplotlib figure as a PNG file atomically, then close it.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure.
    path : str or Path
        Output file; an interrupted write leaves no partial file behind.
    dpi : int
        Resolution (dots per inch).

    Returns
    -------
    Path
    """
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=dpi, format="png")
    pyplot().close(fig)
    return Path(path)


# Corner positions in the plan view (x forward, y left), metres of the paper's car.
_CORNER_XY = np.array([[1.4, 0.7], [1.4, -0.7], [-1.4, 0.7], [-1.4, -0.7]])
_OUTLINE = [0, 1, 3, 2, 0]  # fl -> fr -> rr -> rl -> fl


def plot_mode_shapes(
    modes: Sequence[object],
    path: str | Path,
    title: str = "Body mode shapes",
    scale_m: float = 0.6,
) -> Path:
    """Draw mode shapes as deformed body outlines over the undeformed car (PNG).

    Parameters
    ----------
    modes : sequence
        Objects with ``label``, ``f_hz``, ``zeta``, ``shape`` (fl, fr, rl, rr) and,
        optionally, ``energy_pct`` (e.g. :class:`features.analysis.IdentifiedMode`).
    path : str or Path
        Output PNG file, written atomically.
    title : str
        Figure title.
    scale_m : float
        Drawn height of a unit shape component (m of the plot's vertical axis).

    Returns
    -------
    Path
    """
    plt = pyplot()
    modes = list(modes)
    n = max(1, len(modes))
    fig = plt.figure(figsize=(4.2 * n, 4.2))
    for k, mode in enumerate(modes):
        ax = fig.add_subplot(1, n, k + 1, projection="3d")
        shape = np.asarray(mode.shape, dtype=float)
        z = scale_m * shape
        x, y = _CORNER_XY[_OUTLINE, 0], _CORNER_XY[_OUTLINE, 1]
        ax.plot(x, y, np.zeros_like(x), color="0.6", ls="--", lw=1)
        ax.plot(x, y, z[_OUTLINE], color="tab:blue", lw=2)
        for (cx, cy), cz, name, value in zip(
            _CORNER_XY, z, ("fl", "fr", "rl", "rr"), shape, strict=True
        ):
            ax.plot([cx, cx], [cy, cy], [0, cz], color="tab:red", lw=1.5)
            ax.text(cx, cy, cz, f" {name} {value:+.2f}", fontsize=7)
        energy = getattr(mode, "energy_pct", None)
        label = mode.label or "unlabelled"
        text = f"{label}\n{mode.f_hz:.3f} Hz, \u03b6 = {mode.zeta:.3f}"
        if energy is not None and np.isfinite(energy):
            text += f", energy {energy:.1f} %"
        ax.set_title(text, fontsize=9)
        ax.set_xlabel("x forward (m)", fontsize=7)
        ax.set_ylabel("y left (m)", fontsize=7)
        ax.set_zlabel("shape (-)", fontsize=7)
        ax.set_zlim(-scale_m * 1.1, scale_m * 1.1)
        ax.set_zticks([-scale_m, 0, scale_m], ["-1", "0", "+1"])
        ax.tick_params(labelsize=6)
        ax.view_init(elev=22, azim=-60)
    fig.suptitle(title)
    fig.tight_layout()
    return save_png(fig, path)
