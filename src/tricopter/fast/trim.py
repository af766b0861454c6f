"""Hover trim on the compiled plant: the equations of :func:`tricopter.dynamics.trim`, solved by
Newton's method with a central-difference Jacobian of :func:`~tricopter.fast.plant.derivatives_fast`.

A batch trims every sampled vehicle, so this takes microseconds instead of the readable solver's
milliseconds. :func:`trim_fast` checks the result like the readable trim (residual of the whole
derivative, actuator limits); when it does not converge or a limit is hit it calls the readable
:func:`~tricopter.dynamics.trim`, which then returns or raises the same ParameterError.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from ..dynamics.plant import Mount
from ..dynamics.trim import spec_trim
from ..params import VehicleParams
from ..state import I_P_Z, I_TILT, I_V_Z, OMEGA, Q_WB, STATE_SIZE, W_B
from .params import P_G, P_J, P_MASS, pack_vehicle
from .plant import derivatives_fast

__all__ = ["trim_fast"]

_Q, _W, _OM, _TL, _PZ, _VZ = Q_WB.start, W_B.start, OMEGA.start, I_TILT, I_P_Z, I_V_Z
_MAX_ITER = 60


@nb.njit(cache=True)
def _fill(z, scale, free, altitude, x, u):
    for i in range(STATE_SIZE):
        x[i] = 0.0
    roll = z[4] if free else 0.0
    x[_PZ] = altitude
    x[_Q] = math.cos(0.5 * roll)
    x[_Q + 1] = math.sin(0.5 * roll)
    for i in range(3):
        x[_OM + i] = z[i] * scale
        u[i] = z[i] * scale
    x[_TL] = z[3]
    u[3] = z[3]


@nb.njit(cache=True)
def _residual(z, scale, free, altitude, pv, mount, x, u, ext, xdot, out):
    _fill(z, scale, free, altitude, x, u)
    derivatives_fast(x, u, pv, ext, mount, xdot)
    weight = pv[P_MASS] * pv[P_G]
    k = 0
    if free:
        out[k] = xdot[_VZ - 1]
        k += 1
    out[k] = xdot[_VZ]
    k += 1
    for i in range(3):
        out[k + i] = xdot[_W + i] * pv[P_J + 4 * i] / weight


@nb.njit(cache=True)
def _newton(z, scale, free, altitude, pv, mount):
    n = z.shape[0]
    x = np.zeros(STATE_SIZE)
    u = np.zeros(4)
    ext = np.zeros(9)
    xdot = np.zeros(STATE_SIZE)
    r = np.zeros(n)
    rp = np.zeros(n)
    rm = np.zeros(n)
    jac = np.zeros((n, n))
    zt = np.zeros(n)
    for _ in range(_MAX_ITER):
        _residual(z, scale, free, altitude, pv, mount, x, u, ext, xdot, r)
        if np.max(np.abs(r)) < 1e-15:
            break
        for j in range(n):
            h = 1e-6 * max(1.0, abs(z[j]))
            for i in range(n):
                zt[i] = z[i]
            zt[j] = z[j] + h
            _residual(zt, scale, free, altitude, pv, mount, x, u, ext, xdot, rp)
            zt[j] = z[j] - h
            _residual(zt, scale, free, altitude, pv, mount, x, u, ext, xdot, rm)
            for i in range(n):
                jac[i, j] = (rp[i] - rm[i]) / (2.0 * h)
        step = np.linalg.solve(jac, r)
        for i in range(n):
            z[i] -= step[i]
        if np.max(np.abs(step)) < 1e-15:
            break
    _fill(z, scale, free, altitude, x, u)
    derivatives_fast(x, u, pv, ext, mount, xdot)
    return math.sqrt(np.sum(xdot * xdot))


def trim_fast(params: VehicleParams, mount: Mount = Mount.FREE, altitude_m: float = 1.0):
    """``(omega_radps (3,), tilt_rad, roll_rad)`` of the hover trim (see the module docs).

    Raises
    ------
    ParameterError
        When the vehicle cannot hover within its limits (from the readable trim).
    """
    spec = spec_trim(params)
    scale = 1e-3 * spec.omega_radps.max()
    free = mount == Mount.FREE
    z = np.concatenate([spec.omega_radps / scale, [spec.tilt_rad], [0.0] if free else []])
    residual = _newton(z, scale, free, float(altitude_m), pack_vehicle(params), 0 if free else 1)
    omega = z[:3] * scale
    tilt = float(z[3])
    r, s = params.rotor, params.servo
    inside = bool(np.all((omega >= r.speed_min_radps) & (omega <= r.speed_max_radps))) and abs(tilt) <= s.tilt_max_rad
    if not (residual <= 1e-9 and inside):
        from ..dynamics.trim import trim

        op = trim(params, mount, altitude_m)  # raises the readable ParameterError if it cannot hover
        return op.omega_radps, op.tilt_rad, op.roll_rad
    return omega, tilt, float(z[4]) if free else 0.0
