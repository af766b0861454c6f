"""Progress reporting for long runs: a bar on a terminal, a plain line every 10 % otherwise (logs,
CI, worker processes). A progress line that cannot be written (stderr closed or a broken pipe)
never stops the work it reports on."""

from __future__ import annotations

import sys
from collections.abc import Callable

__all__ = ["percent_lines", "progress_bar"]


def _say(text: str) -> bool:
    try:
        print(text, file=sys.stderr, flush=True)
    except (OSError, ValueError):  # closed or broken stderr: keep working, quietly
        return False
    return True


def percent_lines(label: str, step_pct: int = 10) -> Callable[[float], None]:
    """A progress callback printing ``label: N %`` to stderr each time another ``step_pct`` is done."""
    marks = list(range(step_pct, 101, step_pct))

    def report(fraction: float) -> None:
        while marks and fraction * 100.0 >= marks[0] - 1e-9:
            if not _say(f"{label}: {marks.pop(0):3d} %"):
                marks.clear()

    return report


def progress_bar(total: float, label: str, unit: str) -> Callable[[float], None]:
    """A callback taking the amount done so far (``0 .. total``, in ``unit``): a tqdm bar when
    stderr is a terminal, :func:`percent_lines` otherwise."""
    if not sys.stderr.isatty():
        lines = percent_lines(f"{label} ({total:g} {unit})")
        return lambda done: lines(done / total if total else 1.0)

    from tqdm import tqdm

    bar = tqdm(total=total, unit=unit, desc=label, file=sys.stderr, mininterval=0.5, leave=False)

    def update(done: float) -> None:
        try:
            bar.n = done
            bar.refresh()
            if done >= total:
                bar.close()
        except (OSError, ValueError):
            pass

    return update
