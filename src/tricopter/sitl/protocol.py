"""ArduPilot SITL's JSON physics interface: its servo frames in, the state replies out.

ArduPilot (``arducopter --model JSON:ADDRESS``) sends one binary frame per physics step to UDP
port ``9002 + 10 * instance`` and waits for the reply (lockstep); the facts are in
``docs/sitl.md``. A frame is little-endian and unpadded: ``uint16 magic`` (18458 with 16 channels,
29569 with 32 when ``SERVO_32_ENABLE = 1``), ``uint16 frame_rate`` (Hz), ``uint32 frame_count``,
``uint16 pwm[16 or 32]`` (µs): 40 or 72 bytes. Anything else is not a frame.

The reply is one JSON object between newlines, written the way ArduPilot's scanner reads it (no
spaces, plain decimal or exponent numbers): ``timestamp`` (s), ``imu`` (``gyro`` rad/s and
``accel_body`` m/s² specific force, body forward-right-down), ``position`` (m, north-east-down
from home), ``velocity`` (m/s, NED) and ``quaternion`` (``[w, x, y, z]``, body FRD to NED).
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

import numpy as np

__all__ = [
    "FRAME_16",
    "FRAME_32",
    "MAGIC_16",
    "MAGIC_32",
    "Frame",
    "format_reply",
    "parse_frame",
]

MAGIC_16, MAGIC_32 = 18458, 29569
FRAME_16 = struct.Struct("<HHI16H")
FRAME_32 = struct.Struct("<HHI32H")


@dataclass(frozen=True)
class Frame:
    """One servo frame: ``frame_rate`` (Hz), ``frame_count`` and the PWM of every channel (µs)."""

    frame_rate_hz: int
    frame_count: int
    pwm_us: tuple[int, ...]


def parse_frame(data: bytes) -> Frame | str:
    """The frame in ``data``, or why it is not one (a wrong size or magic, a zero frame rate)."""
    n = len(data)
    if n == FRAME_16.size:
        fields, magic = FRAME_16.unpack(data), MAGIC_16
    elif n == FRAME_32.size:
        fields, magic = FRAME_32.unpack(data), MAGIC_32
    else:
        return f"size {n} bytes (a frame has {FRAME_16.size} or {FRAME_32.size})"
    if fields[0] != magic:
        return f"magic {fields[0]} with {n} bytes (expected {magic})"
    if fields[1] == 0:
        return "frame rate 0 Hz"
    return Frame(fields[1], fields[2], fields[3:])


_REPLY = (
    '\n{"timestamp":%r,"imu":{"gyro":[%r,%r,%r],"accel_body":[%r,%r,%r]},'
    '"position":[%r,%r,%r],"velocity":[%r,%r,%r],"quaternion":[%r,%r,%r,%r]}\n'
)


def format_reply(values: np.ndarray) -> bytes:
    """The JSON reply of ``values`` = ``[t, gyro (3), accel (3), position (3), velocity (3),
    quaternion (4)]`` (ArduPilot's frames, see the module docstring), each number as Python's
    ``repr`` of a float writes it (plain decimal or exponent, as ArduPilot's scanner reads). The
    values must be finite (:func:`~tricopter.sitl.bridge.sitl_frame_into` makes them so)."""
    return (_REPLY % tuple(values.tolist())).encode()
