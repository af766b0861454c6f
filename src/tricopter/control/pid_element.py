"""A discrete PID element with a filtered derivative and back-calculation anti-windup.

``u = kp e + I + D`` with ``dI/dt = ki e + (u_applied - u) / T_t`` (back-calculation). The
derivative acts on ``-measurement`` when a measured rate is given (no derivative kick on set-point
steps), otherwise on the error through a first-order filter of time constant
``derivative_filter_s`` (backward Euler).

Compiled once on a :data:`PID` parameter record and a :data:`PID_STATE` record
(:func:`pid_update`, :func:`pid_commit`), which the controllers embed one per channel.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from ..params import new_record

__all__ = ["PID", "PID_STATE", "pid_commit", "pid_record", "pid_reset", "pid_update"]

PID = np.dtype(
    [
        ("kp", "f8"),
        ("ki", "f8"),
        ("kd", "f8"),
        ("dt_s", "f8"),
        ("derivative_filter_s", "f8"),  # 0: the raw difference
        ("tracking_time_s", "f8"),  # anti-windup time constant T_t (inf: no tracking)
    ],
    align=True,
)
PID_STATE = np.dtype(
    [
        ("integral", "f8"),
        ("derivative", "f8"),
        ("previous_error", "f8"),
        ("has_previous", "?"),
        ("output", "f8"),  # of the last update, before any saturation downstream
        ("pending_error", "f8"),  # the error the next commit integrates
    ],
    align=True,
)


def pid_record(
    kp: float, ki: float, kd: float, dt_s: float, derivative_filter_s: float = 0.0, tracking_time_s: float | None = None
) -> np.record:
    """A :data:`PID` record. ``tracking_time_s`` defaults to ``sqrt(Ti Td)`` with ``Ti = kp/ki`` and
    ``Td = kd/kp`` when both exist, else ``Ti``; infinite (no tracking) when ``ki = 0`` or
    ``kp = 0`` (give it explicitly for a pure-I loop)."""
    if tracking_time_s is None:
        if ki > 0.0 and kp > 0.0:
            ti = kp / ki
            tracking_time_s = math.sqrt(ti * kd / kp) if kd > 0.0 else ti
        else:
            tracking_time_s = math.inf
    rec = new_record(PID)
    rec.kp, rec.ki, rec.kd, rec.dt_s = float(kp), float(ki), float(kd), float(dt_s)
    rec.derivative_filter_s, rec.tracking_time_s = float(derivative_filter_s), float(tracking_time_s)
    return rec


@nb.njit(cache=True, inline="always")
def pid_reset(s):
    """Zero the integral and derivative memories."""
    s.integral = 0.0
    s.derivative = 0.0
    s.previous_error = 0.0
    s.has_previous = False
    s.output = 0.0
    s.pending_error = 0.0


@nb.njit(cache=True, inline="always")
def pid_update(p, s, error, has_rate, measured_rate):
    """The output for this sample (before any saturation downstream).

    ``error`` is reference minus measurement; with ``has_rate`` the D term is
    ``-kd * measured_rate``, else the filtered difference of the error.
    """
    if has_rate:
        s.derivative = -p.kd * measured_rate
    elif p.kd != 0.0:
        raw = (error - s.previous_error) / p.dt_s if s.has_previous else 0.0
        alpha = p.dt_s / (p.derivative_filter_s + p.dt_s)
        s.derivative += alpha * (p.kd * raw - s.derivative)
    s.previous_error = error
    s.has_previous = True
    s.pending_error = error
    s.output = p.kp * error + s.integral + s.derivative
    return s.output


@nb.njit(cache=True, inline="always")
def pid_commit(p, s, has_applied, applied):
    """Advance the integral with this sample's error and, when the output was limited
    (``has_applied``), the back-calculation towards the ``applied`` output. Once per update."""
    back = 0.0
    if has_applied and math.isfinite(p.tracking_time_s):
        back = (applied - s.output) / p.tracking_time_s
    s.integral += p.dt_s * (p.ki * s.pending_error + back)
