"""The ``tricopter`` command's entry point, ready for signals and closed streams before anything
heavy is imported.

Ctrl-C or SIGTERM while the command is still loading its modules ends it with the usual exit code
130 and one line, not a traceback; a standard output or error closed by the caller (``>&-``) is
replaced by ``/dev/null`` so that the work is done and saved although nothing can be printed.
"""

from __future__ import annotations

import signal
import sys

from ._stdio import reopen_closed_streams

__all__ = ["EXIT_INTERRUPTED", "main"]

EXIT_INTERRUPTED = 130


def _interrupt(signum, frame) -> None:
    raise KeyboardInterrupt


def main(argv: list[str] | None = None) -> int:
    """Run the command line (:func:`tricopter.cli.main`) and return its exit status."""
    reopen_closed_streams()
    if signal.getsignal(signal.SIGTERM) is signal.SIG_DFL:
        signal.signal(signal.SIGTERM, _interrupt)
    try:
        from .cli import main as cli_main
    except KeyboardInterrupt:
        try:
            print("interrupted", file=sys.stderr, flush=True)
        except (OSError, ValueError):
            pass
        return EXIT_INTERRUPTED
    return cli_main(argv)


if __name__ == "__main__":
    sys.exit(main())
