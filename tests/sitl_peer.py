"""A stand-in for ArduPilot's side of the JSON physics interface, for the bridge's tests.

It sends servo frames over loopback UDP and parses the replies as strictly as ArduPilot's
scanner does: a JSON object between newlines, no spaces anywhere, exactly the fields and array
lengths the interface defines, plain decimal or exponent numbers.
"""

from __future__ import annotations

import json
import math
import re
import socket
import struct
import time

import numpy as np

MAGIC_16, MAGIC_32 = 18458, 29569
_NUMBER = r"-?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"
_ARRAY = lambda n: r"\[" + ",".join([_NUMBER] * n) + r"\]"  # noqa: E731
REPLY = re.compile(
    r"\n\{"
    rf'"timestamp":{_NUMBER},'
    rf'"imu":\{{"gyro":{_ARRAY(3)},"accel_body":{_ARRAY(3)}\}},'
    rf'"position":{_ARRAY(3)},'
    rf'"velocity":{_ARRAY(3)},'
    rf'"quaternion":{_ARRAY(4)}'
    r"\}\n"
)


def frame(count: int, pwm, rate_hz: int = 1000, channels: int = 16) -> bytes:
    p = [int(v) for v in pwm] + [0] * (channels - len(pwm))
    magic = MAGIC_16 if channels == 16 else MAGIC_32
    return struct.pack(f"<HHI{channels}H", magic, rate_hz, count, *p)


def parse_reply(data: bytes) -> dict:
    """The reply's fields; AssertionError for anything ArduPilot would not read."""
    text = data.decode("ascii")
    assert REPLY.fullmatch(text), f"not a reply ArduPilot's scanner reads: {text!r}"
    return json.loads(text)


def euler_ned(q) -> tuple[float, float, float]:
    """Roll, pitch, yaw (rad, Z-Y-X) of the body-FRD-to-NED quaternion ``[w, x, y, z]``."""
    w, x, y, z = q
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return roll, pitch, yaw


class Peer:
    """ArduPilot's end of the socket."""

    def __init__(self, port: int, timeout_s: float = 2.0):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.timeout_s = timeout_s
        self.to = ("127.0.0.1", port)
        self.count = self.count_sent = 0
        self.last = b""

    def send_raw(self, data: bytes) -> None:
        self.sock.sendto(data, self.to)

    def step(self, pwm, rate_hz: int = 1000, count: int | None = None, channels: int = 16) -> dict:
        """Send a frame (the next count unless given) and return the parsed reply."""
        self.count = self.count + 1 if count is None else count
        data = frame(self.count, pwm, rate_hz, channels)
        # as ArduPilot does: the same frame again every 0.5 s until a reply comes
        end = time.monotonic() + self.timeout_s
        self.sock.settimeout(min(0.5, self.timeout_s))
        repeat = count is not None and count == self.count_sent
        self.count_sent = self.count
        while True:
            self.send_raw(data)
            try:
                while True:
                    reply, _ = self.sock.recvfrom(4096)
                    # a late answer to a frame sent again is the previous reply: not this frame's
                    if reply != self.last or repeat:
                        break
                self.last = reply
                return parse_reply(reply)
            except TimeoutError:
                if time.monotonic() > end:
                    raise

    def close(self) -> None:
        self.sock.close()


def mix(throttle: float, roll: float, pitch: float, yaw: float, hover_pwm: np.ndarray, tilt_max_rad: float,
        trim_pwm: float = 1500.0) -> list[int]:  # fmt: skip
    """ArduPilot's tricopter mixer conventions: front-right -1/2 roll + 1/2 pitch, front-left
    +1/2 roll + 1/2 pitch, rear -1/2 pitch (throttle-relative PWM offsets), the rear divided by
    the cosine of the tilt, the servo ``asin`` of the yaw demand (positive: nose right) above trim."""
    tilt = math.asin(max(-1.0, min(1.0, yaw))) if abs(yaw) > 0 else 0.0
    tilt = max(-tilt_max_rad, min(tilt_max_rad, tilt))
    fr = hover_pwm[0] + throttle - 0.5 * roll + 0.5 * pitch
    fl = hover_pwm[1] + throttle + 0.5 * roll + 0.5 * pitch
    rear = (hover_pwm[2] + throttle - 0.5 * pitch) / math.cos(tilt)
    servo = trim_pwm + tilt / tilt_max_rad * 500.0
    pwm = [fr, fl, 0, rear, 0, 0, servo]
    return [round(min(2000, max(1000, p))) for p in pwm[:6]] + [round(min(2000, max(1000, servo)))]
