"""Per-channel PID through the mixer (``kind = "pid"``), after Yang, Cui & Yu (2013).

Each of roll, pitch, yaw and altitude has its own PID on the error, the derivative on the
measured rate (no kick at set-point steps), and back-calculation anti-windup fed with the effort
the mixer could actually realise. The PID output is an acceleration; it is scaled by the nominal
inertia (mass for altitude) into a torque (thrust correction). Default gains place the poles of
the ideal loop on ``1/s²`` at ``(s + w/2)(s² + 1.8 w s + w²)`` for the requested 2 % settling time
(the tuned design of the Yang reproduction, ``experiments.yang2013.tuned_pid_gains``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .._schema import TableReader
from ..allocation import MixerModel
from ..params import VehicleParams
from ..references.setpoint import N_ETA
from .channels import I_ALT, ChannelMixer, altitude_limit_only, channel_errors
from .kinds import POSITIVE, ControllerKind, read_gains
from .pid_element import PIDElement

__all__ = ["PID_KIND", "ChannelPID", "ChannelPIDGains"]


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

    settling_s: tuple[float, float, float, float] = field(default=(2.0, 2.0, 2.0, 2.0), metadata=POSITIVE)
    derivative_filter_ratio: float = field(default=10.0, metadata=POSITIVE)
    anti_windup: bool = True


class ChannelPID:
    """Per-channel PID controller.

    Parameters
    ----------
    model : VehicleParams
        Nominal vehicle (inertia, mass, b, c for the mixer, limits).
    gains : ChannelPIDGains
    rate_hz : float
    """

    signal_names: tuple[str, ...] = ("acc_roll", "acc_pitch", "acc_yaw", "acc_alt", "saturated")

    def __init__(self, model: VehicleParams, gains: ChannelPIDGains, rate_hz: float):
        from ..experiments.yang2013 import tuned_pid_gains

        self.model, self.gains, self.rate_hz = model, gains, float(rate_hz)
        dt = 1.0 / self.rate_hz
        self.scale = np.array([*np.diag(model.J), model.mass_kg])
        self.pids = []
        for ts in gains.settling_s:
            g = tuned_pid_gains(1.0, 2, ts, gains.derivative_filter_ratio)
            self.pids.append(PIDElement(g.kp, g.ki, g.kd, dt, g.kd / (g.filter_ratio * g.kp)))
        self.mix = ChannelMixer(model, MixerModel.from_vehicle(model))
        self._signals = np.zeros(len(self.signal_names))

    def reset(self, rng: np.random.Generator) -> None:
        """Zero the integrators (deterministic; ``rng`` is unused)."""
        for pid in self.pids:
            pid.reset()

    def update(self, t_s: float, y: np.ndarray, ref: np.ndarray) -> np.ndarray:
        e = channel_errors(y, ref)
        acc = np.array([pid.update(e.error[i], measured_rate=-e.error_rate[i]) for i, pid in enumerate(self.pids)])
        acc += e.ref_acc
        effort = acc * self.scale
        u, applied, saturated = self.mix.command(effort, e)
        applied[I_ALT] = altitude_limit_only(applied[I_ALT], effort[I_ALT])
        for i, pid in enumerate(self.pids):
            pid.commit(applied[i] / self.scale[i] - e.ref_acc[i] if saturated and self.gains.anti_windup else None)
        self._signals[:N_ETA] = acc
        self._signals[N_ETA] = float(saturated)
        return u

    def signals(self) -> np.ndarray:
        return self._signals.copy()


def _read(reader: TableReader) -> ChannelPIDGains | None:
    return read_gains(reader.table("gains"), ChannelPIDGains)


PID_KIND = ControllerKind(name="pid", read=_read, build=lambda gains, model, rate_hz: ChannelPID(model, gains, rate_hz))
