"""Report of an H∞ baseline design (``tricopter design hinf``): readable text (:func:`format_design`)
and a JSON-able summary (:func:`design_to_dict`) of the weights, gammas, margins and stability of
:func:`tricopter.control.hinf_design.design_hinf`'s result."""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from .._lazy import lazy_import
from .hinf_design import ChannelDesign, HinfDesign
from .margins import LoopMargins

control = lazy_import("control")  # python-control: loaded when first used

__all__ = ["design_to_dict", "format_design"]


def _first_order_text(gain: float, zero: float, pole: float) -> str:
    return f"{gain:.4g} (s + {zero:.4g})/(s + {pole:.4g})"


def _weight_texts(ch: ChannelDesign) -> dict[str, str]:
    w = ch.weights
    pos, rate, act = ("m", "m/s", "N") if ch.name == "altitude" else ("rad", "rad/s", "N m")
    per_act = "1/N" if ch.name == "altitude" else "1/(N m)"
    wb, M, A = w.bandwidth_radps, w.peak_sensitivity, w.integral_leak
    lo, hi = w.effort_corner_radps, w.effort_rolloff_radps
    return {
        "W1": f"{_first_order_text(w.w1 / M, M * wb, A * wb)}  [1/{pos}; DC {w.w1 / A:.4g}, HF {w.w1 / M:.4g}]",
        "W2": f"{_first_order_text(w.w2 * hi / (lo * ch.inertia), lo, hi)}  [{per_act}; "
        f"DC {w.w2 / ch.inertia:.4g}, HF {w.w2 * hi / (lo * ch.inertia):.4g}]",
        "Wd": f"{w.disturbance * ch.inertia:.4g} {act}  [= {w.disturbance:.4g} {pos}/s^2 x {ch.inertia:.4g}]",
        "Wn": f"{w.noise_pos:.4g} {pos}, {w.noise_rate:.4g} {rate}",
    }


def _margin_text(m: LoopMargins) -> str:
    lower = f"{m.lower_gain_margin_db:.1f} dB" if math.isfinite(m.lower_gain_margin_db) else "none"
    upper = f"{m.gain_margin_db:.1f} dB" if math.isfinite(m.gain_margin_db) else "inf"
    return f"wc {m.crossover_radps:6.2f} rad/s  PM {m.phase_margin_deg:5.1f} deg  GM {upper} (lower {lower})"


def format_design(design: HinfDesign) -> str:
    """A readable report of a design: weights, gamma, crossovers, margins, stability.

    Parameters
    ----------
    design : HinfDesign

    Returns
    -------
    str
    """
    d = design
    lines = [
        f"H-infinity baseline for {d.vehicle!r} at {d.rate_hz:g} Hz (Tustin), design time {d.design_time_s:.2f} s",
        f"  plant per channel: J y'' = act + d, act = u/({d.actuator_lag_s * 1e3:.1f} ms s + 1); "
        f"integrators shifted by eps = {d.integrator_shift_radps:g} rad/s for the synthesis",
        f"  mixer: fixed b = {d.mixer_thrust_coeff_Ns2prad2:.4g} N s^2/rad^2, "
        f"r = {d.mixer_reaction_ratio_Nms2prad2:g}; "
        f"model b / mixer b = {d.gain_mismatch:.3f} (real loop gain vs design)",
        "  margins: loop broken at the plant input, L = K [G; sG], true double integrator with the design lag",
    ]
    w = d.config.reference_model_radps
    if any(v > 0.0 for v in w):
        lines.append(
            "  set points through a critically damped reference model w^2/(s + w)^2, its acceleration fed "
            f"forward: w = {', '.join(f'{v:g}' for v in w)} rad/s (roll, pitch, yaw, altitude)"
        )
    else:
        lines.append("  pure error feedback: no reference model, no feed-forward (the paper's design)")
    for ch in d.channels:
        lines.append("")
        lines.append(f"{ch.name} (J = {ch.inertia:.4g} {'kg' if ch.name == 'altitude' else 'kg m^2'})")
        for key, text in _weight_texts(ch).items():
            lines.append(f"  {key:<3}= {text}")
        fast = ", ".join(f"{p:.3g}" for p in ch.residualized_poles) or "none"
        lines.append(
            f"  gamma {ch.gamma:.4g} by {ch.synthesis} (reduced controller {ch.gamma_reduced:.4g}); "
            f"order {ch.controller.nstates}, residualized modes at {fast} rad/s"
        )
        lines.append(f"  continuous          : {_margin_text(ch.margins)}")
        lines.append(f"  discrete (as run)   : {_margin_text(ch.margins_discrete)}")
        lines.append(f"  gain x {d.gain_mismatch:.3f}       : {_margin_text(ch.margins_mismatch)}")
        lines.append(
            f"  closed loop: max Re(s) {ch.closed_loop_max_real:.3g} (x{d.gain_mismatch:.2f}: "
            f"{ch.closed_loop_max_real_mismatch:.3g}); max |z| {ch.discrete_pole_radius:.6f} "
            f"(x{d.gain_mismatch:.2f}: {ch.discrete_pole_radius_mismatch:.6f})"
        )
    k = d.gain_mismatch
    k_db = 20.0 * math.log10(k)
    lines += [
        "",
        f"summary: continuous loop (discrete for the upper GM, finite only there); 'x{k:.2f}': loop gain",
        f"times model b / mixer b (a pure gain: both gain margins move by -{k_db:.1f} dB)",
        f"  {'channel':<9}{'gamma':>7}{'wc':>7}{'PM':>6}{'GM':>6}{'GMlow':>7}"
        f"{'wc x' + f'{k:.2f}':>10}{'PM x' + f'{k:.2f}':>9}{'GM x' + f'{k:.2f}':>9}   (rad/s, deg, dB)",
    ]
    for ch in d.channels:
        m, md, mm = ch.margins, ch.margins_discrete, ch.margins_mismatch
        lines.append(
            f"  {ch.name:<9}{ch.gamma:7.3f}{m.crossover_radps:7.2f}{m.phase_margin_deg:6.1f}"
            f"{md.gain_margin_db:6.1f}{m.lower_gain_margin_db:7.1f}"
            f"{mm.crossover_radps:10.2f}{mm.phase_margin_deg:9.1f}{md.gain_margin_db - k_db:9.1f}"
        )
    return "\n".join(lines)


def _json_float(x: float) -> float | str | None:
    if math.isnan(x):
        return None
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return float(x)


def _ss_dict(sys: control.StateSpace) -> dict[str, Any]:
    out = {k: np.asarray(getattr(sys, k), dtype=float).tolist() for k in ("A", "B", "C", "D")}
    out["dt"] = 0.0 if not sys.isdtime(strict=True) else float(sys.dt)
    return out


def design_to_dict(design: HinfDesign) -> dict[str, Any]:
    """A JSON-able summary of a design (infinite margins as ``"inf"``, missing ones as None).

    Parameters
    ----------
    design : HinfDesign

    Returns
    -------
    dict
    """
    d = design
    channels = {}
    for ch in d.channels:
        channels[ch.name] = {
            "inertia": ch.inertia,
            "weights": dataclasses.asdict(ch.weights),
            "weights_text": _weight_texts(ch),
            "gamma": ch.gamma,
            "gamma_reduced": ch.gamma_reduced,
            "synthesis": ch.synthesis,
            "residualized_poles_radps": list(ch.residualized_poles),
            **{
                key: {k: _json_float(v) for k, v in dataclasses.asdict(getattr(ch, key)).items()}
                for key in ("margins", "margins_discrete", "margins_mismatch")
            },
            "closed_loop_max_real": ch.closed_loop_max_real,
            "closed_loop_max_real_mismatch": ch.closed_loop_max_real_mismatch,
            "discrete_pole_radius": ch.discrete_pole_radius,
            "discrete_pole_radius_mismatch": ch.discrete_pole_radius_mismatch,
            "controller": _ss_dict(ch.controller),
            "controller_discrete": _ss_dict(ch.controller_discrete),
        }
    return {
        "vehicle": d.vehicle,
        "rate_hz": d.rate_hz,
        "actuator_lag_s": d.actuator_lag_s,
        "integrator_shift_radps": d.integrator_shift_radps,
        "mixer_thrust_coeff_Ns2prad2": d.mixer_thrust_coeff_Ns2prad2,
        "mixer_reaction_ratio_Nms2prad2": d.mixer_reaction_ratio_Nms2prad2,
        "gain_mismatch": d.gain_mismatch,
        "reference_model_radps": list(d.config.reference_model_radps),
        "design_time_s": d.design_time_s,
        "channels": channels,
    }
