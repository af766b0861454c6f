"""The adaptive super-twisting controller of Jin & Xian (spec §3-§5)."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tricopter.allocation import MixerModel, phi_inverse, phi_matrix
from tricopter.control.adaptive_st import AdaptiveSTGains, AdaptiveSuperTwisting, lyapunov_v0, smooth_projection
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
    """G_i = W_i dV0_i/ds_i (C18): N_i / (2 |s_i|^1/2) equals a finite difference of V0."""
    ctrl = AdaptiveSuperTwisting(JIN, GAINS, 500.0)
    rng = np.random.default_rng(1)
    k1, k2, k3, k4 = ctrl.k1, ctrl.k2, ctrl.k3, ctrl.k4
    for _ in range(50):
        s = rng.uniform(0.05, 2.0, 4) * rng.choice([-1, 1], 4)
        v = rng.normal(size=4)
        sq, sg = np.sqrt(np.abs(s)), np.sign(s)
        n = (4 * k3 + k1**2) * sq * sg + 3 * k1 * k2 * s + 2 * (2 * k4 + k2**2) * sq**3 * sg - (2 * k2 * sq + k1) * v
        h = 1e-6
        dv0 = (lyapunov_v0(s + h, v, k1, k2, k3, k4) - lyapunov_v0(s - h, v, k1, k2, k3, k4)) / (2 * h)
        np.testing.assert_allclose(n / (2 * sq), dv0, rtol=1e-6)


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


def _ideal_run(rate_hz: float, duration_s: float):
    """Spec §6's ideal case: the plant IS the controller's model (no side force, no pitch reaction
    torque, no drag, no lag, no limits), no disturbance, no noise; only b and r are unknown."""
    true = JIN.replace(
        **{
            "effects.tail_side_force": False,
            "effects.tail_reaction_pitch": False,
            "drag.quadratic_Ns2pm2": [0.0, 0.0, 0.0],
            "rotor.time_constant_s": 1e9,
            "servo.time_constant_s": 1e9,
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
    from tricopter.sim.scenario import run_scenario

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
