"""Golden data: the runs, metrics and sweep rows recorded before issue 10 (``tests/golden/record.py``)
are reproduced to 1e-9 relative.

They were recorded when the readable and the compiled implementations still existed side by
side and agreed to ~1e-13, so they are what both computed: every controller on the golden
scenarios (test bed with the fan and a push; free flight with every wind model and smoothed
steps; a run that ends at the attitude limit), the full 200 s Jin & Xian experiment for
``adaptive_st`` and ``hinf``, the Yang et al. metrics, and the first runs of ``make demo``'s sweep.
"""

from __future__ import annotations

import copy
import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from tricopter.experiments import jin2017
from tricopter.outputs import jsonable
from tricopter.sim.run import run_scenario
from tricopter.sim.scenario import scenario_from_table

ROOT = Path(__file__).resolve().parents[1]
GOLDEN = ROOT / "tests" / "golden"
META = json.loads((GOLDEN / "runs.json").read_text())
ARRAYS = ("t_s", "state", "measurement", "reference", "command", "applied", "external", "signals")
RTOL = 1e-9
# The LQG design linearizes the plant numerically; the single plant multiplies by the reciprocal of
# the motor lag where the recorded (readable) plant divided by it, which moves the linearized lag
# by 1 ulp, and python-control's dlqr turns that into ~1e-9 in the gains (its own accuracy is
# ~1e-8): the recorded LQG runs are reproduced to 1e-8, every other case to 1e-9.
RTOL_OF = {"short_lqg": 1e-8, "free_lqg": 1e-8}
# The H-infinity and LQG gains come from LAPACK (slycot's and SciPy's Riccati solvers), and OpenBLAS
# picks its kernels by CPU: on an AMD EPYC (Zen kernels) the designs differ from the recorded
# (Intel) ones in their last bits, which the 200 s H-infinity run grows to 2e-6 (LQG 4e-8, the
# sweep rows 8e-8); with OPENBLAS_CORETYPE=Haswell the same machine reproduces them to 1e-9. The
# designed kinds are held to 1e-5 (a changed equation moves them by far more), every other to 1e-9.
DESIGN_RTOL = 1e-5
DESIGNED = ("hinf", "lqg")


def _rtol(name: str) -> float:
    return DESIGN_RTOL if any(kind in name for kind in DESIGNED) else RTOL_OF.get(name, RTOL)


@pytest.fixture(scope="module")
def stored():
    with np.load(GOLDEN / "runs.npz") as data:
        return {k: data[k] for k in data.files}


def _close(a: np.ndarray, b: np.ndarray, what: str, rtol: float = RTOL) -> None:
    """Equal to ``rtol`` relative to each column's magnitude over the run."""
    assert a.shape == b.shape, what
    if a.size == 0:
        return
    scale = np.maximum(np.abs(b).max(axis=0), 1e-12 * max(1.0, float(np.abs(b).max())))
    err = float((np.abs(a - b) / scale).max())
    assert err <= rtol, f"{what}: worst relative difference {err:.3e}"


@pytest.mark.parametrize("name", sorted(META))
def test_golden_run_is_reproduced(stored, name):
    case = META[name]
    # the tables were recorded with the backend key of the time, which issue 10 removed
    table = {k: v for k, v in copy.deepcopy(case["table"]).items() if k != "backend"}
    # recorded before the kinds had free-flight designs: every run flew the papers' design
    table["controller"]["design"] = "paper"
    scenario = scenario_from_table(table, base_dir=ROOT / "scenarios")
    result = run_scenario(scenario, seed=case["seed"])
    assert result.termination == case["termination"]
    assert result.t_end_s == pytest.approx(case["t_end_s"], rel=1e-12)
    assert list(result.signal_names) == case["signal_names"]
    assert result.t_s.size == case["n_rows"]
    rows = stored[f"{name}/rows"]
    for a in ARRAYS:
        _close(getattr(result, a)[rows], stored[f"{name}/{a}"], f"{name} {a}", _rtol(name))
    if "experiment_metrics" in case:
        _same_numbers(jsonable(jin2017.experiment_metrics(result)), case["experiment_metrics"], name, _rtol(name))


def _same_numbers(got, want, where: str, rtol: float = RTOL) -> None:
    if isinstance(want, dict):
        assert set(got) == set(want), where
        for k in want:
            _same_numbers(got[k], want[k], f"{where}.{k}", rtol)
    elif isinstance(want, list):
        assert len(got) == len(want), where
        for i, (g, w) in enumerate(zip(got, want, strict=True)):
            _same_numbers(g, w, f"{where}[{i}]", rtol)
    elif isinstance(want, float) and isinstance(got, (int, float)):
        assert got == pytest.approx(want, rel=rtol, abs=1e-12), where
    else:
        assert got == want, where


def test_yang2013_metrics_are_reproduced(tmp_path):
    from tricopter.experiments import yang2013

    got = yang2013.run_reproduction(tmp_path, figures=False)
    want = json.loads((GOLDEN / "yang2013_metrics.json").read_text())
    got, want = dict(got), dict(want)
    got.pop("figures"), want.pop("figures")
    _same_numbers(json.loads(json.dumps(jsonable(got))), want, "yang2013")


@pytest.mark.parametrize("kind", jin2017.CONTROLLERS)
def test_demo_sweep_rows_are_reproduced(kind):
    from tricopter.sweep import load_sweep, run_chunk

    spec = load_sweep(ROOT / "sweeps" / "jin2017_robustness.toml")
    want = pd.read_parquet(GOLDEN / "demo_sweep_runs.parquet")
    want = want[(want["controller"] == kind) & (want["run"] < 8)].reset_index(drop=True)
    got = run_chunk(spec.scenarios[kind], spec.uncertain, spec.metrics, spec.seed, 0, 8)
    assert got["run"].tolist() == want["run"].tolist()
    assert got["termination"].tolist() == want["termination"].tolist()
    for col in got.columns:
        if col in ("termination", "error") or col not in want.columns:
            continue
        for g, w in zip(got[col].to_numpy(float), want[col].to_numpy(float), strict=True):
            assert (math.isnan(g) and math.isnan(w)) or g == pytest.approx(w, rel=_rtol(kind), abs=1e-12), (col, g, w)
