"""The kinds' free-flight designs: poles where they were placed, margins on the channel plants
(python-control), the Euler-to-body map against finite differences, the design a scenario gets,
and the designs flying the tracking cases."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest

from tricopter.allocation import MixerModel
from tricopter.control.channel_model import CHANNEL_NAMES, channel_plants
from tricopter.control.channels import (
    channel_mixer_record,
    euler_accelerations_of_torques,
    torques_of_euler_accelerations_into,
)
from tricopter.control.lqg import FREE_FLIGHT as LQG_FREE_FLIGHT
from tricopter.control.lqg import LQGController, LQGGains
from tricopter.control.margins import loop_margins
from tricopter.control.pid import FREE_FLIGHT, ChannelPID, ChannelPIDGains
from tricopter.control.pid_design import actuator_pole_gains
from tricopter.errors import ParameterError, ScenarioError
from tricopter.experiments import tracking
from tricopter.params import load_vehicle, read_toml
from tricopter.rotation import euler_rate_matrix
from tricopter.sim.run import check_flyable, run_scenario
from tricopter.sim.scenario import scenario_from_table

JIN = load_vehicle("jin2017")


# -- the pid kind's pole placement ----------------------------------------------------------------
@pytest.mark.parametrize(
    ("tau", "z", "w", "zeta"), [(0.03, 3.0, 14.0, 0.55), (0.05, 1.0, 6.0, 0.7), (0.02, 5.0, 20.0, 0.4)]
)
def test_actuator_pole_gains_place_every_pole(tau, z, w, zeta):
    g, beta = actuator_pole_gains(tau, z, w, zeta)
    poles = np.sort_complex(np.roots([tau, 1.0, g.kd, g.kp, g.ki]))
    p4 = 1.0 / tau - z - 2 * zeta * w
    pair = w * complex(-zeta, math.sqrt(1 - zeta**2))
    expected = np.sort_complex(np.array([-z, -p4, pair, pair.conjugate()]))
    np.testing.assert_allclose(poles, expected, rtol=1e-9, atol=1e-9)
    # the weighted set point's zero cancels the integral's pole
    assert -g.ki / (beta * g.kp) == pytest.approx(-z, rel=1e-12)
    assert 0.0 < beta < 1.0


def test_a_lag_that_leaves_no_room_is_refused_with_the_keys():
    with pytest.raises(ParameterError, match=r"integral_pole_radps .* pair_radps") as info:
        actuator_pole_gains(0.2, 3.0, 14.0, 0.55)
    assert "lag 0.2 s" in str(info.value)


def test_a_scenario_whose_pid_poles_do_not_fit_names_the_channel():
    table = _hover_table("pid")
    table["controller"]["gains"] = {"pair_radps": [40.0, 14.0, 10.0, 6.0]}
    with pytest.raises((ParameterError, ScenarioError), match="pid roll channel"):
        check_flyable(scenario_from_table(table))


def _free_flight_controller(kind: str):
    if kind == "pid":
        return ChannelPID(JIN, FREE_FLIGHT, 500.0)
    return LQGController(JIN, LQG_FREE_FLIGHT, 500.0)


@pytest.mark.parametrize("kind", ["pid", "lqg"])
@pytest.mark.parametrize("name", CHANNEL_NAMES)
def test_the_free_flight_designs_have_margins_on_every_channel(kind, name):
    m = loop_margins(_free_flight_controller(kind).loops()[name])
    assert m.phase_margin_deg >= 30.0, m
    assert m.gain_margin_db >= 6.0, m
    if name in ("roll", "pitch"):
        assert m.crossover_radps >= 10.0, m  # room for a 0.5 Hz position loop in front


def test_the_paper_designs_are_the_yang_designs_unchanged():
    paper = ChannelPID(JIN, ChannelPIDGains(), 500.0)
    assert all(beta == 1.0 for _, beta in paper.design)
    assert not paper.params.euler_coupling
    assert np.all(paper.params.setpoint_weight == 1.0)
    lqg = LQGController(JIN, LQGGains(), 500.0)
    assert not lqg.params.reference_free and not lqg.params.euler_coupling
    assert np.all(lqg.params.setpoint_weight == 1.0)


def test_the_lqg_set_point_weight_cancels_the_integrator_pole():
    """The weighted set point's zero ``-Ki/(K0 weight)`` sits on the integrator's closed-loop pole,
    the slowest real eigenvalue of the augmented regulator ``A - B K`` the design reports."""
    ctrl = LQGController(JIN, LQG_FREE_FLIGHT, 500.0)
    dt = 1 / 500.0
    for i, ch in enumerate(ctrl.channels):
        K = np.asarray(ch.K).reshape(-1)
        regulator = np.log(ch.closed_loop_poles[:4].astype(complex)) / dt
        slowest = -regulator[np.abs(regulator.imag) < 1e-9].real.max()
        weight = ctrl.params.setpoint_weight[i]
        assert K[3] / (K[0] * weight) == pytest.approx(slowest, rel=1e-9)
        assert ctrl.params.setpoint_gain[i] == pytest.approx(1 - math.exp(-K[3] / K[0] * dt), rel=1e-12)


def test_the_free_flight_hinf_has_margins_and_no_hidden_loop_gain():
    from tricopter.control.hinf import FREE_FLIGHT as HINF_FREE_FLIGHT
    from tricopter.control.hinf import design_hinf

    design = design_hinf(JIN, HINF_FREE_FLIGHT, 500.0)
    assert design.gain_mismatch == pytest.approx(1.0)  # the mixer on the model's b
    for ch in design.channels:
        for m in (ch.margins, ch.margins_discrete):
            assert m.phase_margin_deg >= 30.0, (ch.name, m)
        assert ch.margins_discrete.gain_margin_db >= 6.0, (ch.name, ch.margins_discrete)
        assert ch.margins.crossover_radps >= (10.0 if ch.name != "altitude" else 4.0), (ch.name, ch.margins)


def test_the_adaptive_st_free_flight_design_starts_from_the_model():
    from tricopter.control.adaptive_st import FREE_FLIGHT as ST_FREE_FLIGHT
    from tricopter.control.adaptive_st import AdaptiveSTGains, AdaptiveSuperTwisting

    free = AdaptiveSuperTwisting(JIN, ST_FREE_FLIGHT, 500.0)
    assert free.b_hat == pytest.approx(JIN.rotor.thrust_coeff_Ns2prad2 * 1e6)  # N/(krad/s)^2
    assert free.r_hat == pytest.approx(JIN.rotor.reaction_coeff_m * free.b_hat)
    paper = AdaptiveSuperTwisting(JIN, AdaptiveSTGains(), 500.0)
    assert (paper.b_hat, paper.r_hat) == (0.6, 0.0)
    heavy = load_vehicle("yang2013")  # b far outside the paper's projection bounds
    with pytest.raises(ParameterError, match="b_lower and b_upper"):
        AdaptiveSuperTwisting(heavy, ST_FREE_FLIGHT, 500.0)


@pytest.mark.parametrize("kind", ["hinf", "pid", "lqg", "adaptive_st", "cascaded_pid"])
def test_a_free_flight_roll_step_overshoots_less_than_ten_percent(kind):
    """A 5 deg roll step no feed-forward carries (noiseless sensors, free flight): every kind's
    free-flight design follows it within 10 % overshoot and 2 % of the step after 1 s."""
    result = run_scenario(scenario_from_table(_hover_table(kind)))
    t, roll = result.t_s, np.degrees(result.euler_rad[:, 0])
    before = roll[(t > 0.9) & (t < 1.0)].mean()
    after = roll[t > 1.0] - before
    assert after.max() < 5.0 * 1.10, after.max()
    assert abs(after[-100:].mean() - 5.0) < 0.1


# -- Euler accelerations and body torques ----------------------------------------------------------
def _measurement(euler, w_B):
    y = np.zeros(12)
    y[0:3], y[3:6] = euler, w_B
    return y


def test_torques_of_euler_accelerations_match_the_derivative_of_the_body_rate():
    """``w_B = Psi(eta) eta_dot`` along a smooth path: the torque of ``eta_ddot`` is ``J`` times the
    central difference of ``w_B`` (an independent check of ``Psi_dot``)."""
    cm = channel_mixer_record(JIN, MixerModel.from_vehicle(JIN))

    def eta(t):
        return np.array([0.3 * math.sin(2 * t), -0.2 * math.cos(3 * t), 1.5 * t + 0.4 * math.sin(t)])

    def eta_dot(t):
        return np.array([0.6 * math.cos(2 * t), 0.6 * math.sin(3 * t), 1.5 + 0.4 * math.cos(t)])

    def eta_ddot(t):
        return np.array([-1.2 * math.sin(2 * t), 1.8 * math.cos(3 * t), -0.4 * math.sin(t)])

    def w_B(t):
        return euler_rate_matrix(eta(t)) @ eta_dot(t)

    for t in (0.1, 0.7, 1.9):
        h = 1e-5
        w_dot = (w_B(t + h) - w_B(t - h)) / (2 * h)
        effort = np.zeros(4)
        torques_of_euler_accelerations_into(cm, _measurement(eta(t), w_B(t)), eta_ddot(t), effort)
        np.testing.assert_allclose(effort[:3], JIN.J @ w_dot, rtol=1e-7, atol=1e-10)
        back = euler_accelerations_of_torques(cm, _measurement(eta(t), w_B(t)), *effort[:3])
        np.testing.assert_allclose(back, eta_ddot(t), rtol=1e-10, atol=1e-12)


# -- the design a scenario gets ---------------------------------------------------------------------
def _hover_table(kind: str, mount: str = "free") -> dict:
    return {
        "duration_s": 3.0,
        "mount": mount,
        "seed": 1,
        "vehicle": {"preset": "jin2017"},
        "controller": {"kind": kind},
        "sensors": {"noiseless": True},
        "initial": {"position_m": [0.0, 0.0, 2.0]},
        "reference": {"altitude_m": 2.0, "steps": [{"time_s": 1.0, "roll_deg": 5.0}]},
    }


def test_free_flight_gets_the_free_flight_design_and_the_test_bed_the_papers():
    free = scenario_from_table(_hover_table("pid"))
    bed = scenario_from_table(_hover_table("pid", "testbed"))
    assert free.controller_design == "free_flight" and free.controller_config == FREE_FLIGHT
    assert bed.controller_design == "paper" and bed.controller_config == ChannelPIDGains()
    table = _hover_table("pid")
    table["controller"]["design"] = "paper"
    assert scenario_from_table(table).controller_config == ChannelPIDGains()
    table["controller"] = {"kind": "pid", "gains": {"pair_radps": [12.0, 12.0, 10.0, 6.0]}}
    config = scenario_from_table(table).controller_config
    assert config.method == "actuator_poles" and config.pair_radps == (12.0, 12.0, 10.0, 6.0)


def test_a_design_that_does_not_exist_names_the_key():
    table = _hover_table("pid")
    table["controller"]["design"] = "fast"
    with pytest.raises(ScenarioError, match=r"controller.design must be one of 'paper', 'free_flight', got 'fast'"):
        scenario_from_table(table)


def test_the_free_flight_pid_follows_a_roll_step_as_its_design_says():
    """A 5 deg roll step the reference's feed-forward does not carry: the set-point filter makes the
    response that of the placed pair and fourth pole (``a0 / cubic``), python-control's step of it
    within 0.35 deg (the rotors' square law, the mixer and the other channels are not in it)."""
    import control

    result = run_scenario(scenario_from_table(_hover_table("pid")))
    t, roll = result.t_s, np.degrees(result.euler_rad[:, 0])
    before = roll[(t > 0.9) & (t < 1.0)].mean()
    lag = channel_plants(JIN).lag_s[0]
    z, w, zeta = FREE_FLIGHT.integral_pole_radps[0], FREE_FLIGHT.pair_radps[0], FREE_FLIGHT.pair_damping[0]
    p4 = 1 / lag - z - 2 * zeta * w
    cubic = np.poly([-p4, w * complex(-zeta, math.sqrt(1 - zeta**2)), w * complex(-zeta, -math.sqrt(1 - zeta**2))]).real
    after = (t >= 1.0) & (t <= 1.6)
    _, y = control.step_response(control.tf([cubic[-1]], cubic), t[after] - 1.0)
    np.testing.assert_allclose(roll[after] - before, 5.0 * y, atol=0.35)


# -- flying the tracking cases --------------------------------------------------------------------
@pytest.mark.parametrize(
    ("case", "kind", "seeds"),
    [
        ("circle", "pid", 1),
        ("yaw_turn", "pid", 1),
        ("circle", "lqg", 5),
        ("hover_wind", "lqg", 5),
        ("circle_wind", "hinf", 1),
        ("mission", "adaptive_st", 1),
    ],
)
def test_the_free_flight_design_flies_the_tracking_case(case, kind, seeds):
    """Each kind's free-flight design meets the case's goal: on the case file's seed, or for lqg as
    the median of seeds 1-5, every flight completed. lqg's single flights sit at an edge:
    hover_wind's seed 1 flew 1.8 cm RMS, then 2.9 cm after the ESKF's batch update per grid time
    changed its estimate in the digits far below its noise (seeds 2-20 within 0.1 cm of before,
    19 of 20 under the goal); before that change, the same seed with the filter's initial attitude
    std scaled in [0.9, 1.1] flew away (36-277 cm RMS) in 3 of 21 flights (docs/simulation.md)."""
    path = tracking.suite_dir() / f"{case}.toml"
    goal = {
        "circle": ("rms_pos_m", 0.02),
        "yaw_turn": ("max_pos_m", 0.12),
        "hover_wind": ("rms_pos_m", 0.025),
        "circle_wind": ("rms_pos_m", 0.04),
        "mission": ("rms_pos_m", 0.05),
    }[case]
    base = read_toml(path)
    base["controller"] = {"kind": kind}
    flown = []
    for seed in range(1, seeds + 1):
        table = copy.deepcopy(base)
        if seeds > 1:
            table["seed"] = seed
        scenario = scenario_from_table(table, base_dir=path.parent)
        metrics = tracking.fly_case((case, kind, scenario))["metrics"]
        assert metrics["termination_reason"] == "completed", (seed, metrics)
        flown.append(metrics[goal[0]])
    assert float(np.median(flown)) <= goal[1], flown


def test_design_pid_reports_the_free_flight_margins(capsys):
    import json

    from tricopter.cli import main

    assert main(["design", "pid", "--mount", "free", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["design"] == "free_flight" and report["method"] == "actuator_poles"
    roll = report["channels"]["roll"]
    assert roll["phase_margin_deg"] >= 30.0 and roll["crossover_radps"] >= 10.0
    assert [-3.0, 0.0] == pytest.approx(roll["closed_loop_poles"][0], abs=1e-6)  # the integral's pole
    assert main(["design", "pid"]) == 0
    assert "paper design (settling" in capsys.readouterr().out
    assert main(["design", "lqg", "--mount", "free", "--json"]) == 0
    lqg = json.loads(capsys.readouterr().out)["channels"]["roll"]
    assert lqg["phase_margin_deg"] >= 30.0 and 0.0 < lqg["setpoint_weight"] < 1.0
