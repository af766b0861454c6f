"""Quaternion and Euler-angle helpers.

Conventions (pinned by ``tests/test_rotation.py``):

* ``q_WB = [w, x, y, z]`` (scalar first) rotates body-frame vectors into the world frame:
  ``v_W = R_WB(q_WB) @ v_B``.
* World W: x, y horizontal, z up. Body B: x forward, y left, z up.
* Euler angles are Z-Y-X (yaw, then pitch, then roll): ``R_WB = Rz(yaw) Ry(pitch) Rx(roll)``,
  returned and accepted in the order ``[roll, pitch, yaw]``.
* ``Psi`` maps Euler-angle rates to the body angular velocity, ``w_B = Psi(euler) @ euler_dot``
  (Jin & Xian eq. 3).

All functions accept a single vector or a stack with leading batch axes.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "enu_to_ned",
    "euler_from_quat",
    "euler_rate_matrix",
    "euler_rate_matrix_dot",
    "euler_rate_matrix_inv",
    "ned_to_enu",
    "quat_conjugate",
    "quat_derivative",
    "quat_flu_enu_to_frd_ned",
    "quat_frd_ned_to_flu_enu",
    "quat_from_axis_angle",
    "quat_from_euler",
    "quat_from_scalar_last",
    "quat_multiply",
    "quat_normalize",
    "quat_to_rotmat",
    "quat_to_scalar_last",
    "rotmat_from_euler",
]


def wrap_angle(angle_rad):
    """Angle(s) wrapped into ``(-pi, pi]`` (floats or arrays)."""
    wrapped = np.pi - np.remainder(np.pi - np.asarray(angle_rad, dtype=float), 2.0 * np.pi)
    return float(wrapped) if np.ndim(wrapped) == 0 else wrapped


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
    """Rotation matrix ``R_WB`` of a unit quaternion ``q_WB``, shape ``(..., 3, 3)``."""
    q = np.asarray(q, dtype=float)
    w, x, y, z = np.moveaxis(q, -1, 0)
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz = x * y, x * z, y * z
    wx, wy, wz = w * x, w * y, w * z
    rows = [
        [1.0 - 2.0 * (yy + zz), 2.0 * (xy - wz), 2.0 * (xz + wy)],
        [2.0 * (xy + wz), 1.0 - 2.0 * (xx + zz), 2.0 * (yz - wx)],
        [2.0 * (xz - wy), 2.0 * (yz + wx), 1.0 - 2.0 * (xx + yy)],
    ]
    return np.stack([np.stack(r, axis=-1) for r in rows], axis=-2)


def rotmat_from_euler(euler_rad: np.ndarray) -> np.ndarray:
    """``R_WB = Rz(yaw) Ry(pitch) Rx(roll)`` from ``[roll, pitch, yaw]``, shape ``(..., 3, 3)``."""
    return quat_to_rotmat(quat_from_euler(euler_rad))


def quat_from_euler(euler_rad: np.ndarray) -> np.ndarray:
    """Unit quaternion ``q_WB`` from Z-Y-X Euler angles ``[roll, pitch, yaw]`` in rad."""
    e = np.asarray(euler_rad, dtype=float)
    hr, hp, hy = np.moveaxis(e * 0.5, -1, 0)
    cr, sr = np.cos(hr), np.sin(hr)
    cp, sp = np.cos(hp), np.sin(hp)
    cy, sy = np.cos(hy), np.sin(hy)
    return np.stack(
        [
            cy * cp * cr + sy * sp * sr,
            cy * cp * sr - sy * sp * cr,
            cy * sp * cr + sy * cp * sr,
            sy * cp * cr - cy * sp * sr,
        ],
        axis=-1,
    )


def euler_from_quat(q: np.ndarray) -> np.ndarray:
    """Z-Y-X Euler angles ``[roll, pitch, yaw]`` (rad) of a unit quaternion ``q_WB``.

    Pitch is in ``[-pi/2, pi/2]``; roll and yaw in ``(-pi, pi]``. At pitch = ±90° (gimbal lock)
    roll and yaw are not unique; the attitude itself is still well defined by ``q``.
    """
    q = np.asarray(q, dtype=float)
    w, x, y, z = np.moveaxis(q, -1, 0)
    roll = np.arctan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2.0 * (w * y - z * x), -1.0, 1.0))
    yaw = np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return np.stack([roll, pitch, yaw], axis=-1)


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


def euler_rate_matrix(euler_rad: np.ndarray) -> np.ndarray:
    """``Psi(euler)`` with ``w_B = Psi @ euler_dot`` (Jin & Xian eq. 3), shape ``(..., 3, 3)``."""
    e = np.asarray(euler_rad, dtype=float)
    phi, theta = e[..., 0], e[..., 1]
    sf, cf = np.sin(phi), np.cos(phi)
    st, ct = np.sin(theta), np.cos(theta)
    zero, one = np.zeros_like(phi), np.ones_like(phi)
    return np.stack(
        [
            np.stack([one, zero, -st], axis=-1),
            np.stack([zero, cf, ct * sf], axis=-1),
            np.stack([zero, -sf, ct * cf], axis=-1),
        ],
        axis=-2,
    )


def euler_rate_matrix_inv(euler_rad: np.ndarray) -> np.ndarray:
    """``Psi^{-1}(euler)``: ``euler_dot = Psi^{-1} @ w_B``. Singular at pitch = ±90°."""
    e = np.asarray(euler_rad, dtype=float)
    phi, theta = e[..., 0], e[..., 1]
    sf, cf = np.sin(phi), np.cos(phi)
    ct, tt = np.cos(theta), np.tan(theta)
    zero, one = np.zeros_like(phi), np.ones_like(phi)
    return np.stack(
        [
            np.stack([one, sf * tt, cf * tt], axis=-1),
            np.stack([zero, cf, -sf], axis=-1),
            np.stack([zero, sf / ct, cf / ct], axis=-1),
        ],
        axis=-2,
    )


def euler_rate_matrix_dot(euler_rad: np.ndarray, euler_dot_radps: np.ndarray) -> np.ndarray:
    """Time derivative of ``Psi`` along ``euler_dot`` (Jin & Xian spec §2.1)."""
    e = np.asarray(euler_rad, dtype=float)
    ed = np.asarray(euler_dot_radps, dtype=float)
    phi, theta = e[..., 0], e[..., 1]
    dphi, dtheta = ed[..., 0], ed[..., 1]
    sf, cf = np.sin(phi), np.cos(phi)
    st, ct = np.sin(theta), np.cos(theta)
    zero = np.zeros_like(phi)
    return np.stack(
        [
            np.stack([zero, zero, -ct * dtheta], axis=-1),
            np.stack([zero, -sf * dphi, -st * sf * dtheta + ct * cf * dphi], axis=-1),
            np.stack([zero, -cf * dphi, -st * cf * dtheta - ct * sf * dphi], axis=-1),
        ],
        axis=-2,
    )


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


def quat_flu_enu_to_frd_ned(q_WB: np.ndarray) -> np.ndarray:
    """Attitude ``q_WB`` (FLU body in ENU world) to the autopilot's FRD body in NED world."""
    return quat_multiply(quat_multiply(_Q_NED_ENU, q_WB), _Q_FLU_FRD)


def quat_frd_ned_to_flu_enu(q_ned_frd: np.ndarray) -> np.ndarray:
    """Inverse of :func:`quat_flu_enu_to_frd_ned`."""
    return quat_multiply(quat_multiply(quat_conjugate(_Q_NED_ENU), q_ned_frd), quat_conjugate(_Q_FLU_FRD))
