"""A user's own controllers: a plain Python object flies without numba, and the same controller
written once as a compiled kind flies in single runs, batches and sweeps after one registration
(``docs/controllers.md``, ``docs/examples/``)."""

from __future__ import annotations

import dataclasses
import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

from tricopter.control.registry import CONTROLLER_KINDS
from tricopter.sim.batch import Uncertain, apply_factors, sample_runs, simulate_batch
from tricopter.sim.online_metrics import MetricSpec
from tricopter.sim.run import build_controller, run_scenario
from tricopter.sim.scenario import load_scenario, scenario_from_table

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "docs" / "examples"


def _example(name: str):
    spec = importlib.util.spec_from_file_location(name, EXAMPLES / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


python_controller = _example("python_controller")
pd_kind = _example("pd_kind")


@pytest.fixture(scope="module")
def hover():
    s = load_scenario(ROOT / "scenarios" / "hover_pid.toml")
    return dataclasses.replace(s, sim=dataclasses.replace(s.sim, duration_s=6.0))


def test_a_plain_python_controller_holds_hover(hover):
    ctrl = python_controller.AttitudePD(hover.controller_model, hover.sim.control_rate_hz)
    r = run_scenario(hover, controller=ctrl)
    assert r.completed
    after = r.t_s >= 3.0
    assert np.abs(np.degrees(r.euler_rad[after, :2])).max() < 2.0  # from (5, -4) deg to level
    assert np.abs(r.state[after, 2] - 1.0).max() < 0.05  # from 0.7 m to 1 m
    assert r.signal_names == ctrl.signal_names and np.abs(r.signals[-1]).max() > 0.0


@pytest.fixture
def registered(monkeypatch):
    monkeypatch.setitem(CONTROLLER_KINDS, "pd", pd_kind.PD_KIND)


def test_the_compiled_kind_equals_the_python_controller(hover, registered):
    table = {**hover.table, "controller": {"kind": "pd", "gains": {"wn_radps": 12.0, "zeta": 0.9}}}
    table["controller"]["model"] = hover.table["controller"]["model"]
    s = dataclasses.replace(scenario_from_table(table, base_dir=ROOT / "scenarios"), sim=hover.sim)
    compiled = run_scenario(s)
    assert isinstance(build_controller(s), pd_kind.PD)
    python = run_scenario(s, controller=python_controller.AttitudePD(s.controller_model, s.sim.control_rate_hz))
    assert compiled.termination == python.termination == "completed"
    np.testing.assert_allclose(compiled.state, python.state, rtol=0, atol=1e-12)
    np.testing.assert_allclose(compiled.signals, python.signals, rtol=1e-12, atol=1e-12)


def test_a_bad_gain_names_the_key(hover, registered):
    from tricopter.errors import ScenarioError

    table = {**hover.table, "controller": {"kind": "pd", "gains": {"wn_radps": -1.0}}}
    with pytest.raises(ScenarioError, match=r"controller.gains.wn_radps must be > 0, got -1.0"):
        scenario_from_table(table, base_dir=ROOT / "scenarios")


def test_the_compiled_kind_flies_in_a_batch(hover, registered):
    table = {**hover.table, "controller": {"kind": "pd"}, "duration_s": 3.0}
    s = scenario_from_table(table, base_dir=ROOT / "scenarios")
    u = (Uncertain("mass", "uniform", low=0.9, high=1.1), Uncertain("thrust_coeff", "uniform", low=0.9, high=1.1))
    runs = sample_runs(u, 3, range(4))
    spec = MetricSpec(windows={"late": (2.0, 3.0)})
    rows = simulate_batch(s, runs, metric_spec=spec, workers=2).rows
    assert (rows["termination"] == "completed").all()
    rec = rows.iloc[2]
    single = run_scenario(
        apply_factors(s, {u_.name: rec[f"f_{u_.name}"] for u_ in u}), seed=int(rec["seed"]), metric_spec=spec
    )
    for k, v in single.metrics["online"].items():
        assert rec[k] == pytest.approx(v, rel=1e-9, abs=1e-12), k
