"""A controller kind of your own, compiled, so that batches and sweeps fly it: one file.

The same PD as ``python_controller.py``, written once as a compiled function of a parameter record
and a state record. What makes it a kind:

1. ``PD_PARAMS`` / ``PD_STATE``: numpy structured dtypes, fields by name (nested records allowed);
2. ``update(t_s, y, ref, cp, cs, u, sig)`` and ``reset(cp, cs)``, compiled with numba;
3. the loop with it compiled in: ``advance`` and ``batch``, three lines each;
4. a Python class that builds the records (``CompiledController``), and a ``ControllerKind``
   that reads its gains from a scenario's ``[controller]`` table;
5. one registration: ``register(PD_KIND)`` makes ``kind = "pd"`` valid in scenarios and sweeps.

    from pd_kind import PD_KIND
    from tricopter.control.registry import register
    register(PD_KIND)
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numba as nb
import numpy as np

from tricopter.allocation import MixerModel
from tricopter.control.base import CompiledController, KindKernels
from tricopter.control.channels import CHANNEL_MIXER, channel_command_into, channel_errors_into, channel_mixer_record
from tricopter.control.kinds import POSITIVE, ControllerKind, read_gains
from tricopter.params import VehicleParams, new_record
from tricopter.sim.batch_loop import batch_body
from tricopter.sim.loop import advance_body

PD_PARAMS = np.dtype(
    [
        ("mix", CHANNEL_MIXER),  # the nominal vehicle and its mixer
        ("scale", "f8", (4,)),  # nominal J_xx, J_yy, J_zz and mass: accelerations to efforts
        ("kp_per_s2", "f8"),
        ("kd_per_s", "f8"),
    ],
    align=True,
)
PD_STATE = np.dtype(
    [
        # scratch of an update (a PD has no state): errors, their rates, efforts, applied efforts
        ("error", "f8", (4,)),
        ("error_rate", "f8", (4,)),
        ("effort", "f8", (4,)),
        ("applied", "f8", (4,)),
    ],
    align=True,
)


@nb.njit(cache=True, error_model="numpy")
def update(t_s, y, ref, cp, cs, u, sig):
    """Efforts ``scale (kp e + kd e_dot + ref_acc)`` per channel, through the mixer."""
    channel_errors_into(y, ref, cs.error, cs.error_rate)
    for i in range(4):
        acc = cp.kp_per_s2 * cs.error[i] + cp.kd_per_s * cs.error_rate[i] + ref[8 + i]
        cs.effort[i] = cp.scale[i] * acc
        sig[i] = cs.effort[i]
    b, r = cp.mix.mixer.thrust_coeff_Ns2prad2, cp.mix.mixer.reaction_ratio_Nms2prad2
    channel_command_into(cs.effort, y, cp.mix, b, r, u, cs.applied)


@nb.njit(cache=True)
def reset(cp, cs):
    """Nothing to reset: a PD has no memory."""


@nb.njit(cache=True, nogil=True)
def advance(run, cp, cs, sig, k0, k1, n_ctrl, stride, log, sig_log, row):
    return advance_body(update, run, cp, cs, sig, k0, k1, n_ctrl, stride, log, sig_log, row)


@nb.njit(cache=True, nogil=True)
def batch(
    template, scratch, cp, cs, sig, codes, factors, seeds, i0, i1, trim, altitude, stride, logs, sig_logs, status,
    reasons, t_end, rows, metrics,
):  # fmt: skip
    batch_body(
        update, reset, template, scratch, cp, cs, sig, codes, factors, seeds, i0, i1, trim, altitude, stride, logs,
        sig_logs, status, reasons, t_end, rows, metrics,
    )  # fmt: skip


@dataclass(frozen=True)
class PDGains:
    """Natural frequency and damping of every channel's error dynamics."""

    wn_radps: float = field(default=12.0, metadata=POSITIVE)  # must be > 0 in a scenario
    zeta: float = 0.9


class PD(CompiledController):
    """PD on roll, pitch, yaw and altitude through the mixer, as a compiled kind."""

    kernels = KindKernels(update, reset, advance, batch)
    signal_names = ("effort_roll_Nm", "effort_pitch_Nm", "effort_yaw_Nm", "effort_alt_N")

    def __init__(self, model: VehicleParams, gains: PDGains, rate_hz: float):
        self.rate_hz = float(rate_hz)
        p = new_record(PD_PARAMS)
        p.mix = channel_mixer_record(model, MixerModel.from_vehicle(model))
        p.scale[:] = (*np.diag(model.J), model.mass_kg)
        p.kp_per_s2, p.kd_per_s = gains.wn_radps**2, 2.0 * gains.zeta * gains.wn_radps
        self.params = p
        self.state = new_record(PD_STATE)
        self._init_buffers()
        self.reset()


PD_KIND = ControllerKind(
    name="pd",
    read=lambda reader: read_gains(reader.table("gains"), PDGains),
    build=lambda gains, model, rate_hz: PD(model, gains, rate_hz),
)
