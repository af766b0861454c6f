"""Position trajectories: hold a point, smoothed position steps, a circle, a figure-eight,
minimum-snap paths through waypoints, and missions (take off, waypoints, land).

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

``waypoints``
    A minimum-snap path (:mod:`tricopter.references.min_snap`) from rest at the first waypoint
    through the others to rest at the last, starting at ``start_s``, timed so that its speed and
    acceleration stay within ``max_speed_mps`` and ``max_accel_mps2``; then it holds the last.
``mission``
    From the start (the vehicle's initial position, on the ground): a vertical take-off to
    ``takeoff_height_m`` above it, a hover of ``hover_s``, a minimum-snap path through the
    waypoints to the point ``takeoff_height_m`` above the landing point ``land_m``, a hover, and a
    descent (at most ``max_descent_speed_mps``) that reaches the ground at ``touchdown_speed_mps``
    and goes on below it at that speed (down to 0.5 m under the ground, where it stops), so that
    the vehicle touches down gently wherever its altitude loop lags. The position loop detects the
    landing from the estimate (:mod:`tricopter.control.position`) and the motors go to idle.

Yaw: ``"fixed"`` (``yaw_deg``, plus timed turns: each changes it by ``change_deg`` over
``duration_s`` from ``time_s`` along a quintic smoothstep, at most :data:`MAX_YAW_TURNS`);
``"along_path"``: a circle's or figure-eight's tangent in the direction it is flown (defined from
the start, before the path moves: start the vehicle with that heading), the direction of the
desired velocity otherwise (held below 0.1 m/s); or ``"look_at"``: towards the point
``look_at_m`` (held within 0.1 m of it horizontally).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numba as nb
import numpy as np

from ..params import new_record
from .min_snap import N_COEF, evaluate, lowest, timed_min_snap

__all__ = [
    "CIRCLE",
    "FIGURE_EIGHT",
    "HOLD",
    "MAX_POSITION_STEPS",
    "MAX_SEGMENTS",
    "MAX_WAYPOINTS",
    "MAX_YAW_TURNS",
    "MIN_LOOK_AT_M",
    "MISSION",
    "STEPS",
    "TRAJECTORY",
    "TRAJ_SIZE",
    "WAYPOINTS",
    "Trajectory",
    "trajectory_into",
]

HOLD, STEPS, CIRCLE, FIGURE_EIGHT, WAYPOINTS, MISSION = 1, 2, 3, 4, 5, 6
KINDS = {
    "hold": HOLD,
    "steps": STEPS,
    "circle": CIRCLE,
    "figure_eight": FIGURE_EIGHT,
    "waypoints": WAYPOINTS,
    "mission": MISSION,
}
MAX_POSITION_STEPS = 32
MAX_YAW_TURNS = 8
MAX_WAYPOINTS = 16
MAX_SEGMENTS = MAX_WAYPOINTS + 5
"""A mission's segments: take-off, hover, the path to above the landing point, hover, descent."""
YAW_FIXED, YAW_ALONG, YAW_LOOK_AT = 0, 1, 2
YAW_POLICIES = {"fixed": YAW_FIXED, "along_path": YAW_ALONG, "look_at": YAW_LOOK_AT}
DESCENT_BELOW_GROUND_M = 0.5
"""How far below the ground a mission's descent goes on before it stops."""
TRAJ_SIZE = 14
"""``trajectory_into``'s output: ``[p (3), v (3), a (3), j (3), yaw, yaw_rate]``."""
_MIN_ALONG_SPEED = 0.1
MIN_LOOK_AT_M = 0.1
"""Within this horizontal distance of ``look_at_m`` the heading is held (its direction undefined)."""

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
        ("yaw_mode", "i8"),  # YAW_FIXED, YAW_ALONG, YAW_LOOK_AT
        ("yaw_rad", "f8"),
        ("n_yaw_turns", "i8"),
        ("yaw_turn", "f8", (MAX_YAW_TURNS, 3)),  # start (s), duration (s), change (rad)
        ("look_at_m", "f8", (2,)),
        # waypoints and missions: polynomial segments from start_s on, in normalised time
        ("n_segments", "i8"),
        ("segment_t0_s", "f8", (MAX_SEGMENTS + 1,)),  # absolute start times, then the end
        ("segment_coef", "f8", (MAX_SEGMENTS, 3, N_COEF)),
        ("end_velocity", "f8", (3,)),  # after the last segment: p = end + v (t - t_end) ...
        ("floor_z_m", "f8"),  # ... until z reaches this (a mission's descent)
        # a mission's landing, detected by the position loop from the estimate
        ("land_from_s", "f8"),  # the descent's start (inf: no landing)
        ("land_z_m", "f8"),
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
    look_at_m: tuple[float, float] = (0.0, 0.0)
    yaw_turns: tuple[tuple[float, float, float], ...] = ()
    """``(time_s, duration_s, change_deg)`` each."""
    waypoints_m: tuple[tuple[float, float, float], ...] = ()
    max_speed_mps: float = 2.0
    max_accel_mps2: float = 2.0
    takeoff_height_m: float = 1.5
    land_m: tuple[float, float, float] | None = None
    hover_s: float = 1.0
    max_descent_speed_mps: float = 0.8
    touchdown_speed_mps: float = 0.2

    @cached_property
    def segments(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
        """A waypoint path's or mission's ``(t0_s (n + 1,), coef (n, 3, 8), end_velocity (3,),
        land_from_s)`` (empty for the other kinds; ``land_from_s`` inf without a landing).

        Raises
        ------
        ValueError
            Waypoints that coincide, or more than :data:`MAX_SEGMENTS` segments.
        """
        if self.kind not in ("waypoints", "mission"):
            return np.zeros(1), np.zeros((0, 3, N_COEF)), np.zeros(3), math.inf
        v_max, a_max = self.max_speed_mps, self.max_accel_mps2
        pieces: list[tuple[np.ndarray, np.ndarray]] = []  # (coef, durations)
        end_v = np.zeros(3)
        land_from = math.inf
        if self.kind == "waypoints":
            pieces.append(timed_min_snap(np.asarray(self.waypoints_m), v_max, a_max))
        else:
            start = np.asarray(self.point_m, dtype=float)
            land = np.asarray(self.land_m if self.land_m is not None else start, dtype=float)
            up = np.array([0.0, 0.0, self.takeoff_height_m])
            climb = min(v_max, self.max_descent_speed_mps * 2.0)
            pieces.append(timed_min_snap(np.array([start, start + up]), climb, a_max))
            if self.hover_s > 0.0:
                pieces.append(_hold(start + up, self.hover_s))
            route = [start + up]
            for w in (*self.waypoints_m, land + up):  # a waypoint above the start or the landing is one
                if np.linalg.norm(np.asarray(w) - route[-1]) > 1e-6:
                    route.append(np.asarray(w, dtype=float))
            if len(route) > 1:
                pieces.append(timed_min_snap(np.array(route), v_max, a_max))
            if self.hover_s > 0.0:
                pieces.append(_hold(land + up, self.hover_s))
            end_v = np.array([0.0, 0.0, -self.touchdown_speed_mps])
            pieces.append(timed_min_snap(np.array([land + up, land]), self.max_descent_speed_mps, a_max, end_v))
        coef = np.concatenate([c for c, _ in pieces])
        durations = np.concatenate([T for _, T in pieces])
        if coef.shape[0] > MAX_SEGMENTS:
            raise ValueError(f"at most {MAX_SEGMENTS} segments, got {coef.shape[0]}")
        t0 = self.start_s + np.concatenate([[0.0], np.cumsum(durations)])
        if self.kind == "mission":
            land_from = float(t0[-2])
        return t0, coef, end_v, land_from

    def lowest_point(self) -> tuple[float, float]:
        """The lowest height (m) the trajectory asks for and when (s): over a waypoint path or a
        mission until its last point (a mission's descent goes on below the ground on purpose),
        for the other kinds over their points (a circle's and figure-eight's centre; the steps'
        critically damped moves stay between the positions they join)."""
        if self.kind in ("waypoints", "mission"):
            t0, coef, _, _ = self.segments
            z, t = lowest(coef, np.diff(t0))
            return z, float(t0[0] + t)
        points = [(self.point_m[2], 0.0), *((p[2], t) for t, p in self.steps)]
        return min(points)

    def peak_horizontal_accel_mps2(self) -> float:
        """The largest horizontal acceleration the trajectory asks for (m/s^2): a circle's
        centripetal ``speed^2 / radius`` and a figure-eight's peak once the phase rate is ramped up,
        a waypoint path's or mission's sampled densely over its segments; 0 for a held point and
        for steps (their prefilter's acceleration is a transient, not a path to follow)."""
        if self.kind == "circle":
            return self.speed_mps**2 / self.radius_m
        if self.kind == "figure_eight":
            a, b = self.amplitude_m
            w2 = self.speed_mps**2 / (a * a + 4.0 * b * b)
            th = np.linspace(0.0, math.pi, 721)
            return float(w2 * np.max(np.hypot(a * np.sin(th), 4.0 * b * np.sin(2.0 * th))))
        if self.kind in ("waypoints", "mission"):
            t0, coef, _, _ = self.segments
            durations = np.diff(t0)
            u = np.linspace(0.0, 1.0, 65)
            peak = 0.0
            for i, T in enumerate(durations):
                acc = evaluate(coef[i : i + 1], durations[i : i + 1], u * T, 2)
                peak = max(peak, float(np.max(np.hypot(acc[:, 0], acc[:, 1]))))
            return peak
        return 0.0

    @property
    def end_s(self) -> float:
        """When a waypoint path or a mission's descent reaches its last point (``start_s`` for
        the other kinds)."""
        return float(self.segments[0][-1])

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
        tr.yaw_mode = YAW_POLICIES[self.yaw]
        tr.yaw_rad = math.radians(self.yaw_deg)
        tr.look_at_m[:] = self.look_at_m
        tr.n_yaw_turns = len(self.yaw_turns)
        for i, (t0, duration, change) in enumerate(self.yaw_turns):
            tr.yaw_turn[i] = (t0, duration, math.radians(change))
        t0, coef, end_v, land_from = self.segments
        n = coef.shape[0]
        tr.n_segments = n
        tr.segment_t0_s[: n + 1] = t0
        tr.segment_coef[:n] = coef
        tr.end_velocity[:] = end_v
        tr.floor_z_m = -math.inf
        tr.land_from_s, tr.land_z_m = land_from, -math.inf
        if self.kind == "mission":
            land_z = (self.land_m if self.land_m is not None else self.point_m)[2]
            tr.floor_z_m = land_z - DESCENT_BELOW_GROUND_M
            tr.land_z_m = land_z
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


@nb.njit(cache=True, inline="always")
def _segments_into(t, tr, out):
    """A waypoint path or mission at ``t``: the segment's polynomial, before the first the start,
    after the last the end point moving at ``end_velocity`` down to ``floor_z_m``."""
    n = tr.n_segments
    t0 = tr.segment_t0_s
    if t <= t0[0]:
        for a in range(3):
            out[a] = tr.segment_coef[0, a, 0]
        return
    if t >= t0[n]:
        c = tr.segment_coef[n - 1]
        v = tr.end_velocity
        tau = t - t0[n]
        moving = True
        if v[2] < 0.0:  # a descent stops at the floor
            end_z = 0.0
            for k in range(N_COEF):
                end_z += c[2, k]
            tau_stop = (tr.floor_z_m - end_z) / v[2]
            if tau >= tau_stop:
                tau, moving = tau_stop, False
        for a in range(3):
            end = 0.0
            for k in range(N_COEF):
                end += c[a, k]
            out[a] = end + v[a] * tau
            out[3 + a] = v[a] if moving else 0.0
        return
    i = 0
    while i < n - 1 and t >= t0[i + 1]:
        i += 1
    T = t0[i + 1] - t0[i]
    u = (t - t0[i]) / T
    c = tr.segment_coef[i]
    for a in range(3):
        # Horner for the value and the first three derivatives in u
        p = d1 = d2 = d3 = 0.0
        for k in range(N_COEF - 1, -1, -1):
            d3 = d3 * u + 3.0 * d2
            d2 = d2 * u + 2.0 * d1
            d1 = d1 * u + p
            p = p * u + c[a, k]
        out[a] = p
        out[3 + a] = d1 / T
        out[6 + a] = d2 / (T * T)
        out[9 + a] = d3 / (T * T * T)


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
    elif tr.kind == WAYPOINTS or tr.kind == MISSION:
        _segments_into(t, tr, out)
    # yaw
    out[12], out[13] = tr.yaw_rad, 0.0
    for k in range(tr.n_yaw_turns):
        tau = t - tr.yaw_turn[k, 0]
        if tau <= 0.0:
            continue
        T, change = tr.yaw_turn[k, 1], tr.yaw_turn[k, 2]
        if tau >= T:
            out[12] += change
        else:
            u = tau / T
            out[12] += change * u * u * u * (10.0 - 15.0 * u + 6.0 * u * u)
            out[13] += change * 30.0 * u * u * (1.0 - u) * (1.0 - u) / T
    if tr.yaw_mode == YAW_LOOK_AT:
        dx, dy = tr.look_at_m[0] - out[0], tr.look_at_m[1] - out[1]
        d2 = dx * dx + dy * dy
        if d2 > MIN_LOOK_AT_M * MIN_LOOK_AT_M:
            out[12] = math.atan2(dy, dx)
            out[13] = (dy * out[3] - dx * out[4]) / d2
    elif tr.yaw_mode == YAW_ALONG and (tr.kind == CIRCLE or tr.kind == FIGURE_EIGHT):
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
    elif tr.yaw_mode == YAW_ALONG:
        vx, vy, ax, ay = out[3], out[4], out[6], out[7]
        speed2 = vx * vx + vy * vy
        if speed2 > _MIN_ALONG_SPEED * _MIN_ALONG_SPEED:
            out[12] = math.atan2(vy, vx)
            out[13] = (vx * ay - vy * ax) / speed2


def _hold(point: np.ndarray, duration_s: float) -> tuple[np.ndarray, np.ndarray]:
    """A segment that holds ``point`` for ``duration_s`` (as :func:`timed_min_snap` returns)."""
    coef = np.zeros((1, 3, N_COEF))
    coef[0, :, 0] = point
    return coef, np.array([duration_s])
