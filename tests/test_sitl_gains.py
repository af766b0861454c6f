"""``tricopter sitl fly-check --gains-for``: the metrics on synthetic series, the comparison, and (with
``ARDUPILOT_SITL``) both flights with the real ArduCopter."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from ardupilot_run import needs_ardupilot, tricopter_in_netns
from tricopter.sitl.fly_check import (
    _Recorder,
    compare_flights,
    comparison_lines,
    flight_metrics,
)

# conftest.py's list of serial modules does not name this one: it binds the same ports, so it joins them
pytestmark = pytest.mark.xdist_group("sitl")

ROOT = Path(__file__).resolve().parents[1]


def _series(t_end=20.0, rate=50.0):
    """A hold from 2 s to 18 s: roll oscillating 2 deg at 4 Hz about a zero target, pitch 1 deg off,
    the height 5 m + 0.1 sin; a clockwise turn from 300 deg commanded at 6 s, 3 deg past the target
    at 9.1 s, back on it at 11 s; large errors outside the hold."""
    t = np.arange(0.0, t_end, 1.0 / rate)
    roll = np.radians(2.0 * np.sin(2.0 * math.pi * 4.0 * t))
    pitch = np.full_like(t, math.radians(1.0))
    turn = np.interp(t, [0.0, 6.0, 9.1, 11.0, t_end], [0.0, 0.0, 93.0, 90.0, 90.0])
    yaw = np.radians((300.0 + turn + 180.0) % 360.0 - 180.0)
    outside = (t < 2.0) | (t > 18.0)
    roll[outside] = math.radians(40.0)
    attitude = np.column_stack([t, roll, pitch, yaw])
    target = np.column_stack([t - 0.001, np.zeros_like(t), np.zeros_like(t), yaw])
    height = 5.0 + 0.1 * np.sin(2.0 * math.pi * 0.5 * t)
    height[outside] = 0.0
    position = np.column_stack([t, height, np.degrees(yaw) % 360.0])
    marks = {"armed": 0.5, "hold_start": 2.0, "yaw_command": 6.0, "hold_end": 18.0, "end": 19.5}
    return attitude, target, position, marks


def test_the_metrics_of_a_synthetic_hold_and_turn():
    attitude, target, position, marks = _series()
    m = flight_metrics(attitude, target, position, marks, 300.0)
    assert m["window"] == "hold" and m["window_s"] == [2.0, 18.0]
    assert m["roll_error_rms_deg"] == pytest.approx(2.0 / math.sqrt(2.0), rel=0.01)
    assert m["pitch_error_rms_deg"] == pytest.approx(1.0, rel=1e-9)  # target minus attitude: -1 deg
    assert m["tilt_error_max_deg"] == pytest.approx(math.hypot(2.0, 1.0), rel=0.01)
    assert m["height_error_rms_m"] == pytest.approx(0.1 / math.sqrt(2.0), rel=0.01)
    assert m["yaw_overshoot_deg"] == pytest.approx(3.0, abs=0.05)  # across 360 -> 0 (target 30 deg)
    # 3 deg past at 9.1 s, back linearly by 11 s: within 2 deg from 9.1 + 1.9 / 3 s on
    assert m["yaw_settled"] and m["yaw_settling_s"] == pytest.approx(9.1 + 1.9 / 3.0 - 6.0, abs=0.03)
    assert json.loads(json.dumps(m, allow_nan=False)) == m


def test_a_turn_that_has_not_settled_and_a_check_that_never_held():
    attitude, target, position, marks = _series()
    m = flight_metrics(attitude, target, position, {**marks, "hold_end": 9.1}, 300.0)
    assert m["yaw_settled"] is False and m["yaw_settling_s"] is None and m["yaw_overshoot_deg"] > 2.0
    m = flight_metrics(attitude, target, position, {"armed": 0.5, "end": 19.5}, None)
    assert m["window"] == "armed_to_failure" and m["roll_error_rms_deg"] > 2.0  # the 40 deg outside the hold
    assert m["yaw_overshoot_deg"] is None and m["yaw_settled"] is None
    m = flight_metrics(attitude, target, position, {"armed": 0.5, "hold_start": 2.0, "end": 12.0}, None)
    assert m["window"] == "hold_to_failure" and m["window_s"] == [2.0, 12.0]
    assert m["roll_error_rms_deg"] == pytest.approx(2.0 / math.sqrt(2.0), rel=0.01) and m["yaw_overshoot_deg"] is None
    m = flight_metrics([], [], [], {}, None)
    assert m["roll_error_rms_deg"] is None and m["height_error_rms_m"] is None and m["attitude_samples"] == 0


def test_the_recorder_reads_mavlink_messages_on_ardupilots_clock():
    rec = _Recorder()
    q = (math.cos(0.05), math.sin(0.05), 0.0, 0.0)  # 0.1 rad of roll

    def msg(kind, **fields):
        return SimpleNamespace(get_type=lambda: kind, **fields)

    rec(None, msg("HEARTBEAT"))
    rec(None, msg("ATTITUDE", time_boot_ms=1500, roll=0.1, pitch=-0.2, yaw=1.0))
    rec(None, msg("ATTITUDE_TARGET", time_boot_ms=1490, q=q))
    rec(None, msg("GLOBAL_POSITION_INT", time_boot_ms=1520, relative_alt=4800, hdg=9000))
    rec.mark("yaw_command")
    assert rec.attitude == [(1.5, 0.1, -0.2, 1.0)] and rec.position == [(1.52, 4.8, 90.0)]
    assert rec.target[0][:2] == pytest.approx((1.49, 0.1)) and rec.marks == {"yaw_command": 1.52}


def _flight(steps, **metrics):
    base = dict.fromkeys(
        ("roll_error_rms_deg", "pitch_error_rms_deg", "height_error_rms_m", "yaw_overshoot_deg", "yaw_settling_s")
    )
    return {"steps": dict.fromkeys(steps, 1.0), "metrics": {"window": "hold", **base, "yaw_settled": None, **metrics}}


def test_the_comparison_says_per_metric_whether_the_designed_gains_did_at_least_as_well():
    everything = ("armed", "took_off", "yawed", "landed")
    defaults = _flight(("armed",), roll_error_rms_deg=9.0, pitch_error_rms_deg=1.0, height_error_rms_m=2.0)
    designed = _flight(everything, roll_error_rms_deg=1.0, pitch_error_rms_deg=1.0, height_error_rms_m=2.5,
                       yaw_overshoot_deg=0.0, yaw_settling_s=None, yaw_settled=False)  # fmt: skip
    c = compare_flights(defaults, designed)
    verdict = {k: v["designed_at_least_as_good"] for k, v in c.items()}
    assert verdict == {
        "roll_error_rms_deg": True,
        "pitch_error_rms_deg": True,  # equal is as good
        "height_error_rms_m": False,
        "yaw_overshoot_deg": True,  # measured only with the designed gains
        "yaw_settling_s": True,  # the defaults never turned: what they did not measure counts for the design
        "steps_reached": True,
    }
    assert c["steps_reached"] == {
        "defaults": ["armed"],
        "designed": list(everything),
        "designed_at_least_as_good": True,
    }
    assert compare_flights(designed, defaults)["steps_reached"]["designed_at_least_as_good"] is False
    assert compare_flights(defaults, defaults)["yaw_overshoot_deg"]["designed_at_least_as_good"] is None
    settled = _flight(everything, yaw_settling_s=4.0, yaw_settled=True)
    assert compare_flights(settled, designed)["yaw_settling_s"]["designed_at_least_as_good"] is False  # not settled
    assert compare_flights(designed, settled)["yaw_settling_s"]["designed_at_least_as_good"] is True
    flights = {"defaults": {**defaults, "passed": False, "failed_at": "x"}, "designed": {**designed, "passed": True}}
    report = {"gains_for": "generic_y3", "comparison": c, "flights": flights}
    lines = comparison_lines(report)
    assert len(lines) == 9 and "NO" in lines[3] and "failed: x" in lines[7]


def test_a_bad_gains_for_vehicle_is_refused_before_anything_starts(tmp_path):
    fake = tmp_path / "arducopter"
    fake.write_text("#!/bin/sh\ntouch started\n")
    fake.chmod(0o755)
    scenario = str(ROOT / "scenarios/sitl_tri.toml")
    done = subprocess.run([sys.executable, "-m", "tricopter", "sitl", "fly-check", scenario,
                           "--arducopter", str(fake), "--gains-for", "no_such_vehicle"],
                          capture_output=True, text=True, timeout=120, cwd=tmp_path)  # fmt: skip
    assert done.returncode == 2 and "--gains-for no_such_vehicle" in done.stderr and "Traceback" not in done.stderr
    assert not (tmp_path / "started").exists() and done.stdout == ""


@needs_ardupilot
@pytest.mark.skipif(
    not os.environ.get("TRICOPTER_SITL_LONG"),
    reason="two whole fly-checks (3-7 min): set TRICOPTER_SITL_LONG=1 (CI flies the single fly-check of test_sitl.py)",
)
def test_ardupilot_flies_its_own_and_the_designed_gains_and_the_report_compares_them(tmp_path):
    out = tmp_path / "flights"
    done, report = tricopter_in_netns(
        ["sitl", "fly-check", "scenarios/sitl_tri.toml", "--gains-for", "generic_y3", "--out", out], 1500
    )
    print(done.stderr[-4000:])
    flights = report["flights"]
    assert set(flights) == {"defaults", "designed"} and len(report["design"]) == 8
    assert report["designed_gains"]["ATC_RAT_RLL_P"] > 0.0 and "ATTITUDE_TARGET" in report["attitude_source"]
    for name, flight in flights.items():
        m = flight["metrics"]
        for key in ("roll_error_rms_deg", "pitch_error_rms_deg", "height_error_rms_m"):
            assert m[key] is not None and math.isfinite(m[key]), (name, key, m)
        assert m["attitude_samples"] > 100, (name, m)
    designed = flights["designed"]
    assert designed["passed"] and set(designed["steps"]) == {"armed", "took_off", "yawed", "landed"}, designed
    assert designed["metrics"]["window"] == "hold" and designed["metrics"]["yaw_overshoot_deg"] is not None
    assert done.returncode == 0
    for key in ("roll_error_rms_deg", "height_error_rms_m", "yaw_overshoot_deg", "steps_reached"):
        assert report["comparison"][key]["designed_at_least_as_good"] in (True, False)


def test_the_true_hold_finds_a_limit_cycle_and_pinned_motors(tmp_path):
    from tricopter.references.setpoint import REF_NAMES
    from tricopter.sensors.suite import MEAS_NAMES
    from tricopter.sim.results import SimResult
    from tricopter.sitl.fly_check import truth_hold
    from tricopter.state import EXT_NAMES, INPUT_NAMES, STATE_NAMES

    dt, w_max = 0.01, 1000.0
    t = np.arange(0.0, 30.0, dt)
    n = len(t)
    state = np.zeros((n, len(STATE_NAMES)))
    state[:, 2] = np.interp(t, [0.0, 5.0, 10.0, 20.0, 25.0, 30.0], [0.0, 0.0, 5.0, 5.0, 0.0, 0.0])
    state[:, 6] = 1.0  # level
    hold = (t >= 9.8) & (t <= 20.2)
    state[:, 10] = np.where(hold, np.radians(20.0) * np.sin(2.0 * math.pi * 4.0 * t), 0.0)  # roll rate at 4 Hz
    command = np.full((n, len(INPUT_NAMES)), 500.0)
    command[hold & (np.sin(2.0 * math.pi * 4.0 * t) > 0.9), 0] = w_max  # pinned near the peaks
    zeros = {k: np.zeros((n, m)) for k, m in (("measurement", len(MEAS_NAMES)), ("reference", len(REF_NAMES)),
                                                ("external", len(EXT_NAMES)), ("signals", 0))}  # fmt: skip
    SimResult(t_s=t, state=state, command=command, applied=command, signal_names=(), termination="completed",
              t_end_s=float(t[-1]), **zeros).save(tmp_path)  # fmt: skip
    th = truth_hold(tmp_path, w_max)
    assert th["window"] == "hold" and th["duration_s"] == pytest.approx(20.2 - 9.8, abs=0.02)
    assert th["rate_peak_hz"] == pytest.approx(4.0, abs=0.1)
    assert th["rate_rms_dps"] == pytest.approx(20.0 / math.sqrt(2.0) / math.sqrt(2.0), rel=0.1)  # roll only
    assert th["motors_at_limit_fraction"] == pytest.approx(math.acos(0.9) / math.pi, abs=0.02)
    assert th["height_rms_m"] < 0.1 and th["frames_repeated"] is None  # no sitl.json here
    assert truth_hold(tmp_path / "none", w_max)["error"].startswith("no flight log")
