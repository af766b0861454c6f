"""``tricopter tune``: robust tuning of a controller kind's gains on the batch kernel.

- :mod:`tricopter.tune.settings`: the sweep file's ``[tune]`` table and the objective;
- :mod:`tricopter.tune.problem`: a trial's gains in the scenario, flown and scored;
- :mod:`tricopter.tune.study`: the Optuna study in SQLite, resumable, local or on Dask;
- :mod:`tricopter.tune.report`: ``tuned.toml``, ``report.md``, ``trials.parquet``, figures.
"""

__all__: list[str] = []
