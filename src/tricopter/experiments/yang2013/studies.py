"""The PID and LQG studies of the Yang reproduction on every channel plant (K = 0).

:func:`pid_study` (notes §3): P(1), PI(1,1), PID(1,1,1) and a pole-placement PID tuned for 2 s
(2 %) settling, each closed with unity feedback and measured with ``control.step_info``.
:func:`lqg_study` (notes §4): the recovery of the printed compensators, their inverse on the
physical gains, the redesign and the closed loops.
"""

from __future__ import annotations

from dataclasses import dataclass

import control

from ...control.loop_metrics import LoopMetrics, loop_metrics
from ...control.pid_design import PidGains, pid_controller, tuned_pid_gains
from ...params import VehicleParams, load_vehicle
from .compensators import PRINTED_COMPENSATORS, ZpkForm
from .lqg import LqgDesign, one_dof_loop, redesign_lqg, state_reference_loop
from .models import CHANNELS, channel_gains, channel_plants
from .recovery import GainSolution, Recovery, best_psd_fit, physical_inverse, recover_lqg

__all__ = ["LQG_LOOPS", "PID_VARIANTS", "LqgChannel", "PidLoop", "lqg_study", "pid_study"]


@dataclass(frozen=True)
class PidLoop:
    """A PID variant on one channel, closed with unity feedback.

    Attributes
    ----------
    gains : PidGains
    closed_loop : control.TransferFunction
    metrics : LoopMetrics
    """

    gains: PidGains
    closed_loop: control.TransferFunction
    metrics: LoopMetrics


PID_VARIANTS: tuple[str, ...] = ("P", "PI", "PID_unit", "PID_tuned")
_UNIT_GAINS = {"P": PidGains(1.0), "PI": PidGains(1.0, 1.0), "PID_unit": PidGains(1.0, 1.0, 1.0)}


def pid_study(params: VehicleParams | None = None, settling_s: float = 2.0) -> dict[str, dict[str, PidLoop]]:
    """P(1), PI(1,1), PID(1,1,1) and the tuned PID on every channel plant (K = 0), notes §3.

    Parameters
    ----------
    params : VehicleParams, optional
        The vehicle; the ``yang2013`` preset when omitted.
    settling_s : float
        Settling target of the tuned PID (s).

    Returns
    -------
    dict
        channel → variant (``P``, ``PI``, ``PID_unit``, ``PID_tuned``) → :class:`PidLoop`.
    """
    params = load_vehicle("yang2013") if params is None else params
    plants = channel_plants(params, K=0.0)
    gains = channel_gains(params)
    out: dict[str, dict[str, PidLoop]] = {}
    for name, G in plants.items():
        variants = dict(_UNIT_GAINS)
        variants["PID_tuned"] = tuned_pid_gains(gains[name], CHANNELS[name].order, settling_s)
        out[name] = {}
        for variant, g in variants.items():
            T = control.feedback(pid_controller(g) * G, 1)
            out[name][variant] = PidLoop(g, T, loop_metrics(T))
    return out


LQG_LOOPS: tuple[str, ...] = ("printed_on_physical", "as_designed", "redesign", "redesign_1dof")


@dataclass(frozen=True)
class LqgChannel:
    """The LQG results of one channel.

    Attributes
    ----------
    printed : ZpkForm
    recovery : Recovery
        Inversion on the inverted-gain plant.
    physical_solutions : list of GainSolution
        Inversion on the physical gain.
    physical_fit : tuple
        ``(LqgDesign, errors)`` of :func:`best_psd_fit` on the physical gain.
    redesign : LqgDesign
    loops : dict
        ``printed_on_physical``, ``as_designed``, ``redesign`` (2-DOF), ``redesign_1dof`` →
        closed loop.
    metrics : dict
        Same keys → :class:`LoopMetrics`.
    """

    printed: ZpkForm
    recovery: Recovery
    physical_solutions: list[GainSolution]
    physical_fit: tuple[LqgDesign, dict[str, float]]
    redesign: LqgDesign
    loops: dict[str, control.LTI]
    metrics: dict[str, LoopMetrics]


def lqg_study(params: VehicleParams | None = None, settling_s: float = 2.0) -> dict[str, LqgChannel]:
    """Notes §4 on every channel: recovery, physical inverse, redesign and the closed loops.

    Design gains: physical ``b`` from :func:`channel_gains`, inverted ``1/b`` (``m``, ``I/l``).
    The printed Z compensator is a ``ż`` design; for the ``z`` channel it is also applied to the
    position plant ``1/(m s²)`` (``printed_on_physical``), its ``as_designed`` loop is the ``ż``
    one, and its redesign is a position design.

    Parameters
    ----------
    params : VehicleParams, optional
        The vehicle; the ``yang2013`` preset when omitted.
    settling_s : float
        Settling target of the redesign (s).

    Returns
    -------
    dict of str to LqgChannel
    """
    params = load_vehicle("yang2013") if params is None else params
    gains = channel_gains(params)
    plants = channel_plants(params, K=0.0)
    out: dict[str, LqgChannel] = {}
    for name, ch in CHANNELS.items():
        design_name = "zdot" if name == "z" else name
        b_phys = gains[design_name]
        printed = PRINTED_COMPENSATORS[name]
        recovery = recover_lqg(design_name, 1.0 / b_phys)
        redesign = redesign_lqg(gains[name], ch.order, settling_s)
        K_printed = printed.to_tf()
        as_designed_plant = control.tf([1.0 / b_phys], [1.0, 0.0] + [0.0] * (CHANNELS[design_name].order - 1))
        loops = {
            "printed_on_physical": one_dof_loop(plants[name], K_printed),
            "as_designed": one_dof_loop(as_designed_plant, K_printed),
            "redesign": state_reference_loop(redesign),
            "redesign_1dof": one_dof_loop(plants[name], redesign.compensator),
        }
        out[name] = LqgChannel(
            printed=printed,
            recovery=recovery,
            physical_solutions=physical_inverse(design_name, b_phys),
            physical_fit=best_psd_fit(design_name, b_phys),
            redesign=redesign,
            loops=loops,
            metrics={k: loop_metrics(v) for k, v in loops.items()},
        )
    return out
