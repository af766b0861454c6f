"""``tricopter tune``: robust tuning of a kind's gains on a sweep's sampled vehicles and winds."""

from __future__ import annotations

import argparse
from pathlib import Path

from ..errors import TricopterError
from .common import EXIT_ELSEWHERE, EXIT_OK, bounded, command_line, note, positive_int

__all__ = ["register"]


def register(sub) -> None:
    """Add ``tune`` to the command's sub-parsers."""
    p = sub.add_parser(
        "tune",
        help="tune a kind's gains on a sweep (Optuna, CMA-ES; resumable): tuned.toml, report.md, figures",
        description="tricopter tune SWEEP.toml --controller KIND --out DIR: each trial flies the sweep's draws "
        "(TRUE vehicles, winds, seeds) on the batch kernel with the kind's tunable gains; the objective and the "
        "search come from the sweep file's [tune] table (docs/tuning.md). The study is kept in DIR/study.db: "
        "the same command resumes it after Ctrl-C or kill -9.",
    )
    p.add_argument("file", help="sweep TOML file (its [success] bounds make the objective)")
    p.add_argument("--controller", required=True, help="the kind to tune (one of the sweep's controllers)")
    p.add_argument("--out", required=True, help="the study's directory (study.db, tuned.toml, report.md, figures)")
    p.add_argument("--trials", type=bounded(int, 0, strict=True, upper=100_000), help="override [tune] trials")
    p.add_argument("--scheduler", help="Dask scheduler address tcp://HOST:PORT (one trial per worker)")
    p.add_argument("--workers", type=positive_int, help="cores on this machine for a trial (default: all)")
    p.add_argument("--restart", action="store_true", help="discard a study already in --out")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    p.set_defaults(func=_cmd_tune)


def _cmd_tune(args: argparse.Namespace) -> int:
    import dataclasses

    from .._threads import usable_cores
    from ..outputs import check_output_dir, save_with_fallback
    from ..params import read_toml
    from ..sim.interrupt import stop_requests
    from ..sweep import sweep_from_table
    from ..sweep.runner import connect_scheduler
    from ..tune.problem import evaluate, make_problem
    from ..tune.report import TUNED_FILE, write_outputs
    from ..tune.settings import read_tune_settings
    from ..tune.study import run_study

    if args.scheduler and not args.scheduler.startswith(("tcp://", "tls://")):
        raise TricopterError(f"--scheduler must be an address like tcp://HOST:PORT, got {args.scheduler!r}")
    if args.scheduler and args.workers is not None:
        raise TricopterError("--workers sets cores on this machine; with --scheduler the cluster's workers run")
    path = Path(args.file)
    table = read_toml(path)
    spec = sweep_from_table(table, base_dir=path.parent, source=args.file)
    settings = read_tune_settings(table, spec.success, source=args.file)
    if args.trials is not None:
        settings = dataclasses.replace(settings, trials=args.trials)
    problem = make_problem(spec, args.controller, settings)
    out = check_output_dir(args.out)
    workers = args.workers or usable_cores()
    client = connect_scheduler(args.scheduler) if args.scheduler else None
    say = (lambda text: None) if args.quiet else note
    note(
        f"tuning {problem.kind} ({problem.design} design) on {args.file}: {len(problem.tunables)} gains, "
        f"{settings.trials} trials of {settings.runs_per_trial} runs ({settings.sampler})"
    )
    try:
        with stop_requests() as stopped:
            outcome = run_study(problem, out, workers=workers, client=client, restart=args.restart, notify=say,
                                stop=stopped)  # fmt: skip
            say(f"flying the best gains (trial {outcome.best['number']}) and the design's on "
                f"{settings.held_out_runs} held-out draws")  # fmt: skip
            held_out = {
                "best": evaluate(problem, outcome.best["params"], held_out=True, workers=workers)[0],
                "start": evaluate(problem, outcome.start["params"], held_out=True, workers=workers)[0],
            }
    finally:
        if client is not None:
            client.close()
    command = command_line()
    where, paths, problem_text = save_with_fallback(
        lambda d: write_outputs(problem, outcome, held_out, d, command), out, "tune"
    )
    best, hb = outcome.best, held_out["best"]
    print(f"{problem.kind}: best of {len(outcome.trials)} trials is trial {best['number']}")
    print(f"  objective {best['objective']:.4g} (tuning draws), {hb.objective:.4g} ({settings.held_out_runs} held out)")
    print(f"  success {100 * best['success_rate']:.1f} % (tuning), {100 * hb.success_rate:.1f} % (held out); "
          f"the design's own: {100 * held_out['start'].success_rate:.1f} % held out")  # fmt: skip
    print(f"wrote {len(paths)} files under {where}; fly it: tricopter run SCENARIO --controller {where / TUNED_FILE}")
    if problem_text:
        note(f"error: {problem_text}; the results are in {where}")
        return EXIT_ELSEWHERE
    return EXIT_OK
