"""Figures of the identification: stabilization diagrams and body mode shapes.

Every figure of the project (these, the study's, the models' scorecards) is
drawn with :func:`pyplot` and written with :func:`save_png`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from common.io import atomic_path
from features.preprocess import Band
from features.stabilization import Stabilization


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


class BandView(Protocol):
    """What a stabilization diagram needs of one band's identification
    (:class:`features.identify.BandIdentification`)."""

    band: Band
    fs_hz: float
    data: np.ndarray
    stabilization: Stabilization


class IdentificationView(Protocol):
    """What :func:`plot_stabilization` needs of a whole identification."""

    @property
    def bands(self) -> Sequence[BandView]: ...


POLE_KINDS = (
    ("rejected", ".", "0.75"),
    ("physical, not stable", "x", "tab:orange"),
    ("stable", "o", "tab:blue"),
)
"""How a stabilization diagram draws each kind of pole: legend label, marker, colour."""


def draw_stabilization(ax: Any, view: BandView, xlim: tuple[float, float]) -> Any:
    """Draw one band's poles, frequency against model order, over its signal's spectrum.

    Poles are drawn by kind (:data:`POLE_KINDS`): rejected by the physical filter,
    physical but not stable, stable; the band's selection window is shaded and
    the mean power spectral density of the band signal's channels is drawn in
    light grey on a twin axis behind (Welch, resolution a tenth of the band's
    lower edge: smooth, yet finer than any peak). Selected modes are left to the
    caller.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
        Axes to draw on.
    view : BandView
        The band's identification.
    xlim : (float, float)
        Frequency range shown (Hz).

    Returns
    -------
    matplotlib.axes.Axes
        The twin axis of the spectrum ((m/s^2)^2/Hz).
    """
    from scipy.signal import welch

    st = view.stabilization
    nperseg = min(
        view.data.shape[0], 2 ** math.ceil(math.log2(10 * view.fs_hz / view.band.f_lo_hz))
    )
    f_psd, psd = welch(view.data, fs=view.fs_hz, nperseg=nperseg, axis=0)
    keep = (f_psd >= xlim[0]) & (f_psd <= xlim[1])
    twin = ax.twinx()
    mean_psd = psd[keep].mean(axis=1)
    twin.semilogy(f_psd[keep], mean_psd, color="0.8", lw=1.0, zorder=0)
    twin.set_ylim(mean_psd.max() * 1e-4, mean_psd.max() * 3)
    twin.tick_params(axis="y", colors="0.5")
    ax.set_zorder(twin.get_zorder() + 1)
    ax.patch.set_visible(False)
    shown = (st.f_hz >= xlim[0]) & (st.f_hz <= xlim[1])
    masks = (shown & ~st.physical, shown & st.physical & ~st.stable, shown & st.stable)
    for mask, (label, marker, colour) in zip(masks, POLE_KINDS, strict=True):
        ax.plot(
            st.f_hz[mask],
            st.order[mask],
            marker,
            ms=2 if marker == "." else 3,
            mfc="none",
            color=colour,
            label=label,
        )
    ax.axvspan(view.band.f_lo_hz, view.band.f_hi_hz, color="tab:green", alpha=0.05)
    ax.set_xlim(*xlim)
    return twin


def _listing(mode: object) -> str:
    """``f Hz, zeta z`` of a selected mode, with +- one standard deviation when known."""
    f, z = mode.f_hz, mode.zeta  # type: ignore[attr-defined]
    f_std, z_std = mode.f_std_hz, mode.zeta_std  # type: ignore[attr-defined]
    if np.isfinite(f_std):
        return f"{f:.2f} \u00b1 {f_std:.2f} Hz, \u03b6 {z:.2f} \u00b1 {z_std:.2f}"
    return f"{f:.2f} Hz, \u03b6 {z:.2f}"


def plot_stabilization(result: IdentificationView, path: str | Path) -> Path:
    """Draw the stabilization diagrams of all bands to a PNG file.

    Each band gets a panel (:func:`draw_stabilization`) from 0 Hz to its
    anti-alias edge, with the selected modes as vertical lines, listed with
    frequency and damping ratio; a mode with a frequency standard deviation
    (:mod:`features.uncertainty`) gets its 95 % interval as a shaded band and in
    the listing.

    Parameters
    ----------
    result : Identification
        Anything with ``bands``, each having ``band``, ``fs_hz``, ``data`` and
        ``stabilization`` (see :class:`features.identify.Identification`).
    path : str or Path
        Output PNG file, written atomically.

    Returns
    -------
    Path
        The written file.
    """
    bands = list(result.bands)
    fig, axes = pyplot().subplots(1, len(bands), figsize=(6.5 * len(bands), 5.0), squeeze=False)
    for ax, view in zip(axes[0], bands, strict=True):
        twin = draw_stabilization(ax, view, (0.0, min(view.band.lowpass_hz, view.fs_hz / 2)))
        twin.set_ylabel("mean PSD of channels ((m/s$^2$)$^2$/Hz)", color="0.5")
        modes = view.stabilization.modes
        for k, mode in enumerate(modes):
            ax.axvline(
                mode.f_hz, color="tab:red", lw=1.0, label="selected mode" if k == 0 else None
            )
            if np.isfinite(mode.f_std_hz):
                half = 1.96 * mode.f_std_hz
                ax.axvspan(
                    mode.f_hz - half,
                    mode.f_hz + half,
                    color="tab:red",
                    alpha=0.12,
                    lw=0,
                    label="95 % interval" if k == 0 else None,
                )
        if modes:
            # Close modes would overprint labels at their lines: list them in a box instead.
            listing = "\n".join(_listing(m) for m in modes)
            ax.text(
                0.02,
                0.98,
                "selected:\n" + listing,
                transform=ax.transAxes,
                ha="left",
                va="top",
                fontsize=7,
                color="tab:red",
                bbox={"facecolor": "white", "alpha": 0.8, "edgecolor": "0.8"},
            )
        ax.set_xlabel("frequency (Hz)")
        ax.set_ylabel("model order (-)")
        ax.set_title(f"{view.band.title()}, {view.fs_hz:g} Hz")
        ax.legend(loc="lower right", fontsize=7)
    fig.tight_layout()
    return save_png(fig, path, dpi=120)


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
