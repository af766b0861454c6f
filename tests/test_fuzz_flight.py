"""Fuzzing the tables added since the first reliability work: free-flight scenarios with flight
sensors, estimators, trajectories, missions and the position loop, and ArduPilot SITL scenarios,
mutated at random, are never met with a traceback.

As :mod:`test_fuzz_inputs`: each example deletes, replaces, renames, perturbs or adds keys
anywhere in a valid file, runs ``validate`` and, where the file validates and is short, ``run``
(or ``sitl params`` for a SITL scenario). The command must end with status 0 or 2 and never print
a traceback or an internal error.
"""

from __future__ import annotations

from hypothesis import given

from test_fuzz_inputs import FUZZ, _status, _toml, mutated

_FREE = {
    "duration_s": 1.0,
    "dt_s": 0.002,
    "control_rate_hz": 250,
    "seed": 2,
    "mount": "free",
    "vehicle": {"preset": "jin2017"},
    "controller": {"kind": "cascaded_pid"},
    "initial": {"position_m": [0.0, 0.0, 1.5]},
}
FLIGHT_BASES = [
    {
        **_FREE,
        "sensors": {"kind": "flight", "position": {"source": "mocap", "latency_s": 0.005}},
        "estimator": {"kind": "eskf"},
        "trajectory": {"kind": "circle", "center_m": [-1.0, 0.0, 1.5], "radius_m": 1.0, "speed_mps": 1.0},
        "position_control": {"bandwidth_hz": 0.5},
    },
    {
        **_FREE,
        "controller": {"kind": "adaptive_st"},
        "sensors": {
            "kind": "flight",
            "imu": {"rate_hz": 500.0, "bias_model": "gauss_markov", "bias_tau_s": 100.0},
            "position": {"source": "gnss", "outage_s": [0.3, 0.5]},
            "rangefinder": {"min_m": 0.1, "max_m": 5.0},
        },
        "estimator": {"kind": "complementary"},
        "trajectory": {"kind": "waypoints", "waypoints_m": [[0.1, 0.0, 1.5], [0.1, 0.1, 1.55]], "max_speed_mps": 2.0},
    },
    {
        **_FREE,
        "duration_s": 12.0,
        "initial": {"position_m": [0.0, 0.0, 0.0]},
        "sensors": {"kind": "flight"},
        "estimator": {"kind": "eskf", "align_s": 0.1},
        "trajectory": {"kind": "mission", "takeoff_height_m": 1.0, "waypoints_m": [[0.5, 0.0, 1.0]]},
    },
    {
        **_FREE,
        "controller": {"kind": "lqg"},
        "trajectory": {"kind": "figure_eight", "center_m": [0.0, 0.0, 1.5], "amplitude_m": [1.0, 0.5]},
    },
    {
        **_FREE,
        "controller": {"kind": "hinf"},
        "sensors": {"kind": "flight"},
        "estimator": {"kind": "eskf"},
        "trajectory": {"kind": "steps", "steps": [{"time_s": 0.1, "position_m": [0.2, 0.0, 1.5]}]},
    },
]
SITL_BASE = {
    "duration_s": 10.0,
    "control_rate_hz": 1000,
    "mount": "free",
    "vehicle": {"preset": "generic_y3"},
    "initial": {"position_m": [0.0, 0.0, 0.0], "actuators": "explicit", "omega_radps": [0.0] * 3, "tilt_deg": 0.0},
    "sitl": {"motor_channels": [1, 2, 4], "servo_channel": 7, "thrust_expo": 0.65, "timeout_s": 1.0},
}


def _clean(code: int, err: str) -> bool:
    return code in (0, 2) and "Traceback" not in err and "internal error" not in err


def test_the_bases_are_valid(tmp_path, capsys):
    for i, table in enumerate([*FLIGHT_BASES, SITL_BASE]):
        path = tmp_path / f"b{i}.toml"
        path.write_text(_toml(table), encoding="utf-8")
        code, err = _status(["validate", str(path)], capsys)
        assert code == 0, (i, err)


@FUZZ
@given(table=mutated(FLIGHT_BASES))
def test_mutated_flight_scenarios_never_crash(tmp_path_factory, capsys, table):
    text = _toml(table)
    if text is None:
        return
    d = tmp_path_factory.mktemp("fuzz")
    path = d / "s.toml"
    path.write_text(text, encoding="utf-8")
    code, err = _status(["validate", str(path)], capsys)
    assert _clean(code, err), err
    duration = table.get("duration_s")
    if code == 0 and isinstance(duration, (int, float)) and duration <= 12.0:
        code, err = _status(["run", str(path), "--out", str(d / "o"), "--quiet", "--no-figures"], capsys)
        assert _clean(code, err), err


@FUZZ
@given(table=mutated([SITL_BASE]))
def test_mutated_sitl_scenarios_never_crash(tmp_path_factory, capsys, table):
    text = _toml(table)
    if text is None:
        return
    d = tmp_path_factory.mktemp("fuzz")
    path = d / "s.toml"
    path.write_text(text, encoding="utf-8")
    code, err = _status(["validate", str(path)], capsys)
    assert _clean(code, err), err
    if code == 0:
        code, err = _status(["sitl", "params", str(path)], capsys)
        assert _clean(code, err), err
