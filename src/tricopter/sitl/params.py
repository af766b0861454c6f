"""The ArduPilot parameters that match a scenario's vehicle: ``tricopter sitl params``.

ArduCopter flies a tricopter with ``FRAME_CLASS = 7``: motors on the channels of the ``[sitl]``
table (functions 33, 34 and 36: front-right, front-left, rear; ``SERVO_32_ENABLE = 1`` when one of
the channels is above 16), the tail servo with function 39
and its PWM range and reversal, ``MOT_YAW_SV_ANGLE`` the vehicle's tilt limit (ArduPilot's range
5–80°), the motor PWM range, ``MOT_THST_EXPO``, ``MOT_SPIN_MIN`` and ``MOT_SPIN_MAX`` the ESC
model's own (so that ArduPilot's thrust linearisation is exact, :mod:`tricopter.sim.sitl_table`),
and ``MOT_THST_HOVER`` the thrust fraction a rotor needs in hover (the mean of the three at the
TRUE vehicle's hover trim; ArduPilot goes on learning it in flight). Everything else stays at
ArduPilot's defaults (its ``copter.parm`` for SITL).
"""

from __future__ import annotations

import math

from ..dynamics.plant import Mount
from ..dynamics.trim import trim
from ..params import VehicleParams
from ..sim.sitl_table import SitlConfig

__all__ = ["ardupilot_params", "format_params"]

_MOTOR_FUNCTIONS = (33, 34, 36)  # Motor1 front-right, Motor2 front-left, Motor4 rear
_TILT_SERVO_FUNCTION = 39


def ardupilot_params(vehicle: VehicleParams, sitl: SitlConfig) -> dict[str, float]:
    """``{name: value}`` of the parameters (see the module docstring)."""
    op = trim(vehicle, Mount.FREE)
    hover = sum((w / vehicle.rotor.speed_max_radps) ** 2 for w in op.omega_radps) / 3.0
    params: dict[str, float] = {"FRAME_CLASS": 7, "FRAME_TYPE": 0}
    used = set(sitl.motor_channels) | {sitl.servo_channel}
    if max(used) > 16:  # ArduPilot sends channels 17-32 only in its 32-channel frames
        params["SERVO_32_ENABLE"] = 1
    for ch in (1, 2, 3, 4):
        if ch not in used:
            params[f"SERVO{ch}_FUNCTION"] = 0
    for ch, function in zip(sitl.motor_channels, _MOTOR_FUNCTIONS, strict=True):
        params[f"SERVO{ch}_FUNCTION"] = function
    s = sitl.servo_channel
    params[f"SERVO{s}_FUNCTION"] = _TILT_SERVO_FUNCTION
    params[f"SERVO{s}_MIN"] = sitl.servo_min_us
    params[f"SERVO{s}_TRIM"] = sitl.servo_trim_us
    params[f"SERVO{s}_MAX"] = sitl.servo_max_us
    params[f"SERVO{s}_REVERSED"] = int(sitl.servo_reversed)
    params["MOT_YAW_SV_ANGLE"] = round(min(max(math.degrees(vehicle.servo.tilt_max_rad), 5.0), 80.0), 2)
    params["MOT_PWM_MIN"] = sitl.pwm_min_us
    params["MOT_PWM_MAX"] = sitl.pwm_max_us
    params["MOT_THST_EXPO"] = sitl.thrust_expo
    params["MOT_SPIN_ARM"] = sitl.spin_arm
    params["MOT_SPIN_MIN"] = sitl.spin_min
    params["MOT_SPIN_MAX"] = sitl.spin_max
    params["MOT_THST_HOVER"] = round(min(max(hover, 0.125), 0.6875), 4)  # ArduPilot's allowed range
    return params


def format_params(params: dict[str, float], header: str) -> str:
    """A ``.parm`` file: ``# header`` lines, then ``NAME value`` per line."""
    lines = [f"# {line}" for line in header.splitlines()]
    for name, value in params.items():
        text = f"{value:g}" if isinstance(value, float) else str(value)
        lines.append(f"{name} {text}")
    return "\n".join(lines) + "\n"
