"""A scenario's ``[sitl]`` table: the actuator side ArduPilot assumes, and the bridge's own settings.

Read with the scenario (:func:`tricopter.sim.scenario.scenario_from_table`); the bridge
(:mod:`tricopter.sitl`) turns it into its compiled record.

ArduPilot's outputs are PWM pulse widths (µs). The bridge turns them into the truth plant's
commands the way a vehicle's electronics would:

motors (channels ``motor_channels``, default 1, 2, 4: front-right, front-left, rear)
    throttle ``t = (pwm - pwm_min_us) / (pwm_max_us - pwm_min_us)`` clipped to [0, 1]; the rotor
    makes thrust from ``spin_min`` on and its maximum at ``spin_max``: with ``a = (t - spin_min) /
    (spin_max - spin_min)`` clipped to [0, 1] the thrust fraction is ``(1 - e) a + e a^2`` of the
    rotor's maximum (``e`` = ``thrust_expo``), i.e. a commanded rotor speed ``speed_max sqrt((1 -
    e) a + e a^2)``, then the plant's motor lag and limits. That is the model ArduPilot's
    ``MOT_THST_EXPO``, ``MOT_SPIN_MIN`` and ``MOT_SPIN_MAX`` linearise, so its thrust demand is the
    thrust. A channel at 0 µs (not driven) is a stopped motor.
tail servo (channel ``servo_channel``, default 7)
    the angle ``(pwm - trim) / (max - trim)`` (above trim) or ``(pwm - trim) / (trim - min)``
    (below) of the servo's full deflection, which is the vehicle's tilt limit within ArduPilot's
    5-80 deg (``MOT_YAW_SV_ANGLE``),
    reversed with ``servo_reversed``; a positive angle tilts the tail so that the vehicle yaws
    nose-right (clockwise seen from above: positive yaw in NED), as ArduPilot's mixer expects of
    PWM above trim. Then the plant's servo rate limit and lag.

Channels: the three motors and the servo each on a channel of their own, in [1, 32] (above 16
ArduPilot needs ``SERVO_32_ENABLE``).

Bridge settings: ``log_rate_hz`` (rows of the log per second of physics), ``timeout_s`` (a peer
that has sent no frame for this long after its first one ends the run: ``peer_timeout``),
``wait_s`` (how long to wait for the first frame), ``max_frame_jump`` (missed frames stepped over
at once; after a longer gap the bridge steps that one frame and goes on from its count).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .._schema import TableReader

__all__ = ["MAX_CHANNEL", "MAX_FRAME_JUMP", "SitlConfig", "read_sitl"]


@dataclass(frozen=True)
class SitlConfig:
    """A validated ``[sitl]`` table (see the module docstring)."""

    motor_channels: tuple[int, int, int] = (1, 2, 4)
    servo_channel: int = 7
    pwm_min_us: float = 1000.0
    pwm_max_us: float = 2000.0
    thrust_expo: float = 0.65
    spin_arm: float = 0.10
    spin_min: float = 0.15
    spin_max: float = 0.95
    servo_min_us: float = 1000.0
    servo_trim_us: float = 1500.0
    servo_max_us: float = 2000.0
    servo_reversed: bool = False
    log_rate_hz: float = 100.0
    timeout_s: float = 5.0
    wait_s: float = 120.0
    max_frame_jump: int = 1000

    def throttle_for_speed(self, speed_radps: float, speed_max_radps: float) -> float:
        """The throttle ``t`` (fraction of the PWM range) that commands ``speed_radps``."""
        f = (speed_radps / speed_max_radps) ** 2
        e = self.thrust_expo
        a = f if e == 0.0 else (-(1.0 - e) + math.sqrt((1.0 - e) ** 2 + 4.0 * e * f)) / (2.0 * e)
        return self.spin_min + (self.spin_max - self.spin_min) * a


MAX_CHANNEL = 32
"""ArduPilot's highest output channel (channels 17-32 need ``SERVO_32_ENABLE = 1``, which
``tricopter sitl params`` then writes)."""
MAX_FRAME_JUMP = 100_000
"""The most missed frames ``max_frame_jump`` may step over at once (about a second of computing,
during which the bridge answers nothing)."""


def _motor_channels(r: TableReader, default: tuple[int, int, int]) -> tuple[int, int, int] | None:
    """``motor_channels``: three different channels in [1, MAX_CHANNEL] (``None``, with an issue,
    when not)."""
    raw = r.raw("motor_channels")
    if raw is None:
        return default
    what = f"3 different channel numbers in [1, {MAX_CHANNEL}] (front-right, front-left, rear)"
    if not (
        isinstance(raw, list)
        and len(raw) == 3
        and all(isinstance(c, int) and not isinstance(c, bool) and 1 <= c <= MAX_CHANNEL for c in raw)
    ):
        r.add_issue("motor_channels", f"must be {what}, got {raw!r}")
        return None
    repeated = sorted({c for c in raw if raw.count(c) > 1})
    if repeated:
        c = repeated[0]
        times = "twice" if raw.count(c) == 2 else "three times"
        r.add_issue(
            "motor_channels",
            f"must be 3 different channels ({what}; one motor per channel), got {raw!r}: channel {c} {times}",
        )
        return None
    return tuple(raw)


def read_sitl(r: TableReader) -> SitlConfig | None:
    """The validated ``[sitl]`` table (every key has a default); ``None``, with every problem
    recorded, when invalid."""
    d = SitlConfig()
    motors = _motor_channels(r, d.motor_channels)
    values = {
        "servo_channel": r.integer("servo_channel", d.servo_channel, ge=1, le=MAX_CHANNEL),
        "pwm_min_us": r.number("pwm_min_us", d.pwm_min_us, ge=500.0, le=2500.0),
        "pwm_max_us": r.number("pwm_max_us", d.pwm_max_us, ge=500.0, le=2500.0),
        "thrust_expo": r.number("thrust_expo", d.thrust_expo, ge=-1.0, le=1.0),
        "spin_arm": r.number("spin_arm", d.spin_arm, ge=0.0, le=1.0),
        "spin_min": r.number("spin_min", d.spin_min, ge=0.0, le=1.0),
        "spin_max": r.number("spin_max", d.spin_max, ge=0.0, le=1.0),
        "servo_min_us": r.number("servo_min_us", d.servo_min_us, ge=500.0, le=2500.0),
        "servo_trim_us": r.number("servo_trim_us", d.servo_trim_us, ge=500.0, le=2500.0),
        "servo_max_us": r.number("servo_max_us", d.servo_max_us, ge=500.0, le=2500.0),
        "servo_reversed": r.boolean("servo_reversed", d.servo_reversed),
        "log_rate_hz": r.number("log_rate_hz", d.log_rate_hz, ge=0.01, le=10_000.0),
        "timeout_s": r.number("timeout_s", d.timeout_s, gt=0.0, le=3600.0),
        "wait_s": r.number("wait_s", d.wait_s, gt=0.0, le=86_400.0),
        "max_frame_jump": r.integer("max_frame_jump", d.max_frame_jump, ge=1, le=MAX_FRAME_JUMP),
    }
    r.finish()
    v = values
    before = len(r.issues)
    pwm_min, pwm_max = v["pwm_min_us"], v["pwm_max_us"]
    if pwm_min is not None and pwm_max is not None and not pwm_min < pwm_max:
        r.add_issue("pwm_max_us", f"must be above pwm_min_us = {pwm_min:g}, got {pwm_max:g}")
    s_min, s_trim, s_max = v["servo_min_us"], v["servo_trim_us"], v["servo_max_us"]
    if None not in (s_min, s_trim, s_max) and not s_min < s_trim < s_max:
        r.add_issue(
            "servo_trim_us",
            f"must be strictly between servo_min_us = {s_min:g} and servo_max_us = {s_max:g} (min < trim < max), "
            f"got {s_trim:g}",
        )
    arm, lo, hi = v["spin_arm"], v["spin_min"], v["spin_max"]
    if arm is not None and lo is not None and not arm <= lo:
        r.add_issue("spin_arm", f"must be <= spin_min = {lo:g} (spin_arm <= spin_min < spin_max), got {arm:g}")
    if lo is not None and hi is not None and not lo < hi:
        r.add_issue("spin_min", f"must be < spin_max = {hi:g} (spin_arm <= spin_min < spin_max), got {lo:g}")
    servo = v["servo_channel"]
    if motors is not None and servo is not None and servo in motors:
        r.add_issue(
            "servo_channel", f"is one of the motor channels {list(motors)}: give the servo its own channel, got {servo}"
        )
    if motors is None or any(x is None for x in v.values()) or len(r.issues) > before:
        return None
    return SitlConfig(motor_channels=motors, **v)
