"""Quaternion and Euler-angle helpers.

Conventions (pinned by ``tests/test_rotation.py``):

* ``q_WB = [w, x, y, z]`` (scalar first) rotates body-frame vectors into the world frame:
  ``v_W = R_WB(q_WB) @ v_B``.
* World W: x, y horizontal, z up. Body B: x forward, y left, z up.
* Euler angles are Z-Y-X (yaw, then pitch, then roll): ``R_WB = Rz(yaw) Ry(pitch) Rx(roll)``,
  returned and accepted in the order ``[roll, pitch, yaw]``.
* ``Psi`` maps Euler-angle rates to the body angular velocity, ``w_B = Psi(euler) @ euler_dot``
  (Jin & Xian eq. 3).

All functions accept a single vector or a stack with leading batch axes. The ones compiled code
also needs (``wrap_angle``, ``euler_from_quat``, ``quat_from_euler``, ``quat_to_rotmat``, ``Psi^{-1}``
applied to a body rate) are written once as scalar kernels (``*_core``, compiled and inlined into the loops) and
the array functions here loop over them.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

__all__ = [
    "EULER_MEMO_SIZE",
    "enu_to_ned",
    "euler_from_quat",
    "euler_from_quat_core",
    "euler_of_state_core",
    "euler_rate_matrix",
    "euler_rate_matrix_core",
    "euler_rate_matrix_dot",
    "euler_rate_matrix_dot_core",
    "euler_rate_matrix_inv",
    "euler_rate_matrix_inv_core",
    "euler_rates_core",
    "frd_to_flu",
    "ned_to_enu",
    "quat_conjugate",
    "quat_derivative",
    "quat_exp_core",
    "quat_flu_enu_to_frd_ned",
    "quat_frd_ned_to_flu_enu",
    "quat_from_axis_angle",
    "quat_from_euler",
    "quat_from_euler_core",
    "quat_from_scalar_last",
    "quat_midpoint_core",
    "quat_mul_core",
    "quat_multiply",
    "quat_normalize",
    "quat_to_rotmat",
    "quat_to_scalar_last",
    "rotmat_core",
    "rotmat_from_euler",
    "specific_force_body_core",
    "wrap_angle",
    "wrap_angle_core",
]

_PI = math.pi
_TWO_PI = 2.0 * math.pi


@nb.njit(cache=True, inline="always")
def wrap_angle_core(angle_rad):
    """An angle wrapped into ``(-pi, pi]``: ``pi - remainder(pi - angle, 2 pi)``.

    ``remainder(t, 2 pi)`` is ``t`` itself for ``0 <= t < 2 pi`` (the common case, taken without
    the costly remainder); otherwise Python's float ``%``, which is NumPy's ``remainder``.
    """
    t = _PI - angle_rad
    if 0.0 <= t < _TWO_PI:
        return _PI - t
    return _PI - t % _TWO_PI


@nb.njit(cache=True, inline="always")
def euler_from_quat_core(w, x, y, z):
    """Z-Y-X Euler angles ``(roll, pitch, yaw)`` of the unit quaternion ``[w, x, y, z]``."""
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = math.asin(min(max(2.0 * (w * y - z * x), -1.0), 1.0))
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return roll, pitch, yaw


EULER_MEMO_SIZE = 7
"""A memo of :func:`euler_of_state_core`: a quaternion ``[w, x, y, z]`` and its Euler angles."""


@nb.njit(cache=True, inline="always")
def euler_of_state_core(memo, w, x, y, z):
    """:func:`euler_from_quat_core` of ``[w, x, y, z]``, remembered in ``memo``
    (:data:`EULER_MEMO_SIZE` floats) for the next call with the same quaternion: the sensors and
    the metrics of a control period read the angles of one state. A zero memo is consistent (the
    angles of the zero quaternion are zero); a NaN quaternion is never taken from it."""
    if w == memo[0] and x == memo[1] and y == memo[2] and z == memo[3]:
        return memo[4], memo[5], memo[6]
    roll, pitch, yaw = euler_from_quat_core(w, x, y, z)
    memo[0], memo[1], memo[2], memo[3] = w, x, y, z
    memo[4], memo[5], memo[6] = roll, pitch, yaw
    return roll, pitch, yaw


@nb.njit(cache=True, inline="always")
def quat_mul_core(aw, ax, ay, az, bw, bx, by, bz):
    """The Hamilton product ``a (x) b`` of two scalar-first quaternions, as 4 floats."""
    return (
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    )


@nb.njit(cache=True, inline="always")
def quat_exp_core(x, y, z):
    """The unit quaternion of the rotation vector ``(x, y, z)`` (rad), as 4 floats."""
    a2 = x * x + y * y + z * z
    if a2 < 1e-3:  # sin(a/2)/a and cos(a/2) by their series to a^6: the next terms are below 1e-19
        s = 0.5 - a2 * (1.0 / 48.0 - a2 * (1.0 / 3840.0 - a2 / 645120.0))
        return 1.0 - a2 * (0.125 - a2 * (1.0 / 384.0 - a2 / 46080.0)), s * x, s * y, s * z
    a = math.sqrt(a2)
    s = math.sin(0.5 * a) / a
    return math.cos(0.5 * a), s * x, s * y, s * z


@nb.njit(cache=True, inline="always")
def rotmat_core(w, x, y, z):
    """``R_WB`` of the unit quaternion ``[w, x, y, z]`` as 9 floats, row by row."""
    return (
        1.0 - 2.0 * (y * y + z * z),
        2.0 * (x * y - w * z),
        2.0 * (x * z + w * y),
        2.0 * (x * y + w * z),
        1.0 - 2.0 * (x * x + z * z),
        2.0 * (y * z - w * x),
        2.0 * (x * z - w * y),
        2.0 * (y * z + w * x),
        1.0 - 2.0 * (x * x + y * y),
    )


@nb.njit(cache=True, inline="always")
def quat_midpoint_core(aw, ax, ay, az, bw, bx, by, bz):
    """The attitude half-way between two close unit quaternions (in one hemisphere):

    1. ``q = (a + b) / |a + b|``.
    """
    w, x, y, z = aw + bw, ax + bx, ay + by, az + bz
    inv = 1.0 / math.sqrt(w * w + x * x + y * y + z * z)
    return w * inv, x * inv, y * inv, z * inv


@nb.njit(cache=True, inline="always")
def specific_force_body_core(w, x, y, z, ax_W, ay_W, az_W, gravity_mps2):
    """What an accelerometer at the centre of mass reads (m/s², body axes of ``q = [w, x, y, z]``)
    when the body accelerates by ``a_W`` (m/s², world, z up): at rest ``[0, 0, g]``.

    1. ``f_B = R_WB(q)^T (a_W + g e_z)``.

    The project's flight sensors, the SITL bridge's replies and identification's replay all read
    the IMU through it, with ``a_W`` the mean over a step, ``(v_1 - v_0) / dt``, and ``q`` the
    attitude half-way through it (:func:`quat_midpoint_core`), which makes the step's mean
    specific force exact to second order.
    """
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = rotmat_core(w, x, y, z)
    fz = az_W + gravity_mps2
    return r00 * ax_W + r10 * ay_W + r20 * fz, r01 * ax_W + r11 * ay_W + r21 * fz, r02 * ax_W + r12 * ay_W + r22 * fz


# Psi, Psi^-1 and Psi_dot are written once, as the 9 entries (row by row) of a scalar core. The
# cores use np.sin/np.cos/np.tan, which compiled are libm's (the same as math.*), so that the NumPy
# functions below can evaluate the very same source on arrays (``core.py_func``) with NumPy's own
# trigonometry: NumPy's tan differs from libm's by an ulp for some arguments, and the design code
# (linearization) keeps the values it had.
@nb.njit(cache=True, error_model="numpy", inline="always")
def euler_rate_matrix_core(roll, pitch):
    """``Psi(roll, pitch)`` (``w_B = Psi @ euler_dot``, Jin & Xian eq. 3) as 9 values, row by row."""
    sf, cf = np.sin(roll), np.cos(roll)
    st, ct = np.sin(pitch), np.cos(pitch)
    return 1.0, 0.0, -st, 0.0, cf, ct * sf, 0.0, -sf, ct * cf


@nb.njit(cache=True, error_model="numpy", inline="always")
def euler_rate_matrix_inv_core(roll, pitch):
    """``Psi^{-1}(roll, pitch)`` as 9 values, row by row (singular at pitch = ±90°)."""
    sf, cf = np.sin(roll), np.cos(roll)
    ct, tt = np.cos(pitch), np.tan(pitch)
    return 1.0, sf * tt, cf * tt, 0.0, cf, -sf, 0.0, sf / ct, cf / ct


@nb.njit(cache=True, error_model="numpy", inline="always")
def euler_rate_matrix_dot_core(roll, pitch, roll_rate, pitch_rate):
    """``Psi_dot``, the time derivative of ``Psi`` along the Euler rates, as 9 values, row by row
    (it does not depend on yaw or its rate)."""
    sf, cf = np.sin(roll), np.cos(roll)
    st, ct = np.sin(pitch), np.cos(pitch)
    return (
        0.0,
        0.0,
        -ct * pitch_rate,
        0.0,
        -sf * roll_rate,
        -st * sf * pitch_rate + ct * cf * roll_rate,
        0.0,
        -cf * roll_rate,
        -st * cf * pitch_rate - ct * sf * roll_rate,
    )


@nb.njit(cache=True, inline="always")
def euler_rates_core(roll, pitch, w0, w1, w2):
    """Euler-angle rates ``Psi^{-1}(roll, pitch) @ w_B`` of the body rate ``w_B = (w0, w1, w2)``
    (:func:`euler_rate_matrix_inv_core` applied, its constant ones and zeros left out)."""
    _, m01, m02, _, m11, m12, _, m21, m22 = euler_rate_matrix_inv_core(roll, pitch)
    return w0 + m01 * w1 + m02 * w2, m11 * w1 + m12 * w2, m21 * w1 + m22 * w2


@nb.njit(cache=True)
def _wrap_all(a, out):
    for i in range(a.size):
        out[i] = wrap_angle_core(a[i])


@nb.njit(cache=True)
def _euler_all(q, out):
    for i in range(q.shape[0]):
        out[i, 0], out[i, 1], out[i, 2] = euler_from_quat_core(q[i, 0], q[i, 1], q[i, 2], q[i, 3])


@nb.njit(cache=True)
def _rotmat_all(q, out):
    for i in range(q.shape[0]):
        r = rotmat_core(q[i, 0], q[i, 1], q[i, 2], q[i, 3])
        for k in range(9):
            out[i, k // 3, k % 3] = r[k]


def wrap_angle(angle_rad):
    """Angle(s) wrapped into ``(-pi, pi]`` (floats or arrays; :func:`wrap_angle_core`)."""
    a = np.asarray(angle_rad, dtype=float)
    out = np.empty(a.shape)
    _wrap_all(np.ascontiguousarray(a).reshape(-1), out.reshape(-1))
    return float(out) if out.ndim == 0 else out


def quat_normalize(q: np.ndarray) -> np.ndarray:
    """Return ``q`` scaled to unit norm, shape ``(..., 4)``."""
    q = np.asarray(q, dtype=float)
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def quat_multiply(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Hamilton product ``p ⊗ q`` of scalar-first quaternions, shape ``(..., 4)``."""
    p = np.asarray(p, dtype=float)
    q = np.asarray(q, dtype=float)
    pw, px, py, pz = np.moveaxis(p, -1, 0)
    qw, qx, qy, qz = np.moveaxis(q, -1, 0)
    return np.stack(
        [
            pw * qw - px * qx - py * qy - pz * qz,
            pw * qx + px * qw + py * qz - pz * qy,
            pw * qy - px * qz + py * qw + pz * qx,
            pw * qz + px * qy - py * qx + pz * qw,
        ],
        axis=-1,
    )


def quat_conjugate(q: np.ndarray) -> np.ndarray:
    """Conjugate (the inverse of a unit quaternion), shape ``(..., 4)``."""
    q = np.asarray(q, dtype=float)
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def quat_to_rotmat(q: np.ndarray) -> np.ndarray:
    """Rotation matrix ``R_WB`` of a unit quaternion ``q_WB``, shape ``(..., 3, 3)`` (:func:`rotmat_core`)."""
    q = np.asarray(q, dtype=float)
    flat = np.ascontiguousarray(q.reshape(-1, 4))
    out = np.empty((flat.shape[0], 3, 3))
    _rotmat_all(flat, out)
    return out.reshape((*q.shape[:-1], 3, 3))


def rotmat_from_euler(euler_rad: np.ndarray) -> np.ndarray:
    """``R_WB = Rz(yaw) Ry(pitch) Rx(roll)`` from ``[roll, pitch, yaw]``, shape ``(..., 3, 3)``."""
    return quat_to_rotmat(quat_from_euler(euler_rad))


@nb.njit(cache=True, inline="always")
def quat_from_euler_core(roll, pitch, yaw):
    """The unit quaternion ``[w, x, y, z]`` of Z-Y-X Euler angles, as 4 floats."""
    cr, sr = math.cos(0.5 * roll), math.sin(0.5 * roll)
    cp, sp = math.cos(0.5 * pitch), math.sin(0.5 * pitch)
    cy, sy = math.cos(0.5 * yaw), math.sin(0.5 * yaw)
    return (
        cy * cp * cr + sy * sp * sr,
        cy * cp * sr - sy * sp * cr,
        cy * sp * cr + sy * cp * sr,
        sy * cp * cr - cy * sp * sr,
    )


@nb.njit(cache=True)
def _quat_from_euler_rows(e, out):
    for i in range(e.shape[0]):
        out[i, 0], out[i, 1], out[i, 2], out[i, 3] = quat_from_euler_core(e[i, 0], e[i, 1], e[i, 2])


def quat_from_euler(euler_rad: np.ndarray) -> np.ndarray:
    """Unit quaternion ``q_WB`` from Z-Y-X Euler angles ``[roll, pitch, yaw]`` in rad
    (:func:`quat_from_euler_core`)."""
    e = np.asarray(euler_rad, dtype=float)
    flat = np.ascontiguousarray(e.reshape(-1, 3))
    out = np.empty((flat.shape[0], 4))
    _quat_from_euler_rows(flat, out)
    return out.reshape(*e.shape[:-1], 4)


def euler_from_quat(q: np.ndarray) -> np.ndarray:
    """Z-Y-X Euler angles ``[roll, pitch, yaw]`` (rad) of a unit quaternion ``q_WB``
    (:func:`euler_from_quat_core`).

    Pitch is in ``[-pi/2, pi/2]``; roll and yaw in ``(-pi, pi]``. At pitch = ±90° (gimbal lock)
    roll and yaw are not unique; the attitude itself is still well defined by ``q``.
    """
    q = np.asarray(q, dtype=float)
    flat = np.ascontiguousarray(q.reshape(-1, 4))
    out = np.empty((flat.shape[0], 3))
    _euler_all(flat, out)
    return out.reshape((*q.shape[:-1], 3))


def quat_derivative(q: np.ndarray, w_B_radps: np.ndarray) -> np.ndarray:
    """Time derivative ``q_dot = 0.5 q ⊗ [0, w_B]`` of ``q_WB`` for body rate ``w_B``."""
    w_B = np.asarray(w_B_radps, dtype=float)
    pure = np.concatenate([np.zeros((*w_B.shape[:-1], 1)), w_B], axis=-1)
    return 0.5 * quat_multiply(q, pure)


def quat_from_axis_angle(axis: np.ndarray, angle_rad: float) -> np.ndarray:
    """Unit quaternion of a rotation by ``angle_rad`` about ``axis`` (normalised here)."""
    a = np.asarray(axis, dtype=float)
    a = a / np.linalg.norm(a)
    half = 0.5 * angle_rad
    return np.concatenate([[np.cos(half)], np.sin(half) * a])


def _matrix_of(entries, shape) -> np.ndarray:
    """The ``(*shape, 3, 3)`` stack of 9 row-major entries (arrays or constants)."""
    full = [np.broadcast_to(np.asarray(e, dtype=float), shape) for e in entries]
    return np.stack(full, axis=-1).reshape((*shape, 3, 3))


def euler_rate_matrix(euler_rad: np.ndarray) -> np.ndarray:
    """``Psi(euler)`` with ``w_B = Psi @ euler_dot`` (Jin & Xian eq. 3), shape ``(..., 3, 3)``
    (:func:`euler_rate_matrix_core`)."""
    e = np.asarray(euler_rad, dtype=float)
    return _matrix_of(euler_rate_matrix_core.py_func(e[..., 0], e[..., 1]), e.shape[:-1])


def euler_rate_matrix_inv(euler_rad: np.ndarray) -> np.ndarray:
    """``Psi^{-1}(euler)``: ``euler_dot = Psi^{-1} @ w_B``. Singular at pitch = ±90°
    (:func:`euler_rate_matrix_inv_core`)."""
    e = np.asarray(euler_rad, dtype=float)
    return _matrix_of(euler_rate_matrix_inv_core.py_func(e[..., 0], e[..., 1]), e.shape[:-1])


def euler_rate_matrix_dot(euler_rad: np.ndarray, euler_dot_radps: np.ndarray) -> np.ndarray:
    """Time derivative of ``Psi`` along ``euler_dot`` (Jin & Xian spec §2.1,
    :func:`euler_rate_matrix_dot_core`)."""
    e = np.asarray(euler_rad, dtype=float)
    ed = np.asarray(euler_dot_radps, dtype=float)
    entries = euler_rate_matrix_dot_core.py_func(e[..., 0], e[..., 1], ed[..., 0], ed[..., 1])
    return _matrix_of(entries, np.broadcast_shapes(e.shape[:-1], ed.shape[:-1]))


# --- Conversions to other conventions -------------------------------------------------------

_ENU_TO_NED = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
# Rotation taking FLU body axes to FRD body axes is a half-turn about body x.
_Q_FLU_FRD = np.array([0.0, 1.0, 0.0, 0.0])
# Rotation between ENU and NED world frames (x<->y swap, z flipped) as a quaternion.
_Q_NED_ENU = np.array([0.0, np.sqrt(0.5), np.sqrt(0.5), 0.0])


def quat_to_scalar_last(q: np.ndarray) -> np.ndarray:
    """``[w, x, y, z]`` to ``[x, y, z, w]`` (the order of ``scipy.spatial.transform``)."""
    return np.roll(np.asarray(q, dtype=float), -1, axis=-1)


def quat_from_scalar_last(q_xyzw: np.ndarray) -> np.ndarray:
    """``[x, y, z, w]`` to ``[w, x, y, z]``."""
    return np.roll(np.asarray(q_xyzw, dtype=float), 1, axis=-1)


def enu_to_ned(v_enu: np.ndarray) -> np.ndarray:
    """A world vector from ENU (this package's W) to NED (autopilot convention)."""
    return np.asarray(v_enu, dtype=float) @ _ENU_TO_NED.T


def ned_to_enu(v_ned: np.ndarray) -> np.ndarray:
    """A world vector from NED to ENU (the map is its own inverse)."""
    return np.asarray(v_ned, dtype=float) @ _ENU_TO_NED.T


def frd_to_flu(v_body: np.ndarray) -> np.ndarray:
    """A body vector from FRD (autopilot convention) to FLU (this package's B), or back: ``y`` and
    ``z`` change sign (the map is its own inverse)."""
    return np.asarray(v_body, dtype=float) * np.array([1.0, -1.0, -1.0])


def quat_flu_enu_to_frd_ned(q_WB: np.ndarray) -> np.ndarray:
    """Attitude ``q_WB`` (FLU body in ENU world) to the autopilot's FRD body in NED world."""
    return quat_multiply(quat_multiply(_Q_NED_ENU, q_WB), _Q_FLU_FRD)


def quat_frd_ned_to_flu_enu(q_ned_frd: np.ndarray) -> np.ndarray:
    """Inverse of :func:`quat_flu_enu_to_frd_ned`."""
    return quat_multiply(quat_multiply(quat_conjugate(_Q_NED_ENU), q_ned_frd), quat_conjugate(_Q_FLU_FRD))
