"""The simulation loop compiled with each shipped controller kind in it.

:func:`tricopter.sim.loop.advance_body` takes the controller's update as an argument; numba then
compiles one loop per kind. Each kind's copy is a wrapper here, so that it is cached on disk like
every other compiled function (a kernel that takes a function as an argument is compiled anew in
every process). A user's own compiled kind writes the same three lines beside its update
(``docs/controllers.md``).
"""

from __future__ import annotations

import numba as nb

from ..control import adaptive_st as adaptive_st_kind
from ..control import cascaded_pid
from ..control import hinf as hinf_kind
from ..control import lqg as lqg_kind
from ..control import pid as pid_kind
from ..control.base import CompiledController
from .batch_loop import batch_body
from .loop import advance_body

__all__ = ["advance_for", "batch_for"]


@nb.njit(cache=True, nogil=True)
def advance_cascaded_pid(run, cp, cs, sig, k0, k1, n_ctrl, stride, log, sig_log, row):
    return advance_body(cascaded_pid.update, run, cp, cs, sig, k0, k1, n_ctrl, stride, log, sig_log, row)


@nb.njit(cache=True, nogil=True)
def advance_hinf(run, cp, cs, sig, k0, k1, n_ctrl, stride, log, sig_log, row):
    return advance_body(hinf_kind.update, run, cp, cs, sig, k0, k1, n_ctrl, stride, log, sig_log, row)


@nb.njit(cache=True, nogil=True)
def advance_pid(run, cp, cs, sig, k0, k1, n_ctrl, stride, log, sig_log, row):
    return advance_body(pid_kind.update, run, cp, cs, sig, k0, k1, n_ctrl, stride, log, sig_log, row)


@nb.njit(cache=True, nogil=True)
def advance_lqg(run, cp, cs, sig, k0, k1, n_ctrl, stride, log, sig_log, row):
    return advance_body(lqg_kind.update, run, cp, cs, sig, k0, k1, n_ctrl, stride, log, sig_log, row)


@nb.njit(cache=True, nogil=True)
def advance_adaptive_st(run, cp, cs, sig, k0, k1, n_ctrl, stride, log, sig_log, row):
    return advance_body(adaptive_st_kind.update, run, cp, cs, sig, k0, k1, n_ctrl, stride, log, sig_log, row)


_SHIPPED = {
    cascaded_pid.CascadedPID: advance_cascaded_pid,
    adaptive_st_kind.AdaptiveSuperTwisting: advance_adaptive_st,
    hinf_kind.HinfController: advance_hinf,
    pid_kind.ChannelPID: advance_pid,
    lqg_kind.LQGController: advance_lqg,
}


# -- batches: the per-run setup and the loop (tricopter.sim.batch_loop.batch_body) with each kind in it --------------
@nb.njit(cache=True, nogil=True)
def batch_cascaded_pid(
    template, scratch, cp, cs, sig, codes, factors, seeds, i0, i1, trim, altitude, stride, logs, sig_logs, status,
    reasons, t_end, rows, metrics,
):  # fmt: skip
    batch_body(
        cascaded_pid.update, cascaded_pid.reset, template, scratch, cp, cs, sig, codes, factors, seeds, i0, i1, trim,
        altitude, stride, logs, sig_logs, status, reasons, t_end, rows, metrics,
    )  # fmt: skip


@nb.njit(cache=True, nogil=True)
def batch_pid(
    template, scratch, cp, cs, sig, codes, factors, seeds, i0, i1, trim, altitude, stride, logs, sig_logs, status,
    reasons, t_end, rows, metrics,
):  # fmt: skip
    batch_body(
        pid_kind.update, pid_kind.reset, template, scratch, cp, cs, sig, codes, factors, seeds, i0, i1, trim, altitude,
        stride, logs, sig_logs, status, reasons, t_end, rows, metrics,
    )  # fmt: skip


@nb.njit(cache=True, nogil=True)
def batch_lqg(
    template, scratch, cp, cs, sig, codes, factors, seeds, i0, i1, trim, altitude, stride, logs, sig_logs, status,
    reasons, t_end, rows, metrics,
):  # fmt: skip
    batch_body(
        lqg_kind.update, lqg_kind.reset, template, scratch, cp, cs, sig, codes, factors, seeds, i0, i1, trim, altitude,
        stride, logs, sig_logs, status, reasons, t_end, rows, metrics,
    )  # fmt: skip


@nb.njit(cache=True, nogil=True)
def batch_adaptive_st(
    template, scratch, cp, cs, sig, codes, factors, seeds, i0, i1, trim, altitude, stride, logs, sig_logs, status,
    reasons, t_end, rows, metrics,
):  # fmt: skip
    batch_body(
        adaptive_st_kind.update, adaptive_st_kind.reset, template, scratch, cp, cs, sig, codes, factors, seeds, i0, i1,
        trim, altitude, stride, logs, sig_logs, status, reasons, t_end, rows, metrics,
    )  # fmt: skip


@nb.njit(cache=True, nogil=True)
def batch_hinf(
    template, scratch, cp, cs, sig, codes, factors, seeds, i0, i1, trim, altitude, stride, logs, sig_logs, status,
    reasons, t_end, rows, metrics,
):  # fmt: skip
    batch_body(
        hinf_kind.update, hinf_kind.reset, template, scratch, cp, cs, sig, codes, factors, seeds, i0, i1, trim,
        altitude, stride, logs, sig_logs, status, reasons, t_end, rows, metrics,
    )  # fmt: skip


_SHIPPED_BATCH = {
    adaptive_st_kind.AdaptiveSuperTwisting: batch_adaptive_st,
    cascaded_pid.CascadedPID: batch_cascaded_pid,
    hinf_kind.HinfController: batch_hinf,
    pid_kind.ChannelPID: batch_pid,
    lqg_kind.LQGController: batch_lqg,
}


def advance_for(controller):
    """The compiled loop of ``controller``'s kind, or None (a Python controller, flown a period at a
    time through the protocol)."""
    if type(controller) in _SHIPPED:
        return _SHIPPED[type(controller)]
    if isinstance(controller, CompiledController) and controller.kernels.advance is not None:
        return controller.kernels.advance
    return None


def batch_for(controller):
    """The compiled batch kernel of ``controller``'s kind (:func:`tricopter.sim.batch_loop.batch_body`),
    or None."""
    if type(controller) in _SHIPPED_BATCH:
        return _SHIPPED_BATCH[type(controller)]
    kernels = getattr(controller, "kernels", None)
    return getattr(kernels, "batch", None) if isinstance(controller, CompiledController) else None
