"""The controller protocol, and the base class of the compiled controllers.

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

Any Python object with these members flies (``docs/controllers.md``); the simulator calls it once
per control period. The shipped kinds are :class:`CompiledController` subclasses: their update is
a compiled function of a parameter record and a state record, so the simulator runs the whole
loop compiled (and batches and sweeps run them); their Python ``update`` calls the same function.
"""

from __future__ import annotations

from typing import Any, ClassVar, Protocol, runtime_checkable

import numpy as np

from ..state import INPUT_SIZE

__all__ = ["ActuatorCommand", "CompiledController", "Controller", "KindKernels"]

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


class KindKernels:
    """The compiled functions of a controller kind.

    Attributes
    ----------
    update : compiled function
        ``update(t_s, y, ref, cp, cs, u_out, sig_out)``: the command into ``u_out``, the signals
        into ``sig_out``; advances the state record ``cs``.
    reset : compiled function
        ``reset(cp, cs)``: the state record at the start of a run.
    advance : compiled function, optional
        The kind's copy of :func:`tricopter.sim.loop.advance_body` with ``update`` compiled in: a
        user's own kind defines it beside its update (``docs/controllers.md``); the shipped kinds'
        are in :mod:`tricopter.sim.kernels`.
    batch : compiled function, optional
        The kind's copy of :func:`tricopter.sim.batch_loop.batch_body` (batches and sweeps).
    """

    def __init__(self, update, reset, advance=None, batch=None):
        self.update, self.reset, self.advance, self.batch = update, reset, advance, batch


class CompiledController:
    """A controller whose per-step math is one compiled function (see :class:`KindKernels`).

    Subclasses set :attr:`kernels` and :attr:`signal_names` and build :attr:`params` (a record of
    gains and nominal model) and :attr:`state` (a record of everything that changes); they satisfy
    the :class:`Controller` protocol through these methods.
    """

    kernels: ClassVar[KindKernels]
    signal_names: ClassVar[tuple[str, ...]]
    rate_hz: float
    params: Any
    state: Any

    def _init_buffers(self) -> None:
        self._u = np.zeros(INPUT_SIZE)
        self._sig = np.zeros(len(self.signal_names))

    def reset(self, rng: np.random.Generator | None = None) -> None:
        """The state at the start of a run (the shipped kinds are deterministic: ``rng`` is unused)."""
        self.kernels.reset(self.params, self.state)
        self._sig[:] = 0.0

    def update(self, t_s: float, y: np.ndarray, ref: np.ndarray) -> ActuatorCommand:
        """Actuator command for ``y`` and ``ref`` at ``t_s`` (the compiled update)."""
        self.kernels.update(
            float(t_s), np.ascontiguousarray(y, dtype=float), np.ascontiguousarray(ref, dtype=float), self.params,
            self.state, self._u, self._sig,
        )  # fmt: skip
        return self._u.copy()

    def signals(self) -> np.ndarray:
        """Internal signals of the last update."""
        return self._sig.copy()
