"""Per-channel PID through the mixer (``kind = "pid"``), after Yang, Cui & Yu (2013).

Each of roll, pitch, yaw and altitude has its own PID on the error, the derivative on the
measured rate (no kick at set-point steps), and back-calculation anti-windup fed with the effort
the mixer could actually realise. The PID output is an acceleration; it is scaled by the nominal
inertia (mass for altitude) into a torque (thrust correction). Default gains place the poles of
the ideal loop on ``1/s²`` at ``(s + w/2)(s² + 1.8 w s + w²)`` for the requested 2 % settling time
(the tuned design of the Yang reproduction, ``experiments.yang2013.tuned_pid_gains``).

Compiled once (:func:`update`, :func:`reset`) on a :data:`CHANNEL_PID_PARAMS` record and a
:data:`CHANNEL_PID_STATE` record; :class:`ChannelPID` builds them.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numba as nb
import numpy as np

from .._schema import TableReader
from ..allocation import MixerModel
from ..params import VehicleParams, new_record
from ..references.setpoint import N_ETA, REF_ACC
from .base import CompiledController, KindKernels
from .channels import CHANNEL_MIXER, I_ALT, channel_command_into, channel_errors_into, channel_mixer_record
from .kinds import ControllerKind, read_gains, within
from .pid_element import PID, PID_STATE, pid_commit, pid_record, pid_reset, pid_update

__all__ = ["CHANNEL_PID_PARAMS", "CHANNEL_PID_STATE", "PID_KIND", "ChannelPID", "ChannelPIDGains", "reset", "update"]

_ACC = REF_ACC.start


@dataclass(frozen=True)
class ChannelPIDGains:
    """Options of :class:`ChannelPID`.

    Attributes
    ----------
    settling_s : tuple of 4 float
        Target 2 % settling time per channel (roll, pitch, yaw, altitude) of the ideal loop.
    derivative_filter_ratio : float
        ``N`` of the derivative filter ``Tf = kd / (N kp)`` of the design; the controller flies
        the derivative on the measured rate (gyro, vertical speed) instead, which needs no filter
        and has the same closed-loop poles (it only moves the zeros: less overshoot on steps).
    anti_windup : bool
        Back-calculation on (the default); off to see the windup.
    """

    settling_s: tuple[float, float, float, float] = field(default=(2.0, 2.0, 2.0, 2.0), metadata=within(0.01, 1e3))
    derivative_filter_ratio: float = field(default=10.0, metadata=within(0.1, 1e4))
    anti_windup: bool = True


CHANNEL_PID_PARAMS = np.dtype(
    [
        ("mix", CHANNEL_MIXER),  # the nominal vehicle and its mixer
        ("inertia", "f8", (N_ETA,)),  # effort per acceleration: J_xx, J_yy, J_zz (kg m^2), mass (kg); nominal
        ("anti_windup", "?"),  # back-calculation with the applied effort
        ("pid", PID, (N_ETA,)),  # roll, pitch, yaw, altitude; output rad/s^2 (m/s^2)
    ],
    align=True,
)
CHANNEL_PID_STATE = np.dtype(
    [
        ("pid", PID_STATE, (N_ETA,)),
        # scratch of an update (not state): errors, their rates, efforts, applied efforts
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
    for i in range(N_ETA):
        # D on the measured rate; the reference acceleration fed forward
        acc = pid_update(cp.pid[i], cs.pid[i], err[i], True, -rate[i])
        acc += ref[_ACC + i]
        sig[i] = acc
        effort[i] = acc * inertia[i]
    b, r = cp.mix.mixer.thrust_coeff_Ns2prad2, cp.mix.mixer.reaction_ratio_Nms2prad2
    saturated = channel_command_into(effort, y, cp.mix, b, r, u, applied)
    # a raised collective is no limit of the altitude channel (altitude_limit_only)
    applied[I_ALT] = min(applied[I_ALT], effort[I_ALT])
    limited = saturated and cp.anti_windup
    for i in range(N_ETA):
        acc_applied = applied[i] / inertia[i] - ref[_ACC + i] if limited else 0.0
        pid_commit(cp.pid[i], cs.pid[i], limited, acc_applied)
    sig[N_ETA] = 1.0 if saturated else 0.0


@nb.njit(cache=True)
def reset(cp, cs):
    """Every integrator zeroed."""
    for i in range(N_ETA):
        pid_reset(cs.pid[i])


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
        from .pid_design import tuned_pid_gains  # imports python-control: only when built

        self.model, self.gains, self.rate_hz = model, gains, float(rate_hz)
        dt = 1.0 / self.rate_hz
        p = new_record(CHANNEL_PID_PARAMS)
        p.mix = channel_mixer_record(model, MixerModel.from_vehicle(model))
        p.inertia[:] = [*np.diag(model.J), model.mass_kg]
        p.anti_windup = bool(gains.anti_windup)
        for i, ts in enumerate(gains.settling_s):
            g = tuned_pid_gains(1.0, 2, ts, gains.derivative_filter_ratio)
            p.pid[i] = pid_record(g.kp, g.ki, g.kd, dt, g.kd / (g.filter_ratio * g.kp))
        self.params = p
        self.state = new_record(CHANNEL_PID_STATE)
        self._init_buffers()
        self.reset()


def _read(reader: TableReader) -> ChannelPIDGains | None:
    return read_gains(reader.table("gains"), ChannelPIDGains)


# the 2 s design lags its roll set point by 39 deg at 1 rad/s and 85 deg at 2 rad/s: a position loop
# of 0.1 Hz (crossover 1.4 rad/s) keeps 17 deg of phase margin, one of 0.15 Hz none
PID_KIND = ControllerKind(
    name="pid",
    read=_read,
    build=lambda gains, model, rate_hz: ChannelPID(model, gains, rate_hz),
    position_bandwidth_hz=0.1,
)
