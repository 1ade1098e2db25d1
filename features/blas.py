"""SSI's linear algebra on one BLAS thread.

The matrices of SSI are small (at most a few hundred rows): a second OpenBLAS
thread only adds its wake-up latency to every product and decomposition, and
``analyse`` takes about twice as long on two threads as on one (32 against 65 ms
for a 60 s record on this project's 2-core machines). :func:`one_blas_thread`
limits BLAS to one thread for the duration of a call and restores the previous
setting afterwards, so callers keep their own setting everywhere else.
"""

from __future__ import annotations

from collections.abc import Callable
from functools import cache, wraps
from typing import ParamSpec, TypeVar

from threadpoolctl import ThreadpoolController

P = ParamSpec("P")
R = TypeVar("R")


@cache
def _controller() -> ThreadpoolController:
    # Created at the first call, when numpy's and scipy's BLAS libraries are loaded;
    # a controller costs about 1 ms to build, its limit about 10 us to apply.
    return ThreadpoolController()


def one_blas_thread(fn: Callable[P, R]) -> Callable[P, R]:
    """Decorate ``fn`` to run with BLAS limited to one thread."""

    @wraps(fn)
    def wrapper(*args: P.args, **kwargs: P.kwargs) -> R:
        with _controller().limit(limits=1, user_api="blas"):
            return fn(*args, **kwargs)

    return wrapper
