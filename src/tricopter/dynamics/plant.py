"""Truth-plant dynamics of the tilt tricopter, compiled: ``xdot = f(x, u, vehicle, ext, mount)``.

The model (docs/conventions.md, spec §0-§2):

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

Everything is a pure function of its arguments, written once for numba on the flat state
(:mod:`tricopter.state`) and a :data:`~tricopter.params.VEHICLE` record; the ``*_into`` kernels
write into caller-provided arrays so that a simulation loop allocates nothing per step, and the
Python functions :func:`derivatives`, :func:`rk4_step`, :func:`rotor_wrench` and
:func:`drag_wrench` call them for one state. With ``NUMBA_DISABLE_JIT=1`` the same code runs as
Python, slowly.
"""

from __future__ import annotations

import enum
import math

import numba as nb
import numpy as np

from ..params import VehicleParams
from ..rotation import rotmat_core
from ..state import EXT_FORCE_B, EXT_SIZE, EXT_TORQUE_B, EXT_WIND_W, I_TILT, OMEGA, P_W, Q_WB, STATE_SIZE, V_W, W_B

__all__ = [
    "NO_EXTERNAL",
    "Mount",
    "derivatives",
    "derivatives_into",
    "derivatives_work_into",
    "drag_wrench",
    "rk4_step",
    "rk4_step_into",
    "rotor_wrench",
    "rotor_wrench_core",
    "saturate_command",
]

NO_EXTERNAL = np.zeros(EXT_SIZE)
NO_EXTERNAL.setflags(write=False)


class Mount(enum.IntEnum):
    """How the vehicle is held."""

    FREE = 0
    TESTBED = 1


_P, _V, _Q, _W, _OM, _TL = P_W.start, V_W.start, Q_WB.start, W_B.start, OMEGA.start, I_TILT
_EF, _ET, _EW = EXT_FORCE_B.start, EXT_TORQUE_B.start, EXT_WIND_W.start
_TESTBED = int(Mount.TESTBED)


@nb.njit(cache=True, inline="always")
def rotor_wrench_core(o1, o2, o3, tilt, p):
    """Force and torque of the three rotors on the body, both in B: ``(fx, fy, fz, tx, ty, tz)``.

    ``o1, o2, o3`` the rotor speeds (rad/s), ``tilt`` the tail tilt (rad), ``p`` a VEHICLE record.
    The moments are those of spec eq. 6; the tail's side force also rolls the body when the rotor
    plane is off the centre of mass (``rotor_height_m != 0``).
    """
    k, c = p.thrust_coeff_Ns2prad2, p.reaction_coeff_m
    f1, f2, f3 = k * o1 * o1, k * o2 * o2, k * o3 * o3
    f3_lat, f3_ax = f3 * math.sin(tilt), f3 * math.cos(tilt)
    side = p.tail_side_force
    fy = f3_lat if side else 0.0
    fz = f1 + f2 + f3_ax
    tx = p.l2_lateral_m * (f2 - f1) - (p.rotor_height_m * f3_lat if side else 0.0)
    ty = p.l1_tail_m * f3_ax - p.l3_front_m * (f1 + f2)
    # reaction torques +c f1 e_z, -c f2 e_z, -c f3 n3 with n3 = [0, sin a, cos a]
    tz = -p.l1_tail_m * f3_lat + c * (f1 - f2 - f3_ax)
    if p.tail_reaction_pitch:
        ty -= c * f3_lat
    return 0.0, fy, fz, tx, ty, tz


@nb.njit(cache=True, inline="always")
def _stages(x, u, p, ext, dt, mount, n_stages, work, out):
    """The derivative evaluated ``n_stages`` times in one loop: 1 gives the derivative at ``x``,
    4 the classical RK4 step (``u`` and ``ext`` held). One copy of the physics inside one loop is
    about twice as fast as four calls of a derivative function.

    ``work`` is ``(5, STATE_SIZE)`` scratch: rows 0-3 the stage derivatives, row 4 the stage state.
    """
    n = x.shape[0]
    xt = work[4]
    for i in range(n):
        xt[i] = x[i]
    J, J_inv = p.J_kgm2, p.J_inv_per_kgm2
    lin, quad, cop = p.drag_linear_Nspm, p.drag_quadratic_Ns2pm2, p.center_of_pressure_B_m
    for s in range(n_stages):
        d = work[s]
        vx, vy, vz = xt[_V], xt[_V + 1], xt[_V + 2]
        qw, qx, qy, qz = xt[_Q], xt[_Q + 1], xt[_Q + 2], xt[_Q + 3]
        wx, wy, wz = xt[_W], xt[_W + 1], xt[_W + 2]

        r00, r01, r02, r10, r11, r12, r20, r21, r22 = rotmat_core(qw, qx, qy, qz)  # R_WB

        fx, fy, fz, tx, ty, tz = rotor_wrench_core(xt[_OM], xt[_OM + 1], xt[_OM + 2], xt[_TL], p)

        # drag against the air-relative velocity, in B: v_rel_B = R^T (v_W - wind_W)
        ax_, ay_, az_ = vx - ext[_EW], vy - ext[_EW + 1], vz - ext[_EW + 2]
        bx = r00 * ax_ + r10 * ay_ + r20 * az_
        by = r01 * ax_ + r11 * ay_ + r21 * az_
        bz = r02 * ax_ + r12 * ay_ + r22 * az_
        dfx = -lin[0] * bx - quad[0] * abs(bx) * bx
        dfy = -lin[1] * by - quad[1] * abs(by) * by
        dfz = -lin[2] * bz - quad[2] * abs(bz) * bz
        fx += dfx + ext[_EF]
        fy += dfy + ext[_EF + 1]
        fz += dfz + ext[_EF + 2]
        tx += cop[1] * dfz - cop[2] * dfy + ext[_ET]
        ty += cop[2] * dfx - cop[0] * dfz + ext[_ET + 1]
        tz += cop[0] * dfy - cop[1] * dfx + ext[_ET + 2]

        inv_m = p.inv_mass_per_kg
        d[_P], d[_P + 1], d[_P + 2] = vx, vy, vz
        d[_V] = (r00 * fx + r01 * fy + r02 * fz) * inv_m
        d[_V + 1] = (r10 * fx + r11 * fy + r12 * fz) * inv_m
        d[_V + 2] = (r20 * fx + r21 * fy + r22 * fz) * inv_m - p.gravity_mps2
        # q_dot = 0.5 q (x) [0, w]
        d[_Q] = 0.5 * (-qx * wx - qy * wy - qz * wz)
        d[_Q + 1] = 0.5 * (qw * wx + qy * wz - qz * wy)
        d[_Q + 2] = 0.5 * (qw * wy - qx * wz + qz * wx)
        d[_Q + 3] = 0.5 * (qw * wz + qx * wy - qy * wx)
        # w_dot = J^-1 (tau - w x J w)
        hx = J[0, 0] * wx + J[0, 1] * wy + J[0, 2] * wz
        hy = J[1, 0] * wx + J[1, 1] * wy + J[1, 2] * wz
        hz = J[2, 0] * wx + J[2, 1] * wy + J[2, 2] * wz
        mx = tx - (wy * hz - wz * hy)
        my = ty - (wz * hx - wx * hz)
        mz = tz - (wx * hy - wy * hx)
        d[_W] = J_inv[0, 0] * mx + J_inv[0, 1] * my + J_inv[0, 2] * mz
        d[_W + 1] = J_inv[1, 0] * mx + J_inv[1, 1] * my + J_inv[1, 2] * mz
        d[_W + 2] = J_inv[2, 0] * mx + J_inv[2, 1] * my + J_inv[2, 2] * mz

        # actuators: first-order lags to the saturated command, the servo rate-limited
        lo, hi, inv_tau_m = p.speed_min_radps, p.speed_max_radps, p.inv_motor_tau_per_s
        for i in range(3):
            d[_OM + i] = (min(max(u[i], lo), hi) - xt[_OM + i]) * inv_tau_m
        tmax, rmax = p.tilt_max_rad, p.tilt_rate_max_radps
        rate = (min(max(u[3], -tmax), tmax) - xt[_TL]) * p.inv_servo_tau_per_s
        d[_TL] = min(max(rate, -rmax), rmax)
        if mount == _TESTBED:
            d[_P] = 0.0
            d[_P + 1] = 0.0
            d[_V] = 0.0
            d[_V + 1] = 0.0

        if s < n_stages - 1:
            c = dt if s == 2 else 0.5 * dt
            for i in range(n):
                xt[i] = x[i] + c * d[i]
    if n_stages == 4:
        k1, k2, k3, k4 = work[0], work[1], work[2], work[3]
        for i in range(n):
            out[i] = x[i] + (dt / 6.0) * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
    else:
        for i in range(n):
            out[i] = work[0, i]


@nb.njit(cache=True)
def derivatives_into(x, u, p, ext, mount, out):
    """The state derivative into ``out`` (shape ``(STATE_SIZE,)``).

    Parameters
    ----------
    x : numpy.ndarray, shape (STATE_SIZE,)
        State in the layout of :mod:`tricopter.state`.
    u : numpy.ndarray, shape (INPUT_SIZE,)
        Actuator command ``[omega1, omega2, omega3, tilt]`` (rad/s, rad).
    p : numpy.record
        The true vehicle (:data:`~tricopter.params.VEHICLE`).
    ext : numpy.ndarray, shape (EXT_SIZE,)
        Disturbance force (N, in B), torque (N m, in B) and wind velocity (m/s, in W).
    mount : int
        :class:`Mount` (0 free, 1 test bed).
    out : numpy.ndarray, shape (STATE_SIZE,)
    """
    _stages(x, u, p, ext, 0.0, mount, 1, np.empty((5, x.shape[0])), out)


@nb.njit(cache=True, inline="always")
def derivatives_work_into(x, u, p, ext, mount, out, work):
    """:func:`derivatives_into` with the caller's ``(5, STATE_SIZE)`` scratch ``work``, for a
    loop that evaluates the derivative at every step and should not allocate."""
    _stages(x, u, p, ext, 0.0, mount, 1, work, out)


@nb.njit(cache=True)
def rk4_step_into(x, u, p, ext, dt, mount, out, work):
    """One classical RK4 step of the plant into ``out`` (``u`` and ``ext`` held over the step).

    The quaternion is not renormalised here, so the integrator's own accuracy can be tested;
    ``work`` is ``(5, STATE_SIZE)`` scratch.
    """
    _stages(x, u, p, ext, dt, mount, 4, work, out)


def derivatives(
    x: np.ndarray,
    u: np.ndarray,
    params: VehicleParams,
    ext: np.ndarray = NO_EXTERNAL,
    mount: Mount = Mount.FREE,
) -> np.ndarray:
    """The state derivative of the truth plant (:func:`derivatives_into` for one state).

    Returns
    -------
    numpy.ndarray, shape (STATE_SIZE,)
    """
    out = np.empty(STATE_SIZE)
    derivatives_into(_f64(x), _f64(u), params.record, _f64(ext), int(mount), out)
    return out


def rk4_step(
    x: np.ndarray,
    u: np.ndarray,
    params: VehicleParams,
    dt_s: float,
    ext: np.ndarray = NO_EXTERNAL,
    mount: Mount = Mount.FREE,
) -> np.ndarray:
    """One RK4 step of the truth plant (:func:`rk4_step_into` for one state)."""
    out = np.empty(STATE_SIZE)
    rk4_step_into(_f64(x), _f64(u), params.record, _f64(ext), float(dt_s), int(mount), out, np.empty((5, STATE_SIZE)))
    return out


def rotor_wrench(omega_radps: np.ndarray, tilt_rad: float, params: VehicleParams) -> tuple[np.ndarray, np.ndarray]:
    """Force and torque of the three rotors on the body, both in B (:func:`rotor_wrench_core`).

    Parameters
    ----------
    omega_radps : numpy.ndarray, shape (3,)
    tilt_rad : float
    params : VehicleParams

    Returns
    -------
    force_B_N, torque_B_Nm : numpy.ndarray, shape (3,)
    """
    o1, o2, o3 = (float(w) for w in omega_radps[:3])
    w = _rotor_wrench(o1, o2, o3, float(tilt_rad), params.record)
    return np.array(w[:3]), np.array(w[3:])


@nb.njit(cache=True)
def _rotor_wrench(o1, o2, o3, tilt, p):
    return rotor_wrench_core(o1, o2, o3, tilt, p)


def drag_wrench(v_rel_B_mps: np.ndarray, params: VehicleParams) -> tuple[np.ndarray, np.ndarray]:
    """Body drag force and its torque about the centre of mass, both in B: the plant's drag at
    zero wind, level attitude and the given air-relative velocity (taken from
    :func:`derivatives_into` with the rotors stopped)."""
    x = np.zeros(STATE_SIZE)
    x[Q_WB.start] = 1.0
    x[V_W] = v_rel_B_mps
    xdot = np.empty(STATE_SIZE)
    p = params.record
    stopped = p.copy()
    stopped.thrust_coeff_Ns2prad2 = 0.0
    stopped.gravity_mps2 = 0.0
    derivatives_into(x, np.zeros(4), stopped, NO_EXTERNAL, int(Mount.FREE), xdot)
    force = xdot[V_W] * params.mass_kg
    return force, np.cross(np.asarray(params.drag.center_of_pressure_B_m), force)


def saturate_command(u: np.ndarray, params: VehicleParams) -> np.ndarray:
    """The command the actuators can follow: speeds and tilt clamped to their limits."""
    out = np.asarray(u, dtype=float).copy()
    out[:3] = np.clip(out[:3], params.rotor.speed_min_radps, params.rotor.speed_max_radps)
    out[3] = np.clip(out[3], -params.servo.tilt_max_rad, params.servo.tilt_max_rad)
    return out


def _f64(a) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=np.float64)
