"""Set-up of the processes that simulate and analyse drives in bulk.

:func:`prepare_worker` initialises every worker of the project's process pools
(datasets, studies) and Dask workers: one BLAS thread each, so that W workers
use W cores (two OpenBLAS threads per worker on a 2-core machine halve the
throughput), and :func:`keep_freed_memory`. The command lines that make
datasets call :func:`keep_freed_memory` in their own process too, which does the
work when it runs with one worker; library calls leave the caller's process as
it is.
"""

from __future__ import annotations

import ctypes
import sys

M_TRIM_THRESHOLD = -1
M_MMAP_THRESHOLD = -3
"""glibc's ``mallopt`` parameters (``malloc.h``)."""
MMAP_THRESHOLD_BYTES = 32 * 1024 * 1024
"""Blocks from this size on are mapped from the system (glibc's largest setting on
64-bit machines; its default starts at 128 kB)."""
TRIM_THRESHOLD_BYTES = 128 * 1024 * 1024
"""Freed memory at the top of the heap is given back beyond this much (default 128 kB)."""


def keep_freed_memory() -> bool:
    """Let glibc's malloc serve large arrays from the heap and keep freed memory.

    A drive's arrays are larger than glibc's default mmap threshold (a 60 s,
    200 Hz record of four channels is 384 kB, its transfer function 1.5 MB): each
    is mapped fresh, page-faulted in and unmapped again. On 100 episodes of 60 s
    this took about a tenth of a worker's CPU time (43 against 39 ms an episode,
    four interleaved runs each; the arrays and results are the same). The cost: a
    process keeps up to :data:`TRIM_THRESHOLD_BYTES` of freed memory.

    Returns
    -------
    bool
        True if the C library took both settings (glibc on Linux); elsewhere
        nothing changes and the result is False.
    """
    if not sys.platform.startswith("linux"):
        return False
    mallopt = getattr(ctypes.CDLL(None), "mallopt", None)
    if mallopt is None:
        return False
    mallopt.argtypes = (ctypes.c_int, ctypes.c_int)
    took = mallopt(M_MMAP_THRESHOLD, MMAP_THRESHOLD_BYTES)
    return bool(took and mallopt(M_TRIM_THRESHOLD, TRIM_THRESHOLD_BYTES))


def prepare_worker() -> None:
    """Initialise a worker process: one BLAS thread and :func:`keep_freed_memory`."""
    from threadpoolctl import threadpool_limits

    threadpool_limits(1)
    keep_freed_memory()
