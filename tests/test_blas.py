"""SSI runs on one BLAS thread and leaves the caller's setting as it was."""

from __future__ import annotations

import numpy as np
from threadpoolctl import threadpool_info, threadpool_limits

import features.identify
from features.analysis import analyse
from generator import presets, simulate_drive


def _blas_threads() -> set[int]:
    return {lib["num_threads"] for lib in threadpool_info() if lib["user_api"] == "blas"}


def test_analyse_uses_one_blas_thread_and_restores_the_setting(monkeypatch):
    seen = []
    ssi_cov = features.identify.ssi_cov_from_correlations

    def probe(*args, **kwargs):
        seen.append(_blas_threads())
        return ssi_cov(*args, **kwargs)

    monkeypatch.setattr(features.identify, "ssi_cov_from_correlations", probe)
    acc = simulate_drive(presets.paper(), duration_s=40.0, noise=0.01, seed=3).acc
    with threadpool_limits(2, user_api="blas"):
        analysis = analyse(acc, 200.0)
        after = _blas_threads()
    assert seen and all(threads == {1} for threads in seen)
    assert after == {2}
    assert np.isfinite([m.f_hz for m in analysis.modes]).all()
