"""The ``tricopter`` command line: one module per command group, each adding its parsers
(``register``) and handlers; this module parses, dispatches and turns every outcome into an exit
status.

Exit status: 0 done; 1 done, but the results could not go where asked (they were saved in a
temporary directory, which the message names), or an internal error; 2 bad input (a file, a value,
an option, an output directory): one message per problem on stderr naming the key or option, the
value and the allowed range, and nothing flown or written; 130 interrupted (Ctrl-C or SIGTERM),
after saying what was kept; 141 the output pipe was closed (``tricopter ... | head``).
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import tempfile
import traceback
import warnings

import numpy as np

from .._stdio import reopen_closed_streams
from .._version import __version__
from ..errors import Interrupted, TricopterError
from . import bench, experiments, identify, models, replay, runs, sitl, sweeps, tune
from .common import EXIT_BROKEN_PIPE, EXIT_ELSEWHERE, EXIT_INTERRUPTED, EXIT_USAGE, note

__all__ = ["build_parser", "main"]

_GROUPS = (runs, models, experiments, sweeps, tune, identify, sitl, replay, bench)
"""The command groups, in the order of the help."""


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``tricopter`` command."""
    parser = argparse.ArgumentParser(
        prog="tricopter", description="Simulate and control tilt-rotor tricopters (see README.md)."
    )
    parser.add_argument("--version", action="version", version=f"tricopter {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for group in _GROUPS:
        group.register(sub)
    return parser


def _internal_error(exc: BaseException) -> int:
    """An unexpected exception: one line for the user, the traceback in a file for a bug report."""
    fd, path = tempfile.mkstemp(prefix="tricopter-crash-", suffix=".txt")
    with os.fdopen(fd, "w") as f:
        f.write(f"tricopter {__version__}: {' '.join(sys.argv)}\n")
        traceback.print_exception(exc, file=f)
    note(
        f"internal error: {type(exc).__name__}: {exc}\n"
        f"This is a bug in tricopter; please report it with the details written to {path} "
        "(set TRICOPTER_DEBUG=1 to see them here)"
    )
    return EXIT_ELSEWHERE


def _print_error(exc: TricopterError) -> None:
    issues = getattr(exc, "issues", ())
    source = getattr(exc, "source", "")
    if issues:
        for issue in issues:
            note(f"error: {source + ': ' if source else ''}{issue}")
    else:
        note(f"error: {exc}")


def _terminate(signum, frame) -> None:
    raise KeyboardInterrupt


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    """A warning as one line on stderr (``warning: ...``), without the source line Python adds."""
    note(f"warning: {message}")


def main(argv: list[str] | None = None) -> int:
    """Entry point; returns the exit status (see the module docstring)."""
    reopen_closed_streams()
    warnings.showwarning = _show_warning
    parser = build_parser()
    args = parser.parse_args(argv)
    previous = None
    if _can_handle_signals() and signal.getsignal(signal.SIGTERM) is not signal.SIG_IGN:
        previous = signal.signal(signal.SIGTERM, _terminate)
    try:
        with np.errstate(all="ignore"):
            status = int(args.func(args))
        sys.stdout.flush()  # a closed pipe shows here, not in the interpreter's exit
        return status
    except Interrupted as exc:
        note(str(exc))
        return EXIT_INTERRUPTED
    except TricopterError as exc:
        _print_error(exc)
        return EXIT_USAGE
    except KeyboardInterrupt:
        note("interrupted")
        return EXIT_INTERRUPTED
    except BrokenPipeError:
        # the reader went away (``| head``): stop writing, without a second error at exit
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return EXIT_BROKEN_PIPE
    except MemoryError:
        note("error: out of memory")
        return EXIT_ELSEWHERE
    except Exception as exc:
        if os.environ.get("TRICOPTER_DEBUG"):
            raise
        return _internal_error(exc)
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


def _can_handle_signals() -> bool:
    import threading

    return threading.current_thread() is threading.main_thread()
