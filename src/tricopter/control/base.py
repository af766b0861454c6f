"""The controller protocol.

The simulator calls a controller at its declared rate with zero-order hold on its output:

* ``rate_hz``: how often ``update`` is called;
* ``reset(rng)``: start over; any randomness comes from ``rng``;
* ``update(t_s, y, ref) -> command``: ``y`` is the measurement vector (``MEAS_*`` layout of
  :mod:`tricopter.sensors`), ``ref`` the reference vector (``REF_*`` layout of
  :mod:`tricopter.references`), and the command is the actuator vector
  ``[omega1, omega2, omega3 (rad/s), tilt (rad)]`` (``INPUT_*`` layout of :mod:`tricopter.state`);
* ``signal_names`` and ``signals()``: internal values to log after each update (fixed length).

A controller sees only ``y``, ``ref`` and its own nominal model; it never sees the true state or
the true vehicle parameters.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

__all__ = ["ActuatorCommand", "Controller"]

ActuatorCommand = np.ndarray
"""``[omega1_cmd, omega2_cmd, omega3_cmd (rad/s), tilt_cmd (rad)]``, shape ``(INPUT_SIZE,)``."""


@runtime_checkable
class Controller(Protocol):
    """What the simulator needs of a controller."""

    rate_hz: float
    signal_names: tuple[str, ...]

    def reset(self, rng: np.random.Generator) -> None:
        """Start over; any randomness must come from ``rng``."""

    def update(self, t_s: float, y: np.ndarray, ref: np.ndarray) -> ActuatorCommand:
        """Actuator command for the measurement ``y`` and reference ``ref`` at time ``t_s``."""

    def signals(self) -> np.ndarray:
        """Internal signals of the last update, shape ``(len(signal_names),)``."""
