"""Independent jobs in worker processes, with Ctrl-C and SIGTERM stopping every one of them.

:func:`run_jobs` runs ``fn(job, stop)`` for each job, in ``workers`` processes (or here, for one
worker), ``stop`` being a callable that turns true once the user interrupts: the parent decides
what Ctrl-C means, each worker ignores SIGINT and polls a shared event, and a run that sees it ends
at its current moment (``termination = "interrupted"``). BLAS is held to one thread per worker.
"""

from __future__ import annotations

import multiprocessing
import signal
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from typing import Any

from .._threads import one_blas_thread, set_one_blas_thread
from .interrupt import stop_requests

__all__ = ["run_jobs"]

_WORKER: dict[str, Any] = {}
"""A worker process's stop event (set by the parent on Ctrl-C), from :func:`_worker_init`."""


def _worker_init(stop_event) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _WORKER["stop"] = stop_event.is_set
    set_one_blas_thread()


def _call(fn: Callable, job: Any) -> Any:
    return fn(job, _WORKER.get("stop"))


def run_jobs(
    fn: Callable[[Any, Callable[[], bool] | None], Any],
    jobs: Sequence[Any],
    workers: int,
    on_done: Callable[[int, Any], None] | None = None,
) -> tuple[list[Any], bool]:
    """``[fn(job, stop) for job in jobs]`` in ``workers`` processes (``fn`` importable at module
    level), and whether the user interrupted; ``on_done(i, result)`` is called in this process as
    each job finishes."""
    results: list[Any] = [None] * len(jobs)
    with stop_requests() as stopped:
        if workers > 1 and len(jobs) > 1:
            event = multiprocessing.get_context().Event()
            with ProcessPoolExecutor(
                max_workers=min(workers, len(jobs)), initializer=_worker_init, initargs=(event,)
            ) as pool:
                pending = {pool.submit(_call, fn, j): i for i, j in enumerate(jobs)}
                waiting = set(pending)
                while waiting:
                    done, waiting = wait(waiting, timeout=0.2, return_when=FIRST_COMPLETED)
                    for f in done:
                        results[pending[f]] = f.result()
                        if on_done is not None:
                            on_done(pending[f], results[pending[f]])
                    if stopped():
                        event.set()
        else:
            with one_blas_thread():
                for i, j in enumerate(jobs):
                    results[i] = fn(j, stopped)
                    if on_done is not None:
                        on_done(i, results[i])
                    if stopped():
                        break
        return results, stopped()
