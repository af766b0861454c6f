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
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from .._schema import TableReader
from ..allocation import MixerModel, actuators_from_u, allocate, phi_b_matrix, phi_inverse, phi_r_matrix
from ..params import VehicleParams
from ..references.setpoint import N_ETA, REF_ACC, REF_POS, REF_RATE
from ..rotation import euler_rate_matrix, euler_rate_matrix_dot, euler_rate_matrix_inv, wrap_angle
from ..sensors.suite import MEAS_EULER, MEAS_P_W, MEAS_V_W, MEAS_W_B
from ..state import INPUT_SIZE, U_OMEGA, U_TILT
from ..units import RADPS_PER_KRADPS
from .kinds import POSITIVE, ControllerKind, read_gains

__all__ = ["ADAPTIVE_ST_KIND", "AdaptiveSTGains", "AdaptiveSuperTwisting", "lyapunov_v0", "smooth_projection"]

_U_PER_U_SI = 1.0 / RADPS_PER_KRADPS**2  # (krad/s)^2 per (rad/s)^2
_MIN_TILT_COMPENSATION = 0.3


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
        Initial estimates (N/(krad/s)², N m/(krad/s)²).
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


def smooth_projection(y: float, b_hat: float, lower: float, upper: float, epsilon: float) -> float:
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
    """Per-channel ``V0i = 2 k3 |s| + k4 s² + v²/2 + (k1 |s|^1/2 sgn s + k2 s - v)²/2`` (spec §4.1)."""
    s = np.asarray(s, dtype=float)
    w = k1 * np.sqrt(np.abs(s)) * np.sign(s) + k2 * s - v
    return 2.0 * k3 * np.abs(s) + k4 * s * s + 0.5 * v * v + 0.5 * w * w


class AdaptiveSuperTwisting:
    """The Jin & Xian controller (``kind = "adaptive_st"``).

    Parameters
    ----------
    model : VehicleParams
        The controller's nominal vehicle: mass, inertia, arms, gravity and actuator limits are
        used; its b and c are NOT (they are estimated).
    gains : AdaptiveSTGains
    rate_hz : float
    """

    signal_names: tuple[str, ...] = (
        *(f"s{i + 1}" for i in range(N_ETA)),
        *(f"v{i + 1}" for i in range(N_ETA)),
        "b_hat_N_per_kradps2",
        "r_hat_Nm_per_kradps2",
        "saturated",
    )

    def __init__(self, model: VehicleParams, gains: AdaptiveSTGains, rate_hz: float):
        self.model = model
        self.gains = gains
        self.rate_hz = float(rate_hz)
        self.dt_s = 1.0 / self.rate_hz
        j = np.diag(model.J).copy()
        scale = np.ones(N_ETA)
        if gains.gain_reading == "torque":
            scale[:3] = 1.0 / j
            self.weights = np.array([j[0] ** 2, j[1] ** 2, j[2] ** 2, 1.0])
        elif gains.gain_reading == "literal":
            self.weights = np.ones(N_ETA)
        else:
            raise ValueError(f"gain_reading must be 'torque' or 'literal', got {gains.gain_reading!r}")
        # acceleration-level gains
        self.k1 = np.asarray(gains.k1) * scale
        self.k2 = np.asarray(gains.k2) * scale
        self.k3 = np.asarray(gains.k3) * scale
        self.k4 = np.asarray(gains.k4) * scale
        self.lam = np.asarray(gains.lambda_, dtype=float)
        self.mixer = MixerModel.from_vehicle(model, 0.0, 0.0)
        self._phi_b = phi_b_matrix(self.mixer)
        self._phi_r = phi_r_matrix()
        self.reset(np.random.default_rng(0))

    def reset(self, rng: np.random.Generator) -> None:
        """Initial estimates and ``v = 0`` (deterministic; ``rng`` is unused)."""
        self.v = np.zeros(N_ETA)
        self.b_hat = float(self.gains.b_hat0)
        self.r_hat = float(self.gains.r_hat0)
        self._log = np.concatenate([np.zeros(2 * N_ETA), [self.b_hat, self.r_hat, 0.0]])

    def update(self, t_s: float, y: np.ndarray, ref: np.ndarray) -> np.ndarray:
        g, m = self.gains, self.model
        J, J_inv = m.J, m.J_inv
        euler = y[MEAS_EULER]
        w_B = y[MEAS_W_B]
        phi, theta = float(euler[0]), float(euler[1])
        psi_inv = euler_rate_matrix_inv(euler)
        euler_rate = psi_inv @ w_B

        # step 2: e, e_dot, s, Pi
        e = np.empty(N_ETA)
        e[:3] = euler - ref[REF_POS][:3]
        e[2] = wrap_angle(e[2])
        e[3] = y[MEAS_P_W][2] - ref[REF_POS][3]
        e_dot = np.empty(N_ETA)
        e_dot[:3] = euler_rate - ref[REF_RATE][:3]
        e_dot[3] = y[MEAS_V_W][2] - ref[REF_RATE][3]
        s = e_dot + self.lam * e
        pi = np.empty(N_ETA)
        pi[:3] = -psi_inv @ (J_inv @ np.cross(w_B, J @ w_B) + euler_rate_matrix_dot(euler, euler_rate) @ euler_rate)
        pi[3] = -m.gravity_mps2

        # step 3: a, w = q^{-1} a, u = Phi_hat^{-1} w
        sq = np.sqrt(np.abs(s))
        sg = np.sign(s)
        a = -self.k1 * sq * sg - self.k2 * s + self.v - pi + ref[REF_ACC] - self.lam * e_dot
        cc = max(math.cos(phi) * math.cos(theta), _MIN_TILT_COMPENSATION)
        w = np.empty(N_ETA)
        w[:3] = J @ (euler_rate_matrix(euler) @ a[:3])
        w[3] = a[3] / cc
        mixer = self.mixer.with_coefficients(self.b_hat * _U_PER_U_SI, self.r_hat * _U_PER_U_SI)

        # step 4: actuator commands and limits -> applied u^a
        if g.priority == "attitude":
            alloc = allocate(np.array([w[0], w[1], w[2], m.mass_kg * w[3]]), mixer)
            omega, tilt, u_applied_si = alloc.omega_radps, alloc.tilt_rad, alloc.u_applied
            saturated = alloc.saturated
        else:
            u_si = phi_inverse(w, mixer)
            omega, tilt, u_applied_si = actuators_from_u(u_si, mixer)
            saturated = not np.allclose(u_applied_si, u_si, rtol=1e-9, atol=1e-9 * np.abs(u_si).max())
        ua = u_applied_si * _U_PER_U_SI

        # step 5: N, G, L, R from (s_k, v_k, u^a_k)
        k1, k2, k3, k4 = self.k1, self.k2, self.k3, self.k4
        n = (4.0 * k3 + k1 * k1) * sq * sg + 3.0 * k1 * k2 * s + 2.0 * (2.0 * k4 + k2 * k2) * sq**3 * sg
        n -= (2.0 * k2 * sq + k1) * self.v
        if g.gradient == "paper":
            grad = self.weights * n
        else:
            grad = self.weights * n / (2.0 * np.maximum(sq, g.sigma))
        if g.dead_zone > 0.0:
            grad = np.where(np.abs(s) < g.dead_zone, 0.0, grad)
        # regressors L = q Phi_b u^a and R = q Phi_r u^a with q = blkdiag(Psi^-1 J^-1, q4)
        phi_b_u = self._phi_b @ ua
        phi_r_u = self._phi_r @ ua
        big_l = np.empty(N_ETA)
        big_l[:3] = psi_inv @ (J_inv @ phi_b_u[:3])
        big_l[3] = cc * phi_b_u[3]  # the same (floored) q4 that made w[3]
        big_r = np.empty(N_ETA)
        big_r[:3] = psi_inv @ (J_inv @ phi_r_u[:3])
        big_r[3] = cc * phi_r_u[3]
        mu = float(big_l @ grad)
        nu = float(big_r @ grad)

        # the values that produced this sample's command, for the log and V
        self._log = np.concatenate([s, self.v, [self.b_hat, self.r_hat, float(saturated)]])

        # step 6: updates
        dt = self.dt_s
        if not (g.freeze_on_saturation and saturated):
            self.b_hat += dt * smooth_projection(mu / g.gamma1, self.b_hat, g.b_lower, g.b_upper, g.epsilon)
            r_rate = nu / g.gamma2
            if g.project_r:
                r_rate = smooth_projection(r_rate, self.r_hat, g.r_min, g.r_max, g.epsilon * (g.r_max - g.r_min))
            self.r_hat += dt * r_rate
        self.v = self.v + dt * (-k3 * sg - k4 * s)

        u = np.empty(INPUT_SIZE)
        u[U_OMEGA] = omega
        u[U_TILT] = tilt
        return u

    def signals(self) -> np.ndarray:
        """``s_k``, ``v_k``, ``b_hat_k``, ``r_hat_k`` (the values that made this sample's command)."""
        return self._log.copy()

    def lyapunov(self, b_true: float, r_true: float) -> float:
        """``V`` of spec §4.1 at the last sample's ``s_k``, ``v_k`` and estimates, for given true
        ``b``, ``r`` in krad units (only a test or an analysis knows them)."""
        g = self.gains
        n = len(self.k1)
        s, v, b_hat, r_hat = self._log[:n], self._log[n : 2 * n], self._log[2 * n], self._log[2 * n + 1]
        v0 = lyapunov_v0(s, v, self.k1, self.k2, self.k3, self.k4)
        return float(
            self.weights @ v0 + 0.5 * g.gamma1 * (b_true - b_hat) ** 2 + 0.5 * g.gamma2 * (r_true - r_hat) ** 2
        )


def _read(reader: TableReader) -> AdaptiveSTGains | None:
    gains = reader.table("gains")
    # enumerated options are strings; read them before the numeric fields
    reading = gains.string("gain_reading", "torque", choices=("torque", "literal"))
    gradient = gains.string("gradient", "regularized", choices=("regularized", "paper"))
    priority = gains.string("priority", "elementwise", choices=("elementwise", "attitude"))
    numeric = {k: v for k, v in gains.data.items() if k not in ("gain_reading", "gradient", "priority")}
    sub = TableReader(numeric, gains.path, gains.issues)
    out = read_gains(sub, _NumericGains)  # checks types, ranges and unknown keys of the rest
    for key in numeric:
        gains.raw(key)
    gains.finish()
    if out is None or None in (reading, gradient, priority):
        return None
    fields = {f: getattr(out, f) for f in _NumericGains.__dataclass_fields__}
    result = AdaptiveSTGains(gain_reading=reading, gradient=gradient, priority=priority, **fields)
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


ADAPTIVE_ST_KIND = ControllerKind(
    name="adaptive_st",
    read=_read,
    build=lambda gains, model, rate_hz: AdaptiveSuperTwisting(model, gains, rate_hz),
)
