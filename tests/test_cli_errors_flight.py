"""A corpus of bad inputs against the tables added since the first reliability work: free flight on
the flight sensors, the estimators, the trajectories and missions, the position loop, and the
``tracking`` command.

As :mod:`test_cli_errors`: each case changes a valid file (a free flight on flight sensors with an
ESKF and a trajectory, short so that a case that slips through is cheap to fly) one mistake at a
time and runs ``validate`` and ``run`` on it: exit 2, the key path named with the value and the
allowed range, no traceback, nothing flown and nothing written. A file that asks for something
that can be meant but will not do what it seems to (a trajectory starting metres away, a turn the
run cuts short) validates with a one-line warning naming the key.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from corpus import assert_refused, changed, cli, files, write
from tricopter.experiments import tracking

ROOT = Path(__file__).resolve().parents[1]

WAYPOINTS = {
    "kind": "waypoints",
    "waypoints_m": [[0.0, 0.0, 1.5], [0.5, 0.0, 1.5]],
    "max_speed_mps": 1.0,
    "max_accel_mps2": 2.0,
}
BASE = {
    "duration_s": 2.0,
    "dt_s": 0.002,
    "control_rate_hz": 250,
    "seed": 1,
    "mount": "free",
    "vehicle": {"preset": "jin2017"},
    "controller": {"kind": "cascaded_pid"},
    "initial": {"position_m": [0.0, 0.0, 1.5]},
    "sensors": {"kind": "flight", "position": {"source": "mocap"}},
    "estimator": {"kind": "eskf"},
    "trajectory": WAYPOINTS,
    "position_control": {"bandwidth_hz": 0.5},
}
HOLD = {"trajectory": {"kind": "hold", "point_m": [0.0, 0.0, 1.5]}}
STEPS = {
    "trajectory": {
        "kind": "steps",
        "point_m": [0.0, 0.0, 1.5],
        "steps": [{"time_s": 0.5, "position_m": [0.2, 0.0, 1.5]}, {"time_s": 1.0, "position_m": [0.2, 0.2, 1.5]}],
    }
}
CIRCLE = {
    "trajectory": {"kind": "circle", "center_m": [-1.0, 0.0, 1.5], "radius_m": 1.0, "speed_mps": 1.0, "ramp_s": 0.5}
}
EIGHT = {
    "trajectory": {
        "kind": "figure_eight",
        "center_m": [0.0, 0.0, 1.5],
        "amplitude_m": [1.0, 0.5],
        "speed_mps": 1.0,
        "ramp_s": 0.5,
    }
}
MISSION = {
    "duration_s": 10.0,
    "initial.position_m": [0.0, 0.0, 0.0],
    "trajectory": {"kind": "mission", "takeoff_height_m": 1.0, "waypoints_m": [[0.5, 0.0, 1.0]], "hover_s": 0.5},
}
GNSS_HOLD = {**HOLD, "duration_s": 0.5, "sensors.position": {"source": "gnss"}, "estimator": {"kind": "none"}}
"""A short hold on GNSS (10 Hz, 0.1 s latency) without an estimator, for the sensors' clocks."""
TURN = {"time_s": 0.5, "duration_s": 0.5, "change_deg": 45.0}

BASES = [
    ("waypoints", {}),
    ("hold", HOLD),
    ("steps", STEPS),
    ("circle", CIRCLE),
    ("figure_eight", EIGHT),
    ("mission", MISSION),
    ("gnss hold", GNSS_HOLD),
    ("yaw turn", {"trajectory.yaw_turns": [TURN]}),
    ("look_at", {"trajectory.yaw": "look_at", "trajectory.look_at_m": [3.0, 3.0]}),
    ("complementary", {"estimator": {"kind": "complementary"}}),
    ("test-bed sensors", {"sensors": ..., "estimator": ...}),
    ("a run shorter than the default sensors' periods", {**HOLD, "duration_s": 0.02}),
]


def _with(base: dict, **traj) -> dict:
    """``base`` with keys of its trajectory changed (``...`` deletes)."""
    return {**base, **{f"trajectory.{k}": v for k, v in traj.items()}}


def _mission(**traj) -> dict:
    return _with(MISSION, **traj)


# -- [trajectory], every kind -------------------------------------------------------------------
TRAJECTORY_CASES = [
    ("kind missing", {"trajectory": {}}, ["trajectory.kind is required", "'hold', 'steps', 'circle'"]),
    ("kind unknown", {"trajectory.kind": "spiral"}, ["trajectory.kind must be one of 'hold'", "got 'spiral'"]),
    ("kind not text", {"trajectory.kind": 3}, ["trajectory.kind must be one of", "got 3 (number)"]),
    ("not a table", {"trajectory": "circle"}, ["trajectory must be a table, got 'circle' (string)"]),
    ("unknown key", {"trajectory.speed": 1.0}, ["trajectory.speed is not a known key"]),
    (
        "a key of another kind",
        {"trajectory.radius_m": 2.0},
        ["trajectory.radius_m is not a key of kind = 'waypoints'", "waypoints_m"],
    ),
    ("yaw unknown", {"trajectory.yaw": "heading"}, ["trajectory.yaw must be one of 'fixed', 'along_path', 'look_at'"]),
    ("yaw_deg range", {"trajectory.yaw_deg": 200.0}, ["trajectory.yaw_deg must be in [-180, 180], got 200.0"]),
    ("yaw_deg nan", {"trajectory.yaw_deg": float("nan")}, ["trajectory.yaw_deg must be a finite number", "nan"]),
    (
        "yaw_deg with along_path",
        {"trajectory.yaw": "along_path", "trajectory.yaw_deg": 10.0},
        ["trajectory.yaw_deg is used only with yaw = 'fixed'"],
    ),
    (
        "yaw turns with along_path",
        {"trajectory.yaw": "along_path", "trajectory.yaw_turns": [TURN]},
        ["trajectory.yaw_turns are used only with yaw = 'fixed'"],
    ),
    (
        "yaw turn of nothing",
        {"trajectory.yaw_turns": [{**TURN, "change_deg": 0.0}]},
        ["trajectory.yaw_turns[0].change_deg must not be 0"],
    ),
    (
        "yaw turn after the end",
        {"trajectory.yaw_turns": [{**TURN, "time_s": 3.0}]},
        ["trajectory.yaw_turns[0].time_s must be < duration_s = 2", "got 3"],
    ),
    (
        "yaw turn of no time",
        {"trajectory.yaw_turns": [{**TURN, "duration_s": 0.0}]},
        ["trajectory.yaw_turns[0].duration_s must be in (0, 1000], got 0.0"],
    ),
    (
        "yaw turns overlapping",
        {"trajectory.yaw_turns": [TURN, {**TURN, "time_s": 0.7}]},
        ["trajectory.yaw_turns[1].time_s must be at or after the previous turn's end (1 s), got 0.7"],
    ),
    (
        "yaw turn too far",
        {"trajectory.yaw_turns": [{**TURN, "change_deg": 4000.0}]},
        ["trajectory.yaw_turns[0].change_deg must be in [-3600, 3600], got 4000.0"],
    ),
    (
        "too many yaw turns",
        {"trajectory.yaw_turns": [{**TURN, "time_s": 0.1 * i, "duration_s": 0.05} for i in range(9)]},
        ["trajectory.yaw_turns at most 8 turns, got 9"],
    ),
    (
        "yaw turn unknown key",
        {"trajectory.yaw_turns": [{**TURN, "rate_degps": 1.0}]},
        ["trajectory.yaw_turns[0].rate_degps is not a known key"],
    ),
    (
        "yaw turn without change",
        {"trajectory.yaw_turns": [{"time_s": 0.5, "duration_s": 0.5}]},
        ["trajectory.yaw_turns[0].change_deg is required"],
    ),
    ("yaw turns not tables", {"trajectory.yaw_turns": [1.0]}, ["trajectory.yaw_turns must be an array of tables"]),
    ("look_at without a point", {"trajectory.yaw": "look_at"}, ["trajectory.look_at_m is required"]),
    (
        "look_at point without look_at",
        {"trajectory.look_at_m": [1.0, 1.0]},
        ["trajectory.look_at_m is used only with yaw = 'look_at'"],
    ),
    (
        "look_at point of three",
        {"trajectory.yaw": "look_at", "trajectory.look_at_m": [1.0, 1.0, 1.0]},
        ["trajectory.look_at_m must be an array of 2 numbers, each in [-10000, 10000]"],
    ),
    # hold
    (
        "hold point of two",
        _with(HOLD, point_m=[0.0, 1.5]),
        ["trajectory.point_m must be an array of 3 numbers, each in [-10000, 10000], got [0.0, 1.5]"],
    ),
    (
        "hold point nan",
        _with(HOLD, point_m=[0.0, 0.0, float("nan")]),
        ["trajectory.point_m[2] must be a finite number (in [-10000, 10000]), got nan"],
    ),
    (
        "hold point inf",
        _with(HOLD, point_m=[float("inf"), 0.0, 1.5]),
        ["trajectory.point_m[0] must be a finite number", "got inf"],
    ),
    ("hold point text", _with(HOLD, point_m=["x", 0.0, 1.5]), ["trajectory.point_m[0] must be a number, got 'x'"]),
    (
        "hold point beyond the range",
        _with(HOLD, point_m=[1e5, 0.0, 1.5]),
        ["trajectory.point_m[0] must be in [-10000, 10000], got 100000.0"],
    ),
    (
        "hold below the ground",
        _with(HOLD, point_m=[0.0, 0.0, -1.0]),
        ["trajectory.point_m height must be >= termination.ground_z_m = 0, got -1"],
    ),
    (
        "hold below a raised ground",
        {**_with(HOLD, point_m=[0.0, 0.0, 1.5]), "termination.ground_z_m": 2.0, "initial.position_m": [0.0, 0.0, 2.0]},
        ["trajectory.point_m height must be >= termination.ground_z_m = 2, got 1.5"],
    ),
    (
        "hold headed along no path",
        _with(HOLD, yaw="along_path"),
        ["trajectory.yaw must not be 'along_path' with kind = 'hold'", "yaw = 'fixed'"],
    ),
    (
        "hold looking at itself",
        _with(HOLD, yaw="look_at", look_at_m=[0.0, 0.05]),
        ["trajectory.look_at_m must be more than 0.1 m from point_m horizontally", "got [0.0, 0.05]"],
    ),
    # steps
    ("steps missing", _with(STEPS, steps=...), ["trajectory.steps kind = 'steps' needs at least one"]),
    ("steps empty", _with(STEPS, steps=[]), ["trajectory.steps kind = 'steps' needs at least one"]),
    ("steps not tables", _with(STEPS, steps=[1, 2]), ["trajectory.steps must be an array of tables"]),
    (
        "step without a time",
        _with(STEPS, steps=[{"position_m": [0.2, 0.0, 1.5]}]),
        ["trajectory.steps[0].time_s is required"],
    ),
    (
        "step at a negative time",
        _with(STEPS, steps=[{"time_s": -0.5, "position_m": [0.2, 0.0, 1.5]}]),
        ["trajectory.steps[0].time_s must be >= 0, got -0.5"],
    ),
    (
        "step after the end",
        _with(STEPS, steps=[{"time_s": 3.0, "position_m": [0.2, 0.0, 1.5]}]),
        ["trajectory.steps[0].time_s must be < duration_s = 2", "got 3"],
    ),
    (
        "steps out of order",
        _with(
            STEPS,
            steps=[{"time_s": 1.0, "position_m": [0.2, 0.0, 1.5]}, {"time_s": 0.5, "position_m": [0.4, 0.0, 1.5]}],
        ),
        ["trajectory.steps[1].time_s must be after the previous step's (1 s), got 0.5"],
    ),
    (
        "step position of two",
        _with(STEPS, steps=[{"time_s": 0.5, "position_m": [0.2, 1.5]}]),
        ["trajectory.steps[0].position_m must be an array of 3 numbers"],
    ),
    (
        "step below the ground",
        _with(STEPS, steps=[{"time_s": 0.5, "position_m": [0.2, 0.0, -0.5]}]),
        ["trajectory.steps[0].position_m height must be >= termination.ground_z_m = 0, got -0.5"],
    ),
    (
        "step start below the ground",
        _with(STEPS, point_m=[0.0, 0.0, -0.2]),
        ["trajectory.point_m height must be >= termination.ground_z_m = 0, got -0.2"],
    ),
    (
        "step to where it is",
        _with(STEPS, steps=[{"time_s": 0.5, "position_m": [0.0, 0.0, 1.5]}]),
        ["trajectory.steps[0].position_m must differ from the position before it (point_m = [0, 0, 1.5])"],
    ),
    (
        "step repeating the previous",
        _with(
            STEPS,
            steps=[{"time_s": 0.5, "position_m": [0.2, 0.0, 1.5]}, {"time_s": 1.0, "position_m": [0.2, 0.0, 1.5]}],
        ),
        ["trajectory.steps[1].position_m must differ from the position before it (steps[0].position_m"],
    ),
    (
        "step unknown key",
        _with(STEPS, steps=[{"time_s": 0.5, "position_m": [0.2, 0.0, 1.5], "yaw_deg": 3.0}]),
        ["trajectory.steps[0].yaw_deg is not a known key"],
    ),
    (
        "too many steps",
        _with(STEPS, steps=[{"time_s": 0.05 * i, "position_m": [0.01 * (i + 1), 0.0, 1.5]} for i in range(33)]),
        ["trajectory.steps at most 32 steps, got 33"],
    ),
    ("smoothing negative", _with(STEPS, smoothing_s=-1.0), ["trajectory.smoothing_s must be in [0, 1000], got -1.0"]),
    ("smoothing nan", _with(STEPS, smoothing_s=float("nan")), ["trajectory.smoothing_s must be a finite number"]),
    # circle
    ("circle radius zero", _with(CIRCLE, radius_m=0.0), ["trajectory.radius_m must be in (0, 10000], got 0.0"]),
    ("circle radius negative", _with(CIRCLE, radius_m=-1.0), ["trajectory.radius_m must be in (0, 10000], got -1.0"]),
    ("circle speed zero", _with(CIRCLE, speed_mps=0.0), ["trajectory.speed_mps must not be 0"]),
    ("circle speed huge", _with(CIRCLE, speed_mps=80.0), ["trajectory.speed_mps must be in [-50, 50], got 80.0"]),
    ("circle ramp zero", _with(CIRCLE, ramp_s=0.0), ["trajectory.ramp_s must be in (0, 1000], got 0.0"]),
    (
        "circle start after the end",
        _with(CIRCLE, start_s=5.0),
        ["trajectory.start_s must be < duration_s = 2 (it would never move), got 5"],
    ),
    ("circle start negative", _with(CIRCLE, start_s=-1.0), ["trajectory.start_s must be in [0, 1e+06], got -1.0"]),
    ("circle phase", _with(CIRCLE, phase_deg=400.0), ["trajectory.phase_deg must be in [-360, 360], got 400.0"]),
    (
        "circle below the ground",
        _with(CIRCLE, center_m=[-1.0, 0.0, -0.5]),
        ["trajectory.center_m height must be >= termination.ground_z_m = 0, got -0.5"],
    ),
    ("circle centre of two", _with(CIRCLE, center_m=[-1.0, 0.0]), ["trajectory.center_m must be an array of 3"]),
    ("circle with point_m", _with(CIRCLE, point_m=[0.0, 0.0, 1.5]), ["trajectory.point_m is not a key of kind"]),
    ("circle with amplitude", _with(CIRCLE, amplitude_m=[1.0, 1.0]), ["trajectory.amplitude_m is not a key of kind"]),
    # figure-eight
    (
        "eight amplitude of one",
        _with(EIGHT, amplitude_m=[1.0]),
        ["trajectory.amplitude_m must be an array of 2 numbers, each in (0, 10000], got [1.0]"],
    ),
    (
        "eight amplitude zero",
        _with(EIGHT, amplitude_m=[1.0, 0.0]),
        ["trajectory.amplitude_m[1] must be in (0, 10000], got 0.0"],
    ),
    (
        "eight below the ground",
        _with(EIGHT, center_m=[0.0, 0.0, -2.0]),
        ["trajectory.center_m height must be >= termination.ground_z_m = 0, got -2"],
    ),
    ("eight with radius", _with(EIGHT, radius_m=1.0), ["trajectory.radius_m is not a key of kind = 'figure_eight'"]),
    ("eight speed zero", _with(EIGHT, speed_mps=0.0), ["trajectory.speed_mps must not be 0"]),
    # waypoints
    (
        "waypoints missing",
        {"trajectory.waypoints_m": ...},
        ["trajectory.waypoints_m is required: a list of at least 2 [x, y, z] points (m)"],
    ),
    (
        "waypoints empty",
        {"trajectory.waypoints_m": []},
        ["trajectory.waypoints_m must be a list of 2 to 16 [x, y, z] points (m), got []"],
    ),
    (
        "one waypoint",
        {"trajectory.waypoints_m": [[0.0, 0.0, 1.5]]},
        ["trajectory.waypoints_m must be a list of 2 to 16", "got [[0.0, 0.0, 1.5]]"],
    ),
    (
        "too many waypoints",
        {"trajectory.waypoints_m": [[0.1 * i, 0.0, 1.5] for i in range(17)]},
        ["trajectory.waypoints_m must be a list of 2 to 16"],
    ),
    (
        "waypoint of two",
        {"trajectory.waypoints_m": [[0.0, 0.0, 1.5], [0.5, 1.5]]},
        ["trajectory.waypoints_m must be a list of 2 to 16 [x, y, z] points", "[0.5, 1.5]"],
    ),
    (
        "waypoint text",
        {"trajectory.waypoints_m": [[0.0, 0.0, 1.5], [0.5, "a", 1.5]]},
        ["trajectory.waypoints_m must be a list of 2 to 16 [x, y, z] points", "'a'"],
    ),
    (
        "waypoint boolean",
        {"trajectory.waypoints_m": [[0.0, 0.0, 1.5], [0.5, True, 1.5]]},
        ["trajectory.waypoints_m must be a list of 2 to 16 [x, y, z] points", "True"],
    ),
    (
        "waypoints not a list",
        {"trajectory.waypoints_m": "a, b"},
        ["trajectory.waypoints_m must be a list of 2 to 16", "'a, b'"],
    ),
    (
        "waypoint nan",
        {"trajectory.waypoints_m": [[0.0, 0.0, 1.5], [float("nan"), 0.0, 1.5]]},
        ["trajectory.waypoints_m[1] must be finite and within +-1e4 m, got [nan, 0.0, 1.5]"],
    ),
    (
        "waypoint inf",
        {"trajectory.waypoints_m": [[0.0, 0.0, 1.5], [0.5, 0.0, float("inf")]]},
        ["trajectory.waypoints_m[1] must be finite and within +-1e4 m, got [0.5, 0.0, inf]"],
    ),
    (
        "waypoint beyond the range",
        {"trajectory.waypoints_m": [[0.0, 0.0, 1.5], [2e4, 0.0, 1.5]]},
        ["trajectory.waypoints_m[1] must be finite and within +-1e4 m, got [20000.0, 0.0, 1.5]"],
    ),
    (
        "waypoint repeated",
        {"trajectory.waypoints_m": [[0.0, 0.0, 1.5], [0.5, 0.0, 1.5], [0.5, 0.0, 1.5]]},
        ["trajectory.waypoints_m[2] is within 1 mm of the previous point [0.5, 0.0, 1.5]"],
    ),
    (
        "waypoint below the ground",
        {"duration_s": 8.0, "trajectory.waypoints_m": [[0.0, 0.0, 1.5], [0.5, 0.0, -1.0]]},
        ["trajectory.waypoints_m[1] height must be >= termination.ground_z_m = 0, got -1"],
    ),
    (
        "path dips below the ground between waypoints",
        {"duration_s": 8.0, "trajectory.waypoints_m": [[0.0, 0.0, 1.5], [0.5, 0.0, 0.2], [2.5, 0.0, 0.2]]},
        [
            "trajectory.waypoints_m the minimum-snap path dips to z = -0.0779 at t = 3.89 s",
            "below termination.ground_z_m = 0",
        ],
    ),
    ("speed limit zero", {"trajectory.max_speed_mps": 0.0}, ["trajectory.max_speed_mps must be in (0, 30], got 0.0"]),
    (
        "speed limit negative",
        {"trajectory.max_speed_mps": -1.0},
        ["trajectory.max_speed_mps must be in (0, 30], got -1.0"],
    ),
    ("speed limit huge", {"trajectory.max_speed_mps": 100.0}, ["trajectory.max_speed_mps must be in (0, 30]"]),
    ("accel limit zero", {"trajectory.max_accel_mps2": 0.0}, ["trajectory.max_accel_mps2 must be in (0, 30], got 0.0"]),
    (
        "accel limit nan",
        {"trajectory.max_accel_mps2": float("nan")},
        ["trajectory.max_accel_mps2 must be a finite number", "nan"],
    ),
    (
        "path longer than the run",
        {"trajectory.waypoints_m": [[0.0, 0.0, 1.5], [3.0, 0.0, 1.5]]},
        ["trajectory.waypoints_m the path needs", "longer than duration_s = 2"],
    ),
    (
        "path starting after the end",
        {"trajectory.start_s": 5.0},
        ["trajectory.start_s must be < duration_s = 2 (it would never move), got 5"],
    ),
    ("path start negative", {"trajectory.start_s": -1.0}, ["trajectory.start_s must be in [0, 1e+06], got -1.0"]),
    ("waypoints with smoothing", {"trajectory.smoothing_s": 1.0}, ["trajectory.smoothing_s is not a key of kind"]),
    # mission
    (
        "mission in the air",
        {**MISSION, "duration_s": 16.0, "initial.position_m": [0.0, 0.0, 1.5]},
        ["initial.position_m height must be termination.ground_z_m = 0 for a mission", "got 1.5"],
    ),
    (
        "mission above a raised ground",
        {**MISSION, "termination.ground_z_m": -0.5},
        ["initial.position_m height must be termination.ground_z_m = -0.5 for a mission", "got 0"],
    ),
    (
        "mission landing below the ground",
        _mission(land_m=[0.0, 0.0, -1.0]),
        ["trajectory.land_m height must be termination.ground_z_m = 0 (a mission lands on the ground", "got -1"],
    ),
    (
        "mission landing in the air",
        _mission(land_m=[1.0, 0.0, 1.0]),
        ["trajectory.land_m height must be termination.ground_z_m = 0", "got 1"],
    ),
    (
        "mission waypoint below the ground",
        {**_mission(waypoints_m=[[0.5, 0.0, -0.5]]), "duration_s": 16.0},
        ["trajectory.waypoints_m[0] height must be >= termination.ground_z_m = 0, got -0.5"],
    ),
    (
        "mission path dips below the ground",
        {**_mission(waypoints_m=[[0.5, 0.0, 0.2], [2.5, 0.0, 0.2]]), "duration_s": 16.0},
        ["trajectory.waypoints_m the minimum-snap path dips to z = -", "below termination.ground_z_m = 0"],
    ),
    (
        "mission waypoints empty",
        _mission(waypoints_m=[]),
        ["trajectory.waypoints_m must be a list of 1 to 16 [x, y, z] points (m), got []"],
    ),
    (
        "mission waypoints missing",
        _mission(waypoints_m=...),
        ["trajectory.waypoints_m is required: a list of at least 1"],
    ),
    (
        "mission take-off too low",
        _mission(takeoff_height_m=0.05),
        ["trajectory.takeoff_height_m must be in (0.1, 1000], got 0.05"],
    ),
    ("mission hover negative", _mission(hover_s=-1.0), ["trajectory.hover_s must be in [0, 1000], got -1.0"]),
    (
        "mission descent speed zero",
        _mission(max_descent_speed_mps=0.0),
        ["trajectory.max_descent_speed_mps must be in (0, 10], got 0.0"],
    ),
    (
        "mission touchdown faster than the descent",
        _mission(touchdown_speed_mps=0.9),
        ["trajectory.touchdown_speed_mps must be below max_descent_speed_mps = 0.8, got 0.9"],
    ),
    (
        "mission touchdown an impact",
        {**_mission(touchdown_speed_mps=0.2), "termination.ground_impact_speed_mps": 0.15},
        ["trajectory.touchdown_speed_mps must be below termination.ground_impact_speed_mps = 0.15", "got 0.2"],
    ),
    (
        "mission touchdown zero",
        _mission(touchdown_speed_mps=0.0),
        ["trajectory.touchdown_speed_mps must be in (0, 1], got 0.0"],
    ),
    (
        "mission longer than the run",
        {**MISSION, "duration_s": 5.0},
        ["trajectory.waypoints_m the descent needs", "longer than duration_s = 5"],
    ),
    (
        "mission with a centre",
        _mission(center_m=[0.0, 0.0, 1.0]),
        ["trajectory.center_m is not a key of kind = 'mission'"],
    ),
    ("mission landing of two", _mission(land_m=[0.0, 0.0]), ["trajectory.land_m must be an array of 3 numbers"]),
    (
        "mission landing nan",
        _mission(land_m=[0.0, float("nan"), 0.0]),
        ["trajectory.land_m[1] must be a finite number", "nan"],
    ),
]

# -- [position_control] -------------------------------------------------------------------------
POSITION_CASES = [
    (
        "without a trajectory",
        {"trajectory": ..., "reference": {"altitude_m": 1.5}},
        ["position_control is used only with a [trajectory]"],
    ),
    ("not a table", {"position_control": 0.5}, ["position_control must be a table, got 0.5 (number)"]),
    ("unknown key", {"position_control.kp": 1.0}, ["position_control.kp is not a known key"]),
    ("bandwidth zero", {"position_control.bandwidth_hz": 0.0}, ["position_control.bandwidth_hz must be in (0, 20]"]),
    ("bandwidth huge", {"position_control.bandwidth_hz": 50.0}, ["position_control.bandwidth_hz", "got 50.0"]),
    ("bandwidth text", {"position_control.bandwidth_hz": "fast"}, ["position_control.bandwidth_hz", "'fast' (string)"]),
    ("k_p negative", {"position_control.k_p": -1.0}, ["position_control.k_p must be in [0, 10000], got -1.0"]),
    ("k_v huge", {"position_control.k_v": 1e4}, ["position_control.k_v must be in [0, 1000], got 10000.0"]),
    (
        "k_v zero",
        {"position_control.k_v": 0.0},
        ["position_control.k_v must be > 0 (without velocity feedback the position loop is undamped), got 0"],
    ),
    (
        "k_i beyond stability",
        {"position_control.k_i": 100.0},
        ["position_control.k_i must be < k_p k_v = ", "unstable", "got 100"],
    ),
    (
        "k_i without the integral's room",
        {"position_control.k_i": 0.5, "position_control.integral_max_mps2": 0.0},
        ["position_control.k_i cannot be given together with integral_max_mps2 = 0", "got 0.5"],
    ),
    ("k_i nan", {"position_control.k_i": float("nan")}, ["position_control.k_i must be a finite number"]),
    (
        "integral ratio unstable",
        {"position_control.integral_ratio": 2.0},
        ["position_control.integral_ratio must be in [0, 1.8)", "got 2.0"],
    ),
    (
        "integral ratio with k_i",
        {"position_control.integral_ratio": 0.2, "position_control.k_i": 1.0},
        ["position_control.integral_ratio cannot be given together with k_i"],
    ),
    (
        "wind time without the drag feed-forward",
        {"position_control.drag_feedforward": False, "position_control.wind_tau_s": 1.0},
        ["position_control.wind_tau_s is used only with drag_feedforward = true"],
    ),
    ("wind time negative", {"position_control.wind_tau_s": -1.0}, ["position_control.wind_tau_s must be in [0, 600]"]),
    ("max wind zero", {"position_control.max_wind_mps": 0.0}, ["position_control.max_wind_mps must be in (0, 100]"]),
    (
        "drag feed-forward text",
        {"position_control.drag_feedforward": "yes"},
        ["position_control.drag_feedforward", "'yes'"],
    ),
    ("tilt limit huge", {"position_control.max_tilt_deg": 80.0}, ["position_control.max_tilt_deg must be in (0, 60]"]),
    ("tilt limit zero", {"position_control.max_tilt_deg": 0.0}, ["position_control.max_tilt_deg", "got 0.0"]),
    (
        "correction speed zero",
        {"position_control.max_correction_speed_mps": 0.0},
        ["position_control.max_correction_speed_mps must be in (0, 50], got 0.0"],
    ),
    (
        "feedback accel negative",
        {"position_control.max_feedback_accel_mps2": -1.0},
        ["position_control.max_feedback_accel_mps2 must be in (0, 100], got -1.0"],
    ),
    (
        "integral limit negative",
        {"position_control.integral_max_mps2": -1.0},
        ["position_control.integral_max_mps2 must be in [0, 50], got -1.0"],
    ),
    ("lean tau negative", {"position_control.lean_tau_s": -1.0}, ["position_control.lean_tau_s must be in [0, 10]"]),
    (
        "lean tau without the lean",
        {"position_control.lean_for_side_force": False, "position_control.lean_tau_s": 0.5},
        ["position_control.lean_tau_s is used only with lean_for_side_force = true"],
    ),
    (
        "lean not a boolean",
        {"position_control.lean_for_side_force": "yes"},
        ["position_control.lean_for_side_force must be true or false, got 'yes'"],
    ),
    (
        "yaw rate zero",
        {"position_control.max_yaw_rate_degps": 0.0},
        ["position_control.max_yaw_rate_degps must be in (0, 1000], got 0.0"],
    ),
]

# -- [sensors] kind = "flight" ------------------------------------------------------------------
SENSOR_CASES = [
    ("kind unknown", {"sensors.kind": "lidar"}, ["sensors.kind must be one of 'testbed', 'flight', got 'lidar'"]),
    ("noiseless text", {"sensors.noiseless": "yes"}, ["sensors.noiseless must be true or false, got 'yes'"]),
    (
        "test-bed key",
        {"sensors.yaw_white_deg": 0.1},
        ["sensors.yaw_white_deg is a key of the test bed's sensors (kind = 'testbed')"],
    ),
    (
        "flight table with the test bed",
        {"sensors": {"position": {"source": "gnss"}}, "estimator": ...},
        ["sensors.position is a table of the flight sensors: give kind = 'flight'"],
    ),
    ("imu not a table", {"sensors.imu": 500.0}, ["sensors.imu must be a table, got 500.0 (number)"]),
    (
        "imu slower than the controller",
        {"sensors.imu": {"rate_hz": 100.0}},
        ["sensors.imu.rate_hz must be >= control_rate_hz = 250", "got 100"],
    ),
    (
        "imu faster than the plant",
        {"sensors.imu": {"rate_hz": 1000.0}},
        ["sensors.imu.rate_hz must be in [0.1, 500], got 1000.0"],
    ),
    (
        "imu noise nan",
        {"sensors.imu": {"gyro_noise_density_radps_rthz": float("nan")}},
        ["sensors.imu.gyro_noise_density_radps_rthz must be a finite number (in [0, 1000]), got nan"],
    ),
    (
        "imu bias tau too short",
        {"sensors.imu": {"bias_model": "gauss_markov", "bias_tau_s": 0.0}},
        ["sensors.imu.bias_tau_s must be in [0.001, 1e+07], got 0.0"],
    ),
    (
        "imu walk with gauss-markov",
        {"sensors.imu": {"bias_model": "gauss_markov", "gyro_bias_walk_radps_rts": 1e-5}},
        ["sensors.imu.gyro_bias_walk_radps_rts is used only with bias_model = 'random_walk'"],
    ),
    ("imu unknown key", {"sensors.imu": {"rate": 500.0}}, ["sensors.imu.rate is not a known key"]),
    ("baro rate zero", {"sensors.baro": {"rate_hz": 0.0}}, ["sensors.baro.rate_hz must be in [0.1, 500], got 0.0"]),
    ("baro latency negative", {"sensors.baro": {"latency_s": -0.01}}, ["sensors.baro.latency_s must be in [0, 1]"]),
    ("baro latency huge", {"sensors.baro": {"latency_s": 2.0}}, ["sensors.baro.latency_s must be in [0, 1], got 2.0"]),
    ("baro noise negative", {"sensors.baro": {"noise_m": -0.1}}, ["sensors.baro.noise_m must be in [0, 1000]"]),
    (
        "position latency longer than the run",
        {**GNSS_HOLD, "sensors.position": {"source": "gnss", "rate_hz": 1.0, "latency_s": 0.6}},
        ["sensors.position.latency_s must be < duration_s = 0.5", "would arrive", "got 0.6"],
    ),
    (
        "position too slow for the run",
        {**GNSS_HOLD, "sensors.position": {"source": "gnss", "rate_hz": 1.0}},
        ["sensors.position.rate_hz must be > 1/(duration_s - latency_s) = 2.5 Hz", "got 1"],
    ),
    (
        "position latency leaving the run no sample",
        {**GNSS_HOLD, "sensors.position": {"source": "gnss", "latency_s": 0.45}},
        ["sensors.position.latency_s must be < duration_s - 1/rate_hz = 0.4", "got 0.45"],
    ),
    (
        "baro latency longer than the run",
        {**GNSS_HOLD, "sensors.baro": {"rate_hz": 10.0, "latency_s": 0.5}},
        ["sensors.baro.latency_s must be < duration_s = 0.5", "got 0.5"],
    ),
    (
        "mag too slow for the run",
        {**GNSS_HOLD, "sensors.mag": {"rate_hz": 1.0}},
        ["sensors.mag.rate_hz must be > 1/(duration_s - latency_s) = 2 Hz", "got 1"],
    ),
    (
        "rangefinder too slow for the run",
        {**GNSS_HOLD, "sensors.rangefinder": {"rate_hz": 0.5}},
        ["sensors.rangefinder.rate_hz must be > 1/(duration_s - latency_s)", "got 0.5"],
    ),
    (
        "mag hard iron beyond pi",
        {"sensors.mag": {"hard_iron_rad": 4.0}},
        ["sensors.mag.hard_iron_rad must be in [-3.14159, 3.14159], got 4.0"],
    ),
    ("mag noise negative", {"sensors.mag": {"noise_rad": -1.0}}, ["sensors.mag.noise_rad must be in [0, 1000]"]),
    ("mag unknown key", {"sensors.mag": {"declination_deg": 3.0}}, ["sensors.mag.declination_deg is not a known key"]),
    (
        "position source",
        {"sensors.position.source": "wifi"},
        ["sensors.position.source must be one of 'mocap', 'gnss', 'rtk', got 'wifi'"],
    ),
    (
        "position noise of two",
        {"sensors.position.noise_m": [0.1, 0.1]},
        ["sensors.position.noise_m must be an array of 3 numbers, each in [0, 1000]"],
    ),
    (
        "position noise negative",
        {"sensors.position.noise_m": [0.1, -0.1, 0.1]},
        ["sensors.position.noise_m[1] must be in [0, 1000], got -0.1"],
    ),
    (
        "mocap velocity",
        {"sensors.position.velocity_noise_mps": [0.1, 0.1, 0.1]},
        ["sensors.position.velocity_noise_mps is not measured by source = 'mocap'"],
    ),
    (
        "position latency beyond the ring",
        {"sensors.position.latency_s": 0.2},
        ["sensors.position.latency_s must be <= 14 sample periods = 0.07 s at rate_hz = 200"],
    ),
    (
        "outage after the end",
        {"sensors.position.outage_s": [3.0, 4.0]},
        ["sensors.position.outage_s must start before the end of the run (duration_s = 2)"],
    ),
    (
        "outage backwards",
        {"sensors.position.outage_s": [1.0, 0.5]},
        ["sensors.position.outage_s must be [start_s, end_s] with end_s > start_s, got [1.0, 0.5]"],
    ),
    (
        "outage shorter than a sample",
        {**GNSS_HOLD, "sensors.position.outage_s": [0.3, 0.35]},
        ["sensors.position.outage_s must last at least one sample period 1/rate_hz = 0.1 s", "got [0.3, 0.35]"],
    ),
    (
        "outage of one number",
        {"sensors.position.outage_s": [1.0]},
        ["sensors.position.outage_s must be an array of 2 numbers"],
    ),
    (
        "glitch without offset",
        {"sensors.position.glitch_s": [0.5, 1.0]},
        ["sensors.position.glitch_s glitch_s and glitch_m go together"],
    ),
    (
        "glitch of nothing",
        {"sensors.position.glitch_s": [0.5, 1.0], "sensors.position.glitch_m": [0.0, 0.0, 0.0]},
        ["sensors.position.glitch_m is zero: the glitch would never act"],
    ),
    (
        "glitch inside the outage",
        {
            "sensors.position.outage_s": [0.2, 1.5],
            "sensors.position.glitch_s": [0.5, 1.0],
            "sensors.position.glitch_m": [1.0, 0.0, 0.0],
        },
        ["sensors.position.glitch_s lies within outage_s = [0.2, 1.5]", "never act, got [0.5, 1.0]"],
    ),
    (
        "glitch shorter than a sample",
        {**GNSS_HOLD, "sensors.position.glitch_s": [0.2, 0.25], "sensors.position.glitch_m": [1.0, 0.0, 0.0]},
        ["sensors.position.glitch_s must last at least one sample period 1/rate_hz = 0.1 s", "got [0.2, 0.25]"],
    ),
    (
        "glitch offset nan",
        {"sensors.position.glitch_s": [0.5, 1.0], "sensors.position.glitch_m": [float("nan"), 0.0, 0.0]},
        ["sensors.position.glitch_m[0] must be a finite number"],
    ),
    (
        "rangefinder range backwards",
        {"sensors.rangefinder": {"min_m": 5.0, "max_m": 2.0}},
        ["sensors.rangefinder.max_m must be > min_m = 5, got 2"],
    ),
    (
        "rangefinder min zero",
        {"sensors.rangefinder": {"min_m": 0.0}},
        ["sensors.rangefinder.min_m must be in (0, 1000]"],
    ),
    (
        "rangefinder unknown key",
        {"sensors.rangefinder": {"fov_deg": 3.0}},
        ["sensors.rangefinder.fov_deg is not a known"],
    ),
    (
        "noiseless and a level",
        {"sensors.noiseless": True, "sensors.position.noise_m": [0.1, 0.1, 0.1]},
        ["sensors.position.noise_m cannot be given together with noiseless = true"],
    ),
]

# -- [estimator] --------------------------------------------------------------------------------
ESTIMATOR_CASES = [
    ("kind unknown", {"estimator.kind": "ukf"}, ["estimator.kind must be one of 'none', 'eskf', 'complementary'"]),
    ("not a table", {"estimator": "eskf"}, ["estimator must be a table, got 'eskf' (string)"]),
    ("unknown key", {"estimator.colour": 1}, ["estimator.colour is not a known key"]),
    (
        "eskf on the test bed",
        {"sensors": ...},
        ["estimator.kind 'eskf' needs the flight sensors ([sensors] kind = 'flight')"],
    ),
    (
        "complementary on the test bed",
        {"sensors": ..., "estimator.kind": "complementary"},
        ["estimator.kind 'complementary' needs the flight sensors"],
    ),
    (
        "eskf key with none",
        {"estimator": {"kind": "none", "gate_sigma": 3.0}},
        ["estimator.gate_sigma is not a known key of kind = 'none': it is a key of kind = 'eskf'"],
    ),
    (
        "eskf key without a kind",
        {"estimator": {"align_s": 1.0}},
        ["estimator.align_s is not a known key of kind = 'none': it is a key of kind = 'eskf'"],
    ),
    (
        "initial error with none",
        {"estimator": {"kind": "none", "initial_position_error_m": [0.1, 0.0, 0.0]}},
        [
            "estimator.initial_position_error_m is not a known key of kind = 'none'",
            "it is a key of kind = 'eskf' or 'complementary'",
        ],
    ),
    (
        "eskf key with complementary",
        {"estimator": {"kind": "complementary", "gate_sigma": 3.0}},
        ["estimator.gate_sigma is not a known key of kind = 'complementary': it is a key of kind = 'eskf'"],
    ),
    (
        "complementary key with eskf",
        {"estimator.k_p": 1.0},
        ["estimator.k_p is not a known key of kind = 'eskf': it is a key of kind = 'complementary'"],
    ),
    ("gate below one", {"estimator.gate_sigma": 0.5}, ["estimator.gate_sigma must be in [1, 1e+06], got 0.5"]),
    ("gate nan", {"estimator.gate_sigma": float("nan")}, ["estimator.gate_sigma must be a finite number"]),
    ("align negative", {"estimator.align_s": -1.0}, ["estimator.align_s must be in [0, 10000], got -1.0"]),
    ("position std zero", {"estimator.position_std_m": [0.0, 0.1, 0.1]}, ["estimator.position_std_m[0] must be in (0"]),
    (
        "position std of two",
        {"estimator.position_std_m": [0.1, 0.1]},
        ["estimator.position_std_m must be an array of 3"],
    ),
    (
        "velocity std with mocap",
        {"estimator.velocity_std_mps": [0.1, 0.1, 0.1]},
        ["estimator.velocity_std_mps the position source 'mocap' measures no velocity"],
    ),
    (
        "baro std without the baro",
        {"estimator.fuse_baro": False, "estimator.baro_std_m": 0.2},
        ["estimator.baro_std_m is used only with fuse_baro = true"],
    ),
    (
        "heading std beyond pi",
        {"estimator.heading_std_rad": 4.0},
        ["estimator.heading_std_rad must be in (0, 3.14159], got 4.0"],
    ),
    (
        "initial attitude error beyond",
        {"estimator.initial_attitude_error_deg": [200.0, 0.0, 0.0]},
        ["estimator.initial_attitude_error_deg[0] must be in [-180, 180], got 200.0"],
    ),
    (
        "initial position error nan",
        {"estimator.initial_position_error_m": [0.0, float("nan"), 0.0]},
        ["estimator.initial_position_error_m[1] must be a finite number"],
    ),
    (
        "initial attitude std beyond",
        {"estimator.initial_attitude_std_deg": [100.0, 2.0, 5.0]},
        ["estimator.initial_attitude_std_deg[0] must be in [0, 90], got 100.0"],
    ),
    (
        "draw not a boolean",
        {"estimator.draw_initial_error": "no"},
        ["estimator.draw_initial_error must be true or false"],
    ),
    ("fuse_baro a number", {"estimator.fuse_baro": 1}, ["estimator.fuse_baro must be true or false, got 1 (number)"]),
    (
        "eskf horizon beyond its buffer",
        {"sensors.position": {"source": "gnss", "latency_s": 0.3}, "estimator.filter_rate_hz": 500.0},
        [
            "estimator.kind the ESKF fuses on a horizon delayed by the largest latency",
            "sensors.position.latency_s = 0.3",
            "127 filter periods = 0.254 s at filter_rate_hz = 500",
        ],
    ),
    (
        "eskf filter rate not a whole fraction of the IMU's",
        {"estimator.filter_rate_hz": 150.0},
        ["estimator.filter_rate_hz must be sensors.imu.rate_hz = 500 divided by a whole number", "got 150"],
    ),
    (
        "eskf filter rate above the IMU's",
        {"estimator.filter_rate_hz": 1000.0},
        ["estimator.filter_rate_hz must be in (0, 500], got 1000"],
    ),
    (
        "eskf filter rate zero",
        {"estimator.filter_rate_hz": 0.0},
        ["estimator.filter_rate_hz must be in (0, 500], got 0"],
    ),
    (
        "eskf filter rate a string",
        {"estimator.filter_rate_hz": "100 Hz"},
        ["estimator.filter_rate_hz must be a number in (0, 500], got '100 Hz'"],
    ),
    (
        "complementary loop too fast",
        {"estimator": {"kind": "complementary", "position_bandwidth_hz": 50.0}},
        ["estimator.position_bandwidth_hz must be <= sensors.position.rate_hz / (4 pi) = 15.92 Hz", "got 50"],
    ),
    (
        "complementary accel trust beyond one",
        {"estimator": {"kind": "complementary", "accel_trust": 2.0}},
        ["estimator.accel_trust must be in [0, 1], got 2.0"],
    ),
    (
        "complementary velocity gain with mocap",
        {"estimator": {"kind": "complementary", "k_vel": 0.5}},
        ["estimator.k_vel is used only with a position source that measures velocity", "source = 'mocap'"],
    ),
    (
        "complementary baro loop without the baro",
        {"estimator": {"kind": "complementary", "fuse_baro": False, "baro_bandwidth_hz": 0.2}},
        ["estimator.baro_bandwidth_hz is used only with fuse_baro = true"],
    ),
]

# -- where the tables meet ----------------------------------------------------------------------
CROSS_CASES = [
    (
        "trajectory on the test bed",
        {"mount": "testbed"},
        ["trajectory needs mount = 'free' (the vehicle must be able to move), got 'testbed'"],
    ),
    (
        "trajectory and reference",
        {"reference": {"altitude_m": 1.5}},
        ["reference cannot be given together with [trajectory]"],
    ),
    (
        "mission from the air onto a raised ground",
        {**_mission(land_m=[0.0, 0.0, 0.0]), "termination.ground_z_m": 0.5, "initial.position_m": [0.0, 0.0, 0.5]},
        ["trajectory.land_m height must be termination.ground_z_m = 0.5", "got 0"],
    ),
    (
        "hold below the ground with test-bed sensors",
        {**_with(HOLD, point_m=[0.0, 0.0, -0.1]), "sensors": ..., "estimator": ...},
        ["trajectory.point_m height must be >= termination.ground_z_m = 0, got -0.1"],
    ),
]

CASES = [
    *[(f"trajectory: {n}", c, k) for n, c, k in TRAJECTORY_CASES],
    *[(f"position_control: {n}", c, k) for n, c, k in POSITION_CASES],
    *[(f"sensors: {n}", c, k) for n, c, k in SENSOR_CASES],
    *[(f"estimator: {n}", c, k) for n, c, k in ESTIMATOR_CASES],
    *[(f"cross: {n}", c, k) for n, c, k in CROSS_CASES],
]


def _argv(command: str) -> list[str]:
    return ["validate", "s.toml"] if command == "validate" else ["run", "s.toml", "--out", "o", "--quiet"]


@pytest.mark.parametrize(("name", "change"), BASES, ids=[b[0] for b in BASES])
def test_the_bases_validate_without_warnings(tmp_path, monkeypatch, capsys, name, change):
    """Every case below changes one of these valid, quiet files: what it refuses is its change."""
    write(tmp_path / "s.toml", changed(BASE, change))
    code, out, err = cli(["validate", "s.toml"], tmp_path, monkeypatch, capsys)
    assert code == 0, err
    assert "s.toml: ok (scenario)" in out
    assert "warning" not in err, err


@pytest.mark.parametrize(("name", "change", "needles"), CASES, ids=[c[0] for c in CASES])
@pytest.mark.parametrize("command", ["validate", "run"])
def test_bad_flight_scenarios_name_the_key(tmp_path, monkeypatch, capsys, name, change, needles, command):
    write(tmp_path / "s.toml", changed(BASE, change))
    before = files(tmp_path)
    code, _, err = cli(_argv(command), tmp_path, monkeypatch, capsys)
    assert_refused(code, err, needles, before, tmp_path)


# -- what can be meant, but will not do what it seems to: a warning naming the key ---------------
WARN_CASES = [
    (
        "a hold metres from the start",
        _with(HOLD, point_m=[4.0, 0.0, 1.5]),
        ["trajectory starts 4 m from initial.position_m", "position_control.max_correction_speed_mps = 2"],
    ),
    (
        "a circle too tight for the tilt limit",
        _with(CIRCLE, center_m=[-0.1, 0.0, 1.5], radius_m=0.1, speed_mps=2.0),
        ["trajectory.radius_m = 0.1 at speed_mps = 2 needs 40 m/s²", "position_control.max_tilt_deg = 30"],
    ),
    (
        "an eight too fast for the tilt limit",
        _with(EIGHT, speed_mps=8.0),
        ["trajectory.speed_mps = 8 needs", "position_control.max_tilt_deg = 30"],
    ),
    (
        "waypoints accelerating beyond the tilt limit",
        {"position_control.max_tilt_deg": 5.0},
        ["trajectory.max_accel_mps2 = 2 lets the path accelerate at", "position_control.max_tilt_deg = 5"],
    ),
    (
        "a circle's ramp longer than the run",
        _with(CIRCLE, ramp_s=5.0),
        ["trajectory.ramp_s = 5 is longer than the run after start_s", "never reaches speed_mps = 1"],
    ),
    (
        "a yaw turn the end cuts short",
        {"trajectory.yaw_turns": [{**TURN, "time_s": 1.8}]},
        ["trajectory.yaw_turns[0] ends at 2.3 s", "after duration_s = 2"],
    ),
    (
        "an outage over the whole run",
        {"sensors.position.outage_s": [0.0, 5.0]},
        ["sensors.position.outage_s = [0, 5] covers the whole run"],
    ),
    (
        "an alignment as long as the run",
        {"estimator.align_s": 5.0},
        ["estimator.align_s = 5 is not shorter than the run (duration_s = 2)"],
    ),
    (
        "metrics after the mission's touchdown",
        {**MISSION, "metrics.from_s": 9.0},
        ["metrics.from_s = 9 is after the mission's touchdown at 8.23 s"],
    ),
    (
        "no position gain",
        {"position_control.k_p": 0.0, "position_control.k_i": 0.0},
        ["position_control.k_p = 0: position errors are never corrected"],
    ),
    (
        "a tilt limit beyond the termination's",
        {"termination.max_tilt_deg": 25.0},
        ["position_control.max_tilt_deg = 30 is not below termination.max_tilt_deg = 25"],
    ),
]


@pytest.mark.parametrize(("name", "change", "needles"), WARN_CASES, ids=[c[0] for c in WARN_CASES])
def test_what_can_be_meant_validates_with_a_warning(tmp_path, monkeypatch, capsys, name, change, needles):
    write(tmp_path / "s.toml", changed(BASE, change))
    code, out, err = cli(["validate", "s.toml"], tmp_path, monkeypatch, capsys)
    assert code == 0, err
    assert "s.toml: ok (scenario)" in out
    warning = [line for line in err.splitlines() if line.startswith("warning: ")]
    assert len(warning) == 1, err  # one line, once
    for needle in needles:
        assert needle in warning[0], (needle, err)
    assert "s.toml" in warning[0]


# -- tracking -----------------------------------------------------------------------------------
def _cases(tmp: Path, monkeypatch, **content) -> None:
    """The suite's case files copied under ``tmp/cases`` (``name=table or text`` replacing one,
    ``name=None`` leaving it out), the suite pointed at them."""
    cases = tmp / "cases"
    cases.mkdir()
    for path in sorted((ROOT / "scenarios" / "tracking").glob("*.toml")):
        if path.stem not in content:
            shutil.copy(path, cases / path.name)
    for name, value in content.items():
        if value is not None:
            write(cases / f"{name}.toml", value)
    monkeypatch.setattr(tracking, "suite_dir", lambda: cases)


NO_TRAJECTORY = changed(BASE, {"trajectory": ..., "position_control": ..., "reference": {"altitude_m": 1.5}})
ONE = ["--cases", "yaw_turn", "--controllers", "cascaded_pid", "--quiet"]
TRACKING_CASES = [
    (
        "a case twice",
        lambda t, m: ["--out", "o", "--cases", "yaw_turn", "yaw_turn", "--controllers", "cascaded_pid"],
        ["--cases names 'yaw_turn' more than once"],
    ),
    (
        "a controller twice",
        lambda t, m: ["--out", "o", "--cases", "yaw_turn", "--controllers", "cascaded_pid", "cascaded_pid"],
        ["--controllers names 'cascaded_pid' more than once"],
    ),
    ("an unknown case", lambda t, m: ["--out", "o", "--cases", "spiral"], ["--cases", "invalid choice: 'spiral'"]),
    ("no case", lambda t, m: ["--out", "o", "--cases"], ["--cases: expected at least one argument"]),
    ("an unknown controller", lambda t, m: ["--out", "o", "--controllers", "mpc"], ["--controllers", "'mpc'"]),
    (
        "workers zero",
        lambda t, m: ["--out", "o", "--workers", "0"],
        ["--workers: must be an integer in (0, 64], got 0"],
    ),
    ("workers too many", lambda t, m: ["--out", "o", "--workers", "65"], ["--workers: must be an integer in (0, 64]"]),
    ("workers negative", lambda t, m: ["--out", "o", "--workers", "-2"], ["--workers: must be an integer in (0, 64]"]),
    ("workers text", lambda t, m: ["--out", "o", "--workers", "two"], ["--workers: must be an integer", "'two'"]),
    ("out missing", lambda t, m: ONE, ["the following arguments are required: --out"]),
    ("out empty", lambda t, m: ["--out", "", *ONE], ["--out must name a directory, got ''"]),
    (
        "out a file",
        lambda t, m: ["--out", str(write(t / "f.txt", "x")), *ONE],
        ["--out", "f.txt is an existing file, not a directory"],
    ),
    (
        "out inside a file",
        lambda t, m: ["--out", str(write(t / "f.txt", "x") / "sub"), *ONE],
        ["--out cannot create", "is a file, not a directory"],
    ),
    ("unknown option", lambda t, m: ["--out", "o", "--seed", "3"], ["unrecognized arguments: --seed 3"]),
    (
        "a case file missing",
        lambda t, m: _cases(t, m, yaw_turn=None) or ["--out", "o", *ONE],
        ["yaw_turn.toml", "cannot read file"],
    ),
    (
        "a case file invalid",
        lambda t, m: _cases(t, m, yaw_turn=changed(BASE, {"mount": "ceiling"})) or ["--out", "o", *ONE],
        ["yaw_turn.toml: mount must be one of 'free', 'testbed', got 'ceiling'"],
    ),
    (
        "a case file not TOML",
        lambda t, m: _cases(t, m, yaw_turn="duration_s = = 1\n") or ["--out", "o", *ONE],
        ["yaw_turn.toml", "is not valid TOML"],
    ),
    (
        "a case file without a trajectory",
        lambda t, m: _cases(t, m, yaw_turn=NO_TRAJECTORY) or ["--out", "o", *ONE],
        ["yaw_turn.toml: the tracking suite needs a [trajectory]"],
    ),
    (
        "a case file for the test bed",
        lambda t, m: _cases(t, m, yaw_turn=changed(BASE, {"mount": "testbed"})) or ["--out", "o", *ONE],
        ["yaw_turn.toml: trajectory needs mount = 'free'"],
    ),
]


@pytest.mark.parametrize(("name", "setup", "needles"), TRACKING_CASES, ids=[c[0] for c in TRACKING_CASES])
def test_bad_tracking_options_and_cases_are_refused(tmp_path, monkeypatch, capsys, name, setup, needles):
    argv = ["tracking", *setup(tmp_path, monkeypatch)]
    before = files(tmp_path)
    code, _, err = cli(argv, tmp_path, monkeypatch, capsys)
    assert_refused(code, err, needles, before, tmp_path)
