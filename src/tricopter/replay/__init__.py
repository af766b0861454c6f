"""3-D replays of any run: ``tricopter replay RUN_DIR [--format rrd|gif|mp4]`` (:func:`replay`).

* :mod:`tricopter.replay.flight`: a run directory read back and decimated to frames;
* :mod:`tricopter.replay.geometry`: the drawn vehicle (one place for every picture);
* :mod:`tricopter.replay.animation`: GIF (Pillow) and MP4 (ffmpeg) through matplotlib;
* :mod:`tricopter.replay.recording`: a Rerun recording (``rerun-sdk``, ``tricopter[replay]``).
"""

from __future__ import annotations

import importlib.util
from collections.abc import Callable
from pathlib import Path

from ..errors import TricopterError

__all__ = ["FORMATS", "default_format", "replay"]

FORMATS = ("rrd", "gif", "mp4")


def default_format() -> str:
    """``rrd`` when rerun-sdk is installed, else ``gif``."""
    return "rrd" if importlib.util.find_spec("rerun") is not None else "gif"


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
    """Write the replay of the run in ``run_dir`` to ``out`` (default ``RUN_DIR/replay.<fmt>``).

    Parameters
    ----------
    fmt : str, optional
        ``"rrd"``, ``"gif"`` or ``"mp4"`` (default :func:`default_format`).
    fps, speed, from_s, to_s, scenario
        See :func:`tricopter.replay.flight.load_flight`.
    progress : callable, optional
        Called with ``(frames done, frames)``.

    Raises
    ------
    TricopterError
        An unknown format, or one whose tools are missing (rerun-sdk, ffmpeg), said before any
        work.
    """
    fmt = default_format() if fmt is None else fmt
    if fmt not in FORMATS:
        raise TricopterError(f"--format = {fmt!r} must be one of {FORMATS}")
    if fmt == "rrd" and importlib.util.find_spec("rerun") is None:
        raise TricopterError("--format rrd needs rerun-sdk: pip install -e '.[replay]' (or use --format gif)")
    if fmt == "mp4":
        from .animation import ffmpeg_available

        if not ffmpeg_available():
            raise TricopterError("--format mp4 needs ffmpeg on the PATH, which is not here; use --format gif")
    from .flight import load_flight

    flight = load_flight(run_dir, fps=fps, speed=speed, from_s=from_s, to_s=to_s, scenario=scenario)
    path = Path(run_dir) / f"replay.{fmt}" if out is None else Path(out)
    tmp = path.with_name(f".{path.name}.tmp{path.suffix}")
    report = None if progress is None else (lambda k: progress(k, flight.n_frames))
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
        tmp.replace(path)  # never half a file under the real name
    finally:
        tmp.unlink(missing_ok=True)
    return path
