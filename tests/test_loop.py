"""The simulation loop: chunks, strides, seeds, online metrics, and a Python controller through the
protocol loop flying exactly as the compiled loop does."""

from __future__ import annotations

import math

import numpy as np
import pytest

from helpers import ARRAYS, BASE, KINDS, free_flight_table, short_table
from tricopter.control.base import CompiledController
from tricopter.sim.online_metrics import MetricSpec, fold_sample_into, metrics_from_result, metrics_record
from tricopter.sim.run import build_controller, run_scenario
from tricopter.sim.scenario import scenario_from_table


def _same(a, b) -> None:
    assert a.termination == b.termination and a.t_end_s == b.t_end_s
    for name in ARRAYS:
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)


class PlainPython:
    """A controller that is not a compiled kind: the protocol's four members, delegating to a
    compiled one (so the two loops can be compared number for number)."""

    def __init__(self, inner: CompiledController):
        self.inner = inner
        self.rate_hz = inner.rate_hz
        self.signal_names = inner.signal_names
        self.calls = 0

    def reset(self, rng: np.random.Generator) -> None:
        self.inner.reset(rng)

    def update(self, t_s: float, y: np.ndarray, ref: np.ndarray) -> np.ndarray:
        self.calls += 1
        return self.inner.update(t_s, y, ref)

    def signals(self) -> np.ndarray:
        return self.inner.signals()


@pytest.mark.parametrize("kind", KINDS)
def test_a_python_controller_flies_exactly_as_the_compiled_loop(kind):
    s = scenario_from_table(free_flight_table(kind), base_dir=BASE)
    compiled = run_scenario(s, seed=11)
    wrapper = PlainPython(build_controller(s))
    python = run_scenario(s, seed=11, controller=wrapper)
    assert wrapper.calls == compiled.t_s.size - 1  # once per control period
    _same(python, compiled)


def test_same_seed_same_run_other_seed_differs():
    s = scenario_from_table(short_table("adaptive_st", 1.0), base_dir=BASE)
    r1, r2, r3 = run_scenario(s, seed=5), run_scenario(s, seed=5), run_scenario(s, seed=6)
    _same(r1, r2)
    assert not np.allclose(r1.measurement, r3.measurement)


def test_chunked_progress_equals_one_call():
    s = scenario_from_table(short_table("adaptive_st", 2.0), base_dir=BASE)
    calls = []
    chunked = run_scenario(s, progress=calls.append)
    whole = run_scenario(s)
    assert len(calls) >= 50 and calls[-1] == 1.0 and calls == sorted(calls)
    _same(chunked, whole)


def test_stride_keeps_every_kth_row_and_the_final_one():
    s = scenario_from_table(short_table("pid", 1.0), base_dir=BASE)
    full, dec = run_scenario(s, seed=3), run_scenario(s, seed=3, stride=7)
    assert dec.t_s.size == (500 - 1) // 7 + 2
    np.testing.assert_array_equal(dec.state[:-1], full.state[:-1:7])
    np.testing.assert_array_equal(dec.state[-1], full.state[-1])
    assert dec.t_s[-1] == full.t_s[-1] == 1.0


def test_online_metrics_equal_offline_metrics():
    spec = MetricSpec(
        windows={"early": (0.5, 1.0), "fan": (1.0, 2.0), "push": (2.5, 4.0), "late": (3.5, math.inf)},
        events={"push": 2.5, "push2": 3.0},
        bands=(0.5, 0.5, 1.0, 0.01),
        hold_s=0.3,
        signals={"b20": ("b_hat_N_per_kradps2", 2.0), "b_end": ("b_hat_N_per_kradps2", 3.999)},
    )
    s = scenario_from_table(short_table("adaptive_st"), base_dir=BASE)
    r = run_scenario(s, metric_spec=spec)
    online = r.metrics["online"]
    offline = metrics_from_result(r, spec)
    assert online.keys() == offline.keys()
    recovered = [k for k, v in online.items() if k.startswith("recovery.") and np.isfinite(v)]
    assert recovered and len(recovered) < 8  # some channels recover in the record, some never do
    for k in online:
        assert online[k] == pytest.approx(offline[k], rel=1e-12, abs=1e-15, nan_ok=True), k


def test_a_metrics_record_with_nothing_to_measure_folds_nothing():
    """The RL environments' episodes keep no metrics: their record folds nothing and leaves the
    Euler memo alone, while the default record (one window) counts the sample and a record of
    one event and no window follows the recovery."""
    x = np.zeros(17)
    x[6] = 1.0
    y, ref, sig = np.zeros(12), np.zeros(4), np.zeros(0)
    for spec in (MetricSpec(windows={}), MetricSpec(), MetricSpec(windows={}, events={"push": 0.5})):
        m, memo = metrics_record(spec, ()), np.full(7, 5.0)
        before = m.copy()
        fold_sample_into(m, 1.0, x, y, ref, sig, np.zeros(3), memo)
        if spec.windows:
            assert m.window[0, 0].n == 1.0 and memo[0] == 1.0
        elif spec.events:
            assert m.recovery[0, 0].candidate_s == 1.0 and memo[0] == 1.0
        else:
            assert m.tobytes() == before.tobytes() and (memo == 5.0).all()


def test_metric_signal_unknown_to_controller_is_an_error():
    s = scenario_from_table(short_table("pid", 1.0), base_dir=BASE)
    with pytest.raises(ValueError, match="no signal 'b_hat_N_per_kradps2'"):
        run_scenario(s, metric_spec=MetricSpec(signals={"b": ("b_hat_N_per_kradps2", 0.5)}))


def test_the_backend_key_says_what_replaced_it():
    from tricopter.errors import ScenarioError

    for value in ("python", "numba"):
        t = {**short_table("pid", 1.0), "backend": value}
        with pytest.raises(ScenarioError, match="replaced by one compiled implementation"):
            scenario_from_table(t, base_dir=BASE)


def test_lazy_module_loads_once_under_threads():
    import threading

    from tricopter._lazy import lazy_import

    mod = lazy_import("json")
    seen = []
    threads = [threading.Thread(target=lambda: seen.append(mod.dumps)) for _ in range(8)]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    assert len(seen) == 8 and len({id(f) for f in seen}) == 1
    with pytest.raises(ModuleNotFoundError):
        lazy_import("no_such_module_here")


def test_no_record_field_hides_behind_a_numpy_attribute():
    """Fields read by name as attributes: in Python (``NUMBA_DISABLE_JIT=1``) a field called, say,
    ``sum`` would be ``numpy.record.sum``, the method, so no record may have one."""
    import importlib
    import pkgutil

    import tricopter

    taken = set(dir(np.record))
    clashes = []

    def walk(dt: np.dtype, where: str) -> None:
        if dt.subdtype is not None:
            walk(dt.subdtype[0], where)
        for name in dt.names or ():
            if name in taken:
                clashes.append(f"{where}.{name}")
            walk(dt.fields[name][0], f"{where}.{name}")

    from helpers import optional_missing

    for info in pkgutil.walk_packages(tricopter.__path__, prefix="tricopter."):
        if info.name.endswith("__main__") or optional_missing(info.name):  # the command line; an extra not here
            continue
        for key, value in vars(importlib.import_module(info.name)).items():
            if isinstance(value, np.dtype) and value.names:
                walk(value, f"{info.name}.{key}")
    assert not clashes, clashes
