"""The compiled closed loop against the readable one: whole golden runs, chunking, strides, metrics."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest

from tricopter.errors import ScenarioError
from tricopter.experiments.jin2017 import _default_scenario_path, experiment_table, prune_after
from tricopter.fast.online_metrics import MetricSpec, metrics_from_result
from tricopter.sim.scenario import build_controller, run_scenario, scenario_from_table

KINDS = ("adaptive_st", "hinf", "pid", "lqg", "cascaded_pid")
ARRAYS = ("t_s", "state", "measurement", "reference", "command", "applied", "external", "signals")
BASE = _default_scenario_path().parent


def short_table(kind: str, duration_s: float = 4.0) -> dict:
    """The jin2017 experiment compressed into a few seconds: fan gusts at 1-2 s, a push at 2.5 s."""
    t = copy.deepcopy(experiment_table(kind))
    t["duration_s"] = duration_s
    t["metrics"] = {"from_s": 0.5}
    t["initial"]["position_m"] = [0.0, 0.0, 0.9]
    fan, push1, push2 = t["disturbances"]
    fan.update(start_s=1.0, end_s=2.0, ramp_s=0.2)
    push1.update(start_s=2.5, end_s=2.6)
    push2.update(start_s=3.0, end_s=3.1)
    prune_after(t, duration_s)  # what would start after a shorter run's end
    return t


def free_flight_table(kind: str) -> dict:
    """Free flight with every wind model, a yaw step with smoothing and altitude climb."""
    t = short_table(kind, 3.0)
    t["mount"] = "free"
    t["reference"]["steps"] = [{"time_s": 0.5, "yaw_deg": 20.0, "altitude_m": 1.3}]
    t["reference"]["smoothing_s"] = 0.2
    t["disturbances"] += [
        {"type": "wind_steady", "start_s": 0.2, "end_s": 2.8, "ramp_s": 0.3, "velocity_W_mps": [1.0, -0.5, 0.0]},
        {"type": "wind_gust", "start_s": 1.0, "end_s": 1.6, "velocity_W_mps": [0.0, 2.0, 0.3]},
        {
            "type": "wind_dryden",
            "start_s": 0.0,
            "end_s": 3.0,
            "mean_W_mps": [0.5, 0.0, 0.0],
            "sigma_mps": [0.4, 0.4, 0.2],
            "length_scale_m": [30.0, 30.0, 10.0],
            "airspeed_mps": 5.0,
        },
    ]
    return t


def both(table: dict, seed: int | None = None):
    s = scenario_from_table(table, base_dir=BASE)
    readable = run_scenario(s, seed=seed, controller=build_controller(s), backend="python")
    fast = run_scenario(s, seed=seed, controller=build_controller(s), backend="numba")
    return readable, fast


def fast_run(s, seed: int, **options):
    """:func:`simulate_fast` on the parts of scenario ``s`` (with ``stride`` / ``metric_spec``)."""
    from tricopter.fast.run import simulate_fast
    from tricopter.sensors.suite import SensorSuite
    from tricopter.sim.scenario import build_disturbances, initial_state

    parts = (SensorSuite(s.sensors, 1.0 / s.sim.control_rate_hz), build_disturbances(s.disturbance_specs))
    return simulate_fast(
        s.vehicle,
        build_controller(s),
        *parts,
        s.reference,
        initial_state(s),
        s.sim,
        np.random.default_rng(seed),
        mount=s.mount,
        limits=s.limits,
        **options,
    )


def assert_same_run(a, b, rtol: float = 1e-9) -> None:
    assert a.termination == b.termination
    assert a.t_end_s == pytest.approx(b.t_end_s, rel=1e-12)
    assert a.signal_names == b.signal_names
    for name in ARRAYS:
        x, y = getattr(a, name), getattr(b, name)
        assert x.shape == y.shape, name
        if x.size == 0:
            continue
        # relative to each column's magnitude over the run (a column that is ~0 uses the run's scale)
        scale = np.maximum(np.abs(x).max(axis=0), 1e-12 * max(1.0, float(np.abs(x).max())))
        err = float((np.abs(x - y) / scale).max())
        assert err <= rtol, f"{name}: worst relative difference {err:.3e}"


@pytest.mark.parametrize("kind", KINDS)
def test_golden_run_equals_readable(kind):
    a, b = both(short_table(kind))
    assert a.backend == "python" and b.backend == "numba"
    assert a.completed
    # the fan and the push really acted
    assert np.abs(a.external[:, 3:6]).max() > 0.3
    assert_same_run(a, b)


@pytest.mark.parametrize("kind", ("adaptive_st", "cascaded_pid", "lqg"))
def test_free_flight_winds_and_steps_equal_readable(kind):
    a, b = both(free_flight_table(kind), seed=11)
    assert np.abs(a.external[:, 6:9]).max() > 0.5  # wind present
    assert np.ptp(a.state[:, 0]) > 1e-3  # the vehicle moves in x (free mount)
    assert_same_run(a, b)


def test_termination_equals_readable():
    t = short_table("hinf", 4.0)
    t["disturbances"][1]["torque_B_Nm"] = [8.0, 0.0, 0.0]  # a push ten times too strong
    a, b = both(t)
    assert a.termination == "attitude_limit"
    assert a.t_end_s < 4.0
    assert_same_run(a, b)


def test_same_seed_same_run_other_seed_differs():
    s = scenario_from_table(short_table("adaptive_st", 1.0), base_dir=BASE)
    r1 = run_scenario(s, seed=5, backend="numba")
    r2 = run_scenario(s, seed=5, backend="numba")
    r3 = run_scenario(s, seed=6, backend="numba")
    assert np.array_equal(r1.measurement, r2.measurement) and np.array_equal(r1.state, r2.state)
    assert not np.allclose(r1.measurement, r3.measurement)


def test_chunked_progress_equals_one_call():
    s = scenario_from_table(short_table("adaptive_st", 2.0), base_dir=BASE)
    calls = []
    chunked = run_scenario(s, progress=calls.append, backend="numba")
    whole = run_scenario(s, backend="numba")
    assert len(calls) >= 50 and calls[-1] == 1.0 and calls == sorted(calls)
    for name in ARRAYS:
        assert np.array_equal(getattr(chunked, name), getattr(whole, name)), name


def test_stride_keeps_every_kth_row_and_the_final_one():
    s = scenario_from_table(short_table("pid", 1.0), base_dir=BASE)

    def run(stride):
        return fast_run(s, 3, stride=stride)

    full, dec = run(1), run(7)
    assert dec.t_s.size == (500 - 1) // 7 + 2
    assert np.array_equal(dec.state[:-1], full.state[:-1:7])
    assert np.array_equal(dec.state[-1], full.state[-1]) and dec.t_s[-1] == full.t_s[-1] == 1.0


def test_online_metrics_equal_offline_metrics():
    spec = MetricSpec(
        windows={"early": (0.5, 1.0), "fan": (1.0, 2.0), "push": (2.5, 4.0), "late": (3.5, math.inf)},
        events={"push": 2.5, "push2": 3.0},
        bands=(0.5, 0.5, 1.0, 0.01),
        hold_s=0.3,
        signals={"b20": ("b_hat_N_per_kradps2", 2.0), "b_end": ("b_hat_N_per_kradps2", 3.999)},
    )
    s = scenario_from_table(short_table("adaptive_st"), base_dir=BASE)
    r = fast_run(s, s.seed, metric_spec=spec)
    online = r.metrics["online"]
    offline = metrics_from_result(r, spec)
    assert online.keys() == offline.keys()
    recovered = [k for k, v in online.items() if k.startswith("recovery.") and np.isfinite(v)]
    assert recovered and len(recovered) < 8  # some channels recover in the record, some never do
    for k in online:
        assert online[k] == pytest.approx(offline[k], rel=1e-12, abs=1e-15, nan_ok=True), k


def test_metric_signal_unknown_to_controller_is_an_error():
    spec = MetricSpec(signals={"b": ("b_hat_N_per_kradps2", 1.0)})
    with pytest.raises(ValueError, match="has no signal 'b_hat_N_per_kradps2'"):
        spec.arrays(("tau_x_Nm",))


def test_backend_key_is_validated():
    t = short_table("pid", 1.0)
    t["backend"] = "cuda"
    with pytest.raises(ScenarioError) as info:
        scenario_from_table(t, base_dir=BASE)
    assert "backend" in str(info.value) and "'cuda'" in str(info.value) and "numba" in str(info.value)


def test_numba_backend_limits_disturbance_count():
    from tricopter.fast.environment import MAX_DISTURBANCES

    t = short_table("pid")
    t["backend"] = "numba"
    push = t["disturbances"][1]
    t["disturbances"] = [copy.deepcopy(push) for _ in range(MAX_DISTURBANCES + 1)]
    with pytest.raises(ScenarioError, match=f"at most {MAX_DISTURBANCES} disturbances"):
        scenario_from_table(t, base_dir=BASE)


def test_file_with_numba_backend_uses_the_compiled_trim_and_equals_readable():
    t = {**short_table("lqg", 2.0), "backend": "numba"}
    s = scenario_from_table(t, base_dir=BASE)
    fast = run_scenario(s, controller=build_controller(s))
    readable = run_scenario(s, controller=build_controller(s), backend="python")
    assert fast.backend == "numba" and readable.backend == "python"
    assert_same_run(readable, fast)


def test_backend_override_still_checks_the_disturbance_limit():
    from tricopter.fast.environment import MAX_DISTURBANCES

    t = short_table("pid")
    t["disturbances"] = [copy.deepcopy(t["disturbances"][1]) for _ in range(MAX_DISTURBANCES + 1)]
    s = scenario_from_table(t, base_dir=BASE)  # fine for the python backend
    with pytest.raises(ScenarioError, match="at most 16 disturbances"):
        run_scenario(s, backend="numba")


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


def test_numba_backend_limits_random_disturbances():
    from tricopter.fast.environment import MAX_RANDOM_DISTURBANCES

    t = short_table("pid")
    t["backend"] = "numba"
    t["disturbances"] = [copy.deepcopy(t["disturbances"][0]) for _ in range(MAX_RANDOM_DISTURBANCES + 1)]  # gusty fans
    with pytest.raises(ScenarioError, match=f"at most {MAX_RANDOM_DISTURBANCES} random disturbances"):
        scenario_from_table(t, base_dir=BASE)
