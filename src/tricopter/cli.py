"""The ``tricopter`` command line.

Exit status: 0 done; 1 done, but the results could not go where asked (they were saved in a
temporary directory, which the message names), or an internal error; 2 bad input (a file, a value,
an option, an output directory): one message per problem on stderr naming the key or option, the
value and the allowed range, and nothing flown or written; 130 interrupted (Ctrl-C or SIGTERM),
after saying what was kept; 141 the output pipe was closed (``tricopter ... | head``).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import signal
import sys
import tempfile
import traceback
import warnings
from pathlib import Path

import numpy as np

from . import __version__
from .errors import Interrupted, TricopterError
from .units import deg, kradps, rpm

__all__ = ["main"]

EXIT_OK = 0
EXIT_ELSEWHERE = 1
EXIT_USAGE = 2
EXIT_INTERRUPTED = 130
EXIT_BROKEN_PIPE = 141


def _note(text: str) -> None:
    """A line for the user on stderr (never fails: a closed stderr is ignored)."""
    try:
        print(text, file=sys.stderr, flush=True)
    except (OSError, ValueError):
        pass


def _overrides(**given) -> dict:
    """Command-line values that replace keys of the file: ``key -> (option, value)``."""
    return {key: (option, value) for key, (option, value) in given.items() if value is not None}


def _cmd_run(args: argparse.Namespace) -> int:
    from .analysis.plots import save_figures
    from .outputs import check_output_dir, save_with_fallback
    from .sim.interrupt import stop_requests
    from .sim.progress import progress_bar
    from .sim.run import run_scenario
    from .sim.scenario import is_sitl_only, load_scenario

    scenario = load_scenario(args.file, _overrides(seed=("--seed", args.seed)))
    if is_sitl_only(scenario):
        raise TricopterError(
            f"{args.file} is an ArduPilot SITL scenario ([sitl] and no [controller]: ArduPilot is the controller); "
            f"serve it with: tricopter sitl {args.file}"
        )
    out = check_output_dir(args.out if args.out is not None else Path("out") / Path(args.file).stem)
    total_s = scenario.sim.duration_s
    bar = None if args.quiet else progress_bar(total_s, Path(args.file).stem, "sim s")
    with stop_requests() as stopped:
        result = run_scenario(scenario, progress=None if bar is None else (lambda f: bar(f * total_s)), stop=stopped)
    where, _, problem = save_with_fallback(result.save, out, "run")
    figures = []
    if not args.no_figures:
        try:
            figures = save_figures(result, where)
        except OSError as exc:
            problem = problem or f"cannot write the figures to {where}: {exc.strerror or exc}"
    print(f"{args.file}: {result.termination} at t = {result.t_end_s:.3f} s (seed {result.seed})")
    print(_metrics_table(result.metrics["tracking"], result.metrics["from_s"]))
    print(
        f"wrote {where / 'timeseries.parquet'}, {where / 'summary.json'}"
        + (f" and {len(figures)} figures" if figures else "")
    )
    if problem:
        _note(f"error: {problem}; the results are in {where}")
        return EXIT_ELSEWHERE
    if result.termination == "interrupted":
        _note(f"interrupted at t = {result.t_end_s:.3f} s of {total_s:g} s: the run so far is saved in {where}")
        return EXIT_INTERRUPTED
    return EXIT_OK


def _cmd_sweep(args: argparse.Namespace) -> int:
    from .sweep import load_sweep, run_sweep

    spec = load_sweep(args.file, _overrides(n_runs=("--n-runs", args.n_runs)))
    if args.scheduler and not args.scheduler.startswith(("tcp://", "tls://", "inproc://", "ucx://")):
        raise TricopterError(f"--scheduler must be an address like tcp://HOST:PORT, got {args.scheduler!r}")
    if args.scheduler and args.workers is not None:
        raise TricopterError("--workers sets cores on this machine; with --scheduler the cluster's workers run")
    out = Path(args.out)
    summary = run_sweep(
        spec,
        out,
        scheduler=args.scheduler,
        workers=args.workers,
        restart=args.restart,
        show_progress=not args.quiet,
        notify=lambda text: _note(f"note: {text}"),
    )
    for kind, per in summary["controllers"].items():
        terms = ", ".join(f"{k} {v}" for k, v in per["terminations"].items())
        print(f"{kind:<14} {per['runs']:6d} runs  success {100 * per['success_rate']:5.1f} %  ({terms})")
    print(
        f"wrote {out / 'runs.parquet'}, {out / 'summary.json'}, {out / 'summary.md'} and figures"
        f" in {summary['wall_s_this_session']:.1f} s"
    )
    return EXIT_OK


def _metrics_table(tracking: dict, from_s: float) -> str:
    lines = [f"errors after {from_s:g} s      max|true|   rms true   max|meas|   rms meas"]
    for ch, st in tracking.items():
        cells = [st.get(k) for k in ("max_abs", "rms", "max_abs_meas", "rms_meas")]
        text = "".join(f"{c:11.4f}" if c is not None else f"{'-':>11}" for c in cells)
        lines.append(f"  {ch:<22}{text}")
    return "\n".join(lines)


def _is_sweep(table: dict) -> bool:
    """A sweep file names its scenario by path and has uncertain factors; a scenario has neither."""
    return "uncertain" in table or isinstance(table.get("scenario"), str)


def _cmd_validate(args: argparse.Namespace) -> int:
    from .params import read_toml
    from .sim.run import check_flyable
    from .sim.scenario import scenario_from_table
    from .sweep import sweep_from_table

    status = EXIT_OK
    for file in args.files:
        try:
            table = read_toml(Path(file))
            if _is_sweep(table):
                for scenario in sweep_from_table(table, base_dir=Path(file).parent, source=file).scenarios.values():
                    check_flyable(scenario)
            else:
                check_flyable(scenario_from_table(table, base_dir=Path(file).parent, source=file))
        except TricopterError as exc:
            issues = getattr(exc, "issues", ())
            for issue in issues:
                _note(f"{file}: {issue}")
            if not issues:
                _note(f"{file}: {exc}")
            status = EXIT_USAGE
        else:
            print(f"{file}: ok ({'sweep' if _is_sweep(table) else 'scenario'})")
    return status


def _load_vehicle_arg(name: str):
    from .params import load_vehicle

    return load_vehicle(name)


def _cmd_trim(args: argparse.Namespace) -> int:
    from .dynamics.plant import Mount
    from .dynamics.trim import trim

    params = _load_vehicle_arg(args.vehicle)
    mount = Mount.TESTBED if args.mount == "testbed" else Mount.FREE
    op = trim(params, mount)
    if args.json:
        print(
            json.dumps(
                {
                    "omega_radps": op.omega_radps.tolist(),
                    "tilt_rad": op.tilt_rad,
                    "roll_rad": op.roll_rad,
                    "residual_norm": op.residual_norm,
                    "vehicle": params.name,
                    "mount": args.mount,
                    "spec_trim": {"omega_radps": op.spec.omega_radps.tolist(), "tilt_rad": op.spec.tilt_rad},
                }
            )
        )
        return 0
    print(f"hover trim of {params.name} ({args.mount} mount)")
    print(f"{'':10}{'full truth plant':>30}    {'spec §2.8 (no side force)':>30}")
    for i in range(op.omega_radps.size):
        full, spec = op.omega_radps[i], op.spec.omega_radps[i]
        print(
            f"omega{i + 1:<5}{kradps(full):12.5f} krad/s {rpm(full):8.0f} rpm"
            f"    {kradps(spec):12.5f} krad/s {rpm(spec):8.0f} rpm"
        )
    print(f"{'tilt':10}{deg(op.tilt_rad):15.4f} deg{'':12}    {deg(op.spec.tilt_rad):15.4f} deg")
    roll_note = "(taken by the rig)" if mount == Mount.TESTBED else "(cancels the tail side force)"
    print(f"{'roll':10}{deg(op.roll_rad):15.4f} deg {roll_note:<11}    {0.0:15.4f} deg (ignored)")
    print(f"residual  |xdot| = {op.residual_norm:.2e}")
    return 0


def _cmd_plot(args: argparse.Namespace) -> int:
    from .analysis.plots import save_figures
    from .outputs import check_output_dir
    from .sim.results import SimResult

    out = check_output_dir(args.out) if args.out is not None else None
    result = SimResult.load(Path(args.dir))
    where = out or Path(args.dir)
    try:
        paths = save_figures(result, where)
    except OSError as exc:  # a figure's name taken by a directory, the disk full ...
        name = f" ({exc.filename})" if exc.filename else ""
        _note(f"error: cannot write the figures to {where}{name}: {exc.strerror or exc}")
        return EXIT_ELSEWHERE
    for p in paths:
        print(p)
    return EXIT_OK


_JIN_ONLY = ("seed", "controllers", "scenario", "duration")


def _cmd_reproduce(args: argparse.Namespace) -> int:
    from .outputs import check_output_dir

    if args.paper == "yang2013":
        given = [f"--{k}" for k in _JIN_ONLY if getattr(args, k) is not None]
        if given:
            raise TricopterError(
                f"{', '.join(given)}: only for 'reproduce jin2017' (the Yang et al. study is linear models and "
                "step responses with no scenario, seed or duration)"
            )
    out = check_output_dir(args.out)
    if args.paper == "yang2013":
        return _reproduce_yang(out)
    return _reproduce_jin(args, out)


def _reproduce_yang(out: Path) -> int:
    from .experiments import yang2013
    from .outputs import save_with_fallback

    where, metrics, problem = save_with_fallback(yang2013.run_reproduction, out, "yang2013")
    print((where / "metrics.md").read_text(encoding="utf-8"))
    print(f"wrote metrics.json, metrics.md and {len(metrics.get('figures', []))} figures under {where}")
    if problem:
        _note(f"error: {problem}; the results are in {where}")
        return EXIT_ELSEWHERE
    return EXIT_OK


def _cmd_linearize(args: argparse.Namespace) -> int:
    from .experiments import yang2013

    report = yang2013.linearize_report(_load_vehicle_arg(args.vehicle), args.drag)
    print(json.dumps(report, indent=2) if args.json else yang2013.format_linearize_report(report))
    return 0


def _reproduce_jin(args: argparse.Namespace, out: Path) -> int:
    import time

    from .experiments import jin2017

    controllers = tuple(args.controllers) if args.controllers else jin2017.CONTROLLERS
    scenarios = jin2017.experiment_scenarios(
        controllers,
        Path(args.scenario) if args.scenario else None,
        seed=args.seed,
        duration_s=args.duration,
        notify=lambda text: _note(f"note: {text}"),
    )
    duration = scenarios[controllers[0]].sim.duration_s
    _note(f"reproducing Jin & Xian (2017): {', '.join(controllers)} on the {duration:g} s test-bed experiment")
    t0 = time.perf_counter()
    results, metrics = jin2017.run_experiment(workers=args.workers, show_progress=not args.quiet, scenarios=scenarios)
    wall = time.perf_counter() - t0

    return _save_report(
        lambda d: jin2017.write_outputs(results, metrics, d), out, "jin2017", jin2017.metrics_markdown(metrics),
        wall, args.workers,
    )  # fmt: skip


def _save_report(write, out: Path, name: str, markdown: str, wall: float, workers: int) -> int:
    """Write a report with ``write(directory)`` (to a temporary directory if ``out`` fails) and
    ``timing.json`` beside it (timing is not a result: ``metrics.json`` stays identical for the
    same seed); print its table."""
    from .outputs import save_with_fallback

    def write_all(directory: Path) -> list[Path]:
        paths = write(directory)
        (directory / "timing.json").write_text(json.dumps({"wall_time_s": wall, "workers": workers}) + "\n")
        return paths

    where, paths, problem = save_with_fallback(write_all, out, name)
    print(markdown)
    print(f"wall time {wall:.1f} s; wrote {len(paths)} files under {where}")
    if problem:
        _note(f"error: {problem}; the results are in {where}")
        return EXIT_ELSEWHERE
    return EXIT_OK


def _cmd_tracking(args: argparse.Namespace) -> int:
    import time

    from .experiments import tracking
    from .outputs import check_output_dir

    cases = tuple(args.cases) if args.cases else tracking.CASES
    kinds = tuple(args.controllers) if args.controllers else tracking.KINDS
    out = check_output_dir(args.out)
    _note(f"tracking suite: {len(cases)} cases x {len(kinds)} inner kinds on {args.workers} processes")
    t0 = time.perf_counter()
    notify = None if args.quiet else _note
    metrics, traces = tracking.run_suite(cases, kinds, workers=args.workers, notify=notify)
    wall = time.perf_counter() - t0

    return _save_report(
        lambda d: tracking.write_outputs(metrics, traces, d), out, "tracking", tracking.metrics_markdown(metrics),
        wall, args.workers,
    )  # fmt: skip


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
    from .sitl.config import SitlConfig
    from .sitl.params import ardupilot_params, format_params
    from .sitl.serve import load_sitl_scenario

    scenario = load_sitl_scenario(file)
    params = ardupilot_params(scenario.vehicle, scenario.sitl or SitlConfig())
    header = (
        f"ArduPilot parameters for {file} (vehicle {scenario.vehicle.name}), from tricopter {__version__}\n"
        f"arducopter --model JSON:127.0.0.1 --defaults copter.parm,THIS_FILE (docs/sitl.md)"
    )
    sys.stdout.write(format_params(params, header))
    return EXIT_OK


def _sitl_serve(args: argparse.Namespace, file: str) -> int:
    from .outputs import check_output_dir, save_with_fallback
    from .sim.interrupt import stop_requests
    from .sitl.serve import bridge_for, load_sitl_scenario, save_flight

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
    _note(
        f"serving {file} on udp {host}:{port}; start ArduPilot with: arducopter --model JSON:{host}"
        f" -I{args.instance} --defaults copter.parm,vehicle.parm (tricopter sitl params {file} > vehicle.parm)"
    )

    def progress(stats) -> None:
        rtf = stats.as_dict()["real_time_factor"]
        _note(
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
        _note(f"error: {problem}; the results are in {where}")
        return EXIT_ELSEWHERE
    return EXIT_INTERRUPTED if reason == "interrupted" else EXIT_OK


def _sitl_fly_check(args: argparse.Namespace, file: str) -> int:
    from .sitl.fly_check import fly_check

    report = fly_check(file, arducopter=args.arducopter, out=Path(args.out) if args.out else None, notify=_note)
    print(json.dumps(report, indent=2))
    return EXIT_OK if report["passed"] else EXIT_ELSEWHERE


def _cmd_design(args: argparse.Namespace) -> int:
    from .control.hinf import HinfConfig, design_hinf, design_to_dict, format_design

    params = _load_vehicle_arg(args.vehicle)
    design = design_hinf(params, HinfConfig(), args.rate_hz)
    if args.json:
        print(json.dumps(design_to_dict(design), indent=2))
    else:
        print(format_design(design))
    return 0


def _cmd_check_gains(args: argparse.Namespace) -> int:
    from .control.gain_check import check_gains, format_gain_check

    result = check_gains(_load_vehicle_arg(args.vehicle))
    print(json.dumps(result, indent=2) if args.json else format_gain_check(result))
    return 0


@contextlib.contextmanager
def _options_checked():
    """A ValueError naming an option (checked against the data, not by argparse) is the user's:
    exit 2 with its message, as every other bad input."""
    try:
        yield
    except ValueError as exc:
        if isinstance(exc, TricopterError):
            raise
        raise TricopterError(str(exc)) from None


def _cmd_replay(args: argparse.Namespace) -> int:
    from .replay import replay
    from .sim.progress import progress_bar

    bar = [None]

    def progress(done: int, total: int) -> None:
        if args.quiet:
            return
        if bar[0] is None:
            bar[0] = progress_bar(total, Path(args.dir).name, "frames")
        bar[0](done)

    with _options_checked():  # an option out of the run's range (--from-s / --to-s)
        path = replay(
            args.dir, args.format, fps=args.fps, speed=args.speed, from_s=args.from_s, to_s=args.to_s,
            scenario=args.scenario, progress=progress,
        )  # fmt: skip
    print(f"wrote {path}" + (f" (view it with: rerun {path})" if path.suffix == ".rrd" else ""))
    return EXIT_OK


def _cmd_sweep_run(args: argparse.Namespace) -> int:
    from .analysis.plots import save_figures
    from .outputs import check_output_dir, save_with_fallback
    from .sweep.again import differing, fly_again

    out = check_output_dir(args.out)
    with _options_checked():  # a controller or run the sweep does not hold
        result, saved, flown = fly_again(args.dir, args.controller, args.run)
    where, _, problem = save_with_fallback(result.save, out, "run")
    figures = [] if args.no_figures else save_figures(result, where)
    factors = ", ".join(f"{k} {v:.4g}" for k, v in result.metrics["sweep_run"]["factors"].items())
    print(f"{args.dir}: {args.controller} run {args.run} (seed {result.seed}; {factors or 'no factors'})")
    print(f"{result.termination} at t = {result.t_end_s:.3f} s")
    off = differing(saved, flown)
    print(
        f"metrics: {len(saved)} columns of runs.parquet flown again, "
        + ("all equal" if not off else f"{len(off)} differ: {off[:6]}")
    )
    print(
        f"wrote {where / 'timeseries.parquet'}, {where / 'summary.json'}"
        + (f" and {len(figures)} figures" if figures else "")
    )
    print(f"replay it: tricopter replay {where}")
    if problem:
        _note(f"error: {problem}; the results are in {where}")
        return EXIT_ELSEWHERE
    if off:
        _note(f"error: the run flown again differs from its row in {args.dir}/runs.parquet: {off}")
        return EXIT_ELSEWHERE
    return EXIT_OK


def _cmd_bench(args: argparse.Namespace) -> int:
    from .bench import format_bench, run_bench

    result = run_bench(quick=args.quick)
    print(json.dumps(result, indent=2) if args.json else format_bench(result))
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``tricopter`` command."""
    parser = argparse.ArgumentParser(
        prog="tricopter", description="Simulate and control tilt-rotor tricopters (see README.md)."
    )
    parser.add_argument("--version", action="version", version=f"tricopter {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser("run", help="run a scenario file and save results and figures")
    p.add_argument("file", help="scenario TOML file")
    p.add_argument("--out", help="output directory (default: out/<scenario name>)")
    p.add_argument("--seed", type=_integer, help="override the scenario's seed (an integer >= 0)")
    p.add_argument("--no-figures", action="store_true", help="write data only")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    _removed_backend_option(p)
    p.set_defaults(func=_cmd_run)

    p = sub.add_parser("validate", help="check scenario and sweep files; every problem with its key path (exit 2)")
    p.add_argument("files", nargs="+", metavar="FILE")
    p.set_defaults(func=_cmd_validate)

    p = sub.add_parser("trim", help="hover equilibrium of a vehicle: rotor speeds, tilt, roll")
    p.add_argument("--vehicle", default="jin2017", help="preset (jin2017, yang2013, generic_y3) or vehicle TOML file")
    p.add_argument("--mount", choices=("free", "testbed"), default="free")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=_cmd_trim)

    p = sub.add_parser("reproduce", help="reproduce a paper's experiment (metrics.json, metrics.md, figures)")
    p.add_argument("paper", choices=("jin2017", "yang2013"), help="which paper")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--seed", type=_integer, help="override the experiment's seed (same for every controller)")
    p.add_argument("--controllers", nargs="+", choices=("adaptive_st", "hinf"), help="default: both")
    p.add_argument("--scenario", help="another experiment scenario file (default scenarios/jin2017_experiment.toml)")
    p.add_argument("--duration", type=_number, help="shorten the experiment (s)")
    p.add_argument("--workers", type=_bounded(int, 0, strict=True, upper=64), default=2, help="parallel processes")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    _removed_backend_option(p)
    p.set_defaults(func=_cmd_reproduce)

    from .experiments.tracking import CASES, KINDS

    p = sub.add_parser("tracking", help="the position-tracking suite: every case x inner kind (metrics, figures)")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--cases", nargs="+", choices=CASES, help="default: all")
    p.add_argument("--controllers", nargs="+", choices=KINDS, help="default: all inner kinds")
    p.add_argument("--workers", type=_bounded(int, 0, strict=True, upper=64), default=2, help="parallel processes")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    p.set_defaults(func=_cmd_tracking)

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
    p.add_argument("--instance", type=_bounded(int, 0, strict=False, upper=100), default=0,
                   help="ArduPilot's -I instance: UDP port 9002 + 10 N")  # fmt: skip
    p.add_argument("--out", help="output directory (default out/<scenario>)")
    p.add_argument("--arducopter", help="fly-check: the arducopter binary (default $ARDUPILOT_SITL)")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    p.set_defaults(func=_cmd_sitl)

    p = sub.add_parser("linearize", help="hover linear models (12- and 10-state) and per-channel transfer functions")
    p.add_argument("--vehicle", default="yang2013", help="preset name or vehicle TOML file")
    p.add_argument("--drag", type=_nonnegative_float, help="linear drag K (N s/m) on every body axis")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=_cmd_linearize)

    p = sub.add_parser("design", help="rebuild a controller design from code and report it")
    p.add_argument("what", choices=("hinf",), help="which design")
    p.add_argument("--vehicle", default="jin2017", help="preset name or vehicle TOML file (the nominal model)")
    p.add_argument(
        "--rate-hz", type=_bounded(float, 1.0, strict=False, upper=1e5), default=500.0, help="control rate (Hz)"
    )
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=_cmd_design)

    p = sub.add_parser("check-gains", help="gain conditions of the adaptive super-twisting controller")
    p.add_argument("--controller", choices=("adaptive_st",), default="adaptive_st")
    p.add_argument("--vehicle", default="jin2017", help="preset name or vehicle TOML file (the nominal model)")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=_cmd_check_gains)

    p = sub.add_parser("bench", help="measure simulation speed (steps/s, compile and start times)")
    p.add_argument("--quick", action="store_true", help="short runs")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=_cmd_bench)

    p = sub.add_parser("sweep", help="Monte Carlo over uncertain factors (runs.parquet, summary, figures)")
    p.add_argument("file", help="sweep TOML file (see docs/simulation.md)")
    p.add_argument("--out", required=True, help="output directory (an interrupted sweep resumes there)")
    p.add_argument("--scheduler", help="Dask scheduler address tcp://HOST:PORT (default: this machine)")
    p.add_argument("--workers", type=_positive_int, help="cores on this machine (default: all it may use)")
    p.add_argument("--n-runs", type=_integer, help="override the file's n_runs (finished runs are kept)")
    p.add_argument("--restart", action="store_true", help="discard finished chunks in --out")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_sweep)

    p = sub.add_parser("replay", help="a 3-D replay of a run: Rerun recording, GIF or MP4 (RUN_DIR/replay.*)")
    p.add_argument("dir", help="a run directory (tricopter run, reproduce, sitl, sweep-run)")
    p.add_argument("--format", choices=("rrd", "gif", "mp4"), help="default: rrd with rerun-sdk installed, else gif")
    p.add_argument("--fps", type=_bounded(float, 0.0, strict=True, upper=120.0), default=25.0,
                   help="frames per second (default 25)")  # fmt: skip
    p.add_argument("--speed", type=_bounded(float, 0.0, strict=True, upper=100.0), default=1.0,
                   help="flight seconds per replay second: 1 real time (default), 0.25 four times slower")  # fmt: skip
    p.add_argument("--from-s", type=_nonnegative_float, help="start of the window (flight time, s)")
    p.add_argument("--to-s", type=_nonnegative_float, help="end of the window (flight time, s)")
    p.add_argument("--scenario", help="the scenario file the run flew, if its summary's cannot be resolved")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_replay)

    p = sub.add_parser("sweep-run", help="fly one run of a finished sweep again and save its whole trajectory")
    p.add_argument("dir", help="a sweep's output directory (tricopter sweep --out)")
    p.add_argument("--controller", required=True, help="the controller kind of the run (one of the sweep's)")
    p.add_argument("--run", required=True, type=_bounded(int, 0, strict=False), help="the run's index (>= 0)")
    p.add_argument("--out", required=True, help="where to write the run (timeseries.parquet, summary.json, figures)")
    p.add_argument("--no-figures", action="store_true", help="write data only")
    p.set_defaults(func=_cmd_sweep_run)

    p = sub.add_parser("plot", help="redraw the figures of a results directory")
    p.add_argument("dir", help="directory written by 'tricopter run'")
    p.add_argument("--out", help="where to write the figures (default: DIR)")
    p.set_defaults(func=_cmd_plot)
    return parser


class _RemovedBackend(argparse.Action):
    def __call__(self, parser, namespace, values, option_string=None):
        parser.error(
            f"{option_string} was removed: the readable (python) and compiled (numba) backends were replaced by one "
            "compiled implementation that every run uses; leave the option out"
        )


def _removed_backend_option(p: argparse.ArgumentParser) -> None:
    """``--backend`` gives a clear error naming what replaced it (hidden from the help)."""
    p.add_argument("--backend", action=_RemovedBackend, help=argparse.SUPPRESS)


def _bounded(kind: type, lower: float, strict: bool, upper: float | None = None):
    """An argparse type: ``kind`` (int or float), finite, ``> lower`` (strict) or ``>= lower``, and
    ``<= upper`` when given."""
    what = "an integer" if kind is int else "a finite number"
    if upper is None:
        bound = f"{'>' if strict else '>='} {lower:g}"
    else:
        bound = f"in {'(' if strict else '['}{lower:g}, {upper:g}]"

    def parse(text: str):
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


def _integer(text: str) -> int:
    """An argparse type: any integer (its range is the file key's, checked with the file)."""
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer, got {text!r}") from None


def _number(text: str) -> float:
    """An argparse type: a number (its range is the file key's, checked with the file)."""
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number, got {text!r}") from None


_positive_int = _bounded(int, 0, strict=True)
_nonnegative_float = _bounded(float, 0.0, strict=False)


def _internal_error(exc: BaseException) -> int:
    """An unexpected exception: one line for the user, the traceback in a file for a bug report."""
    fd, path = tempfile.mkstemp(prefix="tricopter-crash-", suffix=".txt")
    with os.fdopen(fd, "w") as f:
        f.write(f"tricopter {__version__}: {' '.join(sys.argv)}\n")
        traceback.print_exception(exc, file=f)
    _note(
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
            _note(f"error: {source + ': ' if source else ''}{issue}")
    else:
        _note(f"error: {exc}")


def _terminate(signum, frame) -> None:
    raise KeyboardInterrupt


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    """A warning as one line on stderr (``warning: ...``), without the source line Python adds."""
    _note(f"warning: {message}")


def main(argv: list[str] | None = None) -> int:
    """Entry point; returns the exit status (see the module docstring)."""
    from ._entry import _reopen_closed_streams

    _reopen_closed_streams()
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
        _note(str(exc))
        return EXIT_INTERRUPTED
    except TricopterError as exc:
        _print_error(exc)
        return EXIT_USAGE
    except KeyboardInterrupt:
        _note("interrupted")
        return EXIT_INTERRUPTED
    except BrokenPipeError:
        # the reader went away (``| head``): stop writing, without a second error at exit
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return EXIT_BROKEN_PIPE
    except MemoryError:
        _note("error: out of memory")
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


if __name__ == "__main__":
    from ._entry import main as entry

    sys.exit(entry())
