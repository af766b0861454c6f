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

The design stays in python-control and fills the parameter record once (:class:`LQGController`);
the per-sample estimator and feedback are compiled (:func:`update`, :func:`reset`) on the
:data:`LQG_PARAMS` and :data:`LQG_STATE` records.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numba as nb
import numpy as np

from .._lazy import lazy_import
from .._schema import TableReader
from ..allocation import MixerModel
from ..errors import ParameterError
from ..params import VehicleParams, new_record
from ..references.setpoint import N_ETA, REF_ACC
from ..rotation import wrap_angle_core
from .base import CompiledController, KindKernels
from .channel_model import CHANNEL_NAMES as _CHANNEL_NAMES
from .channel_model import channel_plants
from .channels import (
    CHANNEL_MIXER,
    I_ALT,
    I_YAW,
    channel_command_into,
    channel_errors_into,
    channel_mixer_record,
    euler_accelerations_of_torques,
    setpoint_errors_into,
    torques_of_euler_accelerations_into,
)
from .kinds import ControllerKind, Tunable, read_gains, within

control = lazy_import("control")  # python-control: loaded when first used
_scipy_linalg = lazy_import("scipy.linalg")

__all__ = [
    "FREE_FLIGHT",
    "LQG_CHANNEL",
    "LQG_KIND",
    "LQG_PARAMS",
    "LQG_STATE",
    "ChannelDesign",
    "LQGController",
    "LQGGains",
    "compensator",
    "design_channels",
    "reset",
    "setpoint_weighting",
    "update",
]

_ACC = REF_ACC.start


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
    reference_free_observer : bool
        Off (the paper design): the observer estimates the errors ``[y - r, y_dot - r_dot, a]``, so
        a set point the feed-forward does not carry enters it as a jump of the measurement and its
        slow mode (the actuator's estimate) shows in the response. On: it estimates ``[y, y_dot,
        a]`` from the measurements alone and the regulator acts on the estimate minus the set point.
    setpoint_weighting : bool
        The set point of the proportional and integral terms through the filter whose zero cancels
        the regulator's integrator pole (:func:`~tricopter.control.channels.setpoint_errors_into`,
        weight ``(Ki/K0) / p_i`` with ``K0``, ``Ki`` the gains on the error and its integral and
        ``-p_i`` the integrator's closed-loop pole).
    euler_coupling : bool
        The Euler accelerations turned into body torques through the kinematics and the full
        nominal inertia (:func:`~tricopter.control.channels.torques_of_euler_accelerations_into`).
    """

    y_max: tuple[float, float, float, float] = field(default=(0.02, 0.02, 0.03, 0.05), metadata=within(1e-6, 1e3))
    integral_time_s: tuple[float, float, float, float] = field(default=(0.5, 0.5, 0.5, 0.7), metadata=within(1e-3, 1e4))
    acc_max: tuple[float, float, float, float] = field(default=(6.0, 6.0, 6.0, 2.0), metadata=within(1e-3, 1e4))
    process_acc_std: tuple[float, float, float, float] = field(
        default=(10.0, 10.0, 10.0, 3.0), metadata=within(1e-6, 1e4)
    )
    meas_std: tuple[float, float, float, float] = field(
        default=(0.004, 0.004, 0.012, 0.005), metadata=within(1e-9, 1e3)
    )
    meas_rate_std: tuple[float, float, float, float] = field(
        default=(0.005, 0.005, 0.005, 0.01), metadata=within(1e-9, 1e3)
    )
    reference_free_observer: bool = False
    setpoint_weighting: bool = False
    euler_coupling: bool = False


FREE_FLIGHT = LQGGains(reference_free_observer=True, setpoint_weighting=True)
"""The free-flight design: the paper's Bryson and Kalman weights (roll and pitch cross over near
25 rad/s), the observer on the measured outputs (the set point never enters it), and the set point
weighted so that the integrator's pole does not show in the response to the position loop's
feedback. (With ``euler_coupling`` on as well, the yaw of the hover-in-wind and yaw-turn cases
diverges under the position loop; left off until that is understood.)"""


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


def _design_channel(b: float, lag_s: float, dt: float, i: int, gains: LQGGains) -> ChannelDesign:
    """LQR with integral action and a Kalman filter for channel ``i``, discretized at ``dt``."""
    A, B, C = _channel_model(b, lag_s)
    sysd = control.c2d(control.ss(A, B, C, np.zeros((2, 1))), dt, "zoh")
    Ad, Bd = np.asarray(sysd.A), np.asarray(sysd.B)
    # augmented with the integral of y - r: xi[k+1] = xi[k] + dt y[k]
    Aa = np.block([[Ad, np.zeros((3, 1))], [dt * C[:1], np.eye(1)]])
    Ba = np.vstack([Bd, [[0.0]]])
    y_max = gains.y_max[i]
    Q = np.diag([1.0 / y_max**2, 0.0, 0.0, 1.0 / (y_max * gains.integral_time_s[i]) ** 2])
    u_max = gains.acc_max[i] / b
    K, _, _ = control.dlqr(Aa, Ba, Q, np.array([[1.0 / u_max**2]]))
    # Kalman filter: process noise at the input (as an acceleration), measured [y, y_dot]
    W = np.array([[(gains.process_acc_std[i] / b) ** 2]])
    V = np.diag([gains.meas_std[i] ** 2, gains.meas_rate_std[i] ** 2])
    Lk, _, _ = control.dlqe(Ad, Bd, C, W, V)
    poles = np.concatenate([np.linalg.eigvals(Aa - Ba @ K), np.linalg.eigvals(Ad - Lk @ C)])
    return ChannelDesign(float(b), float(lag_s), Ad, Bd, C, np.asarray(K), np.asarray(Lk), poles)


def design_channels(model: VehicleParams, gains: LQGGains, rate_hz: float) -> list[ChannelDesign]:
    """Discrete LQG per channel on the design plants of ``model``
    (:func:`~tricopter.control.channel_model.channel_plants`)."""
    plants = channel_plants(model)
    b, lags = plants.b, plants.lag_s
    dt = 1.0 / rate_hz
    out = []
    for i in range(N_ETA):
        try:
            with warnings.catch_warnings():
                # an ill-conditioned solve is a failed design here, not a warning on the console
                warnings.simplefilter("error", RuntimeWarning)
                warnings.simplefilter("error", _scipy_linalg.LinAlgWarning)
                out.append(_design_channel(b[i], lags[i], dt, i, gains))
        except (ArithmeticError, ValueError, TypeError, np.linalg.LinAlgError, Warning) as exc:
            # python-control and slycot raise these (and ControlArgument, a TypeError) on a badly
            # scaled problem; warnings are errors inside dare
            detail = " ".join(str(exc).split()) or type(exc).__name__
            raise ParameterError(
                f"lqg {_CHANNEL_NAMES[i]} channel: the design failed for the controller model "
                f"(input gain b = {b[i]:.4g}, lag {lags[i]:.4g} s) and the gains (y_max = {gains.y_max[i]:g}, "
                f"integral_time_s = {gains.integral_time_s[i]:g}, acc_max = {gains.acc_max[i]:g}, "
                f"process_acc_std = {gains.process_acc_std[i]:g}, meas_std = {gains.meas_std[i]:g}, "
                f"meas_rate_std = {gains.meas_rate_std[i]:g}): {detail}"
            ) from exc
    return out


def compensator(ch: ChannelDesign, dt_s: float) -> control.StateSpace:
    """The discrete compensator of a channel from the measurement ``m = [y, y_dot]`` (the set point
    held at zero) to the effort, ``u = C_K(z) m`` (the loop is ``-C_K G``).

    Its state is ``[x_hat before the update, xi, u_prev]``; with ``M = I - L C`` the update is
    ``x_hat = M (A x_hat + B u_prev) + L m``, ``u = -K_x x_hat - K_i xi``, ``xi <- xi + dt m_0``.
    """
    A, B, C, L = ch.A, np.asarray(ch.B).reshape(3, 1), ch.C, ch.L
    K = np.asarray(ch.K).reshape(1, 4)
    Kx, Ki = K[:, :3], K[:, 3:]
    M = np.eye(3) - L @ C
    Aw, Bw = np.zeros((5, 5)), np.zeros((5, 2))
    Aw[0:3, 0:3], Aw[0:3, 4:5], Bw[0:3] = M @ A, M @ B, L
    Aw[3, 3], Bw[3, 0] = 1.0, dt_s
    Cu = np.zeros((1, 5))
    Cu[:, 0:3], Cu[:, 4:5], Cu[:, 3:4] = -Kx @ M @ A, -Kx @ M @ B, -Ki
    Du = -Kx @ L
    Aw[4], Bw[4] = Cu[0], Du[0]
    return control.ss(Aw, Bw, Cu, Du, dt_s)


def setpoint_weighting(ch: ChannelDesign, dt_s: float) -> tuple[float, float]:
    """The set-point weight and filter pole ``(weight, c)`` that cancel the integrator's pole.

    1. The regulator ``u = -K0 (y - r) - ... - Ki xi`` with ``xi`` the integral of ``y - r`` has the
       zero ``-c = -Ki/K0`` in the path from a set point the feed-forward does not carry.
    2. Its integrator's closed-loop pole ``-p_i`` is the slowest real pole of ``A - B K`` (as ``s =
       ln(z)/dt``).
    3. The filter ``(weight s + c) / (s + c)`` with ``weight = c / p_i`` puts its zero on ``-p_i``
       and its pole on ``-c``, so neither shows in the response (at most 1).
    """
    n = ch.A.shape[0]
    Aa = np.block([[ch.A, np.zeros((n, 1))], [dt_s * ch.C[:1], np.eye(1)]])
    Ba = np.vstack([np.asarray(ch.B).reshape(n, 1), [[0.0]]])
    K = np.asarray(ch.K).reshape(1, n + 1)
    s = np.log(np.linalg.eigvals(Aa - Ba @ K).astype(complex)) / dt_s
    real = s[np.abs(s.imag) < 1e-9].real
    c = float(K[0, n] / K[0, 0])
    if real.size == 0 or not c > 0.0:
        return 1.0, 0.0
    p_int = float(-real.max())
    return min(1.0, c / p_int), c


LQG_CHANNEL = np.dtype(
    [
        ("b", "f8"),  # effort -> acceleration: 1/J_i (1/(kg m^2)), 1/m (1/kg) for altitude
        ("A", "f8", (3, 3)),  # discrete model of x = [y, y_dot, a] (zero-order hold)
        ("B", "f8", (3,)),
        ("C", "f8", (2, 3)),  # measured [y, y_dot]
        ("L", "f8", (3, 2)),  # Kalman gain
        ("K", "f8", (4,)),  # LQR gain on [x_hat, xi]
    ],
    align=True,
)
LQG_PARAMS = np.dtype(
    [
        ("mix", CHANNEL_MIXER),  # the nominal vehicle and its mixer
        ("dt_s", "f8"),
        ("channel", LQG_CHANNEL, (N_ETA,)),  # roll, pitch, yaw, altitude
        ("reference_free", "?"),  # the observer estimates [y, y_dot, a] from the measurements alone
        ("setpoint_weight", "f8", (N_ETA,)),  # 1: the set point as it is
        ("setpoint_gain", "f8", (N_ETA,)),
        ("euler_coupling", "?"),
    ],
    align=True,
)
LQG_STATE = np.dtype(
    [
        ("x_hat", "f8", (N_ETA, 3)),  # estimate of [y - r, y_dot - r_dot, a] ([y, y_dot, a]: reference_free)
        ("xi", "f8", (N_ETA,)),  # integral of y - r
        ("u_prev", "f8", (N_ETA,)),  # the effort the mixer applied at the last update (observer input)
        ("first", "?"),  # the next update initialises the estimate from the measurement
        ("setpoint_lp", "f8", (N_ETA,)),
        # scratch of an update (not state): errors, their rates, the weighted errors, efforts, applied
        ("setpoint_error", "f8", (N_ETA,)),
        ("acc", "f8", (N_ETA,)),
        ("error", "f8", (N_ETA,)),
        ("error_rate", "f8", (N_ETA,)),
        ("effort", "f8", (N_ETA,)),
        ("applied", "f8", (N_ETA,)),
    ],
    align=True,
)
_SHAPES = {"A": (3, 3), "B": (3, 1), "C": (2, 3), "L": (3, 2), "K": (1, 4)}


@nb.njit(cache=True, error_model="numpy")
def update(t_s, y, ref, cp, cs, u, sig):
    """One update: the command into ``u`` (4), the signals ``[u_roll, u_pitch, u_yaw, u_alt,
    saturated]`` (the efforts) into ``sig``; advances ``cs``.

    Per channel: the Kalman update ``x_hat = p + L (m - C p)`` of the prior ``p = A x_hat + B
    u_prev``, then the effort ``-K [x_hat - x_r, xi] + r_ddot / b``. The paper design works in error
    coordinates (``m = [y - r, y_dot - r_dot]``, ``x_r = 0``); with ``reference_free`` the observer
    takes the measurements alone (``m = [y, y_dot]``, yaw innovations wrapped) and ``x_r = [r_f,
    r_dot_ff, 0]`` with ``r_f`` the weighted set point; ``xi`` integrates ``y - r_f``.

    Parameters
    ----------
    t_s : float
        Time (s); unused.
    y, ref : numpy.ndarray, shape (12,)
        Measurement (MEAS layout) and reference (REF layout).
    cp, cs : numpy.record
        :data:`LQG_PARAMS` and :data:`LQG_STATE`.
    u, sig : numpy.ndarray
    """
    err, rate, effort, applied = cs.error, cs.error_rate, cs.effort, cs.applied
    channel_errors_into(y, ref, err, rate)
    first = cs.first
    dt = cp.dt_s
    e_f = cs.setpoint_error
    setpoint_errors_into(cp.setpoint_weight, cp.setpoint_gain, cs.setpoint_lp, first, ref, dt, err, e_f)
    free = cp.reference_free
    for i in range(N_ETA):
        ch = cp.channel[i]
        x = cs.x_hat[i]
        if free:  # the measured output and its rate
            m0 = y[8] if i == I_ALT else y[i]
            m1 = ref[N_ETA + i] - rate[i]
        else:
            m0 = -err[i]
            m1 = -rate[i]
        if first:
            x[0] = m0
            x[1] = m1
            x[2] = 0.0
        else:
            A, B, C, L = ch.A, ch.B, ch.C, ch.L
            u_prev = cs.u_prev[i]
            p0 = (A[0, 0] * x[0] + A[0, 1] * x[1] + A[0, 2] * x[2]) + B[0] * u_prev
            p1 = (A[1, 0] * x[0] + A[1, 1] * x[1] + A[1, 2] * x[2]) + B[1] * u_prev
            p2 = (A[2, 0] * x[0] + A[2, 1] * x[1] + A[2, 2] * x[2]) + B[2] * u_prev
            v0 = m0 - (C[0, 0] * p0 + C[0, 1] * p1 + C[0, 2] * p2)  # innovation
            v1 = m1 - (C[1, 0] * p0 + C[1, 1] * p1 + C[1, 2] * p2)
            if free and i == I_YAW:
                v0 = wrap_angle_core(v0)
            x[0] = p0 + (L[0, 0] * v0 + L[0, 1] * v1)
            x[1] = p1 + (L[1, 0] * v0 + L[1, 1] * v1)
            x[2] = p2 + (L[2, 0] * v0 + L[2, 1] * v1)
            if free and i == I_YAW:
                x[0] = m0 + wrap_angle_core(x[0] - m0)
        if free:  # the estimate minus the (weighted) set point
            d0 = x[0] - m0
            if i == I_YAW:
                d0 = wrap_angle_core(d0)
            x0, x1 = d0 - e_f[i], x[1] - m1 - rate[i]
        else:
            x0, x1 = x[0], x[1]
        K = ch.K
        kx = K[0] * x0 + K[1] * x1 + K[2] * x[2] + K[3] * cs.xi[i]
        effort[i] = -kx + ref[_ACC + i] / ch.b
    cs.first = False
    if cp.euler_coupling:  # the channels' Euler accelerations through the kinematics and the full inertia
        acc = cs.acc
        for i in range(3):
            acc[i] = effort[i] * cp.channel[i].b
        torques_of_euler_accelerations_into(cp.mix, y, acc, effort)
    b, r = cp.mix.mixer.thrust_coeff_Ns2prad2, cp.mix.mixer.reaction_ratio_Nms2prad2
    saturated = channel_command_into(effort, y, cp.mix, b, r, u, applied)
    for i in range(N_ETA):
        sig[i] = effort[i]
    if cp.euler_coupling:  # what was applied, as the channels' efforts again
        a0, a1, a2 = euler_accelerations_of_torques(cp.mix, y, applied[0], applied[1], applied[2])
        applied[0], applied[1], applied[2] = a0 / cp.channel[0].b, a1 / cp.channel[1].b, a2 / cp.channel[2].b
    # the observer takes what the mixer could apply; the integrator holds while saturated
    for i in range(N_ETA):
        cs.u_prev[i] = applied[i]
    if not saturated:
        for i in range(N_ETA):
            cs.xi[i] += dt * -e_f[i]
    sig[N_ETA] = 1.0 if saturated else 0.0


@nb.njit(cache=True)
def reset(cp, cs):
    """Estimates, integrators and the held effort zeroed; the next update starts the estimate."""
    for i in range(N_ETA):
        for j in range(3):
            cs.x_hat[i, j] = 0.0
        cs.xi[i] = 0.0
        cs.u_prev[i] = 0.0
        cs.setpoint_lp[i] = 0.0
    cs.first = True


def _channel_record(rec: np.record, name: str, ch: ChannelDesign) -> None:
    """Fill an :data:`LQG_CHANNEL` record from a design, refusing matrices of another size."""
    for field_name, shape in _SHAPES.items():
        got = np.shape(getattr(ch, field_name))
        if got != shape:
            raise ParameterError(
                f"lqg {name} channel: {field_name} has shape {got}; the compiled controller holds a "
                f"3-state channel model ({field_name} of shape {shape})"
            )
    rec.b = ch.b
    rec.A[:] = ch.A
    rec.B[:] = np.asarray(ch.B)[:, 0]
    rec.C[:] = ch.C
    rec.L[:] = ch.L
    rec.K[:] = np.asarray(ch.K)[0]


class LQGController(CompiledController):
    """Per-channel LQG with integral action (see the module docstring).

    Parameters
    ----------
    model : VehicleParams
        The nominal vehicle: linearized for the design, and used by the mixer.
    gains : LQGGains
    rate_hz : float

    Attributes
    ----------
    channels : list of ChannelDesign
        The design (roll, pitch, yaw, altitude) the parameter record holds.
    """

    kernels = KindKernels(update, reset)
    signal_names: tuple[str, ...] = ("u_roll", "u_pitch", "u_yaw", "u_alt", "saturated")

    def __init__(self, model: VehicleParams, gains: LQGGains, rate_hz: float):
        self.model, self.gains, self.rate_hz = model, gains, float(rate_hz)
        self.channels = design_channels(model, gains, self.rate_hz)
        p = new_record(LQG_PARAMS)
        p.mix = channel_mixer_record(model, MixerModel.from_vehicle(model))
        p.dt_s = 1.0 / self.rate_hz
        for i, (name, ch) in enumerate(zip(_CHANNEL_NAMES, self.channels, strict=True)):
            _channel_record(p.channel[i], name, ch)
        p.reference_free = bool(gains.reference_free_observer)
        p.euler_coupling = bool(gains.euler_coupling)
        p.setpoint_weight[:] = 1.0
        if gains.setpoint_weighting:
            for i, ch in enumerate(self.channels):
                p.setpoint_weight[i], zc = setpoint_weighting(ch, p.dt_s)
                p.setpoint_gain[i] = -np.expm1(-zc * p.dt_s)
        self.params = p
        self.state = new_record(LQG_STATE)
        self._init_buffers()
        self.reset()

    def loops(self) -> dict[str, control.StateSpace]:
        """Each channel's loop broken at the plant input: the discrete compensator (observer,
        integrator and gains) on the discrete design plant (:func:`compensator`)."""
        dt = 1.0 / self.rate_hz
        out = {}
        for name, ch in zip(_CHANNEL_NAMES, self.channels, strict=True):
            plant = control.ss(ch.A, np.asarray(ch.B).reshape(3, 1), ch.C, np.zeros((2, 1)), dt)
            out[name] = control.ss(-compensator(ch, dt) * plant)
        return out


def _read(reader: TableReader, defaults: LQGGains | None = None) -> LQGGains | None:
    return read_gains(reader.table("gains"), LQGGains, defaults)


_TUNABLES = (
    Tunable("roll_pitch_y_max", ("gains", "y_max"), (0, 1), 0.25, 4.0),
    Tunable("roll_pitch_integral_time", ("gains", "integral_time_s"), (0, 1), 0.25, 4.0),
    Tunable("roll_pitch_acc_max", ("gains", "acc_max"), (0, 1), 0.25, 4.0),
    Tunable("roll_pitch_process_noise", ("gains", "process_acc_std"), (0, 1), 0.1, 10.0),
    Tunable("yaw_y_max", ("gains", "y_max"), (2,), 0.25, 4.0),
    Tunable("altitude_y_max", ("gains", "y_max"), (3,), 0.25, 4.0),
)

# the default weights lag the roll set point by 45 deg at 2 rad/s and 66 deg at 3 rad/s: a position
# loop of 0.2 Hz (crossover 2.4 rad/s) keeps 19 deg of phase margin, one of 0.3 Hz none
LQG_KIND = ControllerKind(
    name="lqg",
    read=_read,
    build=lambda gains, model, rate_hz: LQGController(model, gains, rate_hz),
    position_bandwidth_hz=0.2,
    free_flight=FREE_FLIGHT,
    free_flight_position_bandwidth_hz=0.5,
    tunables={"paper": _TUNABLES, "free_flight": _TUNABLES},
)
