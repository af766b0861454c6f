"""What one tuning trial flies and how it is scored: :class:`Problem` and :func:`evaluate`.

A trial sets the kind's tunable gains (:class:`~tricopter.control.kinds.Tunable`, declared by each
kind for each of its designs) in the sweep's scenario, validates and designs the controller as a
run would, flies runs ``0 .. n - 1`` of the sweep's draws on the batch kernel
(:func:`tricopter.sweep.runner.run_chunk`: the sampled TRUE vehicles, winds and seeds) and scores
them (:mod:`tricopter.tune.settings`). A gain set the kind refuses (a design that does not exist
for it) scores :func:`penalty`. Everything in a :class:`Problem` pickles, so a trial runs on a Dask
worker as well as here.
"""

from __future__ import annotations

import copy
import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from ..control.kinds import Tunable
from ..control.registry import CONTROLLER_KINDS
from ..errors import ParameterError, ScenarioError, TricopterError
from ..sim.run import check_flyable
from ..sim.scenario import Scenario, scenario_from_table
from ..sweep.runner import run_chunk
from ..sweep.spec import SweepSpec
from ..sweep.summary import with_success
from .settings import METRIC_CAP, TuneSettings

__all__ = [
    "POSITION_BANDWIDTH",
    "POSITION_INTEGRAL",
    "POSITION_TUNABLES",
    "Problem",
    "Score",
    "evaluate",
    "make_problem",
    "penalty",
    "trial_table",
]

POSITION_BANDWIDTH = Tunable("position_bandwidth", ("position_control", "bandwidth_hz"), (), 0.4, 2.0)
"""The position loop's bandwidth, tuned with the kind's gains when the scenario has a trajectory
(a factor on the kind's default in front of its design)."""
POSITION_INTEGRAL = Tunable("position_integral", ("position_control", "integral_ratio"), (), 0.5, 5.0)
"""The position loop's integral, as a factor on its ``integral_ratio`` (``k_i = ratio w^3``)."""
POSITION_TUNABLES = (POSITION_BANDWIDTH, POSITION_INTEGRAL)


@dataclass(frozen=True)
class Problem:
    """One kind's tuning problem on a sweep.

    Attributes
    ----------
    kind, design : str
        The controller kind and its design (``"paper"`` or ``"free_flight"``, by the mount).
    tunables : tuple of Tunable
        Their keys from the scenario's root (``("controller", "gains", ...)``).
    base : dict of str to list of float
        Each tunable's elements in the design as the sweep's scenario has it (the factors' base).
    table : dict
        The scenario table the kind flies in the sweep (as written).
    base_dir : str
        Where the scenario's relative paths resolve.
    spec : SweepSpec
        The sweep (its draws, metrics and success bounds).
    settings : TuneSettings
    """

    kind: str
    design: str
    tunables: tuple[Tunable, ...]
    base: dict[str, list[float]]
    table: dict[str, Any]
    base_dir: str
    spec: SweepSpec
    settings: TuneSettings

    def start(self) -> dict[str, float]:
        """The search's starting point: the design itself (factors 1, absolute gains as they are)."""
        return {t.name: 1.0 if t.relative else float(self.base[t.name][0]) for t in self.tunables}


@dataclass(frozen=True)
class Score:
    """A trial's outcome.

    Attributes
    ----------
    objective : float
    success_rate : float
    quantile : float
        The quantile of the normalised metric (the mean of the metrics' quantiles).
    runs : int
    refused : str
        Why the gains were refused ("" when they flew).
    """

    objective: float
    success_rate: float
    quantile: float
    runs: int
    refused: str = ""


def _value(config: Any, scenario: Scenario, key: tuple[str, ...]) -> Any:
    if key[0] == "position_control":
        return getattr(scenario.position_gains, key[1])
    node = config
    for part in key[2:]:  # past "controller" and the kind's own table ("gains", "hinf")
        node = getattr(node, part)
    return node


def make_problem(spec: SweepSpec, kind: str, settings: TuneSettings) -> Problem:
    """The tuning problem of ``kind`` on ``spec`` (its scenario, design and tunables).

    Raises
    ------
    TricopterError
        A kind the sweep does not fly, or one that declares nothing to tune for its design.
    """
    if kind not in spec.scenarios:
        raise TricopterError(f"--controller {kind!r} must be one of the sweep's controllers {list(spec.scenarios)}")
    scenario = spec.scenarios[kind]
    design = scenario.controller_design
    declared = CONTROLLER_KINDS[kind].tunables.get(design, ())
    if not declared:
        raise TricopterError(f"--controller {kind!r}: its {design!r} design declares no tunable gains")
    tunables = tuple(dataclasses.replace(t, key=("controller", *t.key)) for t in declared)
    if scenario.trajectory is not None and settings.position_loop:
        tunables = (*tunables, *POSITION_TUNABLES)
    base = {}
    for t in tunables:
        value = _value(scenario.controller_config, scenario, t.key)
        elements = [value[i] for i in t.indices] if t.indices else [value]
        base[t.name] = [float(v) for v in elements]
    return Problem(kind, design, tunables, base, copy.deepcopy(scenario.table), _base_dir(spec), spec, settings)


def _base_dir(spec: SweepSpec) -> str:
    scenario = next(iter(spec.scenarios.values()))
    return str(Path(scenario.source).parent) if scenario.source else "."


def trial_table(problem: Problem, params: dict[str, float]) -> dict[str, Any]:
    """The scenario table with the trial's gains set (each tunable's elements, factors applied)."""
    table = copy.deepcopy(problem.table)
    table["controller"] = {**table.get("controller", {}), "design": problem.design}
    started: set[tuple[str, ...]] = set()
    for t in problem.tunables:
        x = float(params[t.name])
        values = [b * x if t.relative else x for b in problem.base[t.name]]
        node = table
        for part in t.key[:-1]:
            node = node.setdefault(part, {})
        last = t.key[-1]
        if t.indices:  # the design's whole per-channel value (once), the tunable's elements replaced
            if t.key not in started:
                node[last] = [float(v) for v in _value(_config_of(problem), _scenario_of(problem), t.key)]
                started.add(t.key)
            for i, v in zip(t.indices, values, strict=True):
                node[last][i] = v
        else:
            node[last] = values[0]
    return table


def _scenario_of(problem: Problem) -> Scenario:
    return problem.spec.scenarios[problem.kind]


def _config_of(problem: Problem) -> Any:
    return _scenario_of(problem).controller_config


def penalty(settings: TuneSettings) -> float:
    """The objective of gains the kind refuses: every run failed, at the cap."""
    return settings.failure_weight + METRIC_CAP


def score(rows: pd.DataFrame, problem: Problem) -> Score:
    """The objective of a trial's rows (see :mod:`tricopter.tune.settings`)."""
    s = problem.settings
    rows = with_success(rows, problem.spec)
    done = (rows["termination"] == "completed").to_numpy()
    quantiles = []
    for name in s.metrics:
        metric = rows[name].to_numpy(dtype=float) / problem.spec.success[name]
        normalised = np.where(done & np.isfinite(metric), np.minimum(metric, METRIC_CAP), METRIC_CAP)
        quantiles.append(float(np.quantile(normalised, s.quantile)) if normalised.size else METRIC_CAP)
    q = float(np.mean(quantiles))
    rate = float(rows["success"].mean()) if len(rows) else 0.0
    return Score(s.failure_weight * (1.0 - rate) + q, rate, q, len(rows))


def evaluate(
    problem: Problem, params: dict[str, float], *, held_out: bool = False, workers: int = 1
) -> tuple[Score, pd.DataFrame]:
    """Fly one trial; its score and rows.

    Parameters
    ----------
    problem : Problem
    params : dict of str to float
        A value per tunable (factors for the relative ones).
    held_out : bool
        Fly ``held_out_runs`` fresh draws (the sweep's seed + 1) instead of the tuning draws.
    workers : int
        Cores for the batch.
    """
    table = trial_table(problem, params)
    try:
        scenario = scenario_from_table(table, base_dir=problem.base_dir, source=f"{problem.kind} trial")
        check_flyable(scenario)
    except (ScenarioError, ParameterError) as exc:
        why = " ".join(str(exc).split())
        return Score(penalty(problem.settings), 0.0, METRIC_CAP, 0, why or type(exc).__name__), pd.DataFrame()
    s = problem.settings
    seed = problem.spec.seed + (1 if held_out else 0)
    n = s.held_out_runs if held_out else s.runs_per_trial
    rows = run_chunk(scenario, problem.spec.uncertain, problem.spec.metrics, seed, 0, n, workers)
    return score(rows, problem), rows


def finite_or_none(x: float) -> float | None:
    """``x``, or None when it is not finite (for JSON)."""
    return x if math.isfinite(x) else None
