"""Truth-plant dynamics of the tilt tricopter: ``xdot = derivatives(x, u, params, ext, mount)``.

Everything here is a pure function of its arguments. The model (docs/conventions.md, spec §0-§2):

* rotor thrust ``f_i = k omega_i^2`` along B_z for rotors 1, 2 and along
  ``n3 = [0, sin(tilt), cos(tilt)]`` for the tail rotor;
* reaction torques ``+c f1 e_z``, ``-c f2 e_z``, ``-c f3 n3`` (rotors 1 and 2 counter-rotate);
* the tail's side force ``f3 sin(tilt)`` along B_y (with its roll moment when the rotor plane is
  off the centre of mass) and the pitch part ``-c f3 sin(tilt)`` of its reaction torque, both
  dropped by the Jin & Xian controller model and switchable in ``params.effects``;
* body drag against the air-relative velocity at the centre of pressure;
* the external disturbance force and torque in B;
* rigid-body dynamics with the unit quaternion ``q_WB``;
* first-order motor and servo lags with saturation and the servo rate limit.

Mounts: ``FREE`` flight, and ``TESTBED``, where a rig holds the horizontal position (the rig's
constraint force absorbs every horizontal force; attitude is free and altitude follows the
dynamics), as in Jin & Xian's hardware-in-the-loop experiment.
"""

from __future__ import annotations

import enum
import math

import numpy as np

from ..params import VehicleParams
from ..state import (
    EXT_FORCE_B,
    EXT_SIZE,
    EXT_TORQUE_B,
    EXT_WIND_W,
    I_TILT,
    INPUT_SIZE,
    N_ROTORS,
    OMEGA,
    P_W,
    P_W_XY,
    Q_WB,
    STATE_SIZE,
    U_TILT,
    V_W,
    V_W_XY,
    W_B,
)

__all__ = [
    "NO_EXTERNAL",
    "Mount",
    "derivatives",
    "drag_wrench",
    "rotor_wrench",
    "saturate_command",
]

NO_EXTERNAL = np.zeros(EXT_SIZE)
NO_EXTERNAL.setflags(write=False)


class Mount(enum.IntEnum):
    """How the vehicle is held."""

    FREE = 0
    TESTBED = 1


def _rotor_wrench(omega1: float, omega2: float, omega3: float, tilt: float, params: VehicleParams):
    """Scalar core of :func:`rotor_wrench`: ``(fx, fy, fz, tx, ty, tz)`` in B."""
    k = params.rotor.thrust_coeff_Ns2prad2
    c = params.rotor.reaction_coeff_m
    geo = params.geometry
    f1, f2, f3 = k * omega1 * omega1, k * omega2 * omega2, k * omega3 * omega3
    f3_lat, f3_ax = f3 * math.sin(tilt), f3 * math.cos(tilt)
    side = params.effects.tail_side_force
    # moments of the thrusts about the centre of mass (spec eq. 6); the tail's side force also
    # rolls the body when the rotor plane is off the centre of mass (rotor_height_m != 0)
    tx = geo.l2_lateral_m * (f2 - f1) - (geo.rotor_height_m * f3_lat if side else 0.0)
    ty = geo.l1_tail_m * f3_ax - geo.l3_front_m * (f1 + f2)
    tz = -geo.l1_tail_m * f3_lat
    # reaction torques +c f1 e_z, -c f2 e_z, -c f3 n3 with n3 = [0, sin a, cos a]
    tz += c * (f1 - f2 - f3_ax)
    if params.effects.tail_reaction_pitch:
        ty -= c * f3_lat
    return 0.0, (f3_lat if side else 0.0), f1 + f2 + f3_ax, tx, ty, tz


def rotor_wrench(omega_radps: np.ndarray, tilt_rad: float, params: VehicleParams) -> tuple[np.ndarray, np.ndarray]:
    """Force and torque of the three rotors on the body, both in B.

    Parameters
    ----------
    omega_radps : numpy.ndarray, shape (3,)
        Rotor speeds (rad/s).
    tilt_rad : float
        Tail tilt angle about B_x (rad).
    params : VehicleParams
        The vehicle whose rotors these are.

    Returns
    -------
    force_B_N : numpy.ndarray, shape (3,)
    torque_B_Nm : numpy.ndarray, shape (3,)
    """
    w = _rotor_wrench(float(omega_radps[0]), float(omega_radps[1]), float(omega_radps[2]), float(tilt_rad), params)
    return np.array(w[:3]), np.array(w[3:])


def drag_wrench(v_rel_B_mps: np.ndarray, params: VehicleParams) -> tuple[np.ndarray, np.ndarray]:
    """Body drag force and its torque about the centre of mass, both in B.

    Parameters
    ----------
    v_rel_B_mps : numpy.ndarray, shape (3,)
        Velocity of the body relative to the air, in B (m/s).
    params : VehicleParams
        Supplies the drag coefficients and the centre of pressure.
    """
    d = params.drag
    v = np.asarray(v_rel_B_mps, dtype=float)
    force = -np.asarray(d.linear_Nspm) * v - np.asarray(d.quadratic_Ns2pm2) * np.abs(v) * v
    return force, np.cross(np.asarray(d.center_of_pressure_B_m), force)


def saturate_command(u: np.ndarray, params: VehicleParams) -> np.ndarray:
    """The command the actuators can follow: speeds and tilt clamped to their limits.

    Parameters
    ----------
    u : numpy.ndarray, shape (INPUT_SIZE,)
        ``[omega1, omega2, omega3, tilt]`` command (rad/s, rad).
    params : VehicleParams
        Supplies the limits.
    """
    out = np.empty(INPUT_SIZE)
    lo, hi = params.rotor.speed_min_radps, params.rotor.speed_max_radps
    for i in range(N_ROTORS):
        out[i] = min(max(u[i], lo), hi)
    tmax = params.servo.tilt_max_rad
    out[U_TILT] = min(max(u[U_TILT], -tmax), tmax)
    return out


def derivatives(
    x: np.ndarray,
    u: np.ndarray,
    params: VehicleParams,
    ext: np.ndarray = NO_EXTERNAL,
    mount: Mount = Mount.FREE,
) -> np.ndarray:
    """State derivative of the truth plant.

    Written with scalar arithmetic: for one vehicle this is several times faster in CPython than
    numpy calls on 3-vectors, and it reads like the equations.

    Parameters
    ----------
    x : numpy.ndarray, shape (STATE_SIZE,)
        State in the layout of :mod:`tricopter.state`.
    u : numpy.ndarray, shape (INPUT_SIZE,)
        Actuator command ``[omega1, omega2, omega3, tilt]`` (rad/s, rad).
    params : VehicleParams
        The true vehicle.
    ext : numpy.ndarray, shape (EXT_SIZE,)
        Disturbance force (N, in B), torque (N m, in B) and wind velocity (m/s, in W).
    mount : Mount
        ``FREE`` or ``TESTBED`` (horizontal position held).

    Returns
    -------
    numpy.ndarray, shape (STATE_SIZE,)
    """
    vx, vy, vz, qw, qx, qy, qz, wx, wy, wz, o1, o2, o3, tilt = x[V_W.start :].tolist()
    e = ext.tolist()

    # rotation matrix R_WB of the quaternion
    r00 = 1.0 - 2.0 * (qy * qy + qz * qz)
    r01 = 2.0 * (qx * qy - qw * qz)
    r02 = 2.0 * (qx * qz + qw * qy)
    r10 = 2.0 * (qx * qy + qw * qz)
    r11 = 1.0 - 2.0 * (qx * qx + qz * qz)
    r12 = 2.0 * (qy * qz - qw * qx)
    r20 = 2.0 * (qx * qz - qw * qy)
    r21 = 2.0 * (qy * qz + qw * qx)
    r22 = 1.0 - 2.0 * (qx * qx + qy * qy)

    fx, fy, fz, tx, ty, tz = _rotor_wrench(o1, o2, o3, tilt, params)

    # drag against the air-relative velocity, expressed in B: v_rel_B = R^T (v_W - wind_W)
    wi = EXT_WIND_W.start
    ax_, ay_, az_ = vx - e[wi], vy - e[wi + 1], vz - e[wi + 2]
    bx = r00 * ax_ + r10 * ay_ + r20 * az_
    by = r01 * ax_ + r11 * ay_ + r21 * az_
    bz = r02 * ax_ + r12 * ay_ + r22 * az_
    d = params.drag
    (kx, ky, kz), (qdx, qdy, qdz) = d.linear_Nspm, d.quadratic_Ns2pm2
    dfx = -kx * bx - qdx * abs(bx) * bx
    dfy = -ky * by - qdy * abs(by) * by
    dfz = -kz * bz - qdz * abs(bz) * bz
    cx, cy, cz = d.center_of_pressure_B_m

    fe, te = EXT_FORCE_B.start, EXT_TORQUE_B.start
    fx += dfx + e[fe]
    fy += dfy + e[fe + 1]
    fz += dfz + e[fe + 2]
    tx += cy * dfz - cz * dfy + e[te]
    ty += cz * dfx - cx * dfz + e[te + 1]
    tz += cx * dfy - cy * dfx + e[te + 2]

    xdot = np.empty(STATE_SIZE)
    inv_m = 1.0 / params.mass_kg
    xdot[P_W] = (vx, vy, vz)
    xdot[V_W] = (
        (r00 * fx + r01 * fy + r02 * fz) * inv_m,
        (r10 * fx + r11 * fy + r12 * fz) * inv_m,
        (r20 * fx + r21 * fy + r22 * fz) * inv_m - params.gravity_mps2,
    )
    # q_dot = 0.5 q (x) [0, w]
    xdot[Q_WB] = (
        0.5 * (-qx * wx - qy * wy - qz * wz),
        0.5 * (qw * wx + qy * wz - qz * wy),
        0.5 * (qw * wy - qx * wz + qz * wx),
        0.5 * (qw * wz + qx * wy - qy * wx),
    )
    # w_dot = J^-1 (tau - w x J w)
    (j00, j01, j02), (j10, j11, j12), (j20, j21, j22) = params.inertia_kgm2
    hx = j00 * wx + j01 * wy + j02 * wz
    hy = j10 * wx + j11 * wy + j12 * wz
    hz = j20 * wx + j21 * wy + j22 * wz
    xdot[W_B] = params.J_inv @ (tx - (wy * hz - wz * hy), ty - (wz * hx - wx * hz), tz - (wx * hy - wy * hx))

    # actuators: first-order lags to the saturated command, servo rate-limited
    rotor, servo = params.rotor, params.servo
    lo, hi, tau_m = rotor.speed_min_radps, rotor.speed_max_radps, rotor.time_constant_s
    xdot[OMEGA] = (
        (min(max(u[0], lo), hi) - o1) / tau_m,
        (min(max(u[1], lo), hi) - o2) / tau_m,
        (min(max(u[2], lo), hi) - o3) / tau_m,
    )
    tilt_cmd = min(max(u[U_TILT], -servo.tilt_max_rad), servo.tilt_max_rad)
    rate = (tilt_cmd - tilt) / servo.time_constant_s
    xdot[I_TILT] = min(max(rate, -servo.rate_max_radps), servo.rate_max_radps)
    if mount == Mount.TESTBED:
        xdot[P_W_XY] = 0.0
        xdot[V_W_XY] = 0.0
    return xdot
