"""Shared benchmark plumbing: one BLAS thread, medians of repeated timings."""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable

import numpy  # noqa: F401  (loads numpy's BLAS, so that the limit below reaches it)
import scipy.linalg  # noqa: F401  (and scipy's, a separate OpenBLAS)
from threadpoolctl import threadpool_limits

# One thread for BLAS/OpenMP: the targets are per core. threadpoolctl limits only the
# libraries already loaded, hence the imports above; left at two threads, OpenBLAS
# wakes its second thread for every small matrix and SSI takes 2-3x as long.
threadpool_limits(1)


def median_seconds(fn: Callable[[], object], repeats: int) -> float:
    """Median wall time of ``repeats`` calls of ``fn`` after one warm-up call (s)."""
    fn()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times)
