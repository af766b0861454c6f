"""Cores and BLAS threads: a simulation worker uses one core, so ``--workers N`` means N cores.

NumPy's and SciPy's OpenBLAS start a thread per core and, after a call, let them spin waiting for
more work; next to simulation threads (or another process) on the same cores those spinning
threads only take time away. The simulation's linear algebra is 3x3 to a few dozen states, far
below where threads pay, so simulation workers run BLAS on one thread
(:func:`one_blas_thread`).
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager

__all__ = ["one_blas_thread", "set_one_blas_thread", "usable_cores"]


def usable_cores() -> int:
    """The cores this process may run on (its CPU affinity, which containers and ``taskset``
    narrow; ``os.cpu_count()`` where the platform has no affinity)."""
    if hasattr(os, "sched_getaffinity"):
        return max(1, len(os.sched_getaffinity(0)))
    return os.cpu_count() or 1


@contextmanager
def one_blas_thread() -> Iterator[None]:
    """BLAS (OpenBLAS, MKL, ...) limited to one thread inside the context, restored after."""
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1, user_api="blas"):
        yield


def set_one_blas_thread() -> None:
    """BLAS limited to one thread for the rest of this process (a worker process)."""
    from threadpoolctl import threadpool_limits

    threadpool_limits(limits=1, user_api="blas")
