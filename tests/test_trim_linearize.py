"""Hover trim and linearization of the truth plant.

The linear model is checked against an independent symbolic model written here with sympy from
the spec's equations in Euler coordinates, and its python-control simulation against the
nonlinear plant.
"""

from __future__ import annotations

import functools
import math

import control
import numpy as np
import pytest
import sympy as sp

from tricopter import load_vehicle
from tricopter.dynamics import Mount, derivatives, linearize, rk4_step, trim
from tricopter.dynamics.linearize import EULER_STATE_NAMES, euler_state_from_full, full_state_from_euler
from tricopter.dynamics.trim import spec_trim
from tricopter.params import VehicleParams
from tricopter.state import I_P_Z, OMEGA, P_W, Q_WB, STATE_SIZE, euler_of

JIN = load_vehicle("jin2017")
YANG = load_vehicle("yang2013")
NO_EFFECTS = {"effects.tail_side_force": False, "effects.tail_reaction_pitch": False}


# --- trim --------------------------------------------------------------------------------------


@pytest.mark.parametrize("mount", list(Mount))
@pytest.mark.parametrize("params", [JIN, YANG], ids=["jin2017", "yang2013"])
def test_trim_is_an_equilibrium(params, mount):
    op = trim(params, mount)
    assert op.residual_norm < 1e-9
    xdot = derivatives(op.state, op.command, params, mount=mount)
    assert np.linalg.norm(xdot) < 1e-9
    np.testing.assert_allclose(op.state[OMEGA], op.omega_radps, rtol=0)
    np.testing.assert_allclose(op.command, [*op.omega_radps, op.tilt_rad], rtol=0)
    # f1 = f2: the roll balance l2 (f2 - f1) = 0 (rotor plane at the centre of mass)
    assert op.omega_radps[0] == pytest.approx(op.omega_radps[1], rel=1e-12)
    lo, hi = params.rotor.speed_min_radps, params.rotor.speed_max_radps
    assert np.all((op.omega_radps > lo) & (op.omega_radps < hi))


@pytest.mark.parametrize("mount", list(Mount))
def test_jin2017_trim_matches_spec_section_2_8(mount):
    op = trim(JIN, mount)
    w_krad = op.omega_radps / 1000.0
    assert abs(w_krad[0] - 0.847) <= 0.002 and abs(w_krad[1] - 0.847) <= 0.002
    assert abs(w_krad[2] - 2.13) <= 0.005
    assert abs(math.degrees(op.tilt_rad) + 3.5) <= 0.05


def test_free_trim_roll_balances_the_tail_side_force():
    """In free flight the thrust vector tilts until its world-y part vanishes: tan(roll) = F_y / F_z."""
    op = trim(JIN, Mount.FREE)
    f1, f2, f3 = JIN.rotor.thrust_coeff_Ns2prad2 * op.omega_radps**2
    expected = math.atan(f3 * math.sin(op.tilt_rad) / (f1 + f2 + f3 * math.cos(op.tilt_rad)))
    assert op.roll_rad == pytest.approx(expected, abs=1e-10)
    assert math.degrees(op.roll_rad) == pytest.approx(-2.65, abs=0.01)
    np.testing.assert_allclose(euler_of(op.state), [op.roll_rad, 0.0, 0.0], atol=1e-15)
    # vertical balance of the rolled thrust (R = Rx(roll)): sin(roll) F_y + cos(roll) F_z = m g
    f_y, f_z = f3 * math.sin(op.tilt_rad), f1 + f2 + f3 * math.cos(op.tilt_rad)
    vertical = math.sin(op.roll_rad) * f_y + math.cos(op.roll_rad) * f_z
    assert vertical == pytest.approx(JIN.mass_kg * JIN.gravity_mps2, rel=1e-12)


def test_testbed_trim_is_level():
    op = trim(JIN, Mount.TESTBED)
    assert op.roll_rad == 0.0
    np.testing.assert_array_equal(op.state[Q_WB], [1.0, 0.0, 0.0, 0.0])
    f1, f2, f3 = JIN.rotor.thrust_coeff_Ns2prad2 * op.omega_radps**2
    assert f1 + f2 + f3 * math.cos(op.tilt_rad) == pytest.approx(JIN.mass_kg * JIN.gravity_mps2, rel=1e-12)


@pytest.mark.parametrize("mount", list(Mount))
@pytest.mark.parametrize("params", [JIN, YANG], ids=["jin2017", "yang2013"])
def test_trim_without_the_dropped_effects_is_the_spec_closed_form(params, mount):
    """Spec §2.8 is exact for the plant without side force and reaction pitch."""
    p = params.replace(**NO_EFFECTS)
    op = trim(p, mount)
    g = p.geometry
    weight = p.mass_kg * p.gravity_mps2
    k, c = p.rotor.thrust_coeff_Ns2prad2, p.rotor.reaction_coeff_m
    tilt = -math.atan(c / g.l1_tail_m)
    f12 = g.l1_tail_m * weight / (2 * (g.l1_tail_m + g.l3_front_m))
    f3 = g.l3_front_m * weight / (g.l1_tail_m + g.l3_front_m) / math.cos(tilt)
    np.testing.assert_allclose(op.omega_radps, np.sqrt(np.array([f12, f12, f3]) / k), rtol=1e-10)
    assert op.tilt_rad == pytest.approx(tilt, abs=1e-12)
    assert abs(op.roll_rad) < 1e-12
    np.testing.assert_allclose(op.spec.omega_radps, op.omega_radps, rtol=1e-10)
    assert spec_trim(p).tilt_rad == pytest.approx(tilt, abs=1e-15)


@pytest.mark.parametrize(("params", "dt_s"), [(JIN, 1e-3), (YANG, 4e-3)], ids=["jin2017", "yang2013"])
def test_open_loop_hold_from_free_trim(params, dt_s):
    """60 s open loop from the free trim drifts only as the trim residual r allows.

    With angular acceleration of order r (about 1e-15 rad/s²), the attitude drifts by r t²/2 and
    the position by g r t⁴/24 (the tilted thrust) plus r t²/2: with r = 1e-15 and t = 60 s,
    3.6e-12 rad and 1.1e-8 m. The bounds are 10 times these (r taken as at least 1e-15 for the
    round-off of each step), far inside the hard limits 1e-6 rad and 1e-6 m that are checked
    too. The hold is an equilibrium, so the step size hardly matters; yang2013 (slower
    actuators) runs at 4 ms to keep the test fast.
    """
    op = trim(params, Mount.FREE)
    T = 60.0
    n = round(T / dt_s)
    x = op.state.copy()
    for _ in range(n):
        x = rk4_step(x, op.command, params, dt_s)
    r = max(op.residual_norm, 1e-15)
    g = params.gravity_mps2
    att_bound = 10.0 * r * T**2 / 2.0
    pos_bound = 10.0 * (g * r * T**4 / 24.0 + r * T**2 / 2.0)
    att_drift = np.abs(euler_of(x) - euler_of(op.state)).max()
    pos_drift = np.abs(x[P_W] - op.state[P_W]).max()
    assert att_drift < min(att_bound, 1e-6), att_drift
    assert pos_drift < min(pos_bound, 1e-6), pos_drift
    np.testing.assert_allclose(x[OMEGA], op.omega_radps, rtol=1e-12)
    assert abs(np.linalg.norm(x[Q_WB]) - 1.0) < 1e-12


# --- linearization against an independent symbolic model ---------------------------------------------


@functools.cache
def _symbolic_jacobians():
    """Euler-coordinate model built from the spec (§2.1-§2.4, §2.9) with sympy, once.

    State ``[p_W, roll, pitch, yaw, v_W, roll_rate, pitch_rate, yaw_rate, omega1..3, tilt]``,
    input the actuator commands; body drag ``-lin v_B - quad |v_B| v_B`` at the centre of
    pressure, ``v_B = R^T v_W``. The vehicle's numbers are symbols too, so that one build serves
    every vehicle. Returns ``fn(z, u, params_vector) -> (f, A, B)``.
    """
    z = sp.symbols("px py pz phi theta psi vx vy vz dphi dtheta dpsi w1 w2 w3 alpha", real=True)
    u = sp.symbols("u1:5", real=True)
    _, _, _, phi, th, psi, vx, vy, vz, dphi, dth, dpsi, w1, w2, w3, a = z
    prm = sp.symbols(
        "k c l1 l2 l3 h side react m g tau_m tau_s lx ly lz qx qy qz cpx cpy cpz J1 J2 J3",
        real=True,
    )
    k, c, l1, l2, l3, h, side, react, m, g, tau_m, tau_s = prm[:12]
    lin, quad, cp = prm[12:15], prm[15:18], sp.Matrix(prm[18:21])
    J = sp.diag(*prm[21:])  # principal axes along B, as in both presets (spec §1)

    eta, eta_dot, v = sp.Matrix([phi, th, psi]), sp.Matrix([dphi, dth, dpsi]), sp.Matrix([vx, vy, vz])
    S, C = sp.sin, sp.cos
    Rx = sp.Matrix([[1, 0, 0], [0, C(phi), -S(phi)], [0, S(phi), C(phi)]])
    Ry = sp.Matrix([[C(th), 0, S(th)], [0, 1, 0], [-S(th), 0, C(th)]])
    Rz = sp.Matrix([[C(psi), -S(psi), 0], [S(psi), C(psi), 0], [0, 0, 1]])
    R = Rz * Ry * Rx
    # eq. (3): Omega = Psi eta_dot, and the time derivative of Psi along the motion
    Psi = sp.Matrix([[1, 0, -S(th)], [0, C(phi), C(th) * S(phi)], [0, -S(phi), C(th) * C(phi)]])
    Psi_dot = sp.zeros(3, 3)
    for q, dq in zip(eta, eta_dot, strict=True):
        Psi_dot += Psi.diff(q) * dq
    Om = Psi * eta_dot

    f1, f2, f3 = k * w1**2, k * w2**2, k * w3**2
    v_B = R.T * v
    f_drag = sp.Matrix([-lin[i] * v_B[i] - quad[i] * sp.Abs(v_B[i]) * v_B[i] for i in range(3)])
    force_B = sp.Matrix([0, side * f3 * S(a), f1 + f2 + f3 * C(a)]) + f_drag
    # eq. (6) plus the effects of §2.9 (side-force roll moment, tail reaction pitch)
    torque_B = sp.Matrix(
        [
            l2 * (f2 - f1) - side * h * f3 * S(a),
            l1 * f3 * C(a) - l3 * (f1 + f2) - react * c * f3 * S(a),
            c * (f1 - f2 - f3 * C(a)) - l1 * f3 * S(a),
        ]
    ) + cp.cross(f_drag)
    # eq. (1): J Omega_dot + Omega x J Omega = tau, then eta_ddot = Psi^-1 (Omega_dot - Psi_dot eta_dot)
    om_dot = J.inv() * (torque_B - Om.cross(J * Om))
    Psi_inv = Psi.inv().applyfunc(sp.trigsimp)  # sympy's own inverse, tidied (keeps the Jacobian small)
    eta_ddot = Psi_inv * (om_dot - Psi_dot * eta_dot)
    v_dot = R * force_B / m - sp.Matrix([0, 0, g])
    actuators = sp.Matrix([(u[0] - w1) / tau_m, (u[1] - w2) / tau_m, (u[2] - w3) / tau_m, (u[3] - a) / tau_s])
    f = sp.Matrix.vstack(v, eta_dot, v_dot, eta_ddot, actuators)
    return sp.lambdify((z, u, prm), (f, f.jacobian(sp.Matrix(z)), f.jacobian(sp.Matrix(u))), modules="numpy", cse=True)


def symbolic_model(params: VehicleParams, mount: Mount):
    """The symbolic model for one vehicle and mount: ``(z, u) -> (f, A, B)`` as float arrays."""
    geo, rot, drag = params.geometry, params.rotor, params.drag
    J = np.array(params.inertia_kgm2)
    assert np.all(J == np.diag(np.diag(J))), "the symbolic model takes a diagonal inertia"
    values = [
        rot.thrust_coeff_Ns2prad2,
        rot.reaction_coeff_m,
        geo.l1_tail_m,
        geo.l2_lateral_m,
        geo.l3_front_m,
        geo.rotor_height_m,
        float(params.effects.tail_side_force),
        float(params.effects.tail_reaction_pitch),
        params.mass_kg,
        params.gravity_mps2,
        rot.time_constant_s,
        params.servo.time_constant_s,
        *drag.linear_Nspm,
        *drag.quadratic_Ns2pm2,
        *drag.center_of_pressure_B_m,
        *np.diag(J),
    ]
    fn = _symbolic_jacobians()

    def evaluate(z0, u0):
        f0, a0, b0 = fn(list(z0), list(u0), values)
        f0, a0, b0 = np.array(f0, dtype=float).ravel(), np.array(a0, dtype=float), np.array(b0, dtype=float)
        if mount == Mount.TESTBED:  # the rig holds the horizontal position: those rows vanish
            held = [0, 1, 6, 7]
            f0[held], a0[held], b0[held] = 0.0, 0.0, 0.0
        return f0, a0, b0

    return evaluate


def ix(name: str) -> int:
    return EULER_STATE_NAMES.index(name)


def test_euler_state_order_is_the_documented_one():
    assert EULER_STATE_NAMES[:6] == ("p_W_x_m", "p_W_y_m", "p_W_z_m", "roll_rad", "pitch_rad", "yaw_rad")
    assert EULER_STATE_NAMES[9:12] == ("roll_rate_radps", "pitch_rate_radps", "yaw_rate_radps")
    assert EULER_STATE_NAMES[12:] == ("omega1_radps", "omega2_radps", "omega3_radps", "tilt_rad")


LIN_CASES = [
    ("jin2017-free", JIN, Mount.FREE),
    ("jin2017-testbed", JIN, Mount.TESTBED),
    ("yang2013-free-drag", YANG.replace(**{"drag.linear_Nspm": [0.3, 0.3, 0.5]}), Mount.FREE),
    (
        "jin2017-free-offsets",
        JIN.replace(
            **{
                "geometry.rotor_height_m": 0.03,
                "drag.linear_Nspm": [0.1, 0.2, 0.3],
                "drag.center_of_pressure_B_m": [0.01, -0.02, 0.05],
            }
        ),
        Mount.FREE,
    ),
]


@pytest.mark.parametrize(("params", "mount"), [c[1:] for c in LIN_CASES], ids=[c[0] for c in LIN_CASES])
def test_numerical_linearization_equals_symbolic_jacobian(params, mount):
    op = trim(params, mount)
    z0 = np.zeros(len(EULER_STATE_NAMES))
    z0[0:3] = op.state[P_W]
    z0[3] = op.roll_rad  # pitch and yaw are 0, rates 0, velocity 0 at the hover
    z0[12:15] = op.omega_radps
    z0[15] = op.tilt_rad
    f0, A_sym, B_sym = symbolic_model(params, mount)(z0, op.command)
    # the independent model agrees that this is an equilibrium
    assert np.abs(f0).max() < 1e-10

    lin = linearize(params, mount=mount)
    assert lin.nstates == len(EULER_STATE_NAMES) and lin.ninputs == 4
    assert list(lin.state_labels) == list(EULER_STATE_NAMES)
    assert_jacobians_agree(lin, A_sym, B_sym, z0, op.command, params)
    # the interesting couplings are really there (so the comparison is not of zeros)
    assert abs(A_sym[ix("yaw_rate_radps"), ix("tilt_rad")]) > 1.0
    assert abs(A_sym[ix("pitch_rate_radps"), ix("omega3_radps")]) > 1e-3
    if mount == Mount.FREE:
        assert abs(A_sym[ix("v_W_y_mps"), ix("roll_rad")]) > 1.0  # g
    else:
        held = [ix(n) for n in ("p_W_x_m", "p_W_y_m", "v_W_x_mps", "v_W_y_mps")]
        assert np.all(lin.A[held] == 0.0)


def test_linearization_away_from_equilibrium_equals_symbolic_jacobian():
    """At a moving, rotating, tilted operating point the Euler-rate terms (Psi_dot, Omega x J Omega)
    and the quadratic drag have non-zero Jacobians, which the hover cannot check."""
    op = trim(YANG)
    z0 = np.array([0.1, -0.2, 1.0, 0.15, -0.2, 0.3, 2.0, -1.5, 0.7, 0.4, -0.5, 0.6, 0, 0, 0, 0.05])
    z0[12:15] = op.omega_radps * np.array([1.02, 0.97, 1.05])
    u0 = op.command + np.array([10.0, -10.0, 5.0, 0.01])
    _, A_sym, B_sym = symbolic_model(YANG, Mount.FREE)(z0, u0)
    lin = linearize(YANG, full_state_from_euler(z0), u0)
    assert_jacobians_agree(lin, A_sym, B_sym, z0, u0, YANG, quad_drag_at_zero=False)
    # velocity-dependent drag and gyroscopic couplings are present
    assert abs(A_sym[ix("v_W_x_mps"), ix("v_W_x_mps")]) > 0.05
    assert abs(A_sym[ix("roll_rate_radps"), ix("roll_rate_radps")]) > 0.05


def assert_jacobians_agree(lin, A_sym, B_sym, z0, u0, params, quad_drag_at_zero=True):
    # Entries are compared relative to 1e-6, plus a floor of 1e-9 of the largest entry of the
    # row after scaling each column by the size of its variable (the difference step is
    # 1e-6 max(1, |z_j|), so round-off scales so).
    for num_, sym, op_point, name in ((lin.A, A_sym, z0, "A"), (lin.B, B_sym, u0, "B")):
        err = np.abs(num_ - sym)
        if name == "A" and quad_drag_at_zero:
            # central differences of q |v| v at v = 0 give -q h instead of 0 (h = 1e-6 m/s)
            quad = 2.0 * max(params.drag.quadratic_Ns2pm2) * 1e-6 / params.mass_kg
            err[6:9, 6:9] = np.maximum(err[6:9, 6:9] - quad, 0.0)
        col_scale = np.maximum(1.0, np.abs(op_point))
        row_scale = (np.abs(sym) * col_scale).max(axis=1, keepdims=True)
        tol = 1e-6 * np.abs(sym) + 1e-9 * row_scale / col_scale
        bad = np.argwhere(err > tol)
        assert bad.size == 0, [(name, EULER_STATE_NAMES[i], j, num_[i, j], sym[i, j]) for i, j in bad[:5]]


# --- python-control simulation of the linear model vs the nonlinear plant -------------------------------


def nonlinear_deviation(params, op, u, x0, n, dt):
    z_op = euler_state_from_full(op.state)
    out = np.empty((n + 1, len(z_op)))
    x = x0.copy()
    out[0] = euler_state_from_full(x) - z_op
    for i in range(n):
        x = rk4_step(x, u, params, dt)
        out[i + 1] = euler_state_from_full(x) - z_op
    return out


def assert_responses_agree(lin_resp, nl_resp, rel=0.01):
    peak = np.abs(lin_resp).max(axis=0)
    err = np.abs(lin_resp - nl_resp).max(axis=0)
    responding = peak > 1e-9
    assert responding.sum() >= 6  # a real multi-channel response, not a comparison of zeros
    for i in np.flatnonzero(responding):
        assert err[i] <= rel * peak[i], (EULER_STATE_NAMES[i], err[i], peak[i])
    # channels the linear model says stay put move only at second order
    assert np.all(err[~responding] < 1e-7)


def test_linear_step_response_matches_nonlinear_simulation():
    """Small command steps (tilt +0.05°, rotor 1 +1 rad/s) for 0.2 s from the free hover."""
    op = trim(JIN)
    sys = linearize(JIN)
    dt, n = 1e-3, 200
    du = np.array([1.0, 0.0, 0.0, math.radians(0.05)])
    T = dt * np.arange(n + 1)
    lin = control.forced_response(sys, T, np.tile(du[:, None], (1, n + 1))).outputs.T
    nl = nonlinear_deviation(JIN, op, op.command + du, op.state, n, dt)
    assert_responses_agree(lin, nl)
    # and the response is of the expected sign: more tilt -> yaw rate of sign(-l1 f3 cos a)
    assert nl[-1, EULER_STATE_NAMES.index("yaw_rate_radps")] < 0.0


def test_linear_initial_response_matches_nonlinear_simulation():
    op = trim(JIN)
    sys = linearize(JIN)
    dz0 = np.zeros(len(EULER_STATE_NAMES))
    dz0[EULER_STATE_NAMES.index("pitch_rad")] = 3e-4
    dz0[EULER_STATE_NAMES.index("roll_rate_radps")] = 0.003
    dz0[EULER_STATE_NAMES.index("v_W_x_mps")] = 0.01
    dz0[EULER_STATE_NAMES.index("omega3_radps")] = 2.0
    x0 = full_state_from_euler(euler_state_from_full(op.state) + dz0)
    assert x0.shape == (STATE_SIZE,) and x0[I_P_Z] == op.state[I_P_Z]
    dt, n = 1e-3, 200
    T = dt * np.arange(n + 1)
    lin = control.initial_response(sys, T, X0=dz0).outputs.T
    nl = nonlinear_deviation(JIN, op, op.command, x0, n, dt)
    assert_responses_agree(lin, nl)
