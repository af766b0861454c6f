"""The bridge fuzzed from another process, as ArduPilot (or anything else) would reach it: garbage,
oversized and truncated datagrams, wild PWM, time going back, frame rates from 0 to 65535, bursts
faster than it can answer, frame-count jumps, restarts on every other frame, then silence.

``tricopter sitl`` runs as a subprocess on a free instance; this process is its peer. The bridge
must answer every frame it steps with a reply ArduPilot's scanner reads, never print a traceback,
end on the silence (``peer_timeout``) and save the flight in bounded time, with ``sitl.json`` and
the top ``summary.json`` describing the whole flight.
"""

from __future__ import annotations

import json
import math
import random
import socket
import struct
import subprocess
import sys
import time

import pytest
import tomli_w

from sitl_peer import frame, parse_reply
from tricopter.sitl.bridge import free_instance

TIMEOUT_S = 1.0
SCENARIO = {
    "description": "the bridge's fuzz: high above the ground, nothing ends the physics",
    "duration_s": 60.0,
    "dt_s": 0.001,
    "control_rate_hz": 1000,
    "seed": 3,
    "mount": "free",
    "vehicle": {"preset": "generic_y3"},
    "initial": {"position_m": [0.0, 0.0, 5000.0]},
    "sitl": {"timeout_s": TIMEOUT_S, "wait_s": 60.0},
    "termination": {"max_tilt_deg": 180.0, "ground_impact_speed_mps": 1e6},
}
HOVER = [1450, 1450, 0, 1450, 0, 0, 1500]
RATE = 1000
STEP = 1.0 / RATE
SAVE_BOUND_S = TIMEOUT_S + 120.0
"""Liveness: the silent bridge must have ended and saved within this (not a speed benchmark: it
takes a few seconds; the bridge before this bound existed spent minutes saving such a flight, two
or three seconds for each of hundreds of segments)."""
START_S = 300.0
"""How long the bridge may take to answer its first frame (compiling its step when the disk cache
is cold takes a minute or more; with a warm cache it is a few seconds)."""


class Client:
    """ArduPilot's end of the socket, with the frame count in the test's hands."""

    def __init__(self, port: int):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 16)
        self.to = ("127.0.0.1", port)
        self.count = 0

    def send(self, data: bytes) -> None:
        self.sock.sendto(data, self.to)

    def settle(self, quiet_s: float = 0.5) -> None:
        """Read replies until the bridge has been quiet for ``quiet_s`` (it has worked off its queue)."""
        self.sock.settimeout(quiet_s)
        while True:
            try:
                self.sock.recvfrom(65536)
            except TimeoutError:
                return

    def step(self, pwm=HOVER, count: int | None = None, rate_hz: int = RATE, timeout_s: float = 10.0) -> dict:
        """Send one frame (the next count unless given) and return its parsed reply."""
        self.count = self.count + 1 if count is None else count
        self.send(frame(self.count, pwm, rate_hz))
        self.sock.settimeout(timeout_s)
        reply, _ = self.sock.recvfrom(65536)
        return parse_reply(reply)

    def first(self, timeout_s: float) -> dict:
        """The first frame, sent again every 0.5 s until the starting bridge answers (as ArduPilot
        does: a frame sent before the bridge has its port is lost)."""
        self.count += 1
        data = frame(self.count, HOVER, RATE)
        end = time.monotonic() + timeout_s
        self.sock.settimeout(0.5)
        while True:
            self.send(data)
            try:
                reply, _ = self.sock.recvfrom(65536)
                return parse_reply(reply)
            except TimeoutError:
                if time.monotonic() > end:
                    raise

    def close(self) -> None:
        self.sock.close()


def _float_pwm(value: float) -> list[int]:
    """The bytes of ``value`` as a float32 laid over the PWM channels: what a sender with floats
    where ArduPilot has uint16 would put on the wire (NaN and inf have no uint16 of their own)."""
    lo, hi = struct.unpack("<2H", struct.pack("<f", value))
    return [lo, hi] * 8


@pytest.fixture
def served(tmp_path):
    (tmp_path / "s.toml").write_bytes(tomli_w.dumps(SCENARIO).encode())
    n = free_instance()
    out = tmp_path / "flight"
    proc = subprocess.Popen(
        [sys.executable, "-m", "tricopter", "sitl", "s.toml", "--instance", str(n), "--out", str(out), "--quiet"],
        cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    client = Client(9002 + 10 * n)
    try:
        yield proc, client, out
    finally:
        client.close()
        if proc.poll() is None:
            proc.kill()
            proc.communicate()


def test_the_bridge_survives_a_hostile_peer_and_saves_the_whole_flight(served):
    proc, peer, out = served
    rng = random.Random(21)
    # the bridge is up: its first reply (it may still be starting, so wait long for it)
    r = peer.first(START_S)
    peer.settle()  # a repeat of the first frame may have been answered twice
    for _ in range(199):
        r = peer.step()
    assert r["timestamp"] == pytest.approx(200 * STEP)
    t = r["timestamp"]

    # garbage, oversized, truncated and mislabelled datagrams: counted, never answered, never stepped
    # (paced, so that the kernel drops none of them and the counts below are exact)
    for i in range(300):
        peer.send(rng.randbytes(rng.choice([0, 1, 7, 39, 41, 71, 73, 200, 1000])))
        if i % 20 == 19:
            time.sleep(0.005)
    good = frame(peer.count + 1, HOVER)
    odd = [good[:-1], good[:20], b"\x00\x00" + good[2:], good + b"\x00", frame(peer.count + 1, HOVER, channels=32)[:-2]]
    for data in [b"\xff" * 65507] * 3 + odd + [b'\n{"timestamp":nan}\n', frame(peer.count + 1, HOVER, rate_hz=0)]:
        peer.send(data)
        time.sleep(0.005)
    peer.settle()
    r = peer.step()
    assert r["timestamp"] == pytest.approx(t + STEP)
    t = r["timestamp"]

    # wild PWM: 0, 65535, and the bytes of NaN and +-inf
    for pwm in [[0] * 16, [65535] * 16, _float_pwm(math.nan), _float_pwm(math.inf), _float_pwm(-math.inf)]:
        for _ in range(10):
            r = peer.step(pwm)
    assert r["timestamp"] == pytest.approx(t + 50 * STEP)
    t = r["timestamp"]

    # time going back: late datagrams (counts behind the last one, far from a restart's)
    top = peer.count
    for c in range(top - 1, top - 101, -1):
        r = peer.step(count=c)
        assert r["timestamp"] == pytest.approx(t)  # the last reply again, nothing stepped
    peer.count = top
    r = peer.step()
    assert r["timestamp"] == pytest.approx(t + STEP)
    t = r["timestamp"]

    # frame rates: 0 is not a frame; 65535, 1 and a flapping rate keep the segment and its step
    for _ in range(20):
        peer.send(frame(peer.count + 1, HOVER, rate_hz=0))
    for rate in [65535, 65535, 1, 1] + [1200, 1000] * 100:
        r = peer.step(rate_hz=rate)
    assert r["timestamp"] == pytest.approx(t + 204 * STEP)
    t = r["timestamp"]

    # a burst: thousands of frames without reading a reply (the kernel drops what the bridge cannot
    # take: the count jumps); then the bridge answers in lockstep again, on the same clock
    start = peer.count
    for _ in range(20_000):
        peer.count += 1
        peer.send(frame(peer.count, HOVER))
    peer.settle()
    r = peer.step()
    assert t < r["timestamp"] <= t + (peer.count - start) * STEP + 1e-9
    t = r["timestamp"]

    # jumps: a short one is stepped over; one beyond max_frame_jump (1000) steps one frame only
    r = peer.step(count=peer.count + 500)
    assert r["timestamp"] == pytest.approx(t + 500 * STEP)
    r = peer.step(count=peer.count + 50_000)
    assert r["timestamp"] == pytest.approx(t + 501 * STEP)
    r = peer.step()
    assert r["timestamp"] == pytest.approx(t + 502 * STEP)

    # ArduPilot "restarting" on every other frame: 1, 2, 1, 2, ...
    for _ in range(300):
        r1 = peer.step(count=1)
        r2 = peer.step(count=2)
    assert (r1["timestamp"], r2["timestamp"]) == pytest.approx((STEP, 2 * STEP))
    # and a last stretch flown properly: the flight's end
    for _ in range(298):
        r = peer.step()
    assert r["timestamp"] == pytest.approx(300 * STEP)

    # silence: the bridge ends on its timeout and saves
    silent = time.monotonic()
    try:
        stdout, stderr = proc.communicate(timeout=SAVE_BOUND_S)
    except subprocess.TimeoutExpired:
        pytest.fail(f"the bridge had not ended and saved {SAVE_BOUND_S:g} s after the peer went silent")
    waited = time.monotonic() - silent
    assert "Traceback" not in stderr and "internal error" not in stderr, stderr
    assert proc.returncode == 0, stderr
    assert "sitl ended: peer_timeout" in stdout, stdout
    assert waited >= TIMEOUT_S

    info = json.loads((out / "sitl.json").read_text())
    assert info["termination_reason"] == "peer_timeout"
    assert info["restarts"] == 300
    assert info["segments_started"] == 301
    kept = info["segments"]
    assert 1 < len(kept) <= info["max_segments_kept"] < 301
    assert info["segments_dropped"] == 301 - len(kept) and info["frames_dropped"] > 0
    assert kept[-1]["directory"] == "." and kept[-1]["segment"] == 301
    assert kept[0]["segment"] == 1 and kept[0]["frames"] > 1000  # the long first one is kept
    assert [s["segment"] for s in kept] == sorted(s["segment"] for s in kept)
    assert sum(s["figures"] for s in kept) <= 3
    assert info["resyncs"] >= 1 and info["restarts"] == 300 and info["stale"] == 100 and info["rate_changes"] >= 200
    assert info["not_frames"]["frame_rate_0"] == 21 and info["not_frames"]["size"] >= 300
    assert info["not_frames"]["magic"] == 1

    top = json.loads((out / "summary.json").read_text())
    assert top["termination_reason"] == "peer_timeout"  # how the whole flight ended
    assert top["t_end_s"] == pytest.approx(300 * STEP)  # the last segment's data, at the top
    assert top["sitl"]["segments"] == 301 and top["sitl"]["segment"] == 301
    assert top["sitl"]["segments_saved"] == len(kept)
    for s in kept[:-1]:
        seg = out / s["directory"]
        summary = json.loads((seg / "summary.json").read_text())
        assert summary["termination_reason"] == "peer_restart" and (seg / "timeseries.parquet").is_file()
        assert any(seg.glob("*.png")) == s["figures"]
    assert (out / "sitl.png").is_file()
    assert sorted(p.name for p in out.glob("segment_*")) == sorted(s["directory"] for s in kept[:-1])


def test_a_peer_that_never_sends_a_frame_ends_on_the_wait_and_saves_its_counts(tmp_path):
    table = {**SCENARIO, "sitl": {"timeout_s": TIMEOUT_S, "wait_s": 3.0}}
    (tmp_path / "s.toml").write_bytes(tomli_w.dumps(table).encode())
    n = free_instance()
    proc = subprocess.Popen(
        [sys.executable, "-m", "tricopter", "sitl", "s.toml", "--instance", str(n), "--out", "flight", "--quiet"],
        cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    peer = Client(9002 + 10 * n)
    try:
        deadline = time.monotonic() + START_S
        while proc.poll() is None and time.monotonic() < deadline:  # garbage only, until it gives up
            peer.send(b"\x1aH" + bytes(38))  # the right size, a zero frame rate
            peer.send(b"not a frame")
            time.sleep(0.05)
        assert proc.poll() is not None, f"the bridge still waits after {START_S:g} s of datagrams that are not frames"
        stdout, stderr = proc.communicate(timeout=30.0)
    finally:
        peer.close()
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0 and "Traceback" not in stderr, stderr
    assert "sitl ended: peer_timeout after 0 frames" in stdout, stdout
    info = json.loads((tmp_path / "flight" / "sitl.json").read_text())
    assert info["frames"] == 0 and info["segments"] == [] and info["segments_started"] == 0
    assert info["not_frames"]["size"] > 10 and info["not_frames"]["frame_rate_0"] > 10
