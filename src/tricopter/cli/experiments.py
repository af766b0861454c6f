"""``tricopter reproduce`` and ``tracking``: the papers' experiments and the position-tracking
suite, each a report of metrics and figures."""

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
    number,
    removed_backend_option,
    save_report,
)

__all__ = ["register"]

_JIN_ONLY = ("seed", "controllers", "scenario", "duration", "controller")


def register(sub) -> None:
    """Add ``reproduce`` and ``tracking`` to the command's sub-parsers."""
    p = sub.add_parser("reproduce", help="reproduce a paper's experiment (metrics.json, metrics.md, figures)")
    p.add_argument("paper", choices=("jin2017", "yang2013"), help="which paper")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--seed", type=integer, help="override the experiment's seed (same for every controller)")
    p.add_argument("--controllers", nargs="+", choices=("adaptive_st", "hinf"), help="default: both")
    p.add_argument("--scenario", help="another experiment scenario file (default scenarios/jin2017_experiment.toml)")
    p.add_argument("--duration", type=number, help="shorten the experiment (s)")
    p.add_argument(
        "--controller", action="append", metavar="FILE",
        help="fly that file's kind (adaptive_st or hinf) with its gains instead of the paper's "
        "(tricopter tune's tuned.toml); repeatable",
    )  # fmt: skip
    p.add_argument("--workers", type=bounded(int, 0, strict=True, upper=64), default=2, help="parallel processes")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    removed_backend_option(p)
    p.set_defaults(func=_cmd_reproduce)

    from ..experiments.tracking import CASES, KINDS

    p = sub.add_parser("tracking", help="the position-tracking suite: every case x inner kind (metrics, figures)")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--cases", nargs="+", choices=CASES, help="default: all")
    p.add_argument("--controllers", nargs="+", choices=KINDS, help="default: all inner kinds")
    p.add_argument(
        "--controller", action="append", metavar="FILE",
        help="fly that file's kind with its gains instead of its defaults (tricopter tune's tuned.toml); repeatable",
    )  # fmt: skip
    p.add_argument("--workers", type=bounded(int, 0, strict=True, upper=64), default=2, help="parallel processes")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    p.set_defaults(func=_cmd_tracking)


def _cmd_reproduce(args: argparse.Namespace) -> int:
    from ..outputs import check_output_dir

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


def _reproduce_jin(args: argparse.Namespace, out: Path) -> int:
    import time

    from ..experiments import jin2017

    controllers = tuple(args.controllers) if args.controllers else jin2017.CONTROLLERS
    files = controller_files(args.controller)
    for kind in files:
        if kind not in controllers:
            raise TricopterError(
                f"--controller: a file of kind {kind!r}, which this reproduction does not fly "
                f"(--controllers {' '.join(controllers)}; the paper's kinds are adaptive_st and hinf)"
            )
    scenarios = jin2017.experiment_scenarios(
        controllers,
        Path(args.scenario) if args.scenario else None,
        seed=args.seed,
        duration_s=args.duration,
        notify=lambda text: note(f"note: {text}"),
        controller_files=files,
    )
    for path, kind in zip(args.controller or (), files, strict=True):  # one file per kind, in order
        note(f"{kind}: the gains of {path}, not the paper's")
    duration = scenarios[controllers[0]].sim.duration_s
    note(f"reproducing Jin & Xian (2017): {', '.join(controllers)} on the {duration:g} s test-bed experiment")
    t0 = time.perf_counter()
    results, metrics = jin2017.run_experiment(workers=args.workers, show_progress=not args.quiet, scenarios=scenarios)
    wall = time.perf_counter() - t0

    return save_report(
        lambda d: jin2017.write_outputs(results, metrics, d), out, "jin2017", jin2017.metrics_markdown(metrics),
        wall, args.workers,
    )  # fmt: skip


def _reproduce_yang(out: Path) -> int:
    from ..experiments import yang2013
    from ..outputs import save_with_fallback

    where, metrics, problem = save_with_fallback(yang2013.run_reproduction, out, "yang2013")
    print((where / "metrics.md").read_text(encoding="utf-8"))
    print(f"wrote metrics.json, metrics.md and {len(metrics.get('figures', []))} figures under {where}")
    if problem:
        note(f"error: {problem}; the results are in {where}")
        return EXIT_ELSEWHERE
    return EXIT_OK


def _cmd_tracking(args: argparse.Namespace) -> int:
    import time

    from ..experiments import tracking
    from ..outputs import check_output_dir

    for option, given in (("--cases", args.cases), ("--controllers", args.controllers)):
        twice = sorted({name for name in given or () if given.count(name) > 1})
        if twice:
            raise TricopterError(f"{option} names {', '.join(map(repr, twice))} more than once")
    cases = tuple(args.cases) if args.cases else tracking.CASES
    kinds = tuple(args.controllers) if args.controllers else tracking.KINDS
    files = controller_files(args.controller)
    kinds = (*kinds, *(k for k in files if k not in kinds))  # a file's kind flies with its gains
    out = check_output_dir(args.out)
    note(f"tracking suite: {len(cases)} cases x {len(kinds)} inner kinds on {args.workers} processes")
    t0 = time.perf_counter()
    notify = None if args.quiet else note
    metrics, traces = tracking.run_suite(cases, kinds, workers=args.workers, notify=notify, controller_files=files)
    wall = time.perf_counter() - t0

    return save_report(
        lambda d: tracking.write_outputs(metrics, traces, d), out, "tracking", tracking.metrics_markdown(metrics),
        wall, args.workers,
    )  # fmt: skip
