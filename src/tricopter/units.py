"""Unit conversions at the boundary (TOML keys, CLI printing).

Inside the package everything is SI with angles in radians and motor speeds in rad/s. The only
other units are those named here, converted here and nowhere else.
"""

from __future__ import annotations

import math

__all__ = [
    "DEG_PER_RAD",
    "RADPS_PER_KRADPS",
    "RAD_PER_DEG",
    "RPM_PER_RADPS",
    "deg",
    "kradps",
    "rad",
    "radps_from_kradps",
    "rpm",
]

RAD_PER_DEG = math.pi / 180.0
DEG_PER_RAD = 180.0 / math.pi
RADPS_PER_KRADPS = 1000.0
RPM_PER_RADPS = 60.0 / (2.0 * math.pi)


def rad(angle_deg):
    """Degrees to radians (works on floats and arrays)."""
    return angle_deg * RAD_PER_DEG


def deg(angle_rad):
    """Radians to degrees (works on floats and arrays)."""
    return angle_rad * DEG_PER_RAD


def kradps(speed_radps):
    """Motor speed from rad/s to krad/s (the unit of the Jin & Xian gains)."""
    return speed_radps / RADPS_PER_KRADPS


def radps_from_kradps(speed_kradps):
    """Motor speed from krad/s to rad/s."""
    return speed_kradps * RADPS_PER_KRADPS


def rpm(speed_radps):
    """Motor speed from rad/s to revolutions per minute."""
    return speed_radps * RPM_PER_RADPS
