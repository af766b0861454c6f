"""A corpus of bad inputs against every command: exit 2, the key or option named, no traceback,
nothing flown and nothing written.

Each case builds its files in a fresh directory, runs the command line in this process and checks
the status, that stderr names what is wrong, that no traceback was printed and that the
directory holds exactly the files the case made.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from corpus import cli as _cli
from corpus import files as _files
from corpus import set_key as _set
from corpus import write as _write
from tricopter.params import MAX_FILE_BYTES, preset_table

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "scenarios"

SCENARIO = {
    "duration_s": 0.2,
    "mount": "testbed",
    "seed": 1,
    "vehicle": {"preset": "jin2017"},
    "controller": {"kind": "cascaded_pid"},
    "reference": {"altitude_m": 1.0},
    "initial": {"position_m": [0.0, 0.0, 1.0]},
    "disturbances": [{"type": "push", "start_s": 0.05, "end_s": 0.1, "torque_B_Nm": [0.1, 0.0, 0.0]}],
}
SWEEP = {
    "scenario": "s.toml",
    "controllers": ["cascaded_pid"],
    "n_runs": 4,
    "seed": 3,
    "chunk_size": 2,
    "uncertain": {"mass": {"low": 0.9, "high": 1.1}},
}


# -- scenario files: (name, change, needles) -------------------------------------------------------
# ``change`` is {dotted key: value} applied to SCENARIO (``...`` deletes the key)
SCENARIO_CASES = [
    ("duration missing", {"duration_s": ...}, ["duration_s is required"]),
    ("duration negative", {"duration_s": -1.0}, ["duration_s", "got -1.0"]),
    ("duration nan", {"duration_s": float("nan")}, ["duration_s must be a finite number", "nan"]),
    ("duration inf", {"duration_s": float("inf")}, ["duration_s must be a finite number"]),
    ("duration text", {"duration_s": "long"}, ["duration_s", "'long'", "string"]),
    ("duration huge", {"duration_s": 2e6}, ["duration_s must be in (0, 1e+06]"]),
    ("duration not whole periods", {"duration_s": 0.2007}, ["duration_s must be a whole number", "0.2007"]),
    ("dt zero", {"dt_s": 0.0}, ["dt_s", "got 0.0"]),
    ("dt too big", {"dt_s": 0.5}, ["dt_s must be in [1e-06, 0.1]", "got 0.5"]),
    ("dt tiny", {"dt_s": 1e-300}, ["dt_s must be in [1e-06, 0.1]", "got 1e-300"]),
    (
        "control period of too many steps",
        {"dt_s": 1e-6, "control_rate_hz": 1.0, "duration_s": 1.0},
        ["control_rate_hz must be >= 10 Hz for dt_s = 1e-06", "1,000,000 steps"],
    ),
    ("integer beyond a float", {"duration_s": 10**400}, ["duration_s must be in (0, 1e+06], got an integer of 401"]),
    ("huge integer seed", {"seed": -(10**30)}, ["seed must be an integer >= 0, got an integer of 31 digits"]),
    ("dt does not divide", {"dt_s": 0.0007}, ["dt_s must divide the control period", "got 0.0007"]),
    ("rate zero", {"control_rate_hz": 0}, ["control_rate_hz", "got 0"]),
    ("rate too fast", {"control_rate_hz": 1e6}, ["control_rate_hz must be in [1, 100000]"]),
    ("seed negative", {"seed": -1}, ["seed must be an integer >= 0", "got -1"]),
    ("seed fraction", {"seed": 1.5}, ["seed must be an integer", "1.5"]),
    ("seed bool", {"seed": True}, ["seed", "boolean"]),
    ("mount", {"mount": "ceiling"}, ["mount must be one of 'free', 'testbed'", "'ceiling'"]),
    ("backend", {"backend": "numba"}, ["backend is no longer a key", "one compiled implementation"]),
    ("unknown top key", {"colour": "red"}, ["colour is not a known key"]),
    ("description not text", {"description": 3}, ["description must be a string"]),
    ("vehicle missing", {"vehicle": ...}, ["vehicle is required"]),
    ("vehicle empty", {"vehicle": {}}, ["vehicle needs one of 'preset'"]),
    ("vehicle preset", {"vehicle.preset": "jin2018"}, ["vehicle.preset must be one of", "'jin2018'"]),
    ("vehicle both", {"vehicle.file": "v.toml"}, ["vehicle.file cannot be given together with preset"]),
    ("vehicle override key", {"vehicle.overrides.mass": 1.0}, ["vehicle.overrides.mass is not a known key"]),
    ("vehicle override value", {"vehicle.overrides.mass_kg": -1.0}, ["vehicle.overrides.mass_kg", "-1.0"]),
    (
        "vehicle cannot hover",
        {"vehicle.overrides.mass_kg": 5.0},
        ["vehicle (rotor.speed_max_radps) cannot hover", "outside [100, 3200]"],
    ),
    (
        "vehicle inertia",
        {"vehicle.overrides.inertia_kgm2": [[1.0, 0, 0], [0, 1.0, 0], [0, 0, 3.0]]},
        ["inertia_kgm2", "triangle inequality"],
    ),
    ("controller missing", {"controller": ...}, ["controller is required"]),
    ("controller kind", {"controller.kind": "mpc"}, ["controller.kind must be one of", "'mpc'"]),
    ("controller gain", {"controller.gains.kp_roll": -1.0}, ["controller.gains"]),
    ("controller unknown key", {"controller.colour": 1}, ["controller.colour is not a known key"]),
    ("controller model", {"controller.model": {"preset": "x"}}, ["controller.model.preset must be one of"]),
    ("reference missing", {"reference": ...}, ["reference is required"]),
    ("reference altitude missing", {"reference": {}}, ["reference.altitude_m is required"]),
    ("reference roll range", {"reference.roll_deg": 95.0}, ["reference.roll_deg must be in (-90, 90)", "95.0"]),
    ("reference yaw range", {"reference.yaw_deg": 200.0}, ["reference.yaw_deg must be in [-180, 180]"]),
    ("step empty", {"reference.steps": [{"time_s": 0.1}]}, ["reference.steps[0] needs at least one of"]),
    (
        "step after the end",
        {"reference.steps": [{"time_s": 0.5, "altitude_m": 1.2}]},
        ["reference.steps[0].time_s must be < duration_s = 0.2", "never acts", "got 0.5"],
    ),
    (
        "step at the end",
        {"reference.steps": [{"time_s": 0.2, "altitude_m": 1.2}]},
        ["reference.steps[0].time_s must be < duration_s = 0.2"],
    ),
    ("step negative", {"reference.steps": [{"time_s": -1.0, "altitude_m": 1.2}]}, ["reference.steps[0].time_s"]),
    ("steps not tables", {"reference.steps": [1, 2]}, ["reference.steps must be an array of tables"]),
    ("initial position length", {"initial.position_m": [0.0, 1.0]}, ["initial.position_m must be an array of 3"]),
    ("initial position text", {"initial.position_m": ["a", 0, 0]}, ["initial.position_m[0]"]),
    (
        "initial below ground",
        {"initial.position_m": [0.0, 0.0, -1.0]},
        ["initial.position_m height must be >= termination.ground_z_m"],
    ),
    ("initial pitch", {"initial.pitch_deg": 90.0}, ["initial.pitch_deg must be in (-90, 90)"]),
    ("initial actuators", {"initial.actuators": "zero"}, ["initial.actuators must be one of 'trim', 'explicit'"]),
    ("explicit without omega", {"initial.actuators": "explicit"}, ["initial.omega_radps is required"]),
    (
        "explicit omega range",
        {"initial.actuators": "explicit", "initial.omega_radps": [900.0, 900.0, 9000.0], "initial.tilt_deg": 0.0},
        ["initial.omega_radps must be in [100, 3200]"],
    ),
    (
        "explicit tilt range",
        {"initial.actuators": "explicit", "initial.omega_radps": [900.0, 900.0, 2000.0], "initial.tilt_deg": 50.0},
        ["initial.tilt_deg must be in"],
    ),
    ("sensors negative", {"sensors.yaw_white_deg": -0.1}, ["sensors.yaw_white_deg must be >= 0"]),
    ("sensors tau", {"sensors.gyro_drift_tau_s": 0.0}, ["sensors.gyro_drift_tau_s must be > 0"]),
    (
        "sensors noiseless and levels",
        {"sensors.noiseless": True, "sensors.yaw_white_deg": 0.1},
        ["sensors.yaw_white_deg cannot be given together with noiseless = true"],
    ),
    ("sensors unknown", {"sensors.lidar": 1}, ["sensors.lidar is not a known key"]),
    ("disturbance type", {"disturbances[0].type": "storm"}, ["disturbances[0].type must be one of", "'storm'"]),
    (
        "disturbance after the end",
        {"disturbances[0].start_s": 0.3, "disturbances[0].end_s": 0.4},
        ["disturbances[0].start_s must be < duration_s = 0.2", "never acts", "got 0.3"],
    ),
    ("disturbance end before start", {"disturbances[0].end_s": 0.01}, ["disturbances[0].end_s must be > start_s"]),
    ("disturbance torque length", {"disturbances[0].torque_B_Nm": [0.1]}, ["disturbances[0].torque_B_Nm"]),
    ("disturbance missing torque", {"disturbances[0].torque_B_Nm": ...}, ["disturbances[0].torque_B_Nm is required"]),
    ("disturbance unknown key", {"disturbances[0].colour": 1}, ["disturbances[0].colour is not a known key"]),
    (
        "gust fraction",
        {"disturbances": [{"type": "wrench_window", "start_s": 0.0, "end_s": 0.1, "gust_fraction": 20.0}]},
        ["disturbances[0].gust_fraction must be in [0, 10]"],
    ),
    (
        "dryden sigma",
        {
            "disturbances": [
                {
                    "type": "wind_dryden",
                    "start_s": 0.0,
                    "end_s": 0.1,
                    "sigma_mps": [-1.0, 0.0, 0.0],
                    "length_scale_m": [1.0, 1.0, 1.0],
                    "airspeed_mps": 1.0,
                }
            ]
        },
        ["disturbances[0].sigma_mps[0] must be in [0, 50]", "got -1.0"],
    ),
    (
        "dryden length scale",
        {
            "disturbances": [
                {
                    "type": "wind_dryden",
                    "start_s": 0.0,
                    "end_s": 0.1,
                    "sigma_mps": [1.0, 1.0, 1.0],
                    "length_scale_m": [1e-6, 1.0, 1.0],
                    "airspeed_mps": 1e6,
                }
            ]
        },
        [
            "disturbances[0].length_scale_m[0] must be in [1, 10000]",
            "disturbances[0].airspeed_mps must be in [0.1, 300]",
        ],
    ),
    ("zero push", {"disturbances[0].torque_B_Nm": [0.0, 0.0, 0.0]}, ["disturbances[0].torque_B_Nm is zero: the push"]),
    (
        "zero wrench window",
        {"disturbances": [{"type": "wrench_window", "start_s": 0.0, "end_s": 0.1}]},
        ["disturbances[0].torque_B_Nm is zero (as is force_B_N): the wrench_window would never act"],
    ),
    (
        "zero gust",
        {"disturbances": [{"type": "wind_gust", "start_s": 0.0, "end_s": 0.1, "velocity_W_mps": [0.0, 0.0, 0.0]}]},
        ["disturbances[0].velocity_W_mps is zero: the wind_gust would never act"],
    ),
    (
        "window shorter than a step",
        {"disturbances[0].start_s": 0.05, "disturbances[0].end_s": 0.0500001},
        ["disturbances[0].end_s must be >= start_s + dt_s = 0.051", "got 0.0500001"],
    ),
    (
        "two steps at one time",
        {"reference.steps": [{"time_s": 0.1, "altitude_m": 1.2}, {"time_s": 0.1, "roll_deg": 2.0}]},
        ["reference.steps[1].time_s is also the time of steps[0] (0.1 s)"],
    ),
    (
        "noise time constant with noiseless",
        {"sensors": {"noiseless": True, "attitude_drift_tau_s": 3.0}},
        ["sensors.attitude_drift_tau_s cannot be given together with noiseless = true"],
    ),
    (
        "lqg gain beyond its range",
        {"controller": {"kind": "lqg", "gains": {"process_acc_std": [0.0, 1.0, 1.0, 1.0]}}},
        ["controller.gains.process_acc_std[0] must be in [1e-06, 10000], got 0.0"],
    ),
    (
        "pid gain beyond its range",
        {"controller": {"kind": "pid", "gains": {"derivative_filter_ratio": 1e-308}}},
        ["controller.gains.derivative_filter_ratio must be in [0.1, 10000], got 1e-308"],
    ),
    (
        "controller model cannot hover",
        {"controller": {"kind": "lqg", "model": {"preset": "jin2017", "overrides": {"mass_kg": 50.0}}}},
        ["controller.model.rotor.speed_max_radps cannot hover: rotor 1 needs"],
    ),
    (
        "lqg design fails on the model",
        {
            "controller": {
                "kind": "lqg",
                "model": {"preset": "jin2017", "overrides": {"servo": {"rate_max_degps": 1e-9}}},
            }
        },
        ["lqg yaw channel: the design failed for the controller model"],
    ),
    (
        "too many disturbances",
        {
            "disturbances": [
                {"type": "wrench_window", "start_s": 0.0, "end_s": 0.1, "gust_fraction": 0.5} for _ in range(17)
            ],
        },
        ["disturbances at most 16 entries, got 17"],
    ),
    (
        "too many steps",
        {"reference.steps": [{"time_s": 0.001 * i, "altitude_m": 1.0} for i in range(65)]},
        ["reference.steps at most 64 steps, got 65"],
    ),
    ("termination tilt", {"termination.max_tilt_deg": 0.0}, ["termination.max_tilt_deg must be in (0, 180]"]),
    ("termination unknown", {"termination.colour": 1}, ["termination.colour is not a known key"]),
    (
        "metrics from after the end",
        {"metrics.from_s": 0.3},
        ["metrics.from_s must be <= duration_s - 1/control_rate_hz = 0.198"],
    ),
    (
        "metrics from the last sample",
        {"metrics.from_s": 0.1999},
        ["metrics.from_s must be <= duration_s", "got 0.1999"],
    ),
    ("sensor kind", {"sensors": {"kind": "lidar"}}, ["sensors.kind must be one of 'testbed', 'flight'"]),
    (
        "test-bed key with flight sensors",
        {"sensors": {"kind": "flight", "yaw_white_deg": 0.1}},
        ["sensors.yaw_white_deg is a key of the test bed's sensors"],
    ),
    (
        "flight table with test-bed sensors",
        {"sensors": {"imu": {"rate_hz": 500.0}}},
        ["sensors.imu is a table of the flight sensors: give kind = 'flight'"],
    ),
    (
        "imu slower than the controller",
        {"sensors": {"kind": "flight", "imu": {"rate_hz": 100.0}}},
        ["sensors.imu.rate_hz must be >= control_rate_hz = 500", "got 100"],
    ),
    (
        "imu faster than the plant",
        {"sensors": {"kind": "flight", "imu": {"rate_hz": 2000.0}}},
        ["sensors.imu.rate_hz must be in [0.1, 1000]", "got 2000"],
    ),
    (
        "imu noise negative",
        {"sensors": {"kind": "flight", "imu": {"gyro_noise_density_radps_rthz": -1.0}}},
        ["sensors.imu.gyro_noise_density_radps_rthz must be in [0, 1000]"],
    ),
    (
        "imu bias model",
        {"sensors": {"kind": "flight", "imu": {"bias_model": "flicker"}}},
        ["sensors.imu.bias_model must be one of 'random_walk', 'gauss_markov'"],
    ),
    (
        "imu tau without gauss-markov",
        {"sensors": {"kind": "flight", "imu": {"bias_tau_s": 10.0}}},
        ["sensors.imu.bias_tau_s is used only with bias_model = 'gauss_markov'"],
    ),
    (
        "latency longer than the ring",
        {"sensors": {"kind": "flight", "position": {"rate_hz": 200.0, "latency_s": 0.5}}},
        ["sensors.position.latency_s must be <= 14 sample periods = 0.07 s at rate_hz = 200"],
    ),
    (
        "position source",
        {"sensors": {"kind": "flight", "position": {"source": "wifi"}}},
        ["sensors.position.source must be one of 'mocap', 'gnss', 'rtk'"],
    ),
    (
        "mocap velocity",
        {"sensors": {"kind": "flight", "position": {"velocity_noise_mps": [0.1, 0.1, 0.1]}}},
        ["sensors.position.velocity_noise_mps is not measured by source = 'mocap'"],
    ),
    (
        "glitch without offset",
        {"sensors": {"kind": "flight", "position": {"glitch_s": [0.05, 0.1]}}},
        ["sensors.position.glitch_s glitch_s and glitch_m go together"],
    ),
    (
        "outage after the end",
        {"sensors": {"kind": "flight", "position": {"outage_s": [0.5, 0.6]}}},
        ["sensors.position.outage_s must start before the end of the run (duration_s = 0.2)"],
    ),
    (
        "outage backwards",
        {"sensors": {"kind": "flight", "position": {"outage_s": [0.1, 0.05]}}},
        ["sensors.position.outage_s must be [start_s, end_s] with end_s > start_s"],
    ),
    (
        "rangefinder range",
        {"sensors": {"kind": "flight", "rangefinder": {"min_m": 5.0, "max_m": 2.0}}},
        ["sensors.rangefinder.max_m must be > min_m = 5, got 2"],
    ),
    (
        "flight noiseless and levels",
        {"sensors": {"kind": "flight", "noiseless": True, "baro": {"noise_m": 0.1}}},
        ["sensors.baro.noise_m cannot be given together with noiseless = true"],
    ),
    (
        "unknown flight key",
        {"sensors": {"kind": "flight", "mag": {"declination_deg": 3.0}}},
        ["sensors.mag.declination_deg is not a known key"],
    ),
    ("disturbances not tables", {"disturbances": 3}, ["disturbances must be an array of tables"]),
    ("vehicle not a table", {"vehicle": "jin2017"}, ["vehicle must be a table", "'jin2017'"]),
]


@pytest.mark.parametrize(("name", "change", "needles"), SCENARIO_CASES, ids=[c[0] for c in SCENARIO_CASES])
@pytest.mark.parametrize("command", ["validate", "run"])
def test_bad_scenarios_name_the_key(tmp_path, monkeypatch, capsys, name, change, needles, command):
    table = SCENARIO
    for key, value in change.items():
        table = _set(table, key, value)
    _write(tmp_path / "s.toml", table)
    before = _files(tmp_path)
    argv = ["validate", "s.toml"] if command == "validate" else ["run", "s.toml", "--out", "o", "--quiet"]
    code, _, err = _cli(argv, tmp_path, monkeypatch, capsys)
    assert code == 2, err
    assert "Traceback" not in err
    for needle in needles:
        assert needle in err, (needle, err)
    assert _files(tmp_path) == before  # nothing written, no out/ either


# -- files of every wrong kind ---------------------------------------------------------------------
def _kinds(tmp: Path) -> dict[str, tuple[Path, str]]:
    """name -> (path, a needle of its message)"""
    big = tmp / "big.toml"
    with open(big, "wb") as f:
        f.truncate(MAX_FILE_BYTES + 1)  # sparse: no disk used
    fifo = tmp / "fifo.toml"
    os.mkfifo(fifo)
    (tmp / "adir.toml").mkdir()
    (tmp / "loop.toml").symlink_to(tmp / "loop2.toml")
    (tmp / "loop2.toml").symlink_to(tmp / "loop.toml")
    return {
        "binary": (_write(tmp / "bin.toml", bytes(range(256)) * 4), "is not UTF-8 text"),
        "latin1": (_write(tmp / "latin1.toml", b'description = "caf\xe9"\n'), "is not UTF-8 text (byte 0xe9 at line 1"),
        "utf16": (_write(tmp / "utf16.toml", 'a = "x"\n'.encode("utf-16")), "is not UTF-8 text"),
        "empty": (_write(tmp / "empty.toml", b""), "is required"),
        "syntax": (_write(tmp / "syntax.toml", "duration_s = = 3\n"), "is not valid TOML"),
        "json": (_write(tmp / "j.toml", '{"duration_s": 3}\n'), "is not valid TOML"),
        "deep": (_write(tmp / "deep.toml", "x = " + "[" * 200 + "]" * 200 + "\n"), "levels deep"),
        "directory": (tmp / "adir.toml", "is a directory"),
        "fifo": (fifo, "not a regular file"),
        "device": (Path("/dev/zero"), "not a regular file"),
        "missing": (tmp / "nope.toml", "cannot read file"),
        "too big": (big, "at most 10,000,000"),
        "symlink loop": (tmp / "loop.toml", "cannot read file"),
        "name too long": (tmp / ("x" * 300 + ".toml"), "cannot read file"),
        "NUL in the name": (Path(str(tmp) + "/a\x00b.toml"), "is not a usable path: it holds a NUL character"),
    }


KINDS = (
    "binary",
    "latin1",
    "utf16",
    "empty",
    "syntax",
    "json",
    "deep",
    "directory",
    "fifo",
    "device",
    "missing",
    "too big",
    "symlink loop",
    "name too long",
    "NUL in the name",
)


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("role", ["validate", "run", "sweep", "trim vehicle", "scenario vehicle", "sweep scenario"])
def test_files_of_every_wrong_kind(tmp_path, monkeypatch, capsys, kind, role):
    path, needle = _kinds(tmp_path)[kind]
    if kind == "empty" and role == "trim vehicle":
        needle = "name is required"
    if kind in ("missing", "symlink loop", "NUL in the name") and role == "trim vehicle":
        needle = "is neither a preset (jin2017, yang2013, generic_y3) nor an existing vehicle file"
    if kind == "empty" and role in ("sweep", "sweep scenario"):
        needle = "is required" if role == "sweep" else "controllers is not given"
    if role == "validate":
        argv = ["validate", str(path)]
    elif role == "run":
        argv = ["run", str(path), "--out", "o"]
    elif role == "sweep":
        argv = ["sweep", str(path), "--out", "o"]
    elif role == "trim vehicle":
        argv = ["trim", "--vehicle", str(path)]
    elif role == "scenario vehicle":
        _write(tmp_path / "s.toml", _set(_set(SCENARIO, "vehicle.preset", ...), "vehicle.file", str(path)))
        argv = ["run", "s.toml", "--out", "o"]
    else:
        _write(tmp_path / "sw.toml", {**SWEEP, "scenario": str(path)} if role == "sweep scenario" else SWEEP)
        argv = ["sweep", "sw.toml", "--out", "o"]
        if kind == "empty":
            _write(
                tmp_path / "sw.toml", {k: v for k, v in SWEEP.items() if k != "controllers"} | {"scenario": str(path)}
            )
    before = _files(tmp_path)
    code, _, err = _cli(argv, tmp_path, monkeypatch, capsys)
    assert code == 2, err
    assert "Traceback" not in err
    assert needle in err, err
    assert _files(tmp_path) == before


# -- command-line options --------------------------------------------------------------------------
def _scenario(tmp: Path, **changes) -> str:
    table = SCENARIO
    for key, value in changes.items():
        table = _set(table, key, value)
    _write(tmp / "s.toml", table)
    return "s.toml"


def _sweep(tmp: Path, **changes) -> str:
    _scenario(tmp)
    _write(tmp / "sw.toml", {**SWEEP, **changes})
    return "sw.toml"


def _controller_file(tmp: Path, kind: str) -> str:
    (tmp / f"{kind}.toml").write_text(f'[controller]\nkind = "{kind}"\n')
    return f"{kind}.toml"


def _nan_experiment(tmp: Path) -> str:
    text = (SCENARIOS / "jin2017_experiment.toml").read_text()
    text = "\n".join("duration_s = nan" if line.startswith("duration_s") else line for line in text.splitlines())
    (tmp / "F.toml").write_text(text + "\n")
    return "F.toml"


# (name, setup(tmp) -> argv, needles)
OPTION_CASES = [
    ("run --seed negative", lambda t: ["run", _scenario(t), "--seed", "-3"], ["--seed (seed) must be an integer >= 0"]),
    ("run --seed text", lambda t: ["run", _scenario(t), "--seed", "x"], ["--seed: must be an integer, got 'x'"]),
    (
        "run --backend",
        lambda t: ["run", _scenario(t), "--backend", "numba"],
        ["--backend was removed", "one compiled implementation"],
    ),
    (
        "reproduce --backend",
        lambda t: ["reproduce", "jin2017", "--out", "o", "--backend", "python"],
        ["--backend was removed"],
    ),
    ("run --out empty", lambda t: ["run", _scenario(t), "--out", ""], ["--out must name a directory, got ''"]),
    (
        "run --out a file",
        lambda t: ["run", _scenario(t), "--out", str(_write(t / "f.txt", "x"))],
        ["--out", "f.txt is an existing file, not a directory"],
    ),
    (
        "run --out inside a file",
        lambda t: ["run", _scenario(t), "--out", str(_write(t / "f.txt", "x") / "sub")],
        ["--out cannot create", "is a file, not a directory"],
    ),
    ("run no file", lambda t: ["run"], ["the following arguments are required: file"]),
    ("run unknown option", lambda t: ["run", _scenario(t), "--fast"], ["unrecognized arguments: --fast"]),
    ("validate nothing", lambda t: ["validate"], ["the following arguments are required"]),
    ("trim preset", lambda t: ["trim", "--vehicle", "jin2018"], ["jin2018", "is neither a preset (jin2017, yang2013"]),
    ("trim mount", lambda t: ["trim", "--mount", "ceiling"], ["--mount", "invalid choice"]),
    (
        "trim cannot hover",
        lambda t: [
            "trim",
            "--vehicle",
            str(_write(t / "v.toml", {**preset_table("jin2017"), "mass_kg": 50.0})),
        ],
        ["cannot hover"],
    ),
    ("plot missing dir", lambda t: ["plot", str(t / "nothing")], ["does not exist"]),
    ("plot a file", lambda t: ["plot", str(_write(t / "f.txt", "x"))], ["is a file, not a results directory"]),
    ("plot empty dir", lambda t: ["plot", str(t)], ["holds no summary.json"]),
    (
        "plot --out a file",
        lambda t: ["plot", str(t), "--out", str(_write(t / "f.txt", "x"))],
        ["--out", "is an existing file"],
    ),
    (
        "sweep --n-runs huge",
        lambda t: ["sweep", _sweep(t), "--out", "o", "--n-runs", "1000000000000"],
        ["--n-runs (n_runs) must be an integer in [1, 1e+07]"],
    ),
    (
        "sweep --n-runs zero",
        lambda t: ["sweep", _sweep(t), "--out", "o", "--n-runs", "0"],
        ["--n-runs (n_runs) must be an integer in [1, 1e+07], got 0"],
    ),
    (
        "sweep --n-runs text",
        lambda t: ["sweep", _sweep(t), "--out", "o", "--n-runs", "many"],
        ["--n-runs: must be an integer"],
    ),
    (
        "sweep --workers zero",
        lambda t: ["sweep", _sweep(t), "--out", "o", "--workers", "0"],
        ["--workers: must be an integer > 0"],
    ),
    (
        "sweep --workers too many",
        lambda t: ["sweep", _sweep(t), "--out", "o", "--workers", "4096"],
        ["--workers must be an integer in [1,"],
    ),
    ("sweep --out missing", lambda t: ["sweep", _sweep(t)], ["--out"]),
    (
        "sweep --out a file",
        lambda t: ["sweep", _sweep(t), "--out", str(_write(t / "f.txt", "x"))],
        ["is an existing file"],
    ),
    (
        "sweep --scheduler form",
        lambda t: ["sweep", _sweep(t), "--out", "o", "--scheduler", "localhost:8786"],
        ["tcp://HOST:PORT"],
    ),
    (
        "sweep --scheduler refused",
        lambda t: ["sweep", _sweep(t), "--out", "o", "--scheduler", "tcp://127.0.0.1:1"],
        ["--scheduler tcp://127.0.0.1:1: connection refused"],
    ),
    (
        "sweep --scheduler no port",
        lambda t: ["sweep", _sweep(t), "--out", "o", "--scheduler", "tcp://127.0.0.1"],
        ["--scheduler tcp://127.0.0.1"],
    ),
    (
        "sweep --scheduler bad port",
        lambda t: ["sweep", _sweep(t), "--out", "o", "--scheduler", "tcp://127.0.0.1:99999"],
        ["port must be in [1, 65535]"],
    ),
    (
        "sweep --scheduler unknown host",
        lambda t: ["sweep", _sweep(t), "--out", "o", "--scheduler", "tcp://no-such-host.invalid:8786"],
        ["unknown host"],
    ),
    (
        "sweep --scheduler scheme",
        lambda t: ["sweep", _sweep(t), "--out", "o", "--scheduler", "ucx://127.0.0.1:1"],
        ["the scheme must be tcp:// or tls://", "got ucx://"],
    ),
    (
        "sweep --workers with --scheduler",
        lambda t: ["sweep", _sweep(t), "--out", "o", "--scheduler", "tcp://127.0.0.1:1", "--workers", "1"],
        ["--workers sets cores on this machine"],
    ),
    ("reproduce paper", lambda t: ["reproduce", "smith2020", "--out", "o"], ["invalid choice: 'smith2020'"]),
    ("reproduce --out missing", lambda t: ["reproduce", "jin2017"], ["--out"]),
    ("reproduce --out empty", lambda t: ["reproduce", "jin2017", "--out", ""], ["--out must name a directory"]),
    (
        "reproduce --scenario nan duration",
        lambda t: ["reproduce", "jin2017", "--out", "o", "--scenario", _nan_experiment(t), "--duration", "1"],
        ["F.toml: duration_s must be a finite number", "nan"],
    ),
    (
        "reproduce --duration not whole periods",
        lambda t: ["reproduce", "jin2017", "--out", "o", "--duration", "0.0007"],
        ["--duration (duration_s) must be a whole number", "0.0007"],
    ),
    (
        "reproduce --duration too long",
        lambda t: ["reproduce", "jin2017", "--out", "o", "--duration", "2e6"],
        ["--duration (duration_s) must be in (0, 1e+06]"],
    ),
    (
        "reproduce --duration negative",
        lambda t: ["reproduce", "jin2017", "--out", "o", "--duration", "-1"],
        ["--duration (duration_s) must be in (0, 1e+06], got -1.0"],
    ),
    (
        "reproduce --duration nan",
        lambda t: ["reproduce", "jin2017", "--out", "o", "--duration", "nan"],
        ["--duration (duration_s) must be a finite number"],
    ),
    (
        "reproduce --seed negative",
        lambda t: ["reproduce", "jin2017", "--out", "o", "--seed", "-1"],
        ["--seed (seed) must be an integer >= 0"],
    ),
    (
        "reproduce --workers",
        lambda t: ["reproduce", "jin2017", "--out", "o", "--workers", "0"],
        ["--workers: must be an integer in (0, 64]"],
    ),
    (
        "reproduce --controllers",
        lambda t: ["reproduce", "jin2017", "--out", "o", "--controllers", "pid"],
        ["--controllers", "invalid choice"],
    ),
    (
        "reproduce --controller of a kind not flown",
        lambda t: ["reproduce", "jin2017", "--out", "o", "--controller", _controller_file(t, "pid")],
        ["--controller: a file of kind 'pid', which this reproduction does not fly"],
    ),
    (
        "reproduce --controller of a kind left out by --controllers",
        lambda t: [
            "reproduce",
            "jin2017",
            "--out",
            "o",
            "--controllers",
            "hinf",
            "--controller",
            _controller_file(t, "adaptive_st"),
        ],
        ["--controller: a file of kind 'adaptive_st'", "--controllers hinf"],
    ),
    (
        "reproduce yang2013 --controller",
        lambda t: ["reproduce", "yang2013", "--out", "o", "--controller", _controller_file(t, "pid")],
        ["--controller: only for 'reproduce jin2017'"],
    ),
    (
        "reproduce --scenario missing",
        lambda t: ["reproduce", "jin2017", "--out", "o", "--scenario", "nope.toml"],
        ["nope.toml: cannot read file"],
    ),
    (
        "reproduce --scenario blamed on itself",
        lambda t: ["reproduce", "jin2017", "--out", "o", "--scenario", _scenario(t, mount="ceiling")],
        ["s.toml: mount must be one of"],
    ),
    (
        "reproduce yang2013 with jin2017 options",
        lambda t: ["reproduce", "yang2013", "--out", "o", "--duration", "3", "--seed", "1"],
        ["--seed, --duration: only for 'reproduce jin2017'"],
    ),
    ("linearize drag", lambda t: ["linearize", "--drag", "-1"], ["--drag: must be a finite number >= 0"]),
    ("linearize vehicle", lambda t: ["linearize", "--vehicle", "nope"], ["is neither a preset"]),
    ("design what", lambda t: ["design", "lqr"], ["invalid choice: 'lqr'"]),
    (
        "design rate",
        lambda t: ["design", "hinf", "--rate-hz", "0"],
        ["--rate-hz: must be a finite number in [1, 100000]"],
    ),
    (
        "design rate huge",
        lambda t: ["design", "hinf", "--rate-hz", "1e9"],
        ["--rate-hz: must be a finite number in [1, 100000]"],
    ),
    (
        "design vehicle",
        lambda t: ["design", "hinf", "--vehicle", str(_write(t / "b.toml", b"\xff"))],
        ["is not UTF-8 text"],
    ),
    ("check-gains controller", lambda t: ["check-gains", "--controller", "hinf"], ["invalid choice: 'hinf'"]),
    ("check-gains vehicle", lambda t: ["check-gains", "--vehicle", "nope"], ["is neither a preset"]),
    (
        "check-gains --gains of another kind",
        lambda t: ["check-gains", "--gains", _controller_file(t, "pid")],
        ["--gains pid.toml: controller.kind must be 'adaptive_st'", "got 'pid'"],
    ),
    ("check-gains --gains missing", lambda t: ["check-gains", "--gains", "nope.toml"], ["nope.toml: cannot read file"]),
    ("bench option", lambda t: ["bench", "--slow"], ["unrecognized arguments: --slow"]),
    ("no command", lambda t: [], ["the following arguments are required: COMMAND"]),
    ("unknown command", lambda t: ["fly"], ["invalid choice: 'fly'"]),
]


@pytest.mark.parametrize(("name", "setup", "needles"), OPTION_CASES, ids=[c[0] for c in OPTION_CASES])
def test_bad_options_name_the_option(tmp_path, monkeypatch, capsys, name, setup, needles):
    argv = setup(tmp_path)
    before = _files(tmp_path)
    code, _, err = _cli(argv, tmp_path, monkeypatch, capsys)
    assert code == 2, err
    assert "Traceback" not in err
    for needle in needles:
        assert needle in err, (needle, err)
    assert _files(tmp_path) == before


# -- sweep files ----------------------------------------------------------------------------------
SWEEP_CASES = [
    ("n_runs huge", {"n_runs": 10**12}, ["n_runs must be an integer in [1, 1e+07]"]),
    ("seed negative", {"seed": -2}, ["seed must be an integer >= 0"]),
    ("chunk", {"chunk_size": 0}, ["chunk_size must be an integer in [1, 100000]"]),
    ("scenario missing", {"scenario": "nope.toml"}, ["scenario 'nope.toml'", "cannot read file"]),
    ("scenario not text", {"scenario": 3}, ["scenario must be a string"]),
    ("scenario invalid", {"scenario": "bad.toml"}, ["scenario (cascaded_pid): mount must be one of"]),
    ("controllers", {"controllers": "pid"}, ["controllers must be a non-empty list"]),
    ("controllers twice", {"controllers": ["pid", "pid"]}, ["lists a kind twice"]),
    ("uncertain missing", {"uncertain": ...}, ["uncertain is required"]),
    (
        "uncertain name",
        {"uncertain": {"colour": {"low": 1, "high": 2}}},
        ["uncertain.colour is not an uncertain quantity"],
    ),
    ("uncertain range", {"uncertain": {"mass": {"low": 2.0, "high": 1.0}}}, ["uncertain.mass", "low <= high"]),
    (
        "uncertain nothing to scale",
        {"uncertain": {"wind": {"low": 0.5, "high": 2.0}}},
        ["uncertain.wind has nothing to scale"],
    ),
    ("window name", {"metrics": {"windows": {"a.b": [0.0, 0.1]}}}, ["metrics.windows.a.b is not a valid name"]),
    ("window after the end", {"metrics": {"windows": {"w": [0.5, 0.6]}}}, ["metrics.windows.w must start before"]),
    ("event after the end", {"metrics": {"events": {"e": 0.5}}}, ["metrics.events.e must be <"]),
    (
        "signal column taken",
        {"metrics": {"signals": {"run": {"signal": "x", "time_s": 0.1}}}},
        ["metrics.signals.run is a column of runs.parquet already"],
    ),
    ("success column", {"success": {"nothing": 1.0}}, ["success.nothing is not a metric column"]),
    ("plots", {"plots": {"metrics": ["nothing"]}}, ["plots.metrics", "unknown metric columns"]),
    (
        "event held past the end",
        {"metrics": {"events": {"e": 0.1}, "hold_s": 0.15}},
        ["metrics.events.e must be <= duration_s - hold_s = 0.05"],
    ),
    (
        "hold as long as the run",
        {"metrics": {"events": {"e": 0.0}, "hold_s": 0.2}},
        ["metrics.hold_s must be < the scenario's duration_s"],
    ),
    ("success never reachable", {"success": {"all.roll_deg.rms": -1.0}}, ["the metric is never negative"]),
    (
        "plots twice",
        {"plots": {"metrics": ["all.roll_deg.rms", "all.roll_deg.rms"]}},
        ["plots.metrics names ['all.roll_deg.rms'] more than once"],
    ),
    (
        "factor huge",
        {"uncertain": {"mass": {"low": 0.5, "high": 1e4}}},
        ["uncertain.mass.high must be in [0.001, 1000]"],
    ),
    (
        "factor spread zero",
        {"uncertain": {"mass": {"dist": "normal", "mean": 1.0, "std": 0.0}}},
        ["uncertain.mass.std must be in (0, 1000], got 0.0"],
    ),
    ("unknown key", {"colour": "red"}, ["colour is not a known key"]),
]


@pytest.mark.parametrize(("name", "change", "needles"), SWEEP_CASES, ids=[c[0] for c in SWEEP_CASES])
@pytest.mark.parametrize("command", ["validate", "sweep"])
def test_bad_sweep_files_name_the_key(tmp_path, monkeypatch, capsys, name, change, needles, command):
    _scenario(tmp_path)
    _write(tmp_path / "bad.toml", _set(SCENARIO, "mount", "ceiling"))
    table = SWEEP
    for key, value in change.items():
        table = _set(table, key, value)
    _write(tmp_path / "sw.toml", table)
    before = _files(tmp_path)
    argv = ["validate", "sw.toml"] if command == "validate" else ["sweep", "sw.toml", "--out", "o", "--quiet"]
    code, _, err = _cli(argv, tmp_path, monkeypatch, capsys)
    assert code == 2, err
    assert "Traceback" not in err
    for needle in needles:
        assert needle in err, (needle, err)
    assert _files(tmp_path) == before


# -- a sweep's output directory that holds the wrong kind of thing ---------------------------------
def _taken(out: Path, name: str, kind: str) -> None:
    out.mkdir(exist_ok=True)
    path = out / name
    path.parent.mkdir(parents=True, exist_ok=True)
    if kind == "dir":
        path.mkdir()
    elif kind == "file":
        path.write_text("x")
    else:
        path.symlink_to(out / "elsewhere")


LAYOUT_CASES = [
    (".lock", "dir", "o/.lock is a directory where the sweep keeps a file"),
    (".lock", "symlink", "o/.lock is a symbolic link where the sweep keeps its lock"),
    ("sweep.json", "dir", "o/sweep.json is a directory where the sweep keeps a file"),
    ("runs.parquet", "dir", "o/runs.parquet is a directory where the sweep keeps a file"),
    ("chunks", "file", "o/chunks is a file where the sweep keeps a directory of chunks"),
    ("chunks/cascaded_pid", "file", "o/chunks/cascaded_pid is a file where the sweep keeps a directory"),
]


@pytest.mark.parametrize(("name", "kind", "needle"), LAYOUT_CASES, ids=[f"{c[0]} {c[1]}" for c in LAYOUT_CASES])
def test_a_sweep_directory_holding_the_wrong_kind_of_thing_is_refused_first(
    tmp_path, monkeypatch, capsys, name, kind, needle
):
    argv = ["sweep", _sweep(tmp_path), "--out", "o", "--quiet"]
    _taken(tmp_path / "o", name, kind)
    before = _files(tmp_path)
    code, _, err = _cli(argv, tmp_path, monkeypatch, capsys)
    assert code == 2, err
    assert "Traceback" not in err
    assert needle in err, err
    assert _files(tmp_path) == before
