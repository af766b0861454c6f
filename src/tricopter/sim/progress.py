"""Progress reporting for long runs: a plain line every 10 % (for logs, CI and worker processes)."""

from __future__ import annotations

import sys
from collections.abc import Callable

__all__ = ["percent_lines"]


def percent_lines(label: str, step_pct: int = 10) -> Callable[[float], None]:
    """A progress callback printing ``label: N %`` to stderr each time another ``step_pct`` is done."""
    marks = list(range(step_pct, 101, step_pct))

    def report(fraction: float) -> None:
        while marks and fraction * 100.0 >= marks[0] - 1e-9:
            print(f"{label}: {marks.pop(0):3d} %", file=sys.stderr, flush=True)

    return report
