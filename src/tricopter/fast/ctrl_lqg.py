"""Compiled per-channel LQG (``kind = "lqg"``): :class:`tricopter.control.lqg.LQGController`.

The discrete design matrices of :func:`tricopter.control.lqg.design_channels` (as held by the
controller's ``channels``) are packed as they are; nothing is redesigned. Matrix-vector products
are plain sequential loops (``sum_j M[i, j] v[j]`` in ``j`` order), so results agree with NumPy's
BLAS products to rounding, not bit for bit.

Layouts
-------
``cp = [channel-mixer header (ctrl_pid.MIX_SIZE), dt_s, channel x 4]``, each channel
(:data:`CH_SIZE` floats from ``CP_CH + i * CH_SIZE``): ``[b, A (3x3), B (3), C (2x3), L (3x2),
K (4)]`` row-major at the ``CH_*`` offsets.

``cs = [x_hat (4 x 3), xi (4), u_prev (4), first (0/1), scratch]``; the scratch (errors, rates,
efforts, applied efforts, 4 each) is overwritten by every update and is not state.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from ..control.lqg import LQGController
from ..references.setpoint import REF_ACC
from .ctrl_pid import MIX_SIZE, command_from_effort, pack_channel_mixer
from .mixer import channel_errors_fast

__all__ = ["N_SIGNALS", "pack", "update"]

_N_ETA = 4
_ACC = REF_ACC.start

# per channel
CH_B = 0
CH_A = 1
CH_BU = CH_A + 9
CH_C = CH_BU + 3
CH_L = CH_C + 6
CH_K = CH_L + 6
CH_SIZE = CH_K + 4
# parameters
CP_DT = MIX_SIZE
CP_CH = CP_DT + 1
CP_SIZE = CP_CH + _N_ETA * CH_SIZE
# state and scratch
CS_XHAT = 0
CS_XI = CS_XHAT + 3 * _N_ETA
CS_UPREV = CS_XI + _N_ETA
CS_FIRST = CS_UPREV + _N_ETA
CS_ERR = CS_FIRST + 1
CS_RATE = CS_ERR + _N_ETA
CS_EFFORT = CS_RATE + _N_ETA
CS_APPLIED = CS_EFFORT + _N_ETA
CS_SIZE = CS_APPLIED + _N_ETA

N_SIGNALS = len(LQGController.signal_names)


def pack(controller: LQGController) -> tuple[np.ndarray, np.ndarray]:
    """``(cp, cs)`` of an :class:`LQGController` (call right after ``controller.reset(rng)``).

    Parameters
    ----------
    controller : LQGController

    Returns
    -------
    cp : numpy.ndarray, shape (CP_SIZE,)
    cs : numpy.ndarray, shape (CS_SIZE,)
    """
    cp = np.zeros(CP_SIZE)
    cp[:MIX_SIZE] = pack_channel_mixer(controller.mix)
    cp[CP_DT] = controller.dt
    for i, ch in enumerate(controller.channels):
        o = CP_CH + i * CH_SIZE
        cp[o + CH_B] = ch.b
        cp[o + CH_A : o + CH_A + 9] = np.asarray(ch.A, dtype=np.float64).reshape(3, 3).ravel()
        cp[o + CH_BU : o + CH_BU + 3] = np.asarray(ch.B, dtype=np.float64)[:, 0]
        cp[o + CH_C : o + CH_C + 6] = np.asarray(ch.C, dtype=np.float64).reshape(2, 3).ravel()
        cp[o + CH_L : o + CH_L + 6] = np.asarray(ch.L, dtype=np.float64).reshape(3, 2).ravel()
        cp[o + CH_K : o + CH_K + 4] = np.asarray(ch.K, dtype=np.float64).reshape(1, 4)[0]
    cs = np.zeros(CS_SIZE)
    for i, x in enumerate(controller.x_hat):
        cs[CS_XHAT + 3 * i : CS_XHAT + 3 * i + 3] = x
    cs[CS_XI : CS_XI + _N_ETA] = controller.xi
    cs[CS_UPREV : CS_UPREV + _N_ETA] = controller.u_prev
    cs[CS_FIRST] = 1.0 if controller._first else 0.0
    return cp, cs


@nb.njit(cache=True)
def update(t_s, y, ref, cp, cs, u_out, sig_out):
    """``LQGController.update(t_s, y, ref)`` then ``signals()``: command into ``u_out`` (4),
    signals ``[u_roll, u_pitch, u_yaw, u_alt, saturated]`` into ``sig_out``; advances ``cs``.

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
    first = cs[CS_FIRST] != 0.0
    for i in range(_N_ETA):
        o = CP_CH + i * CH_SIZE
        x = CS_XHAT + 3 * i
        # error coordinates: the channel's output is y - r = -error
        m0 = -err[i]
        m1 = -rate[i]
        if first:
            cs[x] = m0
            cs[x + 1] = m1
            cs[x + 2] = 0.0
        else:
            u = cs[CS_UPREV + i]
            a = o + CH_A
            p0 = (cp[a] * cs[x] + cp[a + 1] * cs[x + 1] + cp[a + 2] * cs[x + 2]) + cp[o + CH_BU] * u
            p1 = (cp[a + 3] * cs[x] + cp[a + 4] * cs[x + 1] + cp[a + 5] * cs[x + 2]) + cp[o + CH_BU + 1] * u
            p2 = (cp[a + 6] * cs[x] + cp[a + 7] * cs[x + 1] + cp[a + 8] * cs[x + 2]) + cp[o + CH_BU + 2] * u
            c = o + CH_C
            i0 = m0 - (cp[c] * p0 + cp[c + 1] * p1 + cp[c + 2] * p2)
            i1 = m1 - (cp[c + 3] * p0 + cp[c + 4] * p1 + cp[c + 5] * p2)
            g = o + CH_L
            cs[x] = p0 + (cp[g] * i0 + cp[g + 1] * i1)
            cs[x + 1] = p1 + (cp[g + 2] * i0 + cp[g + 3] * i1)
            cs[x + 2] = p2 + (cp[g + 4] * i0 + cp[g + 5] * i1)
        k = o + CH_K
        kx = cp[k] * cs[x] + cp[k + 1] * cs[x + 1] + cp[k + 2] * cs[x + 2] + cp[k + 3] * cs[CS_XI + i]
        effort[i] = -kx + ref[_ACC + i] / cp[o + CH_B]
    cs[CS_FIRST] = 0.0
    saturated = command_from_effort(effort, y, cp, u_out, applied)
    # the observer takes what the mixer could apply; the integrator holds while saturated
    for i in range(_N_ETA):
        cs[CS_UPREV + i] = applied[i]
    if not saturated:
        dt = cp[CP_DT]
        for i in range(_N_ETA):
            cs[CS_XI + i] += dt * -err[i]
    for i in range(_N_ETA):
        sig_out[i] = effort[i]
    sig_out[_N_ETA] = 1.0 if saturated else 0.0
