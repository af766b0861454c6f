"""Compiled cascaded PID (``kind = "cascaded_pid"``): :class:`tricopter.control.cascaded_pid.CascadedPID`.

The PID elements are those of :mod:`tricopter.fast.ctrl_pid`; the 3x3 products (``Psi``, ``J``,
``J^-1``) are sequential loops, so they agree with NumPy's BLAS products to rounding.

Layouts
-------
``cp = [channel-mixer header (ctrl_pid.MIX_SIZE, with J), J_inv (9, row-major),
attitude_kp_per_s (3), rate PID element x 3 (ctrl_pid.PE_SIZE each), altitude PID element]``.

``cs = [rate PID state x 3, altitude PID state (ctrl_pid.PS_SIZE each), scratch]``; the scratch
(errors, rates, efforts, applied efforts, 4 each) is overwritten by every update and is not state.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from ..control.cascaded_pid import CascadedPID
from ..control.channels import MIN_TILT_COMPENSATION
from ..references.setpoint import REF_ACC, REF_RATE
from ..sensors.suite import MEAS_EULER, MEAS_W_B
from .ctrl_pid import (
    CP_G,
    CP_J,
    CP_MASS,
    MIX_SIZE,
    PE_SIZE,
    PS_SIZE,
    command_from_effort,
    pack_channel_mixer,
    pack_pid_element,
    pack_pid_element_state,
    pid_element_commit,
    pid_element_update,
)
from .mixer import channel_errors_fast

__all__ = ["N_SIGNALS", "pack", "update"]

_N_ETA = 4
_I_ALT = 3
_RATE = REF_RATE.start
_ACC = REF_ACC.start
_EU = MEAS_EULER.start
_WB = MEAS_W_B.start
_MIN_TILT = MIN_TILT_COMPENSATION

CP_JINV = MIX_SIZE
CP_KATT = CP_JINV + 9
CP_RATE_PID = CP_KATT + 3
CP_ALT_PID = CP_RATE_PID + 3 * PE_SIZE
CP_SIZE = CP_ALT_PID + PE_SIZE

CS_RATE_PID = 0
CS_ALT_PID = CS_RATE_PID + 3 * PS_SIZE
CS_ERR = CS_ALT_PID + PS_SIZE
CS_RATE = CS_ERR + _N_ETA
CS_EFFORT = CS_RATE + _N_ETA
CS_APPLIED = CS_EFFORT + _N_ETA
CS_SIZE = CS_APPLIED + _N_ETA

N_SIGNALS = len(CascadedPID.signal_names)


def pack(controller: CascadedPID) -> tuple[np.ndarray, np.ndarray]:
    """``(cp, cs)`` of a :class:`CascadedPID` (call right after ``controller.reset(rng)``).

    Parameters
    ----------
    controller : CascadedPID

    Returns
    -------
    cp : numpy.ndarray, shape (CP_SIZE,)
    cs : numpy.ndarray, shape (CS_SIZE,)
    """
    c = controller
    cp = np.zeros(CP_SIZE)
    cp[:MIX_SIZE] = pack_channel_mixer(c.mix)
    cp[CP_JINV : CP_JINV + 9] = np.asarray(c.model.J_inv, dtype=np.float64).ravel()
    cp[CP_KATT : CP_KATT + 3] = c.gains.attitude_kp_per_s
    cs = np.zeros(CS_SIZE)
    for i, pid in enumerate(c.rate_pids):
        cp[CP_RATE_PID + i * PE_SIZE : CP_RATE_PID + (i + 1) * PE_SIZE] = pack_pid_element(pid)
        cs[CS_RATE_PID + i * PS_SIZE : CS_RATE_PID + (i + 1) * PS_SIZE] = pack_pid_element_state(pid)
    cp[CP_ALT_PID : CP_ALT_PID + PE_SIZE] = pack_pid_element(c.altitude_pid)
    cs[CS_ALT_PID : CS_ALT_PID + PS_SIZE] = pack_pid_element_state(c.altitude_pid)
    return cp, cs


@nb.njit(cache=True)
def update(t_s, y, ref, cp, cs, u_out, sig_out):
    """``CascadedPID.update(t_s, y, ref)`` then ``signals()``: command into ``u_out`` (4), signals
    ``[tau_des (3), thrust_des, w_des (3), saturated]`` into ``sig_out``; advances ``cs``.

    Parameters
    ----------
    t_s : float
        Time (s); unused, as by the readable controller.
    y, ref : numpy.ndarray, shape (12,)
        Measurement (MEAS layout) and reference (REF layout).
    cp, cs : numpy.ndarray
        Packed parameters and state (:func:`pack`); ``cs`` is advanced.
    u_out : numpy.ndarray, shape (4,)
        Written with the command ``[omega1, omega2, omega3 (rad/s), tilt (rad)]``.
    sig_out : numpy.ndarray, shape (N_SIGNALS,)
        Written with the signals.
    """
    err = cs[CS_ERR : CS_ERR + _N_ETA]
    rate = cs[CS_RATE : CS_RATE + _N_ETA]
    effort = cs[CS_EFFORT : CS_EFFORT + _N_ETA]
    applied = cs[CS_APPLIED : CS_APPLIED + _N_ETA]
    channel_errors_fast(y, ref, err, rate)
    roll, pitch = y[_EU], y[_EU + 1]
    w0, w1, w2 = y[_WB], y[_WB + 1], y[_WB + 2]
    # w_des = Psi(euler) (kp_att e + eta_d_dot), Psi = [[1, 0, -st], [0, cf, ct sf], [0, -sf, ct cf]]
    v0 = cp[CP_KATT] * err[0] + ref[_RATE]
    v1 = cp[CP_KATT + 1] * err[1] + ref[_RATE + 1]
    v2 = cp[CP_KATT + 2] * err[2] + ref[_RATE + 2]
    sf, cf = math.sin(roll), math.cos(roll)
    st, ct = math.sin(pitch), math.cos(pitch)
    wd0 = v0 + -st * v2
    wd1 = cf * v1 + ct * sf * v2
    wd2 = -sf * v1 + ct * cf * v2
    a0 = pid_element_update(cp, CP_RATE_PID, cs, CS_RATE_PID, wd0 - w0, False, 0.0)
    a1 = pid_element_update(cp, CP_RATE_PID + PE_SIZE, cs, CS_RATE_PID + PS_SIZE, wd1 - w1, False, 0.0)
    a2 = pid_element_update(cp, CP_RATE_PID + 2 * PE_SIZE, cs, CS_RATE_PID + 2 * PS_SIZE, wd2 - w2, False, 0.0)
    # altitude: D on the measured vertical speed, reference acceleration fed forward
    a_z = pid_element_update(cp, CP_ALT_PID, cs, CS_ALT_PID, err[_I_ALT], True, -rate[_I_ALT]) + ref[_ACC + _I_ALT]
    m = cp[CP_MASS]
    j = CP_J
    effort[0] = cp[j] * a0 + cp[j + 1] * a1 + cp[j + 2] * a2
    effort[1] = cp[j + 3] * a0 + cp[j + 4] * a1 + cp[j + 5] * a2
    effort[2] = cp[j + 6] * a0 + cp[j + 7] * a1 + cp[j + 8] * a2
    effort[_I_ALT] = m * a_z
    saturated = command_from_effort(effort, y, cp, u_out, applied)
    # back-calculation with what the mixer could realise (a raised collective is no limit)
    ji = CP_JINV
    for i in range(3):
        acc_applied = cp[ji + 3 * i] * applied[0] + cp[ji + 3 * i + 1] * applied[1] + cp[ji + 3 * i + 2] * applied[2]
        pid_element_commit(cp, CP_RATE_PID + i * PE_SIZE, cs, CS_RATE_PID + i * PS_SIZE, saturated, acc_applied)
    a_z_applied = min(applied[_I_ALT], effort[_I_ALT]) / m - ref[_ACC + _I_ALT]
    pid_element_commit(cp, CP_ALT_PID, cs, CS_ALT_PID, saturated, a_z_applied)

    h0 = cp[j] * w0 + cp[j + 1] * w1 + cp[j + 2] * w2
    h1 = cp[j + 3] * w0 + cp[j + 4] * w1 + cp[j + 5] * w2
    h2 = cp[j + 6] * w0 + cp[j + 7] * w1 + cp[j + 8] * w2
    tilt_comp = max(math.cos(roll) * math.cos(pitch), _MIN_TILT)
    sig_out[0] = effort[0] + (w1 * h2 - w2 * h1)
    sig_out[1] = effort[1] + (w2 * h0 - w0 * h2)
    sig_out[2] = effort[2] + (w0 * h1 - w1 * h0)
    sig_out[3] = (m * cp[CP_G] + effort[_I_ALT]) / tilt_comp
    sig_out[4] = wd0
    sig_out[5] = wd1
    sig_out[6] = wd2
    sig_out[7] = 1.0 if saturated else 0.0
