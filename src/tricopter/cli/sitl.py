"""``tricopter sitl``: serve a scenario's TRUE vehicle to ArduPilot SITL; ``sitl params`` (the
matching ArduPilot parameters), ``sitl fly-check`` (a real ArduCopter flies it) and ``sitl
fly-sysid`` (a real ArduCopter flies SystemID chirps and keeps its log for ``tricopter identify``)."""

from __future__ import annotations

import argparse
import json
import re
import socket
import sys
from pathlib import Path

from .._version import __version__
from ..errors import TricopterError
from ..sitl.fly_sysid import FLY_SYSID_RANGES
from .common import EXIT_ELSEWHERE, EXIT_INTERRUPTED, EXIT_OK, bounded, note

__all__ = ["register"]


def register(sub) -> None:
    """Add ``sitl`` to the command's sub-parsers."""
    p = sub.add_parser(
        "sitl",
        help="serve a scenario's vehicle to ArduPilot SITL (JSON backend); 'sitl params', 'sitl fly-check', "
        "'sitl fly-sysid'",
        description="tricopter sitl SCENARIO.toml [--address A] [--instance N] [--out DIR]: serve the "
        "scenario's TRUE vehicle to ArduPilot's JSON interface (UDP 9002 + 10 N) until the peer stops; "
        "tricopter sitl params SCENARIO.toml: the matching ArduPilot parameters on stdout; "
        "tricopter sitl fly-check SCENARIO.toml [--instance N] [--out DIR]: launch ArduPilot (--arducopter, else "
        "$ARDUPILOT_SITL, else arducopter on PATH) against the bridge and fly arm, take-off to 5 m, yaw 90 deg, "
        "land (docs/sitl.md); tricopter sitl fly-sysid SCENARIO.toml --out DIR [--params-from NOMINAL.toml]: "
        "ArduPilot, given NOMINAL's parameters, flies SystemID chirps on the mixer's roll, pitch, yaw and thrust "
        "against the bridge serving SCENARIO, and its log is kept as DIR/sysid.BIN for tricopter identify "
        "(docs/identify.md). The scenario needs a [sitl] table.",
    )
    p.add_argument("target", nargs="+", metavar="SCENARIO | params SCENARIO | fly-check SCENARIO | fly-sysid SCENARIO")
    p.add_argument("--address", default=None, help="serving: the IPv4 address to listen on (default 127.0.0.1)")
    p.add_argument("--instance", type=bounded(int, 0, strict=False, upper=100), default=None,
                   help="ArduPilot's -I instance: UDP port 9002 + 10 N (default 0)")  # fmt: skip
    p.add_argument("--out", help="serving, fly-check, fly-sysid: output directory (default out/<scenario>; "
                   "fly-sysid: required)")  # fmt: skip
    p.add_argument("--arducopter", help="fly-check, fly-sysid: the arducopter SITL program (default $ARDUPILOT_SITL)")
    p.add_argument("--params-from", metavar="NOMINAL",
                   help="fly-sysid: the scenario whose vehicle gives ArduPilot its parameters (default: the served "
                   "one); serve a vehicle mis-labelled, as a real one flies with the parameters it is believed to "
                   "have")  # fmt: skip
    p.add_argument("--axes", help="fly-sysid: the axes flown, in order (default roll,pitch,yaw,thrust)")
    lo, hi = FLY_SYSID_RANGES["chirp_s"]
    p.add_argument("--chirp-s", type=bounded(float, lo, strict=False, upper=hi), default=None,
                   help=f"fly-sysid: each chirp's sweep, SID_T_REC (s, {lo:g}-{hi:g}, default 12)")  # fmt: skip
    lo, hi = FLY_SYSID_RANGES["speedup"]
    p.add_argument("--speedup", type=bounded(float, lo, strict=False, upper=hi), default=None,
                   help=f"fly-sysid: ArduPilot's --speedup ({lo:g}-{hi:g}, default 3)")  # fmt: skip
    p.add_argument(
        "--gains-for",
        metavar="VEHICLE",
        help="params, fly-check: add ArduCopter rate-loop gains (ATC_RAT_*) designed on this vehicle's model (a "
        "preset or a vehicle file, e.g. what tricopter identify wrote); fly-check flies ArduPilot's own gains and "
        "these, and compares them",
    )
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    p.set_defaults(func=_cmd_sitl)


_NOT_USED = {
    "params": ("--address", "--instance", "--out"),
    "fly-check": ("--address",),
    "fly-sysid": ("--address", "--gains-for"),
    "serve": ("--gains-for",),
}
"""Options a command does not use (given, they are refused rather than ignored)."""
_WHY = {
    "params": "it writes the parameters to stdout: redirect them to a file",
    "fly-check": "it runs the bridge and ArduCopter on 127.0.0.1; run it in `unshare -rn` to keep them off the network",
    "fly-sysid": "it runs the bridge and ArduCopter on 127.0.0.1, with the rate gains of "
    "tricopter.sitl.fly_sysid.SYSID_PARAMS; run it in `unshare -rn` to keep them off the network",
    "serve": "ArduPilot's parameters are written by 'tricopter sitl params'",
}
_SYSID_ONLY = ("--params-from", "--axes", "--chirp-s", "--speedup")
"""Options only ``fly-sysid`` uses."""
_COMMANDS = ("params", "fly-check", "fly-sysid")


def _cmd_sitl(args: argparse.Namespace) -> int:
    what = args.target
    command = what[0] if what[0] in _COMMANDS else "serve"
    if command != "serve":
        files = what[1:]
        if len(files) != 1:
            named = f": {', '.join(files)}" if files else ""
            raise TricopterError(f"usage: tricopter sitl {command} SCENARIO.toml (got {len(files)} files{named})")
    elif len(what) != 1:
        raise TricopterError(
            "usage: tricopter sitl SCENARIO.toml | params SCENARIO.toml | fly-check SCENARIO.toml | fly-sysid "
            "SCENARIO.toml --out DIR, got "
            f"{len(what)} scenarios: {', '.join(what)}"
        )
    if args.arducopter is not None and command not in ("fly-check", "fly-sysid"):
        raise TricopterError(
            "--arducopter is used only by 'tricopter sitl fly-check' and 'fly-sysid', got --arducopter "
            f"{args.arducopter}"
        )
    if command != "fly-sysid":
        for option in _SYSID_ONLY:
            value = getattr(args, option[2:].replace("-", "_"))
            if value is not None:
                raise TricopterError(f"{option} is used only by 'tricopter sitl fly-sysid', got {option} {value}")
    for option in _NOT_USED[command]:
        value = getattr(args, option[2:].replace("-", "_"))
        if value is not None:
            raise TricopterError(f"{option} is not used by 'tricopter sitl {command}' ({_WHY[command]}), got "
                                 f"{option} {value}")  # fmt: skip
    if command == "params":
        return _sitl_params(args, what[1])
    if command == "fly-check":
        return _sitl_fly_check(args, what[1])
    if command == "fly-sysid":
        return _sitl_fly_sysid(args, what[1])
    return _sitl_serve(args, what[0])


def _checked_address(text: str) -> str:
    """``--address``: an IPv4 address, or a host name that resolves to one."""
    if not text.strip():
        raise TricopterError(f"--address must name an IPv4 address or a host, got {text!r}")
    hint = " (give the address alone: the port is 9002 + 10 N of --instance N)" if text.count(":") == 1 else ""
    if re.fullmatch(r"[0-9.]+", text):
        try:
            socket.inet_aton(text)
            if text.count(".") == 3:
                return text
        except OSError:
            pass
        raise TricopterError(f"--address {text}: not an IPv4 address (four numbers 0-255, as 127.0.0.1)")
    try:
        socket.getaddrinfo(text, None, socket.AF_INET, socket.SOCK_DGRAM)
    except (OSError, UnicodeError) as exc:
        reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
        raise TricopterError(
            f"--address {text}: not an IPv4 address or a host name that resolves to one ({reason}){hint}"
        ) from None
    return text


def _sitl_params(args: argparse.Namespace, file: str) -> int:
    from ..sitl.params import ardupilot_params, format_params
    from ..sitl.serve import load_sitl_scenario

    scenario = load_sitl_scenario(file)
    params = ardupilot_params(scenario.vehicle, scenario.sitl)
    header = (
        f"ArduPilot parameters for {file} (vehicle {scenario.vehicle.name}), from tricopter {__version__}\n"
        f"arducopter --model JSON:127.0.0.1 --defaults copter.parm,THIS_FILE (docs/sitl.md)"
    )
    if args.gains_for is not None:
        gains, lines = _designed_gains(args.gains_for, params)
        params.update(gains)
        header += "\n" + "\n".join(lines)
    sys.stdout.write(format_params(params, header))
    return EXIT_OK


def _designed_gains(vehicle_arg: str, params: dict[str, float]) -> tuple[dict[str, float], list[str]]:
    """The rate-loop gains designed on ``--gains-for``'s vehicle and the lines that say how."""
    from ..sitl.rate_gains import default_margins, describe, design_rate_gains, rate_gain_params
    from .common import load_vehicle_arg

    vehicle = load_vehicle_arg(vehicle_arg)
    settings = {"MOT_YAW_SV_ANGLE": params["MOT_YAW_SV_ANGLE"]}
    try:
        designs = design_rate_gains(vehicle, settings)
    except ValueError as exc:
        raise TricopterError(f"--gains-for {vehicle_arg}: {exc}") from None
    lines = [f"rate-loop gains designed on {vehicle.name} ({vehicle_arg}): phase margin >= 45 deg, gain margin >= 6 dB"]
    lines += [f"  {line}" for line in describe(designs)]
    lines += ["ArduPilot's own gains on the same model:"] + [
        f"  {line}" for line in describe(default_margins(vehicle, settings))
    ]
    return rate_gain_params(designs), lines


def _sitl_serve(args: argparse.Namespace, file: str) -> int:
    from ..outputs import check_output_dir, save_with_fallback
    from ..sim.interrupt import stop_requests
    from ..sitl.serve import bridge_for, load_sitl_scenario, save_flight

    address = _checked_address(args.address) if args.address is not None else "127.0.0.1"
    instance = args.instance if args.instance is not None else 0
    scenario = load_sitl_scenario(file)
    out = check_output_dir(args.out if args.out is not None else Path("out") / Path(file).stem)
    bridge = bridge_for(scenario, address, instance, warm_up=False)
    try:  # the port first: a taken one is refused before the step compiles
        host, port = bridge.open()
    except OSError as exc:
        named = f"--address {address} " if args.address is not None else ""
        raise TricopterError(
            f"{named}--instance {instance}: cannot listen on UDP {address}:{bridge.port}: {exc.strerror or exc}"
        ) from None
    try:
        bridge.warm_up()
    except BaseException:
        bridge.close()
        raise
    note(
        f"serving {file} on udp {host}:{port}; start ArduPilot with: arducopter --model JSON:{host}"
        f" -I{instance} --defaults copter.parm,vehicle.parm (tricopter sitl params {file} > vehicle.parm)"
    )

    def progress(stats) -> None:
        rtf = stats.as_dict()["real_time_factor"]
        note(
            f"sitl: t = {stats.sim_time_s:8.2f} s, {stats.frames} frames ({stats.duplicates} repeated, "
            f"{stats.missed} missed, {stats.resyncs} gaps not stepped, {sum(stats.not_frames.values())} not frames, "
            f"{stats.restarts} restarts)" + (f", {rtf:.1f}x real time" if rtf else "")
        )

    try:
        with stop_requests() as stopped:
            reason = bridge.serve(stop=stopped, progress=None if args.quiet else progress)
    finally:
        bridge.close()
    where, paths, problem = save_with_fallback(lambda d: save_flight(bridge, scenario, d), out, "sitl")
    stats = bridge.stats
    dropped = f", {stats.segments_dropped} dropped (see sitl.json)" if stats.segments_dropped else ""
    print(
        f"sitl ended: {reason} after {stats.frames} frames ({stats.sim_time_s:.2f} s of physics, "
        f"{stats.segments_started} segment(s){dropped}); wrote {len(paths)} files under {where}"
    )
    if stats.rate_changes:
        note(
            f"sitl: ArduPilot's frame rate changed {stats.rate_changes} times; each segment kept the step of its "
            "first frame (docs/sitl.md)"
        )
    if problem:
        note(f"error: {problem}; the results are in {where}")
        return EXIT_ELSEWHERE
    return EXIT_INTERRUPTED if reason == "interrupted" else EXIT_OK


def _sitl_fly_check(args: argparse.Namespace, file: str) -> int:
    from ..outputs import check_output_dir
    from ..sitl.ardupilot_process import find_arducopter
    from ..sitl.fly_check import comparison_lines, fly_check, fly_compare

    out = check_output_dir(args.out) if args.out is not None else None
    instance = args.instance if args.instance is not None else 0
    if args.gains_for is None:
        report = fly_check(file, arducopter=args.arducopter, out=out, notify=note, instance=instance)
        print(json.dumps(report, indent=2))
        return EXIT_OK if report["passed"] else EXIT_ELSEWHERE
    from ..sitl.params import ardupilot_params
    from ..sitl.serve import load_sitl_scenario

    find_arducopter(args.arducopter)  # no program: refused before the design
    scenario = load_sitl_scenario(file)
    if not args.gains_for.strip():
        raise TricopterError(f"--gains-for must name a preset or a vehicle file, got {args.gains_for!r}")
    try:
        gains, lines = _designed_gains(args.gains_for, ardupilot_params(scenario.vehicle, scenario.sitl))
    except TricopterError as exc:
        text = str(exc)
        raise TricopterError(
            text if text.startswith("--gains-for") else f"--gains-for {args.gains_for}: {text}"
        ) from None
    if not args.quiet:
        for line in lines:
            note(line)
    report = fly_compare(file, gains, args.gains_for, lines, arducopter=args.arducopter, out=out,
                         notify=None if args.quiet else note, instance=instance)  # fmt: skip
    for line in comparison_lines(report):
        note(line)
    print(json.dumps(report, indent=2))
    return EXIT_OK if report["passed"] else EXIT_ELSEWHERE


def _sitl_fly_sysid(args: argparse.Namespace, file: str) -> int:
    from ..outputs import check_output_dir
    from ..sitl.fly_sysid import checked_axes, fly_sysid

    if args.out is None:
        raise TricopterError(
            f"usage: tricopter sitl fly-sysid {file} --out DIR: --out is required (DIR/sysid.BIN is ArduPilot's log, "
            "DIR/report.json the report, DIR/flight the served truth)"
        )
    if args.params_from is not None:
        if not args.params_from.strip():
            raise TricopterError(f"--params-from must name a scenario with a [sitl] table, got {args.params_from!r}")
        from ..sitl.serve import load_sitl_scenario

        try:  # refused here, named as the option, before the served scenario
            load_sitl_scenario(args.params_from)
        except TricopterError as exc:
            raise TricopterError(f"--params-from {args.params_from}: {exc}") from None
    axes = checked_axes(args.axes, "--axes") if args.axes is not None else ("roll", "pitch", "yaw", "thrust")
    out = check_output_dir(args.out)
    given = {k: v for k, v in (("chirp_s", args.chirp_s), ("speedup", args.speedup), ("instance", args.instance))
             if v is not None}  # fmt: skip
    report = fly_sysid(file, params_from=args.params_from, arducopter=args.arducopter, out=out, axes=axes,
                       notify=None if args.quiet else note, **given)  # fmt: skip
    print(json.dumps(report, indent=2))
    return EXIT_OK if report["passed"] else EXIT_ELSEWHERE
