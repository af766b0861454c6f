"""A corpus of bad inputs against the ArduPilot SITL commands (``tricopter sitl``, ``sitl params``,
``sitl fly-check``) and ``validate`` of ``[sitl]`` scenarios: exit 2, the key or option named with
its value and range, no traceback, nothing served and nothing written. Then the warnings a SITL
scenario earns, and fly-check's children that die: noticed at once, with their status and last
lines.

Each case builds its files in a fresh directory, runs the command line in this process (the
fly-check children in a subprocess, bounded) and compares the directory before and after.
"""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from corpus import SITL_SCENARIO, assert_refused, changed, cli, files, write
from tricopter.sitl.bridge import free_instance

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "scenarios"
SITL = SITL_SCENARIO


def _argv(command: str, file: str = "s.toml") -> list[str]:
    if command == "validate":
        return ["validate", file]
    if command == "params":
        return ["sitl", "params", file]
    return ["sitl", file, "--instance", str(free_instance()), "--out", "o", "--quiet"]


COMMANDS = ["validate", "params", "serve"]


# -- the [sitl] table: every key --------------------------------------------------------------------
# (name, change of SITL, needles)
SITL_TABLE_CASES = [
    ("motor twice", {"sitl.motor_channels": [1, 1, 4]},
     ["sitl.motor_channels must be 3 different channels", "got [1, 1, 4]", "channel 1 twice"]),
    ("motors all one", {"sitl.motor_channels": [2, 2, 2]}, ["sitl.motor_channels must be 3 different", "[2, 2, 2]"]),
    ("motor zero", {"sitl.motor_channels": [0, 2, 4]}, ["sitl.motor_channels", "in [1, 32]", "got [0, 2, 4]"]),
    ("motor 33", {"sitl.motor_channels": [1, 2, 33]}, ["sitl.motor_channels", "in [1, 32]", "got [1, 2, 33]"]),
    ("motor negative", {"sitl.motor_channels": [-1, 2, 4]}, ["sitl.motor_channels", "in [1, 32]", "got [-1, 2, 4]"]),
    ("two motors", {"sitl.motor_channels": [1, 2]}, ["sitl.motor_channels must be 3", "got [1, 2]"]),
    ("four motors", {"sitl.motor_channels": [1, 2, 3, 4]}, ["sitl.motor_channels must be 3", "got [1, 2, 3, 4]"]),
    ("motor fraction", {"sitl.motor_channels": [1.5, 2, 4]}, ["sitl.motor_channels", "got [1.5, 2, 4]"]),
    ("motor bool", {"sitl.motor_channels": [True, 2, 4]}, ["sitl.motor_channels", "got [True, 2, 4]"]),
    ("motors text", {"sitl.motor_channels": "1,2,4"}, ["sitl.motor_channels", "got '1,2,4'"]),
    ("motors a number", {"sitl.motor_channels": 1}, ["sitl.motor_channels", "got 1"]),
    ("servo on a motor", {"sitl.servo_channel": 4},
     ["sitl.servo_channel", "is one of the motor channels [1, 2, 4]", "got 4"]),
    ("servo on a moved motor", {"sitl.motor_channels": [3, 5, 6], "sitl.servo_channel": 5},
     ["sitl.servo_channel", "motor channels [3, 5, 6]", "got 5"]),
    ("servo zero", {"sitl.servo_channel": 0}, ["sitl.servo_channel must be an integer in [1, 32]", "got 0"]),
    ("servo 33", {"sitl.servo_channel": 33}, ["sitl.servo_channel must be an integer in [1, 32]", "got 33"]),
    ("servo fraction", {"sitl.servo_channel": 7.5}, ["sitl.servo_channel must be an integer", "7.5"]),
    ("servo text", {"sitl.servo_channel": "7"}, ["sitl.servo_channel", "'7'"]),
    ("pwm range empty", {"sitl.pwm_min_us": 1500.0, "sitl.pwm_max_us": 1500.0},
     ["sitl.pwm_max_us must be above pwm_min_us = 1500", "got 1500"]),
    ("pwm range backwards", {"sitl.pwm_min_us": 2000.0, "sitl.pwm_max_us": 1000.0},
     ["sitl.pwm_max_us must be above pwm_min_us = 2000", "got 1000"]),
    ("pwm min low", {"sitl.pwm_min_us": 400.0}, ["sitl.pwm_min_us must be in [500, 2500]", "got 400"]),
    ("pwm max high", {"sitl.pwm_max_us": 3000.0}, ["sitl.pwm_max_us must be in [500, 2500]", "got 3000"]),
    ("pwm nan", {"sitl.pwm_max_us": float("nan")}, ["sitl.pwm_max_us must be a finite number", "nan"]),
    ("pwm text", {"sitl.pwm_min_us": "1000"}, ["sitl.pwm_min_us", "'1000'"]),
    ("expo high", {"sitl.thrust_expo": 1.5}, ["sitl.thrust_expo must be in [-1, 1]", "got 1.5"]),
    ("expo low", {"sitl.thrust_expo": -1.5}, ["sitl.thrust_expo must be in [-1, 1]", "got -1.5"]),
    ("expo inf", {"sitl.thrust_expo": float("inf")}, ["sitl.thrust_expo must be a finite number"]),
    ("spin min at max", {"sitl.spin_min": 0.5, "sitl.spin_max": 0.5}, ["sitl.spin_", "spin_min < spin_max", "0.5"]),
    ("spin arm above min", {"sitl.spin_arm": 0.2}, ["sitl.spin_", "spin_arm <= spin_min", "0.2"]),
    ("spin max above 1", {"sitl.spin_max": 1.2}, ["sitl.spin_max must be in [0, 1]", "got 1.2"]),
    ("spin min negative", {"sitl.spin_min": -0.1}, ["sitl.spin_min must be in [0, 1]", "got -0.1"]),
    ("spins all backwards", {"sitl.spin_arm": 0.5, "sitl.spin_min": 0.4, "sitl.spin_max": 0.3},
     ["spin_arm <= spin_min", "spin_min < spin_max", "0.5", "0.4", "0.3"]),
    ("servo trim above max", {"sitl.servo_trim_us": 2100.0},
     ["sitl.servo_trim_us must be strictly between servo_min_us = 1000 and servo_max_us = 2000", "got 2100"]),
    ("servo trim at min", {"sitl.servo_trim_us": 1000.0}, ["sitl.servo_trim_us must be strictly between", "got 1000"]),
    ("servo range backwards", {"sitl.servo_min_us": 2000.0, "sitl.servo_max_us": 1000.0},
     ["sitl.servo_trim_us must be strictly between servo_min_us = 2000 and servo_max_us = 1000"]),
    ("servo min out of range", {"sitl.servo_min_us": 3000.0}, ["sitl.servo_min_us must be in [500, 2500]"]),
    ("pwm and servo both wrong", {"sitl.pwm_min_us": 2000.0, "sitl.pwm_max_us": 1000.0, "sitl.servo_trim_us": 900.0},
     ["sitl.pwm_max_us must be above pwm_min_us", "sitl.servo_trim_us must be strictly between"]),
    ("reversed text", {"sitl.servo_reversed": "yes"}, ["sitl.servo_reversed must be true or false", "'yes'"]),
    ("reversed number", {"sitl.servo_reversed": 1}, ["sitl.servo_reversed must be true or false", "got 1"]),
    ("log rate zero", {"sitl.log_rate_hz": 0.0}, ["sitl.log_rate_hz must be in [0.01, 10000]", "got 0.0"]),
    ("log rate tiny", {"sitl.log_rate_hz": 1e-300}, ["sitl.log_rate_hz must be in [0.01, 10000]", "got 1e-300"]),
    ("log rate huge", {"sitl.log_rate_hz": 1e5}, ["sitl.log_rate_hz must be in [0.01, 10000]", "got 100000.0"]),
    ("timeout zero", {"sitl.timeout_s": 0.0}, ["sitl.timeout_s must be in (0, 3600]", "got 0.0"]),
    ("timeout negative", {"sitl.timeout_s": -1.0}, ["sitl.timeout_s must be in (0, 3600]", "got -1.0"]),
    ("timeout nan", {"sitl.timeout_s": float("nan")}, ["sitl.timeout_s must be a finite number"]),
    ("timeout a year", {"sitl.timeout_s": 3e7}, ["sitl.timeout_s must be in (0, 3600]"]),
    ("wait zero", {"sitl.wait_s": 0.0}, ["sitl.wait_s must be in (0, 86400]", "got 0.0"]),
    ("wait huge", {"sitl.wait_s": 1e9}, ["sitl.wait_s must be in (0, 86400]"]),
    ("jump zero", {"sitl.max_frame_jump": 0}, ["sitl.max_frame_jump must be an integer in [1, 100000]", "got 0"]),
    ("jump huge", {"sitl.max_frame_jump": 10**6},
     ["sitl.max_frame_jump must be an integer in [1, 100000]", "got 1000000"]),
    ("jump fraction", {"sitl.max_frame_jump": 1.5}, ["sitl.max_frame_jump must be an integer", "1.5"]),
    ("jump bool", {"sitl.max_frame_jump": True}, ["sitl.max_frame_jump", "boolean"]),
    ("unknown key", {"sitl.colour": "red"}, ["sitl.colour is not a known key"]),
    ("misspelt key", {"sitl.motor_channel": [1, 2, 4]}, ["sitl.motor_channel is not a known key"]),
    ("sitl not a table", {"sitl": 3}, ["sitl must be a table", "got 3"]),
]  # fmt: skip


@pytest.mark.parametrize(("name", "change", "needles"), SITL_TABLE_CASES, ids=[c[0] for c in SITL_TABLE_CASES])
@pytest.mark.parametrize("command", COMMANDS)
def test_a_bad_sitl_table_is_refused_naming_the_key(tmp_path, monkeypatch, capsys, name, change, needles, command):
    write(tmp_path / "s.toml", changed(SITL, change))
    before = files(tmp_path)
    code, _, err = cli(_argv(command), tmp_path, monkeypatch, capsys)
    assert_refused(code, err, needles, before, tmp_path)


# -- a SITL scenario asking for what the bridge never does -----------------------------------------
_TRAJECTORY = {"kind": "hold", "point_m": [0.0, 0.0, 1.5]}
CROSS_CASES = [
    ("test-bed mount", {"mount": "testbed"},
     ["mount must be 'free' in a scenario with [sitl]", "ArduPilot", "got 'testbed'"]),
    ("test-bed mount with a controller", {"mount": "testbed", "controller": {"kind": "cascaded_pid"},
                                          "reference": {"altitude_m": 1.0}},
     ["mount must be 'free' in a scenario with [sitl]", "got 'testbed'"]),
    ("flight sensors", {"sensors": {"kind": "flight"}},
     ["sensors.kind", "'flight'", "ArduPilot simulates its own sensors"]),
    ("noiseless flight sensors", {"sensors": {"kind": "flight", "noiseless": True}},
     ["sensors.kind", "ArduPilot simulates its own sensors"]),
    ("an estimator", {"sensors": {"kind": "flight"}, "estimator": {"kind": "complementary"}},
     ["estimator is not used", "ArduPilot runs its own estimator"]),
    ("no estimator, said", {"estimator": {"kind": "none"}}, ["estimator is not used", "ArduPilot"]),
    ("a trajectory", {"trajectory": _TRAJECTORY}, ["trajectory is not flown", "ArduPilot is the controller"]),
    ("a trajectory and its gains", {"trajectory": _TRAJECTORY, "position_control": {"bandwidth_hz": 0.5}},
     ["trajectory is not flown", "position_control is not used", "ArduPilot is the controller"]),
    ("position gains alone", {"position_control": {"bandwidth_hz": 0.5}}, ["position_control"]),
    ("reference steps", {"reference": {"altitude_m": 1.0, "steps": [{"time_s": 1.0, "altitude_m": 2.0}]}},
     ["reference.steps are not flown", "ArduPilot is the controller"]),
]  # fmt: skip


@pytest.mark.parametrize(("name", "change", "needles"), CROSS_CASES, ids=[c[0] for c in CROSS_CASES])
@pytest.mark.parametrize("command", COMMANDS)
def test_a_sitl_scenario_asking_for_what_the_bridge_never_does_is_refused(
    tmp_path, monkeypatch, capsys, name, change, needles, command
):
    write(tmp_path / "s.toml", changed(SITL, change))
    before = files(tmp_path)
    code, _, err = cli(_argv(command), tmp_path, monkeypatch, capsys)
    assert_refused(code, err, needles, before, tmp_path)


NO_SITL = [
    ("a test-bed scenario", SCENARIOS / "hover_pid.toml", ["has no [sitl] table", "add one", "mount = 'testbed'"]),
    ("a free-flight scenario", SCENARIOS / "free_flight_steps.toml", ["has no [sitl] table", "add one"]),
]


@pytest.mark.parametrize(("name", "source", "needles"), NO_SITL, ids=[c[0] for c in NO_SITL])
@pytest.mark.parametrize("command", ["params", "serve", "fly-check"])
def test_a_scenario_without_a_sitl_table_is_refused_by_the_sitl_commands(
    tmp_path, monkeypatch, capsys, name, source, needles, command
):
    write(tmp_path / "s.toml", source.read_text())
    argv = ["sitl", "fly-check", "s.toml", "--arducopter", "/bin/true"] if command == "fly-check" else _argv(command)
    before = files(tmp_path)
    code, _, err = cli(argv, tmp_path, monkeypatch, capsys)
    assert_refused(code, err, needles, before, tmp_path)


def test_validate_reads_a_scenario_without_a_sitl_table_as_an_ordinary_one(tmp_path, monkeypatch, capsys):
    write(tmp_path / "s.toml", (SCENARIOS / "hover_pid.toml").read_text())
    code, out, err = cli(["validate", "s.toml"], tmp_path, monkeypatch, capsys)
    assert code == 0 and "s.toml: ok" in out and "warning" not in err, err


WARN_CASES = [
    ("an unused reference", {"reference": {"altitude_m": 1.0}}, "reference is not used"),
    ("unused test-bed sensors", {"sensors": {"yaw_white_deg": 0.1}}, "sensors is not used"),
]


@pytest.mark.parametrize(("name", "change", "needle"), WARN_CASES, ids=[c[0] for c in WARN_CASES])
@pytest.mark.parametrize("command", ["validate", "params"])
def test_what_a_sitl_scenario_may_mean_but_never_uses_is_warned_about(
    tmp_path, monkeypatch, capsys, name, change, needle, command
):
    write(tmp_path / "s.toml", changed(SITL, change))
    code, _, err = cli(_argv(command), tmp_path, monkeypatch, capsys)
    assert code == 0, err
    lines = [line for line in err.splitlines() if line.startswith("warning:")]
    assert len(lines) == 1 and needle in lines[0] and "ArduPilot" in lines[0], err
    assert "Traceback" not in err


def test_a_scenario_for_both_run_and_sitl_validates_silently_and_sitl_says_what_it_leaves_out(
    tmp_path, monkeypatch, capsys
):
    both = changed(SITL, {"controller": {"kind": "cascaded_pid"}, "reference": {"altitude_m": 1.0},
                          "sensors": {"kind": "flight"}})  # fmt: skip
    write(tmp_path / "s.toml", both)
    code, out, err = cli(["validate", "s.toml"], tmp_path, monkeypatch, capsys)
    assert code == 0 and "warning" not in err, err
    code, out, err = cli(["sitl", "params", "s.toml"], tmp_path, monkeypatch, capsys)
    assert code == 0 and "FRAME_CLASS 7" in out, err
    lines = [line for line in err.splitlines() if line.startswith("warning:")]
    assert len(lines) == 1, err
    for needle in ("[controller]", "[reference]", "[sensors]", "not used by tricopter sitl"):
        assert needle in lines[0], err


# -- the parameters written: one function per channel ----------------------------------------------------
@pytest.mark.parametrize("motors", [[1, 2, 4], [4, 2, 1], [5, 6, 8], [1, 2, 20]])
def test_sitl_params_gives_every_motor_and_the_servo_its_own_channel(tmp_path, monkeypatch, capsys, motors):
    write(tmp_path / "s.toml", changed(SITL, {"sitl.motor_channels": motors, "sitl.servo_channel": 7}))
    code, out, err = cli(["sitl", "params", "s.toml"], tmp_path, monkeypatch, capsys)
    assert code == 0, err
    params = dict(line.split() for line in out.splitlines() if line and not line.startswith("#"))
    functions = {int(k[5:-9]): int(v) for k, v in params.items() if k.startswith("SERVO") and k.endswith("_FUNCTION")}
    assert [functions[c] for c in motors] == [33, 34, 36] and functions[7] == 39
    assert sorted(f for f in functions.values() if f) == [33, 34, 36, 39]
    assert params.get("SERVO_32_ENABLE") == ("1" if max(motors) > 16 else None)


# -- command-line options -----------------------------------------------------------------------------
def _s(t: Path) -> str:
    write(t / "s.toml", SITL)
    return "s.toml"


# (name, setup(tmp) -> argv, needles)
OPTION_CASES = [
    ("no target", lambda t: ["sitl"], ["the following arguments are required"]),
    ("two scenarios", lambda t: ["sitl", _s(t), "b.toml"], ["usage: tricopter sitl SCENARIO.toml", "s.toml", "b.toml"]),
    ("params of nothing", lambda t: ["sitl", "params"], ["usage: tricopter sitl params SCENARIO.toml", "got 0"]),
    ("params of two", lambda t: ["sitl", "params", _s(t), "b.toml"],
     ["usage: tricopter sitl params SCENARIO.toml", "got 2", "s.toml", "b.toml"]),
    ("fly-check of nothing", lambda t: ["sitl", "fly-check"], ["usage: tricopter sitl fly-check SCENARIO.toml"]),
    ("fly-check of two", lambda t: ["sitl", "fly-check", _s(t), _s(t)], ["usage: tricopter sitl fly-check", "got 2"]),
    ("missing scenario", lambda t: ["sitl", "nope.toml", "--out", "o"], ["nope.toml", "cannot read file"]),
    ("scenario a directory", lambda t: ["sitl", str((t / "d.toml").mkdir() or "d.toml"), "--out", "o"],
     ["d.toml", "is a directory"]),
    ("params of a missing scenario", lambda t: ["sitl", "params", "nope.toml"], ["nope.toml", "cannot read file"]),
    ("--instance negative", lambda t: ["sitl", _s(t), "--instance", "-1"],
     ["--instance", "must be an integer in [0, 100]", "got -1"]),
    ("--instance too big", lambda t: ["sitl", _s(t), "--instance", "101"],
     ["--instance", "must be an integer in [0, 100]", "got 101"]),
    ("--instance text", lambda t: ["sitl", _s(t), "--instance", "one"], ["--instance", "got 'one'"]),
    ("--instance fraction", lambda t: ["sitl", _s(t), "--instance", "1.5"], ["--instance", "got '1.5'"]),
    ("--address empty", lambda t: ["sitl", _s(t), "--address", "", "--out", "o"],
     ["--address must name an IPv4 address or a host, got ''"]),
    ("--address not an address", lambda t: ["sitl", _s(t), "--address", "999.1.1.1", "--out", "o"],
     ["--address 999.1.1.1", "IPv4"]),
    ("--address unknown host", lambda t: ["sitl", _s(t), "--address", "no-such-host.invalid", "--out", "o"],
     ["--address no-such-host.invalid", "IPv4"]),
    ("--address with a port", lambda t: ["sitl", _s(t), "--address", "127.0.0.1:9002", "--out", "o"],
     ["--address 127.0.0.1:9002", "--instance"]),
    ("--address IPv6", lambda t: ["sitl", _s(t), "--address", "::1", "--out", "o"], ["--address ::1", "IPv4"]),
    ("--address not this machine's", lambda t: ["sitl", _s(t), "--address", "192.0.2.1", "--out", "o",
                                                 "--instance", str(free_instance())],
     ["--address 192.0.2.1", "cannot listen"]),
    ("--out empty", lambda t: ["sitl", _s(t), "--out", ""], ["--out must name a directory, got ''"]),
    ("--out a file", lambda t: ["sitl", _s(t), "--out", str(write(t / "f.txt", "x"))],
     ["--out", "f.txt is an existing file, not a directory"]),
    ("--out inside a file", lambda t: ["sitl", _s(t), "--out", str(write(t / "f.txt", "x") / "sub")],
     ["--out cannot create", "is a file, not a directory"]),
    ("--arducopter when serving", lambda t: ["sitl", _s(t), "--arducopter", "/bin/true", "--out", "o"],
     ["--arducopter is used only by 'tricopter sitl fly-check'"]),
    ("params --out", lambda t: ["sitl", "params", _s(t), "--out", "o"],
     ["--out is not used by 'tricopter sitl params'", "stdout"]),
    ("params --instance", lambda t: ["sitl", "params", _s(t), "--instance", "3"],
     ["--instance is not used by 'tricopter sitl params'"]),
    ("params --address", lambda t: ["sitl", "params", _s(t), "--address", "0.0.0.0"],
     ["--address is not used by 'tricopter sitl params'"]),
    ("params --arducopter", lambda t: ["sitl", "params", _s(t), "--arducopter", "/bin/true"],
     ["--arducopter is used only by 'tricopter sitl fly-check'"]),
    ("fly-check --address", lambda t: ["sitl", "fly-check", _s(t), "--arducopter", "/bin/true",
                                       "--address", "0.0.0.0"],
     ["--address is not used by 'tricopter sitl fly-check'", "127.0.0.1"]),
    ("fly-check --out a file", lambda t: ["sitl", "fly-check", _s(t), "--arducopter", "/bin/true", "--out",
                                          str(write(t / "f.txt", "x"))],
     ["--out", "f.txt is an existing file, not a directory"]),
    ("fly-check --instance", lambda t: ["sitl", "fly-check", _s(t), "--instance", "200"],
     ["--instance", "must be an integer in [0, 100]"]),
    ("fly-check bad scenario", lambda t: ["sitl", "fly-check", str(write(t / "b.toml", changed(SITL, {
        "sitl.servo_channel": 1}))), "--arducopter", "/bin/true"], ["sitl.servo_channel", "motor channels"]),
]  # fmt: skip


@pytest.mark.parametrize(("name", "setup", "needles"), OPTION_CASES, ids=[c[0] for c in OPTION_CASES])
def test_bad_sitl_options_name_the_option(tmp_path, monkeypatch, capsys, name, setup, needles):
    argv = setup(tmp_path)
    before = files(tmp_path)
    code, _, err = cli(argv, tmp_path, monkeypatch, capsys)
    assert_refused(code, err, needles, before, tmp_path)


def test_a_taken_port_names_the_instance(tmp_path, monkeypatch, capsys):
    n = free_instance()
    holder = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    holder.bind(("127.0.0.1", 9002 + 10 * n))
    try:
        argv = ["sitl", _s(tmp_path), "--instance", str(n), "--out", "o"]
        before = files(tmp_path)
        code, _, err = cli(argv, tmp_path, monkeypatch, capsys)
    finally:
        holder.close()
    assert_refused(code, err, [f"--instance {n}", f"cannot listen on UDP 127.0.0.1:{9002 + 10 * n}"], before, tmp_path)


# -- fly-check: the ArduCopter program ------------------------------------------------------------------
def _program(tmp: Path, kind: str) -> str:
    """A path of ``kind`` that is not a program fly-check can start."""
    if kind == "missing":
        return str(tmp / "nope" / "arducopter")
    if kind == "directory":
        (tmp / "ap").mkdir()
        return str(tmp / "ap")
    if kind == "not executable":
        return str(write(tmp / "arducopter", "#!/bin/sh\nexit 0\n"))
    if kind == "not a program":
        p = write(tmp / "arducopter", "just text, no #! line\n")
        p.chmod(0o755)
        return str(p)
    if kind == "fifo":
        os.mkfifo(tmp / "arducopter")
        return str(tmp / "arducopter")
    if kind == "device":
        return "/dev/null"
    if kind == "empty":
        return ""
    if kind == "a bare name not on PATH":
        return "arducopter-nowhere"
    raise AssertionError(kind)


PROGRAM_CASES = [
    ("missing", ["does not exist"]),
    ("directory", ["is a directory, not a program"]),
    ("not executable", ["is not executable", "chmod +x"]),
    ("not a program", ["is not a program this system can start", "ELF", "#!"]),
    ("fifo", ["is not a regular file"]),
    ("device", ["/dev/null is not a regular file"]),
    ("a bare name not on PATH", ["arducopter-nowhere", "not on PATH"]),
]


@pytest.mark.parametrize(("kind", "needles"), PROGRAM_CASES, ids=[c[0] for c in PROGRAM_CASES])
@pytest.mark.parametrize("given", ["--arducopter", "ARDUPILOT_SITL"])
def test_fly_check_refuses_a_program_it_cannot_start(tmp_path, monkeypatch, capsys, kind, needles, given):
    program = _program(tmp_path, kind)
    monkeypatch.delenv("ARDUPILOT_SITL", raising=False)
    argv = ["sitl", "fly-check", _s(tmp_path), "--out", "o"]
    if given == "--arducopter":
        argv += ["--arducopter", program]
    else:
        monkeypatch.setenv("ARDUPILOT_SITL", program)
    before = files(tmp_path)
    code, _, err = cli(argv, tmp_path, monkeypatch, capsys)
    assert_refused(code, err, [given, *needles], before, tmp_path)


def test_fly_check_without_a_program_says_where_it_looked(tmp_path, monkeypatch, capsys):
    monkeypatch.delenv("ARDUPILOT_SITL", raising=False)
    (tmp_path / "bin").mkdir()
    monkeypatch.setenv("PATH", str(tmp_path / "bin"))
    argv = ["sitl", "fly-check", _s(tmp_path)]
    before = files(tmp_path)
    code, _, err = cli(argv, tmp_path, monkeypatch, capsys)
    assert_refused(code, err, ["--arducopter", "ARDUPILOT_SITL", "PATH", str(tmp_path / "bin")], before, tmp_path)


@pytest.mark.parametrize("given", ["--arducopter", "ARDUPILOT_SITL"])
def test_fly_check_refuses_an_empty_program_name(tmp_path, monkeypatch, capsys, given):
    monkeypatch.delenv("ARDUPILOT_SITL", raising=False)
    (tmp_path / "bin").mkdir()
    monkeypatch.setenv("PATH", str(tmp_path / "bin"))
    argv = ["sitl", "fly-check", _s(tmp_path)]
    if given == "--arducopter":
        argv += ["--arducopter", ""]
        needles = ["--arducopter must name a program, got ''"]
    else:
        monkeypatch.setenv("ARDUPILOT_SITL", "")
        needles = ["ARDUPILOT_SITL is set but empty"]
    before = files(tmp_path)
    code, _, err = cli(argv, tmp_path, monkeypatch, capsys)
    assert_refused(code, err, needles, before, tmp_path)


# -- fly-check: children that die are noticed at once ------------------------------------------------------
_HANG_S = 300.0
"""A fly-check that has not ended by then hangs (its own start may compile for a minute)."""
_NOTICED_S = 30.0
"""Liveness: a fly-check whose child dies ends within this of starting its children (it takes a
second or two; before, such a check waited more than a minute for its bridge)."""


def _fly_check(tmp: Path, program: str, instance: int) -> tuple[subprocess.CompletedProcess, dict]:
    write(tmp / "s.toml", SITL)
    argv = [sys.executable, "-m", "tricopter", "sitl", "fly-check", "s.toml", "--arducopter", program,
            "--instance", str(instance), "--out", "flight"]  # fmt: skip
    done = subprocess.run(argv, cwd=tmp, capture_output=True, text=True, timeout=_HANG_S)
    assert "Traceback" not in done.stderr and "internal error" not in done.stderr, done.stderr
    report = json.loads(done.stdout[done.stdout.index("{") :])
    assert report["wall_s"] < _NOTICED_S, report
    return done, report


@pytest.mark.parametrize(
    ("script", "said"),
    [
        ("echo 'boom: no eeprom here' >&2\nexit 3\n", "arducopter exited with status 3"),
        ("echo 'boom: segfault coming'\nkill -SEGV $$\n", "arducopter was killed by signal SIGSEGV"),
    ],
    ids=["exits 3", "killed by a signal"],
)
def test_fly_check_notices_arducopter_dying_at_once_and_says_why(tmp_path, script, said):
    program = write(tmp_path / "fake-arducopter", "#!/bin/sh\n" + script)
    program.chmod(0o755)
    done, report = _fly_check(tmp_path, str(program), free_instance())
    assert done.returncode == 1 and not report["passed"], report
    assert said in report["failed_at"] and "boom" in report["failed_at"], report
    assert any("boom" in line for line in report["ardupilot_tail"]), report


def test_fly_check_notices_the_bridge_dying_and_says_why(tmp_path):
    """The bridge cannot have its port (another program holds it): the check ends at once with the
    bridge's own message, and stops the ArduCopter it started."""
    program = write(tmp_path / "fake-arducopter", f"#!/bin/sh\necho $$ > {tmp_path}/pid\nexec sleep 60\n")
    program.chmod(0o755)
    n = free_instance()
    holder = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    holder.bind(("127.0.0.1", 9002 + 10 * n))
    try:
        done, report = _fly_check(tmp_path, str(program), n)
    finally:
        holder.close()
    assert done.returncode == 1 and not report["passed"], report
    assert "the bridge exited with status 2" in report["failed_at"], report
    assert f"cannot listen on UDP 127.0.0.1:{9002 + 10 * n}" in report["failed_at"], report
    pid = int((tmp_path / "pid").read_text())
    for _ in range(50):  # its ArduCopter stopped with it
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            break
        time.sleep(0.1)
    else:
        pytest.fail(f"the fake arducopter {pid} still runs")
