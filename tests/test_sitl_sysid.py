"""``tricopter sitl fly-sysid``: bad arguments refused before anything starts; and (with
``ARDUPILOT_SITL``) the whole chain with the real ArduCopter: the bridge serves generic_y3
mis-labelled, ArduCopter (given the nominal preset's parameters) flies SystemID chirps, and
``tricopter identify`` finds the served vehicle from ArduCopter's own DataFlash log."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import pytest

from ardupilot_run import needs_ardupilot, tricopter_in_netns
from corpus import SITL_SCENARIO, assert_refused, cli, files, write
from tricopter.errors import TricopterError
from tricopter.identify.dataflash import MODEL_ERROR_REL
from tricopter.params import load_vehicle
from tricopter.sitl.bridge import free_instance
from tricopter.sitl.fly_sysid import fly_sysid
from tricopter.sitl.serve import load_sitl_scenario

ROOT = Path(__file__).resolve().parents[1]
SERVED_FILE = "scenarios/sitl_tri_mislabelled.toml"
NOMINAL_FILE = "scenarios/sitl_tri.toml"

SITL = SITL_SCENARIO


# -- refused before anything starts ------------------------------------------------------------------
BAD_OPTIONS = [
    (["--chirp-s", "1"], ["--chirp-s", "[2, 120]", "got 1"]),
    (["--chirp-s", "nan"], ["--chirp-s", "[2, 120]", "nan"]),
    (["--chirp-s", "long"], ["--chirp-s", "a finite number", "'long'"]),
    (["--speedup", "0"], ["--speedup", "[0.2, 10]", "got 0"]),
    (["--speedup", "50"], ["--speedup", "[0.2, 10]", "got 50"]),
    (["--instance", "101"], ["--instance", "[0, 100]", "got 101"]),
    (["--axes", "roll,spin"], ["--axes", "roll,pitch,yaw,thrust", "'spin'"]),
    (["--axes", "roll,pitch,roll"], ["--axes", "each once", "roll more than once"]),
    (["--axes", ""], ["--axes", "at least one of roll,pitch,yaw,thrust", "got none"]),
    (["--params-from", " "], ["--params-from", "must name a scenario"]),
    (["--params-from", "missing.toml"], ["--params-from missing.toml", "cannot read file"]),
    (["--gains-for", "generic_y3"], ["--gains-for is not used by 'tricopter sitl fly-sysid'"]),
    (["--address", "127.0.0.1"], ["--address is not used by 'tricopter sitl fly-sysid'"]),
]


@pytest.mark.parametrize(("extra", "needles"), BAD_OPTIONS, ids=[" ".join(c[0]) or "empty" for c in BAD_OPTIONS])
def test_fly_sysid_refuses_a_bad_option_naming_it_and_its_range(tmp_path, monkeypatch, capsys, extra, needles):
    monkeypatch.delenv("ARDUPILOT_SITL", raising=False)  # refused before the program is looked for
    monkeypatch.setenv("PATH", str(tmp_path / "bin"))
    write(tmp_path / "s.toml", SITL)
    before = files(tmp_path)
    code, _, err = cli(["sitl", "fly-sysid", "s.toml", "--out", "o", *extra], tmp_path, monkeypatch, capsys)
    assert_refused(code, err, needles, before, tmp_path)


def test_fly_sysid_needs_out_and_the_other_commands_refuse_its_options(tmp_path, monkeypatch, capsys):
    write(tmp_path / "s.toml", SITL)
    before = files(tmp_path)
    code, _, err = cli(["sitl", "fly-sysid", "s.toml"], tmp_path, monkeypatch, capsys)
    assert_refused(code, err, ["--out is required", "sysid.BIN"], before, tmp_path)
    for command in (["fly-check", "s.toml"], ["params", "s.toml"], ["s.toml"]):
        for option, value in (("--chirp-s", "8"), ("--speedup", "3"), ("--axes", "roll"), ("--params-from", "s.toml")):
            code, _, err = cli(["sitl", *command, option, value], tmp_path, monkeypatch, capsys)
            assert_refused(code, err, [f"{option} is used only by 'tricopter sitl fly-sysid'"], before, tmp_path)


@pytest.mark.parametrize(
    ("kwargs", "needles"),
    [
        ({"chirp_s": 0.5}, ["chirp_s", "[2, 120]", "0.5"]),
        ({"f_start_hz": 0.0}, ["f_start_hz", "[0.05, 50]", "got 0.0"]),
        ({"f_stop_hz": 500.0}, ["f_stop_hz", "[0.1, 100]", "500.0"]),
        ({"f_start_hz": 12.0, "f_stop_hz": 12.0}, ["f_start_hz must be below f_stop_hz", "12 and 12"]),
        ({"speedup": float("inf")}, ["speedup", "[0.2, 10]", "inf"]),
        ({"timeout_s": 10.0}, ["timeout_s", "[60, 86400]", "10.0"]),
        ({"instance": 1.5}, ["instance", "an integer in [0, 100]", "1.5"]),
        ({"axes": ("roll", "wobble")}, ["axes", "roll,pitch,yaw,thrust", "'wobble'"]),
        ({"axes": ()}, ["axes", "at least one"]),
    ],
)
def test_fly_sysid_refuses_bad_arguments_before_anything_starts(tmp_path, monkeypatch, kwargs, needles):
    monkeypatch.delenv("ARDUPILOT_SITL", raising=False)
    monkeypatch.setenv("PATH", str(tmp_path / "bin"))
    before = files(tmp_path)
    with pytest.raises(TricopterError) as info:
        fly_sysid(str(ROOT / SERVED_FILE), out=tmp_path / "o", **kwargs)
    for needle in needles:
        assert needle in str(info.value), (needle, str(info.value))
    assert files(tmp_path) == before


def test_the_served_scenario_is_generic_y3_mislabelled_in_calm_air():
    served, nominal = load_sitl_scenario(ROOT / SERVED_FILE), load_sitl_scenario(ROOT / NOMINAL_FILE)
    v, preset = served.vehicle, load_vehicle("generic_y3")
    assert nominal.vehicle == preset and not served.disturbance_specs
    assert v.mass_kg == pytest.approx(1.2 * preset.mass_kg)
    for i in range(3):
        assert v.inertia_kgm2[i][i] == pytest.approx(1.3 * preset.inertia_kgm2[i][i])
    assert v.rotor.thrust_coeff_Ns2prad2 == pytest.approx(0.9 * preset.rotor.thrust_coeff_Ns2prad2)
    assert v.rotor.time_constant_s == pytest.approx(1.5 * preset.rotor.time_constant_s)
    assert v.servo == preset.servo and v.geometry == preset.geometry and served.sitl == nominal.sitl


@pytest.mark.xdist_group("sitl")  # it binds the SITL ports on this machine: with the other SITL tests, one at a time
def test_fly_sysid_notices_arducopter_dying_and_still_writes_its_report(tmp_path):
    """A program that dies at once ends the flight at once (the bridge stopped with it), the report
    saying why, in report.json too; there is no log to keep."""
    program = write(tmp_path / "fake-arducopter", "#!/bin/sh\necho 'boom: no eeprom here' >&2\nexit 3\n")
    program.chmod(0o755)
    write(tmp_path / "s.toml", SITL)
    argv = [sys.executable, "-m", "tricopter", "sitl", "fly-sysid", "s.toml", "--arducopter", str(program),
            "--instance", str(free_instance()), "--out", "o", "--quiet"]  # fmt: skip
    done = subprocess.run(argv, cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert "Traceback" not in done.stderr, done.stderr
    report = json.loads(done.stdout[done.stdout.index("{") :])
    assert done.returncode == 1 and not report["passed"], report
    assert "arducopter exited with status 3" in report["failed_at"] and "boom" in report["failed_at"], report
    assert report["wall_s"] < 30.0 and "bin" not in report and report["steps"] == {}, report
    assert json.loads((tmp_path / "o" / "report.json").read_text())["failed_at"] == report["failed_at"]
    assert {"sysid.parm", "ardupilot.log", "bridge.log"} <= {p.name for p in (tmp_path / "o").iterdir()}


@pytest.mark.xdist_group("sitl")  # it binds the SITL ports on this machine: with the other SITL tests, one at a time
def test_fly_sysids_own_limit_bounds_the_waits_to_connect(tmp_path):
    """A program that starts and never answers MAVLink ends the flight at ``timeout_s`` (60 s, its
    least), not at the 400 s the waits to connect allow themselves on a loaded machine; the
    report names the wait. The bridge waits 600 s for its first frame: with the corpus's 0.5 s it
    ended by itself as soon as it served, which a warm compiled-code cache makes a few seconds
    (the flight then ended on the bridge's exit, not on the wait this test is about)."""
    program = write(tmp_path / "silent-arducopter", "#!/bin/sh\nexec sleep 600\n")
    program.chmod(0o755)
    scenario = write(tmp_path / "s.toml", {**SITL, "sitl": {**SITL["sitl"], "wait_s": 600.0}})
    t0 = time.monotonic()
    report = fly_sysid(str(scenario), arducopter=str(program), out=tmp_path / "o", timeout_s=60.0,
                       instance=free_instance())  # fmt: skip
    wall = time.monotonic() - t0
    assert not report["passed"], report
    said = report["failed_at"]
    assert "no MAVLink heartbeat" in said or "did not start serving" in said, said
    assert 55.0 < report["wall_s"] < 75.0 and wall < 150.0, (report["wall_s"], wall)
    assert json.loads((tmp_path / "o" / "report.json").read_text())["failed_at"] == said


def test_start_children_leaves_nothing_running_when_the_bridge_cannot_start(tmp_path, monkeypatch):
    """ArduPilot starts first; if the bridge's process then cannot be made (no memory or no
    process left), ArduPilot is stopped, the logs are closed, and the error says which."""
    import errno
    import os

    from tricopter.sitl import ardupilot_process

    program = write(tmp_path / "sleepy-arducopter", "#!/bin/sh\nexec sleep 600\n")
    program.chmod(0o755)
    real_popen, made = subprocess.Popen, []

    def popen(argv, **kwargs):
        if made:  # the second: the bridge
            raise OSError(errno.EAGAIN, "Resource temporarily unavailable")
        made.append(real_popen(argv, **kwargs))
        return made[-1]

    monkeypatch.setattr(ardupilot_process.subprocess, "Popen", popen)
    fds = len(os.listdir("/proc/self/fd"))
    with pytest.raises(TricopterError) as info:
        ardupilot_process.start_children(str(program), [], 1.0, 0, "s.toml", tmp_path / "out", tmp_path)
    assert "the bridge" in str(info.value) and "Resource temporarily unavailable" in str(info.value)
    assert made[0].poll() is not None  # ArduPilot stopped
    assert len(os.listdir("/proc/self/fd")) == fds  # both logs closed
    assert {p.name for p in tmp_path.iterdir()} >= {"bridge.log", "ardupilot.log", "ardupilot"}


# -- the whole chain with ArduPilot -------------------------------------------------------------------
CHIRP_S = 8.0
SPEEDUP = 5.0
GOALS = {"b": 0.05, "J_xx": 0.05, "J_yy": 0.05, "J_zz": 0.10, "tau_motor": 0.10, "tau_servo": 0.15}
"""The issue's accuracy on the served truth (relative)."""


@needs_ardupilot
def test_arducopters_systemid_log_of_a_mislabelled_vehicle_identifies_the_served_one(tmp_path):
    """Serve generic_y3 mis-labelled, fly ArduCopter's SystemID on it with the nominal preset's
    parameters, identify from the nominal preset with the mass weighed, compare with the served
    truth; then fly the check with ArduPilot's own rate gains and with those designed on the
    identified model. Each truth is asserted inside 3 sigma of its estimate (below)."""
    out = tmp_path / "sysid"
    t0 = time.monotonic()
    done, report = tricopter_in_netns(["sitl", "fly-sysid", SERVED_FILE, "--params-from", NOMINAL_FILE, "--out", out,
                                       "--chirp-s", f"{CHIRP_S:g}", "--speedup", f"{SPEEDUP:g}"], 1200)  # fmt: skip
    flight_s = time.monotonic() - t0
    assert done.returncode == 0 and report["passed"], (report.get("failed_at"), done.stderr[-2000:])
    assert [c["axis"] for c in report["chirps"]] == ["roll", "pitch", "yaw", "thrust"]
    assert all(c["said"][-1] == "SystemID Finished" for c in report["chirps"]), report["chirps"]
    assert (out / "sysid.BIN").stat().st_size == report["bin_bytes"] > 1_000_000
    assert (out / "flight" / "timeseries.parquet").is_file() and json.loads((out / "report.json").read_text())

    ident_dir = out / "ident"
    t1 = time.monotonic()
    done = subprocess.run([sys.executable, "-m", "tricopter", "identify", str(out / "sysid.BIN"), "--vehicle",
                           "generic_y3", "--mass-kg", "1.2", "--out", str(ident_dir), "--quiet"],
                          capture_output=True, text=True, timeout=1200)  # fmt: skip
    identify_s = time.monotonic() - t1
    assert done.returncode == 0, done.stderr[-2000:]
    ident = json.loads((ident_dir / "identification.json").read_text())
    print(done.stdout)
    print(f"fly-sysid {flight_s:.1f} s (wall), identify {identify_s:.1f} s (wall)")

    truth = load_sitl_scenario(ROOT / SERVED_FILE).vehicle
    served = {
        "b": truth.rotor.thrust_coeff_Ns2prad2,
        "J_xx": truth.inertia_kgm2[0][0],
        "J_yy": truth.inertia_kgm2[1][1],
        "J_zz": truth.inertia_kgm2[2][2],
        "tau_motor": truth.rotor.time_constant_s,
        "tau_servo": truth.servo.time_constant_s,
    }
    assert {k: report["served"][k] for k in served} == served
    errors = {k: ident["estimates"][k]["value"] / served[k] - 1.0 for k in GOALS}
    print("relative errors: " + ", ".join(f"{k} {100 * e:+.2f} %" for k, e in errors.items()))
    for name, goal in GOALS.items():
        assert ident["estimates"][name]["determined"], (name, ident["estimates"][name])
        assert abs(errors[name]) < goal, (name, ident["estimates"][name], served[name])
    vaf = ident["vaf_heldout_pct"]
    assert vaf["gyro_x"] >= 90.0 and vaf["gyro_y"] >= 90.0, vaf
    assert any("SystemID's SIDD" in line for line in ident["excitation"])  # read from SystemID's own IMU record
    assert abs(ident["estimates"]["c"]["value"] / truth.rotor.reaction_coeff_m - 1.0) < 0.01
    z = {k: (e["value"] - report["served"][k]) / e["sigma"] for k, e in ident["estimates"].items() if e["determined"]}
    print("error / sigma: " + ", ".join(f"{k} {v:+.1f}" for k, v in z.items()))
    # the intervals hold the model error of reading ArduPilot's log (docs/identify.md): each truth
    # inside 2 sigma on 136 of 136 values of 17 flights; asserted at 3 sigma, so that the one in twenty
    # a 2-sigma interval misses by definition does not fail the test
    for name in (*GOALS, "c"):
        assert abs(z[name]) <= 3.0, (name, ident["estimates"][name], report["served"][name])
        assert ident["estimates"][name]["sigma_model"] == pytest.approx(
            MODEL_ERROR_REL["SIDD"][name] * ident["estimates"][name]["value"]
        )
    # 31 % off RMS on SITL flights: SIDD's model error for it (50 %) leaves it not determined, held from the start
    drag_z = ident["estimates"]["drag_z"]
    assert not drag_z["determined"] and drag_z["sigma_model"] == pytest.approx(0.5 * drag_z["start"])
    assert "model error of reading this kind of log" in (ident_dir / "report.md").read_text()

    # and back: rate gains designed on the identified model fly the served vehicle's check at least as well as
    # ArduPilot's own (attitude tracking, yaw overshoot; the height within a quarter: both hold it to ~2 cm)
    t2 = time.monotonic()
    done, compared = tricopter_in_netns(["sitl", "fly-check", SERVED_FILE, "--gains-for", ident_dir / "vehicle.toml",
                                         "--out", tmp_path / "gains"], 1500)  # fmt: skip
    print(f"fly-check --gains-for {time.monotonic() - t2:.1f} s (wall)")
    print(done.stderr[-1500:])
    assert done.returncode == 0 and compared["flights"]["designed"]["passed"], compared["flights"]["designed"]
    c = compared["comparison"]
    for key in ("roll_error_rms_deg", "pitch_error_rms_deg", "yaw_overshoot_deg", "steps_reached"):
        assert c[key]["designed_at_least_as_good"], (key, c[key])
    height = c["height_error_rms_m"]  # None for a flight that never held (then the other is better)
    assert height["defaults"] is None or height["designed"] <= 1.25 * height["defaults"], height
