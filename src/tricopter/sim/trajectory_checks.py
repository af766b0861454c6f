"""Where a scenario's ``[trajectory]`` meets its other tables: ``[initial]``, ``[termination]``,
``[position_control]`` and ``[metrics]``.

Refused: any point of the trajectory, or the minimum-snap path between waypoints, below the ground;
a mission that does not start and land on the ground, or touches down at the impact speed. Warned
of: a start far from the vehicle, accelerations beyond the position loop's tilt limit, a tilt limit
that the termination's cuts off, metrics measured after a mission's touchdown.
"""

from __future__ import annotations

import math

from .._schema import TableReader
from ..control.position import PositionGains
from ..errors import ValidationIssue
from ..params import VehicleParams
from ..references.trajectory import Trajectory

__all__ = ["check_trajectory_in_scenario"]

_GROUND_TOLERANCE_M = 0.01
"""How far from the ground a mission may start or land (m)."""
_FAR_START_M = 1.0
"""A trajectory starting farther than this from the vehicle is warned of."""


def _fmt_point(p) -> str:
    return "[" + ", ".join(f"{c:.4g}" for c in p) + "]"


def check_trajectory_in_scenario(
    r: TableReader,
    trajectory: Trajectory,
    start_m: tuple[float, float, float],
    gains: PositionGains | None,
    vehicle: VehicleParams | None,
    termination: tuple[float, float, float],
    from_s: float,
) -> None:
    """Check a read trajectory against the rest of its scenario; issues and warnings are recorded
    with ``r``, the trajectory's reader.

    Parameters
    ----------
    r : TableReader
        The reader of ``[trajectory]``.
    trajectory : Trajectory
        The trajectory it read.
    start_m : tuple of 3 float
        ``[initial] position_m`` (W, m).
    gains : PositionGains or None
        ``[position_control]``, if valid.
    vehicle : VehicleParams or None
        The true vehicle, if valid.
    termination : tuple of 3 float
        ``ground_z_m`` (m), ``ground_impact_speed_mps`` and ``max_tilt_deg`` of ``[termination]``.
    from_s : float
        ``[metrics] from_s``.
    """
    ground, impact, max_tilt_deg = termination
    where = f"termination.ground_z_m = {ground:g}"
    kind = trajectory.kind
    issues = len(r.issues)
    if kind == "mission":
        z0 = start_m[2]
        if abs(z0 - ground) > _GROUND_TOLERANCE_M:
            r.issues.append(
                ValidationIssue(
                    "initial.position_m",
                    f"height must be {where} for a mission (it takes off from the ground, to within "
                    f"{_GROUND_TOLERANCE_M:g} m), got {z0:g}",
                )
            )
        if r.has("land_m") and abs(trajectory.land_m[2] - ground) > _GROUND_TOLERANCE_M:
            r.add_issue(
                "land_m",
                f"height must be {where} (a mission lands on the ground, to within {_GROUND_TOLERANCE_M:g} m), "
                f"got {trajectory.land_m[2]:g}",
            )
        if trajectory.touchdown_speed_mps >= impact:
            r.add_issue(
                "touchdown_speed_mps",
                f"must be below termination.ground_impact_speed_mps = {impact:g} (a touchdown at it ends the run as "
                f"ground_impact), got {trajectory.touchdown_speed_mps:g}",
            )
    points = {
        "hold": [("point_m", trajectory.point_m)],
        "steps": [("point_m", trajectory.point_m)]
        + [(f"steps[{i}].position_m", p) for i, (_, p) in enumerate(trajectory.steps)],
        "circle": [("center_m", trajectory.point_m)],
        "figure_eight": [("center_m", trajectory.point_m)],
    }.get(kind, [(f"waypoints_m[{i}]", p) for i, p in enumerate(trajectory.waypoints_m)])
    for key, p in points:
        if p[2] < ground:
            r.issues.append(ValidationIssue(f"{r.path}.{key}", f"height must be >= {where}, got {p[2]:g}"))
    if len(r.issues) == issues and kind in ("waypoints", "mission"):
        z, t = trajectory.lowest_point()
        if z < ground - 1e-6:
            at = _fmt_point(trajectory.at(t)[:2])
            r.add_issue(
                "waypoints_m",
                f"the minimum-snap path dips to z = {z:.3g} at t = {t:.3g} s (x, y = {at}), below {where}: raise the "
                "waypoints near it or add one there",
            )
    if len(r.issues) > issues:
        return
    # what can be meant
    p0 = trajectory.at(0.0)[:3]
    away = math.dist(p0, start_m)
    if away > _FAR_START_M and gains is not None:
        r.warn(
            None,
            f"starts {away:.3g} m from initial.position_m = {_fmt_point(start_m)} (at {_fmt_point(p0)}): "
            f"the position loop first approaches it at up to position_control.max_correction_speed_mps = "
            f"{gains.max_correction_speed_mps:g} m/s",
        )
    if gains is not None and vehicle is not None:
        tilt = f"position_control.max_tilt_deg = {gains.max_tilt_deg:g}"
        reach = vehicle.gravity_mps2 * math.tan(math.radians(gains.max_tilt_deg))
        allows = f"more than the position loop's tilt limit allows (g tan({tilt}) = {reach:.3g} m/s²)"
        need = trajectory.peak_horizontal_accel_mps2()
        if need > reach * (1.0 + 1e-9):
            if kind == "circle":
                r.warn(
                    "radius_m",
                    f"= {trajectory.radius_m:g} at speed_mps = {trajectory.speed_mps:g} needs {need:.3g} m/s² of "
                    f"centripetal acceleration, {allows}: the vehicle cannot follow it",
                )
            elif kind == "figure_eight":
                r.warn(
                    "speed_mps",
                    f"= {trajectory.speed_mps:g} needs up to {need:.3g} m/s² on amplitude_m = "
                    f"{_fmt_point(trajectory.amplitude_m)}, {allows}: the vehicle cannot follow it",
                )
            elif kind in ("waypoints", "mission"):
                r.warn(
                    "max_accel_mps2",
                    f"= {trajectory.max_accel_mps2:g} lets the path accelerate at {need:.3g} m/s² horizontally, "
                    f"{allows}: the vehicle will lag the path",
                )
        if gains.max_tilt_deg >= max_tilt_deg:
            r.warnings.append(
                ValidationIssue(
                    "position_control.max_tilt_deg",
                    f"= {gains.max_tilt_deg:g} is not below termination.max_tilt_deg = {max_tilt_deg:g}: a tilt the "
                    "position loop may command ends the run (attitude_limit)",
                )
            )
    if kind == "mission" and from_s >= trajectory.end_s:
        r.warnings.append(
            ValidationIssue(
                "metrics.from_s",
                f"= {from_s:g} is after the mission's touchdown at {trajectory.end_s:.3g} s (the end of its descent): "
                "the errors are measured on the ground only",
            )
        )
