"""Compiled truth plant: :func:`derivatives_fast` and :func:`rk4_step_fast`.

The physics are those of :mod:`tricopter.dynamics.plant`, written for numba on the flat state
(:mod:`tricopter.state`), input, external-input and parameter (:mod:`tricopter.fast.params`)
vectors; the tests check them equal to the readable code. The kernels write into caller-provided
arrays so that a simulation loop allocates nothing per step. They also run uncompiled (with
``NUMBA_DISABLE_JIT=1``), only slower.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from ..state import EXT_FORCE_B, EXT_TORQUE_B, EXT_WIND_W, I_TILT, OMEGA, P_W, Q_WB, V_W, W_B
from .params import (
    P_C,
    P_CP,
    P_DLIN,
    P_DQUAD,
    P_G,
    P_H,
    P_INV_MASS,
    P_INV_TAU_M,
    P_INV_TAU_S,
    P_J,
    P_JINV,
    P_K,
    P_L1,
    P_L2,
    P_L3,
    P_RATE_MAX,
    P_REACT,
    P_SIDE,
    P_TILT_MAX,
    P_WMAX,
    P_WMIN,
)

__all__ = ["derivatives_fast", "rk4_step_fast"]

MOUNT_TESTBED = 1
# integer offsets of the flat layouts (numba treats module globals as constants)
_P, _V, _Q, _W, _OM, _TL = P_W.start, V_W.start, Q_WB.start, W_B.start, OMEGA.start, I_TILT
_EF, _ET, _EW = EXT_FORCE_B.start, EXT_TORQUE_B.start, EXT_WIND_W.start


@nb.njit(cache=True, inline="always")
def _stages(x, u, p, ext, dt, mount, n_stages, work, out):
    """The derivative evaluated ``n_stages`` times in one loop: 1 gives the derivative at ``x``,
    4 the classical RK4 step. One copy of the physics inside one loop is about twice as fast as
    four calls of a derivative function (no per-call argument handling between the stages).

    ``work`` is ``(5, STATE_SIZE)`` scratch: rows 0-3 the stage derivatives, row 4 the stage state.
    """
    n = x.shape[0]
    xt = work[4]
    for i in range(n):
        xt[i] = x[i]
    for s in range(n_stages):
        d = work[s]
        vx, vy, vz = xt[_V], xt[_V + 1], xt[_V + 2]
        qw, qx, qy, qz = xt[_Q], xt[_Q + 1], xt[_Q + 2], xt[_Q + 3]
        wx, wy, wz = xt[_W], xt[_W + 1], xt[_W + 2]
        o1, o2, o3, tilt = xt[_OM], xt[_OM + 1], xt[_OM + 2], xt[_TL]

        r00 = 1.0 - 2.0 * (qy * qy + qz * qz)
        r01 = 2.0 * (qx * qy - qw * qz)
        r02 = 2.0 * (qx * qz + qw * qy)
        r10 = 2.0 * (qx * qy + qw * qz)
        r11 = 1.0 - 2.0 * (qx * qx + qz * qz)
        r12 = 2.0 * (qy * qz - qw * qx)
        r20 = 2.0 * (qx * qz - qw * qy)
        r21 = 2.0 * (qy * qz + qw * qx)
        r22 = 1.0 - 2.0 * (qx * qx + qy * qy)

        # rotors (spec eq. 6 plus the tail's side force and the pitch part of its reaction torque)
        k, c = p[P_K], p[P_C]
        l1, l2, l3, h = p[P_L1], p[P_L2], p[P_L3], p[P_H]
        f1, f2, f3 = k * o1 * o1, k * o2 * o2, k * o3 * o3
        f3_lat, f3_ax = f3 * math.sin(tilt), f3 * math.cos(tilt)
        side = p[P_SIDE] != 0.0
        fx = 0.0
        fy = f3_lat if side else 0.0
        fz = f1 + f2 + f3_ax
        tx = l2 * (f2 - f1) - (h * f3_lat if side else 0.0)
        ty = l1 * f3_ax - l3 * (f1 + f2)
        tz = -l1 * f3_lat + c * (f1 - f2 - f3_ax)
        if p[P_REACT] != 0.0:
            ty -= c * f3_lat

        # drag against the air-relative velocity in B
        ax_, ay_, az_ = vx - ext[_EW], vy - ext[_EW + 1], vz - ext[_EW + 2]
        bx = r00 * ax_ + r10 * ay_ + r20 * az_
        by = r01 * ax_ + r11 * ay_ + r21 * az_
        bz = r02 * ax_ + r12 * ay_ + r22 * az_
        dfx = -p[P_DLIN] * bx - p[P_DQUAD] * abs(bx) * bx
        dfy = -p[P_DLIN + 1] * by - p[P_DQUAD + 1] * abs(by) * by
        dfz = -p[P_DLIN + 2] * bz - p[P_DQUAD + 2] * abs(bz) * bz
        cx, cy, cz = p[P_CP], p[P_CP + 1], p[P_CP + 2]
        fx += dfx + ext[_EF]
        fy += dfy + ext[_EF + 1]
        fz += dfz + ext[_EF + 2]
        tx += cy * dfz - cz * dfy + ext[_ET]
        ty += cz * dfx - cx * dfz + ext[_ET + 1]
        tz += cx * dfy - cy * dfx + ext[_ET + 2]

        inv_m = p[P_INV_MASS]
        d[_P], d[_P + 1], d[_P + 2] = vx, vy, vz
        d[_V] = (r00 * fx + r01 * fy + r02 * fz) * inv_m
        d[_V + 1] = (r10 * fx + r11 * fy + r12 * fz) * inv_m
        d[_V + 2] = (r20 * fx + r21 * fy + r22 * fz) * inv_m - p[P_G]
        d[_Q] = 0.5 * (-qx * wx - qy * wy - qz * wz)
        d[_Q + 1] = 0.5 * (qw * wx + qy * wz - qz * wy)
        d[_Q + 2] = 0.5 * (qw * wy - qx * wz + qz * wx)
        d[_Q + 3] = 0.5 * (qw * wz + qx * wy - qy * wx)

        j = P_J
        hx = p[j] * wx + p[j + 1] * wy + p[j + 2] * wz
        hy = p[j + 3] * wx + p[j + 4] * wy + p[j + 5] * wz
        hz = p[j + 6] * wx + p[j + 7] * wy + p[j + 8] * wz
        mx = tx - (wy * hz - wz * hy)
        my = ty - (wz * hx - wx * hz)
        mz = tz - (wx * hy - wy * hx)
        ji = P_JINV
        d[_W] = p[ji] * mx + p[ji + 1] * my + p[ji + 2] * mz
        d[_W + 1] = p[ji + 3] * mx + p[ji + 4] * my + p[ji + 5] * mz
        d[_W + 2] = p[ji + 6] * mx + p[ji + 7] * my + p[ji + 8] * mz

        lo, hi, inv_tau_m = p[P_WMIN], p[P_WMAX], p[P_INV_TAU_M]
        d[_OM] = (min(max(u[0], lo), hi) - o1) * inv_tau_m
        d[_OM + 1] = (min(max(u[1], lo), hi) - o2) * inv_tau_m
        d[_OM + 2] = (min(max(u[2], lo), hi) - o3) * inv_tau_m
        tmax, rmax = p[P_TILT_MAX], p[P_RATE_MAX]
        rate = (min(max(u[3], -tmax), tmax) - tilt) * p[P_INV_TAU_S]
        d[_TL] = min(max(rate, -rmax), rmax)
        if mount == MOUNT_TESTBED:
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
def derivatives_fast(x, u, p, ext, mount, out):
    """State derivative into ``out`` (shape ``(STATE_SIZE,)``); see ``dynamics.plant.derivatives``.

    Parameters
    ----------
    x, u, p, ext : numpy.ndarray
        State, actuator command, packed vehicle, external input (flat layouts).
    mount : int
        0 free, 1 test bed.
    out : numpy.ndarray
        Written with the derivative.
    """
    _stages(x, u, p, ext, 0.0, mount, 1, np.empty((5, x.shape[0])), out)


@nb.njit(cache=True)
def rk4_step_fast(x, u, p, ext, dt, mount, out, work):
    """One RK4 step of the plant into ``out`` (``u`` and ``ext`` held); ``work`` is
    ``(5, STATE_SIZE)`` scratch."""
    _stages(x, u, p, ext, dt, mount, 4, work, out)
