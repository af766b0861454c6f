"""Per-channel PID and LQG on the nonlinear tilt tricopter (Yang et al. designs carried over), flown by
their single compiled implementation."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import tricopter.control.lqg as lqg
from tricopter.control.lqg import LQGController, LQGGains, design_channels
from tricopter.control.pid import ChannelPID, ChannelPIDGains
from tricopter.control.registry import CONTROLLER_KINDS
from tricopter.errors import ParameterError
from tricopter.params import load_vehicle, read_toml
from tricopter.references.setpoint import SetpointSchedule
from tricopter.sim.kernels import advance_for
from tricopter.sim.run import run_scenario
from tricopter.sim.scenario import scenario_from_table

SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios"


def _run(kind: str, noiseless: bool = True, **changes):
    t = read_toml(SCENARIOS / f"yang2013_steps_{kind}.toml")
    if noiseless:
        t["sensors"] = {"noiseless": True}
    for key, value in changes.items():
        if key == "gains":
            t["controller"].setdefault("gains", {}).update(value)
        else:
            t[key] = value
    return run_scenario(scenario_from_table(t, base_dir=SCENARIOS))


@pytest.fixture(scope="module", params=["pid", "lqg"])
def steps(request):
    return request.param, _run(request.param)


def test_steps_settle_without_offset_under_b_c_mismatch(steps):
    """The controller's b is 15 % low and c 50 % high; every step settles (2 % band, noiseless
    sensors so the offset is the controller's own) and leaves no steady offset."""
    kind, r = steps
    s = scenario_from_table(read_toml(SCENARIOS / f"yang2013_steps_{kind}.toml"), base_dir=SCENARIOS)
    assert s.controller_model.rotor.thrust_coeff_Ns2prad2 == pytest.approx(
        0.848 * s.vehicle.rotor.thrust_coeff_Ns2prad2, rel=1e-3
    )
    assert r.termination == "completed"
    metrics = r.metrics["steps"]
    assert {m["channel"] for m in metrics} == {"roll_deg", "pitch_deg", "yaw_deg", "alt_m"}
    for m in metrics:
        assert m["settling_s"] is not None and m["settling_s"] < 9.0, m
        assert abs(m["steady_offset"]) < 0.02 * abs(m["size"]), m
        assert m["overshoot_pct"] < 30.0, m


def test_pid_anti_windup_keeps_a_long_climb_overshoot_small():
    climb = {"duration_s": 30.0, "reference": {"altitude_m": 2.0, "steps": [{"time_s": 1.0, "altitude_m": 32.0}]}}
    with_aw = _run("pid", **climb)
    without = _run("pid", gains={"anti_windup": False}, **climb)
    # the climb saturates the collective for seconds
    assert with_aw.signals[:, -1].mean() > 0.05
    assert with_aw.metrics["steps"][0]["overshoot_pct"] < 20.0
    assert without.metrics["steps"][0]["overshoot_pct"] > 40.0
    lqg = _run("lqg", **climb)
    assert lqg.metrics["steps"][0]["overshoot_pct"] < 20.0


def test_lqg_is_designed_from_the_vehicles_linearization():
    for name in ("jin2017", "yang2013"):
        p = load_vehicle(name)
        design = design_channels(p, LQGGains(), 500.0)
        np.testing.assert_allclose([d.b for d in design[:3]], 1.0 / np.diag(p.J), rtol=1e-5)
        assert design[3].b == pytest.approx(1.0 / p.mass_kg, rel=1e-5)
        assert design[0].lag_s == pytest.approx(p.rotor.time_constant_s, rel=1e-5)
        assert design[2].lag_s == pytest.approx(p.servo.time_constant_s, rel=1e-5)
        for d in design:
            assert np.all(np.abs(d.closed_loop_poles) < 1.0)


def test_lqg_observer_takes_the_applied_effort():
    p = load_vehicle("yang2013")
    ctrl = LQGController(p, LQGGains(), 500.0)
    y = np.zeros(12)
    y[8] = 2.0
    ref = SetpointSchedule((0.0, 0.0, 0.0, 40.0))(0.0)  # a huge climb demand saturates the collective
    ctrl.update(0.0, y, ref)
    assert ctrl.signals()[-1] == 1.0
    demanded_alt = ctrl.signals()[3]
    assert ctrl.state.u_prev[3] < 0.9 * demanded_alt
    # the integrator holds while the mixer saturates
    np.testing.assert_array_equal(ctrl.state.xi, 0.0)


def test_lqg_record_holds_the_design():
    p = load_vehicle("yang2013")
    ctrl = LQGController(p, LQGGains(), 500.0)
    assert ctrl.params.dt_s == pytest.approx(1.0 / 500.0)
    for i, d in enumerate(ctrl.channels):
        ch = ctrl.params.channel[i]
        assert ch.b == d.b
        np.testing.assert_array_equal(ch.A, d.A)
        np.testing.assert_array_equal(ch.B, d.B[:, 0])
        np.testing.assert_array_equal(ch.C, d.C)
        np.testing.assert_array_equal(ch.L, d.L)
        np.testing.assert_array_equal(ch.K, d.K[0])


def test_lqg_refuses_a_design_of_another_size(monkeypatch):
    real = lqg.design_channels

    def bigger(model, gains, rate_hz):
        out = real(model, gains, rate_hz)
        d = out[2]
        out[2] = lqg.ChannelDesign(d.b, d.lag_s, np.eye(4), d.B, d.C, d.K, d.L, d.closed_loop_poles)
        return out

    monkeypatch.setattr(lqg, "design_channels", bigger)
    with pytest.raises(ParameterError, match=r"yaw channel: A has shape \(4, 4\)"):
        LQGController(load_vehicle("yang2013"), LQGGains(), 500.0)


def test_lqg_design_that_fails_names_the_channel_and_the_model():
    # a 5.4 kg vehicle with the smallest allowed inertia: the roll input gain is ~1e7 and the
    # discrete Riccati equation is too badly scaled for slycot; the error says where and why
    model = load_vehicle("yang2013").replace(inertia_kgm2=(np.eye(3) * 1e-7).tolist())
    with pytest.raises(ParameterError, match=r"lqg roll channel: the design failed .*b = 1e\+07"):
        LQGController(model, LQGGains(), 500.0)


def test_lqg_first_update_starts_the_estimate_from_the_measurement():
    ctrl = LQGController(load_vehicle("yang2013"), LQGGains(), 500.0)
    y = np.zeros(12)
    y[0], y[3], y[8] = 0.05, 0.2, 2.0
    ref = SetpointSchedule((0.0, 0.0, 0.0, 2.0))(0.0)
    assert ctrl.state.first
    ctrl.update(0.0, y, ref)
    assert not ctrl.state.first
    assert ctrl.state.x_hat[0, 0] == pytest.approx(0.05)  # y - r of roll
    assert ctrl.state.x_hat[0, 1] == pytest.approx(0.2)
    assert ctrl.state.x_hat[0, 2] == 0.0
    ctrl.update(0.002, y, ref)
    ctrl.reset(np.random.default_rng(0))
    assert ctrl.state.first
    np.testing.assert_array_equal(ctrl.state.x_hat, 0.0)
    np.testing.assert_array_equal(ctrl.state.xi, 0.0)
    np.testing.assert_array_equal(ctrl.state.u_prev, 0.0)


def test_pid_back_calculation_only_with_anti_windup():
    """While the mixer saturates, the integrator is driven towards the applied effort with
    anti-windup, and integrates the bare error without it."""
    p = load_vehicle("yang2013")
    y = np.zeros(12)
    y[8] = 2.0
    ref = SetpointSchedule((0.0, 0.0, 0.0, 40.0))(0.0)
    integral = {}
    for aw in (True, False):
        ctrl = ChannelPID(p, ChannelPIDGains(anti_windup=aw), 500.0)
        ctrl.update(0.0, y, ref)
        assert ctrl.signals()[-1] == 1.0
        integral[aw] = ctrl.state.pid[3].integral
        pid = ctrl.params.pid[3]
        assert ctrl.signals()[3] == pytest.approx(pid.kp * 38.0)
    assert integral[False] == pytest.approx(ctrl.params.pid[3].dt_s * ctrl.params.pid[3].ki * 38.0)
    assert integral[True] < integral[False]


def test_pid_effort_is_scaled_by_the_nominal_inertia():
    p = load_vehicle("yang2013")
    ctrl = ChannelPID(p, ChannelPIDGains(), 500.0)
    np.testing.assert_array_equal(ctrl.params.inertia, [*np.diag(p.J), p.mass_kg])
    for i, pid in enumerate(ctrl.params.pid):
        assert pid.dt_s == pytest.approx(1.0 / 500.0)
        assert pid.kp > 0 and pid.ki > 0 and pid.kd > 0, i


@pytest.mark.parametrize("kind", ["pid", "lqg"])
def test_kind_is_registered_and_flies_compiled(kind):
    ctrl = CONTROLLER_KINDS[kind].build(
        {"pid": ChannelPIDGains(), "lqg": LQGGains()}[kind], load_vehicle("yang2013"), 500.0
    )
    assert isinstance(ctrl, {"pid": ChannelPID, "lqg": LQGController}[kind])
    assert advance_for(ctrl) is not None
