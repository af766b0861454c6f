"""Reading a scenario's ``[trajectory]`` and ``[position_control]`` tables (``docs/scenarios.md``)."""

from __future__ import annotations

import math

from .._schema import TableReader
from ..control.position import PositionGains
from ..references.trajectory import (
    KINDS,
    MAX_POSITION_STEPS,
    MAX_WAYPOINTS,
    MAX_YAW_TURNS,
    MIN_LOOK_AT_M,
    YAW_POLICIES,
    Trajectory,
)

__all__ = ["read_position_gains", "read_trajectory"]

_YAW_KEYS = ("yaw", "yaw_deg", "yaw_turns", "look_at_m")
"""The keys of every kind."""
_PATH_KEYS = ("waypoints_m", "max_speed_mps", "max_accel_mps2", "start_s")
_KIND_KEYS = {
    "hold": ("point_m",),
    "steps": ("point_m", "steps", "smoothing_s"),
    "circle": ("center_m", "radius_m", "speed_mps", "phase_deg", "ramp_s", "start_s"),
    "figure_eight": ("center_m", "amplitude_m", "speed_mps", "phase_deg", "ramp_s", "start_s"),
    "waypoints": _PATH_KEYS,
    "mission": (*_PATH_KEYS, "takeoff_height_m", "land_m", "hover_s", "max_descent_speed_mps", "touchdown_speed_mps"),
}


def _waypoints(r: TableReader, least: int) -> tuple | None:
    raw = r.raw("waypoints_m")
    if raw is None:
        r.add_issue("waypoints_m", f"is required: a list of at least {least} [x, y, z] points (m)")
        return None
    ok = isinstance(raw, list) and least <= len(raw) <= MAX_WAYPOINTS
    ok = ok and all(
        isinstance(p, list) and len(p) == 3 and all(isinstance(c, (int, float)) and not isinstance(c, bool) for c in p)
        for p in raw
    )
    if not ok:
        r.add_issue(
            "waypoints_m", f"must be a list of {least} to {MAX_WAYPOINTS} [x, y, z] points (m), got {raw!r}"[:300]
        )
        return None
    points = tuple(tuple(float(c) for c in p) for p in raw)
    for i, p in enumerate(points):
        if not all(math.isfinite(c) and abs(c) <= 1e4 for c in p):
            r.add_issue(f"waypoints_m[{i}]", f"must be finite and within +-1e4 m, got {list(p)}")
            return None
    for i in range(1, len(points)):
        if math.dist(points[i], points[i - 1]) < 1e-3:
            r.add_issue(f"waypoints_m[{i}]", f"is within 1 mm of the previous point {list(points[i - 1])}")
            return None
    return points


def read_trajectory(
    r: TableReader, duration_s: float | None, start_m: tuple[float, float, float] | None = None
) -> Trajectory | None:
    """The validated ``[trajectory]`` table (``None`` with issues recorded when invalid);
    ``start_m`` is the vehicle's initial position (where a mission takes off)."""
    kind = r.string("kind", choices=tuple(KINDS))
    if kind is None:  # its keys are not called unknown as well: which are right depends on the kind
        for key in set().union(*_KIND_KEYS.values(), _YAW_KEYS):
            r.skip(key)
        r.finish()
        return None
    values: dict = {"kind": kind}
    for key in set().union(*_KIND_KEYS.values()) - set(_KIND_KEYS[kind]):
        if r.has(key):
            r.add_issue(key, f"is not a key of kind = {kind!r} (its keys: {', '.join(_KIND_KEYS[kind])}, yaw, yaw_deg)")
            r.skip(key)
            values["bad"] = True
    if kind in ("hold", "steps"):
        values["point_m"] = r.vector("point_m", 3, (0.0, 0.0, 1.5), ge=-1e4, le=1e4)
    elif kind in ("waypoints", "mission"):
        values["waypoints_m"] = _waypoints(r, 2 if kind == "waypoints" else 1)
        values["max_speed_mps"] = r.number("max_speed_mps", 2.0, gt=0.0, le=30.0)
        values["max_accel_mps2"] = r.number("max_accel_mps2", 2.0, gt=0.0, le=30.0)
        values["start_s"] = r.number("start_s", 0.0, ge=0.0, le=1e6)
        if _starts_before_the_end(r, values["start_s"], duration_s):
            values["bad"] = True
        if kind == "waypoints" and values["waypoints_m"] is not None:
            values["point_m"] = values["waypoints_m"][0]
        if kind == "mission":
            values["point_m"] = start_m
            values["takeoff_height_m"] = r.number("takeoff_height_m", 1.5, gt=0.1, le=1e3)
            values["land_m"] = r.vector("land_m", 3, start_m or (0.0, 0.0, 0.0), ge=-1e4, le=1e4)
            values["hover_s"] = r.number("hover_s", 1.0, ge=0.0, le=1e3)
            values["max_descent_speed_mps"] = r.number("max_descent_speed_mps", 0.8, gt=0.0, le=10.0)
            values["touchdown_speed_mps"] = r.number("touchdown_speed_mps", 0.2, gt=0.0, le=1.0)
            v_td, v_down = values["touchdown_speed_mps"], values["max_descent_speed_mps"]
            if v_td is not None and v_down is not None and v_td >= v_down:
                r.add_issue("touchdown_speed_mps", f"must be below max_descent_speed_mps = {v_down:g}, got {v_td:g}")
                values["bad"] = True
    else:
        values["point_m"] = r.vector("center_m", 3, (0.0, 0.0, 1.5), ge=-1e4, le=1e4)
        values["speed_mps"] = r.number("speed_mps", 2.0, ge=-50.0, le=50.0)
        if values["speed_mps"] == 0.0:
            r.add_issue("speed_mps", "must not be 0 (the path would never move)")
            values["bad"] = True
        values["phase_deg"] = r.number("phase_deg", 0.0, ge=-360.0, le=360.0)
        values["ramp_s"] = r.number("ramp_s", 2.0, gt=0.0, le=1e3)
        values["start_s"] = r.number("start_s", 0.0, ge=0.0, le=1e6)
        if _starts_before_the_end(r, values["start_s"], duration_s):
            values["bad"] = True
        elif None not in (values["ramp_s"], values["start_s"], duration_s, values["speed_mps"]):
            left = duration_s - values["start_s"]
            if values["ramp_s"] > left:
                r.warn(
                    "ramp_s",
                    f"= {values['ramp_s']:g} is longer than the run after start_s (duration_s - start_s = {left:g} s): "
                    f"the path never reaches speed_mps = {values['speed_mps']:g}",
                )
    if kind == "circle":
        values["radius_m"] = r.number("radius_m", 2.0, gt=0.0, le=1e4)
    if kind == "figure_eight":
        values["amplitude_m"] = r.vector("amplitude_m", 2, (2.0, 1.0), gt=0.0, le=1e4)
    if kind == "steps":
        values["smoothing_s"] = r.number("smoothing_s", 0.5, ge=0.0, le=1e3)
        steps = []
        tables = r.tables("steps")
        if not tables:
            if r.data.get("steps") in (None, []):  # not a list of tables: reported already
                r.add_issue("steps", "kind = 'steps' needs at least one [[trajectory.steps]] {time_s, position_m}")
            values["bad"] = True
        if len(tables) > MAX_POSITION_STEPS:
            r.add_issue("steps", f"at most {MAX_POSITION_STEPS} steps, got {len(tables)}")
            values["bad"] = True
        last = -math.inf
        before, before_key = values["point_m"], "point_m"
        for i, st in enumerate(tables):
            t = st.number("time_s", ge=0.0)
            p = st.vector("position_m", 3, ge=-1e4, le=1e4)
            st.finish()
            if t is None or p is None:
                values["bad"] = True
                continue
            if t <= last:
                st.add_issue("time_s", f"must be after the previous step's ({last:g} s), got {t:g}")
                values["bad"] = True
            if duration_s is not None and t >= duration_s:
                st.add_issue("time_s", f"must be < duration_s = {duration_s:g} (it would never act), got {t:g}")
                values["bad"] = True
            last = t
            if before is not None and math.dist(p, before) < 1e-6:
                st.add_issue(
                    "position_m",
                    f"must differ from the position before it ({before_key} = {_point(before)}): the step would do "
                    f"nothing, got {_point(p)}",
                )
                values["bad"] = True
            before, before_key = p, f"steps[{i}].position_m"
            steps.append((t, p))
        values["steps"] = tuple(steps)
    values["yaw"] = r.string("yaw", "fixed", choices=tuple(YAW_POLICIES))
    values["yaw_deg"] = r.number("yaw_deg", 0.0, ge=-180.0, le=180.0)
    if values["yaw"] != "fixed" and r.has("yaw_deg"):
        r.add_issue("yaw_deg", "is used only with yaw = 'fixed'")
        values["bad"] = True
    turns = r.tables("yaw_turns")
    if turns and values["yaw"] != "fixed":
        r.add_issue("yaw_turns", "are used only with yaw = 'fixed'")
        values["bad"] = True
    if len(turns) > MAX_YAW_TURNS:
        r.add_issue("yaw_turns", f"at most {MAX_YAW_TURNS} turns, got {len(turns)}")
        values["bad"] = True
    parsed = []
    for turn in turns:
        t0 = turn.number("time_s", ge=0.0)
        length = turn.number("duration_s", gt=0.0, le=1e3)
        change = turn.number("change_deg", ge=-3600.0, le=3600.0)
        turn.finish()
        if None in (t0, length, change):
            values["bad"] = True
            continue
        if change == 0.0:
            turn.add_issue("change_deg", "must not be 0 (the turn would do nothing)")
            values["bad"] = True
        if duration_s is not None and t0 >= duration_s:
            turn.add_issue("time_s", f"must be < duration_s = {duration_s:g} (it would never act), got {t0:g}")
            values["bad"] = True
        if parsed and t0 < parsed[-1][0] + parsed[-1][1]:
            end = parsed[-1][0] + parsed[-1][1]
            turn.add_issue("time_s", f"must be at or after the previous turn's end ({end:g} s), got {t0:g}")
            values["bad"] = True
        elif duration_s is not None and t0 + length > duration_s:
            turn.warn(
                None,
                f"ends at {t0 + length:g} s (time_s + duration_s), after duration_s = {duration_s:g}: the run ends "
                f"before the heading has turned by change_deg = {change:g}",
            )
        parsed.append((t0, length, change))
    values["yaw_turns"] = tuple(parsed)
    if values["yaw"] == "along_path" and kind == "hold":
        r.add_issue(
            "yaw",
            "must not be 'along_path' with kind = 'hold' (a held point never moves: there is no path to head "
            "along); give yaw = 'fixed' with yaw_deg",
        )
        values["bad"] = True
    if values["yaw"] == "look_at":
        values["look_at_m"] = r.vector("look_at_m", 2, ge=-1e4, le=1e4)
        point, target = values.get("point_m"), values["look_at_m"]
        if kind == "hold" and None not in (point, target) and math.dist(point[:2], target) <= MIN_LOOK_AT_M:
            r.add_issue(
                "look_at_m",
                f"must be more than {MIN_LOOK_AT_M:g} m from point_m horizontally (closer, the heading is undefined "
                f"and held at yaw_deg), got {list(target)}",
            )
            values["bad"] = True
    elif r.has("look_at_m"):
        r.add_issue("look_at_m", "is used only with yaw = 'look_at'")
        r.skip("look_at_m")
        values["bad"] = True
    r.finish()
    if values.pop("bad", False) or any(v is None for v in values.values()):
        return None
    trajectory = Trajectory(**values)
    try:
        trajectory.segments  # noqa: B018 (plan a waypoint path now: its problems are the file's)
    except ValueError as exc:
        r.add_issue("waypoints_m", str(exc))
        return None
    end = trajectory.end_s
    if kind in ("waypoints", "mission") and duration_s is not None and end > duration_s:
        what = "the path" if kind == "waypoints" else "the descent"
        start = trajectory.start_s
        since = f" from start_s = {start:g}, until {end:.2f} s" if start > 0.0 else ""
        r.add_issue(
            "waypoints_m",
            f"{what} needs {end - start:.2f} s at max_speed_mps = {trajectory.max_speed_mps:g} and max_accel_mps2 = "
            f"{trajectory.max_accel_mps2:g}{since}, longer than duration_s = {duration_s:g}",
        )
        return None
    return trajectory


def _point(p) -> str:
    return "[" + ", ".join(f"{c:g}" for c in p) + "]"


def _starts_before_the_end(r: TableReader, start_s: float | None, duration_s: float | None) -> bool:
    """An issue (and True) when the trajectory would start moving at or after the end of the run."""
    if start_s is not None and duration_s is not None and start_s >= duration_s:
        r.add_issue("start_s", f"must be < duration_s = {duration_s:g} (it would never move), got {start_s:g}")
        return True
    return False


def read_position_gains(r: TableReader, bandwidth_hz: float = PositionGains.bandwidth_hz) -> PositionGains | None:
    """The validated ``[position_control]`` table; ``bandwidth_hz`` is the default of the inner kind."""
    d = PositionGains(bandwidth_hz=bandwidth_hz)
    values = {
        "bandwidth_hz": r.number("bandwidth_hz", d.bandwidth_hz, gt=0.0, le=20.0),
        "k_p": r.number("k_p", None, ge=0.0, le=1e4),
        "k_v": r.number("k_v", None, ge=0.0, le=1e3),
        "k_i": r.number("k_i", None, ge=0.0, le=1e4),
        "integral_ratio": r.number("integral_ratio", d.integral_ratio, ge=0.0, lt=1.8),
        "integral_max_mps2": r.number("integral_max_mps2", d.integral_max_mps2, ge=0.0, le=50.0),
        "max_correction_speed_mps": r.number("max_correction_speed_mps", d.max_correction_speed_mps, gt=0.0, le=50.0),
        "max_feedback_accel_mps2": r.number("max_feedback_accel_mps2", d.max_feedback_accel_mps2, gt=0.0, le=100.0),
        "max_tilt_deg": r.number("max_tilt_deg", d.max_tilt_deg, gt=0.0, le=60.0),
        "lean_for_side_force": r.boolean("lean_for_side_force", True),
        "lean_tau_s": r.number("lean_tau_s", d.lean_tau_s, ge=0.0, le=10.0),
        "max_yaw_rate_degps": r.number("max_yaw_rate_degps", d.max_yaw_rate_degps, gt=0.0, le=1e3),
        "drag_feedforward": r.boolean("drag_feedforward", d.drag_feedforward),
        "wind_tau_s": r.number("wind_tau_s", d.wind_tau_s, ge=0.0, le=600.0),
        "max_wind_mps": r.number("max_wind_mps", d.max_wind_mps, gt=0.0, le=100.0),
    }
    if r.has("k_i") and r.has("integral_ratio"):
        r.add_issue(
            "integral_ratio", "cannot be given together with k_i (k_i = integral_ratio w^3 unless k_i is given)"
        )
        values["integral_ratio"] = None
    if values["drag_feedforward"] is False:
        for key in ("wind_tau_s", "max_wind_mps"):
            if r.has(key):
                r.add_issue(key, "is used only with drag_feedforward = true")
                values[key] = None
    if values["lean_for_side_force"] is False and r.has("lean_tau_s"):
        r.add_issue("lean_tau_s", "is used only with lean_for_side_force = true")
        values["lean_tau_s"] = None
    r.finish()
    required = [k for k in values if k not in ("k_p", "k_v", "k_i")]
    if any(values[k] is None for k in required) or any(r.has(k) and values[k] is None for k in ("k_p", "k_v", "k_i")):
        return None
    gains = PositionGains(**values)
    return gains if _loop_checked(r, gains) else None


def _loop_checked(r: TableReader, gains: PositionGains) -> bool:
    """Whether the gains make a stable loop (issues recorded otherwise): with a perfect inner loop
    each horizontal axis closes ``s^3 + k_v s^2 + k_p s + k_i``, stable (Routh-Hurwitz) for
    ``k_v > 0`` and ``k_p k_v > k_i >= 0`` (``k_p = k_i = 0``: a velocity loop, warned of)."""
    k_p, k_v, k_i = gains.resolved()
    if k_v <= 0.0:
        r.add_issue("k_v", f"must be > 0 (without velocity feedback the position loop is undamped), got {k_v:g}")
        return False
    if k_i > 0.0 and gains.integral_max_mps2 == 0.0 and r.has("k_i"):
        r.add_issue(
            "k_i",
            f"cannot be given together with integral_max_mps2 = 0 (which clamps the integral to nothing), got {k_i:g}",
        )
        return False
    if k_i > 0.0 and not k_p * k_v > k_i:
        why = "the position loop is unstable even with a perfect inner loop"
        given = {k: r.has(k) for k in ("k_i", "k_p", "k_v")}
        if given["k_i"] or not (given["k_p"] or given["k_v"]):
            r.add_issue("k_i", f"must be < k_p k_v = {k_p * k_v:.4g} (beyond it {why}), got {k_i:g}")
        elif given["k_p"]:
            r.add_issue("k_p", f"must be > k_i / k_v = {k_i / k_v:.4g} (k_i = {k_i:.4g}: below it {why}), got {k_p:g}")
        else:
            r.add_issue("k_v", f"must be > k_i / k_p = {k_i / k_p:.4g} (k_i = {k_i:.4g}: below it {why}), got {k_v:g}")
        return False
    if k_p == 0.0:
        r.warn("k_p", "= 0: position errors are never corrected (the loop holds only the velocity)")
    return True
