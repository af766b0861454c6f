"""Controllers: the protocol the simulator calls, and the shipped controllers."""

from .base import ActuatorCommand, CompiledController, Controller, KindKernels
from .cascaded_pid import CascadedPID, CascadedPIDGains

__all__ = ["ActuatorCommand", "CascadedPID", "CascadedPIDGains", "CompiledController", "Controller", "KindKernels"]
