"""Reference trajectories for the controlled outputs ``eta = [roll, pitch, yaw, altitude]``."""

from .setpoint import REF_ACC, REF_NAMES, REF_POS, REF_RATE, REF_SIZE, ReferenceStep, SetpointSchedule

__all__ = ["REF_ACC", "REF_NAMES", "REF_POS", "REF_RATE", "REF_SIZE", "ReferenceStep", "SetpointSchedule"]
