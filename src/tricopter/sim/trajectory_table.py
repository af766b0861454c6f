"""Reading a scenario's ``[trajectory]`` and ``[position_control]`` tables (``docs/scenarios.md``)."""

from __future__ import annotations

import math

from .._schema import TableReader
from ..control.position import PositionGains
from ..references.trajectory import KINDS, MAX_POSITION_STEPS, Trajectory

__all__ = ["read_position_gains", "read_trajectory"]

_KIND_KEYS = {
    "hold": ("point_m",),
    "steps": ("point_m", "steps", "smoothing_s"),
    "circle": ("center_m", "radius_m", "speed_mps", "phase_deg", "ramp_s", "start_s"),
    "figure_eight": ("center_m", "amplitude_m", "speed_mps", "phase_deg", "ramp_s", "start_s"),
}


def read_trajectory(r: TableReader, duration_s: float | None) -> Trajectory | None:
    """The validated ``[trajectory]`` table (``None`` with issues recorded when invalid)."""
    kind = r.string("kind", choices=tuple(KINDS))
    if kind is None:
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
    else:
        values["point_m"] = r.vector("center_m", 3, (0.0, 0.0, 1.5), ge=-1e4, le=1e4)
        values["speed_mps"] = r.number("speed_mps", 2.0, ge=-50.0, le=50.0)
        if values["speed_mps"] == 0.0:
            r.add_issue("speed_mps", "must not be 0 (the path would never move)")
            values["bad"] = True
        values["phase_deg"] = r.number("phase_deg", 0.0, ge=-360.0, le=360.0)
        values["ramp_s"] = r.number("ramp_s", 2.0, gt=0.0, le=1e3)
        values["start_s"] = r.number("start_s", 0.0, ge=0.0, le=1e6)
        if values["start_s"] is not None and duration_s is not None and values["start_s"] >= duration_s:
            r.add_issue(
                "start_s", f"must be < duration_s = {duration_s:g} (it would never move), got {values['start_s']:g}"
            )
            values["bad"] = True
    if kind == "circle":
        values["radius_m"] = r.number("radius_m", 2.0, gt=0.0, le=1e4)
    if kind == "figure_eight":
        values["amplitude_m"] = r.vector("amplitude_m", 2, (2.0, 1.0), gt=0.0, le=1e4)
    if kind == "steps":
        values["smoothing_s"] = r.number("smoothing_s", 0.5, ge=0.0, le=1e3)
        steps = []
        tables = r.tables("steps")
        if not tables:
            r.add_issue("steps", "kind = 'steps' needs at least one [[trajectory.steps]] {time_s, position_m}")
            values["bad"] = True
        if len(tables) > MAX_POSITION_STEPS:
            r.add_issue("steps", f"at most {MAX_POSITION_STEPS} steps, got {len(tables)}")
            values["bad"] = True
        last = -math.inf
        for st in tables:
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
            steps.append((t, p))
        values["steps"] = tuple(steps)
    values["yaw"] = r.string("yaw", "fixed", choices=("fixed", "along_path"))
    values["yaw_deg"] = r.number("yaw_deg", 0.0, ge=-180.0, le=180.0)
    if values["yaw"] == "along_path" and r.has("yaw_deg"):
        r.add_issue("yaw_deg", "is used only with yaw = 'fixed'")
        values["bad"] = True
    r.finish()
    if values.pop("bad", False) or any(v is None for v in values.values()):
        return None
    return Trajectory(**values)


def read_position_gains(r: TableReader) -> PositionGains | None:
    """The validated ``[position_control]`` table."""
    d = PositionGains()
    values = {
        "bandwidth_hz": r.number("bandwidth_hz", d.bandwidth_hz, gt=0.0, le=20.0),
        "k_p": r.number("k_p", None, ge=0.0, le=1e4),
        "k_v": r.number("k_v", None, ge=0.0, le=1e3),
        "k_i": r.number("k_i", None, ge=0.0, le=1e4),
        "integral_max_mps2": r.number("integral_max_mps2", d.integral_max_mps2, ge=0.0, le=50.0),
        "max_tilt_deg": r.number("max_tilt_deg", d.max_tilt_deg, gt=0.0, le=60.0),
        "lean_for_side_force": r.boolean("lean_for_side_force", True),
        "lean_tau_s": r.number("lean_tau_s", d.lean_tau_s, ge=0.0, le=10.0),
        "max_yaw_rate_degps": r.number("max_yaw_rate_degps", d.max_yaw_rate_degps, gt=0.0, le=1e3),
    }
    r.finish()
    required = (
        "bandwidth_hz", "integral_max_mps2", "max_tilt_deg", "lean_for_side_force", "lean_tau_s", "max_yaw_rate_degps"
    )  # fmt: skip
    if any(values[k] is None for k in required) or any(r.has(k) and values[k] is None for k in ("k_p", "k_v", "k_i")):
        return None
    return PositionGains(**values)
