"""``tricopter sweep``: Monte Carlo robustness studies over a scenario's uncertain quantities.

A sweep file (TOML) names a scenario, the controllers to compare, the number of runs, a seed, the
uncertain factors (:data:`tricopter.fast.batch.UNCERTAIN`) with their distributions, the online
metrics (windows, events, recovery bands, signals) and the success bounds. Runs are flown in
chunks on the compiled path, here (threads) or on a Dask cluster (``scheduler``); every finished
chunk is written at once to ``DIR/chunks/``, so an interrupted sweep resumes where it stopped:
finished chunks are read back, never run twice, none lost. Run ``i`` depends only on
``(seed, i)``, so the rows do not depend on the chunking, the worker count or the machine.

Outputs: ``runs.parquet`` (one row per controller and run: sampled factors, seed, termination,
metrics, success), ``summary.json`` / ``summary.md`` (success rate and percentiles per
controller), ``metrics.png`` (metric distributions) and ``failure_<controller>.png`` (success and
failure over every pair of sampled factors).

See ``docs/fast.md`` for the file format.
"""

from __future__ import annotations

import copy
import dataclasses
import hashlib
import json
import math
import os
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from . import __version__
from ._schema import TableReader
from .analysis.metrics import CHANNELS
from .errors import ScenarioError, TricopterError, ValidationIssue
from .fast.batch import DISTRIBUTIONS, UNCERTAIN, Uncertain, sample_runs, simulate_batch
from .fast.online_metrics import MetricSpec, metric_columns
from .params import read_toml
from .sim.scenario import CONTROLLER_KINDS, build_controller, scenario_from_table, with_controller

__all__ = ["SweepSpec", "load_sweep", "run_chunk", "run_sweep", "summarize"]

RUNS_FILE = "runs.parquet"
SUMMARY_JSON = "summary.json"
SUMMARY_MD = "summary.md"
MANIFEST = "sweep.json"
PERCENTILES = (5, 50, 95)
_BAND_KEYS = tuple(CHANNELS)
_NOT_HASHED = ("table", "source", "reference")


@dataclass(frozen=True)
class SweepSpec:
    """A validated sweep file.

    Attributes
    ----------
    scenarios : dict of str to Scenario
        Controller kind -> the scenario flown by it (compiled backend).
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
        the package (:data:`tricopter.fast.CODE_HASH`). A resume must match it."""
        from .fast import CODE_HASH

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


def _read_metrics(r: TableReader, from_s: float | None, duration: float | None) -> MetricSpec | None:
    ok = True
    windows: dict[str, tuple[float, float]] = {}
    w = r.table("windows")
    for name in w.keys():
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
    hold = r.number("hold_s", 2.0, gt=0.0)
    signals: dict[str, tuple[str, float]] = {}
    s = r.table("signals")
    for name in s.keys():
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
        if dist == "normal":
            mean, std = sub.number("mean", gt=0.0), sub.number("std", gt=0.0)
            low = high = math.nan
        else:
            low, high = sub.number("low", gt=0.0), sub.number("high", gt=0.0)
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


def sweep_from_table(table: dict[str, Any], *, base_dir: str | Path = ".", source: str = "") -> SweepSpec:
    """Validate a parsed sweep file; raises ScenarioError listing every problem."""
    issues: list[ValidationIssue] = []
    base = Path(base_dir)
    r = TableReader(table, "", issues)
    r.string("description", "")
    scenario_file = r.string("scenario")
    kinds = tuple(sorted(CONTROLLER_KINDS))
    controllers_raw = r.raw("controllers")
    n_runs = r.integer("n_runs", ge=1, le=10_000_000)
    seed = r.integer("seed", 0, ge=0)
    chunk = r.integer("chunk_size", 50, ge=1, le=100_000)
    scenarios: dict[str, Any] = {}
    scen_table = None
    if scenario_file is not None:
        path = (base / scenario_file).resolve()
        if not path.is_file():
            r.add_issue("scenario", f"file not found: {path}")
        else:
            scen_table = read_toml(path)
    controllers: tuple[str, ...] = ()
    if controllers_raw is None:
        if scen_table is not None:
            controllers = (str(scen_table.get("controller", {}).get("kind")),)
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
        for kind in controllers:
            t = with_controller(scen_table, kind)
            t = {**t, "backend": "numba"}
            try:
                scen = scenario_from_table(t, base_dir=path.parent, source=f"{scenario_file} ({kind})")
            except ScenarioError as exc:
                issues.extend(ValidationIssue(f"scenario ({kind}): {i.path}", i.message) for i in exc.issues)
                continue
            scenarios[kind] = scen
            duration, from_s = scen.sim.duration_s, scen.metrics_from_s
    metrics = _read_metrics(r.table("metrics"), from_s, duration)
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
        else:
            plot_metrics = tuple(plot_raw)
    elif success:
        plot_metrics = tuple(success)
    r.finish()
    if issues:
        raise ScenarioError(issues, source=source)
    return SweepSpec(
        scenarios=scenarios,
        n_runs=n_runs,
        seed=seed,
        chunk_size=chunk,
        uncertain=uncertain,
        metrics=metrics,
        success=success,
        plot_metrics=plot_metrics or tuple(metric_columns(metrics)[:4]),
        table=copy.deepcopy(table),
        source=source,
    )


def load_sweep(path: str | Path) -> SweepSpec:
    """Read and validate a sweep file."""
    path = Path(path)
    return sweep_from_table(read_toml(path), base_dir=path.parent, source=str(path))


def run_chunk(scenario, uncertain, metrics, seed: int, start: int, stop: int, workers: int = 1) -> pd.DataFrame:
    """Rows of runs ``start .. stop - 1`` (the unit of work sent to a Dask worker)."""
    runs = sample_runs(uncertain, seed, range(start, stop))
    return simulate_batch(scenario, runs, metric_spec=metrics, workers=workers).rows


def _remote_chunk(scenario, uncertain, metrics, seed: int, start: int, stop: int) -> tuple[str, pd.DataFrame]:
    """:func:`run_chunk` on a Dask worker (one thread), with the worker's source hash."""
    from .fast import CODE_HASH

    return CODE_HASH, run_chunk(scenario, uncertain, metrics, seed, start, stop, 1)


def _chunk_path(out: Path, kind: str, start: int, stop: int) -> Path:
    return out / "chunks" / kind / f"{start:08d}-{stop:08d}.parquet"


def _finished(out: Path, kind: str) -> list[tuple[int, int, Path]]:
    """Finished chunk files of ``kind`` as ``(start, stop, path)``, sorted."""
    found = []
    for p in (out / "chunks" / kind).glob("*.parquet"):
        try:
            a, b = (int(v) for v in p.stem.split("-"))
        except ValueError:
            continue
        found.append((a, b, p))
    return sorted(found)


def _plan(out: Path, spec: SweepSpec) -> list[tuple[str, int, int]]:
    """Chunks (``chunk_size`` runs at most) covering every run of ``spec`` that no finished file
    holds: an extended sweep flies only its new runs, an interrupted one only the missing chunks."""
    todo = []
    for kind in spec.controllers:
        gaps, pos = [], 0
        for a, b, _ in _finished(out, kind):
            if a > pos:
                gaps.append((pos, min(a, spec.n_runs)))
            pos = max(pos, b)
        gaps.append((pos, spec.n_runs))
        for a, b in gaps:
            for start in range(a, b, spec.chunk_size):
                todo.append((kind, start, min(b, start + spec.chunk_size)))
    return todo


def _write_atomic(df: pd.DataFrame, path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    df.to_parquet(tmp, index=False)
    os.replace(tmp, path)


def _check_manifest(out: Path, spec: SweepSpec, restart: bool) -> None:
    manifest = out / MANIFEST
    fp = spec.fingerprint()
    if manifest.is_file() and not restart:
        old = json.loads(manifest.read_text())
        if old.get("fingerprint") != fp:
            raise ScenarioError(
                [
                    ValidationIssue(
                        "--out",
                        f"{out} holds a different sweep ({old.get('source')}); "
                        "choose another directory or pass --restart to discard it",
                    )
                ]
            )
    if restart and (out / "chunks").is_dir():
        for f in (out / "chunks").rglob("*.parquet"):
            f.unlink()
    out.mkdir(parents=True, exist_ok=True)
    manifest.write_text(
        json.dumps(
            {"fingerprint": fp, "source": spec.source, "version": __version__, "sweep": spec.table},
            indent=2,
            default=str,
        )
        + "\n"
    )


def _progress(total: int, label: str) -> Callable[[int], None]:
    if sys.stderr.isatty():
        from tqdm import tqdm

        bar = tqdm(total=total, unit="run", desc=label, file=sys.stderr, mininterval=0.5)

        def update(done: int) -> None:
            bar.n = done
            bar.refresh()
            if done >= total:
                bar.close()

        return update
    from .sim.progress import percent_lines

    lines = percent_lines(label)
    return lambda done: lines(done / total)


def run_sweep(
    spec: SweepSpec,
    out_dir: str | Path,
    *,
    scheduler: str | None = None,
    workers: int | None = None,
    restart: bool = False,
    show_progress: bool = True,
    max_chunks: int | None = None,
) -> dict[str, Any]:
    """Run (or resume) a sweep; writes every output and returns the summary.

    Parameters
    ----------
    spec : SweepSpec
    out_dir : path
        Where the outputs and finished chunks go (created).
    scheduler : str, optional
        ``tcp://HOST:PORT`` of a Dask scheduler; chunks go to its workers (which need tricopter
        installed). Default: this machine, ``workers`` threads.
    restart : bool
        Discard finished chunks of an earlier run in ``out_dir``.
    workers : int, optional
        Threads on this machine (default: all cores).
    show_progress : bool
        A progress bar (terminal) or 10 % lines.
    max_chunks : int, optional
        Stop after this many new chunks (for tests of resuming; the outputs are then partial).
    """
    out = Path(out_dir)
    _check_manifest(out, spec, restart)
    todo = _plan(out, spec)
    total = spec.n_runs * len(spec.controllers)
    done = total - sum(stop - start for _, start, stop in todo)
    report = _progress(total, f"sweep {Path(spec.source).stem}") if show_progress else (lambda n: None)
    report(done)
    if max_chunks is not None:
        todo = todo[:max_chunks]
    t0 = time.perf_counter()

    def finished(kind: str, start: int, stop: int, rows: pd.DataFrame) -> None:
        nonlocal done
        rows.insert(0, "controller", kind)
        _write_atomic(rows, _chunk_path(out, kind, start, stop))
        done += stop - start
        report(done)

    if scheduler:
        from distributed import Client, as_completed

        from .fast import CODE_HASH

        try:
            client = Client(scheduler, timeout="30s")
        except (OSError, TimeoutError) as exc:
            raise TricopterError(f"--scheduler {scheduler}: cannot reach the Dask scheduler ({exc})") from None
        with client:
            futures = {}
            for kind, start, stop in todo:
                args = (spec.scenarios[kind], spec.uncertain, spec.metrics, spec.seed, start, stop)
                futures[client.submit(_remote_chunk, *args, pure=False)] = (kind, start, stop)
            for fut in as_completed(futures):
                code, rows = fut.result()
                if code != CODE_HASH:
                    raise TricopterError(
                        f"a Dask worker runs other tricopter code (source hash {code}, here {CODE_HASH}); "
                        "install the same version on every worker"
                    )
                finished(*futures[fut], rows)
    else:
        threads = workers or os.cpu_count() or 1
        for kind, start, stop in todo:
            args = (spec.scenarios[kind], spec.uncertain, spec.metrics, spec.seed, start, stop)
            finished(kind, start, stop, run_chunk(*args, threads))
    wall = time.perf_counter() - t0
    rows = collect_rows(out, spec)
    complete = len(rows) == total
    rows = _with_success(rows, spec)
    rows.to_parquet(out / RUNS_FILE, index=False)
    summary = summarize(rows, spec)
    summary["complete"] = complete
    summary["runs_done"] = len(rows)
    summary["runs_total"] = int(total)
    summary["wall_s_this_session"] = round(wall, 3)
    (out / SUMMARY_JSON).write_text(json.dumps(_jsonable(summary), indent=2, allow_nan=False) + "\n")
    (out / SUMMARY_MD).write_text(summary_markdown(summary, spec))
    if len(rows):
        from .analysis.sweep_plots import save_sweep_figures

        save_sweep_figures(rows, spec, out)
    return summary


def collect_rows(out: Path, spec: SweepSpec) -> pd.DataFrame:
    """The finished rows of ``spec`` (runs below ``n_runs``), ordered by controller (as in the
    file) and run."""
    frames = []
    for kind in spec.controllers:
        for a, _, p in _finished(out, kind):
            if a < spec.n_runs:
                df = pd.read_parquet(p)
                frames.append(df[df["run"] < spec.n_runs])
    if not frames:
        return pd.DataFrame()
    rows = pd.concat(frames, ignore_index=True).drop_duplicates(["controller", "run"])
    order = {k: i for i, k in enumerate(spec.controllers)}
    rows = rows.assign(_order=rows["controller"].map(order)).sort_values(["_order", "run"], kind="stable")
    return rows.drop(columns="_order").reset_index(drop=True)


def _with_success(rows: pd.DataFrame, spec: SweepSpec) -> pd.DataFrame:
    if rows.empty:
        return rows
    ok = rows["termination"] == "completed"
    for col, bound in spec.success.items():
        ok &= rows[col].fillna(np.inf) <= bound
    return rows.assign(success=ok)


def summarize(rows: pd.DataFrame, spec: SweepSpec) -> dict[str, Any]:
    """Success rate, termination counts and percentiles of every metric, per controller."""
    out: dict[str, Any] = {
        "source": spec.source,
        "n_runs": spec.n_runs,
        "seed": spec.seed,
        "uncertain": {
            u.name: {k: v for k, v in vars(u).items() if k != "name" and not _isnan(v)} for u in spec.uncertain
        },
        "success_bounds": spec.success,
        "controllers": {},
    }
    cols = metric_columns(spec.metrics)
    for kind in spec.controllers:
        sub = rows[rows["controller"] == kind] if len(rows) else rows
        if sub.empty:
            continue
        per: dict[str, Any] = {
            "runs": len(sub),
            "success_rate": float(sub["success"].mean()),
            "terminations": {str(k): int(v) for k, v in sub["termination"].value_counts().items()},
            "metrics": {},
        }
        for col in cols:
            vals = sub[col].to_numpy(dtype=float)
            vals = vals[np.isfinite(vals)]
            entry: dict[str, Any] = {"n": int(vals.size)}
            if vals.size:
                for q in PERCENTILES:
                    entry[f"p{q}"] = float(np.percentile(vals, q))
                entry["max"] = float(vals.max())
            per["metrics"][col] = entry
        out["controllers"][kind] = per
    return out


def _isnan(v: Any) -> bool:
    return isinstance(v, float) and math.isnan(v)


def summary_markdown(summary: dict[str, Any], spec: SweepSpec) -> str:
    """``summary.md``: success rates and the percentiles of the success metrics."""
    lines = [f"# Sweep {Path(spec.source).name}", ""]
    lines.append(
        f"{summary['runs_done']} of {summary['runs_total']} runs done"
        + ("" if summary["complete"] else " (incomplete: run the same command again to resume)")
    )
    lines += ["", "Uncertain factors (on the true vehicle, sensors and disturbances):", ""]
    for name, d in summary["uncertain"].items():
        lines.append(
            f"- `{name}`: " + ", ".join(f"{k} {v:g}" if isinstance(v, float) else f"{k} {v}" for k, v in d.items())
        )
    lines += ["", "| controller | runs | success | terminations |", "|---|---|---|---|"]
    for kind, per in summary["controllers"].items():
        terms = ", ".join(f"{k} {v}" for k, v in per["terminations"].items())
        lines.append(f"| {kind} | {per['runs']} | {100 * per['success_rate']:.1f} % | {terms} |")
    shown = list(spec.plot_metrics)
    for col in spec.success:
        if col not in shown:
            shown.append(col)
    lines += ["", "Percentiles (p5 / p50 / p95 / max):", ""]
    header = "| metric | bound | " + " | ".join(summary["controllers"]) + " |"
    lines += [header, "|---|---|" + "---|" * len(summary["controllers"])]
    for col in shown:
        cells = []
        for per in summary["controllers"].values():
            e = per["metrics"].get(col, {})
            cells.append(" / ".join(f"{e[k]:.3g}" for k in ("p5", "p50", "p95", "max")) if "p50" in e else "-")
        bound = spec.success.get(col)
        lines.append(f"| `{col}` | {'' if bound is None else f'{bound:g}'} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _jsonable(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    if isinstance(value, float | np.floating):
        return float(value) if math.isfinite(value) else None
    if isinstance(value, np.integer):
        return int(value)
    return value
