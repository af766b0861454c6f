"""3-D replays of any run: ``tricopter replay RUN_DIR [--format rrd|gif|mp4]`` (:func:`replay`).

* :mod:`tricopter.replay.flight`: a run directory read back and decimated to frames;
* :mod:`tricopter.replay.geometry`: the drawn vehicle (one place for every picture);
* :mod:`tricopter.replay.animation`: GIF (Pillow) and MP4 (ffmpeg) through matplotlib;
* :mod:`tricopter.replay.recording`: a Rerun recording (``rerun-sdk``, ``tricopter[replay]``).

Where it goes (:func:`replay_target`): ``RUN_DIR/replay.<format>`` by default; ``out`` (the
command's ``--out``) is either a file whose name ends in ``.rrd``, ``.gif`` or ``.mp4`` (which
then gives the format) or an existing directory (``DIR/replay.<format>``). Everything that can be
checked is checked before a frame is drawn: the format and its tools, the run directory, the
options, the number of frames (:data:`~tricopter.replay.flight.MAX_FRAMES`) and whether the place
takes a new file. The file is drawn into a temporary file beside it
(:func:`tricopter.outputs.temporary_beside`: ``.replay.gif.~<pid>.<random>.tmp.gif``, locked by
its writer) and renamed into place, so there is never half a replay under the real name; the
temporary files that killed replays left there are removed first, those of a replay still
drawing are not.
"""

from __future__ import annotations

import importlib.util
import os
import subprocess
from collections.abc import Callable
from pathlib import Path

from ..errors import OutputError, TricopterError, ValidationIssue
from .flight import MAX_FRAMES

__all__ = ["FORMATS", "MAX_FRAMES", "default_format", "replay", "replay_target"]

FORMATS = ("rrd", "gif", "mp4")


def default_format() -> str:
    """``rrd`` when rerun-sdk is installed, else ``gif``."""
    return "rrd" if importlib.util.find_spec("rerun") is not None else "gif"


def replay_target(run_dir: str | Path, fmt: str | None = None, out: str | Path | None = None) -> tuple[Path, str]:
    """Where the replay of ``run_dir`` goes and in which format; looks, creates nothing.

    Parameters
    ----------
    run_dir : str or Path
        The run directory (the default place: ``RUN_DIR/replay.<fmt>``).
    fmt : str, optional
        ``"rrd"``, ``"gif"`` or ``"mp4"``; default: the suffix of ``out``, else
        :func:`default_format`.
    out : str or Path, optional
        A file ending in ``.rrd``, ``.gif`` or ``.mp4``, or an existing directory.

    Returns
    -------
    path : Path
    fmt : str

    Raises
    ------
    OutputError
        ``out`` names neither (or a directory where the file would go, or a suffix that is not
        ``fmt``), naming ``--out`` and its value.
    TricopterError
        An unknown format.
    """
    if fmt is not None and fmt not in FORMATS:
        raise TricopterError(f"--format = {fmt!r} must be one of {FORMATS}")
    if out is None:
        fmt = fmt or default_format()
        return Path(run_dir) / f"replay.{fmt}", fmt
    text = os.fspath(out)
    usage = "a file ending in .rrd, .gif or .mp4, or an existing directory"
    if not text.strip() or "\x00" in text:
        why = " (it holds a NUL character)" if "\x00" in text else ""
        raise OutputError(ValidationIssue("--out", f"must name {usage}, got {text!r}{why}"))
    p = Path(text)
    suffix = p.suffix.lower()[1:]
    try:
        is_dir = p.is_dir()
    except OSError as exc:
        raise OutputError(ValidationIssue("--out", f"cannot use {text}: {exc.strerror or exc}")) from None
    if suffix in FORMATS:
        if fmt is not None and fmt != suffix:
            raise OutputError(
                f"--out = {text!r} is a .{suffix} file but --format {fmt} was asked for; "
                "make them agree (or leave --format out: the name gives it)"
            )
        if is_dir:
            raise OutputError(ValidationIssue("--out", f"{text} is a directory, where the replay file would go"))
        return p, suffix
    if is_dir:
        fmt = fmt or default_format()
        return p / f"replay.{fmt}", fmt
    raise OutputError(f"--out = {text!r} must be {usage} (where the replay goes)")


def _tools(fmt: str) -> None:
    if fmt == "rrd" and importlib.util.find_spec("rerun") is None:
        raise TricopterError("--format rrd needs rerun-sdk: pip install -e '.[replay]' (or use --format gif)")
    if fmt == "mp4":
        from .animation import ffmpeg_available

        if not ffmpeg_available():
            raise TricopterError("--format mp4 needs ffmpeg on the PATH, which is not here; use --format gif")


def _check_place(path: Path, explicit: bool) -> None:
    """Refuse, before any frame is drawn, a place that does not take the replay file."""
    from ..outputs import check_output_dir

    option = "--out" if explicit else ""
    try:
        check_output_dir(path.parent, option or "RUN_DIR")
    except OutputError as exc:
        if explicit:
            raise
        why = exc.issues[0].message
        raise OutputError(
            f"the replay goes to {path} unless --out names another place (a .{path.suffix[1:]} file or a "
            f"directory), and {path.parent} does not take it: {why}"
        ) from None
    if path.is_dir():
        where = "--out " if explicit else ""
        also = "" if explicit else "; remove it or pass --out FILE"
        raise OutputError(f"{where}{path} is a directory, where the replay file would go{also}")


def replay(
    run_dir: str | Path,
    fmt: str | None = None,
    *,
    fps: float = 25.0,
    speed: float = 1.0,
    from_s: float | None = None,
    to_s: float | None = None,
    scenario: str | Path | None = None,
    out: str | Path | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> Path:
    """Write the replay of the run in ``run_dir``; its path (see the module docstring).

    Parameters
    ----------
    fmt : str, optional
        ``"rrd"``, ``"gif"`` or ``"mp4"`` (default: the suffix of ``out``, else
        :func:`default_format`).
    fps, speed, from_s, to_s, scenario
        See :func:`tricopter.replay.flight.load_flight`.
    out : str or Path, optional
        See :func:`replay_target` (default ``RUN_DIR/replay.<fmt>``).
    progress : callable, optional
        Called with ``(frames done, frames)``.

    Raises
    ------
    TricopterError
        Said before any frame is drawn: an unknown format or one whose tools are missing
        (rerun-sdk, ffmpeg); a bad ``out`` or a place that does not take a new file
        (:class:`~tricopter.errors.OutputError`); a run directory that is none or is damaged
        (:class:`~tricopter.errors.ResultsError`).
    ValueError
        Options out of range, a window outside the run, more than :data:`MAX_FRAMES` frames.
    OSError
        Writing failed after those checks (the disk filled, the directory was taken away); the
        temporary file is removed and nothing is left under the real name.
    """
    from ..outputs import remove_dead_temporaries, temporary_beside
    from .flight import load_flight

    path, fmt = replay_target(run_dir, fmt, out)
    _tools(fmt)
    flight = load_flight(run_dir, fps=fps, speed=speed, from_s=from_s, to_s=to_s, scenario=scenario)
    _check_place(path, out is not None)
    report = None if progress is None else (lambda k: progress(k, flight.n_frames))
    remove_dead_temporaries(path.parent)  # what killed replays left here
    path.parent.mkdir(parents=True, exist_ok=True)
    with temporary_beside(path, path.suffix) as (tmp, _):
        try:
            if fmt == "rrd":
                from .recording import write_rrd

                write_rrd(flight, tmp, report)
            else:
                from .animation import ReplayFigure

                figure = ReplayFigure(flight)
                try:
                    figure.write(tmp, fmt, report)
                finally:
                    figure.close()
        except subprocess.CalledProcessError as exc:  # ffmpeg stopped: most often the disk is full
            raise OSError(f"ffmpeg could not write {tmp} (exit {exc.returncode})") from None
        os.replace(tmp, path)  # never half a file under the real name
    return path
