"""``tricopter replay``: a 3-D replay of any saved run (Rerun recording, GIF or MP4)."""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

from .common import EXIT_ELSEWHERE, EXIT_OK, bounded, nonnegative_float, note, options_checked

__all__ = ["register"]


def register(sub) -> None:
    """Add ``replay`` to the command's sub-parsers."""
    p = sub.add_parser("replay", help="a 3-D replay of a run: Rerun recording, GIF or MP4 (RUN_DIR/replay.*)")
    p.add_argument("dir", help="a run directory (tricopter run, reproduce, sitl, sweep-run)")
    p.add_argument("--format", choices=("rrd", "gif", "mp4"),
                   help="default: the suffix of --out, else rrd with rerun-sdk installed, else gif")  # fmt: skip
    p.add_argument("--fps", type=bounded(float, 0.0, strict=True, upper=120.0), default=25.0,
                   help="frames per second (default 25)")  # fmt: skip
    p.add_argument("--speed", type=bounded(float, 0.0, strict=True, upper=100.0), default=1.0,
                   help="flight seconds per replay second: 1 real time (default), 0.25 four times slower")  # fmt: skip
    p.add_argument("--from-s", type=nonnegative_float, help="start of the window (flight time, s)")
    p.add_argument("--to-s", type=nonnegative_float, help="end of the window (flight time, s)")
    p.add_argument("--out", help="where to write it: a file ending in .rrd, .gif or .mp4 (which gives the format), "
                   "or an existing directory (DIR/replay.<format>); default RUN_DIR/replay.<format>")  # fmt: skip
    p.add_argument("--scenario", help="the scenario file the run flew, if its summary's cannot be resolved")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_replay)


def _cmd_replay(args: argparse.Namespace) -> int:
    from ..replay import replay, replay_target
    from ..sim.progress import progress_bar

    bar = [None]

    def progress(done: int, total: int) -> None:
        if args.quiet:
            return
        if bar[0] is None:
            bar[0] = progress_bar(total, Path(args.dir).name, "frames")
        bar[0](done)

    options = {"fps": args.fps, "speed": args.speed, "from_s": args.from_s, "to_s": args.to_s}
    with options_checked():  # an option out of the run's range (--from-s / --to-s, the frames)
        try:
            path = replay(args.dir, args.format, **options, scenario=args.scenario, out=args.out, progress=progress)
            problem = None
        except OSError as exc:  # after every check: the disk filled, the directory was taken away
            target, fmt = replay_target(args.dir, args.format, args.out)
            problem = f"cannot write {target}: {exc.strerror or exc}"
            bar[0] = None
            where = Path(tempfile.mkdtemp(prefix="tricopter-replay-"))
            path = replay(args.dir, fmt, **options, scenario=args.scenario, out=where / target.name, progress=progress)
    print(f"wrote {path}" + (f" (view it with: rerun {path})" if path.suffix == ".rrd" else ""))
    if problem:
        note(f"error: {problem}; the replay is in {path}")
        return EXIT_ELSEWHERE
    return EXIT_OK
