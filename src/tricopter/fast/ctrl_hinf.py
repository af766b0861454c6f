"""Compiled H∞ baseline (``kind = "hinf"``): :class:`tricopter.control.hinf.HinfController`.

The design is the readable one: :func:`pack` copies the controller's stacked discrete state space
``_A, _B, _C, _D`` and back-calculation gains ``_L`` (built by ``_build_state_space``). The stack is
block-diagonal, one block per channel; the kernel multiplies block by block (the entries outside
the blocks are exact zeros, so this is the same sum as a dense sequential product). Products are
sequential loops, so they agree with NumPy's BLAS products to rounding, not bit for bit. One
compiled kernel serves any state dimension ``n`` (stored in ``cp``).

Layouts
-------
``cp = [channel-mixer header (ctrl_pid.MIX_SIZE), n, block starts (5: first state of each channel
and n), A (n x n), B (n x 8), C (4 x n), D (4 x 8), L (n x 4)]``, matrices row-major; their
offsets follow from ``n`` (:func:`_offsets`; ``A`` starts at :data:`CP_MAT`).

``cs = [scratch (:data:`CS_X` floats), x (n), x_next scratch (n)]``; the scratch (controller input
``e = [e_roll, e_rate_roll, ...]`` (8), efforts, applied efforts, errors, rates (4 each)) is
overwritten by every update and is not state.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from ..control.hinf import HinfController
from .ctrl_pid import MIX_SIZE, command_from_effort, pack_channel_mixer
from .mixer import channel_errors_fast

__all__ = ["N_SIGNALS", "pack", "update"]

_N_CH = 4
_N_IN = 8  # error and error rate per channel
_I_ALT = 3

CP_N = MIX_SIZE
CP_BLOCKS = CP_N + 1
CP_MAT = CP_BLOCKS + _N_CH + 1

CS_E = 0
CS_EFFORT = CS_E + _N_IN
CS_APPLIED = CS_EFFORT + _N_CH
CS_ERR = CS_APPLIED + _N_CH
CS_RATE = CS_ERR + _N_CH
CS_X = CS_RATE + _N_CH

N_SIGNALS = len(HinfController.signal_names)


@nb.njit(cache=True, inline="always")
def _offsets(n):
    """Offsets of ``A, B, C, D, L`` in ``cp`` and the size of ``cp`` for state dimension ``n``."""
    oa = CP_MAT
    ob = oa + n * n
    oc = ob + n * _N_IN
    od = oc + _N_CH * n
    ol = od + _N_CH * _N_IN
    return oa, ob, oc, od, ol, ol + n * _N_CH


def _blocks(controller: HinfController) -> np.ndarray:
    """First state of each channel's block (and ``n``), checked against the stacked matrices."""
    A, B, C, D, L = controller._A, controller._B, controller._C, controller._D, controller._L
    n = A.shape[0]
    starts = [0]
    for ch in controller.design.channels:
        starts.append(starts[-1] + int(ch.controller_discrete.nstates))
    if starts[-1] != n:
        raise ValueError(f"the channels' controller orders add up to {starts[-1]}, not to n = {n}")
    mask = np.zeros((n, n), dtype=bool)
    for ch in range(_N_CH):
        s, e = starts[ch], starts[ch + 1]
        mask[s:e, s:e] = True
        if np.any(B[s:e, : 2 * ch]) or np.any(B[s:e, 2 * ch + 2 :]) or np.any(L[s:e, :ch]) or np.any(L[s:e, ch + 1 :]):
            raise ValueError("the H-infinity state space is not block-diagonal by channel")
        if np.any(C[ch, :s]) or np.any(C[ch, e:]) or np.any(D[ch, : 2 * ch]) or np.any(D[ch, 2 * ch + 2 :]):
            raise ValueError("the H-infinity state space is not block-diagonal by channel")
    if np.any(A[~mask]):
        raise ValueError("the H-infinity state space is not block-diagonal by channel")
    return np.array(starts, dtype=np.float64)


def pack(controller: HinfController) -> tuple[np.ndarray, np.ndarray]:
    """``(cp, cs)`` of a :class:`HinfController` (call right after ``controller.reset(rng)``).

    Parameters
    ----------
    controller : HinfController

    Returns
    -------
    cp, cs : numpy.ndarray
        Sizes depend on the controller's state dimension ``n``.
    """
    c = controller
    n = c._A.shape[0]
    oa, ob, oc, od, ol, size = _offsets(n)
    cp = np.zeros(size)
    cp[:MIX_SIZE] = pack_channel_mixer(c._mix)
    cp[CP_N] = n
    cp[CP_BLOCKS : CP_BLOCKS + _N_CH + 1] = _blocks(c)
    cp[oa:ob] = np.asarray(c._A, dtype=np.float64).ravel()
    cp[ob:oc] = np.asarray(c._B, dtype=np.float64).ravel()
    cp[oc:od] = np.asarray(c._C, dtype=np.float64).ravel()
    cp[od:ol] = np.asarray(c._D, dtype=np.float64).ravel()
    cp[ol:size] = np.asarray(c._L, dtype=np.float64).ravel()
    cs = np.zeros(CS_X + 2 * n)
    cs[CS_X : CS_X + n] = c._x
    return cp, cs


@nb.njit(cache=True)
def update(t_s, y, ref, cp, cs, u_out, sig_out):
    """``HinfController.update(t_s, y, ref)`` then ``signals()``: command into ``u_out`` (4),
    signals ``[tau_x, tau_y, tau_z, dthrust, saturated]`` into ``sig_out``; advances ``cs``.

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
    n = int(cp[CP_N])
    oa, ob, oc, od, ol, _ = _offsets(n)
    e = cs[CS_E : CS_E + _N_IN]
    effort = cs[CS_EFFORT : CS_EFFORT + _N_CH]
    applied = cs[CS_APPLIED : CS_APPLIED + _N_CH]
    err = cs[CS_ERR : CS_ERR + _N_CH]
    rate = cs[CS_RATE : CS_RATE + _N_CH]
    xo = CS_X
    xn = CS_X + n
    channel_errors_fast(y, ref, err, rate)
    for ch in range(_N_CH):
        e[2 * ch] = err[ch]
        e[2 * ch + 1] = rate[ch]
    # effort = C x + D e
    for ch in range(_N_CH):
        s0 = int(cp[CP_BLOCKS + ch])
        s1 = int(cp[CP_BLOCKS + ch + 1])
        cx = 0.0
        for j in range(s0, s1):
            cx += cp[oc + ch * n + j] * cs[xo + j]
        de = cp[od + ch * _N_IN + 2 * ch] * e[2 * ch] + cp[od + ch * _N_IN + 2 * ch + 1] * e[2 * ch + 1]
        effort[ch] = cx + de
    saturated = command_from_effort(effort, y, cp, u_out, applied)
    # x_next = A x + B e (+ L shortfall while saturated)
    for ch in range(_N_CH):
        s0 = int(cp[CP_BLOCKS + ch])
        s1 = int(cp[CP_BLOCKS + ch + 1])
        for i in range(s0, s1):
            ax = 0.0
            for j in range(s0, s1):
                ax += cp[oa + i * n + j] * cs[xo + j]
            be = cp[ob + i * _N_IN + 2 * ch] * e[2 * ch] + cp[ob + i * _N_IN + 2 * ch + 1] * e[2 * ch + 1]
            cs[xn + i] = ax + be
    if saturated:
        for ch in range(_N_CH):
            d = applied[ch] - effort[ch]
            if ch == _I_ALT:
                # a collective raised above the demand is not a limit of the altitude channel
                d = min(d, 0.0)
            s0 = int(cp[CP_BLOCKS + ch])
            s1 = int(cp[CP_BLOCKS + ch + 1])
            for i in range(s0, s1):
                cs[xn + i] += cp[ol + i * _N_CH + ch] * d
    for i in range(n):
        cs[xo + i] = cs[xn + i]
    for ch in range(_N_CH):
        sig_out[ch] = effort[ch]
    sig_out[_N_CH] = 1.0 if saturated else 0.0
