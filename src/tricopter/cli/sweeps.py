"""``tricopter sweep`` and ``sweep-run``: Monte Carlo over uncertain factors, and one of its runs
flown again."""

from __future__ import annotations

import argparse
from pathlib import Path

from ..errors import TricopterError
from .common import (
    EXIT_ELSEWHERE,
    EXIT_OK,
    bounded,
    controller_files,
    integer,
    note,
    options_checked,
    overrides,
    positive_int,
)

__all__ = ["register"]


def register(sub) -> None:
    """Add ``sweep`` and ``sweep-run`` to the command's sub-parsers."""
    p = sub.add_parser("sweep", help="Monte Carlo over uncertain factors (runs.parquet, summary, figures)")
    p.add_argument("file", help="sweep TOML file (see docs/simulation.md)")
    p.add_argument("--out", required=True, help="output directory (an interrupted sweep resumes there)")
    p.add_argument("--scheduler", help="Dask scheduler address tcp://HOST:PORT (default: this machine)")
    p.add_argument("--workers", type=positive_int, help="cores on this machine (default: all it may use)")
    p.add_argument("--n-runs", type=integer, help="override the file's n_runs (finished runs are kept)")
    p.add_argument("--restart", action="store_true", help="discard finished chunks in --out")
    p.add_argument(
        "--controller", action="append", metavar="FILE",
        help="fly that file's kind with its gains (tricopter tune's tuned.toml); repeatable",
    )  # fmt: skip
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_sweep)

    p = sub.add_parser("sweep-run", help="fly one run of a finished sweep again and save its whole trajectory")
    p.add_argument("dir", help="a sweep's output directory (tricopter sweep --out)")
    p.add_argument("--controller", required=True, help="the controller kind of the run (one of the sweep's)")
    p.add_argument("--run", required=True, type=bounded(int, 0, strict=False), help="the run's index (>= 0)")
    p.add_argument("--out", required=True, help="where to write the run (timeseries.parquet, summary.json, figures)")
    p.add_argument("--no-figures", action="store_true", help="write data only")
    p.set_defaults(func=_cmd_sweep_run)


def _cmd_sweep(args: argparse.Namespace) -> int:
    from ..sweep import load_sweep, run_sweep

    spec = load_sweep(
        args.file, overrides(n_runs=("--n-runs", args.n_runs)), controller_files=controller_files(args.controller)
    )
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
        notify=lambda text: note(f"note: {text}"),
    )
    for kind, per in summary["controllers"].items():
        terms = ", ".join(f"{k} {v}" for k, v in per["terminations"].items())
        print(f"{kind:<14} {per['runs']:6d} runs  success {100 * per['success_rate']:5.1f} %  ({terms})")
    print(
        f"wrote {out / 'runs.parquet'}, {out / 'summary.json'}, {out / 'summary.md'} and figures"
        f" in {summary['wall_s_this_session']:.1f} s"
    )
    return EXIT_OK


def _check_run_out(out: Path) -> Path:
    """``--out`` of ``sweep-run``: not a sweep's directory, whose ``summary.json`` the run's would replace."""
    from ..errors import OutputError, ValidationIssue
    from ..sweep.store import MANIFEST

    if (out / MANIFEST).is_file():
        raise OutputError(
            ValidationIssue(
                "--out",
                f"{out} holds a sweep ({MANIFEST}): the run's summary.json would replace the sweep's; "
                "choose another directory (e.g. a new one inside it)",
            )
        )
    return out


def _cmd_sweep_run(args: argparse.Namespace) -> int:
    from ..analysis.plots import save_figures
    from ..outputs import check_output_dir, save_with_fallback
    from ..sweep.again import differing, fly_again

    out = _check_run_out(check_output_dir(args.out))
    with options_checked():  # a controller or run the sweep does not hold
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
        note(f"error: {problem}; the results are in {where}")
        return EXIT_ELSEWHERE
    if off:
        note(f"error: the run flown again differs from its row in {args.dir}/runs.parquet: {off}")
        return EXIT_ELSEWHERE
    return EXIT_OK
