"""The BLAS and OpenMP thread pools of a solve (``SolverSettings.blas_threads``).

A solve's dense algebra is small: pools of threads fighting for busy cores slow it down
rather than up, so a solve runs with its pools limited, and the previous limits come back
after it.
"""

from __future__ import annotations

import contextlib

from threadpoolctl import threadpool_limits

__all__ = ["thread_pools"]


def thread_pools(threads: int | None):
    """The BLAS / OpenMP pools limited to ``threads`` for a with-block; no limit for None."""
    if threads is None:
        return contextlib.nullcontext()
    return threadpool_limits(limits=int(threads))
