"""Compiled mixer: ports of :mod:`tricopter.allocation` and the shared part of
:mod:`tricopter.control.channels`.

A :class:`~tricopter.allocation.MixerModel` is the flat float64 vector ``mp`` of
:func:`pack_mixer` (its fields in order, offsets ``MP_*``). The public kernels write into
caller-provided arrays; the ``*_core`` kernels take and return scalars (tuples) so that other
kernels can use them without allocating. The algorithms, branches, clamps and the order of the
floating-point operations are those of the readable code (Python's ``min``/``max`` semantics,
``np.sign(0) = 0``, ``np.allclose(a, b, rtol, atol) = all(|a - b| <= atol + rtol |b|)``); the tests
check them equal. Everything also runs uncompiled (``NUMBA_DISABLE_JIT=1``), only slower.

The kernels use ``error_model="numpy"``: a float division by zero gives inf/NaN, as the readable
(numpy) code does, instead of raising.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from ..allocation import MixerModel

__all__ = [
    "MIN_TILT_COMPENSATION",
    "MP_B",
    "MP_L1",
    "MP_L2",
    "MP_L3",
    "MP_MASS",
    "MP_R",
    "MP_SIZE",
    "MP_TILT_MAX",
    "MP_WMAX",
    "MP_WMIN",
    "actuators_core",
    "actuators_from_u_fast",
    "allocate_core",
    "allocate_fast",
    "channel_command_fast",
    "channel_errors_fast",
    "euler_rate_inv_apply",
    "force_intervals_core",
    "pack_mixer",
    "phi_inverse_core",
    "phi_inverse_fast",
    "sign_fast",
    "wrap_angle_fast",
]

MP_B = 0
MP_R = 1
MP_L1 = 2
MP_L2 = 3
MP_L3 = 4
MP_MASS = 5
MP_WMIN = 6
MP_WMAX = 7
MP_TILT_MAX = 8
MP_SIZE = 9

MIN_TILT_COMPENSATION = 0.5
"""``channels.MIN_TILT_COMPENSATION`` (the floor of ``cos(roll) cos(pitch)``)."""
_BISECTION_STEPS = 30
_DEFAULT_BOOST = 2.0
_INF = math.inf
_TWO_PI = 2.0 * np.pi
_PI = np.pi


def pack_mixer(model: MixerModel) -> np.ndarray:
    """The mixer model as ``float64[MP_SIZE]``: ``[b, r, l1, l2, l3, mass, speed_min, speed_max, tilt_max]``."""
    return np.array(
        [
            model.thrust_coeff_Ns2prad2,
            model.reaction_ratio_Nms2prad2,
            model.l1_m,
            model.l2_m,
            model.l3_m,
            model.mass_kg,
            model.speed_min_radps,
            model.speed_max_radps,
            model.tilt_max_rad,
        ],
        dtype=np.float64,
    )


@nb.njit(cache=True, error_model="numpy", inline="always")
def wrap_angle_fast(angle_rad):
    """``rotation.wrap_angle`` of a float: ``pi - remainder(pi - angle, 2 pi)``, in ``(-pi, pi]``.

    Bit-equal to NumPy: ``remainder(t, 2 pi)`` is ``t`` itself for ``0 <= t < 2 pi`` (the common
    case, taken without the costly remainder); otherwise Python's float ``%``, which is NumPy's
    ``remainder`` (``fmod`` moved to the sign of the divisor).
    """
    t = _PI - angle_rad
    if 0.0 <= t < _TWO_PI:
        return _PI - t
    return _PI - t % _TWO_PI


@nb.njit(cache=True, error_model="numpy")
def sign_fast(x):
    """``np.sign`` of a float (0 for ±0, NaN for NaN)."""
    if x > 0.0:
        return 1.0
    if x < 0.0:
        return -1.0
    if x == 0.0:
        return 0.0
    return x


@nb.njit(cache=True, error_model="numpy")
def phi_inverse_core(w0, w1, w2, w3, b, r, l1, l2, l3, mass):
    """``allocation.phi_inverse`` on scalars: returns ``(u1, u2, u3, u4)``."""
    force = mass * w3
    s12 = (l1 * force - w1) / (b * (l1 + l3))
    d21 = w0 / (b * l2)
    u1 = 0.5 * (s12 - d21)
    u2 = 0.5 * (s12 + d21)
    u4 = (l3 * force + w1) / (b * (l1 + l3))
    u3 = (r * (u1 - u2 - u4) - w2) / (b * l1)
    return u1, u2, u3, u4


@nb.njit(cache=True, error_model="numpy")
def phi_inverse_fast(w0, w1, w2, w3, mp, u_out):
    """``allocation.phi_inverse([w0, w1, w2, w3], model)`` into ``u_out`` (4).

    Parameters
    ----------
    w0, w1, w2, w3 : float
        ``[tau_roll, tau_pitch, tau_yaw, F/m]``.
    mp : numpy.ndarray
        Packed mixer (:func:`pack_mixer`).
    u_out : numpy.ndarray
        Written with ``u = Phi^{-1} w``.
    """
    u1, u2, u3, u4 = phi_inverse_core(w0, w1, w2, w3, mp[MP_B], mp[MP_R], mp[MP_L1], mp[MP_L2], mp[MP_L3], mp[MP_MASS])
    u_out[0] = u1
    u_out[1] = u2
    u_out[2] = u3
    u_out[3] = u4


@nb.njit(cache=True, error_model="numpy")
def actuators_core(u0, u1, u2, u3, lo, hi, tilt_max):
    """``allocation.actuators_from_u`` on scalars (``lo, hi`` the squared speed limits).

    Returns ``(omega1, omega2, omega3, tilt, ua0, ua1, ua2, ua3)``.
    """
    c1 = min(max(u0, lo), hi)
    c2 = min(max(u1, lo), hi)
    u4 = max(u3, 1e-12 * hi)
    tilt = min(max(math.atan2(u2, u4), -tilt_max), tilt_max)
    w3sq = min(max(math.hypot(u2, u4), lo), hi)
    o1 = math.sqrt(c1)
    o2 = math.sqrt(c2)
    o3 = math.sqrt(w3sq)
    # u_from_actuators
    w3sq_a = o3 * o3
    return o1, o2, o3, tilt, o1 * o1, o2 * o2, w3sq_a * math.sin(tilt), w3sq_a * math.cos(tilt)


@nb.njit(cache=True, error_model="numpy")
def actuators_from_u_fast(u, mp, omega_out, u_applied_out):
    """``allocation.actuators_from_u(u, model)``: writes ``omega_out`` (3) and ``u_applied_out`` (4).

    Returns
    -------
    float
        The tilt (rad).
    """
    lo = mp[MP_WMIN] ** 2
    hi = mp[MP_WMAX] ** 2
    o1, o2, o3, tilt, a0, a1, a2, a3 = actuators_core(u[0], u[1], u[2], u[3], lo, hi, mp[MP_TILT_MAX])
    omega_out[0] = o1
    omega_out[1] = o2
    omega_out[2] = o3
    u_applied_out[0] = a0
    u_applied_out[1] = a1
    u_applied_out[2] = a2
    u_applied_out[3] = a3
    return tilt


@nb.njit(cache=True, error_model="numpy")
def _bound(f_lo, f_hi, a_i, c_i, lo, hi):
    """One ``bound`` of ``allocation._force_intervals``: ``lo <= a_i + c_i F <= hi``."""
    if c_i == 0.0:
        if not lo <= a_i <= hi:
            return _INF, -_INF
        return f_lo, f_hi
    x1 = (lo - a_i) / c_i
    x2 = (hi - a_i) / c_i
    return max(f_lo, min(x1, x2)), min(f_hi, max(x1, x2))


@nb.njit(cache=True, error_model="numpy")
def force_intervals_core(t0, t1, t2, b, r, mp, force_cap):
    """``allocation._force_intervals``: the admissible collectives for the torques ``(t0, t1, t2)``
    (``b``, ``r`` the mixer's coefficients, everything else from ``mp``).

    Returns
    -------
    tuple
        ``(n, lo0, hi0, lo1, hi1)``: ``n`` in {0, 1, 2} intervals, the first ``n`` pairs valid.
    """
    l1, l2, l3, mass = mp[MP_L1], mp[MP_L2], mp[MP_L3], mp[MP_MASS]
    a0, a1, a2, a3 = phi_inverse_core(t0, t1, t2, 0.0, b, r, l1, l2, l3, mass)
    c0, c1, c2, c3 = phi_inverse_core(0.0, 0.0, 0.0, 1.0 / mass, b, r, l1, l2, l3, mass)
    lo_sq = mp[MP_WMIN] ** 2
    hi_sq = mp[MP_WMAX] ** 2
    t = math.tan(mp[MP_TILT_MAX])
    f_lo, f_hi = -_INF, force_cap
    f_lo, f_hi = _bound(f_lo, f_hi, a0, c0, lo_sq, hi_sq)
    f_lo, f_hi = _bound(f_lo, f_hi, a1, c1, lo_sq, hi_sq)
    f_lo, f_hi = _bound(f_lo, f_hi, a3, c3, 0.0, _INF)
    f_lo, f_hi = _bound(f_lo, f_hi, a2 - t * a3, c2 - t * c3, -_INF, 0.0)
    f_lo, f_hi = _bound(f_lo, f_hi, -a2 - t * a3, -c2 - t * c3, -_INF, 0.0)
    qa = c2**2 + c3**2
    qb = 2.0 * (a2 * c2 + a3 * c3)
    q0 = a2**2 + a3**2
    # outer roots (omega3 <= omega_max)
    disc = qb * qb - 4.0 * qa * (q0 - hi_sq * hi_sq)
    if disc < 0.0:
        return 0, 0.0, 0.0, 0.0, 0.0
    rt = math.sqrt(disc)
    f_lo = max(f_lo, (-qb - rt) / (2.0 * qa))
    f_hi = min(f_hi, (-qb + rt) / (2.0 * qa))
    if f_lo > f_hi:
        return 0, 0.0, 0.0, 0.0, 0.0
    # inner roots: omega3 >= omega_min excludes the open interval between them
    disc = qb * qb - 4.0 * qa * (q0 - lo_sq * lo_sq)
    if disc < 0.0:
        return 1, f_lo, f_hi, 0.0, 0.0
    rt = math.sqrt(disc)
    in0 = (-qb - rt) / (2.0 * qa)
    in1 = (-qb + rt) / (2.0 * qa)
    lo_a, hi_a = f_lo, min(f_hi, in0)
    lo_b, hi_b = max(f_lo, in1), f_hi
    if lo_a <= hi_a:
        if lo_b <= hi_b:
            return 2, lo_a, hi_a, lo_b, hi_b
        return 1, lo_a, hi_a, 0.0, 0.0
    if lo_b <= hi_b:
        return 1, lo_b, hi_b, 0.0, 0.0
    return 0, 0.0, 0.0, 0.0, 0.0


@nb.njit(cache=True, error_model="numpy")
def _nearest(force, n, lo0, hi0, lo1, hi1):
    """``allocation._nearest``: the point of the ``n`` (1 or 2) intervals nearest to ``force``."""
    f0 = min(max(force, lo0), hi0)
    if n < 2:
        return f0
    f1 = min(max(force, lo1), hi1)
    if abs(f1 - force) < abs(f0 - force):  # min() keeps the first of equal keys
        return f1
    return f0


@nb.njit(cache=True, error_model="numpy")
def _largest_feasible_scale(t0, t1, t2, yaw_only, b, r, mp, force_cap):
    """``allocation._largest_feasible_scale`` for ``tau(k) = (t0, t1, k t2)`` (``yaw_only``) or
    ``(k t0, k t1, 0)``. Returns ``-1.0`` for None."""
    if yaw_only:
        n = force_intervals_core(t0, t1, 0.0 * t2, b, r, mp, force_cap)[0]
    else:
        n = force_intervals_core(0.0 * t0, 0.0 * t1, 0.0, b, r, mp, force_cap)[0]
    if n == 0:
        return -1.0
    lo, hi = 0.0, 1.0
    for _ in range(_BISECTION_STEPS):
        mid = 0.5 * (lo + hi)
        if yaw_only:
            n = force_intervals_core(t0, t1, mid * t2, b, r, mp, force_cap)[0]
        else:
            n = force_intervals_core(mid * t0, mid * t1, 0.0, b, r, mp, force_cap)[0]
        if n > 0:
            lo = mid
        else:
            hi = mid
    return lo


@nb.njit(cache=True, error_model="numpy")
def _feasible(u0, u1, u2, u3, lo, hi, tilt_max):
    """``allocation._feasible``: whether ``u`` is inside every actuator limit."""
    w3sq = math.hypot(u2, u3)
    return lo <= u0 <= hi and lo <= u1 <= hi and u3 > 0.0 and abs(u2) <= math.tan(tilt_max) * u3 and lo <= w3sq <= hi


@nb.njit(cache=True, error_model="numpy")
def allocate_core(wd0, wd1, wd2, wd3, b, r, mp, attitude_priority, collective_boost):
    """``allocation.allocate`` on scalars, for the mixer ``mp`` with the coefficients ``b``, ``r``
    (``mp[MP_B]``, ``mp[MP_R]`` are not read).

    Returns
    -------
    tuple
        ``(omega1, omega2, omega3, tilt, ua0, ua1, ua2, ua3, wa0, wa1, wa2, wa3, saturated,
        yaw_scale, roll_pitch_scale)`` (``ua`` the applied u, ``wa`` the applied wrench).
    """
    l1, l2, l3, mass = mp[MP_L1], mp[MP_L2], mp[MP_L3], mp[MP_MASS]
    lo, hi, tilt_max = mp[MP_WMIN] ** 2, mp[MP_WMAX] ** 2, mp[MP_TILT_MAX]
    t0, t1, t2 = wd0, wd1, wd2
    force = wd3
    yaw_scale = 1.0
    rp_scale = 1.0
    if not collective_boost >= 1.0:
        raise ValueError("collective_boost must be >= 1")
    attitude = attitude_priority
    if attitude:
        p0, p1, p2, p3 = phi_inverse_core(t0, t1, t2, force / mass, b, r, l1, l2, l3, mass)
        if _feasible(p0, p1, p2, p3, lo, hi, tilt_max):
            attitude = False  # nothing to give up: the plain inverse is inside every limit
    if attitude:
        idle = 3.0 * b * mp[MP_WMIN] ** 2
        cap = _INF if math.isinf(collective_boost) else collective_boost * max(force, idle)
        n, lo0, hi0, lo1, hi1 = force_intervals_core(t0, t1, t2, b, r, mp, cap)
        if n == 0:
            s = _largest_feasible_scale(t0, t1, t2, True, b, r, mp, cap)
            if s >= 0.0:
                yaw_scale = s
            else:
                yaw_scale = 0.0
                s = _largest_feasible_scale(t0, t1, t2, False, b, r, mp, cap)
                rp_scale = 0.0 if s < 0.0 else s
            t0, t1, t2 = rp_scale * t0, rp_scale * t1, yaw_scale * t2
            n, lo0, hi0, lo1, hi1 = force_intervals_core(t0, t1, t2, b, r, mp, cap)
        if n > 0:
            force = _nearest(force, n, lo0, hi0, lo1, hi1)
    q0, q1, q2, q3 = phi_inverse_core(t0, t1, t2, force / mass, b, r, l1, l2, l3, mass)
    o1, o2, o3, tilt, a0, a1, a2, a3 = actuators_core(q0, q1, q2, q3, lo, hi, tilt_max)
    # applied = Phi(b, r) @ u_applied, Phi = b Phi_b + r Phi_r; applied[3] *= mass
    bl2 = b * l2
    bl3 = b * l3
    bm = b * (1.0 / mass)
    wa0 = -bl2 * a0 + bl2 * a1
    wa1 = -bl3 * a0 + -bl3 * a1 + b * l1 * a3
    wa2 = r * a0 + -r * a1 + -(b * l1) * a2 + -r * a3
    wa3 = (bm * a0 + bm * a1 + bm * a3) * mass
    atol = 1e-12 * (1.0 + max(max(abs(wd0), abs(wd1)), max(abs(wd2), abs(wd3))))
    rtol = 1e-9
    close = (
        abs(wa0 - wd0) <= atol + rtol * abs(wd0)
        and abs(wa1 - wd1) <= atol + rtol * abs(wd1)
        and abs(wa2 - wd2) <= atol + rtol * abs(wd2)
        and abs(wa3 - wd3) <= atol + rtol * abs(wd3)
    )
    return o1, o2, o3, tilt, a0, a1, a2, a3, wa0, wa1, wa2, wa3, not close, yaw_scale, rp_scale


@nb.njit(cache=True, error_model="numpy")
def allocate_fast(
    wrench_desired, mp, attitude_priority, collective_boost, omega_out, u_applied_out, wrench_applied_out
):
    """``allocation.allocate(wrench_desired, model, priority, collective_boost)``.

    Parameters
    ----------
    wrench_desired : numpy.ndarray, shape (4,)
        ``[tau_roll, tau_pitch, tau_yaw, F]`` (N m, N).
    mp : numpy.ndarray
        Packed mixer (:func:`pack_mixer`).
    attitude_priority : bool
        ``priority == "attitude"`` (else ``"elementwise"``).
    collective_boost : float
    omega_out, u_applied_out, wrench_applied_out : numpy.ndarray
        Written with the rotor speeds (3), the applied ``u`` (4) and the applied wrench (4).

    Returns
    -------
    tuple
        ``(tilt_rad, saturated, yaw_scale, roll_pitch_scale)``.
    """
    res = allocate_core(
        wrench_desired[0],
        wrench_desired[1],
        wrench_desired[2],
        wrench_desired[3],
        mp[MP_B],
        mp[MP_R],
        mp,
        attitude_priority,
        collective_boost,
    )
    omega_out[0] = res[0]
    omega_out[1] = res[1]
    omega_out[2] = res[2]
    u_applied_out[0] = res[4]
    u_applied_out[1] = res[5]
    u_applied_out[2] = res[6]
    u_applied_out[3] = res[7]
    wrench_applied_out[0] = res[8]
    wrench_applied_out[1] = res[9]
    wrench_applied_out[2] = res[10]
    wrench_applied_out[3] = res[11]
    return res[3], res[12], res[13], res[14]


@nb.njit(cache=True, error_model="numpy")
def euler_rate_inv_apply(phi, theta, x0, x1, x2):
    """``euler_rate_matrix_inv([phi, theta, .]) @ x`` (euler rates from body rates)."""
    sf, cf = math.sin(phi), math.cos(phi)
    ct, tt = math.cos(theta), math.tan(theta)
    r0 = x0 + sf * tt * x1 + cf * tt * x2
    r1 = cf * x1 + -sf * x2
    r2 = sf / ct * x1 + cf / ct * x2
    return r0, r1, r2


@nb.njit(cache=True, error_model="numpy")
def channel_errors_fast(y, ref, err_out, rate_out):
    """``channels.channel_errors(y, ref)``: ``error`` into ``err_out`` (4), ``error_rate`` into
    ``rate_out`` (4). (``ref_acc`` is ``ref[8:12]``, the attitude ``y[0:3]``, ``w_B`` ``y[3:6]``.)
    """
    err_out[0] = ref[0] - y[0]
    err_out[1] = ref[1] - y[1]
    err_out[2] = wrap_angle_fast(ref[2] - y[2])
    err_out[3] = ref[3] - y[8]
    r0, r1, r2 = euler_rate_inv_apply(y[0], y[1], y[3], y[4], y[5])
    rate_out[0] = ref[4] - r0
    rate_out[1] = ref[5] - r1
    rate_out[2] = ref[6] - r2
    rate_out[3] = ref[7] - y[11]


@nb.njit(cache=True, error_model="numpy")
def channel_command_fast(effort, y, mp, mass, gravity, J, u_out, applied_out):
    """``ChannelMixer.command(effort, channel_errors(y, .))``: actuator command and applied efforts.

    Parameters
    ----------
    effort : numpy.ndarray, shape (4,)
        Body torques (N m, before the gyroscopic term) and the collective correction ``dF`` (N).
    y : numpy.ndarray, shape (12,)
        Measurement (MEAS layout; the attitude and ``w_B`` are used).
    mp : numpy.ndarray
        Packed mixer (:func:`pack_mixer`) of ``ChannelMixer.mixer``.
    mass, gravity : float
        ``ChannelMixer.model.mass_kg`` and ``gravity_mps2``.
    J : numpy.ndarray, shape (9,)
        ``ChannelMixer.model.J`` flattened row-major (``J.ravel()``, as ``P_J`` of the packed vehicle).
    u_out : numpy.ndarray, shape (4,)
        Written with ``[omega1, omega2, omega3, tilt]``.
    applied_out : numpy.ndarray, shape (4,)
        Written with the efforts the mixer could realise.

    Returns
    -------
    bool
        Whether the mixer saturated (attitude priority, ``collective_boost = 2``).
    """
    wx, wy, wz = y[3], y[4], y[5]
    hx = J[0] * wx + J[1] * wy + J[2] * wz
    hy = J[3] * wx + J[4] * wy + J[5] * wz
    hz = J[6] * wx + J[7] * wy + J[8] * wz
    g0 = wy * hz - wz * hy
    g1 = wz * hx - wx * hz
    g2 = wx * hy - wy * hx
    tilt_comp = max(math.cos(y[0]) * math.cos(y[1]), MIN_TILT_COMPENSATION)
    weight = mass * gravity
    wd3 = (weight + effort[3]) / tilt_comp
    res = allocate_core(
        effort[0] + g0, effort[1] + g1, effort[2] + g2, wd3, mp[MP_B], mp[MP_R], mp, True, _DEFAULT_BOOST
    )
    applied_out[0] = res[8] - g0
    applied_out[1] = res[9] - g1
    applied_out[2] = res[10] - g2
    applied_out[3] = res[11] * tilt_comp - weight
    u_out[0] = res[0]
    u_out[1] = res[1]
    u_out[2] = res[2]
    u_out[3] = res[3]
    return res[12]
