"""Sensors: what the controller sees of the true state."""

from .suite import (
    MEAS_EULER,
    MEAS_NAMES,
    MEAS_P_W,
    MEAS_SIZE,
    MEAS_V_W,
    MEAS_W_B,
    GaussMarkov,
    SensorConfig,
    SensorSuite,
)

__all__ = [
    "MEAS_EULER",
    "MEAS_NAMES",
    "MEAS_P_W",
    "MEAS_SIZE",
    "MEAS_V_W",
    "MEAS_W_B",
    "GaussMarkov",
    "SensorConfig",
    "SensorSuite",
]
