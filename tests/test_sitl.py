"""The ArduPilot SITL bridge against a stand-in for ArduPilot's side, and against ArduPilot."""

from __future__ import annotations

import json
import math
import random
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest

from ardupilot_run import needs_ardupilot, tricopter_in_netns
from sitl_peer import Peer, euler_ned, frame, mix, parse_reply
from tricopter.dynamics.plant import Mount
from tricopter.dynamics.trim import trim
from tricopter.sim.sitl_table import SitlConfig
from tricopter.sitl.bridge import free_instance
from tricopter.sitl.params import ardupilot_params
from tricopter.sitl.serve import bridge_for, save_flight, sitl_scenario_from_table

ROOT = Path(__file__).resolve().parents[1]
AIRBORNE = {
    "duration_s": 60.0,
    "dt_s": 0.001,
    "control_rate_hz": 1000,
    "mount": "free",
    "vehicle": {"preset": "generic_y3"},
    "initial": {"position_m": [0.0, 0.0, 10.0]},
    "sitl": {"timeout_s": 0.5, "wait_s": 30.0},
    "termination": {"max_tilt_deg": 120.0},
}
G = 9.80665


class Served:
    """A bridge serving ``table`` in a thread, and a peer talking to it."""

    def __init__(self, table: dict):
        self.scenario = sitl_scenario_from_table(table)
        v = self.scenario.vehicle
        op = trim(v, Mount.FREE)
        sitl = SitlConfig()
        t = [sitl.throttle_for_speed(w, v.rotor.speed_max_radps) for w in op.omega_radps]
        self.hover_pwm = np.array([1000.0 + 1000.0 * x for x in t])
        self.tilt_max = v.servo.tilt_max_rad
        self.servo_trim_pwm = 1500.0 + op.tilt_rad / self.tilt_max * 500.0
        # everything that may compile first (the trim above, the bridge's warm-up), then serve
        self.bridge = bridge_for(self.scenario, instance=free_instance())
        self.bridge.open()
        self.thread = threading.Thread(target=self.bridge.serve, daemon=True)
        self.thread.start()
        self.peer = Peer(self.bridge.port, timeout_s=60.0)

    def hover(self, **offsets) -> list[int]:
        pwm = [self.hover_pwm[0], self.hover_pwm[1], 0, self.hover_pwm[2], 0, 0, self.servo_trim_pwm]
        for ch, d in offsets.items():
            pwm[int(ch[2:]) - 1] += d
        return [round(p) for p in pwm]

    def close(self) -> str:
        self.peer.close()
        self.thread.join(timeout=5.0)
        self.bridge.close()
        return self.bridge.termination


@pytest.fixture
def served():
    s = Served(AIRBORNE)
    yield s
    s.close()


# -- the protocol -------------------------------------------------------------------------------
def test_replies_are_what_ardupilots_scanner_reads_at_rest_on_the_ground():
    s = Served({**AIRBORNE, "initial": {"position_m": [0.0, 0.0, 0.0], "actuators": "explicit",
                                        "omega_radps": [0.0, 0.0, 0.0], "tilt_deg": 0.0}})  # fmt: skip
    try:
        replies = [s.peer.step([1000] * 16) for _ in range(50)]
    finally:
        s.close()
    t = np.array([r["timestamp"] for r in replies])
    np.testing.assert_allclose(np.diff(t), 1e-3, atol=1e-12)  # one step per frame
    for r in replies:
        np.testing.assert_allclose(r["imu"]["accel_body"], [0.0, 0.0, -G], atol=1e-9)  # specific force, FRD
        np.testing.assert_allclose(r["imu"]["gyro"], 0.0, atol=1e-12)
        np.testing.assert_allclose(r["position"], 0.0, atol=1e-12)
        np.testing.assert_allclose(np.linalg.norm(r["quaternion"]), 1.0, atol=1e-12)
        roll, pitch, yaw = euler_ned(r["quaternion"])
        # our yaw 0 faces world x = east: a heading of +90 deg in NED
        assert (roll, pitch) == pytest.approx((0.0, 0.0), abs=1e-12) and math.degrees(yaw) == pytest.approx(90.0)


def test_a_hovering_vehicle_reads_its_hover_and_the_frames_match_the_plant(served):
    r = [served.peer.step(served.hover()) for _ in range(200)][-1]
    run = served.bridge.segments[-1].run
    # NED position of the truth (ENU, from home at 10 m): north = y, east = x, down = -(z - 10)
    x = run.x
    np.testing.assert_allclose(r["position"], [x[1], x[0], -(x[2] - 10.0)], atol=1e-12)
    np.testing.assert_allclose(r["velocity"], [x[4], x[3], -x[5]], atol=1e-12)
    np.testing.assert_allclose(r["imu"]["gyro"], [x[10], -x[11], -x[12]], atol=1e-12)
    # a vehicle at its trim: specific force straight up in the body (FRD z negative), about g
    assert r["imu"]["accel_body"][2] == pytest.approx(-G, rel=0.02)
    assert abs(r["velocity"][2]) < 0.05  # PWM quantisation: barely moving


@pytest.mark.parametrize(
    ("offset", "axis", "sign"),
    [({"ch1": 40}, 0, -1), ({"ch2": 40}, 0, +1), ({"ch4": 40}, 1, -1), ({"ch7": 60}, 2, +1), ({"ch7": -60}, 2, -1)],
    ids=[
        "front_right_rolls_left",
        "front_left_rolls_right",
        "rear_pitches_nose_down",
        "servo_above_trim_yaws_right",
        "servo_below_trim_yaws_left",
    ],
)
def test_sign_conventions(offset, axis, sign):
    """The issue's signs, proved against a baseline flown without the offset (NED, FRD)."""
    angles = []
    for extra in ({}, offset):
        s = Served(AIRBORNE)
        try:
            for _ in range(100):
                r = s.peer.step(s.hover())
            for _ in range(250):
                r = s.peer.step(s.hover(**extra))
        finally:
            s.close()
        angles.append(euler_ned(r["quaternion"]))
    change = math.degrees(math.remainder(angles[1][axis] - angles[0][axis], 2 * math.pi))
    assert sign * change > 1.0, change


def test_a_pd_hover_loop_in_the_peer_holds_the_vehicle_up(served):
    """ArduPilot's mixer conventions and a small PD controller on the JSON state: 10 s aloft."""
    r = served.peer.step(served.hover())
    heights = []
    for _ in range(10_000):
        roll, pitch, _yaw = euler_ned(r["quaternion"])
        p, q, rr = r["imu"]["gyro"]
        down, v_down = r["position"][2], r["velocity"][2]
        roll_out = -300.0 * roll - 40.0 * p
        pitch_out = -300.0 * pitch - 40.0 * q
        yaw_out = -0.5 * rr
        throttle = 150.0 * down + 60.0 * v_down
        pwm = mix(throttle, roll_out, pitch_out, yaw_out, served.hover_pwm[[0, 1, 2]], served.tilt_max,
                  served.servo_trim_pwm)  # fmt: skip
        r = served.peer.step(pwm)
        heights.append(-r["position"][2])
        assert abs(roll) < 0.3 and abs(pitch) < 0.3, (roll, pitch)
    assert r["timestamp"] == pytest.approx(10.001)
    assert max(abs(h) for h in heights[2000:]) < 0.3


# -- a peer that misbehaves ----------------------------------------------------------------------
def test_duplicates_are_answered_without_stepping(served):
    a = served.peer.step(served.hover())
    before = served.bridge.stats.duplicates
    b = served.peer.step(served.hover(), count=served.peer.count)  # the same frame again
    assert a == b and served.bridge.stats.duplicates == before + 1
    c = served.peer.step(served.hover())
    assert c["timestamp"] == pytest.approx(a["timestamp"] + 1e-3)


def test_missed_frames_are_stepped_over(served):
    rng = random.Random(5)
    count = 0
    for _ in range(2000):
        count += 1
        if rng.random() < 0.05:
            count += 1  # ArduPilot's frame lost on the way: the next count jumps
        r = served.peer.step(served.hover(), count=count)
        assert r["timestamp"] == pytest.approx(count * 1e-3)  # the physics stays on ArduPilot's clock
    assert served.bridge.stats.missed == count - 2000 > 50


def test_garbage_is_counted_and_ignored(served):
    """Over the socket the bridge goes on answering frames among garbage; through its handler
    every datagram that is not a frame is counted by its reason."""
    rng = random.Random(7)
    first = served.peer.step(served.hover())
    for _ in range(100):
        served.peer.send_raw(bytes(rng.randrange(256) for _ in range(rng.choice([0, 1, 39, 41, 200]))))
    r = served.peer.step(served.hover())
    assert r["timestamp"] == pytest.approx(first["timestamp"] + 1e-3)
    b = served.bridge
    before = dict(b.stats.not_frames)
    sizes = [0, 1, 7, 39, 41, 71, 73, 200] * 10
    for size in sizes:
        assert b.handle(bytes(rng.randrange(256) for _ in range(size))) is None
    for channels in (16, 32):
        good = frame(served.peer.count + 1, served.hover(), channels=channels)
        assert b.handle(b"\x00\x00" + good[2:]) is None  # the right size, the wrong magic
        assert b.handle(good[:-2]) is None  # truncated
        assert b.handle(frame(served.peer.count + 1, served.hover(), rate_hz=0, channels=channels)) is None
    after = b.stats.not_frames
    assert after.get("size", 0) - before.get("size", 0) == len(sizes) + 2
    assert after.get("magic", 0) - before.get("magic", 0) == 2
    assert after.get("frame_rate_0", 0) - before.get("frame_rate_0", 0) == 2


def test_a_late_datagram_is_answered_without_restarting(served):
    for _ in range(50):
        last = served.peer.step(served.hover())
    stale = served.bridge.handle(frame(30, served.hover()))  # an old frame arriving late
    assert parse_reply(stale) == last
    assert served.bridge.stats.stale == 1 and served.bridge.stats.restarts == 0
    r = served.peer.step(served.hover())
    assert r["timestamp"] == pytest.approx(last["timestamp"] + 1e-3)


def test_the_frame_count_wraps_at_2_to_the_32(served):
    b = served.bridge
    b.handle(frame(2**32 - 2, served.hover()))
    r1 = parse_reply(b.handle(frame(2**32 - 1, served.hover())))
    r2 = parse_reply(b.handle(frame(0, served.hover())))  # the next count after the wrap
    assert r2["timestamp"] == pytest.approx(r1["timestamp"] + 1e-3) and b.stats.restarts == 0


def test_32_channel_frames_are_accepted(served):
    r1 = served.peer.step(served.hover(), channels=32)
    r2 = served.peer.step(served.hover())
    assert r2["timestamp"] == pytest.approx(r1["timestamp"] + 1e-3)


def test_a_restart_starts_a_new_segment_from_the_initial_state(served):
    for _ in range(500):
        served.peer.step(served.hover(ch4=20))  # nose down: it moves away
    moved = served.peer.step(served.hover())
    assert np.linalg.norm(moved["velocity"]) > 0.5
    again = served.peer.step(served.hover(), count=1)  # ArduPilot restarted
    assert again["timestamp"] == pytest.approx(1e-3)
    np.testing.assert_allclose(again["position"], 0.0, atol=1e-3)
    assert served.bridge.stats.restarts == 1 and len(served.bridge.segments) == 2


def test_a_gap_beyond_max_frame_jump_steps_one_frame_and_is_no_restart(served):
    for _ in range(20):
        last = served.peer.step(served.hover())
    r = served.peer.step(served.hover(), count=served.peer.count + 5000)  # max_frame_jump is 1000
    assert r["timestamp"] == pytest.approx(last["timestamp"] + 1e-3)  # this frame only, the same flight
    r = served.peer.step(served.hover())
    assert r["timestamp"] == pytest.approx(last["timestamp"] + 2e-3)
    stats = served.bridge.stats
    assert (stats.resyncs, stats.restarts, stats.missed, len(served.bridge.segments)) == (1, 0, 0, 1)


def test_a_frame_rate_change_keeps_the_flight_and_its_step(served):
    for _ in range(20):
        last = served.peer.step(served.hover())
    for rate in (1200, 1199, 400, 1000):
        r = served.peer.step(served.hover(), rate_hz=rate)
    assert r["timestamp"] == pytest.approx(last["timestamp"] + 4e-3)  # 1 kHz, the segment's first rate
    stats = served.bridge.stats
    assert (stats.rate_changes, stats.restarts, len(served.bridge.segments)) == (4, 0, 1)


def test_restarts_keep_at_most_max_segments_and_the_top_says_how_the_flight_ended(tmp_path):
    from tricopter.sitl.bridge import MAX_SEGMENTS

    s = Served(AIRBORNE)
    ended = s.close()  # the serving thread stopped (no frame came): the handler alone from here
    b = s.bridge
    for c in range(1, 301):  # a long first flight
        b.handle(frame(c, s.hover()))
    for _ in range(40):  # then a peer restarting on every other frame
        b.handle(frame(1, s.hover()))
        b.handle(frame(2, s.hover()))
    assert b.stats.restarts == 40 and b.stats.segments_started == 41
    assert [seg.number for seg in b.segments] == [1, *range(41 - MAX_SEGMENTS + 2, 42)]  # the longest, the latest
    assert (b.stats.segments_dropped, b.stats.frames_dropped) == (41 - MAX_SEGMENTS, 2 * (41 - MAX_SEGMENTS))
    save_flight(b, s.scenario, tmp_path)
    top = json.loads((tmp_path / "summary.json").read_text())
    assert top["termination_reason"] == ended and top["t_end_s"] == pytest.approx(2e-3)
    assert top["sitl"] == {"segment": 41, "segments": 41, "segments_saved": MAX_SEGMENTS,
                           "flight_termination_reason": ended}  # fmt: skip
    first = json.loads((tmp_path / "segment_1" / "summary.json").read_text())
    assert first["termination_reason"] == "peer_restart" and first["t_end_s"] == pytest.approx(0.3)
    info = json.loads((tmp_path / "sitl.json").read_text())
    assert [x["segment"] for x in info["segments"]] == [seg.number for seg in b.segments]
    drawn = {x["segment"] for x in info["segments"] if x["figures"]}
    assert drawn == {1, 41}  # the first (also the longest) and the last
    assert (tmp_path / "segment_1" / "sitl.png").is_file() and (tmp_path / "sitl.png").is_file()
    assert not any((tmp_path / "segment_40").glob("*.png")) and (tmp_path / "segment_40" / "summary.json").is_file()
    assert not (tmp_path / "segment_2").exists()  # dropped


def test_a_silent_peer_ends_the_run_cleanly_with_its_flight_saved(served, tmp_path):
    for _ in range(300):
        served.peer.step(served.hover())
    assert served.close() == "peer_timeout"
    paths = save_flight(served.bridge, served.scenario, tmp_path)
    from tricopter.sim.results import SimResult

    r = SimResult.load(tmp_path)
    assert r.termination == "peer_timeout" and r.t_end_s == pytest.approx(0.3)
    assert "pwm1_us" in r.signal_names and r.signals[-1, 0] == served.hover()[0]
    info = json.loads((tmp_path / "sitl.json").read_text())
    assert info["frames"] == 300 and info["termination_reason"] == "peer_timeout"
    assert any(p.suffix == ".png" for p in paths)


def test_nothing_a_peer_sends_raises():
    """Random datagrams and frames (repeats, jumps, late ones, restarts, rate changes, wild PWM,
    on and after a crash) straight into the handler: a reply ArduPilot reads, or nothing."""
    s = Served(AIRBORNE)
    s.close()
    rng = np.random.default_rng(11)
    b = s.bridge
    count = 0
    for _ in range(4000):
        kind = rng.integers(6)
        if kind == 0:
            data = rng.bytes(int(rng.integers(0, 100)))
        else:
            step = {1: 1, 2: 0, 3: int(rng.integers(2, 50)), 4: -int(rng.integers(1, 20)), 5: 1}[int(kind)]
            count = max(0, count + step) if rng.random() > 0.01 else int(rng.integers(0, 5))
            pwm = rng.integers(0, 65536, 16) if rng.random() < 0.2 else rng.integers(1000, 2001, 16)
            rate = 1000 if rng.random() > 0.02 else int(rng.integers(0, 65536))
            data = frame(count, pwm, rate_hz=rate)
        reply = b.handle(data)
        assert reply is None or parse_reply(reply)
    results = b.results()
    assert results and all(r.t_s.size >= 1 for r in results)
    assert [r.t_s.size for r in b.results()] == [r.t_s.size for r in results]  # closed once


# -- the parameters --------------------------------------------------------------------------------
def test_the_parameters_match_the_vehicle_and_the_esc_model():
    s = sitl_scenario_from_table(AIRBORNE)
    p = ardupilot_params(s.vehicle, SitlConfig())
    assert p["FRAME_CLASS"] == 7 and p["SERVO7_FUNCTION"] == 39
    assert (p["SERVO1_FUNCTION"], p["SERVO2_FUNCTION"], p["SERVO4_FUNCTION"]) == (33, 34, 36)
    assert p["MOT_YAW_SV_ANGLE"] == pytest.approx(math.degrees(s.vehicle.servo.tilt_max_rad))
    assert p["MOT_THST_EXPO"] == SitlConfig().thrust_expo
    # hover: every rotor of the Y3 shares the weight; the thrust fraction is (w/w_max)^2
    op = trim(s.vehicle, Mount.FREE)
    assert p["MOT_THST_HOVER"] == pytest.approx(np.mean((np.asarray(op.omega_radps) / 1150.0) ** 2), abs=1e-4)
    assert np.ptp(op.omega_radps) / np.mean(op.omega_radps) < 0.01


def test_the_cli_writes_a_parameter_file_and_refuses_a_bad_sitl_table(tmp_path):
    done = subprocess.run([sys.executable, "-m", "tricopter", "sitl", "params", str(ROOT / "scenarios/sitl_tri.toml")],
                          capture_output=True, text=True, timeout=120)  # fmt: skip
    assert done.returncode == 0 and "FRAME_CLASS 7" in done.stdout and "SERVO7_FUNCTION 39" in done.stdout
    bad = tmp_path / "bad.toml"
    bad.write_text(
        (ROOT / "scenarios/sitl_tri.toml").read_text().replace("[sitl]\n", "[sitl]\nservo_trim_us = 2100.0\n")
    )
    done = subprocess.run([sys.executable, "-m", "tricopter", "sitl", "params", str(bad)],
                          capture_output=True, text=True, timeout=120)  # fmt: skip
    assert done.returncode == 2 and "sitl.servo_trim_us" in done.stderr and "Traceback" not in done.stderr


# -- ArduPilot itself ---------------------------------------------------------------------------------


@needs_ardupilot
def test_ardupilot_arms_takes_off_yaws_and_lands(tmp_path):
    out = tmp_path / "flight"
    done, report = tricopter_in_netns(["sitl", "fly-check", "scenarios/sitl_tri.toml", "--out", out], 600)
    print(json.dumps(report, indent=2))
    assert done.returncode == 0 and report["passed"], report
    truth = report["truth"]
    assert truth["max_height_m"] == pytest.approx(5.0, abs=0.3)
    assert truth["yaw_span_deg"] >= 80.0
    assert truth["final_height_m"] == 0.0 and truth["touchdown_speed_mps"] < 1.0


# -- the command line ---------------------------------------------------------------------------------
def _sitl_table_file(tmp_path: Path) -> Path:
    import tomli_w

    path = tmp_path / "sitl.toml"
    path.write_bytes(tomli_w.dumps(AIRBORNE).encode())
    return path


def test_tricopter_sitl_serves_until_the_peer_is_silent_and_saves_the_flight(tmp_path):
    scenario = _sitl_table_file(tmp_path)
    n = free_instance()
    out = tmp_path / "flight"
    proc = subprocess.Popen(
        [sys.executable, "-m", "tricopter", "sitl", str(scenario), "--instance", str(n), "--out", str(out)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    peer = Peer(9002 + 10 * n, timeout_s=60.0)  # the first reply waits for the bridge to start
    try:
        for _ in range(500):
            r = peer.step([1450, 1450, 0, 1450, 0, 0, 1440])
    finally:
        peer.close()
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 0, stderr
    assert "peer_timeout after 500 frames" in stdout and "serving" in stderr
    assert r["timestamp"] == pytest.approx(0.5)
    assert {"timeseries.parquet", "summary.json", "sitl.json", "sitl.png"} <= {p.name for p in out.iterdir()}
    from tricopter.replay import replay

    assert replay(out, "gif", fps=10.0).stat().st_size > 0  # a SITL flight replays like any run


def test_a_sitl_scenario_is_refused_by_run_and_a_taken_port_by_sitl(tmp_path):
    done = subprocess.run([sys.executable, "-m", "tricopter", "run", str(ROOT / "scenarios/sitl_tri.toml"),
                           "--out", str(tmp_path / "r")], capture_output=True, text=True, timeout=120)  # fmt: skip
    assert done.returncode == 2 and "tricopter sitl" in done.stderr and not (tmp_path / "r").exists()
    import socket

    n = free_instance()
    holder = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    holder.bind(("127.0.0.1", 9002 + 10 * n))
    try:
        done = subprocess.run([sys.executable, "-m", "tricopter", "sitl", str(ROOT / "scenarios/sitl_tri.toml"),
                               "--instance", str(n), "--out", str(tmp_path / "s")],
                              capture_output=True, text=True, timeout=120)  # fmt: skip
    finally:
        holder.close()
    assert done.returncode == 2 and f"--instance {n}" in done.stderr and "Traceback" not in done.stderr
