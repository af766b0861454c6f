"""Control allocation (mixer): desired wrench <-> rotor speeds and tail tilt.

The map of Jin & Xian (spec §2.5-§2.6) is linear in the input
``u = [omega1^2, omega2^2, omega3^2 sin(tilt), omega3^2 cos(tilt)]``::

    [tau_roll, tau_pitch, tau_yaw, F/m]^T = Phi(b, r) u,    r = c b

It ignores the tail's side force and the pitch part of its reaction torque (the truth plant has
them). Units are SI: ``b`` in N s²/rad², ``r`` in N m s²/rad², speeds in rad/s.

Limits and their priority
-------------------------
:func:`allocate` keeps the attitude torques and gives up collective thrust first: with the torques
fixed, ``u`` is affine in the collective ``F``, and every actuator limit (speeds, ``|tilt| <=
tilt_max``, ``omega3 <= omega_max``) becomes an interval of admissible ``F``; the desired ``F`` is
clamped into it. The collective may be cut as far as needed but raised by at most
``collective_boost`` (x2 by default) above the demand. Only when no such ``F`` can deliver the
torques is the yaw torque scaled towards zero,
and after it the roll and pitch torques together (largest admissible scale, by bisection). The
element-wise clamping of spec §2.5 (:func:`actuators_from_u`) is the last step in every case and
the whole rule when ``priority="elementwise"``. The applied ``u`` is recomputed from the clamped
actuators and returned, as the adaptive laws need it (spec §4.6).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from .params import VehicleParams
from .state import N_ROTORS

__all__ = [
    "Allocation",
    "MixerModel",
    "actuators_from_u",
    "allocate",
    "phi_b_matrix",
    "phi_inverse",
    "phi_matrix",
    "phi_r_matrix",
    "u_from_actuators",
    "wrench_from_actuators",
]

_N_U = N_ROTORS + 1
_BISECTION_STEPS = 30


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


def phi_b_matrix(model: MixerModel) -> np.ndarray:
    """``Phi_b`` of spec §2.6 (``Phi = b Phi_b + r Phi_r``), shape (4, 4)."""
    l1, l2, l3, m = model.l1_m, model.l2_m, model.l3_m, model.mass_kg
    return np.array(
        [
            [-l2, l2, 0.0, 0.0],
            [-l3, -l3, 0.0, l1],
            [0.0, 0.0, -l1, 0.0],
            [1.0 / m, 1.0 / m, 0.0, 1.0 / m],
        ]
    )


def phi_r_matrix() -> np.ndarray:
    """``Phi_r`` of spec §2.6, shape (4, 4)."""
    out = np.zeros((_N_U, _N_U))
    out[2] = [1.0, -1.0, 0.0, -1.0]
    return out


def phi_matrix(model: MixerModel) -> np.ndarray:
    """``Phi(b, r)`` of spec eq. (10): ``[tau; F/m] = Phi u``, shape (4, 4)."""
    return model.thrust_coeff_Ns2prad2 * phi_b_matrix(model) + model.reaction_ratio_Nms2prad2 * phi_r_matrix()


def phi_inverse(w: np.ndarray, model: MixerModel) -> np.ndarray:
    """Closed-form ``u = Phi^{-1} w`` (spec §2.6) for ``w = [tau_roll, tau_pitch, tau_yaw, F/m]``."""
    b, r = model.thrust_coeff_Ns2prad2, model.reaction_ratio_Nms2prad2
    l1, l2, l3 = model.l1_m, model.l2_m, model.l3_m
    force = model.mass_kg * w[3]
    s12 = (l1 * force - w[1]) / (b * (l1 + l3))
    d21 = w[0] / (b * l2)
    u1 = 0.5 * (s12 - d21)
    u2 = 0.5 * (s12 + d21)
    u4 = (l3 * force + w[1]) / (b * (l1 + l3))
    u3 = (r * (u1 - u2 - u4) - w[2]) / (b * l1)
    return np.array([u1, u2, u3, u4])


def u_from_actuators(omega_radps: np.ndarray, tilt_rad: float) -> np.ndarray:
    """Forward map ``u = [w1^2, w2^2, w3^2 sin(tilt), w3^2 cos(tilt)]``."""
    w3sq = omega_radps[2] * omega_radps[2]
    return np.array([omega_radps[0] ** 2, omega_radps[1] ** 2, w3sq * math.sin(tilt_rad), w3sq * math.cos(tilt_rad)])


def wrench_from_actuators(omega_radps: np.ndarray, tilt_rad: float, model: MixerModel) -> np.ndarray:
    """``[tau_roll, tau_pitch, tau_yaw, F]`` the mixer model predicts for an actuator state."""
    w = phi_matrix(model) @ u_from_actuators(omega_radps, tilt_rad)
    w[3] *= model.mass_kg
    return w


def actuators_from_u(u: np.ndarray, model: MixerModel) -> tuple[np.ndarray, float, np.ndarray]:
    """Inverse of :func:`u_from_actuators` with the element-wise limits of spec §2.5.

    Order: clamp ``u1, u2`` to ``[w_min^2, w_max^2]``; require ``u4 > 0``; clamp the tilt to
    ``±tilt_max``; clamp ``omega3^2`` to ``[w_min^2, w_max^2]``.

    Returns
    -------
    omega_radps : numpy.ndarray, shape (3,)
    tilt_rad : float
    u_applied : numpy.ndarray, shape (4,)
        Recomputed from the clamped actuators.
    """
    lo, hi = model.speed_min_radps**2, model.speed_max_radps**2
    u1 = min(max(u[0], lo), hi)
    u2 = min(max(u[1], lo), hi)
    u3, u4 = float(u[2]), max(float(u[3]), 1e-12 * hi)
    tilt = min(max(math.atan2(u3, u4), -model.tilt_max_rad), model.tilt_max_rad)
    w3sq = min(max(math.hypot(u3, u4), lo), hi)
    omega = np.array([math.sqrt(u1), math.sqrt(u2), math.sqrt(w3sq)])
    return omega, tilt, u_from_actuators(omega, tilt)


def _affine_u(tau: np.ndarray, model: MixerModel) -> tuple[np.ndarray, np.ndarray]:
    """``u(F) = a + c F`` for fixed torques: returns ``(a, c)``."""
    a = phi_inverse(np.array([tau[0], tau[1], tau[2], 0.0]), model)
    c = phi_inverse(np.array([0.0, 0.0, 0.0, 1.0 / model.mass_kg]), model)
    return a, c


def _force_intervals(tau: np.ndarray, model: MixerModel, force_cap: float = math.inf) -> list[tuple[float, float]]:
    """Collective thrusts (N) up to ``force_cap`` for which the torques ``tau`` can be met within all
    limits: a list of at most two disjoint closed intervals (empty when none)."""
    a, c = _affine_u(tau, model)
    lo_sq, hi_sq = model.speed_min_radps**2, model.speed_max_radps**2
    t = math.tan(model.tilt_max_rad)
    f_lo, f_hi = -math.inf, force_cap

    def bound(a_i: float, c_i: float, lo: float, hi: float) -> None:
        # lo <= a_i + c_i F <= hi
        nonlocal f_lo, f_hi
        if c_i == 0.0:
            if not lo <= a_i <= hi:
                f_lo, f_hi = math.inf, -math.inf
            return
        x1, x2 = (lo - a_i) / c_i, (hi - a_i) / c_i
        f_lo, f_hi = max(f_lo, min(x1, x2)), min(f_hi, max(x1, x2))

    bound(a[0], c[0], lo_sq, hi_sq)
    bound(a[1], c[1], lo_sq, hi_sq)
    # u4 > 0 and |u3| <= tan(tilt_max) u4 (the tilt limit)
    bound(a[3], c[3], 0.0, math.inf)
    bound(a[2] - t * a[3], c[2] - t * c[3], -math.inf, 0.0)
    bound(-a[2] - t * a[3], -c[2] - t * c[3], -math.inf, 0.0)
    # omega3^2 = |(u3, u4)| in [lo, hi]: q(F) = |(u3, u4)|^2 is a convex quadratic in F
    qa = c[2] ** 2 + c[3] ** 2
    qb = 2.0 * (a[2] * c[2] + a[3] * c[3])
    q0 = a[2] ** 2 + a[3] ** 2

    def roots(radius_sq: float) -> tuple[float, float] | None:
        disc = qb * qb - 4.0 * qa * (q0 - radius_sq * radius_sq)
        if disc < 0.0:
            return None
        r = math.sqrt(disc)
        return (-qb - r) / (2.0 * qa), (-qb + r) / (2.0 * qa)

    outer = roots(hi_sq)
    if outer is None:
        return []
    f_lo, f_hi = max(f_lo, outer[0]), min(f_hi, outer[1])
    if f_lo > f_hi:
        return []
    inner = roots(lo_sq)  # omega3 >= omega_min excludes the open interval between these roots
    if inner is None:
        return [(f_lo, f_hi)]
    return [(lo, hi) for lo, hi in ((f_lo, min(f_hi, inner[0])), (max(f_lo, inner[1]), f_hi)) if lo <= hi]


def _nearest(force: float, intervals: list[tuple[float, float]]) -> float:
    """The point of the union of ``intervals`` nearest to ``force``."""
    return min((min(max(force, lo), hi) for lo, hi in intervals), key=lambda f: abs(f - force))


def _largest_feasible_scale(tau_of_scale, model: MixerModel, force_cap: float) -> float | None:
    """Largest ``s`` in [0, 1] with admissible collectives for ``tau_of_scale(s)`` (bisection)."""
    if not _force_intervals(tau_of_scale(0.0), model, force_cap):
        return None
    lo, hi = 0.0, 1.0
    for _ in range(_BISECTION_STEPS):
        mid = 0.5 * (lo + hi)
        if _force_intervals(tau_of_scale(mid), model, force_cap):
            lo = mid
        else:
            hi = mid
    return lo


def _feasible(u: np.ndarray, model: MixerModel) -> bool:
    """Whether ``u`` is inside every actuator limit (then allocation is the plain inverse)."""
    lo, hi = model.speed_min_radps**2, model.speed_max_radps**2
    u1, u2, u3, u4 = float(u[0]), float(u[1]), float(u[2]), float(u[3])
    w3sq = math.hypot(u3, u4)
    return (
        lo <= u1 <= hi
        and lo <= u2 <= hi
        and u4 > 0.0
        and abs(u3) <= math.tan(model.tilt_max_rad) * u4
        and lo <= w3sq <= hi
    )


def allocate(
    wrench_desired: np.ndarray,
    model: MixerModel,
    priority: Literal["attitude", "elementwise"] = "attitude",
    collective_boost: float = 2.0,
) -> Allocation:
    """Rotor speeds and tilt that best realise ``[tau_roll, tau_pitch, tau_yaw, F]``.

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
    tau = np.asarray(wrench_desired[:3], dtype=float)
    force = float(wrench_desired[3])
    yaw_scale = rp_scale = 1.0
    if not collective_boost >= 1.0:
        raise ValueError(f"collective_boost must be >= 1, got {collective_boost!r}")
    if priority == "attitude" and _feasible(
        phi_inverse(np.array([tau[0], tau[1], tau[2], force / model.mass_kg]), model), model
    ):
        priority = "elementwise"  # nothing to give up: the plain inverse is inside every limit
    if priority == "attitude":
        # idle thrust (every rotor at its minimum speed) keeps torques possible for demands <= 0
        idle = 3.0 * model.thrust_coeff_Ns2prad2 * model.speed_min_radps**2
        cap = math.inf if math.isinf(collective_boost) else collective_boost * max(force, idle)
        intervals = _force_intervals(tau, model, cap)
        if not intervals:
            s = _largest_feasible_scale(lambda k: np.array([tau[0], tau[1], k * tau[2]]), model, cap)
            if s is not None:
                yaw_scale = s
            else:
                yaw_scale = 0.0
                s = _largest_feasible_scale(lambda k: np.array([k * tau[0], k * tau[1], 0.0]), model, cap)
                rp_scale = 0.0 if s is None else s
            tau = np.array([rp_scale * tau[0], rp_scale * tau[1], yaw_scale * tau[2]])
            intervals = _force_intervals(tau, model, cap)
        if intervals:
            force = _nearest(force, intervals)
    elif priority != "elementwise":
        raise ValueError(f"priority must be 'attitude' or 'elementwise', got {priority!r}")
    u = phi_inverse(np.array([tau[0], tau[1], tau[2], force / model.mass_kg]), model)
    omega, tilt, u_applied = actuators_from_u(u, model)
    applied = phi_matrix(model) @ u_applied
    applied[3] *= model.mass_kg
    desired = np.asarray(wrench_desired, dtype=float)
    saturated = not np.allclose(applied, desired, rtol=1e-9, atol=1e-12 * (1.0 + np.abs(desired).max()))
    return Allocation(
        omega_radps=omega,
        tilt_rad=tilt,
        u_applied=u_applied,
        wrench_applied=applied,
        saturated=saturated,
        yaw_scale=yaw_scale,
        roll_pitch_scale=rp_scale,
    )
