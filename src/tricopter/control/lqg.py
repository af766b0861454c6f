"""LQG with integral action through the mixer (``kind = "lqg"``), after Yang, Cui & Yu (2013).

Per channel (roll, pitch, yaw, altitude) the design model is read off the linearization of the
controller's NOMINAL vehicle at hover (``dynamics.linearize``): the gain ``b`` from effort to
acceleration (1/J_i for the torques, 1/m for the thrust) and the actuator lag ``tau`` (motor lag
for roll, pitch and altitude; servo lag for yaw). The channel model is
``x = [y, y_dot, a]``, ``y_ddot = b a``, ``a_dot = (u - a) / tau``, measured ``[y, y_dot]``,
discretised (zero-order hold) at the control rate and augmented with the integral of ``y - r``.

* State feedback: ``dlqr`` with Bryson weights (output error ``y_max``, integral time
  ``integral_time_s``, effort ``u_max`` = ``b``-scaled acceleration budget).
* Observer: ``dlqe`` with the process noise at the input and the measurement noise of the nominal
  sensor levels; it is fed the APPLIED effort (what the mixer could realise), so saturation does
  not corrupt the estimate, and the integrator is frozen while the mixer saturates.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .._lazy import lazy_import
from .._schema import TableReader
from ..allocation import MixerModel
from ..dynamics.linearize import EulerLayout, linearize
from ..dynamics.plant import Mount
from ..params import VehicleParams
from ..references.setpoint import N_ETA
from ..state import N_ROTORS
from .channels import ChannelMixer, channel_errors
from .kinds import POSITIVE, ControllerKind, read_gains

control = lazy_import("control")  # python-control: loaded when first used

__all__ = ["LQG_KIND", "ChannelDesign", "LQGController", "LQGGains", "design_channels"]

_FORCE_Z, _TORQUE = 2, slice(3, 6)


@dataclass(frozen=True)
class LQGGains:
    """Weights of :class:`LQGController` (Bryson's rule), per channel (roll, pitch, yaw, altitude).

    Attributes
    ----------
    y_max : tuple of 4 float
        Acceptable output error (rad, rad, rad, m).
    integral_time_s : tuple of 4 float
        The integral weight is ``(1 / (y_max * T_i))²``.
    acc_max : tuple of 4 float
        Acceptable acceleration effort (rad/s², m/s²); ``u_max = acc_max / b``.
    process_acc_std : tuple of 4 float
        Process-noise level at the input, as an acceleration (Kalman filter).
    meas_std : tuple of 4 float
        Measurement noise of the output (rad, rad, rad, m).
    meas_rate_std : tuple of 4 float
        Measurement noise of the rate (rad/s, m/s).
    """

    y_max: tuple[float, float, float, float] = field(default=(0.02, 0.02, 0.03, 0.05), metadata=POSITIVE)
    integral_time_s: tuple[float, float, float, float] = field(default=(0.5, 0.5, 0.5, 0.7), metadata=POSITIVE)
    acc_max: tuple[float, float, float, float] = field(default=(6.0, 6.0, 6.0, 2.0), metadata=POSITIVE)
    process_acc_std: tuple[float, float, float, float] = (10.0, 10.0, 10.0, 3.0)
    meas_std: tuple[float, float, float, float] = field(default=(0.004, 0.004, 0.012, 0.005), metadata=POSITIVE)
    meas_rate_std: tuple[float, float, float, float] = field(default=(0.005, 0.005, 0.005, 0.01), metadata=POSITIVE)


@dataclass(frozen=True)
class ChannelDesign:
    """One channel's discrete LQG: model, gains and closed-loop poles."""

    b: float
    lag_s: float
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    K: np.ndarray
    L: np.ndarray
    closed_loop_poles: np.ndarray


def _channel_model(b: float, lag_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    A = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, b], [0.0, 0.0, -1.0 / lag_s]])
    B = np.array([[0.0], [0.0], [1.0 / lag_s]])
    C = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    return A, B, C


def design_channels(model: VehicleParams, gains: LQGGains, rate_hz: float) -> list[ChannelDesign]:
    """Discrete LQG per channel from the linearization of ``model`` at hover (test-bed trim)."""
    lin = linearize(model, mount=Mount.TESTBED, disturbance_inputs=True)
    L = EulerLayout
    n_cmd = N_ROTORS + 1
    rate_rows = np.arange(L.SIZE)[L.EULER_RATE]
    b = [lin.B[rate_rows[i], n_cmd + np.arange(6)[_TORQUE][i]] for i in range(3)]
    b.append(lin.B[L.V_W.start + 2, n_cmd + _FORCE_Z])
    motor_lag = -1.0 / lin.A[L.OMEGA.start, L.OMEGA.start]
    servo_lag = -1.0 / lin.A[L.I_TILT, L.I_TILT]
    lags = (motor_lag, motor_lag, servo_lag, motor_lag)
    dt = 1.0 / rate_hz
    out = []
    for i in range(N_ETA):
        A, B, C = _channel_model(b[i], lags[i])
        sysd = control.c2d(control.ss(A, B, C, np.zeros((2, 1))), dt, "zoh")
        Ad, Bd = np.asarray(sysd.A), np.asarray(sysd.B)
        # augmented with the integral of y - r: xi[k+1] = xi[k] + dt y[k]
        Aa = np.block([[Ad, np.zeros((3, 1))], [dt * C[:1], np.eye(1)]])
        Ba = np.vstack([Bd, [[0.0]]])
        y_max = gains.y_max[i]
        Q = np.diag([1.0 / y_max**2, 0.0, 0.0, 1.0 / (y_max * gains.integral_time_s[i]) ** 2])
        u_max = gains.acc_max[i] / b[i]
        K, _, _ = control.dlqr(Aa, Ba, Q, np.array([[1.0 / u_max**2]]))
        # Kalman filter: process noise at the input (as an acceleration), measured [y, y_dot]
        G = Bd
        W = np.array([[(gains.process_acc_std[i] / b[i]) ** 2]])
        V = np.diag([gains.meas_std[i] ** 2, gains.meas_rate_std[i] ** 2])
        Lk, _, _ = control.dlqe(Ad, G, C, W, V)
        poles = np.concatenate([np.linalg.eigvals(Aa - Ba @ K), np.linalg.eigvals(Ad - Lk @ C)])
        out.append(ChannelDesign(float(b[i]), float(lags[i]), Ad, Bd, C, np.asarray(K), np.asarray(Lk), poles))
    return out


class LQGController:
    """Per-channel LQG with integral action (see the module docstring).

    Parameters
    ----------
    model : VehicleParams
        The nominal vehicle: linearized for the design, and used by the mixer.
    gains : LQGGains
    rate_hz : float
    """

    signal_names: tuple[str, ...] = ("u_roll", "u_pitch", "u_yaw", "u_alt", "saturated")

    def __init__(self, model: VehicleParams, gains: LQGGains, rate_hz: float):
        self.model, self.gains, self.rate_hz = model, gains, float(rate_hz)
        self.dt = 1.0 / self.rate_hz
        self.channels = design_channels(model, gains, self.rate_hz)
        self.mix = ChannelMixer(model, MixerModel.from_vehicle(model))
        self.reset(np.random.default_rng(0))

    def reset(self, rng: np.random.Generator) -> None:
        """Zero estimates and integrators (deterministic; ``rng`` is unused)."""
        self.x_hat = [np.zeros(3) for _ in self.channels]
        self.xi = np.zeros(N_ETA)
        self.u_prev = np.zeros(N_ETA)
        self._first = True
        self._signals = np.zeros(len(self.signal_names))

    def update(self, t_s: float, y: np.ndarray, ref: np.ndarray) -> np.ndarray:
        e = channel_errors(y, ref)
        effort = np.empty(N_ETA)
        for i, ch in enumerate(self.channels):
            # work in error coordinates: the channel's output is y - r = -error
            meas = np.array([-e.error[i], -e.error_rate[i]])
            if self._first:
                self.x_hat[i] = np.array([meas[0], meas[1], 0.0])
            else:
                prior = ch.A @ self.x_hat[i] + ch.B[:, 0] * self.u_prev[i]
                self.x_hat[i] = prior + ch.L @ (meas - ch.C @ prior)
            xa = np.concatenate([self.x_hat[i], [self.xi[i]]])
            effort[i] = -(ch.K @ xa)[0] + e.ref_acc[i] / ch.b
        self._first = False
        u, applied, saturated = self.mix.command(effort, e)
        # the observer takes what the mixer could apply; the integrator holds while saturated
        self.u_prev = applied
        if not saturated:
            self.xi += self.dt * np.array([-e.error[i] for i in range(N_ETA)])
        self._signals[:N_ETA] = effort
        self._signals[N_ETA] = float(saturated)
        return u

    def signals(self) -> np.ndarray:
        return self._signals.copy()


def _read(reader: TableReader) -> LQGGains | None:
    return read_gains(reader.table("gains"), LQGGains)


LQG_KIND = ControllerKind(
    name="lqg", read=_read, build=lambda gains, model, rate_hz: LQGController(model, gains, rate_hz)
)
