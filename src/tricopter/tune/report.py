"""What ``tricopter tune`` writes: ``tuned.toml`` (the ``[controller]`` and ``[position_control]``
tables of the best trial, which ``run``, ``sweep`` and ``tracking`` take with ``--controller``),
``trials.parquet`` (every trial), ``tune.json``, ``report.md`` and the figures."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

import pandas as pd

from ..outputs import jsonable, write_text_atomic
from .problem import Problem, Score, trial_table

__all__ = ["TUNED_FILE", "tuned_tables", "write_outputs"]

TUNED_FILE = "tuned.toml"


def tuned_tables(problem: Problem, params: dict[str, float]) -> dict[str, Any]:
    """The ``[controller]`` (and, when tuned, ``[position_control]``) tables of ``params``."""
    table = trial_table(problem, params)
    out = {"controller": table["controller"]}
    if any(t.key[0] == "position_control" for t in problem.tunables):
        out["position_control"] = table["position_control"]
    return out


def _toml(tables: dict[str, Any], header: str) -> str:
    import tomli_w

    lines = "".join(f"# {line}\n" for line in header.splitlines())
    return lines + tomli_w.dumps(jsonable(tables))


def _gains_rows(problem: Problem, params: dict[str, float]) -> list[tuple[str, str, str, str]]:
    rows = []
    for t in problem.tunables:
        x = float(params[t.name])
        base = problem.base[t.name]
        tuned = [b * x if t.relative else x for b in base]
        where = ".".join(t.key) + (f"[{', '.join(map(str, t.indices))}]" if t.indices else "")
        factor = f"x {x:.3g}" if t.relative else f"= {x:.3g}"
        tuned_text = f"{', '.join(f'{v:.4g}' for v in tuned)} ({factor})"
        rows.append((t.name, where, ", ".join(f"{v:.4g}" for v in base), tuned_text))
    return rows


def write_outputs(
    problem: Problem,
    outcome,
    held_out: dict[str, Score],
    out: Path,
    command: str,
) -> list[Path]:
    """Write the study's results into ``out``; the paths written.

    Parameters
    ----------
    problem : Problem
    outcome : StudyOutcome
    held_out : dict of str to Score
        ``{"best": ..., "start": ...}``: the best trial's and the design's gains on the held-out
        draws.
    out : Path
    command : str
        The command line, for the files' headers.
    """
    s = problem.settings
    best, start = outcome.best, outcome.start
    paths = []
    header = (
        f"tricopter tune: {problem.kind} ({problem.design} design) on {problem.spec.source}\n"
        f"best of {len(outcome.trials)} trials: trial {best['number']}, objective {best['objective']:.4g} on the "
        f"tuning draws, {held_out['best'].objective:.4g} on {s.held_out_runs} held-out draws\n"
        f"fly it: tricopter run SCENARIO --controller {out / TUNED_FILE}\n{command}"
    )
    write_text_atomic(out / TUNED_FILE, _toml(tuned_tables(problem, best["params"]), header))
    paths.append(out / TUNED_FILE)
    history = pd.DataFrame(
        [
            {
                "trial": r["number"],
                "objective": r["objective"],
                "success_rate": r["success_rate"],
                "quantile": r["quantile"],
                "refused": r["refused"],
                "wall_s": r["wall_s"],
                **{f"p_{k}": v for k, v in r["params"].items()},
            }
            for r in outcome.trials
        ]
    ).sort_values("trial")
    history.to_parquet(out / "trials.parquet", index=False)
    paths.append(out / "trials.parquet")
    summary = {
        "kind": problem.kind,
        "design": problem.design,
        "sweep": problem.spec.source,
        "settings": dataclasses.asdict(problem.settings),
        "objective": objective_text(problem),
        "trials": len(outcome.trials),
        "best": {**best, "tuned_tables": tuned_tables(problem, best["params"])},
        "start": start,
        "held_out": {k: dataclasses.asdict(v) for k, v in held_out.items()},
        "held_out_runs": s.held_out_runs,
        "held_out_seed": problem.spec.seed + 1,
        "wall_s_this_session": outcome.wall_s,
    }
    (out / "tune.json").write_text(json.dumps(jsonable(summary), indent=2) + "\n")
    paths.append(out / "tune.json")
    md = _markdown(problem, outcome, held_out)
    (out / "report.md").write_text(md, encoding="utf-8")
    paths.append(out / "report.md")
    from ..analysis.tune_plots import tune_figures

    paths += tune_figures(history, problem.tunables, best["number"], held_out["best"].objective, out)
    return paths


def objective_text(problem: Problem) -> str:
    """The objective as a formula with the sweep's bounds."""
    s = problem.settings
    terms = [f"q{s.quantile:g}(min({m} / {problem.spec.success[m]:g}, 10))" for m in s.metrics]
    mean = terms[0] if len(terms) == 1 else f"mean({', '.join(terms)})"
    return f"{s.failure_weight:g} * failure fraction + {mean}"


def _markdown(problem: Problem, outcome, held_out: dict[str, Score]) -> str:
    s = problem.settings
    best, start = outcome.best, outcome.start
    hb, hs = held_out["best"], held_out["start"]
    gap = (hb.objective - best["objective"]) / best["objective"] * 100 if best["objective"] else float("nan")
    lines = [
        f"# Tuning {problem.kind} ({problem.design} design) on `{problem.spec.source}`",
        "",
        f"Objective: `{objective_text(problem)}` "
        f"over {s.runs_per_trial} draws of the sweep's uncertain factors (seed {problem.spec.seed}); held out: "
        f"{s.held_out_runs} fresh draws (seed {problem.spec.seed + 1}). Sampler {s.sampler} (seed {s.seed}), "
        f"{len(outcome.trials)} trials.",
        "",
        "| gains | objective (tuning draws) | success | objective (held out) | success (held out) |",
        "|---|---|---|---|---|",
        f"| the design's (trial {start['number']}) | {start['objective']:.4g} | {100 * start['success_rate']:.1f} % | "
        f"{hs.objective:.4g} | {100 * hs.success_rate:.1f} % |",
        f"| tuned (trial {best['number']}) | {best['objective']:.4g} | {100 * best['success_rate']:.1f} % | "
        f"{hb.objective:.4g} | {100 * hb.success_rate:.1f} % |",
        "",
        f"Held-out objective {'above' if gap >= 0 else 'below'} the tuned one by {abs(gap):.1f} %.",
        "",
        "| tunable | key | the design's | tuned |",
        "|---|---|---|---|",
    ]
    lines += [f"| {a} | `{b}` | {c} | {d} |" for a, b, c, d in _gains_rows(problem, best["params"])]
    refused = sum(1 for r in outcome.trials if r["refused"])
    lines += ["", f"Trials refused by the kind (no design for the gains): {refused}.", ""]
    lines += ["Figures: `objective.png` (every trial, the best so far, the held-out value), `gains.png`."]
    return "\n".join(lines) + "\n"
