"""``tricopter sitl``: serve a scenario's TRUE vehicle to ArduPilot SITL; ``sitl params`` (the
matching ArduPilot parameters) and ``sitl fly-check`` (a real ArduCopter flies it)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from .._version import __version__
from ..errors import TricopterError
from .common import EXIT_ELSEWHERE, EXIT_INTERRUPTED, EXIT_OK, bounded, note

__all__ = ["register"]


def register(sub) -> None:
    """Add ``sitl`` to the command's sub-parsers."""
    p = sub.add_parser(
        "sitl",
        help="serve a scenario's vehicle to ArduPilot SITL (JSON backend); 'sitl params', 'sitl fly-check'",
        description="tricopter sitl SCENARIO.toml [--address A] [--instance N] [--out DIR]: serve the "
        "scenario's TRUE vehicle to ArduPilot's JSON interface (UDP 9002 + 10 N) until the peer stops; "
        "tricopter sitl params SCENARIO.toml: the matching ArduPilot parameters on stdout; "
        "tricopter sitl fly-check SCENARIO.toml: launch ArduPilot ($ARDUPILOT_SITL or --arducopter) against "
        "the bridge and fly arm, take-off to 5 m, yaw 90 deg, land (docs/sitl.md)",
    )
    p.add_argument("target", nargs="+", metavar="SCENARIO | params SCENARIO | fly-check SCENARIO")
    p.add_argument("--address", default="127.0.0.1", help="the address to listen on (default 127.0.0.1)")
    p.add_argument("--instance", type=bounded(int, 0, strict=False, upper=100), default=0,
                   help="ArduPilot's -I instance: UDP port 9002 + 10 N")  # fmt: skip
    p.add_argument("--out", help="output directory (default out/<scenario>)")
    p.add_argument("--arducopter", help="fly-check: the arducopter binary (default $ARDUPILOT_SITL)")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    p.set_defaults(func=_cmd_sitl)


def _cmd_sitl(args: argparse.Namespace) -> int:
    what = args.target
    if what[0] in ("params", "fly-check"):
        if len(what) != 2:
            raise TricopterError(f"usage: tricopter sitl {what[0]} SCENARIO.toml (got {len(what) - 1} files)")
        return _sitl_params(args, what[1]) if what[0] == "params" else _sitl_fly_check(args, what[1])
    if len(what) != 1:
        raise TricopterError(
            f"usage: tricopter sitl SCENARIO.toml | params SCENARIO.toml | fly-check SCENARIO.toml, got {what}"
        )
    return _sitl_serve(args, what[0])


def _sitl_params(args: argparse.Namespace, file: str) -> int:
    from ..sim.sitl_table import SitlConfig
    from ..sitl.params import ardupilot_params, format_params
    from ..sitl.serve import load_sitl_scenario

    scenario = load_sitl_scenario(file)
    params = ardupilot_params(scenario.vehicle, scenario.sitl or SitlConfig())
    header = (
        f"ArduPilot parameters for {file} (vehicle {scenario.vehicle.name}), from tricopter {__version__}\n"
        f"arducopter --model JSON:127.0.0.1 --defaults copter.parm,THIS_FILE (docs/sitl.md)"
    )
    sys.stdout.write(format_params(params, header))
    return EXIT_OK


def _sitl_serve(args: argparse.Namespace, file: str) -> int:
    from ..outputs import check_output_dir, save_with_fallback
    from ..sim.interrupt import stop_requests
    from ..sitl.serve import bridge_for, load_sitl_scenario, save_flight

    scenario = load_sitl_scenario(file)
    out = check_output_dir(args.out if args.out is not None else Path("out") / Path(file).stem)
    bridge = bridge_for(scenario, args.address, args.instance)
    try:
        host, port = bridge.open()
    except OSError as exc:
        raise TricopterError(
            f"--address {args.address} --instance {args.instance}: cannot listen on UDP {args.address}:"
            f"{bridge.port}: {exc.strerror or exc}"
        ) from None
    note(
        f"serving {file} on udp {host}:{port}; start ArduPilot with: arducopter --model JSON:{host}"
        f" -I{args.instance} --defaults copter.parm,vehicle.parm (tricopter sitl params {file} > vehicle.parm)"
    )

    def progress(stats) -> None:
        rtf = stats.as_dict()["real_time_factor"]
        note(
            f"sitl: t = {stats.sim_time_s:8.2f} s, {stats.frames} frames ({stats.duplicates} repeated, "
            f"{stats.missed} missed, {sum(stats.not_frames.values())} not frames, {stats.restarts} restarts)"
            + (f", {rtf:.1f}x real time" if rtf else "")
        )

    try:
        with stop_requests() as stopped:
            reason = bridge.serve(stop=stopped, progress=None if args.quiet else progress)
    finally:
        bridge.close()
    where, paths, problem = save_with_fallback(lambda d: save_flight(bridge, scenario, d), out, "sitl")
    stats = bridge.stats
    print(
        f"sitl ended: {reason} after {stats.frames} frames ({stats.sim_time_s:.2f} s of physics, "
        f"{len(bridge.segments)} segment(s)); wrote {len(paths)} files under {where}"
    )
    if problem:
        note(f"error: {problem}; the results are in {where}")
        return EXIT_ELSEWHERE
    return EXIT_INTERRUPTED if reason == "interrupted" else EXIT_OK


def _sitl_fly_check(args: argparse.Namespace, file: str) -> int:
    from ..sitl.fly_check import fly_check

    report = fly_check(file, arducopter=args.arducopter, out=Path(args.out) if args.out else None, notify=note)
    print(json.dumps(report, indent=2))
    return EXIT_OK if report["passed"] else EXIT_ELSEWHERE


