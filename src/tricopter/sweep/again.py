"""One run of a finished sweep flown again with its full trajectory: :func:`fly_again`
(``tricopter sweep-run DIR --controller KIND --run I --out RUN_DIR``).

The sweep is rebuilt from its ``sweep.json`` (the file as parsed; its scenario paths resolve from
the sweep file's directory), run ``I``'s factors and seed are drawn again exactly as the sweep drew
them (:func:`tricopter.sim.batch.sample_runs`: they depend only on the sweep's seed and ``I``) and
checked against its row of ``runs.parquet``, and the run is flown by the same compiled batch kernel
with every control period logged. Its metrics are the row's (compared, not assumed): a sweep's
failure can be looked at, plotted and replayed (``tricopter replay``).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from ..errors import ResultsError, ScenarioError
from ..sim.batch import sample_runs, simulate_batch
from ..sim.results import SimResult
from .runner import RUNS_FILE
from .spec import SweepSpec, sweep_from_table
from .store import MANIFEST

__all__ = ["fly_again", "load_finished_sweep"]


def load_finished_sweep(sweep_dir: str | Path) -> tuple[SweepSpec, pd.DataFrame]:
    """The sweep spec and rows of a finished sweep directory.

    Raises
    ------
    ResultsError
        No such directory, a file, no ``sweep.json`` / ``runs.parquet`` (an unfinished sweep), or
        damaged ones (not JSON, no sweep table, a sweep that cannot be rebuilt here, unreadable
        Parquet, columns missing or of the wrong type); the message names the file.
    """
    out = Path(sweep_dir)
    text = str(out)
    if "\x00" in text:
        raise ResultsError(f"cannot read {text!r}: it holds a NUL character, which no path may")
    try:
        if not out.exists():
            raise ResultsError(f"{out} does not exist (give the directory of a sweep: tricopter sweep --out DIR)")
        if not out.is_dir():
            raise ResultsError(f"{out} is a file, not a sweep's directory (tricopter sweep --out DIR)")
    except OSError as exc:  # a name too long, a symlink loop
        raise ResultsError(f"cannot read {text!r}: {exc.strerror or exc}") from None
    manifest, runs = out / MANIFEST, out / RUNS_FILE
    for f in (manifest, runs):
        if not f.is_file():
            hint = f"; it holds a run: tricopter replay {out}" if (out / "timeseries.parquet").is_file() else ""
            raise ResultsError(f"{out} is not a finished sweep: {f.name} is missing (run tricopter sweep first){hint}")
    try:
        content = json.loads(manifest.read_bytes().decode("utf-8"))
    except (OSError, ValueError, RecursionError) as exc:
        raise ResultsError(f"{manifest} is damaged ({type(exc).__name__}: {exc})") from None
    if not isinstance(content, dict):
        raise ResultsError(f"{manifest} is damaged: not a JSON object")
    table, source = content.get("sweep"), content.get("source")
    if not isinstance(table, dict):
        raise ResultsError(f"{manifest} is damaged: its 'sweep' must be the sweep's table, got {type(table).__name__}")
    if not isinstance(source, str):
        raise ResultsError(f"{manifest} is damaged: its 'source' must be the sweep file's path, got {source!r}")
    try:
        spec = sweep_from_table(table, base_dir=Path(source).parent, source=source)
    except (ScenarioError, ValueError) as exc:
        raise ResultsError(f"{manifest}: the sweep it names cannot be rebuilt here: {exc}") from None
    try:
        rows = pd.read_parquet(runs)
    except Exception as exc:  # pyarrow raises its own types for damaged files
        raise ResultsError(f"{runs} cannot be read ({type(exc).__name__}: {exc})") from None
    needed = ["controller", "run", "seed", *(f"f_{u.name}" for u in spec.uncertain)]
    missing = [c for c in needed if c not in rows.columns]
    if missing:
        raise ResultsError(f"{runs} is damaged: it lacks the columns {missing}")
    if not pd.api.types.is_integer_dtype(rows["run"]):
        raise ResultsError(f"{runs} is damaged: its run column holds {rows['run'].dtype}, not integers")
    return spec, rows


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, (float, np.floating)) or isinstance(b, (float, np.floating)):
        fa, fb = float(a), float(b)
        return (math.isnan(fa) and math.isnan(fb)) or fa == fb
    return a == b


def fly_again(sweep_dir: str | Path, controller: str, run: int) -> tuple[SimResult, dict, dict]:
    """Fly run ``run`` of controller ``controller`` of the sweep in ``sweep_dir`` again.

    Returns
    -------
    result : SimResult
        The whole trajectory, every control period, with the seed, the scenario and the metrics
        filled in (``metrics["sweep"]``: the row flown again; ``metrics["sweep_run"]``: where it
        came from and its factors, which a replay applies to the scenario's vehicle).
    saved, flown : dict
        The run's row of ``runs.parquet`` and the same columns of the run flown again.

    Raises
    ------
    ResultsError
        The directory is no finished sweep, lacks the run's row, or its row disagrees with the
        factors drawn again.
    ValueError
        An unknown controller or a run outside the sweep (the message names the choices or the
        range); said before anything is flown.
    """
    from .._version import __version__
    from ..analysis.metrics import tracking_metrics

    spec, rows = load_finished_sweep(sweep_dir)
    if controller not in spec.scenarios:
        raise ValueError(f"--controller = {controller!r} must be one of the sweep's {list(spec.controllers)}")
    if rows.empty:
        raise ResultsError(f"{sweep_dir}/{RUNS_FILE} holds no runs at all")
    top = int(rows["run"].max())  # every controller flies the same runs (--n-runs may have added some)
    if isinstance(run, bool) or not (isinstance(run, int) and 0 <= run <= top):
        raise ValueError(f"--run = {run!r} must be a run of the sweep: an integer in [0, {top}]")
    mine = rows[(rows["controller"] == controller) & (rows["run"] == run)]
    if mine.empty:
        raise ResultsError(
            f"{sweep_dir}/{RUNS_FILE} holds no row of {controller} run {run} (the sweep's runs are 0 to {top}): "
            "it is damaged; run the same tricopter sweep again to write it anew"
        )
    saved = mine.iloc[0].to_dict()
    sample = sample_runs(spec.uncertain, spec.seed, [run])
    for col in sample.columns:
        if not _same(sample[col].iloc[0], saved.get(col)):
            raise ResultsError(
                f"{sweep_dir}/{RUNS_FILE}: run {run}'s {col} is {saved.get(col)!r} but the sweep draws "
                f"{sample[col].iloc[0]!r}; the directory does not match its sweep.json"
            )
    scenario = spec.scenarios[controller]
    batch = simulate_batch(scenario, sample, metric_spec=spec.metrics, workers=1, stride=1)
    flown = batch.rows.iloc[0].to_dict()
    trajectory = batch.trajectories[run] if batch.trajectories else None
    if trajectory is None:
        raise ResultsError(f"run {run} of {controller} could not be flown: {flown.get('error')}")
    compared = [c for c in flown if c in saved]
    metrics = {
        "from_s": scenario.metrics_from_s,
        "tracking": tracking_metrics(trajectory, scenario.metrics_from_s),
        "sweep": {c: flown[c] for c in compared if c not in ("run", "seed")},
        "sweep_run": {
            "dir": str(sweep_dir), "controller": controller, "run": run,
            "factors": {c[2:]: float(flown[c]) for c in flown if c.startswith("f_")},
        },
    }  # fmt: skip
    result = trajectory.with_metadata(
        seed=int(flown["seed"]), scenario=scenario.table, metrics=metrics, version=__version__
    )
    return result, {c: saved[c] for c in compared}, {c: flown[c] for c in compared}


def differing(saved: dict, flown: dict) -> list[str]:
    """The columns where the run flown again differs from its saved row (NaN equals NaN)."""
    return [c for c, a in saved.items() if not _same(a, flown[c])]
