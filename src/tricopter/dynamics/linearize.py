"""Linearization of the truth plant about an operating point, as python-control ``StateSpace``.

The quaternion has four numbers for three degrees of freedom, so the linear model is written in
Euler coordinates (the layout of Yang et al.):

``z = [p_W (3), euler (roll, pitch, yaw), v_W (3), euler_rates (3), omega (3), tilt]``

with the actuator command ``[omega1_cmd, omega2_cmd, omega3_cmd, tilt_cmd]`` as input, optionally
followed by the disturbance force and torque in B. The Jacobians are central differences of the
nonlinear :func:`~tricopter.dynamics.plant.derivatives` mapped into these coordinates; the test
suite checks them against an independent symbolic derivation.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from .._lazy import lazy_import
from ..params import VehicleParams
from ..rotation import (
    euler_from_quat,
    euler_rate_matrix,
    euler_rate_matrix_dot,
    euler_rate_matrix_inv,
    quat_from_euler,
)
from ..state import (
    EXT_FORCE_B,
    EXT_SIZE,
    EXT_TORQUE_B,
    I_TILT,
    INPUT_NAMES,
    N_ROTORS,
    OMEGA,
    P_W,
    Q_WB,
    STATE_NAMES,
    STATE_SIZE,
    TILT,
    V_W,
    W_B,
)
from .plant import Mount, derivatives
from .trim import trim

control = lazy_import("control")  # python-control: loaded when first used

__all__ = [
    "DISTURBANCE_INPUT_NAMES",
    "EULER_STATE_NAMES",
    "EulerLayout",
    "euler_derivatives",
    "euler_state_from_full",
    "full_state_from_euler",
    "linearize",
    "numerical_jacobian",
]


class EulerLayout:
    """Slices of the Euler-coordinate state used by :func:`linearize`."""

    P_W = slice(0, 3)
    EULER = slice(3, 6)
    V_W = slice(6, 9)
    EULER_RATE = slice(9, 12)
    OMEGA = slice(12, 12 + N_ROTORS)
    I_TILT = 12 + N_ROTORS
    SIZE = 13 + N_ROTORS


EULER_STATE_NAMES: tuple[str, ...] = (
    *STATE_NAMES[P_W],
    "roll_rad",
    "pitch_rad",
    "yaw_rad",
    *STATE_NAMES[V_W],
    "roll_rate_radps",
    "pitch_rate_radps",
    "yaw_rate_radps",
    *STATE_NAMES[OMEGA],
    *STATE_NAMES[TILT],
)
DISTURBANCE_INPUT_NAMES: tuple[str, ...] = (
    "dist_force_B_x_N",
    "dist_force_B_y_N",
    "dist_force_B_z_N",
    "dist_torque_B_x_Nm",
    "dist_torque_B_y_Nm",
    "dist_torque_B_z_Nm",
)


def numerical_jacobian(
    f: Callable[[np.ndarray], np.ndarray], x0: np.ndarray, rel_step: float | np.ndarray = 1e-6
) -> np.ndarray:
    """Central-difference Jacobian ``df/dx`` at ``x0``, step ``rel_step * max(1, |x_i|)``.

    ``rel_step`` may be an array with one step per variable.
    """
    x0 = np.asarray(x0, dtype=float)
    f0 = np.asarray(f(x0))
    jac = np.empty((f0.size, x0.size))
    steps = np.broadcast_to(np.asarray(rel_step, dtype=float), x0.shape)
    for i in range(x0.size):
        h = steps[i] * max(1.0, abs(x0[i]))
        xp, xm = x0.copy(), x0.copy()
        xp[i] += h
        xm[i] -= h
        jac[:, i] = (np.asarray(f(xp)) - np.asarray(f(xm))) / (2.0 * h)
    return jac


def full_state_from_euler(z: np.ndarray) -> np.ndarray:
    """Euler-coordinate state to the plant's flat state (quaternion, body rates)."""
    L = EulerLayout
    x = np.empty(STATE_SIZE)
    x[P_W] = z[L.P_W]
    x[V_W] = z[L.V_W]
    x[Q_WB] = quat_from_euler(z[L.EULER])
    x[W_B] = euler_rate_matrix(z[L.EULER]) @ z[L.EULER_RATE]
    x[OMEGA] = z[L.OMEGA]
    x[I_TILT] = z[L.I_TILT]
    return x


def euler_state_from_full(x: np.ndarray) -> np.ndarray:
    """The plant's flat state to Euler coordinates (inverse of :func:`full_state_from_euler`)."""
    L = EulerLayout
    z = np.empty(L.SIZE)
    euler = euler_from_quat(x[Q_WB])
    z[L.P_W] = x[P_W]
    z[L.EULER] = euler
    z[L.V_W] = x[V_W]
    z[L.EULER_RATE] = euler_rate_matrix_inv(euler) @ x[W_B]
    z[L.OMEGA] = x[OMEGA]
    z[L.I_TILT] = x[I_TILT]
    return z


def euler_derivatives(
    z: np.ndarray, u: np.ndarray, params: VehicleParams, ext: np.ndarray | None = None, mount: Mount = Mount.FREE
) -> np.ndarray:
    """Time derivative of the Euler-coordinate state, through the quaternion plant.

    ``euler_ddot = Psi^{-1} (w_dot - Psi_dot euler_dot)`` from ``w_B = Psi euler_dot``.
    """
    L = EulerLayout
    ext = np.zeros(EXT_SIZE) if ext is None else ext
    xdot = derivatives(full_state_from_euler(z), u, params, ext, mount)
    euler, euler_rate = z[L.EULER], z[L.EULER_RATE]
    zdot = np.empty(L.SIZE)
    zdot[L.P_W] = xdot[P_W]
    zdot[L.EULER] = euler_rate
    zdot[L.V_W] = xdot[V_W]
    zdot[L.EULER_RATE] = euler_rate_matrix_inv(euler) @ (
        xdot[W_B] - euler_rate_matrix_dot(euler, euler_rate) @ euler_rate
    )
    zdot[L.OMEGA] = xdot[OMEGA]
    zdot[L.I_TILT] = xdot[I_TILT]
    return zdot


def linearize(
    params: VehicleParams,
    x_op: np.ndarray | None = None,
    u_op: np.ndarray | None = None,
    *,
    mount: Mount = Mount.FREE,
    disturbance_inputs: bool = False,
) -> control.StateSpace:
    """Linear model ``dz/dt = A dz + B du`` of the truth plant about an operating point.

    Parameters
    ----------
    params : VehicleParams
    x_op : numpy.ndarray, shape (STATE_SIZE,), optional
        Operating state in the plant's flat layout; the hover trim of ``mount`` when omitted.
    u_op : numpy.ndarray, shape (INPUT_SIZE,), optional
        Operating command; the trim command when omitted.
    mount : Mount
    disturbance_inputs : bool
        Append the disturbance force and torque in B as six further inputs.

    Returns
    -------
    control.StateSpace
        States :data:`EULER_STATE_NAMES`, inputs the actuator commands (then the disturbances),
        outputs the full state (``C = I``, ``D = 0``).
    """
    if x_op is None or u_op is None:
        op = trim(params, mount)
        x_op = op.state if x_op is None else x_op
        u_op = op.command if u_op is None else u_op
    z0 = euler_state_from_full(np.asarray(x_op, dtype=float))
    u0 = np.asarray(u_op, dtype=float)
    ext0 = np.zeros(EXT_SIZE)

    def f(z: np.ndarray) -> np.ndarray:
        return euler_derivatives(z, u0, params, ext0, mount)

    A = numerical_jacobian(f, z0)
    # The quadratic drag |v| v has a zero slope at v = 0, but a central difference of step h reads
    # q h there. The combination 2 D(h) - D(2h) is exact for |v| v at 0 (and beyond |v| > 2h) and
    # still second order for the smooth terms, so the velocity columns use it.
    vel = np.arange(EulerLayout.SIZE)[EulerLayout.V_W]
    A[:, vel] = 2.0 * A[:, vel] - numerical_jacobian(f, z0, 2e-6)[:, vel]
    B = numerical_jacobian(lambda u: euler_derivatives(z0, u, params, ext0, mount), u0)
    inputs = list(INPUT_NAMES)
    if disturbance_inputs:
        dist_idx = np.r_[np.arange(EXT_SIZE)[EXT_FORCE_B], np.arange(EXT_SIZE)[EXT_TORQUE_B]]

        def with_dist(d: np.ndarray) -> np.ndarray:
            ext = np.zeros(EXT_SIZE)
            ext[dist_idx] = d
            return euler_derivatives(z0, u0, params, ext, mount)

        B = np.hstack([B, numerical_jacobian(with_dist, np.zeros(dist_idx.size))])
        inputs += list(DISTURBANCE_INPUT_NAMES)
    n = EulerLayout.SIZE
    C = np.eye(n)
    D = np.zeros((n, B.shape[1]))
    return control.StateSpace(
        A, B, C, D, states=list(EULER_STATE_NAMES), inputs=inputs, outputs=list(EULER_STATE_NAMES)
    )
