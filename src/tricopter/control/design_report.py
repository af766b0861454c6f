"""Reports of the channel kinds' designs (``tricopter design pid|lqg``): each channel's gains,
set-point weight, closed-loop poles and the margins of its loop on the nominal channel plant
(the controllers' ``loops()``), as a JSON-able dict (:func:`design_report`) and as text
(:func:`format_design_report`)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..params import VehicleParams
from .channel_model import CHANNEL_NAMES, channel_plants
from .margins import loop_margins

__all__ = ["design_report", "format_design_report"]

_METHODS = {
    "settling": "2 % settling on the ideal 1/s² loop",
    "actuator_poles": "every pole with the actuator lag",
    "bryson": "LQR with Bryson weights and a Kalman filter on the channel with its lag",
}


def _pid_channels(ctrl, model: VehicleParams) -> list[dict[str, Any]]:
    lags = channel_plants(model).lag_s
    out = []
    for i in range(len(CHANNEL_NAMES)):
        g, beta = ctrl.design[i]
        poles = np.roots([lags[i], 1.0, g.kd, g.kp, g.ki])
        out.append({"kp": g.kp, "ki": g.ki, "kd": g.kd, "setpoint_weight": beta, "poles": poles})
    return out


def _lqg_channels(ctrl, model: VehicleParams) -> list[dict[str, Any]]:
    dt = 1.0 / ctrl.rate_hz
    out = []
    for i, ch in enumerate(ctrl.channels):
        K = np.asarray(ch.K).reshape(-1)
        regulator = ch.closed_loop_poles[: K.size]
        out.append(
            {
                "K_error": float(K[0]),
                "K_rate": float(K[1]),
                "K_actuator": float(K[2]),
                "K_integral": float(K[3]),
                "setpoint_weight": float(ctrl.params.setpoint_weight[i]),
                "poles": np.log(regulator.astype(complex)) / dt,
            }
        )
    return out


def design_report(kind: str, model: VehicleParams, config: Any, rate_hz: float, design: str) -> dict[str, Any]:
    """Gains, regulator poles and margins of every channel of a ``pid`` or ``lqg`` design.

    Parameters
    ----------
    kind : str
        ``"pid"`` or ``"lqg"``.
    model : VehicleParams
        The nominal vehicle.
    config : ChannelPIDGains or LQGGains
        The configuration (a design's defaults or a scenario's).
    rate_hz : float
        Control rate (Hz).
    design : str
        Its name, for the report (``"paper"`` or ``"free_flight"``).

    Returns
    -------
    dict
    """
    if kind == "pid":
        from .pid import ChannelPID

        ctrl, method, coupling = ChannelPID(model, config, rate_hz), config.method, config.euler_coupling
        channels = _pid_channels(ctrl, model)
    else:
        from .lqg import LQGController

        ctrl, method, coupling = LQGController(model, config, rate_hz), "bryson", config.euler_coupling
        channels = _lqg_channels(ctrl, model)
    lags = channel_plants(model).lag_s
    loops = ctrl.loops()
    report = {}
    for i, name in enumerate(CHANNEL_NAMES):
        c = channels[i]
        poles = sorted(c.pop("poles"), key=lambda p: (abs(p), p.imag))
        m = loop_margins(loops[name])
        report[name] = {
            **c,
            "lag_s": lags[i],
            "closed_loop_poles": [[float(p.real), float(p.imag)] for p in poles],
            "crossover_radps": m.crossover_radps,
            "phase_margin_deg": m.phase_margin_deg,
            "gain_margin_db": m.gain_margin_db,
            "lower_gain_margin_db": m.lower_gain_margin_db,
        }
    return {
        "kind": kind,
        "design": design,
        "method": method,
        "vehicle": model.name,
        "rate_hz": float(rate_hz),
        "euler_coupling": bool(coupling),
        "channels": report,
    }


def _pole_text(re: float, im: float) -> str:
    return f"{re:.3g}" if abs(im) < 1e-9 else f"{re:.3g}±{abs(im):.3g}j"


def format_design_report(report: dict[str, Any]) -> str:
    """The report of :func:`design_report` as text.

    Parameters
    ----------
    report : dict

    Returns
    -------
    str
    """
    gains = ("kp", "ki", "kd") if report["kind"] == "pid" else ("K_error", "K_rate", "K_actuator", "K_integral")
    coupling = "on" if report["euler_coupling"] else "off"
    lines = [
        f"{report['kind']}, {report['design']} design ({report['method']}: {_METHODS[report['method']]}) for "
        f"{report['vehicle']!r} at {report['rate_hz']:g} Hz; Euler coupling {coupling}",
        "margins: loop broken at the plant input, nominal channel plant with its lag"
        + (" and one period of delay" if report["kind"] == "pid" else " (zero-order hold)"),
        "",
        f"{'channel':<9}" + "".join(f"{g:>11}" for g in gains) + f"{'beta':>6}{'lag':>7}   "
        f"{'wc rad/s':>8}{'PM deg':>8}{'GM dB':>7}   closed-loop poles (rad/s)",
    ]
    for name, c in report["channels"].items():
        gm = f"{c['gain_margin_db']:.1f}" if math.isfinite(c["gain_margin_db"]) else "inf"
        poles = ", ".join(_pole_text(re, im) for re, im in c["closed_loop_poles"] if im >= 0)
        lines.append(
            f"{name:<9}" + "".join(f"{c[g]:11.4g}" for g in gains) + f"{c['setpoint_weight']:6.2f}{c['lag_s']:7.3f}   "
            f"{c['crossover_radps']:8.2f}{c['phase_margin_deg']:8.1f}{gm:>7}   {poles}"
        )
    return "\n".join(lines)
