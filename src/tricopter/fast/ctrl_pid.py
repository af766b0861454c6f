"""Compiled per-channel PID (``kind = "pid"``): :class:`tricopter.control.pid.ChannelPID`.

Also home of the compiled :class:`~tricopter.control.pid_element.PIDElement`
(:func:`pid_element_update`, :func:`pid_element_commit`) and of the packed
:class:`~tricopter.control.channels.ChannelMixer` header (:func:`pack_channel_mixer`) that the
other channel controllers (``ctrl_lqg``, ``ctrl_hinf``, ``ctrl_cascaded_pid``) share.

Layouts
-------
Channel-mixer header (the first :data:`MIX_SIZE` entries of every channel controller's ``cp``):
``[mp (9, fast.mixer.pack_mixer), mass_kg, gravity_mps2, J (9, row-major)]`` at
:data:`CP_MP`, :data:`CP_MASS`, :data:`CP_G`, :data:`CP_J`.

PID element, parameters (:data:`PE_SIZE` floats at an offset of ``cp``):
``[kp, ki, kd, dt_s, derivative_filter_s, tracking_time_s]`` (``tracking_time_s`` may be inf);
state (:data:`PS_SIZE` floats at an offset of ``cs``):
``[integral, derivative, previous, has_previous (0/1), output, pending_error]``.

``ChannelPID``: ``cp = [header, scale (4: J_xx, J_yy, J_zz, mass), anti_windup (0/1),
PID element x 4 (roll, pitch, yaw, altitude)]``; ``cs = [PID state x 4, scratch]``; the scratch
(errors, rates, efforts, applied efforts, 4 each) is overwritten by every update and is not state.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from ..control.channels import ChannelMixer
from ..control.pid import ChannelPID
from ..control.pid_element import PIDElement
from ..references.setpoint import REF_ACC
from .mixer import channel_command_fast, channel_errors_fast, pack_mixer

__all__ = [
    "N_SIGNALS",
    "command_from_effort",
    "pack",
    "pack_channel_mixer",
    "pack_pid_element",
    "pack_pid_element_state",
    "pid_element_commit",
    "pid_element_update",
    "update",
]

_N_ETA = 4
_I_ALT = 3
_ACC = REF_ACC.start

# channel-mixer header
CP_MP = 0
CP_MASS = 9
CP_G = 10
CP_J = 11
MIX_SIZE = 20

# PID element parameters (offsets within its block of cp)
PE_KP, PE_KI, PE_KD, PE_DT, PE_TF, PE_TT = 0, 1, 2, 3, 4, 5
PE_SIZE = 6
# PID element state (offsets within its block of cs)
PS_I, PS_D, PS_PREV, PS_HAS_PREV, PS_OUT, PS_PEND = 0, 1, 2, 3, 4, 5
PS_SIZE = 6

# ChannelPID parameters
CP_SCALE = MIX_SIZE
CP_AW = CP_SCALE + _N_ETA
CP_PID = CP_AW + 1
CP_SIZE = CP_PID + _N_ETA * PE_SIZE
# ChannelPID state and scratch
CS_PID = 0
CS_ERR = _N_ETA * PS_SIZE
CS_RATE = CS_ERR + _N_ETA
CS_EFFORT = CS_RATE + _N_ETA
CS_APPLIED = CS_EFFORT + _N_ETA
CS_SIZE = CS_APPLIED + _N_ETA

N_SIGNALS = len(ChannelPID.signal_names)


def pack_channel_mixer(mix: ChannelMixer) -> np.ndarray:
    """The :data:`MIX_SIZE` header of a channel controller's ``cp`` (mixer, mass, gravity, J)."""
    m = mix.model
    return np.concatenate(
        [pack_mixer(mix.mixer), [m.mass_kg, m.gravity_mps2], np.asarray(m.J, dtype=np.float64).ravel()]
    ).astype(np.float64)


@nb.njit(cache=True, inline="always")
def command_from_effort(effort, y, cp, u_out, applied_out):
    """The shared mixer round trip (``ChannelMixer.command``) with the :data:`MIX_SIZE` header
    at the start of ``cp``: command into ``u_out``, realisable efforts into ``applied_out``;
    returns whether the mixer saturated."""
    return channel_command_fast(
        effort, y, cp[CP_MP : CP_MP + 9], cp[CP_MASS], cp[CP_G], cp[CP_J : CP_J + 9], u_out, applied_out
    )


def pack_pid_element(pid: PIDElement) -> np.ndarray:
    """Parameters of a :class:`PIDElement` (:data:`PE_SIZE` floats, ``PE_*`` offsets)."""
    return np.array([pid.kp, pid.ki, pid.kd, pid.dt_s, pid.derivative_filter_s, pid.tracking_time_s], dtype=np.float64)


def pack_pid_element_state(pid: PIDElement) -> np.ndarray:
    """State of a :class:`PIDElement` (:data:`PS_SIZE` floats, ``PS_*`` offsets)."""
    prev = pid._previous
    return np.array(
        [
            pid.integral,
            pid.derivative,
            0.0 if prev is None else prev,
            0.0 if prev is None else 1.0,
            pid._output,
            pid._pending_error,
        ],
        dtype=np.float64,
    )


@nb.njit(cache=True, inline="always")
def pid_element_update(cp, po, cs, so, error, has_rate, measured_rate):
    """:meth:`PIDElement.update` of the element with parameters ``cp[po:]`` and state ``cs[so:]``.

    Parameters
    ----------
    cp, cs : numpy.ndarray
        Flat parameter and state vectors; the element's blocks start at ``po`` and ``so``.
    po, so : int
    error : float
        Reference minus measurement.
    has_rate : bool
        Whether ``measured_rate`` is given (the D term is then ``-kd * measured_rate``).
    measured_rate : float

    Returns
    -------
    float
        The element's output.
    """
    kd = cp[po + PE_KD]
    if has_rate:
        cs[so + PS_D] = -kd * measured_rate
    elif kd != 0.0:
        dt = cp[po + PE_DT]
        raw = 0.0 if cs[so + PS_HAS_PREV] == 0.0 else (error - cs[so + PS_PREV]) / dt
        alpha = dt / (cp[po + PE_TF] + dt)
        cs[so + PS_D] += alpha * (kd * raw - cs[so + PS_D])
    cs[so + PS_PREV] = error
    cs[so + PS_HAS_PREV] = 1.0
    cs[so + PS_PEND] = error
    out = cp[po + PE_KP] * error + cs[so + PS_I] + cs[so + PS_D]
    cs[so + PS_OUT] = out
    return out


@nb.njit(cache=True, inline="always")
def pid_element_commit(cp, po, cs, so, has_applied, applied):
    """:meth:`PIDElement.commit` of the element with parameters ``cp[po:]`` and state ``cs[so:]``.

    Parameters
    ----------
    cp, cs : numpy.ndarray
        Flat parameter and state vectors; the element's blocks start at ``po`` and ``so``.
    po, so : int
    has_applied : bool
        False for ``applied=None`` (the output was not limited).
    applied : float
        The applied (saturated) output.
    """
    tt = cp[po + PE_TT]
    back = 0.0
    if has_applied and math.isfinite(tt):
        back = (applied - cs[so + PS_OUT]) / tt
    cs[so + PS_I] += cp[po + PE_DT] * (cp[po + PE_KI] * cs[so + PS_PEND] + back)


def pack(controller: ChannelPID) -> tuple[np.ndarray, np.ndarray]:
    """``(cp, cs)`` of a :class:`ChannelPID` (call right after ``controller.reset(rng)``).

    Parameters
    ----------
    controller : ChannelPID

    Returns
    -------
    cp : numpy.ndarray, shape (CP_SIZE,)
    cs : numpy.ndarray, shape (CS_SIZE,)
    """
    cp = np.zeros(CP_SIZE)
    cp[:MIX_SIZE] = pack_channel_mixer(controller.mix)
    cp[CP_SCALE : CP_SCALE + _N_ETA] = controller.scale
    cp[CP_AW] = 1.0 if controller.gains.anti_windup else 0.0
    cs = np.zeros(CS_SIZE)
    for i, pid in enumerate(controller.pids):
        cp[CP_PID + i * PE_SIZE : CP_PID + (i + 1) * PE_SIZE] = pack_pid_element(pid)
        cs[CS_PID + i * PS_SIZE : CS_PID + (i + 1) * PS_SIZE] = pack_pid_element_state(pid)
    return cp, cs


@nb.njit(cache=True)
def update(t_s, y, ref, cp, cs, u_out, sig_out):
    """``ChannelPID.update(t_s, y, ref)`` then ``signals()``: command into ``u_out`` (4), signals
    ``[acc_roll, acc_pitch, acc_yaw, acc_alt, saturated]`` into ``sig_out``; advances ``cs``.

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
    for i in range(_N_ETA):
        acc = pid_element_update(cp, CP_PID + i * PE_SIZE, cs, CS_PID + i * PS_SIZE, err[i], True, -rate[i])
        acc += ref[_ACC + i]
        sig_out[i] = acc
        effort[i] = acc * cp[CP_SCALE + i]
    saturated = command_from_effort(effort, y, cp, u_out, applied)
    applied[_I_ALT] = min(applied[_I_ALT], effort[_I_ALT])
    limited = saturated and cp[CP_AW] != 0.0
    for i in range(_N_ETA):
        a = applied[i] / cp[CP_SCALE + i] - ref[_ACC + i] if limited else 0.0
        pid_element_commit(cp, CP_PID + i * PE_SIZE, cs, CS_PID + i * PS_SIZE, limited, a)
    sig_out[_N_ETA] = 1.0 if saturated else 0.0
