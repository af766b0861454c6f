"""The compiled simulation loop: the readable :func:`tricopter.sim.simulate`, fused into one kernel.

:func:`advance` runs control periods ``k0 .. k1`` of one vehicle: sensors -> controller (held
over the period) -> ``n_sub`` RK4 plant steps with the disturbances sampled at the start of each,
the same termination checks in the same order, and the final row. It writes the log rows (every
``stride``-th control period and the final row) into one 2-D array and folds every row into the
online metrics (:mod:`tricopter.fast.online_metrics`). Everything it needs lives in flat arrays
and Generators that it updates in place, so a run can be advanced in chunks (for progress bars)
with exactly the result of one call. It releases the GIL: threads run vehicles side by side.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from ..references.setpoint import REF_SIZE
from ..sensors.suite import MEAS_SIZE
from ..state import EXT_SIZE, I_P_Z, I_V_Z, INPUT_SIZE, P_W, Q_WB, STATE_SIZE, V_W, W_B
from .controllers import update_controller
from .environment import DP_END, DP_START, measure_fast, reference_fast, sample_disturbances_fast
from .online_metrics import metric_row
from .params import P_TILT_MAX, P_WMAX, P_WMIN
from .plant import rk4_step_fast

__all__ = ["LOG_COLUMNS", "REASONS", "advance", "log_width"]

REASONS: tuple[str, ...] = ("completed", "nonfinite_state", "nonfinite_command", "attitude_limit", "ground_impact")
"""Termination codes of :func:`advance` (index -> :class:`tricopter.sim.Termination` value)."""
R_COMPLETED, R_NONFINITE_STATE, R_NONFINITE_COMMAND, R_ATTITUDE, R_GROUND = 0, 1, 2, 3, 4

# one log row: t, x, y, ref, command, applied, ext, signals
C_T = 0
C_X = 1
C_Y = C_X + STATE_SIZE
C_REF = C_Y + MEAS_SIZE
C_U = C_REF + REF_SIZE
C_UA = C_U + INPUT_SIZE
C_EXT = C_UA + INPUT_SIZE
C_SIG = C_EXT + EXT_SIZE
LOG_COLUMNS = {"t": C_T, "x": C_X, "y": C_Y, "ref": C_REF, "u": C_U, "ua": C_UA, "ext": C_EXT, "sig": C_SIG}

_PZ, _VZ, _P, _Q, _V, _W = I_P_Z, I_V_Z, P_W.start, Q_WB.start, V_W.start, W_B.start
_NX = STATE_SIZE

# scratch rows of the work array
_WK_RK = 0  # 5 rows of RK4 scratch
_WK_XNEW = 5
_WK_Y = 6
_WK_REF = 7
_WK_EXT = 8
_WK_EXT_ROW = 9
_WK_UA = 10
WORK_ROWS = 11


def log_width(n_signals: int) -> int:
    """Columns of a log row for a controller with ``n_signals`` signals."""
    return C_SIG + n_signals


@nb.njit(cache=True)
def _write_row(log, row, t, x, y, ref, u, ua, ext, sig):
    r = log[row]
    r[C_T] = t
    for i in range(_NX):
        r[C_X + i] = x[i]
    for i in range(y.shape[0]):
        r[C_Y + i] = y[i]
        r[C_REF + i] = ref[i]
    for i in range(4):
        r[C_U + i] = u[i]
        r[C_UA + i] = ua[i]
    for i in range(ext.shape[0]):
        r[C_EXT + i] = ext[i]
    for i in range(sig.shape[0]):
        r[C_SIG + i] = sig[i]


@nb.njit(cache=True, inline="always")
def _tilt_exceeded(x, max_tilt, sin_safe, tan_safe):
    """``|roll| > max_tilt or |pitch| > max_tilt`` as the readable loop computes them; the
    ``asin``/``atan2`` are skipped when a cheap test with a 1e-9 margin (``sin_safe``,
    ``tan_safe``: sine and tangent of the limit shrunk by it, 0 when the limit is >= 90 deg)
    already shows both angles inside."""
    w, qx, qy, qz = x[_Q], x[_Q + 1], x[_Q + 2], x[_Q + 3]
    sin_pitch = 2.0 * (w * qy - qz * qx)
    num = 2.0 * (w * qx + qy * qz)
    den = 1.0 - 2.0 * (qx * qx + qy * qy)
    if abs(sin_pitch) < sin_safe and den > 0.0 and abs(num) < tan_safe * den:
        return False
    pitch = math.asin(max(-1.0, min(1.0, sin_pitch)))
    roll = math.atan2(num, den)
    return abs(roll) > max_tilt or abs(pitch) > max_tilt


@nb.njit(cache=True, inline="always")
def _sample(t, d_lo, d_hi, n_dist, dp, ds, dgens, ext):
    if t <= d_lo or t >= d_hi:
        for i in range(EXT_SIZE):
            ext[i] = 0.0
    else:
        sample_disturbances_fast(t, n_dist, dp, ds, dgens, ext)


@nb.njit(cache=True, nogil=True)
def advance(
    k0,
    k1,
    n_ctrl,
    t_ctrl,
    dt,
    n_sub,
    x,
    pv,
    mount,
    limits,
    kind,
    cp,
    cs,
    u,
    sig,
    sp,
    ss,
    g_att,
    g_gyro,
    g_white,
    n_dist,
    dp,
    ds,
    dgens,
    rp,
    stride,
    log,
    row,
    win,
    acc,
    ev,
    bands,
    hold,
    eacc,
    sig_idx,
    sig_t,
    samp,
    work,
):
    """Run control periods ``k0 <= k < k1`` (and the final row when the run ends).

    Parameters
    ----------
    k0, k1, n_ctrl : int
        Periods to run now and in the whole run.
    t_ctrl, dt : float
        Control period and plant step (s); ``n_sub`` plant steps per period.
    x : numpy.ndarray
        True state, updated in place.
    pv, mount, limits
        Packed vehicle, 0 free / 1 test bed, ``[max_tilt_rad, impact_speed_mps, ground_z_m]``.
    kind, cp, cs, u, sig
        Controller code, parameters, state; the held command and signals (updated).
    sp, ss, g_att, g_gyro, g_white
        Packed sensors, their state and Generators.
    n_dist, dp, ds, dgens
        Packed disturbances, their state and Generators.
    rp : numpy.ndarray
        Packed reference.
    stride : int
        Log every ``stride``-th period (0: no rows but the final one is still folded into metrics).
    log : numpy.ndarray, shape (rows, log_width)
    row : int
        Next log row.
    win, acc, ev, bands, hold, eacc, sig_idx, sig_t, samp
        Online metric spec and accumulators.
    work : numpy.ndarray, shape (WORK_ROWS, STATE_SIZE)

    Returns
    -------
    reason : int
        -1 while the run goes on, else an index of :data:`REASONS`.
    t_end : float
    row : int
        Rows written so far.
    """
    rk = work[_WK_RK : _WK_RK + 5]
    x_new = work[_WK_XNEW]
    y = work[_WK_Y, :MEAS_SIZE]
    ref = work[_WK_REF, :REF_SIZE]
    ext = work[_WK_EXT, :EXT_SIZE]
    ext_row = work[_WK_EXT_ROW, :EXT_SIZE]
    ua = work[_WK_UA, :INPUT_SIZE]
    wmin, wmax, tmax = pv[P_WMIN], pv[P_WMAX], pv[P_TILT_MAX]
    max_tilt, impact_limit, ground_z = limits[0], limits[1], limits[2]
    safe = max_tilt * (1.0 - 1e-9)
    sin_safe = math.sin(safe) if safe < 0.5 * math.pi else 0.0
    tan_safe = math.tan(safe) if safe < 0.5 * math.pi else 0.0
    # outside [first start, last end] every member gives zero without drawing: skip the call
    d_lo, d_hi = math.inf, -math.inf
    for m in range(n_dist):
        d_lo = min(d_lo, dp[m, DP_START])
        d_hi = max(d_hi, dp[m, DP_END])
    reason = -1
    t_end = n_ctrl * t_ctrl
    for k in range(k0, k1):
        t = k * t_ctrl
        measure_fast(x, sp, ss, g_att, g_gyro, g_white, y)
        reference_fast(t, rp, ref)
        update_controller(kind, t, y, ref, cp, cs, u, sig)
        for i in range(3):
            ua[i] = min(max(u[i], wmin), wmax)
        ua[3] = min(max(u[3], -tmax), tmax)
        _sample(t, d_lo, d_hi, n_dist, dp, ds, dgens, ext)
        for i in range(EXT_SIZE):
            ext_row[i] = ext[i]
        if stride > 0 and k % stride == 0:
            _write_row(log, row, t, x, y, ref, u, ua, ext, sig)
            row += 1
        metric_row(t, x, y, ref, sig, win, acc, ev, bands, hold, eacc, sig_idx, sig_t, samp)
        finite = True
        for i in range(4):
            if not math.isfinite(u[i]):
                finite = False
        if not finite:
            reason, t_end = R_NONFINITE_COMMAND, t
            break
        for j in range(n_sub):
            if j:
                _sample(t + j * dt, d_lo, d_hi, n_dist, dp, ds, dgens, ext)
            rk4_step_fast(x, u, pv, ext, dt, mount, x_new, rk)
            t_now = t + (j + 1) * dt
            finite = True
            for i in range(_NX):
                if not math.isfinite(x_new[i]):
                    finite = False
            if not finite:
                for i in range(_NX):
                    x[i] = x_new[i]
                reason, t_end = R_NONFINITE_STATE, t_now
                break
            qn = math.sqrt(
                x_new[_Q] * x_new[_Q]
                + x_new[_Q + 1] * x_new[_Q + 1]
                + x_new[_Q + 2] * x_new[_Q + 2]
                + x_new[_Q + 3] * x_new[_Q + 3]
            )
            inv_qn = 1.0 / qn
            for i in range(4):
                x_new[_Q + i] = x_new[_Q + i] * inv_qn
            impact = 0.0
            if x_new[_PZ] < ground_z:
                if x[_PZ] > ground_z:
                    impact = max(0.0, -x_new[_VZ])
                for i in range(3):
                    x_new[_P + i] = x[_P + i]
                    x_new[_V + i] = 0.0
                    x_new[_W + i] = 0.0
                x_new[_PZ] = ground_z
                for i in range(4):
                    x_new[_Q + i] = x[_Q + i]
            for i in range(_NX):
                x[i] = x_new[i]
            if impact > impact_limit:
                reason, t_end = R_GROUND, t_now
                break
            if _tilt_exceeded(x, max_tilt, sin_safe, tan_safe):
                reason, t_end = R_ATTITUDE, t_now
                break
        if reason >= 0:
            break
    if reason < 0 and k1 >= n_ctrl:
        reason = R_COMPLETED
    if reason >= 0 and reason != R_NONFINITE_COMMAND:
        # final row: the state at the end with its measurement and reference; command and
        # signals held; the disturbance sampled at the end only if the run completed
        measure_fast(x, sp, ss, g_att, g_gyro, g_white, y)
        reference_fast(t_end, rp, ref)
        if reason == R_COMPLETED:
            sample_disturbances_fast(t_end, n_dist, dp, ds, dgens, ext_row)
        # u is held, so ua (kept in ``work`` across calls) is still its saturation
        if stride > 0:
            _write_row(log, row, t_end, x, y, ref, u, ua, ext_row, sig)
            row += 1
        metric_row(t_end, x, y, ref, sig, win, acc, ev, bands, hold, eacc, sig_idx, sig_t, samp)
    return reason, t_end, row


def rows_for(n_ctrl: int, stride: int) -> int:
    """Log rows of a run of ``n_ctrl`` periods logged every ``stride`` (0: none)."""
    return 0 if stride <= 0 else (n_ctrl - 1) // stride + 2


def new_work() -> np.ndarray:
    """Scratch for :func:`advance`."""
    return np.zeros((WORK_ROWS, STATE_SIZE))
