"""Controllers: the protocol the simulator calls, and the shipped controllers."""

from .base import ActuatorCommand, Controller
from .cascaded_pid import CascadedPID, CascadedPIDGains
from .pid_element import PIDElement

__all__ = ["ActuatorCommand", "CascadedPID", "CascadedPIDGains", "Controller", "PIDElement"]
