"""Position trajectories: hold a point, smoothed position steps, a circle, a figure-eight.

A trajectory gives, at any time, the desired position ``p_d`` (m, W) with its velocity,
acceleration and jerk, and a yaw with its rate, all in closed form (so that a position controller
can feed them forward, and the attitude references it derives are smooth):

``hold``
    ``p_d = point``.
``steps``
    ``point`` then timed position steps (at most :data:`MAX_POSITION_STEPS`), each smoothed by the
    critically damped ``1 / (T s + 1)^2`` of :mod:`tricopter.references.setpoint` (``T`` =
    ``smoothing_s``), whose derivatives are exact.
``circle``
    ``p_d = center + radius [cos th, sin th, 0]`` with the phase ``th`` starting at ``phase_rad``
    and its rate rising from 0 to ``speed / radius`` over ``ramp_s`` along a quintic smoothstep (so
    that the speed, acceleration and jerk start from zero), counter-clockwise for a positive speed.
``figure_eight``
    ``p_d = center + [a sin th, b sin 2 th, 0]`` (a lemniscate of Gerono), ``th`` ramped likewise
    to the rate ``omega`` that gives a peak speed of ``speed``.

Yaw: ``"fixed"`` (``yaw_deg``) or ``"along_path"``: a circle's or figure-eight's tangent in the
direction it is flown (defined from the start, before the path moves: start the vehicle with that
heading), the direction of the desired velocity for steps (held below 0.1 m/s).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba as nb
import numpy as np

from ..params import new_record

__all__ = [
    "CIRCLE",
    "FIGURE_EIGHT",
    "HOLD",
    "MAX_POSITION_STEPS",
    "STEPS",
    "TRAJECTORY",
    "TRAJ_SIZE",
    "Trajectory",
    "trajectory_into",
]

HOLD, STEPS, CIRCLE, FIGURE_EIGHT = 1, 2, 3, 4
KINDS = {"hold": HOLD, "steps": STEPS, "circle": CIRCLE, "figure_eight": FIGURE_EIGHT}
MAX_POSITION_STEPS = 32
TRAJ_SIZE = 14
"""``trajectory_into``'s output: ``[p (3), v (3), a (3), j (3), yaw, yaw_rate]``."""
_MIN_ALONG_SPEED = 0.1

TRAJECTORY = np.dtype(
    [
        ("kind", "i8"),
        ("point", "f8", (3,)),  # hold, steps' start, the centre of a circle or figure-eight
        ("smoothing_s", "f8"),
        ("n_steps", "i8"),
        ("step_time_s", "f8", (MAX_POSITION_STEPS,)),
        ("step_change", "f8", (MAX_POSITION_STEPS, 3)),
        ("start_s", "f8"),
        ("radius_m", "f8"),  # circle
        ("amplitude_m", "f8", (2,)),  # figure-eight: a, b
        ("omega_radps", "f8"),  # the phase rate once ramped up (signed)
        ("phase_rad", "f8"),
        ("ramp_s", "f8"),
        ("yaw_along", "i8"),
        ("yaw_rad", "f8"),
    ],
    align=True,
)


@dataclass(frozen=True)
class Trajectory:
    """A validated ``[trajectory]`` table (see the module docstring)."""

    kind: str
    point_m: tuple[float, float, float] = (0.0, 0.0, 1.5)
    steps: tuple[tuple[float, tuple[float, float, float]], ...] = ()
    smoothing_s: float = 0.5
    start_s: float = 0.0
    radius_m: float = 2.0
    amplitude_m: tuple[float, float] = (2.0, 1.0)
    speed_mps: float = 2.0
    phase_deg: float = 0.0
    ramp_s: float = 2.0
    yaw: str = "fixed"
    yaw_deg: float = 0.0

    @property
    def record(self) -> np.record:
        """The :data:`TRAJECTORY` record."""
        tr = new_record(TRAJECTORY)
        tr.kind = KINDS[self.kind]
        tr.point[:] = self.point_m
        tr.smoothing_s = self.smoothing_s
        tr.n_steps = len(self.steps)
        previous = np.array(self.point_m, dtype=float)
        for i, (t, p) in enumerate(self.steps):
            tr.step_time_s[i] = t
            tr.step_change[i] = np.asarray(p) - previous
            previous = np.asarray(p, dtype=float)
        tr.start_s = self.start_s
        tr.radius_m = self.radius_m
        tr.amplitude_m[:] = self.amplitude_m
        if self.kind == "circle":
            tr.omega_radps = self.speed_mps / self.radius_m
        elif self.kind == "figure_eight":
            a, b = self.amplitude_m
            # peak speed of (a w cos th, 2 b w cos 2th): at th = 0, w sqrt(a^2 + 4 b^2)
            tr.omega_radps = self.speed_mps / math.sqrt(a * a + 4.0 * b * b)
        tr.phase_rad = math.radians(self.phase_deg)
        tr.ramp_s = self.ramp_s
        tr.yaw_along = int(self.yaw == "along_path")
        tr.yaw_rad = math.radians(self.yaw_deg)
        return tr

    def at(self, t_s: float) -> np.ndarray:
        """``[p, v, a, j, yaw, yaw_rate]`` at ``t_s`` (for Python callers and tests)."""
        out = np.empty(TRAJ_SIZE)
        trajectory_into(float(t_s), self.record, out)
        return out


@nb.njit(cache=True, inline="always")
def _phase(t, tr):
    """The phase and its first three derivatives: the rate ramped by a quintic smoothstep."""
    tau = t - tr.start_s
    w, T = tr.omega_radps, tr.ramp_s
    if tau <= 0.0:
        return tr.phase_rad, 0.0, 0.0, 0.0
    if tau < T:
        u = tau / T
        s = u * u * u * (10.0 - 15.0 * u + 6.0 * u * u)
        ds = 30.0 * u * u * (1.0 - u) * (1.0 - u) / T
        dds = 60.0 * u * (1.0 - u) * (1.0 - 2.0 * u) / (T * T)
        # th = w * integral of s: T (u^4 (5/2 - 3u + u^2))
        integral = T * u * u * u * u * (2.5 - 3.0 * u + u * u)
        return tr.phase_rad + w * integral, w * s, w * ds, w * dds
    # after the ramp: the integral of s over the ramp is T / 2
    return tr.phase_rad + w * (0.5 * T + (tau - T)), w, 0.0, 0.0


@nb.njit(cache=True)
def trajectory_into(t, tr, out):
    """The trajectory at ``t`` into ``out`` (:data:`TRAJ_SIZE`)."""
    for i in range(TRAJ_SIZE):
        out[i] = 0.0
    for i in range(3):
        out[i] = tr.point[i]
    if tr.kind == STEPS:
        T = tr.smoothing_s
        for k in range(tr.n_steps):
            tau = t - tr.step_time_s[k]
            if tau < 0.0:
                continue
            if T > 0.0:
                x = tau / T
                e = math.exp(-x)
                f = 1.0 - (1.0 + x) * e
                df = x * e / T
                ddf = (1.0 - x) * e / (T * T)
                dddf = (x - 2.0) * e / (T * T * T)
            else:
                f, df, ddf, dddf = 1.0, 0.0, 0.0, 0.0
            for i in range(3):
                c = tr.step_change[k, i]
                out[i] += c * f
                out[3 + i] += c * df
                out[6 + i] += c * ddf
                out[9 + i] += c * dddf
    elif tr.kind == CIRCLE or tr.kind == FIGURE_EIGHT:
        th, d1, d2, d3 = _phase(t, tr)
        if tr.kind == CIRCLE:
            r = tr.radius_m
            c, s = math.cos(th), math.sin(th)
            out[0] += r * c
            out[1] += r * s
            # d/dt of (cos, sin) chains: first (-s, c) d1, second (-s, c) d2 - (c, s) d1^2, third
            # (-s, c) (d3 - d1^3) - 3 (c, s) d1 d2
            out[3], out[4] = -r * s * d1, r * c * d1
            out[6], out[7] = r * (-s * d2 - c * d1 * d1), r * (c * d2 - s * d1 * d1)
            out[9] = r * (-s * (d3 - d1 * d1 * d1) - 3.0 * c * d1 * d2)
            out[10] = r * (c * (d3 - d1 * d1 * d1) - 3.0 * s * d1 * d2)
        else:
            a, b = tr.amplitude_m[0], tr.amplitude_m[1]
            s1, c1 = math.sin(th), math.cos(th)
            s2, c2 = math.sin(2.0 * th), math.cos(2.0 * th)
            out[0] += a * s1
            out[1] += b * s2
            out[3] = a * c1 * d1
            out[4] = 2.0 * b * c2 * d1
            out[6] = a * (c1 * d2 - s1 * d1 * d1)
            out[7] = 2.0 * b * (c2 * d2 - 2.0 * s2 * d1 * d1)
            out[9] = a * (c1 * (d3 - d1 * d1 * d1) - 3.0 * s1 * d1 * d2)
            out[10] = 2.0 * b * (c2 * (d3 - 4.0 * d1 * d1 * d1) - 6.0 * s2 * d1 * d2)
    # yaw
    out[12], out[13] = tr.yaw_rad, 0.0
    if tr.yaw_along and (tr.kind == CIRCLE or tr.kind == FIGURE_EIGHT):
        # the path's tangent (dp/dth, the way it is flown): defined before the path starts moving
        th, d1, _, _ = _phase(t, tr)
        sign = 1.0 if tr.omega_radps > 0.0 else -1.0
        if tr.kind == CIRCLE:
            tx, ty = -math.sin(th), math.cos(th)
            dtx, dty = -math.cos(th), -math.sin(th)
        else:
            a, b = tr.amplitude_m[0], tr.amplitude_m[1]
            tx, ty = a * math.cos(th), 2.0 * b * math.cos(2.0 * th)
            dtx, dty = -a * math.sin(th), -4.0 * b * math.sin(2.0 * th)
        out[12] = math.atan2(sign * ty, sign * tx)
        out[13] = (tx * dty - ty * dtx) / (tx * tx + ty * ty) * d1
    elif tr.yaw_along:
        vx, vy, ax, ay = out[3], out[4], out[6], out[7]
        speed2 = vx * vx + vy * vy
        if speed2 > _MIN_ALONG_SPEED * _MIN_ALONG_SPEED:
            out[12] = math.atan2(vy, vx)
            out[13] = (vx * ay - vy * ax) / speed2
