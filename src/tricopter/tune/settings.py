"""A sweep file's ``[tune]`` table: how ``tricopter tune`` searches and what it minimises.

The objective of a trial, over the runs it flies (the sweep's sampled vehicles, winds and seeds):

1. ``J = failure_weight * (1 - success rate) + mean over the metrics of Q_q(min(m / bound, cap))``,
2. ``m`` a ``metric`` column of every run (``metric`` names one or a list; default: the sweep's
   first ``[success]`` column), ``bound`` its success bound and ``Q_q`` the ``quantile``; a run
   that did not complete counts as ``cap`` (10),

so ``J < 1`` means the high quantiles of the metrics are within their bounds on average, and every
failed run adds ``failure_weight / runs``. Every key has a default; unknown keys are refused.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from .._schema import TableReader
from ..errors import ScenarioError, ValidationIssue

__all__ = ["SAMPLERS", "TuneSettings", "read_tune_settings"]

SAMPLERS = ("cmaes", "tpe")
METRIC_CAP = 10.0
"""The largest normalised metric a run counts with (a run that did not complete counts so)."""


@dataclass(frozen=True)
class TuneSettings:
    """A validated ``[tune]`` table (see the module docstring).

    Attributes
    ----------
    trials : int
        Trials of the study (a resumed study flies only the missing ones).
    runs_per_trial : int
        Runs of the sweep's draws each trial flies (runs ``0 .. runs_per_trial - 1``).
    held_out_runs : int
        Runs the best gains fly again on fresh draws (another seed), never the tuning draws.
    metrics : tuple of str
        The metric columns of the objective (``[success]`` columns; ``metric`` in the file, one
        name or a list).
    quantile : float
        The quantile of the normalised metric, in (0, 1].
    failure_weight : float
        Weight of the failure fraction.
    sampler : str
        ``"cmaes"`` (CMA-ES, the default) or ``"tpe"``.
    seed : int
        The sampler's seed.
    position_loop : bool
        Whether the position loop is tuned too (``[position_control]`` ``bandwidth_hz`` and
        ``integral_ratio``; scenarios with a trajectory).
    """

    trials: int = 60
    runs_per_trial: int = 40
    held_out_runs: int = 200
    metrics: tuple[str, ...] = ()
    quantile: float = 0.9
    failure_weight: float = 1.0
    sampler: str = "cmaes"
    seed: int = 0
    position_loop: bool = True


def read_tune_settings(table: dict[str, Any], success: dict[str, float], source: str = "") -> TuneSettings:
    """The ``[tune]`` table of a parsed sweep file (defaults where it is absent).

    Parameters
    ----------
    table : dict
        The sweep file as parsed.
    success : dict of str to float
        The sweep's ``[success]`` bounds (the objective's metric must be one of them).
    source : str
        The file's name, for messages.

    Returns
    -------
    TuneSettings

    Raises
    ------
    ScenarioError
        Every problem, each with its key path, value and range.
    """
    issues: list[ValidationIssue] = []
    raw = table.get("tune", {})
    if not isinstance(raw, dict):
        raise ScenarioError([ValidationIssue("tune", f"must be a table, got {raw!r}")], source=source)
    r = TableReader(raw, "tune", issues)
    d = TuneSettings()
    values = {
        "trials": r.integer("trials", d.trials, ge=1, le=100_000),
        "runs_per_trial": r.integer("runs_per_trial", d.runs_per_trial, ge=1, le=100_000),
        "held_out_runs": r.integer("held_out_runs", d.held_out_runs, ge=1, le=1_000_000),
        "metrics": _metrics(r, success),
        "quantile": r.number("quantile", d.quantile, gt=0.0, le=1.0),
        "failure_weight": r.number("failure_weight", d.failure_weight, ge=0.0, le=1e6),
        "sampler": r.string("sampler", d.sampler, choices=SAMPLERS),
        "seed": r.integer("seed", d.seed, ge=0),
        "position_loop": r.boolean("position_loop", d.position_loop),
    }
    r.finish()
    if issues:
        raise ScenarioError(issues, source=source)
    return TuneSettings(**values)


def _metrics(r: TableReader, success: dict[str, float]) -> tuple[str, ...] | None:
    """``metric``: one ``[success]`` column or a list of distinct ones (issues recorded on ``r``)."""
    allowed = ", ".join(success) or "none: the sweep file has no [success] table"
    if not r.has("metric"):
        if not success:
            r.issues.append(
                ValidationIssue(
                    "success", f"the objective's metric must be one of the sweep's [success] columns ({allowed})"
                )
            )
            return None
        return (next(iter(success)),)
    raw = r.raw("metric")
    names = [raw] if isinstance(raw, str) else raw
    if not isinstance(names, list) or not names or not all(isinstance(n, str) for n in names):
        r.add_issue(
            "metric",
            f"must be one of the sweep's [success] columns ({allowed}) or a non-empty list of them, got {raw!r}",
        )
        return None
    unknown = [n for n in names if n not in success]
    if unknown:
        r.add_issue(
            "metric",
            f"must be one of the sweep's [success] columns ({allowed}) or a list of them, "
            f"got {', '.join(map(repr, unknown))}",
        )
        return None
    if len(set(names)) != len(names):
        r.add_issue("metric", f"names a column twice: {raw!r}")
        return None
    return tuple(names)
