"""Baseline controller: cascaded attitude (angle P -> body-rate PI) and altitude PID, through the mixer.

* Angle loop: Euler-rate set point ``kp_att (eta_d - eta) + eta_d_dot``, mapped to a body-rate set
  point with ``Psi`` of the measured attitude.
* Rate loop: PI (optional filtered D) on the body-rate error gives an angular acceleration,
  turned into torque with the *nominal* inertia, ``tau = J a + w x J w``.
* Altitude: PID on the height error with the derivative on the measured vertical speed, plus
  gravity feed-forward and tilt compensation: ``F = m (g + a_z) / (cos(roll) cos(pitch))``.
* Allocation with attitude torques before collective on the nominal ``b`` and ``c``; the wrench
  the mixer could realise is fed back to every integrator (back-calculation anti-windup).

Gains are in acceleration units (1/s, 1/s², ...) so one set suits vehicles of any size whose
actuators are about as fast; the defaults are for 30-60 ms actuator lags.

This file is also the pattern of a controller kind (``docs/controllers.md``): a parameter record
and a state record, a compiled :func:`update` and :func:`reset`, and a Python class that builds
the records (the simulation compiles its loop with :func:`update` in it,
:mod:`tricopter.sim.kernels`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba as nb
import numpy as np

from ..allocation import MixerModel
from ..params import VehicleParams, new_record
from .base import CompiledController, KindKernels
from .channels import (
    CHANNEL_MIXER,
    I_ALT,
    MIN_TILT_COMPENSATION,
    channel_command_into,
    channel_errors_into,
    channel_mixer_record,
)
from .pid_element import PID, PID_STATE, pid_commit, pid_record, pid_reset, pid_update

__all__ = [
    "CASCADED_PID_PARAMS",
    "CASCADED_PID_STATE",
    "CascadedPID",
    "CascadedPIDGains",
    "body_rate_setpoint",
    "rate_loop_commit",
    "rate_loop_into",
    "reset",
    "update",
]


@dataclass(frozen=True)
class CascadedPIDGains:
    """Gains of :class:`CascadedPID` (per axis: roll, pitch, yaw).

    Attributes
    ----------
    attitude_kp_per_s : tuple of 3 float
        Angle-loop gain (1/s).
    rate_kp_per_s, rate_ki_per_s2, rate_kd : tuple of 3 float
        Rate-loop PID on the body-rate error, output in rad/s².
    rate_derivative_filter_s : float
    altitude_kp_per_s2, altitude_ki_per_s3, altitude_kd_per_s : float
        Altitude PID, output in m/s².
    """

    attitude_kp_per_s: tuple[float, float, float] = (6.0, 6.0, 4.0)
    rate_kp_per_s: tuple[float, float, float] = (18.0, 18.0, 12.0)
    rate_ki_per_s2: tuple[float, float, float] = (40.0, 40.0, 20.0)
    rate_kd: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rate_derivative_filter_s: float = 0.01
    altitude_kp_per_s2: float = 6.0
    altitude_ki_per_s3: float = 3.0
    altitude_kd_per_s: float = 5.0


CASCADED_PID_PARAMS = np.dtype(
    [
        ("mix", CHANNEL_MIXER),  # the nominal vehicle and its mixer
        ("J_inv_per_kgm2", "f8", (3, 3)),  # nominal
        ("attitude_kp_per_s", "f8", (3,)),
        ("rate_pid", PID, (3,)),  # body-rate loops, output rad/s^2
        ("altitude_pid", PID),  # output m/s^2
    ],
    align=True,
)
CASCADED_PID_STATE = np.dtype(
    [
        ("rate_pid", PID_STATE, (3,)),
        ("altitude_pid", PID_STATE),
        # scratch of an update (not state): errors, their rates, efforts, applied efforts
        ("error", "f8", (4,)),
        ("error_rate", "f8", (4,)),
        ("effort", "f8", (4,)),
        ("applied", "f8", (4,)),
    ],
    align=True,
)


@nb.njit(cache=True, error_model="numpy", inline="always")
def body_rate_setpoint(kp, e0, e1, e2, f0, f1, f2, roll, pitch):
    """The angle loop: the body-rate set point ``Psi(roll, pitch) (kp e + f)`` of the Euler-angle
    errors ``e`` and the Euler-rate feed-forward ``f``, with
    ``Psi = [[1, 0, -st], [0, cf, ct sf], [0, -sf, ct cf]]``."""
    v0 = kp[0] * e0 + f0
    v1 = kp[1] * e1 + f1
    v2 = kp[2] * e2 + f2
    sf, cf = math.sin(roll), math.cos(roll)
    st, ct = math.sin(pitch), math.cos(pitch)
    return v0 + -st * v2, cf * v1 + ct * sf * v2, -sf * v1 + ct * cf * v2


@nb.njit(cache=True, error_model="numpy", inline="always")
def rate_loop_into(cp, cs, wd0, wd1, wd2, y, effort):
    """The rate loop: the body-rate errors' PI (D) as angular accelerations, times the NOMINAL
    inertia, into the torque efforts ``effort[0:3]`` (before the gyroscopic term)."""
    a0 = pid_update(cp.rate_pid[0], cs.rate_pid[0], wd0 - y[3], False, 0.0)
    a1 = pid_update(cp.rate_pid[1], cs.rate_pid[1], wd1 - y[4], False, 0.0)
    a2 = pid_update(cp.rate_pid[2], cs.rate_pid[2], wd2 - y[5], False, 0.0)
    J = cp.mix.J_kgm2
    effort[0] = J[0, 0] * a0 + J[0, 1] * a1 + J[0, 2] * a2
    effort[1] = J[1, 0] * a0 + J[1, 1] * a1 + J[1, 2] * a2
    effort[2] = J[2, 0] * a0 + J[2, 1] * a1 + J[2, 2] * a2


@nb.njit(cache=True, error_model="numpy", inline="always")
def rate_loop_commit(cp, cs, saturated, applied):
    """Back-calculation of the rate integrators with the torques the mixer could realise."""
    Ji = cp.J_inv_per_kgm2
    for i in range(3):
        acc_applied = Ji[i, 0] * applied[0] + Ji[i, 1] * applied[1] + Ji[i, 2] * applied[2]
        pid_commit(cp.rate_pid[i], cs.rate_pid[i], saturated, acc_applied)


@nb.njit(cache=True, error_model="numpy", inline="always")
def demand_signals_into(cp, y, effort, wd0, wd1, wd2, saturated, sig):
    """The signals ``[tau_des (3), thrust_des, w_des (3), saturated]`` of an update."""
    J = cp.mix.J_kgm2
    w0, w1, w2 = y[3], y[4], y[5]
    h0 = J[0, 0] * w0 + J[0, 1] * w1 + J[0, 2] * w2
    h1 = J[1, 0] * w0 + J[1, 1] * w1 + J[1, 2] * w2
    h2 = J[2, 0] * w0 + J[2, 1] * w1 + J[2, 2] * w2
    tilt_comp = max(math.cos(y[0]) * math.cos(y[1]), MIN_TILT_COMPENSATION)
    sig[0] = effort[0] + (w1 * h2 - w2 * h1)
    sig[1] = effort[1] + (w2 * h0 - w0 * h2)
    sig[2] = effort[2] + (w0 * h1 - w1 * h0)
    sig[3] = (cp.mix.mass_kg * cp.mix.gravity_mps2 + effort[I_ALT]) / tilt_comp
    sig[4] = wd0
    sig[5] = wd1
    sig[6] = wd2
    sig[7] = 1.0 if saturated else 0.0


@nb.njit(cache=True, error_model="numpy")
def update(t_s, y, ref, cp, cs, u, sig):
    """One update: the command into ``u`` (4), the signals ``[tau_des (3), thrust_des, w_des (3),
    saturated]`` into ``sig``; advances ``cs``.

    Parameters
    ----------
    t_s : float
        Time (s); unused.
    y, ref : numpy.ndarray, shape (12,)
        Measurement (MEAS layout) and reference (REF layout).
    cp, cs : numpy.record
        :data:`CASCADED_PID_PARAMS` and :data:`CASCADED_PID_STATE`.
    u, sig : numpy.ndarray
    """
    err, rate, effort, applied = cs.error, cs.error_rate, cs.effort, cs.applied
    channel_errors_into(y, ref, err, rate)
    wd0, wd1, wd2 = body_rate_setpoint(cp.attitude_kp_per_s, err[0], err[1], err[2], ref[4], ref[5], ref[6], y[0], y[1])
    rate_loop_into(cp, cs, wd0, wd1, wd2, y, effort)
    # altitude: D on the measured vertical speed, reference acceleration fed forward
    a_z = pid_update(cp.altitude_pid, cs.altitude_pid, err[I_ALT], True, -rate[I_ALT]) + ref[8 + I_ALT]
    m = cp.mix.mass_kg
    effort[I_ALT] = m * a_z
    b, r = cp.mix.mixer.thrust_coeff_Ns2prad2, cp.mix.mixer.reaction_ratio_Nms2prad2
    saturated = channel_command_into(effort, y, cp.mix, b, r, u, applied)
    # back-calculation with what the mixer could realise (a raised collective is no limit)
    rate_loop_commit(cp, cs, saturated, applied)
    a_z_applied = min(applied[I_ALT], effort[I_ALT]) / m - ref[8 + I_ALT]
    pid_commit(cp.altitude_pid, cs.altitude_pid, saturated, a_z_applied)
    demand_signals_into(cp, y, effort, wd0, wd1, wd2, saturated, sig)


@nb.njit(cache=True)
def reset(cp, cs):
    """Every integrator zeroed."""
    for i in range(3):
        pid_reset(cs.rate_pid[i])
    pid_reset(cs.altitude_pid)


class CascadedPID(CompiledController):
    """Cascaded attitude and altitude PID through the mixer (the package's baseline).

    Parameters
    ----------
    model : VehicleParams
        The controller's nominal vehicle (mass, inertia, geometry, b, c, limits).
    gains : CascadedPIDGains
    rate_hz : float
        Control rate.
    """

    kernels = KindKernels(update, reset)
    signal_names: tuple[str, ...] = (
        "tau_des_x_Nm",
        "tau_des_y_Nm",
        "tau_des_z_Nm",
        "thrust_des_N",
        "w_des_x_radps",
        "w_des_y_radps",
        "w_des_z_radps",
        "saturated",
    )

    def __init__(self, model: VehicleParams, gains: CascadedPIDGains, rate_hz: float):
        self.model = model
        self.gains = gains
        self.rate_hz = float(rate_hz)
        dt = 1.0 / self.rate_hz
        g = gains
        p = new_record(CASCADED_PID_PARAMS)
        p.mix = channel_mixer_record(model, MixerModel.from_vehicle(model))
        p.J_inv_per_kgm2[:] = model.J_inv
        p.attitude_kp_per_s[:] = g.attitude_kp_per_s
        for i in range(3):
            kp, ki, kd = g.rate_kp_per_s[i], g.rate_ki_per_s2[i], g.rate_kd[i]
            p.rate_pid[i] = pid_record(kp, ki, kd, dt, g.rate_derivative_filter_s)
        p.altitude_pid = pid_record(g.altitude_kp_per_s2, g.altitude_ki_per_s3, g.altitude_kd_per_s, dt)
        self.params = p
        self.state = new_record(CASCADED_PID_STATE)
        self._init_buffers()
        self.reset()
