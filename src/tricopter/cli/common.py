"""What every command shares: exit codes, the user's notes, option types, reports saved with a
fallback."""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import sys
from pathlib import Path

from ..errors import TricopterError

__all__ = [
    "EXIT_BROKEN_PIPE",
    "EXIT_ELSEWHERE",
    "EXIT_INTERRUPTED",
    "EXIT_OK",
    "EXIT_USAGE",
    "bounded",
    "controller_files",
    "integer",
    "load_vehicle_arg",
    "nonnegative_float",
    "note",
    "number",
    "options_checked",
    "overrides",
    "positive_int",
    "removed_backend_option",
    "save_report",
]

EXIT_OK = 0
EXIT_ELSEWHERE = 1
EXIT_USAGE = 2
EXIT_INTERRUPTED = 130
EXIT_BROKEN_PIPE = 141


def note(text: str) -> None:
    """A line for the user on stderr (never fails: a closed stderr is ignored)."""
    try:
        print(text, file=sys.stderr, flush=True)
    except (OSError, ValueError):
        pass


def command_line() -> str:
    """This command as a user would type it again: ``tricopter`` and its arguments, quoted for a
    shell (``sys.argv[0]`` is a path to ``__main__.py`` under ``python -m tricopter``)."""
    import shlex

    return " ".join(["tricopter", *(shlex.quote(a) for a in sys.argv[1:])])


def overrides(**given) -> dict:
    """Command-line values that replace keys of the file: ``key -> (option, value)``."""
    return {key: (option, value) for key, (option, value) in given.items() if value is not None}


def bounded(kind: type, lower: float, strict: bool, upper: float | None = None):
    """An argparse type: ``kind`` (int or float), finite, ``> lower`` (strict) or ``>= lower``, and
    ``<= upper`` when given."""
    what = "an integer" if kind is int else "a finite number"
    if upper is None:
        bound = f"{'>' if strict else '>='} {lower:g}"
    else:
        bound = f"in {'(' if strict else '['}{lower:g}, {upper:g}]"

    def parse(text: str):
        """The option's value, checked."""
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be {what} {bound}, got {text!r}") from None
        ok = value > lower if strict else value >= lower
        if upper is not None:
            ok = ok and value <= upper
        if not ok or not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"must be {what} {bound}, got {text}")
        return value

    return parse


def integer(text: str) -> int:
    """An argparse type: any integer (its range is the file key's, checked with the file)."""
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer, got {text!r}") from None


def number(text: str) -> float:
    """An argparse type: a number (its range is the file key's, checked with the file)."""
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number, got {text!r}") from None


def controller_files(paths: list[str] | None) -> dict[str, dict]:
    """``--controller FILE`` options read, by their kind (a kind given twice refused)."""
    from ..sim.scenario import read_controller_file

    out: dict[str, dict] = {}
    for path in paths or ():
        tables = read_controller_file(path)
        kind = tables["controller"]["kind"]
        if kind in out:
            raise TricopterError(f"--controller {path}: a second file of kind {kind!r}; give one file per kind")
        out[kind] = tables
    return out


def load_vehicle_arg(name: str):
    """The vehicle of a ``--vehicle`` option: a preset's name or a vehicle file."""
    from ..params import load_vehicle

    return load_vehicle(name)


@contextlib.contextmanager
def options_checked():
    """A ValueError naming an option (checked against the data, not by argparse) is the user's:
    exit 2 with its message, as every other bad input."""
    try:
        yield
    except ValueError as exc:
        if isinstance(exc, TricopterError):
            raise
        raise TricopterError(str(exc)) from None


def save_report(write, out: Path, name: str, markdown: str, wall: float, workers: int) -> int:
    """Write a report with ``write(directory)`` (to a temporary directory if ``out`` fails) and
    ``timing.json`` beside it (timing is not a result: ``metrics.json`` stays identical for the
    same seed); print its table."""
    from ..outputs import save_with_fallback

    def write_all(directory: Path) -> list[Path]:
        paths = write(directory)
        (directory / "timing.json").write_text(json.dumps({"wall_time_s": wall, "workers": workers}) + "\n")
        return paths

    where, paths, problem = save_with_fallback(write_all, out, name)
    print(markdown)
    print(f"wall time {wall:.1f} s; wrote {len(paths)} files under {where}")
    if problem:
        note(f"error: {problem}; the results are in {where}")
        return EXIT_ELSEWHERE
    return EXIT_OK


class _RemovedBackend(argparse.Action):
    def __call__(self, parser, namespace, values, option_string=None):
        parser.error(
            f"{option_string} was removed: the readable (python) and compiled (numba) backends were replaced by one "
            "compiled implementation that every run uses; leave the option out"
        )


def removed_backend_option(p: argparse.ArgumentParser) -> None:
    """``--backend`` gives a clear error naming what replaced it (hidden from the help)."""
    p.add_argument("--backend", action=_RemovedBackend, help=argparse.SUPPRESS)


positive_int = bounded(int, 0, strict=True)
nonnegative_float = bounded(float, 0.0, strict=False)
