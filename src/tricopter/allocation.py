"""Control allocation (mixer): desired wrench <-> rotor speeds and tail tilt.

The map of Jin & Xian (spec §2.5-§2.6) is linear in the input
``u = [omega1^2, omega2^2, omega3^2 sin(tilt), omega3^2 cos(tilt)]``::

    [tau_roll, tau_pitch, tau_yaw, F/m]^T = Phi(b, r) u = (b Phi_b + r Phi_r) u,    r = c b

It ignores the tail's side force and the pitch part of its reaction torque (the truth plant has
them). Units are SI: ``b`` in N s²/rad², ``r`` in N m s²/rad², speeds in rad/s.

Limits and their priority
-------------------------
:func:`allocate` keeps the attitude torques and gives up collective thrust first: with the torques
fixed, ``u`` is affine in the collective ``F``, and every actuator limit (speeds, ``|tilt| <=
tilt_max``, ``omega3 <= omega_max``) becomes an interval of admissible ``F``; the desired ``F`` is
clamped into it. The collective may be cut as far as needed but raised by at most
``collective_boost`` (x2 by default) above the demand. Only when no such ``F`` can deliver the
torques is the yaw torque scaled towards zero, and after it the roll and pitch torques together
(largest admissible scale, by bisection). The element-wise clamping of spec §2.5
(:func:`actuators_from_u`) is the last step in every case and the whole rule when
``priority="elementwise"``. The applied ``u`` is recomputed from the clamped actuators and
returned, as the adaptive laws need it (spec §4.6).

The math is compiled once, on scalars and a :data:`MIXER` record (the ``*_core`` kernels, which
controllers call inside their own compiled updates); the Python functions call them. ``b`` and
``r`` are arguments of the kernels beside the record, because the adaptive controller mixes with
its estimates. Float division by zero gives inf/NaN (``error_model="numpy"``) instead of raising.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from typing import Literal

import numba as nb
import numpy as np

from .params import VehicleParams, new_record
from .state import N_ROTORS

__all__ = [
    "MIXER",
    "Allocation",
    "MixerModel",
    "actuators_core",
    "actuators_from_u",
    "allocate",
    "allocate_core",
    "phi_apply_core",
    "phi_b_apply_core",
    "phi_b_matrix",
    "phi_inverse",
    "phi_inverse_core",
    "phi_matrix",
    "phi_r_apply_core",
    "phi_r_matrix",
    "u_from_actuators",
    "wrench_from_actuators",
]

_N_U = N_ROTORS + 1
_BISECTION_STEPS = 30
_INF = math.inf

MIXER = np.dtype(
    [
        ("thrust_coeff_Ns2prad2", "f8"),  # nominal b
        ("reaction_ratio_Nms2prad2", "f8"),  # nominal r = c b
        ("l1_m", "f8"),
        ("l2_m", "f8"),
        ("l3_m", "f8"),
        ("mass_kg", "f8"),
        ("speed_min_radps", "f8"),
        ("speed_max_radps", "f8"),
        ("tilt_max_rad", "f8"),
        ("tan_tilt_max", "f8"),  # tan(tilt_max_rad), of every limit test
    ],
    align=True,
)


@dataclass(frozen=True)
class MixerModel:
    """What the mixer knows of the vehicle: nominal coefficients, geometry and actuator limits.

    Attributes
    ----------
    thrust_coeff_Ns2prad2 : float
        Nominal ``b`` (N s²/rad²).
    reaction_ratio_Nms2prad2 : float
        Nominal ``r = c b`` (N m s²/rad²).
    l1_m, l2_m, l3_m : float
        Tail, lateral and front arms (m).
    mass_kg : float
    speed_min_radps, speed_max_radps : float
    tilt_max_rad : float
    """

    thrust_coeff_Ns2prad2: float
    reaction_ratio_Nms2prad2: float
    l1_m: float
    l2_m: float
    l3_m: float
    mass_kg: float
    speed_min_radps: float
    speed_max_radps: float
    tilt_max_rad: float

    @classmethod
    def from_vehicle(
        cls,
        params: VehicleParams,
        thrust_coeff_Ns2prad2: float | None = None,
        reaction_ratio_Nms2prad2: float | None = None,
    ) -> MixerModel:
        """Mixer of a (nominal) vehicle, optionally with other ``b`` and ``r`` (e.g. estimates)."""
        b = params.rotor.thrust_coeff_Ns2prad2 if thrust_coeff_Ns2prad2 is None else thrust_coeff_Ns2prad2
        r = params.reaction_ratio if reaction_ratio_Nms2prad2 is None else reaction_ratio_Nms2prad2
        g = params.geometry
        return cls(
            thrust_coeff_Ns2prad2=float(b),
            reaction_ratio_Nms2prad2=float(r),
            l1_m=g.l1_tail_m,
            l2_m=g.l2_lateral_m,
            l3_m=g.l3_front_m,
            mass_kg=params.mass_kg,
            speed_min_radps=params.rotor.speed_min_radps,
            speed_max_radps=params.rotor.speed_max_radps,
            tilt_max_rad=params.servo.tilt_max_rad,
        )

    def with_coefficients(self, thrust_coeff_Ns2prad2: float, reaction_ratio_Nms2prad2: float) -> MixerModel:
        """The same mixer with other ``b`` and ``r`` (the adaptive controller's estimates)."""
        return MixerModel(
            thrust_coeff_Ns2prad2,
            reaction_ratio_Nms2prad2,
            self.l1_m,
            self.l2_m,
            self.l3_m,
            self.mass_kg,
            self.speed_min_radps,
            self.speed_max_radps,
            self.tilt_max_rad,
        )

    @cached_property
    def record(self) -> np.record:
        """The mixer as compiled code reads it (:data:`MIXER`, the same field names, and
        ``tan_tilt_max``)."""
        rec = new_record(MIXER)
        for name in MIXER.names:
            if name != "tan_tilt_max":
                setattr(rec, name, getattr(self, name))
        rec.tan_tilt_max = math.tan(self.tilt_max_rad)
        return rec


@dataclass(frozen=True)
class Allocation:
    """Result of :func:`allocate`.

    Attributes
    ----------
    omega_radps : numpy.ndarray, shape (3,)
        Rotor speed commands.
    tilt_rad : float
        Tail tilt command.
    u_applied : numpy.ndarray, shape (4,)
        ``u`` of the clamped command (spec §2.5, "u^a").
    wrench_applied : numpy.ndarray, shape (4,)
        ``[tau_roll, tau_pitch, tau_yaw, F]`` the mixer model expects from ``u_applied`` (N m, N).
    saturated : bool
        Whether any limit changed the desired wrench.
    yaw_scale, roll_pitch_scale : float
        Factors applied to the desired yaw and roll/pitch torques (1 when met).
    """

    omega_radps: np.ndarray
    tilt_rad: float
    u_applied: np.ndarray
    wrench_applied: np.ndarray
    saturated: bool
    yaw_scale: float
    roll_pitch_scale: float


# -- compiled: the map and its inverse ------------------------------------------------------------------------
@nb.njit(cache=True, error_model="numpy", inline="always")
def phi_b_apply_core(u0, u1, u2, u3, m):
    """``Phi_b u`` (spec §2.6) for the geometry and mass of the MIXER record ``m``."""
    inv_m = 1.0 / m.mass_kg
    return (
        -m.l2_m * u0 + m.l2_m * u1,
        -m.l3_m * u0 + -m.l3_m * u1 + m.l1_m * u3,
        -m.l1_m * u2,
        inv_m * u0 + inv_m * u1 + inv_m * u3,
    )


@nb.njit(cache=True, error_model="numpy", inline="always")
def phi_r_apply_core(u0, u1, u2, u3):
    """``Phi_r u`` (spec §2.6): only the yaw row, ``u1 - u2 - u4``."""
    return 0.0, 0.0, u0 - u1 - u3, 0.0


@nb.njit(cache=True, error_model="numpy", inline="always")
def phi_apply_core(u0, u1, u2, u3, b, r, m):
    """``Phi(b, r) u = b Phi_b u + r Phi_r u``: ``(tau_roll, tau_pitch, tau_yaw, F/m)``."""
    pb = phi_b_apply_core(u0, u1, u2, u3, m)
    pr = phi_r_apply_core(u0, u1, u2, u3)
    return b * pb[0] + r * pr[0], b * pb[1] + r * pr[1], b * pb[2] + r * pr[2], b * pb[3] + r * pr[3]


@nb.njit(cache=True, error_model="numpy", inline="always")
def phi_inverse_core(w0, w1, w2, w3, b, r, m):
    """Closed-form ``u = Phi(b, r)^{-1} w`` (spec §2.6) for ``w = [tau_roll, tau_pitch, tau_yaw, F/m]``."""
    l1, l2, l3 = m.l1_m, m.l2_m, m.l3_m
    force = m.mass_kg * w3
    s12 = (l1 * force - w1) / (b * (l1 + l3))
    d21 = w0 / (b * l2)
    u1 = 0.5 * (s12 - d21)
    u2 = 0.5 * (s12 + d21)
    u4 = (l3 * force + w1) / (b * (l1 + l3))
    u3 = (r * (u1 - u2 - u4) - w2) / (b * l1)
    return u1, u2, u3, u4


@nb.njit(cache=True, error_model="numpy", inline="always")
def actuators_core(u0, u1, u2, u3, m):
    """Inverse of the forward map with the element-wise limits of spec §2.5.

    Order: clamp ``u1, u2`` to ``[w_min^2, w_max^2]``; require ``u4 > 0``; clamp the tilt to
    ``±tilt_max``; clamp ``omega3^2`` to ``[w_min^2, w_max^2]``.

    Returns ``(omega1, omega2, omega3, tilt, ua0, ua1, ua2, ua3)``, ``ua`` recomputed from the
    clamped actuators.
    """
    lo, hi = m.speed_min_radps**2, m.speed_max_radps**2
    c1 = min(max(u0, lo), hi)
    c2 = min(max(u1, lo), hi)
    u4 = max(u3, 1e-12 * hi)
    tilt = min(max(math.atan2(u2, u4), -m.tilt_max_rad), m.tilt_max_rad)
    w3sq = min(max(math.hypot(u2, u4), lo), hi)
    o1 = math.sqrt(c1)
    o2 = math.sqrt(c2)
    o3 = math.sqrt(w3sq)
    w3sq_a = o3 * o3
    return o1, o2, o3, tilt, o1 * o1, o2 * o2, w3sq_a * math.sin(tilt), w3sq_a * math.cos(tilt)


# -- compiled: allocation with priorities ------------------------------------------------------------------------
@nb.njit(cache=True, error_model="numpy", inline="always")
def _bound(f_lo, f_hi, a_i, c_i, lo, hi):
    """Narrow ``[f_lo, f_hi]`` to the collectives with ``lo <= a_i + c_i F <= hi``."""
    if c_i == 0.0:
        if not lo <= a_i <= hi:
            return _INF, -_INF
        return f_lo, f_hi
    x1 = (lo - a_i) / c_i
    x2 = (hi - a_i) / c_i
    return max(f_lo, min(x1, x2)), min(f_hi, max(x1, x2))


@nb.njit(cache=True, error_model="numpy")
def force_intervals_core(t0, t1, t2, b, r, m, force_cap):
    """Collective thrusts (N) up to ``force_cap`` for which the torques ``(t0, t1, t2)`` can be met
    within all limits: at most two disjoint closed intervals.

    With the torques fixed, ``u(F) = a + c F`` is affine in the collective; each limit on ``u1``,
    ``u2``, ``u4 > 0`` and the tilt is an interval of ``F``, and ``omega3^2 = |(u3, u4)|`` in
    ``[w_min^2, w_max^2]`` a convex quadratic.

    Returns
    -------
    tuple
        ``(n, lo0, hi0, lo1, hi1)``: ``n`` in {0, 1, 2} intervals, the first ``n`` pairs valid.
    """
    a0, a1, a2, a3 = phi_inverse_core(t0, t1, t2, 0.0, b, r, m)
    c0, c1, c2, c3 = phi_inverse_core(0.0, 0.0, 0.0, 1.0 / m.mass_kg, b, r, m)
    lo_sq = m.speed_min_radps**2
    hi_sq = m.speed_max_radps**2
    t = m.tan_tilt_max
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


@nb.njit(cache=True, error_model="numpy", inline="always")
def _nearest(force, n, lo0, hi0, lo1, hi1):
    """The point of the ``n`` (1 or 2) intervals nearest to ``force`` (the first of equal ones)."""
    f0 = min(max(force, lo0), hi0)
    if n < 2:
        return f0
    f1 = min(max(force, lo1), hi1)
    if abs(f1 - force) < abs(f0 - force):
        return f1
    return f0


@nb.njit(cache=True, error_model="numpy")
def _largest_feasible_scale(t0, t1, t2, yaw_only, b, r, m, force_cap):
    """Largest ``s`` in [0, 1] with admissible collectives for ``(t0, t1, s t2)`` (``yaw_only``)
    or ``(s t0, s t1, 0)``, by bisection; -1 when even ``s = 0`` has none."""
    if yaw_only:
        n = force_intervals_core(t0, t1, 0.0 * t2, b, r, m, force_cap)[0]
    else:
        n = force_intervals_core(0.0 * t0, 0.0 * t1, 0.0, b, r, m, force_cap)[0]
    if n == 0:
        return -1.0
    lo, hi = 0.0, 1.0
    for _ in range(_BISECTION_STEPS):
        mid = 0.5 * (lo + hi)
        if yaw_only:
            n = force_intervals_core(t0, t1, mid * t2, b, r, m, force_cap)[0]
        else:
            n = force_intervals_core(mid * t0, mid * t1, 0.0, b, r, m, force_cap)[0]
        if n > 0:
            lo = mid
        else:
            hi = mid
    return lo


@nb.njit(cache=True, error_model="numpy", inline="always")
def _feasible(u0, u1, u2, u3, m):
    """Whether ``u`` is inside every actuator limit (then allocation is the plain inverse)."""
    lo, hi = m.speed_min_radps**2, m.speed_max_radps**2
    w3sq = math.hypot(u2, u3)
    tilt_ok = abs(u2) <= m.tan_tilt_max * u3
    return lo <= u0 <= hi and lo <= u1 <= hi and u3 > 0.0 and tilt_ok and lo <= w3sq <= hi


@nb.njit(cache=True, error_model="numpy")
def allocate_core(wd0, wd1, wd2, wd3, b, r, m, attitude_priority, collective_boost):
    """Rotor speeds and tilt that best realise ``[tau_roll, tau_pitch, tau_yaw, F]`` (see the module
    docstring), with the coefficients ``b``, ``r`` and the geometry and limits of ``m``.

    Returns
    -------
    tuple
        ``(omega1, omega2, omega3, tilt, ua0, ua1, ua2, ua3, wa0, wa1, wa2, wa3, saturated,
        yaw_scale, roll_pitch_scale)`` (``ua`` the applied u, ``wa`` the applied wrench).
    """
    mass = m.mass_kg
    t0, t1, t2 = wd0, wd1, wd2
    force = wd3
    yaw_scale = 1.0
    rp_scale = 1.0
    if not collective_boost >= 1.0:
        raise ValueError("collective_boost must be >= 1")
    attitude = attitude_priority
    if attitude:
        p0, p1, p2, p3 = phi_inverse_core(t0, t1, t2, force / mass, b, r, m)
        if _feasible(p0, p1, p2, p3, m):
            attitude = False  # nothing to give up: the plain inverse is inside every limit
    if attitude:
        # idle thrust (every rotor at its minimum speed) keeps torques possible for demands <= 0
        idle = 3.0 * b * m.speed_min_radps**2
        cap = _INF if math.isinf(collective_boost) else collective_boost * max(force, idle)
        n, lo0, hi0, lo1, hi1 = force_intervals_core(t0, t1, t2, b, r, m, cap)
        if n == 0:
            s = _largest_feasible_scale(t0, t1, t2, True, b, r, m, cap)
            if s >= 0.0:
                yaw_scale = s
            else:
                yaw_scale = 0.0
                s = _largest_feasible_scale(t0, t1, t2, False, b, r, m, cap)
                rp_scale = 0.0 if s < 0.0 else s
            t0, t1, t2 = rp_scale * t0, rp_scale * t1, yaw_scale * t2
            n, lo0, hi0, lo1, hi1 = force_intervals_core(t0, t1, t2, b, r, m, cap)
        if n > 0:
            force = _nearest(force, n, lo0, hi0, lo1, hi1)
    q0, q1, q2, q3 = phi_inverse_core(t0, t1, t2, force / mass, b, r, m)
    o1, o2, o3, tilt, a0, a1, a2, a3 = actuators_core(q0, q1, q2, q3, m)
    wa0, wa1, wa2, wa3 = phi_apply_core(a0, a1, a2, a3, b, r, m)
    wa3 = wa3 * mass
    # saturated: the applied wrench differs from the demand beyond rounding
    atol = 1e-12 * (1.0 + max(max(abs(wd0), abs(wd1)), max(abs(wd2), abs(wd3))))
    rtol = 1e-9
    close = (
        abs(wa0 - wd0) <= atol + rtol * abs(wd0)
        and abs(wa1 - wd1) <= atol + rtol * abs(wd1)
        and abs(wa2 - wd2) <= atol + rtol * abs(wd2)
        and abs(wa3 - wd3) <= atol + rtol * abs(wd3)
    )
    return o1, o2, o3, tilt, a0, a1, a2, a3, wa0, wa1, wa2, wa3, not close, yaw_scale, rp_scale


# -- Python --------------------------------------------------------------------------------------------------------
@nb.njit(cache=True)
def _phi_columns(b, r, m, out):
    for j in range(4):
        e = [0.0, 0.0, 0.0, 0.0]
        e[j] = 1.0
        w = phi_apply_core(e[0], e[1], e[2], e[3], b, r, m)
        for i in range(4):
            out[i, j] = w[i]


def phi_matrix(model: MixerModel) -> np.ndarray:
    """``Phi(b, r)`` of spec eq. (10): ``[tau; F/m] = Phi u``, shape (4, 4)."""
    out = np.empty((_N_U, _N_U))
    _phi_columns(model.thrust_coeff_Ns2prad2, model.reaction_ratio_Nms2prad2, model.record, out)
    return out


def phi_b_matrix(model: MixerModel) -> np.ndarray:
    """``Phi_b`` of spec §2.6 (``Phi = b Phi_b + r Phi_r``), shape (4, 4)."""
    out = np.empty((_N_U, _N_U))
    _phi_columns(1.0, 0.0, model.record, out)
    return out


def phi_r_matrix() -> np.ndarray:
    """``Phi_r`` of spec §2.6, shape (4, 4)."""
    out = np.empty((_N_U, _N_U))
    for j in range(_N_U):
        e = np.zeros(_N_U)
        e[j] = 1.0
        out[:, j] = _phi_r(e[0], e[1], e[2], e[3])
    return out


@nb.njit(cache=True)
def _phi_r(u0, u1, u2, u3):
    return phi_r_apply_core(u0, u1, u2, u3)


@nb.njit(cache=True)
def _phi_inverse(w0, w1, w2, w3, b, r, m):
    return phi_inverse_core(w0, w1, w2, w3, b, r, m)


def phi_inverse(w: np.ndarray, model: MixerModel) -> np.ndarray:
    """Closed-form ``u = Phi^{-1} w`` (spec §2.6) for ``w = [tau_roll, tau_pitch, tau_yaw, F/m]``."""
    b, r = model.thrust_coeff_Ns2prad2, model.reaction_ratio_Nms2prad2
    return np.array(_phi_inverse(float(w[0]), float(w[1]), float(w[2]), float(w[3]), b, r, model.record))


def u_from_actuators(omega_radps: np.ndarray, tilt_rad: float) -> np.ndarray:
    """Forward map ``u = [w1^2, w2^2, w3^2 sin(tilt), w3^2 cos(tilt)]``."""
    w3sq = omega_radps[2] * omega_radps[2]
    return np.array([omega_radps[0] ** 2, omega_radps[1] ** 2, w3sq * math.sin(tilt_rad), w3sq * math.cos(tilt_rad)])


def wrench_from_actuators(omega_radps: np.ndarray, tilt_rad: float, model: MixerModel) -> np.ndarray:
    """``[tau_roll, tau_pitch, tau_yaw, F]`` the mixer model predicts for an actuator state."""
    w = phi_matrix(model) @ u_from_actuators(omega_radps, tilt_rad)
    w[3] *= model.mass_kg
    return w


@nb.njit(cache=True)
def _actuators(u0, u1, u2, u3, m):
    return actuators_core(u0, u1, u2, u3, m)


def actuators_from_u(u: np.ndarray, model: MixerModel) -> tuple[np.ndarray, float, np.ndarray]:
    """Inverse of :func:`u_from_actuators` with the element-wise limits of spec §2.5
    (:func:`actuators_core`).

    Returns
    -------
    omega_radps : numpy.ndarray, shape (3,)
    tilt_rad : float
    u_applied : numpy.ndarray, shape (4,)
        Recomputed from the clamped actuators.
    """
    res = _actuators(float(u[0]), float(u[1]), float(u[2]), float(u[3]), model.record)
    return np.array(res[:3]), float(res[3]), np.array(res[4:])


@nb.njit(cache=True)
def _allocate(wd0, wd1, wd2, wd3, b, r, m, attitude_priority, collective_boost):
    return allocate_core(wd0, wd1, wd2, wd3, b, r, m, attitude_priority, collective_boost)


def allocate(
    wrench_desired: np.ndarray,
    model: MixerModel,
    priority: Literal["attitude", "elementwise"] = "attitude",
    collective_boost: float = 2.0,
) -> Allocation:
    """Rotor speeds and tilt that best realise ``[tau_roll, tau_pitch, tau_yaw, F]``
    (:func:`allocate_core`).

    Parameters
    ----------
    wrench_desired : numpy.ndarray, shape (4,)
        Desired body torques (N m) and collective thrust along B_z (N).
    model : MixerModel
        The controller's model of the vehicle.
    priority : {"attitude", "elementwise"}
        ``"attitude"`` (default): torques before collective, yaw given up before roll and pitch
        (see the module docstring). ``"elementwise"``: the plain clamping of spec §2.5.
    collective_boost : float
        To keep the torques the collective may be cut as far as needed, but raised only up to
        ``collective_boost`` times the demand (a push must not make the vehicle climb away).

    Returns
    -------
    Allocation
    """
    if priority not in ("attitude", "elementwise"):
        raise ValueError(f"priority must be 'attitude' or 'elementwise', got {priority!r}")
    if not collective_boost >= 1.0:
        raise ValueError(f"collective_boost must be >= 1, got {collective_boost!r}")
    w = [float(v) for v in wrench_desired[:4]]
    b, r = model.thrust_coeff_Ns2prad2, model.reaction_ratio_Nms2prad2
    res = _allocate(*w, b, r, model.record, priority == "attitude", float(collective_boost))
    return Allocation(
        omega_radps=np.array(res[:3]),
        tilt_rad=float(res[3]),
        u_applied=np.array(res[4:8]),
        wrench_applied=np.array(res[8:12]),
        saturated=bool(res[12]),
        yaw_scale=float(res[13]),
        roll_pitch_scale=float(res[14]),
    )
