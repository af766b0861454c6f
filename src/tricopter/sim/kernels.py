"""The simulation loop compiled with each shipped controller kind in it.

:func:`tricopter.sim.loop.advance_body` takes the controller's update as an argument; numba then
compiles one loop per kind. Each kind's copy is a wrapper here, so that it is cached on disk like
every other compiled function (a kernel that takes a function as an argument is compiled anew in
every process). A user's own compiled kind writes the same three lines beside its update
(``docs/controllers.md``).
"""

from __future__ import annotations

import numba as nb

from ..control import cascaded_pid
from ..control.base import CompiledController
from .loop import advance_body

__all__ = ["advance_for"]


@nb.njit(cache=True, nogil=True)
def advance_cascaded_pid(run, cp, cs, sig, k0, k1, n_ctrl, stride, log, sig_log, row):
    return advance_body(cascaded_pid.update, run, cp, cs, sig, k0, k1, n_ctrl, stride, log, sig_log, row)


_SHIPPED = {
    cascaded_pid.CascadedPID: advance_cascaded_pid,
}


def advance_for(controller):
    """The compiled loop of ``controller``'s kind, or None (a Python controller, flown a period at a
    time through the protocol)."""
    if type(controller) in _SHIPPED:
        return _SHIPPED[type(controller)]
    if isinstance(controller, CompiledController) and controller.kernels.advance is not None:
        return controller.kernels.advance
    return None
