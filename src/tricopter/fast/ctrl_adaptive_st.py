"""Compiled :class:`~tricopter.control.adaptive_st.AdaptiveSuperTwisting` (``kind = "adaptive_st"``).

:func:`pack` reads a constructed (and reset) readable controller into a parameter vector ``cp``
and a state vector ``cs``; :func:`update` is ``controller.update(t_s, y, ref)`` followed by
``controller.signals()``, with the same branches, clamps and order of operations (spec §4.6: the
command from ``(s_k, v_k, b_hat_k, r_hat_k)``, then the adaptive laws and ``v``). The tests check it
equal to the readable controller for every option.

Layouts (offsets are the module constants):

* ``cp`` (:data:`CP_SIZE`): the acceleration-level gains ``k1..k4`` (4 each, ``CP_K1..CP_K4``),
  ``lambda`` (``CP_LAM``), the Lyapunov weights (``CP_W``), the nominal ``J`` and ``J^-1`` row-major
  (9 each, ``CP_J``, ``CP_JINV``), mass (``CP_MASS``), gravity (``CP_G``), the controller's mixer
  (:func:`~tricopter.fast.mixer.pack_mixer` of ``controller.mixer``, ``CP_MIX``; its ``b``, ``r`` are
  replaced by the estimates), ``Phi_b`` and ``Phi_r`` row-major (16 each, ``CP_PHI_B``,
  ``CP_PHI_R``), the sample time, the (krad/s)² per (rad/s)² factor, ``Gamma1``, ``Gamma2``,
  ``b_lower``, ``b_upper``, ``epsilon``, ``sigma``, the options as 0/1 (``CP_GRADIENT_PAPER``,
  ``CP_PROJECT_R``, ``CP_FREEZE``, ``CP_ATTITUDE`` for ``priority = "attitude"``), ``r_min``,
  ``r_max`` and ``dead_zone``.
* ``cs`` (:data:`CS_SIZE`): ``v`` (4, ``CS_V``), ``b_hat`` (``CS_B_HAT``), ``r_hat``
  (``CS_R_HAT``), in the paper's krad/s units.
* signals (:data:`N_SIGNALS`): ``AdaptiveSuperTwisting.signal_names``: ``s`` (4), ``v`` (4),
  ``b_hat``, ``r_hat`` (the values that produced this sample's command) and ``saturated`` (0/1).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from ..control.adaptive_st import _MIN_TILT_COMPENSATION, _U_PER_U_SI, AdaptiveSuperTwisting
from .mixer import (
    MP_L1,
    MP_L2,
    MP_L3,
    MP_MASS,
    MP_SIZE,
    MP_TILT_MAX,
    MP_WMAX,
    MP_WMIN,
    actuators_core,
    allocate_core,
    pack_mixer,
    phi_inverse_core,
    sign_fast,
    wrap_angle_fast,
)

__all__ = ["CP_SIZE", "CS_SIZE", "N_SIGNALS", "pack", "update"]

CP_K1 = 0
CP_K2 = 4
CP_K3 = 8
CP_K4 = 12
CP_LAM = 16
CP_W = 20
CP_J = 24
CP_JINV = 33
CP_MASS = 42
CP_G = 43
CP_MIX = 44
CP_PHI_B = CP_MIX + MP_SIZE  # 53
CP_PHI_R = CP_PHI_B + 16  # 69
CP_DT = CP_PHI_R + 16  # 85
CP_U_PER_U_SI = 86
CP_GAMMA1 = 87
CP_GAMMA2 = 88
CP_B_LOWER = 89
CP_B_UPPER = 90
CP_EPS = 91
CP_SIGMA = 92
CP_GRADIENT_PAPER = 93
CP_PROJECT_R = 94
CP_R_MIN = 95
CP_R_MAX = 96
CP_FREEZE = 97
CP_DEAD_ZONE = 98
CP_ATTITUDE = 99
CP_SIZE = 100

CS_V = 0
CS_B_HAT = 4
CS_R_HAT = 5
CS_SIZE = 6

N_SIGNALS = len(AdaptiveSuperTwisting.signal_names)
SIG_S = 0
SIG_V = 4
SIG_B_HAT = 8
SIG_R_HAT = 9
SIG_SATURATED = 10
_COLLECTIVE_BOOST = 2.0  # allocate's default


def pack(controller: AdaptiveSuperTwisting) -> tuple[np.ndarray, np.ndarray]:
    """``(cp, cs)`` of a constructed readable controller (its state as it is now, e.g. after reset).

    Parameters
    ----------
    controller : AdaptiveSuperTwisting

    Returns
    -------
    cp : numpy.ndarray, shape (CP_SIZE,)
    cs : numpy.ndarray, shape (CS_SIZE,)
    """
    g, m = controller.gains, controller.model
    if g.gain_reading not in ("torque", "literal"):  # the constructor already rejects others
        raise ValueError(f"unknown gain_reading {g.gain_reading!r}")
    if g.gradient not in ("regularized", "paper"):
        raise ValueError(f"gradient must be 'regularized' or 'paper', got {g.gradient!r}")
    if g.priority not in ("elementwise", "attitude"):
        raise ValueError(f"priority must be 'elementwise' or 'attitude', got {g.priority!r}")
    cp = np.zeros(CP_SIZE)
    cp[CP_K1 : CP_K1 + 4] = controller.k1
    cp[CP_K2 : CP_K2 + 4] = controller.k2
    cp[CP_K3 : CP_K3 + 4] = controller.k3
    cp[CP_K4 : CP_K4 + 4] = controller.k4
    cp[CP_LAM : CP_LAM + 4] = controller.lam
    cp[CP_W : CP_W + 4] = controller.weights
    cp[CP_J : CP_J + 9] = np.asarray(m.J, dtype=float).ravel()
    cp[CP_JINV : CP_JINV + 9] = np.asarray(m.J_inv, dtype=float).ravel()
    cp[CP_MASS] = m.mass_kg
    cp[CP_G] = m.gravity_mps2
    cp[CP_MIX : CP_MIX + MP_SIZE] = pack_mixer(controller.mixer)
    cp[CP_PHI_B : CP_PHI_B + 16] = np.asarray(controller._phi_b, dtype=float).ravel()
    cp[CP_PHI_R : CP_PHI_R + 16] = np.asarray(controller._phi_r, dtype=float).ravel()
    cp[CP_DT] = controller.dt_s
    cp[CP_U_PER_U_SI] = _U_PER_U_SI
    cp[CP_GAMMA1] = g.gamma1
    cp[CP_GAMMA2] = g.gamma2
    cp[CP_B_LOWER] = g.b_lower
    cp[CP_B_UPPER] = g.b_upper
    cp[CP_EPS] = g.epsilon
    cp[CP_SIGMA] = g.sigma
    cp[CP_GRADIENT_PAPER] = float(g.gradient == "paper")
    cp[CP_PROJECT_R] = float(bool(g.project_r))
    cp[CP_R_MIN] = g.r_min
    cp[CP_R_MAX] = g.r_max
    cp[CP_FREEZE] = float(bool(g.freeze_on_saturation))
    cp[CP_DEAD_ZONE] = g.dead_zone
    cp[CP_ATTITUDE] = float(g.priority == "attitude")
    cs = np.zeros(CS_SIZE)
    cs[CS_V : CS_V + 4] = controller.v
    cs[CS_B_HAT] = controller.b_hat
    cs[CS_R_HAT] = controller.r_hat
    return cp, cs


@nb.njit(cache=True, error_model="numpy")
def smooth_projection_fast(y, b_hat, lower, upper, epsilon):
    """``adaptive_st.smooth_projection``."""
    if b_hat < lower and y <= 0.0:
        return max(0.0, 1.0 - (lower - b_hat) / epsilon) * y
    if b_hat > upper and y > 0.0:
        return max(0.0, 1.0 - (b_hat - upper) / epsilon) * y
    return y


@nb.njit(cache=True, error_model="numpy")
def _mat3_vec(cp, k, x0, x1, x2):
    """``M @ x`` for the row-major 3x3 matrix ``cp[k:k + 9]``."""
    return (
        cp[k] * x0 + cp[k + 1] * x1 + cp[k + 2] * x2,
        cp[k + 3] * x0 + cp[k + 4] * x1 + cp[k + 5] * x2,
        cp[k + 6] * x0 + cp[k + 7] * x1 + cp[k + 8] * x2,
    )


@nb.njit(cache=True, error_model="numpy")
def _mat4_vec(cp, k, x0, x1, x2, x3):
    """``M @ x`` for the row-major 4x4 matrix ``cp[k:k + 16]``."""
    return (
        cp[k] * x0 + cp[k + 1] * x1 + cp[k + 2] * x2 + cp[k + 3] * x3,
        cp[k + 4] * x0 + cp[k + 5] * x1 + cp[k + 6] * x2 + cp[k + 7] * x3,
        cp[k + 8] * x0 + cp[k + 9] * x1 + cp[k + 10] * x2 + cp[k + 11] * x3,
        cp[k + 12] * x0 + cp[k + 13] * x1 + cp[k + 14] * x2 + cp[k + 15] * x3,
    )


@nb.njit(cache=True, error_model="numpy")
def _gradient(cp, i, s_i, sq_i, sg_i, v_i, paper, sigma, dead_zone):
    """``G_i`` of channel ``i`` (spec §4.3-§4.6) including the dead-zone."""
    k1, k2, k3, k4 = cp[CP_K1 + i], cp[CP_K2 + i], cp[CP_K3 + i], cp[CP_K4 + i]
    n = (
        (4.0 * k3 + k1 * k1) * sq_i * sg_i
        + 3.0 * k1 * k2 * s_i
        + 2.0 * (2.0 * k4 + k2 * k2) * (sq_i * sq_i * sq_i) * sg_i
    )
    n -= (2.0 * k2 * sq_i + k1) * v_i
    if paper:
        grad = cp[CP_W + i] * n
    else:
        grad = cp[CP_W + i] * n / (2.0 * max(sq_i, sigma))  # max(nan, sigma) is nan, as np.maximum
    if dead_zone > 0.0 and abs(s_i) < dead_zone:
        grad = 0.0
    return grad


@nb.njit(cache=True, error_model="numpy")
def update(t_s, y, ref, cp, cs, u_out, sig_out):
    """``controller.update(t_s, y, ref)`` then ``controller.signals()``.

    Parameters
    ----------
    t_s : float
        Time (unused, as in the readable controller).
    y : numpy.ndarray, shape (12,)
        Measurement (MEAS layout).
    ref : numpy.ndarray, shape (12,)
        Reference (REF layout).
    cp, cs : numpy.ndarray
        Parameters and state of :func:`pack`; ``cs`` is advanced one sample.
    u_out : numpy.ndarray, shape (4,)
        Written with ``[omega1, omega2, omega3 (rad/s), tilt (rad)]``.
    sig_out : numpy.ndarray, shape (N_SIGNALS,)
        Written with the signals.
    """
    phi, theta = y[0], y[1]
    wx, wy, wz = y[3], y[4], y[5]
    sf, cf = math.sin(phi), math.cos(phi)
    st, ct = math.sin(theta), math.cos(theta)
    tt = math.tan(theta)
    # Psi^-1 = [[1, sf tt, cf tt], [0, cf, -sf], [0, sf/ct, cf/ct]]
    m01, m02, m12, m21, m22 = sf * tt, cf * tt, -sf, sf / ct, cf / ct
    er0 = wx + m01 * wy + m02 * wz
    er1 = cf * wy + m12 * wz
    er2 = m21 * wy + m22 * wz

    # step 2: e, e_dot, s, Pi
    e0 = phi - ref[0]
    e1 = theta - ref[1]
    e2 = wrap_angle_fast(y[2] - ref[2])
    e3 = y[8] - ref[3]
    ed0 = er0 - ref[4]
    ed1 = er1 - ref[5]
    ed2 = er2 - ref[6]
    ed3 = y[11] - ref[7]
    lam0, lam1, lam2, lam3 = cp[CP_LAM], cp[CP_LAM + 1], cp[CP_LAM + 2], cp[CP_LAM + 3]
    s0 = ed0 + lam0 * e0
    s1 = ed1 + lam1 * e1
    s2 = ed2 + lam2 * e2
    s3 = ed3 + lam3 * e3
    hx, hy, hz = _mat3_vec(cp, CP_J, wx, wy, wz)
    gx, gy, gz = _mat3_vec(cp, CP_JINV, wy * hz - wz * hy, wz * hx - wx * hz, wx * hy - wy * hx)
    # + Psi_dot(euler, euler_rate) @ euler_rate
    d0 = gx + -ct * er1 * er2
    d1 = gy + (-sf * er0) * er1 + (-st * sf * er1 + ct * cf * er0) * er2
    d2 = gz + (-cf * er0) * er1 + (-st * cf * er1 - ct * sf * er0) * er2
    pi0 = -(d0 + m01 * d1 + m02 * d2)
    pi1 = -(cf * d1 + m12 * d2)
    pi2 = -(m21 * d1 + m22 * d2)
    pi3 = -cp[CP_G]

    # step 3: a, w = q^-1 a
    sq0, sq1, sq2, sq3 = math.sqrt(abs(s0)), math.sqrt(abs(s1)), math.sqrt(abs(s2)), math.sqrt(abs(s3))
    sg0, sg1, sg2, sg3 = sign_fast(s0), sign_fast(s1), sign_fast(s2), sign_fast(s3)
    v0, v1, v2, v3 = cs[CS_V], cs[CS_V + 1], cs[CS_V + 2], cs[CS_V + 3]
    k1, k2 = CP_K1, CP_K2
    a0 = -cp[k1] * sq0 * sg0 - cp[k2] * s0 + v0 - pi0 + ref[8] - lam0 * ed0
    a1 = -cp[k1 + 1] * sq1 * sg1 - cp[k2 + 1] * s1 + v1 - pi1 + ref[9] - lam1 * ed1
    a2 = -cp[k1 + 2] * sq2 * sg2 - cp[k2 + 2] * s2 + v2 - pi2 + ref[10] - lam2 * ed2
    a3 = -cp[k1 + 3] * sq3 * sg3 - cp[k2 + 3] * s3 + v3 - pi3 + ref[11] - lam3 * ed3
    cc = max(cf * ct, _MIN_TILT_COMPENSATION)
    # Psi = [[1, 0, -st], [0, cf, ct sf], [0, -sf, ct cf]]
    p0 = a0 + -st * a2
    p1 = cf * a1 + ct * sf * a2
    p2 = -sf * a1 + ct * cf * a2
    w0, w1, w2 = _mat3_vec(cp, CP_J, p0, p1, p2)
    w3 = a3 / cc
    b_hat, r_hat = cs[CS_B_HAT], cs[CS_R_HAT]
    conv = cp[CP_U_PER_U_SI]
    b_si, r_si = b_hat * conv, r_hat * conv
    mix = CP_MIX

    # step 4: actuator commands and limits -> applied u^a
    if cp[CP_ATTITUDE] != 0.0:
        res = allocate_core(w0, w1, w2, cp[CP_MASS] * w3, b_si, r_si, cp[mix : mix + MP_SIZE], True, _COLLECTIVE_BOOST)
        o1, o2, o3, tilt = res[0], res[1], res[2], res[3]
        ua0, ua1, ua2, ua3 = res[4], res[5], res[6], res[7]
        saturated = res[12]
    else:
        q0, q1, q2, q3 = phi_inverse_core(
            w0, w1, w2, w3, b_si, r_si, cp[mix + MP_L1], cp[mix + MP_L2], cp[mix + MP_L3], cp[mix + MP_MASS]
        )
        lo = cp[mix + MP_WMIN] ** 2
        hi = cp[mix + MP_WMAX] ** 2
        o1, o2, o3, tilt, ua0, ua1, ua2, ua3 = actuators_core(q0, q1, q2, q3, lo, hi, cp[mix + MP_TILT_MAX])
        # np.allclose(u_applied, u, rtol=1e-9, atol=1e-9 max|u|) (a NaN fails either way)
        atol = 1e-9 * max(max(abs(q0), abs(q1)), max(abs(q2), abs(q3)))
        saturated = not (
            abs(ua0 - q0) <= atol + 1e-9 * abs(q0)
            and abs(ua1 - q1) <= atol + 1e-9 * abs(q1)
            and abs(ua2 - q2) <= atol + 1e-9 * abs(q2)
            and abs(ua3 - q3) <= atol + 1e-9 * abs(q3)
        )
    ua0, ua1, ua2, ua3 = ua0 * conv, ua1 * conv, ua2 * conv, ua3 * conv

    # step 5: N, G, L, R from (s_k, v_k, u^a_k)
    paper = cp[CP_GRADIENT_PAPER] != 0.0
    sigma, dead_zone = cp[CP_SIGMA], cp[CP_DEAD_ZONE]
    g0 = _gradient(cp, 0, s0, sq0, sg0, v0, paper, sigma, dead_zone)
    g1 = _gradient(cp, 1, s1, sq1, sg1, v1, paper, sigma, dead_zone)
    g2 = _gradient(cp, 2, s2, sq2, sg2, v2, paper, sigma, dead_zone)
    g3 = _gradient(cp, 3, s3, sq3, sg3, v3, paper, sigma, dead_zone)
    # regressors L = q Phi_b u^a and R = q Phi_r u^a, q = blkdiag(Psi^-1 J^-1, cc)
    b0, b1, b2, b3 = _mat4_vec(cp, CP_PHI_B, ua0, ua1, ua2, ua3)
    c0, c1, c2, c3 = _mat4_vec(cp, CP_PHI_R, ua0, ua1, ua2, ua3)
    x0, x1, x2 = _mat3_vec(cp, CP_JINV, b0, b1, b2)
    l0 = x0 + m01 * x1 + m02 * x2
    l1 = cf * x1 + m12 * x2
    l2 = m21 * x1 + m22 * x2
    l3 = cc * b3
    x0, x1, x2 = _mat3_vec(cp, CP_JINV, c0, c1, c2)
    r0 = x0 + m01 * x1 + m02 * x2
    r1 = cf * x1 + m12 * x2
    r2 = m21 * x1 + m22 * x2
    r3 = cc * c3
    mu = l0 * g0 + l1 * g1 + l2 * g2 + l3 * g3
    nu = r0 * g0 + r1 * g1 + r2 * g2 + r3 * g3

    # the values that produced this sample's command
    sig_out[SIG_S] = s0
    sig_out[SIG_S + 1] = s1
    sig_out[SIG_S + 2] = s2
    sig_out[SIG_S + 3] = s3
    sig_out[SIG_V] = v0
    sig_out[SIG_V + 1] = v1
    sig_out[SIG_V + 2] = v2
    sig_out[SIG_V + 3] = v3
    sig_out[SIG_B_HAT] = b_hat
    sig_out[SIG_R_HAT] = r_hat
    sig_out[SIG_SATURATED] = 1.0 if saturated else 0.0

    # step 6: updates
    dt = cp[CP_DT]
    if not (cp[CP_FREEZE] != 0.0 and saturated):
        eps = cp[CP_EPS]
        cs[CS_B_HAT] = b_hat + dt * smooth_projection_fast(
            mu / cp[CP_GAMMA1], b_hat, cp[CP_B_LOWER], cp[CP_B_UPPER], eps
        )
        r_rate = nu / cp[CP_GAMMA2]
        if cp[CP_PROJECT_R] != 0.0:
            r_min, r_max = cp[CP_R_MIN], cp[CP_R_MAX]
            r_rate = smooth_projection_fast(r_rate, r_hat, r_min, r_max, eps * (r_max - r_min))
        cs[CS_R_HAT] = r_hat + dt * r_rate
    k3, k4 = CP_K3, CP_K4
    cs[CS_V] = v0 + dt * (-cp[k3] * sg0 - cp[k4] * s0)
    cs[CS_V + 1] = v1 + dt * (-cp[k3 + 1] * sg1 - cp[k4 + 1] * s1)
    cs[CS_V + 2] = v2 + dt * (-cp[k3 + 2] * sg2 - cp[k4 + 2] * s2)
    cs[CS_V + 3] = v3 + dt * (-cp[k3 + 3] * sg3 - cp[k4 + 3] * s3)

    u_out[0] = o1
    u_out[1] = o2
    u_out[2] = o3
    u_out[3] = tilt
