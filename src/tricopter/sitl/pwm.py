"""ArduPilot's PWM outputs to the truth plant's commands, compiled (the model in
:mod:`tricopter.sim.sitl_table`)."""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from ..params import new_record
from ..sim.sitl_table import SitlConfig

__all__ = ["SITL", "command_from_pwm_into", "pwm_record"]

SITL = np.dtype(
    [
        ("motor_channel", "i8", (3,)),  # 0-based indices into pwm
        ("servo_channel", "i8"),
        ("pwm_min_us", "f8"),
        ("pwm_max_us", "f8"),
        ("thrust_expo", "f8"),
        ("spin_min", "f8"),
        ("spin_max", "f8"),
        ("speed_max_radps", "f8"),
        ("servo_min_us", "f8"),
        ("servo_trim_us", "f8"),
        ("servo_max_us", "f8"),
        ("servo_sign", "f8"),  # -1 when reversed
        ("tilt_max_rad", "f8"),
    ],
    align=True,
)


def pwm_record(sitl: SitlConfig, speed_max_radps: float, tilt_max_rad: float) -> np.record:
    """The :data:`SITL` record of ``sitl`` for a vehicle with these rotor and tilt limits."""
    sp = new_record(SITL)
    sp.motor_channel[:] = [c - 1 for c in sitl.motor_channels]
    sp.servo_channel = sitl.servo_channel - 1
    sp.pwm_min_us, sp.pwm_max_us = sitl.pwm_min_us, sitl.pwm_max_us
    sp.thrust_expo = sitl.thrust_expo
    sp.spin_min, sp.spin_max = sitl.spin_min, sitl.spin_max
    sp.speed_max_radps = speed_max_radps
    sp.servo_min_us, sp.servo_trim_us, sp.servo_max_us = sitl.servo_min_us, sitl.servo_trim_us, sitl.servo_max_us
    sp.servo_sign = -1.0 if sitl.servo_reversed else 1.0
    sp.tilt_max_rad = min(max(tilt_max_rad, math.radians(5.0)), math.radians(80.0))  # MOT_YAW_SV_ANGLE
    return sp


@nb.njit(cache=True)
def command_from_pwm_into(sp, pwm, u):
    """The plant's command ``u = [w1, w2, w3, tilt]`` from ArduPilot's ``pwm`` (µs)."""
    e = sp.thrust_expo
    for i in range(3):
        p = pwm[sp.motor_channel[i]]
        t = (p - sp.pwm_min_us) / (sp.pwm_max_us - sp.pwm_min_us) if p > 0.0 else 0.0
        a = min(max((t - sp.spin_min) / (sp.spin_max - sp.spin_min), 0.0), 1.0)
        u[i] = sp.speed_max_radps * math.sqrt((1.0 - e) * a + e * a * a)
    s = pwm[sp.servo_channel]
    if s <= 0.0:  # not driven: the servo holds its centre
        a = 0.0
    elif s >= sp.servo_trim_us:
        a = (s - sp.servo_trim_us) / (sp.servo_max_us - sp.servo_trim_us)
    else:
        a = (s - sp.servo_trim_us) / (sp.servo_trim_us - sp.servo_min_us)
    u[3] = sp.servo_sign * min(max(a, -1.0), 1.0) * sp.tilt_max_rad
