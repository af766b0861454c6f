"""Physics invariants of the truth plant (:mod:`tricopter.dynamics.plant` and ``integrate``).

Every expected value comes from physics written out here (free fall, conservation laws, the
spec's eq. (6), symmetries of the model), never from an earlier output of the code under test.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tricopter import load_vehicle
from tricopter.dynamics import Mount, derivatives, resolve_ground, rk4_step, rotor_wrench, trim
from tricopter.dynamics.plant import NO_EXTERNAL, drag_wrench, saturate_command
from tricopter.rotation import quat_from_axis_angle, quat_multiply, quat_to_rotmat
from tricopter.state import (
    EXT_FORCE_B,
    EXT_SIZE,
    EXT_TORQUE_B,
    EXT_WIND_W,
    I_P_Z,
    I_TILT,
    I_V_Z,
    INPUT_SIZE,
    OMEGA,
    P_W,
    P_W_XY,
    Q_WB,
    STATE_SIZE,
    U_OMEGA,
    U_TILT,
    V_W,
    V_W_XY,
    W_B,
    make_state,
)

PI = float(np.pi)
JIN = load_vehicle("jin2017")
YANG = load_vehicle("yang2013")
# no rotor thrust (the command may be 0 rad/s) and no drag: a bare rigid body
BARE = JIN.replace(**{"rotor.speed_min_radps": 0.0, "drag.quadratic_Ns2pm2": [0.0, 0.0, 0.0]})

angle_s = st.floats(-PI, PI)
euler_s = st.tuples(angle_s, st.floats(-1.5, 1.5), angle_s)
vec3 = st.tuples(*[st.floats(-3.0, 3.0)] * 3).map(np.array)
omega_s = st.tuples(*[st.floats(0.0, 3200.0)] * 3).map(np.array)
tilt_s = st.floats(-0.7, 0.7)


def full_state(draw_euler, p, v, w, omega, tilt) -> np.ndarray:
    return make_state(p_W_m=p, v_W_mps=v, euler_rad=draw_euler, w_B_radps=w, omega_radps=omega, tilt_rad=tilt)


state_s = st.builds(full_state, euler_s, vec3, vec3, vec3, omega_s, tilt_s)
command_s = st.tuples(*[st.floats(0.0, 4000.0)] * 3, st.floats(-1.0, 1.0)).map(np.array)


def run(x0, u, params, dt_s, n_steps, ext=NO_EXTERNAL, mount=Mount.FREE):
    """States after each of ``n_steps`` raw RK4 steps (no renormalisation), shape (n+1, STATE_SIZE)."""
    xs = np.empty((n_steps + 1, STATE_SIZE))
    xs[0] = x0
    for i in range(n_steps):
        xs[i + 1] = rk4_step(xs[i], u, params, dt_s, ext, mount)
    return xs


# --- free fall --------------------------------------------------------------------------------


@settings(max_examples=10, deadline=None)
@given(euler=euler_s, v0=vec3, tilt=tilt_s)
def test_free_fall_with_rotors_off(euler, v0, tilt):
    """Rotors off and no drag: v = v0 - g t e_z, p = v0 t - g t²/2 e_z, attitude frozen.

    The trajectory is a polynomial of degree 2 in time, which RK4 integrates exactly, so a 10 ms
    step over 1 s checks the model to round-off.
    """
    g = BARE.gravity_mps2
    x0 = make_state(v_W_mps=v0, euler_rad=euler, tilt_rad=tilt)
    dt, n = 0.01, 100
    x = run(x0, np.zeros(INPUT_SIZE), BARE, dt, n)[-1]
    t = dt * n
    e_z = np.array([0.0, 0.0, 1.0])
    np.testing.assert_allclose(x[V_W], v0 - g * t * e_z, atol=1e-12)
    np.testing.assert_allclose(x[P_W], v0 * t - 0.5 * g * t * t * e_z, atol=1e-12)
    np.testing.assert_array_equal(x[W_B], 0.0)
    np.testing.assert_array_equal(x[Q_WB], x0[Q_WB])
    np.testing.assert_array_equal(x[OMEGA], 0.0)


def test_free_fall_at_one_millisecond():
    x0 = make_state(euler_rad=(0.4, -0.3, 2.0))
    xs = run(x0, np.zeros(INPUT_SIZE), BARE, 1e-3, 1000)
    t = 1e-3 * np.arange(1001)
    g = BARE.gravity_mps2
    np.testing.assert_allclose(xs[:, I_V_Z], -g * t, atol=1e-12)
    np.testing.assert_allclose(xs[:, I_P_Z], -0.5 * g * t * t, atol=1e-12)


# --- torque-free rigid body -----------------------------------------------------------------

# asymmetric inertia with products of inertia (principal axes not aligned with B)
TUMBLER = BARE.replace(inertia_kgm2=[[0.015, 0.001, -0.002], [0.001, 0.027, 0.0005], [-0.002, 0.0005, 0.016]])


def momentum_and_energy(x: np.ndarray, J: np.ndarray) -> tuple[np.ndarray, float]:
    w = x[W_B]
    return quat_to_rotmat(x[Q_WB]) @ J @ w, 0.5 * w @ J @ w


def test_torque_free_spin_conserves_momentum_and_energy_with_fourth_order_error():
    """A tumbling body (about 8 rad/s on all axes) for T = 2 s at dt = 20, 10, 5 ms.

    RK4 is not symplectic, so the invariants drift by O(dt^4): halving the step must cut the
    drift by about 2^4 = 16. The quaternion is never renormalised; its norm drifts by
    O(|w| dt)^6 per step, below 1e-9 at 5 ms.
    """
    J = TUMBLER.J
    x0 = make_state(euler_rad=(0.3, -0.2, 1.0), w_B_radps=(4.0, -3.0, 6.0))
    L0, E0 = momentum_and_energy(x0, J)
    T = 2.0
    dL, dE = [], []
    for dt in (0.02, 0.01, 0.005):
        xs = run(x0, np.zeros(INPUT_SIZE), TUMBLER, dt, round(T / dt))
        L, E = momentum_and_energy(xs[-1], J)
        dL.append(np.linalg.norm(L - L0) / np.linalg.norm(L0))
        dE.append(abs(E - E0) / E0)
        # the body really tumbles: its rate in B changes a lot
        assert np.linalg.norm(xs[-1, W_B] - x0[W_B]) > 1.0
    q_norm = np.linalg.norm(xs[:, Q_WB], axis=1)
    assert np.max(np.abs(q_norm - 1.0)) < 1e-9
    # well above round-off at the finest step, so the ratios mean something
    assert dL[-1] > 1e-12 and dE[-1] > 1e-12
    assert dL[-1] < 1e-8 and dE[-1] < 1e-8
    for errs in (dL, dE):
        ratios = np.array(errs[:-1]) / np.array(errs[1:])
        assert np.all((ratios > 10.0) & (ratios < 22.0)), ratios


# --- rotor wrench (spec eq. 6) ------------------------------------------------------------------


def effects(params, side: bool, pitch: bool, height: float = 0.0):
    return params.replace(
        **{"effects.tail_side_force": side, "effects.tail_reaction_pitch": pitch, "geometry.rotor_height_m": height}
    )


@settings(max_examples=40, deadline=None)
@given(omega=omega_s, tilt=tilt_s, side=st.booleans(), pitch=st.booleans())
def test_rotor_wrench_is_spec_eq6(omega, tilt, side, pitch):
    p = effects(JIN, side, pitch)
    force, torque = rotor_wrench(omega, tilt, p)
    k, c = p.rotor.thrust_coeff_Ns2prad2, p.rotor.reaction_coeff_m
    l1, l2, l3 = 0.06, 0.14, 0.19
    f1, f2, f3 = k * omega**2
    sa, ca = np.sin(tilt), np.cos(tilt)
    eq6 = np.array([l2 * (f2 - f1), l1 * f3 * ca - l3 * (f1 + f2), c * (f1 - f2 - f3 * ca) - l1 * f3 * sa])
    if pitch:
        eq6[1] -= c * f3 * sa
    scale = k * 3200.0**2 * 0.2
    np.testing.assert_allclose(torque, eq6, rtol=1e-13, atol=1e-15 * scale)
    np.testing.assert_allclose(force, [0.0, f3 * sa if side else 0.0, f1 + f2 + f3 * ca], rtol=1e-13, atol=1e-15)


@settings(max_examples=40, deadline=None)
@given(omega=omega_s, tilt=tilt_s, height=st.floats(-0.05, 0.05))
def test_rotor_wrench_is_sum_of_moments_about_the_centre_of_mass(omega, tilt, height):
    """With every effect on, the torque is sum r_i x F_i plus the reaction torques of spec §0."""
    p = effects(JIN, True, True, height)
    k, c = p.rotor.thrust_coeff_Ns2prad2, p.rotor.reaction_coeff_m
    f = k * omega**2
    n3 = np.array([0.0, np.sin(tilt), np.cos(tilt)])
    ez = np.array([0.0, 0.0, 1.0])
    r = np.array([[0.19, -0.14, height], [0.19, 0.14, height], [-0.06, 0.0, height]])
    forces = [f[0] * ez, f[1] * ez, f[2] * n3]
    torque = sum(np.cross(ri, fi) for ri, fi in zip(r, forces, strict=True))
    torque = torque + c * f[0] * ez - c * f[1] * ez - c * f[2] * n3
    force, tau = rotor_wrench(omega, tilt, p)
    np.testing.assert_allclose(force, sum(forces), rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(tau, torque, rtol=1e-12, atol=1e-14)


@settings(max_examples=40, deadline=None)
@given(omega=omega_s, tilt=tilt_s)
def test_swapping_front_rotors_flips_roll_and_the_c_term_of_yaw(omega, tilt):
    swapped = omega[[1, 0, 2]]
    force, tau = rotor_wrench(omega, tilt, JIN)
    force_s, tau_s = rotor_wrench(swapped, tilt, JIN)
    k, c = JIN.rotor.thrust_coeff_Ns2prad2, JIN.rotor.reaction_coeff_m
    f1, f2, _ = k * omega**2
    np.testing.assert_allclose(tau_s[0], -tau[0], rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(tau_s[1], tau[1], rtol=1e-12, atol=1e-15)
    # only the c (f1 - f2) part of yaw = c (f1 - f2 - f3 cos a) - l1 f3 sin a changes sign
    np.testing.assert_allclose(tau_s[2], tau[2] - 2.0 * c * (f1 - f2), rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(force_s, force, rtol=1e-13, atol=1e-15)


# --- mirror symmetry about the B_x-B_z plane -----------------------------------------------------

M = np.diag([1.0, -1.0, 1.0])


def mirror_state(x: np.ndarray) -> np.ndarray:
    """The state seen in the mirror y -> -y (in W and in B): rotor 1 and 2 swap, tilt flips."""
    y = x.copy()
    y[P_W] = M @ x[P_W]
    y[V_W] = M @ x[V_W]
    w, qx, qy, qz = x[Q_WB]
    y[Q_WB] = [w, -qx, qy, -qz]  # R -> M R M
    y[W_B] = -M @ x[W_B]  # an axial vector
    y[OMEGA] = x[OMEGA][[1, 0, 2]]
    y[I_TILT] = -x[I_TILT]
    return y


def mirror_command(u: np.ndarray) -> np.ndarray:
    out = u.copy()
    out[U_OMEGA] = u[U_OMEGA][[1, 0, 2]]
    out[U_TILT] = -u[U_TILT]
    return out


def mirror_ext(e: np.ndarray) -> np.ndarray:
    out = e.copy()
    out[EXT_FORCE_B] = M @ e[EXT_FORCE_B]
    out[EXT_TORQUE_B] = -M @ e[EXT_TORQUE_B]
    out[EXT_WIND_W] = M @ e[EXT_WIND_W]
    return out


# A mirror-symmetric vehicle: no reaction torques (the tail rotor's spin has no mirror image),
# inertia with J_xy = J_yz = 0, centre of pressure in the plane of symmetry.
MIRROR = JIN.replace(
    **{
        "rotor.reaction_coeff_m": 0.0,
        "inertia_kgm2": [[0.015, 0.0, 0.002], [0.0, 0.027, 0.0], [0.002, 0.0, 0.016]],
        "drag.linear_Nspm": [0.05, 0.1, 0.2],
        "drag.center_of_pressure_B_m": [0.01, 0.0, 0.03],
        "geometry.rotor_height_m": 0.02,
    }
)
ext_s = st.tuples(*[st.floats(-2.0, 2.0)] * EXT_SIZE).map(np.array)


def test_mirror_map_is_the_reflection_of_the_attitude():
    q = quat_from_axis_angle([0.3, -0.5, 0.8], 1.1)
    x = make_state()
    x[Q_WB] = q
    np.testing.assert_allclose(quat_to_rotmat(mirror_state(x)[Q_WB]), M @ quat_to_rotmat(q) @ M, atol=1e-15)


@settings(max_examples=40, deadline=None)
@given(x=state_s, u=command_s, ext=ext_s, mount=st.sampled_from(Mount))
def test_plant_is_mirror_symmetric_without_reaction_torques(x, u, ext, mount):
    xdot = derivatives(x, u, MIRROR, ext, mount)
    xdot_m = derivatives(mirror_state(x), mirror_command(u), MIRROR, mirror_ext(ext), mount)
    np.testing.assert_allclose(xdot_m, mirror_state(xdot), rtol=1e-10, atol=1e-10)


def test_mirror_symmetry_needs_mirrored_reaction_torques():
    """With c > 0 the tail rotor's reaction torque has no mirror image: yaw does not flip."""
    p = MIRROR.replace(**{"rotor.reaction_coeff_m": 0.01})
    x = make_state(omega_radps=(900.0, 1100.0, 2100.0), tilt_rad=-0.05)
    u = np.array([*x[OMEGA], x[I_TILT]])
    xdot = derivatives(x, u, p)
    xdot_m = derivatives(mirror_state(x), mirror_command(u), p)
    # yaw acceleration: -c f3 cos a does not change sign under the mirror
    assert abs(xdot_m[W_B][2] + xdot[W_B][2]) > 1e-2 * abs(xdot[W_B][2])
    # but roll flips and the vertical acceleration stays: as in the c = 0 case
    np.testing.assert_allclose(xdot_m[I_V_Z], xdot[I_V_Z], rtol=1e-12)


# --- external wrench and wind ---------------------------------------------------------------------

wrench_s = st.tuples(*[st.floats(-5.0, 5.0)] * 6).map(np.array)


def ext_from(wrench: np.ndarray, wind=(0.0, 0.0, 0.0)) -> np.ndarray:
    e = np.zeros(EXT_SIZE)
    e[EXT_FORCE_B] = wrench[:3]
    e[EXT_TORQUE_B] = wrench[3:]
    e[EXT_WIND_W] = wind
    return e


@settings(max_examples=40, deadline=None)
@given(x=state_s, u=command_s, w1=wrench_s, w2=wrench_s)
def test_disturbance_wrenches_superpose(x, u, w1, w2):
    d = [derivatives(x, u, JIN, ext_from(w)) for w in (w1 + w2, w1, w2, np.zeros(6))]
    combo = d[0] - d[1] - d[2] + d[3]
    np.testing.assert_allclose(combo[V_W], 0.0, atol=1e-12)
    np.testing.assert_allclose(combo[W_B], 0.0, atol=1e-10)
    # and each enters as it should: force R f / m, torque J^-1 tau
    R = quat_to_rotmat(x[Q_WB])
    np.testing.assert_allclose(d[1][V_W] - d[3][V_W], R @ w1[:3] / JIN.mass_kg, atol=1e-12)
    np.testing.assert_allclose(d[1][W_B] - d[3][W_B], JIN.J_inv @ w1[3:], atol=1e-10)


WINDY = YANG.replace(**{"drag.linear_Nspm": [0.3, 0.4, 0.5], "drag.center_of_pressure_B_m": [0.02, -0.01, 0.05]})


@settings(max_examples=40, deadline=None)
@given(x=state_s, u=command_s, wind=vec3.map(lambda v: 3.0 * v))
def test_wind_acts_as_the_opposite_ground_velocity(x, u, wind):
    x_still, x_moving = x.copy(), x.copy()
    x_still[V_W] = 0.0
    x_moving[V_W] = -wind
    d_wind = derivatives(x_still, u, WINDY, ext_from(np.zeros(6), wind))
    d_move = derivatives(x_moving, u, WINDY, NO_EXTERNAL)
    rows = np.ones(STATE_SIZE, bool)
    rows[P_W] = False
    np.testing.assert_allclose(d_wind[rows], d_move[rows], rtol=1e-12, atol=1e-12)
    # the wind is felt at all: the drag changes the acceleration (when there is wind)
    if np.linalg.norm(wind) > 0.5:
        d_calm = derivatives(x_still, u, WINDY, NO_EXTERNAL)
        assert np.linalg.norm(d_wind[V_W] - d_calm[V_W]) > 1e-3


@settings(max_examples=40, deadline=None)
@given(v_rel=vec3.map(lambda v: 4.0 * v), euler=euler_s)
def test_drag_force_and_its_moment_about_the_centre_of_mass(v_rel, euler):
    """F_B = -lin v - quad |v| v per body axis, applied at the centre of pressure."""
    lin, quad = np.array([0.3, 0.4, 0.5]), np.array([0.25, 0.25, 0.5])
    cp = np.array([0.02, -0.01, 0.05])
    force_expected = -lin * v_rel - quad * np.abs(v_rel) * v_rel
    force, torque = drag_wrench(v_rel, WINDY)
    np.testing.assert_allclose(force, force_expected, rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(torque, np.cross(cp, force_expected), rtol=1e-12, atol=1e-15)
    # in the plant: a body at rest with rotors off in a wind w feels v_rel_B = R^T (0 - w)
    p = WINDY.replace(**{"rotor.speed_min_radps": 0.0})
    x = make_state(euler_rad=euler)
    R = quat_to_rotmat(x[Q_WB])
    wind = -R @ v_rel
    xdot = derivatives(x, np.zeros(INPUT_SIZE), p, ext_from(np.zeros(6), wind))
    np.testing.assert_allclose(xdot[W_B], p.J_inv @ np.cross(cp, force_expected), rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(
        xdot[V_W], R @ force_expected / p.mass_kg - [0.0, 0.0, p.gravity_mps2], rtol=1e-10, atol=1e-12
    )


# --- yaw equivariance -------------------------------------------------------------------------------


@pytest.mark.parametrize("psi", [0.7, -2.5])
def test_yaw_rotated_start_gives_yaw_rotated_trajectory(psi):
    """Gravity is along W_z and drag acts in B: a yaw rotation of W commutes with the flow."""
    op = trim(JIN)
    u = op.command + np.array([15.0, -25.0, 10.0, 0.03])
    x0 = make_state(
        p_W_m=(0.3, -0.2, 1.0),
        v_W_mps=(1.5, -0.8, 0.4),
        euler_rad=(0.1, -0.2, 0.4),
        w_B_radps=(0.3, -0.4, 0.6),
        omega_radps=op.omega_radps * 1.05,
        tilt_rad=0.02,
    )
    Rz = np.array([[np.cos(psi), -np.sin(psi), 0.0], [np.sin(psi), np.cos(psi), 0.0], [0.0, 0.0, 1.0]])
    y0 = x0.copy()
    y0[P_W] = Rz @ x0[P_W]
    y0[V_W] = Rz @ x0[V_W]
    y0[Q_WB] = quat_multiply(quat_from_axis_angle([0, 0, 1], psi), x0[Q_WB])
    dt, n = 0.005, 400
    xs = run(x0, u, JIN, dt, n)
    ys = run(y0, u, JIN, dt, n)
    x, y = xs[-1], ys[-1]
    # the run really moves and turns
    assert np.linalg.norm(x[P_W] - x0[P_W]) > 1.0
    assert np.linalg.norm(x[W_B] - x0[W_B]) > 0.5
    np.testing.assert_allclose(y[P_W], Rz @ x[P_W], atol=1e-9)
    np.testing.assert_allclose(y[V_W], Rz @ x[V_W], atol=1e-9)
    np.testing.assert_allclose(y[W_B], x[W_B], atol=1e-9)
    np.testing.assert_allclose(quat_to_rotmat(y[Q_WB]), Rz @ quat_to_rotmat(x[Q_WB]), atol=1e-9)
    np.testing.assert_allclose(y[OMEGA], x[OMEGA], rtol=1e-12)
    np.testing.assert_allclose(y[I_TILT], x[I_TILT], rtol=1e-12)


# --- test-bed mount -----------------------------------------------------------------------------------


def test_testbed_holds_horizontal_position_and_velocity():
    op = trim(JIN, Mount.TESTBED)
    x0 = make_state(
        p_W_m=(0.2, -0.3, 1.0),
        v_W_mps=(0.5, -0.4, 0.0),
        euler_rad=(0.2, 0.1, 0.3),
        w_B_radps=(0.2, -0.1, 0.3),
        omega_radps=op.omega_radps,
        tilt_rad=op.tilt_rad,
    )
    u = op.command * np.array([1.1, 1.1, 1.1, 1.0])
    ext = ext_from(np.array([4.0, 6.0, 1.0, 0.01, -0.02, 0.01]), wind=(5.0, -3.0, 0.0))
    xs = run(x0, u, JIN, 0.005, 200, ext, Mount.TESTBED)
    np.testing.assert_array_equal(xs[:, P_W_XY], np.broadcast_to(x0[P_W_XY], (201, 2)))
    np.testing.assert_array_equal(xs[:, V_W_XY], np.broadcast_to(x0[V_W_XY], (201, 2)))
    assert xs[-1, I_P_Z] - x0[I_P_Z] > 0.1  # more thrust than weight: it climbs
    # the same push in free flight moves the vehicle sideways
    free = run(x0, u, JIN, 0.005, 200, ext, Mount.FREE)
    assert np.linalg.norm(free[-1, P_W_XY] - x0[P_W_XY]) > 0.5


# --- actuators -------------------------------------------------------------------------------------


@pytest.mark.parametrize("params", [JIN, YANG], ids=["jin2017", "yang2013"])
def test_first_order_lags_reach_63_percent_in_one_time_constant(params):
    lo, hi = params.rotor.speed_min_radps, params.rotor.speed_max_radps
    w_start, w_cmd = lo + 0.2 * (hi - lo), lo + 0.7 * (hi - lo)
    tilt_cmd = 0.1 * params.servo.rate_max_radps * params.servo.time_constant_s  # rate limit inactive
    x0 = make_state(omega_radps=(w_start,) * 3, tilt_rad=0.0)
    u = np.array([w_cmd, w_cmd, w_cmd, tilt_cmd])
    dt = 1e-4
    tau_m, tau_s = params.rotor.time_constant_s, params.servo.time_constant_s
    xm = run(x0, u, params, dt, round(tau_m / dt), mount=Mount.TESTBED)[-1]
    xs = run(x0, u, params, dt, round(tau_s / dt), mount=Mount.TESTBED)[-1]
    frac_m = (xm[OMEGA] - w_start) / (w_cmd - w_start)
    frac_s = xs[I_TILT] / tilt_cmd
    np.testing.assert_allclose(frac_m, 1.0 - np.exp(-1.0), rtol=1e-9)
    np.testing.assert_allclose(frac_s, 1.0 - np.exp(-1.0), rtol=1e-9)
    assert abs(frac_m[0] - 0.632) < 1e-3


def test_commands_beyond_limits_are_saturated():
    p = JIN
    u = np.array([5000.0, -50.0, 1e5, 2.0])
    sat = saturate_command(u, p)
    np.testing.assert_array_equal(sat, [3200.0, 100.0, 3200.0, np.radians(40.0)])
    np.testing.assert_array_equal(saturate_command(-u, p)[U_TILT], -np.radians(40.0))
    x0 = make_state(omega_radps=(1000.0, 1000.0, 1000.0))
    xs = run(x0, u, p, 2e-3, 250, mount=Mount.TESTBED)  # 0.5 s = 16 motor time constants
    assert np.all(xs[:, OMEGA] <= 3200.0 + 1e-9) and np.all(xs[:, OMEGA] >= 100.0 - 1e-9)
    assert np.all(np.abs(xs[:, I_TILT]) <= p.servo.tilt_max_rad + 1e-12)
    np.testing.assert_allclose(xs[-1, OMEGA], [3200.0, 100.0, 3200.0], rtol=1e-6)
    np.testing.assert_allclose(xs[-1, I_TILT], np.radians(40.0), rtol=1e-6)


def test_servo_rate_limit_holds():
    p = JIN
    rate_max = p.servo.rate_max_radps
    x0 = make_state(omega_radps=(1000.0,) * 3, tilt_rad=-0.3)
    u = np.array([1000.0, 1000.0, 1000.0, 0.6])  # a lag alone would start at 30 rad/s
    assert (0.6 + 0.3) / p.servo.time_constant_s > 3 * rate_max
    dt = 1e-3
    xs = run(x0, u, p, dt, 200, mount=Mount.TESTBED)
    rates = np.diff(xs[:, I_TILT]) / dt
    assert np.max(np.abs(rates)) <= rate_max * (1.0 + 1e-12)
    np.testing.assert_allclose(rates[0], rate_max, rtol=1e-12)  # the limit is active at first
    assert abs(xs[-1, I_TILT] - 0.6) < 0.01  # and the servo still gets there


# --- ground contact ----------------------------------------------------------------------------------


def test_ground_keeps_an_underpowered_vehicle_still():
    op = trim(JIN)
    omega = op.omega_radps * 0.7  # about half the hover thrust
    x0 = make_state(p_W_m=(0.4, -0.2, 0.0), euler_rad=(0.01, -0.02, 0.5), omega_radps=omega, tilt_rad=op.tilt_rad)
    u = np.concatenate([omega, [op.tilt_rad]])
    dt = 2e-3
    x = x0
    for _ in range(100):
        x, contact = resolve_ground(x, rk4_step(x, u, JIN, dt))
        assert contact.in_contact
        # resting: it only "arrives" with the speed gained within the step
        assert contact.impact_speed_mps == 0.0
    np.testing.assert_array_equal(x[P_W], x0[P_W])
    np.testing.assert_array_equal(x[Q_WB], x0[Q_WB])
    np.testing.assert_array_equal(x[V_W], 0.0)
    np.testing.assert_array_equal(x[W_B], 0.0)
    # with more thrust than weight the next step leaves the ground by itself
    u_up = np.concatenate([op.omega_radps * 1.2, [op.tilt_rad]])
    x_up = x.copy()
    x_up[OMEGA] = u_up[U_OMEGA]
    x_new, contact = resolve_ground(x_up, rk4_step(x_up, u_up, JIN, dt))
    assert not contact.in_contact and x_new[I_P_Z] > 0.0


def test_ground_reports_the_impact_speed_of_a_drop():
    h, dt = 1.0, 1e-3
    g = BARE.gravity_mps2
    x = make_state(p_W_m=(0.0, 0.0, h))
    u = np.zeros(INPUT_SIZE)
    for _ in range(1000):
        x, contact = resolve_ground(x, rk4_step(x, u, BARE, dt))
        if contact.in_contact:
            break
    assert contact.in_contact
    v_impact = np.sqrt(2.0 * g * h)  # 4.43 m/s
    assert v_impact <= contact.impact_speed_mps <= v_impact + g * dt
    assert x[I_P_Z] == 0.0 and np.all(x[V_W] == 0.0)
