"""Stopping a long run cleanly on Ctrl-C (SIGINT) or SIGTERM, keeping what it has done.

:func:`stop_requests` turns those signals into a request that the simulation loops poll between
control periods (or compiled chunks): the run then ends with ``termination = "interrupted"`` and
its record up to that moment, instead of a ``KeyboardInterrupt`` unwinding it. A second Ctrl-C
raises ``KeyboardInterrupt`` at once, for when stopping cleanly takes too long.

A signal that was ignored when the program started (a job started with ``&`` from a script, or
under ``nohup``) stays ignored, as POSIX programs do.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager

__all__ = ["stop_requests"]

_SIGNALS = (signal.SIGINT, signal.SIGTERM)


@contextmanager
def stop_requests() -> Iterator[Callable[[], bool]]:
    """A callable that tells whether SIGINT or SIGTERM arrived since the context was entered.

    Outside the main thread (where Python cannot install signal handlers) the callable is always
    false and the signals keep their handlers.
    """
    if threading.current_thread() is not threading.main_thread():
        yield lambda: False
        return
    requested = threading.Event()

    def handler(signum, frame) -> None:
        if requested.is_set() and signum == signal.SIGINT:
            raise KeyboardInterrupt
        requested.set()

    previous = {s: signal.signal(s, handler) for s in _SIGNALS if signal.getsignal(s) is not signal.SIG_IGN}
    try:
        yield requested.is_set
    finally:
        for s, h in previous.items():
            signal.signal(s, h)
