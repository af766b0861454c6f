"""``tricopter run``, ``validate`` and ``plot``: one scenario flown, files checked, figures redrawn."""

from __future__ import annotations

import argparse
from pathlib import Path

from ..errors import TricopterError
from .common import (
    EXIT_ELSEWHERE,
    EXIT_INTERRUPTED,
    EXIT_OK,
    EXIT_USAGE,
    integer,
    note,
    overrides,
    removed_backend_option,
)

__all__ = ["register"]


def register(sub) -> None:
    """Add ``run``, ``validate`` and ``plot`` to the command's sub-parsers."""
    p = sub.add_parser("run", help="run a scenario file and save results and figures")
    p.add_argument("file", help="scenario TOML file")
    p.add_argument("--out", help="output directory (default: out/<scenario name>)")
    p.add_argument("--seed", type=integer, help="override the scenario's seed (an integer >= 0)")
    p.add_argument("--controller", help="fly this controller file instead ([controller], [position_control]: "
                   "tricopter tune's tuned.toml)")  # fmt: skip
    p.add_argument("--no-figures", action="store_true", help="write data only")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    removed_backend_option(p)
    p.set_defaults(func=_cmd_run)

    p = sub.add_parser("validate", help="check scenario and sweep files; every problem with its key path (exit 2)")
    p.add_argument("files", nargs="+", metavar="FILE")
    p.set_defaults(func=_cmd_validate)

    p = sub.add_parser("plot", help="redraw the figures of a results directory")
    p.add_argument("dir", help="directory written by 'tricopter run'")
    p.add_argument("--out", help="where to write the figures (default: DIR)")
    p.set_defaults(func=_cmd_plot)


def _cmd_run(args: argparse.Namespace) -> int:
    from ..analysis.plots import save_figures
    from ..outputs import check_output_dir, save_with_fallback
    from ..sim.interrupt import stop_requests
    from ..sim.progress import progress_bar
    from ..sim.run import run_scenario
    from ..sim.scenario import is_sitl_only, load_scenario

    scenario = load_scenario(args.file, overrides(seed=("--seed", args.seed)), controller_file=args.controller)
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
        note(f"error: {problem}; the results are in {where}")
        return EXIT_ELSEWHERE
    if result.termination == "interrupted":
        note(f"interrupted at t = {result.t_end_s:.3f} s of {total_s:g} s: the run so far is saved in {where}")
        return EXIT_INTERRUPTED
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
    from ..params import read_toml
    from ..sim.run import check_flyable
    from ..sim.scenario import scenario_from_table
    from ..sweep import sweep_from_table
    from ..tune.settings import read_tune_settings

    status = EXIT_OK
    for file in args.files:
        try:
            table = read_toml(Path(file))
            if _is_sweep(table):
                spec = sweep_from_table(table, base_dir=Path(file).parent, source=file)
                for scenario in spec.scenarios.values():
                    check_flyable(scenario)
                if "tune" in table:
                    read_tune_settings(table, spec.success, source=file)
            else:
                check_flyable(scenario_from_table(table, base_dir=Path(file).parent, source=file))
        except TricopterError as exc:
            issues = getattr(exc, "issues", ())
            for issue in issues:
                note(f"{file}: {issue}")
            if not issues:
                note(f"{file}: {exc}")
            status = EXIT_USAGE
        else:
            print(f"{file}: ok ({'sweep' if _is_sweep(table) else 'scenario'})")
    return status


def _cmd_plot(args: argparse.Namespace) -> int:
    from ..analysis.plots import save_figures
    from ..outputs import check_output_dir
    from ..sim.results import SimResult

    out = check_output_dir(args.out) if args.out is not None else None
    result = SimResult.load(Path(args.dir))
    where = out or Path(args.dir)
    try:
        paths = save_figures(result, where)
    except OSError as exc:  # a figure's name taken by a directory, the disk full ...
        name = f" ({exc.filename})" if exc.filename else ""
        note(f"error: cannot write the figures to {where}{name}: {exc.strerror or exc}")
        return EXIT_ELSEWHERE
    for p in paths:
        print(p)
    return EXIT_OK
