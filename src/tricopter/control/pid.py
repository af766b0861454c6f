"""Per-channel PID through the mixer (``kind = "pid"``), after Yang, Cui & Yu (2013).

Each of roll, pitch, yaw and altitude has its own PID on the error, the derivative on the
measured rate (no kick at set-point steps), and back-calculation anti-windup fed with the effort
the mixer could actually realise. The PID output is an acceleration; it is scaled by the nominal
inertia (mass for altitude) into a torque (thrust correction). Two designs of the gains
(``method``):

* ``"settling"`` (the paper design, Yang et al.'s tuning): the poles of the ideal loop on ``1/s²``
  at ``(s + w/2)(s² + 1.8 w s + w²)`` for the requested 2 % settling time (the tuned design of the
  Yang reproduction, ``experiments.yang2013.tuned_pid_gains``); the actuators are left out.
* ``"actuator_poles"`` (the free-flight design): every pole of the loop WITH the nominal actuator's
  lag placed (:func:`~tricopter.control.pid_design.actuator_pole_gains`): the integral's pole, a
  pair at ``pair_radps`` and the fourth where the lag puts it; the set point enters the
  proportional and integral terms as ``r_f = r - (1 - beta) (r - l)``, where ``l`` follows the
  reference's feed-forward rate exactly and the rest of it through the pole ``ki/kp``
  (``l' = r'_ff + (ki/kp) (r - l)``): for a set point the feed-forward does not carry (the position
  loop's feedback) that is the filter ``(beta s + ki/kp) / (s + ki/kp)``, whose zero cancels the
  integral's pole, so it is followed with the pair's speed and no slow tail; a set point the
  feed-forward carries is followed as it is.

Compiled once (:func:`update`, :func:`reset`) on a :data:`CHANNEL_PID_PARAMS` record and a
:data:`CHANNEL_PID_STATE` record; :class:`ChannelPID` builds them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numba as nb
import numpy as np

from .._lazy import lazy_import
from .._schema import TableReader
from ..allocation import MixerModel
from ..errors import ParameterError
from ..params import VehicleParams, new_record
from ..references.setpoint import N_ETA, REF_ACC
from .base import CompiledController, KindKernels
from .channel_model import CHANNEL_NAMES, channel_loop, channel_plants
from .channels import (
    CHANNEL_MIXER,
    I_ALT,
    channel_command_into,
    channel_errors_into,
    channel_mixer_record,
    euler_accelerations_of_torques,
    setpoint_errors_into,
    torques_of_euler_accelerations_into,
)
from .kinds import ControllerKind, Tunable, one_of, read_gains, within
from .pid_element import PID, PID_STATE, pid_commit, pid_record, pid_reset, pid_update

if TYPE_CHECKING:
    from .pid_design import PidGains

control = lazy_import("control")  # python-control: loaded when first used

__all__ = [
    "CHANNEL_PID_PARAMS",
    "CHANNEL_PID_STATE",
    "FREE_FLIGHT",
    "PID_KIND",
    "ChannelPID",
    "ChannelPIDGains",
    "channel_gains",
    "reset",
    "update",
]

_ACC = REF_ACC.start


@dataclass(frozen=True)
class ChannelPIDGains:
    """Options of :class:`ChannelPID` (per-channel tuples in the order roll, pitch, yaw, altitude).

    Attributes
    ----------
    method : str
        ``"settling"`` (the paper design) or ``"actuator_poles"`` (the free-flight design); see the
        module docstring.
    settling_s : tuple of 4 float
        ``"settling"``: target 2 % settling time per channel of the ideal loop.
    derivative_filter_ratio : float
        ``"settling"``: ``N`` of the derivative filter ``Tf = kd / (N kp)`` of the design; the
        controller flies the derivative on the measured rate (gyro, vertical speed) instead, which
        needs no filter and has the same closed-loop poles (it only moves the zeros: less overshoot
        on steps).
    integral_pole_radps, pair_radps, pair_damping : tuple of 4 float
        ``"actuator_poles"``: the integral's pole ``z``, and the pair ``w``, ``zeta`` of
        :func:`~tricopter.control.pid_design.actuator_pole_gains`.
    euler_coupling : bool
        Off (the paper design): each channel's acceleration times its principal inertia is its
        torque. On: the Euler accelerations are turned into body torques through the attitude's
        kinematics and the full nominal inertia
        (:func:`~tricopter.control.channels.torques_of_euler_accelerations_into`), which a fast
        yaw turn with the vehicle leaning needs.
    anti_windup : bool
        Back-calculation on (the default); off to see the windup.
    """

    method: str = field(default="settling", metadata=one_of("settling", "actuator_poles"))
    settling_s: tuple[float, float, float, float] = field(default=(2.0, 2.0, 2.0, 2.0), metadata=within(0.01, 1e3))
    derivative_filter_ratio: float = field(default=10.0, metadata=within(0.1, 1e4))
    integral_pole_radps: tuple[float, float, float, float] = field(
        default=(3.0, 3.0, 2.0, 1.5), metadata=within(0.01, 1e3)
    )
    pair_radps: tuple[float, float, float, float] = field(default=(14.0, 14.0, 10.0, 6.0), metadata=within(0.01, 1e4))
    pair_damping: tuple[float, float, float, float] = field(default=(0.55, 0.55, 0.7, 0.7), metadata=within(0.1, 1.0))
    euler_coupling: bool = False
    anti_windup: bool = True


FREE_FLIGHT = ChannelPIDGains(method="actuator_poles", euler_coupling=True)
"""The free-flight design: the poles of every channel with the nominal actuators' lags (roll and
pitch cross over near 15 rad/s with about 34 deg of phase margin on jin2017)."""


CHANNEL_PID_PARAMS = np.dtype(
    [
        ("mix", CHANNEL_MIXER),  # the nominal vehicle and its mixer
        ("inertia", "f8", (N_ETA,)),  # effort per acceleration: J_xx, J_yy, J_zz (kg m^2), mass (kg); nominal
        ("anti_windup", "?"),  # back-calculation with the applied effort
        ("pid", PID, (N_ETA,)),  # roll, pitch, yaw, altitude; output rad/s^2 (m/s^2)
        ("setpoint_weight", "f8", (N_ETA,)),  # beta: 1 = the set point as it is
        ("setpoint_gain", "f8", (N_ETA,)),  # 1 - exp(-(ki/kp) dt): l's step towards the set point
        ("euler_coupling", "?"),  # torques of the Euler accelerations through Psi, Psi_dot and J
    ],
    align=True,
)
CHANNEL_PID_STATE = np.dtype(
    [
        ("pid", PID_STATE, (N_ETA,)),
        ("setpoint_lp", "f8", (N_ETA,)),  # l: the set point through the pole ki/kp, feed-forward exact
        ("setpoint_started", "?"),
        # scratch of an update (not state): errors, their rates, the weighted errors, efforts, applied
        ("setpoint_error", "f8", (N_ETA,)),
        ("error", "f8", (N_ETA,)),
        ("error_rate", "f8", (N_ETA,)),
        ("effort", "f8", (N_ETA,)),
        ("applied", "f8", (N_ETA,)),
    ],
    align=True,
)


@nb.njit(cache=True, error_model="numpy")
def update(t_s, y, ref, cp, cs, u, sig):
    """One update: the command into ``u`` (4), the signals ``[acc_roll, acc_pitch, acc_yaw,
    acc_alt, saturated]`` into ``sig``; advances ``cs``.

    Parameters
    ----------
    t_s : float
        Time (s); unused.
    y, ref : numpy.ndarray, shape (12,)
        Measurement (MEAS layout) and reference (REF layout).
    cp, cs : numpy.record
        :data:`CHANNEL_PID_PARAMS` and :data:`CHANNEL_PID_STATE`.
    u, sig : numpy.ndarray
    """
    err, rate, effort, applied = cs.error, cs.error_rate, cs.effort, cs.applied
    channel_errors_into(y, ref, err, rate)
    inertia = cp.inertia
    e_f = cs.setpoint_error  # the set point of P and I weighted (the feed-forward's as it is)
    setpoint_errors_into(
        cp.setpoint_weight, cp.setpoint_gain, cs.setpoint_lp, not cs.setpoint_started, ref, cp.pid[0].dt_s, err, e_f
    )
    cs.setpoint_started = True
    for i in range(N_ETA):
        # D on the measured rate; the reference acceleration fed forward
        acc = pid_update(cp.pid[i], cs.pid[i], e_f[i], True, -rate[i])
        acc += ref[_ACC + i]
        sig[i] = acc
        effort[i] = acc * inertia[i]
    if cp.euler_coupling:  # the Euler accelerations through the kinematics and the full inertia
        torques_of_euler_accelerations_into(cp.mix, y, sig, effort)
    b, r = cp.mix.mixer.thrust_coeff_Ns2prad2, cp.mix.mixer.reaction_ratio_Nms2prad2
    saturated = channel_command_into(effort, y, cp.mix, b, r, u, applied)
    # a raised collective is no limit of the altitude channel (altitude_limit_only)
    applied[I_ALT] = min(applied[I_ALT], effort[I_ALT])
    limited = saturated and cp.anti_windup
    if limited and cp.euler_coupling:
        applied[0], applied[1], applied[2] = euler_accelerations_of_torques(
            cp.mix, y, applied[0], applied[1], applied[2]
        )
        for i in range(3):
            applied[i] *= inertia[i]  # as an effort of the channel again
    for i in range(N_ETA):
        acc_applied = applied[i] / inertia[i] - ref[_ACC + i] if limited else 0.0
        pid_commit(cp.pid[i], cs.pid[i], limited, acc_applied)
    sig[N_ETA] = 1.0 if saturated else 0.0


@nb.njit(cache=True)
def reset(cp, cs):
    """Every integrator zeroed; the set-point filter starts at the next set point."""
    for i in range(N_ETA):
        pid_reset(cs.pid[i])
        cs.setpoint_lp[i] = 0.0
    cs.setpoint_started = False


def channel_gains(model: VehicleParams, gains: ChannelPIDGains) -> list[tuple[PidGains, float]]:
    """Each channel's PID (acceleration per unit error) and set-point weight ``beta`` for
    ``model`` (its actuator lags, for ``"actuator_poles"``).

    Raises
    ------
    ParameterError
        A channel whose chosen poles the lag does not leave room for (the keys named).
    """
    from .pid_design import actuator_pole_gains, tuned_pid_gains  # imports python-control: only when built

    if gains.method == "settling":
        return [(tuned_pid_gains(1.0, 2, ts, gains.derivative_filter_ratio), 1.0) for ts in gains.settling_s]
    lags = channel_plants(model).lag_s
    out = []
    for i, name in enumerate(CHANNEL_NAMES):
        try:
            out.append(
                actuator_pole_gains(lags[i], gains.integral_pole_radps[i], gains.pair_radps[i], gains.pair_damping[i])
            )
        except ParameterError as exc:
            raise ParameterError(f"pid {name} channel (controller.gains ...[{i}]): {exc}") from None
    return out


class ChannelPID(CompiledController):
    """Per-channel PID controller.

    Parameters
    ----------
    model : VehicleParams
        Nominal vehicle (inertia, mass, b, c for the mixer, limits).
    gains : ChannelPIDGains
    rate_hz : float
    """

    kernels = KindKernels(update, reset)
    signal_names: tuple[str, ...] = ("acc_roll", "acc_pitch", "acc_yaw", "acc_alt", "saturated")

    def __init__(self, model: VehicleParams, gains: ChannelPIDGains, rate_hz: float):
        self.model, self.gains, self.rate_hz = model, gains, float(rate_hz)
        dt = 1.0 / self.rate_hz
        p = new_record(CHANNEL_PID_PARAMS)
        p.mix = channel_mixer_record(model, MixerModel.from_vehicle(model))
        p.inertia[:] = [*np.diag(model.J), model.mass_kg]
        p.anti_windup = bool(gains.anti_windup)
        p.euler_coupling = bool(gains.euler_coupling)
        self.design = channel_gains(model, gains)
        for i, (g, beta) in enumerate(self.design):
            p.pid[i] = pid_record(g.kp, g.ki, g.kd, dt, g.tf_s)
            p.setpoint_weight[i] = beta
            p.setpoint_gain[i] = -math.expm1(-g.ki / g.kp * dt) if g.kp > 0.0 else 0.0
        self.params = p
        self.state = new_record(CHANNEL_PID_STATE)
        self._init_buffers()
        self.reset()

    def loops(self) -> dict[str, control.StateSpace]:
        """Each channel's loop broken at the plant input, on the nominal channel plant with its lag
        and one control period of delay (:func:`~tricopter.control.channel_model.channel_loop`)."""
        plants = channel_plants(self.model)
        s = control.tf("s")
        out = {}
        for i, name in enumerate(CHANNEL_NAMES):
            g = self.design[i][0]
            c = (g.kd * s**2 + g.kp * s + g.ki) / s * self.params.inertia[i]
            out[name] = channel_loop(c, plants.b[i], plants.lag_s[i], self.rate_hz)
        return out


def _read(reader: TableReader, defaults: ChannelPIDGains | None = None) -> ChannelPIDGains | None:
    return read_gains(reader.table("gains"), ChannelPIDGains, defaults)


# the 2 s design lags its roll set point by 39 deg at 1 rad/s and 85 deg at 2 rad/s: a position loop
# of 0.1 Hz (crossover 1.4 rad/s) keeps 17 deg of phase margin, one of 0.15 Hz none
PID_KIND = ControllerKind(
    name="pid",
    read=_read,
    build=lambda gains, model, rate_hz: ChannelPID(model, gains, rate_hz),
    position_bandwidth_hz=0.1,
    free_flight=FREE_FLIGHT,
    free_flight_position_bandwidth_hz=0.5,
    tunables={
        "paper": (
            Tunable("roll_pitch_settling", ("gains", "settling_s"), (0, 1), 0.2, 3.0),
            Tunable("yaw_settling", ("gains", "settling_s"), (2,), 0.2, 3.0),
            Tunable("altitude_settling", ("gains", "settling_s"), (3,), 0.2, 3.0),
        ),
        "free_flight": (
            Tunable("roll_pitch_pair", ("gains", "pair_radps"), (0, 1), 0.5, 1.3),
            Tunable("roll_pitch_damping", ("gains", "pair_damping"), (0, 1), 0.35, 0.9, log=False, relative=False),
            Tunable("roll_pitch_integral", ("gains", "integral_pole_radps"), (0, 1), 0.25, 2.0),
            Tunable("yaw_pair", ("gains", "pair_radps"), (2,), 0.5, 1.5),
            Tunable("yaw_damping", ("gains", "pair_damping"), (2,), 0.35, 0.9, log=False, relative=False),
            Tunable("altitude_pair", ("gains", "pair_radps"), (3,), 0.5, 1.8),
        ),
    },
)
