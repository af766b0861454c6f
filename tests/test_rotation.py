"""Quaternion, Euler-angle and frame-convention helpers of :mod:`tricopter.rotation`.

Every expectation is built independently of the code under test: rotation matrices by hand from
elementary rotations, scipy's ``Rotation`` for the scalar-last order, and finite differences for
every derivative.
"""

from __future__ import annotations

import numba as nb
import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation, Slerp

from tricopter.rotation import (
    EULER_MEMO_SIZE,
    enu_to_ned,
    euler_from_quat,
    euler_of_state_core,
    euler_rate_matrix,
    euler_rate_matrix_dot,
    euler_rate_matrix_inv,
    ned_to_enu,
    quat_conjugate,
    quat_derivative,
    quat_flu_enu_to_frd_ned,
    quat_frd_ned_to_flu_enu,
    quat_from_axis_angle,
    quat_from_euler,
    quat_from_scalar_last,
    quat_midpoint_core,
    quat_multiply,
    quat_normalize,
    quat_to_rotmat,
    quat_to_scalar_last,
    rotmat_from_euler,
    specific_force_body_core,
)

SETTINGS = settings(max_examples=60, deadline=None)
PI = float(np.pi)

roll_s = st.floats(-PI + 1e-3, PI - 1e-3)
yaw_s = st.floats(-PI + 1e-3, PI - 1e-3)
pitch_s = st.floats(np.radians(-89.0), np.radians(89.0))
euler_s = st.tuples(roll_s, pitch_s, yaw_s).map(np.array)
rate_s = st.tuples(*[st.floats(-5.0, 5.0)] * 3).map(np.array)
unit_quat_s = (
    st.tuples(*[st.floats(-1.0, 1.0)] * 4)
    .filter(lambda q: np.linalg.norm(q) > 0.1)
    .map(lambda q: np.array(q) / np.linalg.norm(q))
)
vec_s = st.tuples(*[st.floats(-10.0, 10.0)] * 3).map(np.array)


def rx(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def ry(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rz(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def vee(S: np.ndarray) -> np.ndarray:
    """Vector of a (near) skew-symmetric matrix, averaging the two copies of each entry."""
    return 0.5 * np.array([S[2, 1] - S[1, 2], S[0, 2] - S[2, 0], S[1, 0] - S[0, 1]])


@SETTINGS
@given(euler_s)
def test_euler_quaternion_round_trip(euler):
    q = quat_from_euler(euler)
    assert abs(np.linalg.norm(q) - 1.0) < 1e-14
    np.testing.assert_allclose(euler_from_quat(q), euler, atol=1e-9)


@SETTINGS
@given(unit_quat_s)
def test_quaternion_euler_round_trip_up_to_sign(q):
    assume(abs(quat_to_rotmat(q)[2, 0]) < np.sin(np.radians(89.0)))  # |pitch| < 89°
    q_back = quat_from_euler(euler_from_quat(q))
    # q and -q are the same attitude
    sign = 1.0 if q_back @ q >= 0.0 else -1.0
    np.testing.assert_allclose(sign * q_back, q, atol=1e-9)


@SETTINGS
@given(euler_s)
def test_rotmat_from_euler_is_rz_ry_rx(euler):
    roll, pitch, yaw = euler
    expected = rz(yaw) @ ry(pitch) @ rx(roll)
    np.testing.assert_allclose(rotmat_from_euler(euler), expected, atol=1e-13)


def test_elementary_rotations_have_the_documented_sense():
    # a positive yaw turns body x (forward) towards world y (left); positive roll lifts body y
    # (left) towards world z; positive pitch turns body x towards world -z (nose down)
    np.testing.assert_allclose(rotmat_from_euler([0, 0, PI / 2]) @ [1, 0, 0], [0, 1, 0], atol=1e-15)
    np.testing.assert_allclose(rotmat_from_euler([PI / 2, 0, 0]) @ [0, 1, 0], [0, 0, 1], atol=1e-15)
    np.testing.assert_allclose(rotmat_from_euler([0, PI / 2, 0]) @ [1, 0, 0], [0, 0, -1], atol=1e-15)


@SETTINGS
@given(unit_quat_s)
def test_rotmat_matches_scipy_and_is_orthonormal(q):
    R = quat_to_rotmat(q)
    np.testing.assert_allclose(R, Rotation.from_quat(quat_to_scalar_last(q)).as_matrix(), atol=1e-12)
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
    assert abs(np.linalg.det(R) - 1.0) < 1e-12


@SETTINGS
@given(unit_quat_s)
def test_euler_matches_scipy_intrinsic_zyx(q):
    r = Rotation.from_quat(quat_to_scalar_last(q))
    assume(abs(r.as_matrix()[2, 0]) < np.sin(np.radians(89.0)))  # away from gimbal lock
    yaw, pitch, roll = r.as_euler("ZYX")
    diff = euler_from_quat(q) - [roll, pitch, yaw]
    # roll and yaw are compared modulo 2 pi (both sides may pick either end of (-pi, pi])
    np.testing.assert_allclose(np.angle(np.exp(1j * diff)), 0.0, atol=1e-9)


@SETTINGS
@given(unit_quat_s, unit_quat_s)
def test_quaternion_product_composes_rotations(p, q):
    np.testing.assert_allclose(quat_to_rotmat(quat_multiply(p, q)), quat_to_rotmat(p) @ quat_to_rotmat(q), atol=1e-12)
    np.testing.assert_allclose(quat_multiply(q, quat_conjugate(q)), [1, 0, 0, 0], atol=1e-14)


@SETTINGS
@given(vec_s.filter(lambda a: np.linalg.norm(a) > 1e-3), st.floats(-PI, PI))
def test_axis_angle_rotates_about_the_axis(axis, angle):
    R = quat_to_rotmat(quat_from_axis_angle(axis, angle))
    n = axis / np.linalg.norm(axis)
    # Rodrigues' formula, written out by hand
    K = np.array([[0.0, -n[2], n[1]], [n[2], 0.0, -n[0]], [-n[1], n[0], 0.0]])
    expected = np.eye(3) + np.sin(angle) * K + (1.0 - np.cos(angle)) * K @ K
    np.testing.assert_allclose(R, expected, atol=1e-12)


def test_batched_inputs_agree_with_single_ones():
    rng = np.random.default_rng(1)
    e = rng.uniform(-1.2, 1.2, size=(2, 5, 3))
    q = quat_from_euler(e)
    assert q.shape == (2, 5, 4)
    assert quat_to_rotmat(q).shape == (2, 5, 3, 3)
    np.testing.assert_allclose(quat_to_rotmat(q)[1, 3], quat_to_rotmat(quat_from_euler(e[1, 3])), atol=0)
    np.testing.assert_allclose(euler_rate_matrix(e)[0, 2], euler_rate_matrix(e[0, 2]), atol=0)
    np.testing.assert_allclose(euler_from_quat(q), e, atol=1e-12)


@SETTINGS
@given(unit_quat_s, rate_s)
def test_quat_derivative_matches_finite_difference(q0, w_B):
    # with a constant body rate, q(t) = q0 ⊗ exp(w_B t / 2)
    def q_at(t: float) -> np.ndarray:
        angle = np.linalg.norm(w_B) * t
        if angle == 0.0:
            return q0
        return quat_multiply(q0, quat_from_axis_angle(w_B, angle))

    h = 1e-5
    fd = (q_at(h) - q_at(-h)) / (2.0 * h)
    np.testing.assert_allclose(quat_derivative(q0, w_B), fd, atol=1e-8)
    # the derivative is tangent to the unit sphere
    assert abs(q0 @ quat_derivative(q0, w_B)) < 1e-14


@SETTINGS
@given(euler_s.filter(lambda e: abs(e[1]) < np.radians(85.0)), rate_s)
def test_psi_maps_euler_rates_to_body_rates(euler, euler_dot):
    # w_B from the attitude itself: S(w_B) = R^T Rdot, Rdot by central differences along euler_dot
    h = 1e-6
    r_dot = (rotmat_from_euler(euler + h * euler_dot) - rotmat_from_euler(euler - h * euler_dot)) / (2.0 * h)
    w_B = vee(rotmat_from_euler(euler).T @ r_dot)
    np.testing.assert_allclose(euler_rate_matrix(euler) @ euler_dot, w_B, atol=1e-7)


@SETTINGS
@given(euler_s.filter(lambda e: abs(e[1]) < np.radians(85.0)))
def test_psi_inverse_and_determinant(euler):
    psi = euler_rate_matrix(euler)
    psi_inv = euler_rate_matrix_inv(euler)
    np.testing.assert_allclose(psi @ psi_inv, np.eye(3), atol=1e-11)
    np.testing.assert_allclose(psi_inv @ psi, np.eye(3), atol=1e-11)
    # spec §2.1: det Psi = cos(pitch)
    assert abs(np.linalg.det(psi) - np.cos(euler[1])) < 1e-12


@SETTINGS
@given(euler_s.filter(lambda e: abs(e[1]) < np.radians(85.0)), rate_s)
def test_psi_dot_matches_numerical_derivative(euler, euler_dot):
    h = 1e-6
    fd = (euler_rate_matrix(euler + h * euler_dot) - euler_rate_matrix(euler - h * euler_dot)) / (2.0 * h)
    np.testing.assert_allclose(euler_rate_matrix_dot(euler, euler_dot), fd, atol=1e-8)


@SETTINGS
@given(unit_quat_s)
def test_scalar_last_round_trip(q):
    q_xyzw = quat_to_scalar_last(q)
    np.testing.assert_array_equal(q_xyzw, [q[1], q[2], q[3], q[0]])
    np.testing.assert_array_equal(quat_from_scalar_last(q_xyzw), q)


@SETTINGS
@given(vec_s)
def test_enu_ned_vector_conversion(v):
    np.testing.assert_array_equal(enu_to_ned(v), [v[1], v[0], -v[2]])
    np.testing.assert_array_equal(ned_to_enu(enu_to_ned(v)), v)


@SETTINGS
@given(unit_quat_s)
def test_ned_frd_quaternion_round_trip(q):
    q_ned = quat_flu_enu_to_frd_ned(q)
    assert abs(np.linalg.norm(q_ned) - 1.0) < 1e-14
    np.testing.assert_allclose(quat_frd_ned_to_flu_enu(q_ned), q, atol=1e-14)


@SETTINGS
@given(unit_quat_s, vec_s)
def test_ned_frd_attitude_rotates_the_same_physical_vector(q, b_flu):
    # the same physical body vector, in FRD body axes, mapped to NED, must equal the FLU vector
    # mapped to ENU and then converted to NED
    b_frd = b_flu * np.array([1.0, -1.0, -1.0])
    lhs = quat_to_rotmat(quat_flu_enu_to_frd_ned(q)) @ b_frd
    rhs = enu_to_ned(quat_to_rotmat(q) @ b_flu)
    np.testing.assert_allclose(lhs, rhs, atol=1e-12)


def test_identity_attitude_in_ned_faces_east_level():
    # identity q_WB: body forward = ENU x = east, body up = world up
    q_ned = quat_flu_enu_to_frd_ned(np.array([1.0, 0.0, 0.0, 0.0]))
    R = quat_to_rotmat(q_ned)
    np.testing.assert_allclose(R @ [1, 0, 0], [0, 1, 0], atol=1e-15)  # forward = NED east
    np.testing.assert_allclose(R @ [0, 0, 1], [0, 0, 1], atol=1e-15)  # FRD down = NED down
    # heading 90° in the autopilot's Z-Y-X angles, level
    np.testing.assert_allclose(euler_from_quat(q_ned), [0.0, 0.0, PI / 2], atol=1e-14)


def test_quat_normalize():
    q = quat_normalize(np.array([[2.0, 0.0, 0.0, 0.0], [1.0, 1.0, 1.0, 1.0]]))
    np.testing.assert_allclose(q, [[1, 0, 0, 0], [0.5, 0.5, 0.5, 0.5]], atol=1e-15)


def test_wrap_angle_range_and_identity():
    from tricopter.rotation import wrap_angle

    a = np.linspace(-20.0, 20.0, 4001)
    w = wrap_angle(a)
    assert np.all((w > -np.pi) & (w <= np.pi))
    np.testing.assert_allclose(np.cos(w), np.cos(a), atol=1e-12)
    np.testing.assert_allclose(np.sin(w), np.sin(a), atol=1e-12)
    assert wrap_angle(-np.pi) == pytest.approx(np.pi)
    assert isinstance(wrap_angle(0.5), float)


def test_the_midpoint_of_two_attitudes_is_slerps_and_the_specific_force_is_scipys_rotation():
    """The IMU's two cores against SciPy's rotations (scalar-last there): the normalised sum of
    two unit quaternions is the slerp at one half, exactly (the bisector on the unit sphere), and
    the specific force is the world acceleration plus g, seen in the body axes."""
    rng = np.random.default_rng(11)
    for _ in range(50):
        a = quat_normalize(rng.normal(size=4))
        b = quat_normalize(a + 0.3 * rng.normal(size=4))
        if a @ b < 0.0:
            b = -b
        half = Slerp([0.0, 1.0], Rotation.from_quat(quat_to_scalar_last(np.stack([a, b]))))(0.5)
        mid = np.array(quat_midpoint_core(*a, *b))
        np.testing.assert_allclose(np.abs(mid @ quat_from_scalar_last(half.as_quat())), 1.0, atol=1e-12)
        acc = rng.normal(size=3) * 5.0
        f = np.array(specific_force_body_core(*mid, *acc, 9.80665))
        expected = Rotation.from_quat(quat_to_scalar_last(mid)).inv().apply(acc + np.array([0.0, 0.0, 9.80665]))
        np.testing.assert_allclose(f, expected, atol=1e-12)
    level = np.array([1.0, 0.0, 0.0, 0.0])
    assert specific_force_body_core(*level, 0.0, 0.0, 0.0, 9.81) == (0.0, 0.0, 9.81)  # at rest: g, up


@nb.njit(cache=True)
def _euler_memo(memo, q):
    return euler_of_state_core(memo, q[0], q[1], q[2], q[3])


def test_the_euler_memo_is_the_angles_of_its_quaternion():
    """The memo answers a repeated quaternion from what it keeps, and any other by computing (then
    keeps that): planted angles come back for their own quaternion only; a zero memo, the
    state of a fresh record, is consistent; a NaN quaternion is computed each time."""
    rng = np.random.default_rng(4)
    memo = np.zeros(EULER_MEMO_SIZE)
    assert _euler_memo(memo, np.zeros(4)) == (0.0, 0.0, 0.0)
    for _ in range(50):
        q = quat_normalize(rng.standard_normal(4))
        expected = euler_from_quat(q)
        np.testing.assert_array_equal(_euler_memo(memo, q), expected)
        np.testing.assert_array_equal(memo, np.r_[q, expected])
        memo[4:] = (1.0, 2.0, 3.0)  # planted: a hit returns them, so a hit is what was taken
        assert _euler_memo(memo, q) == (1.0, 2.0, 3.0)
        for k in range(4):  # one ulp away in any component is another state
            q2 = q.copy()
            q2[k] = np.nextafter(q2[k], 2.0)
            memo[4:] = (1.0, 2.0, 3.0)
            np.testing.assert_array_equal(_euler_memo(memo, q2), euler_from_quat(q2))
            _euler_memo(memo, q)
    nan = np.array([np.nan, 0.0, 0.0, 0.0])
    _euler_memo(memo, nan)
    memo[4:] = 0.0
    assert np.isnan(_euler_memo(memo, nan)[0])
