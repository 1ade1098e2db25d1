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
* shape magnitude, in two readings, because the shapes themselves are
  normalised (largest component 1) and the paper's Figure 4 says "the mode
  shapes show a gradual increase in their response magnitude": ``rms_mps2``,
  the RMS modal response ``sqrt(energy_pct / 100 * sum_c var(a_c))`` (m/s^2), the
  mode's absolute response on the road; and ``corner_share``, the deflated
  corner's share of the shape ``|phi_w| / ||phi||`` (-), independent of scaling.

The model's modal energy is exact: the corner accelerations are split into the
responses of the modes (the partial fractions of the transfer function from
the four road heights, each axle's wheel-hop pair in the basis localised on its
two wheels, see :func:`_pole_groups`), and mode ``j``'s energy is its
covariance with the whole response, ``sum_c E[y_jc y_c]`` =
``integral Re(H_j S_u H^H)_cc df`` over the one-sided road cross-spectrum
``S_u`` of :meth:`generator.RoadSpec.input_psd`. The modes' energies and the
direct feedthrough sum to the total variance; sensor noise adds ``noise^2`` of
it. This is the model-side counterpart of the SSI-cov correlation synthesis of
:mod:`features.energy`, which estimates the same split from the identified model.

The sensitivity of every feature is its change per 10 % deflation (straight
line fitted to the model's values over the study's deflations) against the
single-drive SSI scatter (standard deviation pooled over the deflations) when
only the first 30, 60 or 120 s of each drive are analysed.

Everything is reproducible from ``StudyConfig.seed``: drive ``k`` of every
deflation uses road and noise seed :func:`drive_seed` ``(seed, k)`` (the same
roads at every deflation), whatever the number of workers. Drives, the
stabilization cases and the figures run in a process pool with one BLAS thread
per worker.

The package: :mod:`~study.compute` (configuration, the model's modes,
the drives and their statistics), :mod:`~study.report` (``study.json``,
``summary.md``) and :mod:`~study.figures`; :func:`run_study` runs all three.

Outputs of :func:`write_report` (``python -m features study --report DIR``):

``study.json``
    ``config``, ``definitions``, ``vehicle``; ``table2`` (the paper's Table 2
    against the model) and ``ssi_baseline`` (the paper's SSI modes against the
    model and our SSI at the least deflation); ``deflations``: per deflation its
    ``pressure_bar``, ``model`` (per label ``f_hz``, ``f_undamped_hz``, ``zeta``,
    ``shape``, ``energy_pct``, ``energy_by_corner``, ``rms_mps2``,
    ``corner_share``) and ``ssi[T]`` per analysed duration ``T`` (per label
    ``detection_rate``, ``merged_rate`` and statistics, see :func:`mode_statistics`);
    ``sensitivity`` (:func:`sensitivity`). Strict JSON: missing values are null.
``summary.md``
    The same as Markdown tables (:func:`format_summary`).
figures
    :data:`FIGURES`: analogues of the paper's Figures 4-7 and a sensitivity chart.
"""

from __future__ import annotations

import os
from collections.abc import Callable

from study.compute import (
    DEFAULT_SENSITIVITY_DURATIONS_S,
    ModelMode,
    StudyConfig,
    StudyError,
    StudyResult,
    compute,
    drive_seed,
    mode_statistics,
    model_modes,
    sensitivity,
    worker_pool,
)
from study.figures import FIGURES
from study.report import format_summary, write_report

__all__ = [
    "DEFAULT_SENSITIVITY_DURATIONS_S",
    "FIGURES",
    "ModelMode",
    "StudyConfig",
    "StudyError",
    "StudyResult",
    "drive_seed",
    "format_summary",
    "mode_statistics",
    "model_modes",
    "run_study",
    "sensitivity",
    "write_report",
]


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
    with worker_pool(config.workers) as pool:
        result = compute(config, pool, progress)
        if report_dir is not None:
            write_report(result, report_dir, pool)
    return result
