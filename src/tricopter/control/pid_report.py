"""Report of a ``pid`` design (``tricopter design pid``): each channel's gains, set-point weight,
closed-loop poles and the margins of its loop on the nominal channel plant
(:meth:`tricopter.control.pid.ChannelPID.loops`), as a JSON-able dict (:func:`pid_design_report`)
and as text (:func:`format_pid_design`)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..params import VehicleParams
from .channel_model import CHANNEL_NAMES, channel_plants
from .margins import loop_margins
from .pid import ChannelPID, ChannelPIDGains

__all__ = ["format_pid_design", "pid_design_report"]


def pid_design_report(model: VehicleParams, gains: ChannelPIDGains, rate_hz: float, design: str) -> dict[str, Any]:
    """Gains, poles and margins of every channel of the ``pid`` kind on ``model``.

    Parameters
    ----------
    model : VehicleParams
        The nominal vehicle.
    gains : ChannelPIDGains
        The configuration (a design's defaults or a scenario's).
    rate_hz : float
        Control rate (Hz).
    design : str
        Its name, for the report (``"paper"`` or ``"free_flight"``).

    Returns
    -------
    dict
    """
    ctrl = ChannelPID(model, gains, rate_hz)
    plants = channel_plants(model)
    loops = ctrl.loops()
    channels = {}
    for i, name in enumerate(CHANNEL_NAMES):
        g, beta = ctrl.design[i]
        tau = plants.lag_s[i]
        poles = np.roots([tau, 1.0, g.kd, g.kp, g.ki])
        m = loop_margins(loops[name])
        channels[name] = {
            "kp": g.kp,
            "ki": g.ki,
            "kd": g.kd,
            "setpoint_weight": beta,
            "lag_s": tau,
            "closed_loop_poles": [[p.real, p.imag] for p in sorted(poles, key=lambda p: (abs(p), p.imag))],
            "crossover_radps": m.crossover_radps,
            "phase_margin_deg": m.phase_margin_deg,
            "gain_margin_db": m.gain_margin_db,
            "lower_gain_margin_db": m.lower_gain_margin_db,
        }
    return {
        "kind": "pid",
        "design": design,
        "method": gains.method,
        "vehicle": model.name,
        "rate_hz": float(rate_hz),
        "euler_coupling": gains.euler_coupling,
        "channels": channels,
    }


def _pole_text(re: float, im: float) -> str:
    return f"{re:.3g}" if abs(im) < 1e-9 else f"{re:.3g}±{abs(im):.3g}j"


def format_pid_design(report: dict[str, Any]) -> str:
    """The report of :func:`pid_design_report` as text.

    Parameters
    ----------
    report : dict

    Returns
    -------
    str
    """
    how = {"settling": "2 % settling on the ideal 1/s² loop", "actuator_poles": "every pole with the actuator lag"}
    lines = [
        f"pid, {report['design']} design ({report['method']}: {how[report['method']]}) for {report['vehicle']!r} "
        f"at {report['rate_hz']:g} Hz; Euler coupling {'on' if report['euler_coupling'] else 'off'}",
        "margins: loop broken at the plant input, nominal channel plant with its lag and one period of delay",
        "",
        f"{'channel':<9}{'kp':>9}{'ki':>9}{'kd':>8}{'beta':>6}{'lag':>7}   {'wc rad/s':>8}{'PM deg':>8}{'GM dB':>7}"
        "   closed-loop poles (rad/s)",
    ]
    for name, c in report["channels"].items():
        gm = f"{c['gain_margin_db']:.1f}" if math.isfinite(c["gain_margin_db"]) else "inf"
        poles = ", ".join(_pole_text(re, im) for re, im in c["closed_loop_poles"] if im >= 0)
        lines.append(
            f"{name:<9}{c['kp']:9.2f}{c['ki']:9.2f}{c['kd']:8.2f}{c['setpoint_weight']:6.2f}{c['lag_s']:7.3f}   "
            f"{c['crossover_radps']:8.2f}{c['phase_margin_deg']:8.1f}{gm:>7}   {poles}"
        )
    return "\n".join(lines)
