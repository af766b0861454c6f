"""Sweep files: what a Monte Carlo robustness study flies, validated before anything runs.

A sweep file (TOML) names a scenario, the controllers to compare, the number of runs, a seed, the
uncertain factors (:data:`tricopter.sim.batch.UNCERTAIN`) with their distributions, the online
metrics (windows, events, recovery bands, signals) and the success bounds. :func:`load_sweep`
checks all of it (and every scenario it resolves to) and reports every problem with its key path,
value and range. See ``docs/simulation.md`` for the format.
"""

from __future__ import annotations

import copy
import dataclasses
import hashlib
import json
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .._schema import TableReader
from ..analysis.metrics import CHANNELS
from ..errors import ScenarioError, ValidationIssue
from ..params import read_toml
from ..sim.batch import DISTRIBUTIONS, UNCERTAIN, Uncertain
from ..sim.online_metrics import MetricSpec, metric_columns
from ..sim.run import build_controller
from ..sim.scenario import CONTROLLER_KINDS, scenario_from_table, with_controller, with_controller_file

__all__ = ["MAX_RUNS", "RESERVED_COLUMNS", "SweepSpec", "load_sweep", "sweep_from_table", "uncertain_from_table"]

MAX_RUNS = 10_000_000
"""Most runs a sweep file (or ``--n-runs``) may ask for."""
RESERVED_COLUMNS = ("controller", "run", "seed", "termination", "t_end_s", "error", "success")
"""Columns of ``runs.parquet`` that a metric name may not take."""
_BAND_KEYS = tuple(CHANNELS)
_NOT_HASHED = ("table", "source", "reference")
_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")


@dataclass(frozen=True)
class SweepSpec:
    """A validated sweep file.

    Attributes
    ----------
    scenarios : dict of str to Scenario
        Controller kind -> the scenario flown by it.
    n_runs, seed, chunk_size : int
    uncertain : tuple of Uncertain
    metrics : MetricSpec
    success : dict of str to float
        Metric column -> upper bound; a run succeeds if it completes and meets every bound.
    plot_metrics : tuple of str
        Metric columns drawn in ``metrics.png``.
    table : dict
        The file as parsed.
    source : str
    """

    scenarios: dict[str, Any]
    n_runs: int
    seed: int
    chunk_size: int
    uncertain: tuple[Uncertain, ...]
    metrics: MetricSpec
    success: dict[str, float]
    plot_metrics: tuple[str, ...]
    table: dict[str, Any]
    source: str = ""

    @property
    def controllers(self) -> tuple[str, ...]:
        return tuple(self.scenarios)

    def fingerprint(self) -> str:
        """Hash of everything that decides the rows except ``n_runs`` (run ``i`` does not depend on
        it, so a sweep can be extended): the file (uncertain factors in file order), the resolved
        scenarios (vehicle, nominal model, gains, sensors, disturbances, reference) and the source of
        the package (:data:`tricopter._cache.CODE_HASH`). A resume must match it."""
        from .._cache import CODE_HASH

        table = {k: v for k, v in self.table.items() if k not in ("n_runs", "uncertain")}
        parts = {
            "sweep": json.dumps(table, sort_keys=True, default=str),
            "uncertain": [repr(u) for u in self.uncertain],
            "scenarios": {
                # the parsed file, plus what it resolves to (a vehicle file's content, defaults); the
                # reference schedule has no stable repr and is fully given by the table
                k: [json.dumps(s.table, sort_keys=True, default=str)]
                + [repr(getattr(s, f.name)) for f in dataclasses.fields(s) if f.name not in _NOT_HASHED]
                for k, s in self.scenarios.items()
            },
            "code": CODE_HASH,
        }
        return hashlib.sha256(json.dumps(parts, sort_keys=True).encode()).hexdigest()[:16]


def _good_name(r: TableReader, name: str) -> bool:
    """Names become column names (``window.channel.stat``): letters, digits and underscores."""
    if _NAME.match(name):
        return True
    r.add_issue(name, "is not a valid name: use letters, digits and underscores, not starting with a digit")
    return False


def _read_metrics(r: TableReader, from_s: float | None, duration: float | None) -> MetricSpec | None:
    ok = True
    windows: dict[str, tuple[float, float]] = {}
    w = r.table("windows")
    for name in w.keys():
        ok &= _good_name(w, name)
        v = w.vector(name, 2, ge=0.0)
        if v is None:
            ok = False
        elif not v[0] < v[1]:
            w.add_issue(name, f"needs start < end, got {list(v)}")
            ok = False
        elif duration is not None and v[0] >= duration:
            w.add_issue(name, f"must start before the scenario's duration_s = {duration:g}, got {list(v)}")
            ok = False
        else:
            windows[name] = (float(v[0]), float(v[1]))
    w.finish()
    if not windows and from_s is not None:
        windows = {"all": (from_s, math.inf)}
    events: dict[str, float] = {}
    e = r.table("events")
    for name in e.keys():
        ok &= _good_name(e, name)
        t = e.number(name, ge=0.0)
        if t is None:
            ok = False
        else:
            if duration is not None and t >= duration:
                e.add_issue(name, f"must be < the scenario's duration_s = {duration:g}, got {t:g}")
                ok = False
            events[name] = float(t)
    e.finish()
    b = r.table("bands")
    defaults = MetricSpec().bands
    bands = tuple(b.number(k, defaults[i], gt=0.0) for i, k in enumerate(_BAND_KEYS))
    b.finish()
    default = "" if r.has("hold_s") else " (the default; set a shorter metrics.hold_s)"
    hold = r.number("hold_s", 2.0, gt=0.0)
    if hold is not None and duration is not None and events and hold >= duration:
        r.add_issue(
            "hold_s",
            f"must be < the scenario's duration_s = {duration:g} for its events to recover, got {hold:g}{default}",
        )
        ok = False
    elif hold is not None and duration is not None:
        late = {name: t for name, t in events.items() if t + hold > duration}
        for name, t in late.items():
            e.add_issue(
                name,
                f"must be <= duration_s - hold_s = {duration - hold:g} (a recovery counts once it has held for "
                f"hold_s = {hold:g} s{default}, so a later event can never recover), got {t:g}",
            )
        ok &= not late
    signals: dict[str, tuple[str, float]] = {}
    s = r.table("signals")
    for name in s.keys():
        ok &= _good_name(s, name)
        if name in RESERVED_COLUMNS or name.startswith("f_"):
            taken = ", ".join(RESERVED_COLUMNS)
            s.add_issue(name, f"is a column of runs.parquet already ({taken}, f_*); choose another name")
            ok = False
        sub = s.table(name)
        sig = sub.string("signal")
        t = sub.number("time_s", ge=0.0, le=duration if duration is not None else None)
        sub.finish()
        if sig is None or t is None:
            ok = False
        else:
            signals[name] = (sig, float(t))
    s.finish()
    r.finish()
    if not ok or hold is None or None in bands:
        return None
    return MetricSpec(windows=windows, events=events, bands=bands, hold_s=hold, signals=signals)


_NONNEGATIVE_SUFFIXES = (".max_abs", ".rms", ".max_abs_meas", ".rms_meas")
"""Metric columns that are never negative (with the recovery times, ``recovery.<event>.<ch>_s``)."""

FACTOR_RANGE = (1e-3, 1e3)
"""Bounds of an uncertain factor's ``low``, ``high`` and ``mean`` (a factor of a thousandth to a
thousand; a sampled vehicle outside the physical ranges is an ``invalid_parameters`` row)."""


def _read_uncertain(r: TableReader) -> tuple[Uncertain, ...] | None:
    out = []
    ok = True
    for name in r.keys():
        sub = r.table(name)
        if name not in UNCERTAIN:
            r.add_issue(name, f"is not an uncertain quantity; choose from {sorted(UNCERTAIN)}")
            ok = False
            continue
        dist = sub.string("dist", "uniform", choices=DISTRIBUTIONS)
        lo, hi = FACTOR_RANGE
        if dist == "normal":
            mean, std = sub.number("mean", ge=lo, le=hi), sub.number("std", gt=0.0, le=hi)
            low = high = math.nan
        else:
            low, high = sub.number("low", ge=lo, le=hi), sub.number("high", ge=lo, le=hi)
            mean = std = math.nan
        sub.finish()
        if None in (dist, low, high, mean, std):
            ok = False
            continue
        try:
            out.append(Uncertain(name, dist, low=low, high=high, mean=mean, std=std))
        except ValueError as exc:
            sub.add_issue(None, str(exc).split(": ", 1)[-1])
            ok = False
    r.finish()
    return tuple(out) if ok else None


def uncertain_from_table(table: dict, source: str = "<uncertain>") -> tuple[Uncertain, ...]:
    """The uncertain factors of a table written like a sweep file's ``[uncertain]``
    (``{name: {dist, low, high}}`` or ``{name: {dist = "normal", mean, std}}``).

    Raises
    ------
    ScenarioError
        Listing every unknown name, distribution or out-of-range number.
    """
    issues: list[ValidationIssue] = []
    out = _read_uncertain(TableReader(table, "uncertain", issues))
    if issues or out is None:
        raise ScenarioError(issues, source=source)
    return out


def _scales_something(name: str, scenario) -> bool:
    """Whether factor ``name`` changes anything in ``scenario`` (a factor on nothing is an error)."""
    kinds = {d["type"] for d in scenario.disturbance_specs}
    if name == "torque_disturbance":
        return bool(kinds & {"wrench_window", "push"})
    if name == "wind":
        return bool(kinds & {"wind_steady", "wind_gust", "wind_dryden"})
    if name == "sensor_noise":
        return any(v != 0.0 for k, v in dataclasses.asdict(scenario.sensors).items() if not k.endswith("tau_s"))
    return True


def sweep_from_table(
    table: dict[str, Any],
    *,
    base_dir: str | Path = ".",
    source: str = "",
    overrides: dict[str, tuple[str, Any]] | None = None,
    controller_files: dict[str, dict[str, Any]] | None = None,
) -> SweepSpec:
    """Validate a parsed sweep file; raises ScenarioError listing every problem.

    ``overrides`` replace top-level keys (``{"n_runs": ("--n-runs", 200)}``) after the file's own
    values are checked, with the same ranges; their problems name the option.
    ``controller_files`` (kind -> the tables of a controller file,
    :func:`~tricopter.sim.scenario.read_controller_file`) fly those kinds with those tables.
    """
    issues: list[ValidationIssue] = []
    base = Path(base_dir)
    r = TableReader(table, "", issues, overrides)
    r.string("description", "")
    scenario_file = r.string("scenario")
    kinds = tuple(sorted(CONTROLLER_KINDS))
    controllers_raw = r.raw("controllers")
    n_runs = r.integer("n_runs", ge=1, le=MAX_RUNS)
    seed = r.integer("seed", 0, ge=0)
    chunk = r.integer("chunk_size", 50, ge=1, le=100_000)
    scenarios: dict[str, Any] = {}
    scen_table = None
    if scenario_file is not None:
        path = base / scenario_file
        try:
            scen_table = read_toml(path)
        except ScenarioError as exc:
            r.add_issue("scenario", f"{scenario_file!r} ({path}): " + "; ".join(str(i) for i in exc.issues))
    controllers: tuple[str, ...] = ()
    if controllers_raw is None:
        if scen_table is not None:
            own = scen_table.get("controller")
            kind = own.get("kind") if isinstance(own, dict) else None
            if kind in kinds:
                controllers = (kind,)
            else:
                r.add_issue(
                    "controllers",
                    f"is not given and the scenario's controller.kind {kind!r} is none of {list(kinds)}",
                )
    elif not (
        isinstance(controllers_raw, list) and controllers_raw and all(isinstance(c, str) for c in controllers_raw)
    ):
        r.add_issue(
            "controllers", f"must be a non-empty list of controller kinds {list(kinds)}, got {controllers_raw!r}"
        )
    else:
        bad = [c for c in controllers_raw if c not in kinds]
        if bad:
            r.add_issue("controllers", f"unknown kinds {bad}; choose from {list(kinds)}")
        elif len(set(controllers_raw)) != len(controllers_raw):
            r.add_issue("controllers", f"lists a kind twice: {controllers_raw}")
        else:
            controllers = tuple(controllers_raw)
    duration = from_s = None
    if scen_table is not None:
        files = controller_files or {}
        missing = sorted(set(files) - set(controllers))
        if missing and controllers:
            flown = list(controllers)
            r.add_issue(None, f"--controller files of kinds {missing} the sweep does not fly (controllers = {flown})")
        for kind in controllers:
            t = with_controller_file(scen_table, files[kind]) if kind in files else with_controller(scen_table, kind)
            try:
                scen = scenario_from_table(t, base_dir=path.parent, source=f"{path} ({kind})")
            except ScenarioError as exc:
                issues.extend(ValidationIssue(f"scenario ({kind}): {i.path}", i.message) for i in exc.issues)
                continue
            scenarios[kind] = scen
            duration, from_s = scen.sim.duration_s, scen.metrics_from_s
    metrics = _read_metrics(r.table("metrics"), from_s, duration)
    if metrics is not None and any(scen.trajectory is not None for scen in scenarios.values()):
        metrics = dataclasses.replace(metrics, position=True)  # the position channels and touchdowns
    if metrics is not None and metrics.signals and scenarios:
        known = set()
        for scen in scenarios.values():
            known.update(build_controller(scen).signal_names)
        for name, (sig, _) in metrics.signals.items():
            if sig not in known:
                r.add_issue(
                    f"metrics.signals.{name}.signal",
                    f"no controller of this sweep has a signal {sig!r}; they have {sorted(known)}",
                )
    uncertain = _read_uncertain(r.table("uncertain", required=True))
    if uncertain and scenarios:
        for u in uncertain:
            idle = [k for k, scen in scenarios.items() if not _scales_something(u.name, scen)]
            if idle:
                issues.append(
                    ValidationIssue(
                        f"uncertain.{u.name}", f"has nothing to scale in the scenario ({UNCERTAIN[u.name]})"
                    )
                )
    success: dict[str, float] = {}
    s = r.table("success")
    valid_cols = set(metric_columns(metrics)) if metrics is not None else set()
    for key in s.keys():
        v = s.number(key)
        if v is None:
            continue
        if metrics is not None and key not in valid_cols:
            s.add_issue(key, f"is not a metric column; columns are {sorted(valid_cols)}")
            continue
        if v < 0.0 and (key.endswith(_NONNEGATIVE_SUFFIXES) or key.startswith("recovery.")):
            s.add_issue(key, f"must be >= 0 (the metric is never negative, so no run could succeed), got {v:g}")
            continue
        success[key] = float(v)
    s.finish()
    p = r.table("plots")
    plot_raw = p.raw("metrics")
    p.finish()
    plot_metrics: tuple[str, ...] = ()
    if plot_raw is not None:
        if not isinstance(plot_raw, list) or not all(isinstance(c, str) for c in plot_raw):
            r.add_issue("plots.metrics", f"must be a list of metric columns, got {plot_raw!r}")
        elif metrics is not None and (bad := [c for c in plot_raw if c not in valid_cols]):
            r.add_issue("plots.metrics", f"unknown metric columns {bad}")
        elif len(set(plot_raw)) < len(plot_raw):
            twice = sorted({c for c in plot_raw if plot_raw.count(c) > 1})
            r.add_issue("plots.metrics", f"names {twice} more than once; give each column once")
        else:
            plot_metrics = tuple(plot_raw)
    elif success:
        plot_metrics = tuple(success)
    if r.has("tune"):
        r.skip("tune")  # how `tricopter tune` searches: read (and checked) by tricopter.tune.settings
    r.finish()
    if issues:
        raise ScenarioError(issues, source=source)
    table = copy.deepcopy(table)
    table["n_runs"] = n_runs  # as flown (an override replaces the file's)
    return SweepSpec(
        scenarios=scenarios,
        n_runs=n_runs,
        seed=seed,
        chunk_size=chunk,
        uncertain=uncertain,
        metrics=metrics,
        success=success,
        plot_metrics=plot_metrics or tuple(metric_columns(metrics)[:4]),
        table=table,
        source=source,
    )


def load_sweep(
    path: str | Path,
    overrides: dict[str, tuple[str, Any]] | None = None,
    controller_files: dict[str, dict[str, Any]] | None = None,
) -> SweepSpec:
    """Read and validate a sweep file (``overrides`` and ``controller_files`` as in
    :func:`sweep_from_table`)."""
    path = Path(path)
    return sweep_from_table(
        read_toml(path), base_dir=path.parent, source=str(path), overrides=overrides, controller_files=controller_files
    )
