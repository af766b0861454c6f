"""``tricopter replay``: a 3-D replay of any saved run (Rerun recording, GIF or MP4)."""

from __future__ import annotations

import argparse
from pathlib import Path

from .common import EXIT_OK, bounded, nonnegative_float, options_checked

__all__ = ["register"]


def register(sub) -> None:
    """Add ``replay`` to the command's sub-parsers."""
    p = sub.add_parser("replay", help="a 3-D replay of a run: Rerun recording, GIF or MP4 (RUN_DIR/replay.*)")
    p.add_argument("dir", help="a run directory (tricopter run, reproduce, sitl, sweep-run)")
    p.add_argument("--format", choices=("rrd", "gif", "mp4"), help="default: rrd with rerun-sdk installed, else gif")
    p.add_argument("--fps", type=bounded(float, 0.0, strict=True, upper=120.0), default=25.0,
                   help="frames per second (default 25)")  # fmt: skip
    p.add_argument("--speed", type=bounded(float, 0.0, strict=True, upper=100.0), default=1.0,
                   help="flight seconds per replay second: 1 real time (default), 0.25 four times slower")  # fmt: skip
    p.add_argument("--from-s", type=nonnegative_float, help="start of the window (flight time, s)")
    p.add_argument("--to-s", type=nonnegative_float, help="end of the window (flight time, s)")
    p.add_argument("--scenario", help="the scenario file the run flew, if its summary's cannot be resolved")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_replay)


def _cmd_replay(args: argparse.Namespace) -> int:
    from ..replay import replay
    from ..sim.progress import progress_bar

    bar = [None]

    def progress(done: int, total: int) -> None:
        if args.quiet:
            return
        if bar[0] is None:
            bar[0] = progress_bar(total, Path(args.dir).name, "frames")
        bar[0](done)

    with options_checked():  # an option out of the run's range (--from-s / --to-s)
        path = replay(
            args.dir, args.format, fps=args.fps, speed=args.speed, from_s=args.from_s, to_s=args.to_s,
            scenario=args.scenario, progress=progress,
        )  # fmt: skip
    print(f"wrote {path}" + (f" (view it with: rerun {path})" if path.suffix == ".rrd" else ""))
    return EXIT_OK


