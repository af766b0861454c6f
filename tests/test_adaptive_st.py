"""The adaptive super-twisting controller of Jin & Xian (spec §3-§5)."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tricopter.allocation import MixerModel, phi_inverse, phi_matrix
from tricopter.control.adaptive_st import (
    AdaptiveSTGains,
    AdaptiveSuperTwisting,
    adaptation_gradient,
    lyapunov_v0,
    smooth_projection,
)
from tricopter.dynamics import Mount, rk4_step, trim
from tricopter.dynamics.integrate import normalize_attitude
from tricopter.params import load_vehicle
from tricopter.references.setpoint import SetpointSchedule
from tricopter.rotation import euler_from_quat
from tricopter.sensors.suite import SensorConfig, SensorSuite
from tricopter.sim.scenario import scenario_from_table
from tricopter.state import I_P_Z, I_TILT, OMEGA, Q_WB, make_state

JIN = load_vehicle("jin2017")
SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios"
GAINS = AdaptiveSTGains()


@settings(max_examples=50, deadline=None)
@given(
    b=st.floats(0.15, 1.05),
    r=st.floats(-0.01, 0.05),
    w=st.tuples(st.floats(-0.5, 0.5), st.floats(-0.5, 0.5), st.floats(-0.2, 0.2), st.floats(2.0, 20.0)),
)
def test_closed_form_phi_hat_inverse_equals_numerical_inverse(b, r, w):
    """Phi_hat^{-1} at (b_hat, r_hat) in the controller's krad/s units: closed form == numerical."""
    base = MixerModel.from_vehicle(JIN)
    krad = base.with_coefficients(b, r)  # b in N/(krad/s)^2 makes u in (krad/s)^2
    w = np.array(w)
    np.testing.assert_allclose(phi_inverse(w, krad), np.linalg.solve(phi_matrix(krad), w), rtol=1e-10, atol=1e-12)


@settings(max_examples=200, deadline=None)
@given(
    rates=st.lists(st.floats(-1.0, 1.0), min_size=1, max_size=400),
    start=st.floats(0.2, 1.0),
    dt=st.sampled_from([0.002, 0.01, 0.05]),
)
def test_projection_keeps_b_hat_in_its_bounds(rates, start, dt):
    """For ANY sequence of mu (here scaled so one step moves b_hat at most epsilon), b_hat stays in
    [b_d - eps, b_u + eps] (spec §4.5)."""
    lower, upper, eps = GAINS.b_lower, GAINS.b_upper, GAINS.epsilon
    b = start
    for y in rates:
        y = y * eps / dt  # |dt * y| <= eps: the step size the boundary layer is built for
        b += dt * smooth_projection(y, b, lower, upper, eps)
        assert lower - eps - 1e-12 <= b <= upper + eps + 1e-12


def test_projection_never_pushes_the_estimate_away_from_a_true_b_inside():
    """b_tilde (mu - Gamma1 Proj(mu/Gamma1)) <= 0 whenever the true b is in [b_d, b_u] (spec §4.5)."""
    rng = np.random.default_rng(3)
    for _ in range(2000):
        b_true = rng.uniform(GAINS.b_lower, GAINS.b_upper)
        b_hat = rng.uniform(GAINS.b_lower - GAINS.epsilon, GAINS.b_upper + GAINS.epsilon)
        mu = rng.normal() * 600.0
        proj = smooth_projection(mu / GAINS.gamma1, b_hat, GAINS.b_lower, GAINS.b_upper, GAINS.epsilon)
        assert (b_true - b_hat) * (mu - GAINS.gamma1 * proj) <= 1e-12


def test_gradient_is_the_derivative_of_v0():
    """The controller's G_i = W_i dV0_i/ds_i (C18): its N_i / (2 |s_i|^1/2) equals a finite difference
    of V0 (|s| > sigma^2, where the regularisation is inactive); with gradient = "paper" it is
    W_i N_i, and the dead-zone zeroes the channels with |s_i| below it."""
    ctrl = AdaptiveSuperTwisting(JIN, GAINS, 500.0)
    paper = AdaptiveSuperTwisting(JIN, replace(GAINS, gradient="paper"), 500.0)
    dead = AdaptiveSuperTwisting(JIN, replace(GAINS, dead_zone=0.5), 500.0)
    rng = np.random.default_rng(1)
    k1, k2, k3, k4, w = ctrl.k1, ctrl.k2, ctrl.k3, ctrl.k4, ctrl.weights
    for _ in range(50):
        s = rng.uniform(0.05, 2.0, 4) * rng.choice([-1, 1], 4)
        v = rng.normal(size=4)
        h = 1e-6
        dv0 = (lyapunov_v0(s + h, v, k1, k2, k3, k4) - lyapunov_v0(s - h, v, k1, k2, k3, k4)) / (2 * h)
        grad = adaptation_gradient(ctrl.params, s, v)
        np.testing.assert_allclose(grad, w * dv0, rtol=1e-6)
        np.testing.assert_allclose(adaptation_gradient(paper.params, s, v), 2.0 * np.sqrt(np.abs(s)) * grad, rtol=1e-12)
        np.testing.assert_array_equal(adaptation_gradient(dead.params, s, v), np.where(np.abs(s) < 0.5, 0.0, grad))
    # near s = 0 the regularised gradient stays finite
    assert np.all(np.isfinite(adaptation_gradient(ctrl.params, np.zeros(4), np.ones(4))))


def test_torque_reading_divides_attitude_gains_by_inertia():
    ctrl = AdaptiveSuperTwisting(JIN, GAINS, 500.0)
    j = np.diag(JIN.J)
    np.testing.assert_allclose(ctrl.k4[:3], np.asarray(GAINS.k4[:3]) / j)
    np.testing.assert_allclose(np.sqrt(ctrl.k4[:3]), [2.449, 1.491, 2.092], atol=1e-3)  # spec §5.1
    np.testing.assert_allclose(ctrl.k2[:3] / (2 * np.sqrt(ctrl.k4[:3])), [0.68, 0.99, 0.90], atol=0.01)
    np.testing.assert_allclose(ctrl.weights, [*(j**2), 1.0])
    lit = AdaptiveSuperTwisting(JIN, replace(GAINS, gain_reading="literal"), 500.0)
    np.testing.assert_allclose(lit.k1, GAINS.k1)
    np.testing.assert_allclose(lit.weights, 1.0)


def test_controller_does_not_use_the_models_b_or_c():
    """The nominal model's b and c are irrelevant: they are estimated (b_hat(0), r_hat(0))."""
    other = JIN.replace(**{"rotor.thrust_coeff_Ns2prad2": 3e-7, "rotor.reaction_coeff_m": 0.02})
    y = np.zeros(12)
    y[:3] = np.radians([3.0, -2.0, 5.0])
    y[3:6] = [0.1, -0.2, 0.05]
    y[8] = 0.8
    ref = SetpointSchedule((0.0, 0.0, 0.0, 1.0))(0.0)
    a, b = AdaptiveSuperTwisting(JIN, GAINS, 500.0), AdaptiveSuperTwisting(other, GAINS, 500.0)
    for k in range(5):
        np.testing.assert_array_equal(a.update(k * 0.002, y, ref), b.update(k * 0.002, y, ref))
    np.testing.assert_array_equal(a.signals(), b.signals())


def _option_inputs(n: int):
    """Deterministic measurement/reference pairs; every 9th body rate is large enough to saturate."""
    rng = np.random.default_rng(7)
    out = []
    for k in range(n):
        y, ref = np.zeros(12), np.zeros(12)
        y[:3] = rng.normal(0.0, 0.05, 3)
        y[3:6] = rng.normal(0.0, 0.1, 3) * (20.0 if k % 9 == 0 else 1.0)
        y[8], y[11] = rng.uniform(0.5, 1.5), rng.normal(0.0, 0.3)
        ref[:4] = rng.normal(0.0, 0.03, 4)
        ref[3] += 1.0
        ref[4:] = rng.normal(0.0, 0.05, 8)
        out.append((y, ref))
    return out


# Recorded from the compiled twin of before issue 10 (src/tricopter/fast/ctrl_adaptive_st.py, which
# agreed with the readable controller to ~1e-12): after 200 samples of _option_inputs with
# r_hat0 = 0.002, the last command, [v (4), b_hat, r_hat] and the number of saturated samples.
# The golden runs (tests/test_golden.py) cover the default options only.
OPTION_CASES = {  # options: (u, v, (b_hat, r_hat), saturated samples)
    "default": (
        {},
        [1016.9771955525, 1410.40762094972, 2468.32491099906, 0.388870795713449],
        [-0.0438263256768349, 0.0284652100568665, -0.132713064769358, -0.00168844504164006],
        (0.598436958431069, 0.00188096572389285),
        77,
    ),
    "literal": (
        {"gain_reading": "literal"},
        [973.029661167117, 1039.4354579854, 2578.07848523599, 0.0618198912761135],
        [-0.000657394885152522, 0.000768560671535395, -0.00212340903630973, -0.00168844504164006],
        (0.598455274260686, 0.000444475518996694),
        13,
    ),
    "paper": (
        {"gradient": "paper"},
        [1017.93338837483, 1411.73372899778, 2471.72052489956, 0.39098744200956],
        [-0.0438263256768349, 0.0284652100568665, -0.132713064769358, -0.00168844504164006],
        (0.597300090957226, 0.00179853422710733),
        77,
    ),
    "attitude": (
        {"priority": "attitude"},
        [1016.99031981899, 1410.42582250385, 2468.40369907912, 0.388963594802589],
        [-0.0438263256768349, 0.0284652100568665, -0.132713064769358, -0.00168844504164006],
        (0.598421509425238, 0.00187758871479316),
        77,
    ),
    "project_r": (
        {"project_r": True, "r_min": 0.0019, "r_max": 0.003},
        [1016.97719515212, 1410.40762039445, 2468.11663939222, 0.388458673959685],
        [-0.0438263256768349, 0.0284652100568665, -0.132713064769358, -0.00168844504164006],
        (0.5984369591913, 0.00189574344307912),
        77,
    ),
    "freeze": (
        {"freeze_on_saturation": True},
        [1016.19205328577, 1409.31873651714, 2466.90170896383, 0.389824169363443],
        [-0.0438263256768349, 0.0284652100568665, -0.132713064769358, -0.00168844504164006],
        (0.59936225980431, 0.00184963375236743),
        77,
    ),
    "dead_zone": (
        {"dead_zone": 0.05},
        [1016.88576343506, 1410.2808171671, 2468.00910749948, 0.388685061852128],
        [-0.0438263256768349, 0.0284652100568665, -0.132713064769358, -0.00168844504164006],
        (0.598544602458685, 0.00188796788811562),
        77,
    ),
}


@pytest.mark.parametrize("name", sorted(OPTION_CASES))
def test_every_option_reproduces_the_recorded_twin(name):
    options, u_want, v_want, estimates_want, n_saturated = OPTION_CASES[name]
    ctrl = AdaptiveSuperTwisting(JIN, replace(GAINS, r_hat0=0.002, **options), 500.0)
    saturated = 0
    for k, (y, ref) in enumerate(_option_inputs(200)):
        u = ctrl.update(k * 0.002, y, ref)
        saturated += int(ctrl.signals()[-1])
    np.testing.assert_allclose(u, u_want, rtol=1e-9)
    np.testing.assert_allclose(ctrl.v, v_want, rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose([ctrl.b_hat, ctrl.r_hat], estimates_want, rtol=1e-9)
    assert saturated == n_saturated
    if name == "project_r":  # kept within the boundary layer below r_min
        assert ctrl.r_hat >= 0.0019 - 0.05 * (0.003 - 0.0019)


def test_signals_are_the_values_that_made_the_command_and_reset_restarts():
    ctrl = AdaptiveSuperTwisting(JIN, replace(GAINS, r_hat0=0.002), 500.0)
    np.testing.assert_array_equal(ctrl.signals(), [0.0] * 8 + [0.6, 0.002, 0.0])
    inputs = _option_inputs(20)
    first = [ctrl.update(k * 0.002, y, ref) for k, (y, ref) in enumerate(inputs)]
    before = (ctrl.v, ctrl.b_hat, ctrl.r_hat)
    y, ref = inputs[0]
    ctrl.update(0.0, y, ref)
    sig = ctrl.signals()
    np.testing.assert_array_equal(sig[4:8], before[0])  # v_k, b_hat_k, r_hat_k: before this sample's update
    assert (sig[8], sig[9]) == (before[1], before[2])
    assert ctrl.b_hat != before[1]
    ctrl.reset()
    assert (ctrl.b_hat, ctrl.r_hat) == (0.6, 0.002) and not ctrl.v.any()
    again = [ctrl.update(k * 0.002, y, ref) for k, (y, ref) in enumerate(inputs)]
    np.testing.assert_array_equal(again, first)


def test_unknown_options_are_refused():
    for field, value in (("gain_reading", "newton"), ("gradient", "steep"), ("priority", "yaw")):
        with pytest.raises(ValueError, match=field):
            AdaptiveSuperTwisting(JIN, replace(GAINS, **{field: value}), 500.0)


def _ideal_run(rate_hz: float, duration_s: float):
    """Spec §6's ideal case: the plant IS the controller's model (no side force, no pitch reaction
    torque, no drag, no lag, no limits), no disturbance, no noise; only b and r are unknown."""
    true = JIN.replace(
        **{
            "effects.tail_side_force": False,
            "effects.tail_reaction_pitch": False,
            "drag.quadratic_Ns2pm2": [0.0, 0.0, 0.0],
            "rotor.time_constant_s": 10.0,  # the command is set at once (below): the lag never acts
            "servo.time_constant_s": 10.0,
            "rotor.speed_min_radps": 0.0,
            "rotor.speed_max_radps": 1e5,
            "servo.tilt_max_deg": 89.0,
        }
    )
    ctrl = AdaptiveSuperTwisting(true, GAINS, rate_hz)
    ctrl.reset(np.random.default_rng(0))
    sensors = SensorSuite(SensorConfig.noiseless(), 1.0 / rate_hz)
    sensors.reset(np.random.default_rng(0))
    op = trim(true, Mount.TESTBED)
    x = make_state((0.0, 0.0, 0.7), (0, 0, 0), np.radians([5.0, -4.0, 8.0]), (0, 0, 0), op.omega_radps, op.tilt_rad)
    ref = SetpointSchedule((0.0, 0.0, 0.0, 1.0))
    dt = 1.0 / rate_hz
    values = []
    for k in range(round(duration_s * rate_hz)):
        u = ctrl.update(k * dt, sensors.measure(x), ref(k * dt))
        x[OMEGA], x[I_TILT] = u[:3], u[3]  # no actuator lag: the command is applied at once
        values.append(ctrl.lyapunov(0.82, 0.003))
        x = normalize_attitude(rk4_step(x, u, true, dt, mount=Mount.TESTBED))
    return np.array(values), x, ctrl


def test_ideal_case_lyapunov_non_increasing_and_error_vanishes():
    V, x, _ = _ideal_run(2000.0, 10.0)
    dV = np.diff(V)
    # V falls by more than four orders of magnitude...
    assert V[-1] < 1e-3 * V[0]
    # ...and rises only by integration/sampling error: every rise is tiny against V(0), and all of
    # them together are below 0.1 % of V(0) (the regularisation sigma breaks exact cancellation
    # only where |s| < sigma^2)
    assert dV.max() < 2e-4 * V[0]
    assert dV[dV > 0].sum() < 1e-3 * V[0]
    euler = euler_from_quat(x[Q_WB])
    assert np.max(np.abs(np.degrees(euler))) < 1e-3
    assert abs(x[I_P_Z] - 1.0) < 0.02


@pytest.fixture(scope="module")
def hover_runs():
    from tricopter.experiments.jin2017 import experiment_table, shorten
    from tricopter.sim.run import run_scenario

    out = {}
    for reading, duration_s in (("torque", 40.0), ("literal", 100.0)):
        t = shorten(experiment_table("adaptive_st"), duration_s)  # the fan (from 70 s) drops out at 40 s
        t["controller"]["gains"]["gain_reading"] = reading
        out[reading] = run_scenario(scenario_from_table(t, base_dir=SCENARIOS))
    return out


def test_literal_reading_is_the_documented_poor_behaviour(hover_runs):
    """Spec §5.1: read literally (acceleration level), the s-loops have wn 0.25-0.30 rad/s and
    zeta 0.08-0.16; the yaw channel wanders several degrees where the torque reading holds it."""
    from tricopter.analysis.metrics import tracking_errors

    window = {k: (r.t_s >= 10.0) & (r.t_s < 40.0) for k, r in hover_runs.items()}
    err = {k: tracking_errors(r)[window[k]] for k, r in hover_runs.items()}
    rms = {k: np.sqrt(np.mean(e**2, axis=0)) for k, e in err.items()}
    assert np.abs(err["literal"][:, 2]).max() > 3.0
    assert rms["literal"][2] > 2.0 * rms["torque"][2]
    assert np.abs(err["torque"][:, 2]).max() < 3.0
    # under the fan (70-100 s) the literal reading lets roll go several degrees (spec: about 20)
    lit = hover_runs["literal"]
    wind = (lit.t_s >= 70.0) & (lit.t_s < 100.0)
    assert np.abs(tracking_errors(lit)[wind, 0]).max() > 5.0


def test_logs_s_v_and_estimates(hover_runs):
    r = hover_runs["torque"]
    names = r.signal_names
    for n in ("s1", "s4", "v1", "v4", "b_hat_N_per_kradps2", "r_hat_Nm_per_kradps2"):
        assert n in names
    b = r.signals[:, names.index("b_hat_N_per_kradps2")]
    assert b[0] == pytest.approx(0.6)
    assert abs(b[np.searchsorted(r.t_s, 20.0)] - 0.82) < 0.02 * 0.82
    assert np.all((b >= GAINS.b_lower - GAINS.epsilon) & (b <= GAINS.b_upper + GAINS.epsilon))


def test_scenario_gain_keys_are_validated():
    from tricopter.errors import ScenarioError
    from tricopter.experiments.jin2017 import experiment_table

    t = experiment_table("adaptive_st")
    t["controller"]["gains"].update({"gain_reading": "newton", "gamma1": -1.0, "k1": [1, 2, 3], "colour": 1})
    with pytest.raises(ScenarioError) as info:
        scenario_from_table(t, base_dir=SCENARIOS)
    text = str(info.value)
    assert "controller.gains.gain_reading must be one of 'torque', 'literal', got 'newton'" in text
    assert "controller.gains.gamma1 must be > 0, got -1.0" in text
    assert "controller.gains.k1 must be an array of 4 numbers" in text
    assert "controller.gains.colour is not a known key" in text
