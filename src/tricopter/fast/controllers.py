"""Every shipped controller on the compiled path, behind one integer code.

:func:`pack_controller` turns a readable controller (built and reset) into ``(kind, cp, cs)``;
:func:`update_controller` dispatches on ``kind`` to the kind's compiled ``update``. The ports are
tested equal to the readable classes (``tests/test_fast_ctrl_*.py``).
"""

from __future__ import annotations

import numba as nb
import numpy as np

from ..control.adaptive_st import AdaptiveSuperTwisting
from ..control.cascaded_pid import CascadedPID
from ..control.hinf import HinfController
from ..control.lqg import LQGController
from ..control.pid import ChannelPID
from . import ctrl_adaptive_st, ctrl_cascaded_pid, ctrl_hinf, ctrl_lqg, ctrl_pid

__all__ = ["KIND_CODES", "pack_controller", "update_controller"]

K_ADAPTIVE_ST, K_PID, K_LQG, K_HINF, K_CASCADED_PID = 0, 1, 2, 3, 4
KIND_CODES: dict[str, int] = {
    "adaptive_st": K_ADAPTIVE_ST,
    "pid": K_PID,
    "lqg": K_LQG,
    "hinf": K_HINF,
    "cascaded_pid": K_CASCADED_PID,
}
_PACKERS = (
    (AdaptiveSuperTwisting, K_ADAPTIVE_ST, ctrl_adaptive_st.pack),
    (ChannelPID, K_PID, ctrl_pid.pack),
    (LQGController, K_LQG, ctrl_lqg.pack),
    (HinfController, K_HINF, ctrl_hinf.pack),
    (CascadedPID, K_CASCADED_PID, ctrl_cascaded_pid.pack),
)


def pack_controller(controller) -> tuple[int, np.ndarray, np.ndarray]:
    """``(kind code, parameters, state)`` of a readable controller, right after its ``reset``.

    Raises
    ------
    TypeError
        For a controller class the compiled path does not know (run it with ``backend = "python"``).
    """
    for cls, code, pack in _PACKERS:
        if type(controller) is cls:
            cp, cs = pack(controller)
            return code, np.ascontiguousarray(cp, dtype=float), np.ascontiguousarray(cs, dtype=float)
    known = ", ".join(sorted(KIND_CODES))
    raise TypeError(
        f"the numba backend has no port of {type(controller).__name__}; it runs {known} "
        '(use backend = "python" for other controllers)'
    )


@nb.njit(cache=True)
def update_controller(kind, t_s, y, ref, cp, cs, u_out, sig_out):
    """The controller ``kind``'s update: writes the command and signals, updates ``cs``."""
    if kind == K_ADAPTIVE_ST:
        ctrl_adaptive_st.update(t_s, y, ref, cp, cs, u_out, sig_out)
    elif kind == K_PID:
        ctrl_pid.update(t_s, y, ref, cp, cs, u_out, sig_out)
    elif kind == K_LQG:
        ctrl_lqg.update(t_s, y, ref, cp, cs, u_out, sig_out)
    elif kind == K_HINF:
        ctrl_hinf.update(t_s, y, ref, cp, cs, u_out, sig_out)
    else:
        ctrl_cascaded_pid.update(t_s, y, ref, cp, cs, u_out, sig_out)
