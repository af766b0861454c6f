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

import numpy as np

from ..params import VehicleParams
from ..rotation import quat_derivative, quat_to_rotmat
from ..state import (
    EXT_FORCE_B,
    EXT_SIZE,
    EXT_TORQUE_B,
    EXT_WIND_W,
    I_TILT,
    I_V_Z,
    OMEGA,
    P_W,
    P_W_XY,
    Q_WB,
    STATE_SIZE,
    TILT,
    U_OMEGA,
    U_TILT,
    V_W,
    V_W_XY,
    W_B,
)

__all__ = [
    "NO_EXTERNAL",
    "Mount",
    "actuator_derivatives",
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


def rotor_wrench(omega_radps: np.ndarray, tilt_rad: float, params: VehicleParams) -> tuple[np.ndarray, np.ndarray]:
    """Force and torque of the three rotors on the body, both in B.

    Parameters
    ----------
    omega_radps : numpy.ndarray, shape (3,)
        Rotor speeds (rad/s).
    tilt_rad : float
        Tail tilt angle about B_x (rad).
    params : VehicleParams

    Returns
    -------
    force_B_N : numpy.ndarray, shape (3,)
    torque_B_Nm : numpy.ndarray, shape (3,)
    """
    k = params.rotor.thrust_coeff_Ns2prad2
    c = params.rotor.reaction_coeff_m
    geo = params.geometry
    f1, f2, f3 = k * omega_radps * omega_radps
    sa, ca = np.sin(tilt_rad), np.cos(tilt_rad)
    f3_lat, f3_ax = f3 * sa, f3 * ca
    l1, l2, l3, h = geo.l1_tail_m, geo.l2_lateral_m, geo.l3_front_m, geo.rotor_height_m

    side = params.effects.tail_side_force
    force = np.array([0.0, f3_lat if side else 0.0, f1 + f2 + f3_ax])
    # moments of the thrusts about the centre of mass (spec eq. 6), plus the roll moment of the
    # tail's side force when the rotor plane is off the centre of mass (h != 0)
    torque = np.array(
        [
            l2 * (f2 - f1) - (h * f3_lat if side else 0.0),
            l1 * f3_ax - l3 * (f1 + f2),
            -l1 * f3_lat,
        ]
    )
    # reaction torques: +c f1 e_z, -c f2 e_z, -c f3 n3
    torque[2] += c * (f1 - f2 - f3_ax)
    if params.effects.tail_reaction_pitch:
        torque[1] -= c * f3_lat
    return force, torque


def drag_wrench(v_rel_B_mps: np.ndarray, params: VehicleParams) -> tuple[np.ndarray, np.ndarray]:
    """Body drag force and its torque about the centre of mass, both in B.

    Parameters
    ----------
    v_rel_B_mps : numpy.ndarray, shape (3,)
        Velocity of the body relative to the air, in B (m/s).
    params : VehicleParams
    """
    d = params.drag
    force = -np.asarray(d.linear_Nspm) * v_rel_B_mps - np.asarray(d.quadratic_Ns2pm2) * np.abs(v_rel_B_mps) * v_rel_B_mps
    torque = np.cross(np.asarray(d.center_of_pressure_B_m), force)
    return force, torque


def saturate_command(u: np.ndarray, params: VehicleParams) -> np.ndarray:
    """The command the actuators can follow: speeds and tilt clamped to their limits.

    Parameters
    ----------
    u : numpy.ndarray, shape (INPUT_SIZE,)
        ``[omega1, omega2, omega3, tilt]`` command (rad/s, rad).
    """
    out = np.empty_like(np.asarray(u, dtype=float))
    out[U_OMEGA] = np.clip(u[U_OMEGA], params.rotor.speed_min_radps, params.rotor.speed_max_radps)
    out[U_TILT] = np.clip(u[U_TILT], -params.servo.tilt_max_rad, params.servo.tilt_max_rad)
    return out


def actuator_derivatives(x: np.ndarray, u: np.ndarray, params: VehicleParams) -> tuple[np.ndarray, float]:
    """Rates of the motor speeds and tilt: first-order lags to the saturated command.

    The servo's rate is further limited to ``params.servo.rate_max_radps``.
    """
    u_sat = saturate_command(u, params)
    omega_dot = (u_sat[U_OMEGA] - x[OMEGA]) / params.rotor.time_constant_s
    rate_max = params.servo.rate_max_radps
    tilt_dot = float(np.clip((u_sat[U_TILT] - x[I_TILT]) / params.servo.time_constant_s, -rate_max, rate_max))
    return omega_dot, tilt_dot


def derivatives(
    x: np.ndarray,
    u: np.ndarray,
    params: VehicleParams,
    ext: np.ndarray = NO_EXTERNAL,
    mount: Mount = Mount.FREE,
) -> np.ndarray:
    """State derivative of the truth plant.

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
    q = x[Q_WB]
    w = x[W_B]
    R = quat_to_rotmat(q)

    f_rot, tau_rot = rotor_wrench(x[OMEGA], x[I_TILT], params)
    v_rel_B = R.T @ (x[V_W] - ext[EXT_WIND_W])
    f_drag, tau_drag = drag_wrench(v_rel_B, params)

    force_B = f_rot + f_drag + ext[EXT_FORCE_B]
    torque_B = tau_rot + tau_drag + ext[EXT_TORQUE_B]

    J = params.J
    xdot = np.empty(STATE_SIZE)
    xdot[P_W] = x[V_W]
    xdot[V_W] = R @ force_B / params.mass_kg
    xdot[I_V_Z] -= params.gravity_mps2
    xdot[Q_WB] = quat_derivative(q, w)
    xdot[W_B] = params.J_inv @ (torque_B - np.cross(w, J @ w))
    omega_dot, tilt_dot = actuator_derivatives(x, u, params)
    xdot[OMEGA] = omega_dot
    xdot[TILT] = tilt_dot
    if mount == Mount.TESTBED:
        xdot[P_W_XY] = 0.0
        xdot[V_W_XY] = 0.0
    return xdot
