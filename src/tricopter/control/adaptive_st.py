"""Adaptive super-twisting sliding-mode controller of Jin & Xian (2017), corrected reading.

Implements spec §3-§4 (``docs`` of the shared corrected reading, ``jin2017-spec.md``):

* tracking error ``e = eta - eta_d`` of ``eta = [roll, pitch, yaw, altitude]`` and sliding
  variable ``s = e_dot + Lambda e``, with ``eta_dot = [Psi^{-1} w_meas, h_dot_meas]``;
* commanded acceleration ``a = -K1 |s|^1/2 sgn s - K2 s + v - Pi + eta_d_ddot - Lambda e_dot``
  with the integral state ``v_dot = -K3 sgn s - K4 s`` (a controller state, ``v(0) = 0``);
* ``w = q^{-1} a`` and ``u = Phi(b_hat, r_hat)^{-1} w`` (eq. 17), then the actuator inverse and
  the limits of spec §2.5, which give the APPLIED input ``u^a``;
* adaptive laws ``b_hat_dot = Proj(mu / Gamma1)``, ``r_hat_dot = nu / Gamma2`` with
  ``mu = L^T G``, ``nu = R^T G``, ``L = q Phi_b u^a``, ``R = q Phi_r u^a`` and the gradient
  ``G_i = W_i N_i / (2 max(|s_i|^1/2, sigma))`` (§4.3-§4.5), in the order of operations of §4.6.

Everything is evaluated at the MEASURED state with the NOMINAL mass, inertia and arms; the
controller never sees the true b, c, the disturbances, the lags or the unmodelled tail effects.

Units. The interface is SI. Internally the motor speed unit is krad/s, in which the paper's
``Gamma1``, ``Gamma2`` and ``b`` bounds are defined: ``b`` in N/(krad/s)², ``r = c b`` in
N m/(krad/s)², ``u`` in (krad/s)².

Gain readings (spec §5.1). ``"torque"`` (default): the printed attitude gains are torques per unit
of ``s``, so the acceleration-level gains are ``K_i / j_i`` for roll, pitch and yaw (altitude as
printed), and the Lyapunov weights are ``W = diag(j1², j2², j3², 1)``. ``"literal"``: the gains
as printed at acceleration level with ``W = I``; it does not reproduce the paper (kept so a user
can see it fail).

Safeguards of spec §4.6, all off by default: projection of ``r_hat`` to ``[r_min, r_max]``,
freezing the adaptation while a limit is active, and a dead-zone on ``|s_i|``.

The per-sample math is one compiled :func:`update` on an :data:`ADAPTIVE_ST_PARAMS` record and an
:data:`ADAPTIVE_ST_STATE` record (the pattern of :mod:`tricopter.control.cascaded_pid`);
:class:`AdaptiveSuperTwisting` builds them from a nominal vehicle and :class:`AdaptiveSTGains`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numba as nb
import numpy as np

from .._schema import TableReader
from ..allocation import (
    MIXER,
    MixerModel,
    actuators_core,
    allocate_core,
    phi_b_apply_core,
    phi_inverse_core,
    phi_r_apply_core,
)
from ..errors import ParameterError
from ..params import VehicleParams, new_record
from ..references.setpoint import N_ETA
from ..rotation import euler_rate_matrix_core, euler_rate_matrix_dot_core, euler_rates_core, wrap_angle_core
from ..units import RADPS_PER_KRADPS
from .base import CompiledController, KindKernels
from .kinds import POSITIVE, ControllerKind, Tunable, read_gains

__all__ = [
    "ADAPTIVE_ST_KIND",
    "ADAPTIVE_ST_PARAMS",
    "ADAPTIVE_ST_STATE",
    "FREE_FLIGHT",
    "AdaptiveSTGains",
    "AdaptiveSuperTwisting",
    "adaptation_gradient",
    "initial_estimates",
    "lyapunov_v0",
    "reset",
    "smooth_projection",
    "update",
]

_U_PER_U_SI = 1.0 / RADPS_PER_KRADPS**2  # (krad/s)^2 per (rad/s)^2
_MIN_TILT_COMPENSATION = 0.3
_COLLECTIVE_BOOST = 2.0  # allocate's default


@dataclass(frozen=True)
class AdaptiveSTGains:
    """Gains and options of :class:`AdaptiveSuperTwisting`, in the paper's units (spec §5.1).

    Attributes
    ----------
    k1, k2, k3, k4 : tuple of 4 float
        Super-twisting gains per channel (roll, pitch, yaw, altitude), as printed.
    lambda_ : tuple of 4 float
        Sliding-surface slopes ``Lambda`` (1/s).
    gamma1, gamma2 : float
        Adaptation gains ``Gamma1`` (for b) and ``Gamma2`` (for r).
    b_lower, b_upper, epsilon : float
        Projection bounds of ``b_hat`` (N/(krad/s)²) and the projection's boundary layer.
    b_hat0, r_hat0 : float
        Initial estimates (N/(krad/s)², N m/(krad/s)²), with ``initial_estimates = "gains"``.
    initial_estimates : {"gains", "model"}
        ``"gains"`` (the paper design: ``b_hat0 = 0.6``, 25 % below the truth, ``r_hat0 = 0``) or
        ``"model"`` (the free-flight design): the nominal model's own ``b`` and ``r = c b``, so
        that the adaptation starts where the model is and does not climb a metre while it learns.
    sigma : float
        Regularisation of ``|s|^1/2`` in the gradient's denominator (spec §4.6).
    gain_reading : {"torque", "literal"}
    gradient : {"regularized", "paper"}
        ``"paper"`` uses ``G_i = W_i N_i`` (the paper's eq. 22, a positive rescaling).
    project_r : bool
        Safeguard: keep ``r_hat`` in ``[r_min, r_max]`` with the same smooth projection.
    r_min, r_max : float
    freeze_on_saturation : bool
        Safeguard: no adaptation while the applied input differs from the demanded one.
    dead_zone : float
        Safeguard: no adaptation from channels with ``|s_i|`` below this (0 = off).
    priority : {"elementwise", "attitude"}
        Mixer limits: the element-wise clamping of spec §2.5 (default) or the package's
        attitude-first allocation.
    """

    k1: tuple[float, float, float, float] = (0.13, 0.38, 0.07, 0.5)
    k2: tuple[float, float, float, float] = (0.05, 0.08, 0.06, 0.4)
    k3: tuple[float, float, float, float] = (0.012, 0.01, 0.013, 0.3)
    k4: tuple[float, float, float, float] = (0.09, 0.06, 0.07, 0.15)
    lambda_: tuple[float, float, float, float] = (5.5, 6.0, 6.5, 1.0)
    gamma1: float = 600.0
    gamma2: float = 1200.0
    b_lower: float = 0.2
    b_upper: float = 1.0
    epsilon: float = 0.05
    b_hat0: float = 0.6
    r_hat0: float = 0.0
    sigma: float = 0.05
    gain_reading: Literal["torque", "literal"] = "torque"
    gradient: Literal["regularized", "paper"] = "regularized"
    project_r: bool = False
    r_min: float = 0.0
    r_max: float = 0.05
    freeze_on_saturation: bool = False
    dead_zone: float = 0.0
    priority: Literal["elementwise", "attitude"] = "elementwise"
    initial_estimates: Literal["gains", "model"] = "gains"


FREE_FLIGHT = AdaptiveSTGains(initial_estimates="model")
"""The free-flight design: the paper's gains, the adaptation started from the nominal model."""


ADAPTIVE_ST_PARAMS = np.dtype(
    [
        # the nominal geometry, mass and actuator limits; its b and r are unused (the estimates mix)
        ("mixer", MIXER),
        ("J_kgm2", "f8", (3, 3)),  # nominal
        ("J_inv_per_kgm2", "f8", (3, 3)),
        ("gravity_mps2", "f8"),
        # acceleration-level super-twisting gains per channel (roll, pitch, yaw, altitude)
        ("k1", "f8", (4,)),
        ("k2", "f8", (4,)),
        ("k3", "f8", (4,)),
        ("k4", "f8", (4,)),
        ("lambda_per_s", "f8", (4,)),  # sliding-surface slopes Lambda
        ("lyapunov_weights", "f8", (4,)),  # W
        ("dt_s", "f8"),
        ("u_per_u_si", "f8"),  # (krad/s)^2 per (rad/s)^2
        ("gamma1", "f8"),
        ("gamma2", "f8"),
        ("b_lower_N_per_kradps2", "f8"),
        ("b_upper_N_per_kradps2", "f8"),
        ("epsilon", "f8"),  # the projection's boundary layer
        ("sigma", "f8"),  # regularisation of |s|^1/2 in the gradient
        ("gradient_paper", "?"),  # G_i = W_i N_i (the paper's eq. 22)
        ("project_r", "?"),
        ("r_min_Nm_per_kradps2", "f8"),
        ("r_max_Nm_per_kradps2", "f8"),
        ("freeze_on_saturation", "?"),
        ("dead_zone", "f8"),  # 0: off
        ("attitude_priority", "?"),  # priority = "attitude" (else the element-wise limits)
        ("b_hat0_N_per_kradps2", "f8"),
        ("r_hat0_Nm_per_kradps2", "f8"),
    ],
    align=True,
)
ADAPTIVE_ST_STATE = np.dtype(
    [
        ("v", "f8", (4,)),  # super-twisting integral state
        ("b_hat_N_per_kradps2", "f8"),
        ("r_hat_Nm_per_kradps2", "f8"),
    ],
    align=True,
)

SIG_S = 0
SIG_V = 4
SIG_B_HAT = 8
SIG_R_HAT = 9
SIG_SATURATED = 10


@nb.njit(cache=True, error_model="numpy")
def smooth_projection(y, b_hat, lower, upper, epsilon):
    """The smooth projection of spec §4.5 applied to the raw rate ``y = mu / Gamma1``.

    Keeps ``b_hat`` in ``[lower - epsilon, upper + epsilon]`` for any sequence of ``y`` when
    integrated with steps small enough that one step cannot cross the boundary layer.
    """
    if b_hat < lower and y <= 0.0:
        return max(0.0, 1.0 - (lower - b_hat) / epsilon) * y
    if b_hat > upper and y > 0.0:
        return max(0.0, 1.0 - (b_hat - upper) / epsilon) * y
    return y


def lyapunov_v0(s: np.ndarray, v: np.ndarray, k1, k2, k3, k4) -> np.ndarray:
    """Per-channel ``V0i = 2 k3 |s| + k4 s² + v²/2 + (k1 |s|^1/2 sgn s + k2 s - v)²/2`` (spec §4.1)
    (an analysis quantity: the controller uses its derivative, :func:`adaptation_gradient`)."""
    s = np.asarray(s, dtype=float)
    w = k1 * np.sqrt(np.abs(s)) * np.sign(s) + k2 * s - v
    return 2.0 * k3 * np.abs(s) + k4 * s * s + 0.5 * v * v + 0.5 * w * w


@nb.njit(cache=True, error_model="numpy", inline="always")
def _sign(x):
    """``np.sign`` of a float (0 for ±0, NaN for NaN)."""
    if x > 0.0:
        return 1.0
    if x < 0.0:
        return -1.0
    if x == 0.0:
        return 0.0
    return x


@nb.njit(cache=True, error_model="numpy", inline="always")
def _mat3_vec(m, x0, x1, x2):
    """``M @ x`` of a 3x3 matrix ``m``."""
    return (
        m[0, 0] * x0 + m[0, 1] * x1 + m[0, 2] * x2,
        m[1, 0] * x0 + m[1, 1] * x1 + m[1, 2] * x2,
        m[2, 0] * x0 + m[2, 1] * x1 + m[2, 2] * x2,
    )


@nb.njit(cache=True, error_model="numpy", inline="always")
def _gradient(cp, i, s_i, sq_i, sg_i, v_i):
    """``G_i`` of channel ``i`` (spec §4.3-§4.6), the dead-zone included: ``W_i N_i / (2 max(|s_i|^1/2,
    sigma))`` (``W_i N_i`` with ``gradient_paper``), ``N_i = 2 |s_i|^1/2 dV0_i/ds_i``."""
    k1, k2, k3, k4 = cp.k1[i], cp.k2[i], cp.k3[i], cp.k4[i]
    n = (
        (4.0 * k3 + k1 * k1) * sq_i * sg_i
        + 3.0 * k1 * k2 * s_i
        + 2.0 * (2.0 * k4 + k2 * k2) * (sq_i * sq_i * sq_i) * sg_i
    )
    n -= (2.0 * k2 * sq_i + k1) * v_i
    if cp.gradient_paper:
        grad = cp.lyapunov_weights[i] * n
    else:
        grad = cp.lyapunov_weights[i] * n / (2.0 * max(sq_i, cp.sigma))  # max(nan, sigma) is nan, as np.maximum
    if cp.dead_zone > 0.0 and abs(s_i) < cp.dead_zone:
        grad = 0.0
    return grad


@nb.njit(cache=True, error_model="numpy")
def update(t_s, y, ref, cp, cs, u, sig):
    """One sample (spec §4.6): the command from ``(s_k, v_k, b_hat_k, r_hat_k)`` into ``u`` (4), the
    signals ``[s (4), v (4), b_hat, r_hat, saturated]`` (the values that produced this command) into
    ``sig``; then the adaptive laws and ``v`` advance ``cs``.

    Parameters
    ----------
    t_s : float
        Time (s); unused.
    y, ref : numpy.ndarray, shape (12,)
        Measurement (MEAS layout) and reference (REF layout).
    cp, cs : numpy.record
        :data:`ADAPTIVE_ST_PARAMS` and :data:`ADAPTIVE_ST_STATE`.
    u, sig : numpy.ndarray
    """
    phi, theta = y[0], y[1]
    wx, wy, wz = y[3], y[4], y[5]
    er0, er1, er2 = euler_rates_core(phi, theta, wx, wy, wz)

    # step 2: e, e_dot, s, Pi
    lam = cp.lambda_per_s
    e0 = phi - ref[0]
    e1 = theta - ref[1]
    e2 = wrap_angle_core(y[2] - ref[2])
    e3 = y[8] - ref[3]
    ed0 = er0 - ref[4]
    ed1 = er1 - ref[5]
    ed2 = er2 - ref[6]
    ed3 = y[11] - ref[7]
    s0 = ed0 + lam[0] * e0
    s1 = ed1 + lam[1] * e1
    s2 = ed2 + lam[2] * e2
    s3 = ed3 + lam[3] * e3
    # Pi = -Psi^-1 (J^-1 (w x J w) + Psi_dot eta_dot) for the attitude, -g for the altitude
    hx, hy, hz = _mat3_vec(cp.J_kgm2, wx, wy, wz)
    gx, gy, gz = _mat3_vec(cp.J_inv_per_kgm2, wy * hz - wz * hy, wz * hx - wx * hz, wx * hy - wy * hx)
    _, _, pd02, _, pd11, pd12, _, pd21, pd22 = euler_rate_matrix_dot_core(phi, theta, er0, er1)
    d0 = gx + pd02 * er2
    d1 = gy + pd11 * er1 + pd12 * er2
    d2 = gz + pd21 * er1 + pd22 * er2
    pi0, pi1, pi2 = euler_rates_core(phi, theta, d0, d1, d2)
    pi0, pi1, pi2 = -pi0, -pi1, -pi2
    pi3 = -cp.gravity_mps2

    # step 3: a, w = q^-1 a
    sq0, sq1, sq2, sq3 = math.sqrt(abs(s0)), math.sqrt(abs(s1)), math.sqrt(abs(s2)), math.sqrt(abs(s3))
    sg0, sg1, sg2, sg3 = _sign(s0), _sign(s1), _sign(s2), _sign(s3)
    v = cs.v
    v0, v1, v2, v3 = v[0], v[1], v[2], v[3]
    k1, k2 = cp.k1, cp.k2
    a0 = -k1[0] * sq0 * sg0 - k2[0] * s0 + v0 - pi0 + ref[8] - lam[0] * ed0
    a1 = -k1[1] * sq1 * sg1 - k2[1] * s1 + v1 - pi1 + ref[9] - lam[1] * ed1
    a2 = -k1[2] * sq2 * sg2 - k2[2] * s2 + v2 - pi2 + ref[10] - lam[2] * ed2
    a3 = -k1[3] * sq3 * sg3 - k2[3] * s3 + v3 - pi3 + ref[11] - lam[3] * ed3
    cc = max(math.cos(phi) * math.cos(theta), _MIN_TILT_COMPENSATION)  # q4, floored
    _, _, p02, _, p11, p12, _, p21, p22 = euler_rate_matrix_core(phi, theta)  # Psi
    w0, w1, w2 = _mat3_vec(cp.J_kgm2, a0 + p02 * a2, p11 * a1 + p12 * a2, p21 * a1 + p22 * a2)
    w3 = a3 / cc
    b_hat, r_hat = cs.b_hat_N_per_kradps2, cs.r_hat_Nm_per_kradps2
    conv = cp.u_per_u_si
    b_si, r_si = b_hat * conv, r_hat * conv
    mixer = cp.mixer

    # step 4: actuator commands and limits -> applied u^a
    if cp.attitude_priority:
        res = allocate_core(w0, w1, w2, mixer.mass_kg * w3, b_si, r_si, mixer, True, _COLLECTIVE_BOOST)
        o1, o2, o3, tilt = res[0], res[1], res[2], res[3]
        ua0, ua1, ua2, ua3 = res[4], res[5], res[6], res[7]
        saturated = res[12]
    else:
        q0, q1, q2, q3 = phi_inverse_core(w0, w1, w2, w3, b_si, r_si, mixer)
        o1, o2, o3, tilt, ua0, ua1, ua2, ua3 = actuators_core(q0, q1, q2, q3, mixer)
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
    g0 = _gradient(cp, 0, s0, sq0, sg0, v0)
    g1 = _gradient(cp, 1, s1, sq1, sg1, v1)
    g2 = _gradient(cp, 2, s2, sq2, sg2, v2)
    g3 = _gradient(cp, 3, s3, sq3, sg3, v3)
    # regressors L = q Phi_b u^a and R = q Phi_r u^a, q = blkdiag(Psi^-1 J^-1, cc)
    b0, b1, b2, b3 = phi_b_apply_core(ua0, ua1, ua2, ua3, mixer)
    c0, c1, c2, c3 = phi_r_apply_core(ua0, ua1, ua2, ua3)
    x0, x1, x2 = _mat3_vec(cp.J_inv_per_kgm2, b0, b1, b2)
    l0, l1, l2 = euler_rates_core(phi, theta, x0, x1, x2)
    l3 = cc * b3
    x0, x1, x2 = _mat3_vec(cp.J_inv_per_kgm2, c0, c1, c2)
    r0, r1, r2 = euler_rates_core(phi, theta, x0, x1, x2)
    r3 = cc * c3
    mu = l0 * g0 + l1 * g1 + l2 * g2 + l3 * g3
    nu = r0 * g0 + r1 * g1 + r2 * g2 + r3 * g3

    # the values that produced this sample's command
    sig[SIG_S] = s0
    sig[SIG_S + 1] = s1
    sig[SIG_S + 2] = s2
    sig[SIG_S + 3] = s3
    sig[SIG_V] = v0
    sig[SIG_V + 1] = v1
    sig[SIG_V + 2] = v2
    sig[SIG_V + 3] = v3
    sig[SIG_B_HAT] = b_hat
    sig[SIG_R_HAT] = r_hat
    sig[SIG_SATURATED] = 1.0 if saturated else 0.0

    # step 6: updates
    dt = cp.dt_s
    if not (cp.freeze_on_saturation and saturated):
        eps = cp.epsilon
        cs.b_hat_N_per_kradps2 = b_hat + dt * smooth_projection(
            mu / cp.gamma1, b_hat, cp.b_lower_N_per_kradps2, cp.b_upper_N_per_kradps2, eps
        )
        r_rate = nu / cp.gamma2
        if cp.project_r:
            r_min, r_max = cp.r_min_Nm_per_kradps2, cp.r_max_Nm_per_kradps2
            r_rate = smooth_projection(r_rate, r_hat, r_min, r_max, eps * (r_max - r_min))
        cs.r_hat_Nm_per_kradps2 = r_hat + dt * r_rate
    k3, k4 = cp.k3, cp.k4
    v[0] = v0 + dt * (-k3[0] * sg0 - k4[0] * s0)
    v[1] = v1 + dt * (-k3[1] * sg1 - k4[1] * s1)
    v[2] = v2 + dt * (-k3[2] * sg2 - k4[2] * s2)
    v[3] = v3 + dt * (-k3[3] * sg3 - k4[3] * s3)

    u[0] = o1
    u[1] = o2
    u[2] = o3
    u[3] = tilt


@nb.njit(cache=True)
def reset(cp, cs):
    """``v = 0`` and the initial estimates ``b_hat(0)``, ``r_hat(0)``."""
    for i in range(4):
        cs.v[i] = 0.0
    cs.b_hat_N_per_kradps2 = cp.b_hat0_N_per_kradps2
    cs.r_hat_Nm_per_kradps2 = cp.r_hat0_Nm_per_kradps2


@nb.njit(cache=True)
def _gradients(cp, s, v, out):
    for i in range(4):
        sq = math.sqrt(abs(s[i]))
        out[i] = _gradient(cp, i, s[i], sq, _sign(s[i]), v[i])


def adaptation_gradient(params: np.record, s: np.ndarray, v: np.ndarray) -> np.ndarray:
    """The gradient ``G`` (4) the adaptive laws use at the sliding variables ``s`` and the integral
    states ``v`` (the compiled update's own, for tests and analysis; ``params`` an
    :data:`ADAPTIVE_ST_PARAMS` record, e.g. :attr:`AdaptiveSuperTwisting.params`)."""
    out = np.empty(N_ETA)
    _gradients(params, np.ascontiguousarray(s, dtype=float), np.ascontiguousarray(v, dtype=float), out)
    return out


class AdaptiveSuperTwisting(CompiledController):
    """The Jin & Xian controller (``kind = "adaptive_st"``).

    Parameters
    ----------
    model : VehicleParams
        The controller's nominal vehicle: mass, inertia, arms, gravity and actuator limits are
        used; its b and c are NOT (they are estimated).
    gains : AdaptiveSTGains
    rate_hz : float
    """

    kernels = KindKernels(update, reset)
    signal_names: tuple[str, ...] = (
        *(f"s{i + 1}" for i in range(N_ETA)),
        *(f"v{i + 1}" for i in range(N_ETA)),
        "b_hat_N_per_kradps2",
        "r_hat_Nm_per_kradps2",
        "saturated",
    )

    def __init__(self, model: VehicleParams, gains: AdaptiveSTGains, rate_hz: float):
        if gains.gain_reading not in ("torque", "literal"):
            raise ValueError(f"gain_reading must be 'torque' or 'literal', got {gains.gain_reading!r}")
        if gains.gradient not in ("regularized", "paper"):
            raise ValueError(f"gradient must be 'regularized' or 'paper', got {gains.gradient!r}")
        if gains.priority not in ("elementwise", "attitude"):
            raise ValueError(f"priority must be 'elementwise' or 'attitude', got {gains.priority!r}")
        self.model = model
        self.gains = gains
        self.rate_hz = float(rate_hz)
        self.dt_s = 1.0 / self.rate_hz
        g = gains
        j = np.diag(model.J).copy()
        scale = np.ones(N_ETA)
        if g.gain_reading == "torque":
            scale[:3] = 1.0 / j
            weights = np.array([j[0] ** 2, j[1] ** 2, j[2] ** 2, 1.0])
        else:
            weights = np.ones(N_ETA)
        self.mixer = MixerModel.from_vehicle(model, 0.0, 0.0)
        p = new_record(ADAPTIVE_ST_PARAMS)
        p.mixer = self.mixer.record
        p.J_kgm2[:] = model.J
        p.J_inv_per_kgm2[:] = model.J_inv
        p.gravity_mps2 = model.gravity_mps2
        p.k1[:] = np.asarray(g.k1) * scale  # acceleration-level gains
        p.k2[:] = np.asarray(g.k2) * scale
        p.k3[:] = np.asarray(g.k3) * scale
        p.k4[:] = np.asarray(g.k4) * scale
        p.lambda_per_s[:] = g.lambda_
        p.lyapunov_weights[:] = weights
        p.dt_s = self.dt_s
        p.u_per_u_si = _U_PER_U_SI
        p.gamma1, p.gamma2 = g.gamma1, g.gamma2
        p.b_lower_N_per_kradps2, p.b_upper_N_per_kradps2 = g.b_lower, g.b_upper
        p.epsilon, p.sigma = g.epsilon, g.sigma
        p.gradient_paper = g.gradient == "paper"
        p.project_r = bool(g.project_r)
        p.r_min_Nm_per_kradps2, p.r_max_Nm_per_kradps2 = g.r_min, g.r_max
        p.freeze_on_saturation = bool(g.freeze_on_saturation)
        p.dead_zone = g.dead_zone
        p.attitude_priority = g.priority == "attitude"
        b_hat0, r_hat0 = initial_estimates(model, g)
        p.b_hat0_N_per_kradps2, p.r_hat0_Nm_per_kradps2 = b_hat0, r_hat0
        self.params = p
        self.state = new_record(ADAPTIVE_ST_STATE)
        self._init_buffers()
        self.reset()

    # the acceleration-level gains, the slopes and the Lyapunov weights (copies of the record's)
    k1 = property(lambda self: self.params.k1.copy(), doc="Acceleration-level ``k1`` (4).")
    k2 = property(lambda self: self.params.k2.copy(), doc="Acceleration-level ``k2`` (4).")
    k3 = property(lambda self: self.params.k3.copy(), doc="Acceleration-level ``k3`` (4).")
    k4 = property(lambda self: self.params.k4.copy(), doc="Acceleration-level ``k4`` (4).")
    lam = property(lambda self: self.params.lambda_per_s.copy(), doc="Sliding-surface slopes ``Lambda`` (4).")
    weights = property(lambda self: self.params.lyapunov_weights.copy(), doc="Lyapunov weights ``W`` (4).")

    @property
    def v(self) -> np.ndarray:
        """The super-twisting integral state now (4)."""
        return self.state.v.copy()

    @property
    def b_hat(self) -> float:
        """The estimate of ``b`` now (N/(krad/s)²)."""
        return float(self.state.b_hat_N_per_kradps2)

    @property
    def r_hat(self) -> float:
        """The estimate of ``r = c b`` now (N m/(krad/s)²)."""
        return float(self.state.r_hat_Nm_per_kradps2)

    def reset(self, rng: np.random.Generator | None = None) -> None:
        """Initial estimates and ``v = 0`` (deterministic; ``rng`` is unused); the signals before any
        update are ``s = v = 0`` and the initial estimates."""
        super().reset(rng)
        self._sig[SIG_B_HAT] = self.b_hat
        self._sig[SIG_R_HAT] = self.r_hat

    def lyapunov(self, b_true: float, r_true: float) -> float:
        """``V`` of spec §4.1 at the last sample's ``s_k``, ``v_k`` and estimates, for given true
        ``b``, ``r`` in krad units (only a test or an analysis knows them)."""
        g = self.gains
        sig = self._sig
        s, v = sig[SIG_S : SIG_S + N_ETA], sig[SIG_V : SIG_V + N_ETA]
        b_hat, r_hat = sig[SIG_B_HAT], sig[SIG_R_HAT]
        v0 = lyapunov_v0(s, v, self.k1, self.k2, self.k3, self.k4)
        return float(
            self.weights @ v0 + 0.5 * g.gamma1 * (b_true - b_hat) ** 2 + 0.5 * g.gamma2 * (r_true - r_hat) ** 2
        )


def initial_estimates(model: VehicleParams, gains: AdaptiveSTGains) -> tuple[float, float]:
    """``(b_hat0, r_hat0)`` in N/(krad/s)² and N m/(krad/s)²: the gains' or the nominal model's
    (``initial_estimates``).

    Raises
    ------
    ParameterError
        The model's ``b`` outside the projection's ``[b_lower - epsilon, b_upper + epsilon]``.
    """
    if gains.initial_estimates == "gains":
        return gains.b_hat0, gains.r_hat0
    b = model.rotor.thrust_coeff_Ns2prad2 / _U_PER_U_SI
    lo, hi = gains.b_lower - gains.epsilon, gains.b_upper + gains.epsilon
    if not lo <= b <= hi:
        raise ParameterError(
            f"adaptive_st: initial_estimates = 'model' starts b_hat at the model's b = {b:.4g} N/(krad/s)^2, outside "
            f"the projection's [b_lower - epsilon, b_upper + epsilon] = [{lo:g}, {hi:g}]: set controller.gains.b_lower "
            "and b_upper around the model's b"
        )
    return b, model.rotor.reaction_coeff_m * b


_OPTIONS = {
    "gain_reading": ("torque", "literal"),
    "gradient": ("regularized", "paper"),
    "priority": ("elementwise", "attitude"),
    "initial_estimates": ("gains", "model"),
}


def _read(reader: TableReader, defaults: AdaptiveSTGains | None = None) -> AdaptiveSTGains | None:
    defaults = AdaptiveSTGains() if defaults is None else defaults
    gains = reader.table("gains")
    # enumerated options are strings; read them before the numeric fields
    options = {k: gains.string(k, getattr(defaults, k), choices=choices) for k, choices in _OPTIONS.items()}
    numeric = {k: v for k, v in gains.data.items() if k not in _OPTIONS}
    sub = TableReader(numeric, gains.path, gains.issues)
    out = read_gains(sub, _NumericGains, defaults)  # checks types, ranges and unknown keys of the rest
    for key in numeric:
        gains.raw(key)
    gains.finish()
    if out is None or None in options.values():
        return None
    fields = {f: getattr(out, f) for f in _NumericGains.__dataclass_fields__}
    result = AdaptiveSTGains(**options, **fields)
    issues = []
    if not result.b_lower - result.epsilon > 0.0:
        issues.append("b_lower - epsilon must be > 0 (the projection keeps b_hat >= b_lower - epsilon)")
    if not result.b_lower < result.b_upper:
        issues.append(f"b_upper must be > b_lower = {result.b_lower:g}, got {result.b_upper:g}")
    if not result.b_lower - result.epsilon <= result.b_hat0 <= result.b_upper + result.epsilon:
        issues.append(
            f"b_hat0 must be in [b_lower - epsilon, b_upper + epsilon] = "
            f"[{result.b_lower - result.epsilon:g}, {result.b_upper + result.epsilon:g}], got {result.b_hat0:g}"
        )
    if not result.r_min < result.r_max:
        issues.append(f"r_max must be > r_min = {result.r_min:g}, got {result.r_max:g}")
    if result.sigma <= 0.0 and result.gradient == "regularized":
        issues.append("sigma must be > 0 with gradient = 'regularized'")
    for text in issues:
        gains.add_issue(None, text)
    return None if issues else result


@dataclass(frozen=True)
class _NumericGains:
    k1: tuple[float, float, float, float] = field(default=AdaptiveSTGains.k1, metadata=POSITIVE)
    k2: tuple[float, float, float, float] = field(default=AdaptiveSTGains.k2, metadata=POSITIVE)
    k3: tuple[float, float, float, float] = field(default=AdaptiveSTGains.k3, metadata=POSITIVE)
    k4: tuple[float, float, float, float] = field(default=AdaptiveSTGains.k4, metadata=POSITIVE)
    lambda_: tuple[float, float, float, float] = field(default=AdaptiveSTGains.lambda_, metadata=POSITIVE)
    gamma1: float = field(default=AdaptiveSTGains.gamma1, metadata=POSITIVE)
    gamma2: float = field(default=AdaptiveSTGains.gamma2, metadata=POSITIVE)
    b_lower: float = field(default=AdaptiveSTGains.b_lower, metadata=POSITIVE)
    b_upper: float = field(default=AdaptiveSTGains.b_upper, metadata=POSITIVE)
    epsilon: float = field(default=AdaptiveSTGains.epsilon, metadata=POSITIVE)
    b_hat0: float = field(default=AdaptiveSTGains.b_hat0, metadata=POSITIVE)
    r_hat0: float = AdaptiveSTGains.r_hat0
    sigma: float = AdaptiveSTGains.sigma
    project_r: bool = False
    r_min: float = 0.0
    r_max: float = 0.05
    freeze_on_saturation: bool = False
    dead_zone: float = 0.0


_TUNABLES = (
    Tunable("roll_pitch_lambda", ("gains", "lambda_"), (0, 1), 0.33, 3.0),
    Tunable("roll_pitch_k1", ("gains", "k1"), (0, 1), 0.2, 5.0),
    Tunable("roll_pitch_k2", ("gains", "k2"), (0, 1), 0.2, 5.0),
    Tunable("roll_pitch_k3", ("gains", "k3"), (0, 1), 0.2, 5.0),
    Tunable("yaw_lambda", ("gains", "lambda_"), (2,), 0.33, 3.0),
    Tunable("yaw_k1", ("gains", "k1"), (2,), 0.2, 5.0),
    Tunable("altitude_lambda", ("gains", "lambda_"), (3,), 0.33, 3.0),
    Tunable("gamma1", ("gains", "gamma1"), (), 0.1, 10.0),
)

# the super-twisting roll loop (-3 dB at 5.5 rad/s) lags 24 deg at 2 rad/s and 52 deg at 5: a
# position loop of 0.4 Hz (crossover 4.7 rad/s) keeps about 25 deg of phase margin, 0.8 Hz 4 deg
ADAPTIVE_ST_KIND = ControllerKind(
    name="adaptive_st",
    read=_read,
    build=lambda gains, model, rate_hz: AdaptiveSuperTwisting(model, gains, rate_hz),
    position_bandwidth_hz=0.4,
    free_flight=FREE_FLIGHT,
    free_flight_position_bandwidth_hz=0.5,
    tunables={"paper": _TUNABLES, "free_flight": _TUNABLES},
)
