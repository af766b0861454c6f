"""``tricopter sweep``: Monte Carlo robustness studies over a scenario's uncertain quantities.

A sweep file names a scenario, the controllers to compare, the number of runs, a seed, the
uncertain factors and their distributions, the online metrics and the success bounds
(:mod:`~tricopter.sweep.spec`). Runs are flown in chunks on the compiled path, here (threads, one
core each) or on a Dask cluster (:mod:`~tricopter.sweep.runner`); every finished chunk is written
at once and checked on every start (:mod:`~tricopter.sweep.store`), so an interrupted sweep
resumes where it stopped: finished chunks are read back, never run twice, none lost, a damaged one
flown again. Run ``i`` depends only on ``(seed, i)``.

Outputs (:mod:`~tricopter.sweep.summary`): ``runs.parquet`` (one row per controller and run:
sampled factors, seed, termination, metrics, success), ``summary.json`` / ``summary.md`` (success
rate and percentiles per controller), ``metrics.png`` and ``failure_<controller>.png``.

See ``docs/simulation.md`` for the file format.
"""

from .runner import RUNS_FILE, SUMMARY_JSON, SUMMARY_MD, connect_scheduler, run_chunk, run_sweep
from .spec import MAX_RUNS, SweepSpec, load_sweep, sweep_from_table
from .summary import collect_rows, summarize, summary_markdown

__all__ = [
    "MAX_RUNS",
    "RUNS_FILE",
    "SUMMARY_JSON",
    "SUMMARY_MD",
    "SweepSpec",
    "collect_rows",
    "connect_scheduler",
    "load_sweep",
    "run_chunk",
    "run_sweep",
    "summarize",
    "summary_markdown",
    "sweep_from_table",
]
