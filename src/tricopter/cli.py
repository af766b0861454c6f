"""The ``tricopter`` command line.

Every user error (bad file, bad value) prints one message per problem to stderr, naming the key,
the value and the allowed range, and exits with status 2.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

from . import __version__
from .errors import TricopterError
from .units import deg, kradps, rpm

__all__ = ["main"]

EXIT_USAGE = 2


def _progress_bar(total_s: float, label: str):
    """A tqdm bar on a terminal; plain lines every 10 % otherwise (logs, CI)."""
    if not sys.stderr.isatty():
        from .sim.progress import percent_lines

        return percent_lines(f"{label} ({total_s:g} s simulated)")

    from tqdm import tqdm

    bar = tqdm(total=round(total_s, 3), unit="sim s", desc=label, file=sys.stderr, mininterval=0.5, leave=False)

    def update(fraction: float) -> None:
        bar.n = round(fraction * total_s, 3)
        bar.refresh()
        if fraction >= 1.0:
            bar.close()

    return update


def _cmd_run(args: argparse.Namespace) -> int:
    from .analysis.plots import save_figures
    from .sim.scenario import load_scenario, run_scenario

    scenario = load_scenario(args.file)
    out = Path(args.out) if args.out else Path("out") / Path(args.file).stem
    progress = None if args.quiet else _progress_bar(scenario.sim.duration_s, Path(args.file).stem)
    result = run_scenario(scenario, seed=args.seed, progress=progress, backend=args.backend)
    result.save(out)
    figures = [] if args.no_figures else save_figures(result, out)
    print(
        f"{args.file}: {result.termination} at t = {result.t_end_s:.3f} s "
        f"(seed {result.seed}, {result.backend} backend)"
    )
    print(_metrics_table(result.metrics["tracking"], result.metrics["from_s"]))
    print(
        f"wrote {out / 'timeseries.parquet'}, {out / 'summary.json'}"
        + (f" and {len(figures)} figures" if figures else "")
    )
    return 0


def _cmd_sweep(args: argparse.Namespace) -> int:
    import dataclasses

    from .sweep import load_sweep, run_sweep

    spec = load_sweep(args.file)
    if args.n_runs is not None:
        spec = dataclasses.replace(spec, n_runs=args.n_runs, table={**spec.table, "n_runs": args.n_runs})
    if args.scheduler and not args.scheduler.startswith(("tcp://", "tls://", "inproc://", "ucx://")):
        raise TricopterError(f"--scheduler must be an address like tcp://HOST:PORT, got {args.scheduler!r}")
    if args.scheduler and args.workers is not None:
        raise TricopterError("--workers sets threads on this machine; with --scheduler the cluster's workers run")
    out = Path(args.out)
    summary = run_sweep(
        spec, out, scheduler=args.scheduler, workers=args.workers, restart=args.restart, show_progress=not args.quiet
    )
    for kind, per in summary["controllers"].items():
        terms = ", ".join(f"{k} {v}" for k, v in per["terminations"].items())
        print(f"{kind:<14} {per['runs']:6d} runs  success {100 * per['success_rate']:5.1f} %  ({terms})")
    print(
        f"wrote {out / 'runs.parquet'}, {out / 'summary.json'}, {out / 'summary.md'} and figures"
        f" in {summary['wall_s_this_session']:.1f} s"
    )
    return 0


def _metrics_table(tracking: dict, from_s: float) -> str:
    lines = [f"errors after {from_s:g} s      max|true|   rms true   max|meas|   rms meas"]
    for ch, st in tracking.items():
        cells = [st.get(k) for k in ("max_abs", "rms", "max_abs_meas", "rms_meas")]
        text = "".join(f"{c:11.4f}" if c is not None else f"{'-':>11}" for c in cells)
        lines.append(f"  {ch:<22}{text}")
    return "\n".join(lines)


def _cmd_validate(args: argparse.Namespace) -> int:
    from .sim.scenario import load_scenario

    status = 0
    for file in args.files:
        try:
            load_scenario(file)
        except TricopterError as exc:
            issues = getattr(exc, "issues", ())
            for issue in issues:
                print(f"{file}: {issue}", file=sys.stderr)
            if not issues:
                print(f"{file}: {exc}", file=sys.stderr)
            status = EXIT_USAGE
        else:
            print(f"{file}: ok")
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
    from .sim.results import SUMMARY_FILE, SimResult

    out = Path(args.dir)
    from .sim.results import TIMESERIES_FILE

    for name in (SUMMARY_FILE, TIMESERIES_FILE):
        if not (out / name).is_file():
            raise TricopterError(f"{out} holds no {name}: not a results directory of 'tricopter run'")
    result = SimResult.load(out)
    paths = save_figures(result, Path(args.out) if args.out else out)
    for p in paths:
        print(p)
    return 0


def _cmd_reproduce(args: argparse.Namespace) -> int:
    if args.paper == "yang2013":
        return _reproduce_yang(args)
    return _reproduce_jin(args)


def _reproduce_yang(args: argparse.Namespace) -> int:
    from .experiments import yang2013

    metrics = yang2013.run_reproduction(Path(args.out))
    print((Path(args.out) / "metrics.md").read_text())
    print(f"wrote metrics.json, metrics.md and {len(metrics.get('figures', []))} figures under {args.out}")
    return 0


def _cmd_linearize(args: argparse.Namespace) -> int:
    from .experiments import yang2013

    report = yang2013.linearize_report(_load_vehicle_arg(args.vehicle), args.drag)
    print(json.dumps(report, indent=2) if args.json else yang2013.format_linearize_report(report))
    return 0


def _reproduce_jin(args: argparse.Namespace) -> int:
    import time

    from .experiments import jin2017

    out = Path(args.out)
    controllers = tuple(args.controllers) if args.controllers else jin2017.CONTROLLERS
    print(f"reproducing Jin & Xian (2017): {', '.join(controllers)} on the 200 s test-bed experiment", file=sys.stderr)
    t0 = time.perf_counter()
    results, metrics = jin2017.run_experiment(
        args.seed,
        controllers=controllers,
        scenario_path=Path(args.scenario) if args.scenario else None,
        workers=args.workers,
        show_progress=not args.quiet,
        duration_s=args.duration,
        backend=args.backend,
    )
    wall = time.perf_counter() - t0
    paths = jin2017.write_outputs(results, metrics, out)
    # timing is not a result: it goes beside metrics.json, which stays identical for the same seed
    (out / "timing.json").write_text(json.dumps({"wall_time_s": wall, "workers": args.workers}) + "\n")
    print(jin2017.metrics_markdown(metrics))
    print(f"wall time {wall:.1f} s; wrote {len(paths)} files under {out}")
    return 0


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
    p.add_argument("--seed", type=_nonnegative_int, help="override the scenario's seed")
    p.add_argument("--no-figures", action="store_true", help="write data only")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument(
        "--backend", choices=("python", "numba"), help="override the scenario's backend (readable or compiled loop)"
    )
    p.set_defaults(func=_cmd_run)

    p = sub.add_parser("validate", help="check scenario files; every problem with its key path (exit 2)")
    p.add_argument("files", nargs="+", metavar="FILE")
    p.set_defaults(func=_cmd_validate)

    p = sub.add_parser("trim", help="hover equilibrium of a vehicle: rotor speeds, tilt, roll")
    p.add_argument("--vehicle", default="jin2017", help="preset name (jin2017, yang2013) or vehicle TOML file")
    p.add_argument("--mount", choices=("free", "testbed"), default="free")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=_cmd_trim)

    p = sub.add_parser("reproduce", help="reproduce a paper's experiment (metrics.json, metrics.md, figures)")
    p.add_argument("paper", choices=("jin2017", "yang2013"), help="which paper")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--seed", type=_nonnegative_int, help="override the experiment's seed (same for every controller)")
    p.add_argument("--controllers", nargs="+", choices=("adaptive_st", "hinf"), help="default: both")
    p.add_argument("--scenario", help="another experiment scenario file (default scenarios/jin2017_experiment.toml)")
    p.add_argument("--duration", type=_positive_float, help="shorten the experiment (s)")
    p.add_argument("--workers", type=_positive_int, default=2, help="parallel processes (default 2)")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    p.add_argument("--backend", choices=("python", "numba"), help="jin2017: override the scenario's backend")
    p.set_defaults(func=_cmd_reproduce)

    p = sub.add_parser("linearize", help="hover linear models (12- and 10-state) and per-channel transfer functions")
    p.add_argument("--vehicle", default="yang2013", help="preset name or vehicle TOML file")
    p.add_argument("--drag", type=_nonnegative_float, help="linear drag K (N s/m) on every body axis")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=_cmd_linearize)

    p = sub.add_parser("design", help="rebuild a controller design from code and report it")
    p.add_argument("what", choices=("hinf",), help="which design")
    p.add_argument("--vehicle", default="jin2017", help="preset name or vehicle TOML file (the nominal model)")
    p.add_argument("--rate-hz", type=_positive_float, default=500.0, help="control rate for discretisation")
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
    p.add_argument("file", help="sweep TOML file (see docs/fast.md)")
    p.add_argument("--out", required=True, help="output directory (an interrupted sweep resumes there)")
    p.add_argument("--scheduler", help="Dask scheduler address tcp://HOST:PORT (default: this machine)")
    p.add_argument("--workers", type=_positive_int, help="threads on this machine (default: all cores)")
    p.add_argument("--n-runs", type=_positive_int, help="override the file's n_runs (finished runs are kept)")
    p.add_argument("--restart", action="store_true", help="discard finished chunks in --out")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_sweep)

    p = sub.add_parser("plot", help="redraw the figures of a results directory")
    p.add_argument("dir", help="directory written by 'tricopter run'")
    p.add_argument("--out", help="where to write the figures (default: DIR)")
    p.set_defaults(func=_cmd_plot)
    return parser


def _bounded(kind: type, lower: float, strict: bool):
    """An argparse type: ``kind`` (int or float), finite, ``> lower`` (strict) or ``>= lower``."""
    what = "an integer" if kind is int else "a finite number"
    bound = f"{'>' if strict else '>='} {lower:g}"

    def parse(text: str):
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be {what} {bound}, got {text!r}") from None
        ok = value > lower if strict else value >= lower
        if not ok or not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"must be {what} {bound}, got {text}")
        return value

    return parse


_nonnegative_int = _bounded(int, 0, strict=False)
_positive_int = _bounded(int, 0, strict=True)
_positive_float = _bounded(float, 0.0, strict=True)
_nonnegative_float = _bounded(float, 0.0, strict=False)


def main(argv: list[str] | None = None) -> int:
    """Entry point; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        with np.errstate(all="ignore"):
            return int(args.func(args))
    except TricopterError as exc:
        issues = getattr(exc, "issues", ())
        source = getattr(exc, "source", "")
        if issues:
            for issue in issues:
                print(f"error: {source + ': ' if source else ''}{issue}", file=sys.stderr)
        else:
            print(f"error: {exc}", file=sys.stderr)
        return EXIT_USAGE


if __name__ == "__main__":
    sys.exit(main())
