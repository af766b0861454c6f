"""A discrete PID element with a filtered derivative and back-calculation anti-windup."""

from __future__ import annotations

import math

__all__ = ["PIDElement"]


class PIDElement:
    """``u = kp e + I + D`` with ``dI/dt = ki e + (u_applied - u) / T_t`` (back-calculation).

    The derivative acts on ``-measurement`` when a measured rate is passed to :meth:`update`
    (no derivative kick on set-point steps), otherwise on the error through a first-order filter
    of time constant ``derivative_filter_s`` (backward Euler).

    Parameters
    ----------
    kp, ki, kd : float
        Gains (output units per error unit, per error unit-second, per error unit/s).
    dt_s : float
        Sample interval (s).
    derivative_filter_s : float
        Time constant of the derivative filter (s); 0 uses the raw difference.
    tracking_time_s : float, optional
        Anti-windup time constant ``T_t``. Default: ``sqrt(Ti Td)`` with ``Ti = kp/ki`` and
        ``Td = kd/kp`` when both exist, else ``Ti``; infinite (no tracking) when ``ki = 0`` or
        ``kp = 0`` (pass ``tracking_time_s`` explicitly for a pure-I loop).
    """

    def __init__(
        self,
        kp: float,
        ki: float,
        kd: float,
        dt_s: float,
        derivative_filter_s: float = 0.0,
        tracking_time_s: float | None = None,
    ):
        self.kp, self.ki, self.kd, self.dt_s = float(kp), float(ki), float(kd), float(dt_s)
        self.derivative_filter_s = float(derivative_filter_s)
        if tracking_time_s is None:
            if ki > 0.0 and kp > 0.0:
                ti = kp / ki
                tracking_time_s = math.sqrt(ti * kd / kp) if kd > 0.0 else ti
            else:
                tracking_time_s = math.inf
        self.tracking_time_s = float(tracking_time_s)
        self.reset()

    def reset(self) -> None:
        """Zero the integral and derivative memories."""
        self.integral = 0.0
        self.derivative = 0.0
        self._previous: float | None = None
        self._output = 0.0
        self._pending_error = 0.0

    def update(self, error: float, measured_rate: float | None = None) -> float:
        """Output for this sample (before any saturation downstream).

        Parameters
        ----------
        error : float
            Reference minus measurement.
        measured_rate : float, optional
            Measured rate of the controlled quantity; when given the D term is ``-kd * rate``.
        """
        if measured_rate is not None:
            self.derivative = -self.kd * measured_rate
        elif self.kd != 0.0:
            raw = 0.0 if self._previous is None else (error - self._previous) / self.dt_s
            alpha = self.dt_s / (self.derivative_filter_s + self.dt_s)
            self.derivative += alpha * (self.kd * raw - self.derivative)
        self._previous = error
        self._pending_error = error
        self._output = self.kp * error + self.integral + self.derivative
        return self._output

    def commit(self, applied: float | None = None) -> None:
        """Advance the integral with this sample's error and the applied (saturated) output.

        Call once after :meth:`update`; ``applied=None`` means the output was not limited.
        """
        back = 0.0
        if applied is not None and math.isfinite(self.tracking_time_s):
            back = (applied - self._output) / self.tracking_time_s
        self.integral += self.dt_s * (self.ki * self._pending_error + back)
