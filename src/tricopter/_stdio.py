"""Standard streams a caller closed (``>&-``) replaced by ``/dev/null``, so that a command's work
is done and saved although nothing can be printed."""

from __future__ import annotations

import os
import sys

__all__ = ["reopen_closed_streams"]


def reopen_closed_streams() -> None:
    """Replace a closed (``None``) ``sys.stdin``, ``sys.stdout`` or ``sys.stderr`` by ``/dev/null``."""
    for name in ("stdin", "stdout", "stderr"):
        if getattr(sys, name) is None:
            setattr(sys, name, open(os.devnull, "r" if name == "stdin" else "w", encoding="utf-8"))
