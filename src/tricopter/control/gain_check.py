"""Gain analysis of the adaptive super-twisting controller (spec §5.2).

* The paper's condition (37), second inequality, ``4 k4 k3 > 11 k1² k2² + 13 k3 k2²``, per channel
  and for both gain readings. (Its first inequality, ``k2 > 2 rho``, cannot be evaluated: rho is
  never defined.)
* Why (37) is not the condition that matters: with ``d = 0`` the derivative of ``V0`` is negative
  for ALL positive gains (spec §4.2), and (37) comes from modelling a bounded disturbance as
  ``d = rho s`` with bounded ``rho``, which a non-vanishing ``d`` cannot satisfy (spec §6, C23).
* The condition that does matter: with ``xi = v + d`` the disturbance's derivative enters the
  integrator, ``xi_dot = -K3 sgn s - K4 s + d_dot``, so super-twisting needs ``k3 > L`` with
  ``L >= sup |d_dot|`` (acceleration level), and ``k1`` large enough (Levant's rule of thumb:
  ``k3 ~ 1.1 L``, ``k1 ~ 1.5 sqrt(L)``). We state ``L`` for the experiment's disturbances.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

import numpy as np

from ..params import VehicleParams
from .adaptive_st import AdaptiveSTGains, AdaptiveSuperTwisting

__all__ = ["check_gains", "condition_37", "disturbance_derivative_bounds", "format_gain_check"]

CHANNELS = ("roll", "pitch", "yaw", "altitude")

# The experiment's disturbances (spec §7): fan torque (10, 8, 5) mN m and -0.05 N, 50 % first-order
# gusts at 1 Hz, 1 s ramps; pushes: 0.1 s half-sine peaks (0.8, 0, 0.4) and (-0.3, 1.0, -0.4) N m.
FAN_TORQUE_NM = (0.010, 0.008, 0.005)
FAN_FORCE_N = 0.05
FAN_RAMP_S = 1.0
GUST_FRACTION = 0.5
GUST_BANDWIDTH_HZ = 1.0
PUSH_PEAK_NM = (0.8, 1.0, 0.4)
PUSH_DURATION_S = 0.1


def condition_37(k1, k2, k3, k4) -> list[dict[str, float | bool]]:
    """Left and right sides of (37)'s second inequality per channel."""
    out = []
    for a, b, c, d in zip(k1, k2, k3, k4, strict=True):
        left = 4.0 * d * c
        right = 11.0 * a * a * b * b + 13.0 * c * b * b
        out.append({"left": left, "right": right, "holds": bool(left > right)})
    return out


def disturbance_derivative_bounds(model: VehicleParams) -> dict[str, list[float]]:
    """Stated bounds ``L`` on ``|d_dot|`` (acceleration level, per channel) for the fan and the pushes.

    The fan: its ramp, plus three standard deviations of the gust's rate; a first-order gust of
    bandwidth ``f`` and relative size ``g`` changes at about ``2 pi f g`` of the mean per second
    (the rate of filtered white noise is unbounded in theory; 3 sigma of the band-limited rate is
    the practical bound). The pushes: ``peak * pi / duration`` for a half-sine.
    """
    j = np.diag(model.J)
    gust_rate = 3.0 * GUST_FRACTION * 2.0 * math.pi * GUST_BANDWIDTH_HZ
    mean_acc = [*(np.asarray(FAN_TORQUE_NM) / j), FAN_FORCE_N / model.mass_kg]
    fan = [a * (1.0 / FAN_RAMP_S + gust_rate) for a in mean_acc]
    push = [*(np.asarray(PUSH_PEAK_NM) / j * math.pi / PUSH_DURATION_S), 0.0]
    return {"fan": [float(x) for x in fan], "push": [float(x) for x in push]}


def check_gains(model: VehicleParams, gains: AdaptiveSTGains | None = None) -> dict[str, Any]:
    """Condition (37) for both readings and the super-twisting condition for the torque reading."""
    gains = gains or AdaptiveSTGains()
    out: dict[str, Any] = {"readings": {}}
    for reading in ("literal", "torque"):
        ctrl = AdaptiveSuperTwisting(model, replace(gains, gain_reading=reading), 500.0)
        rows = condition_37(ctrl.k1, ctrl.k2, ctrl.k3, ctrl.k4)
        out["readings"][reading] = {
            "k_acc": {
                "k1": ctrl.k1.tolist(),
                "k2": ctrl.k2.tolist(),
                "k3": ctrl.k3.tolist(),
                "k4": ctrl.k4.tolist(),
            },
            "condition_37": dict(zip(CHANNELS, rows, strict=True)),
            "s_loop": {
                ch: {"omega_n_radps": math.sqrt(k4), "zeta": k2 / (2.0 * math.sqrt(k4))}
                for ch, k2, k4 in zip(CHANNELS, ctrl.k2, ctrl.k4, strict=True)
            },
        }
        if reading == "torque":
            bounds = disturbance_derivative_bounds(model)
            st = {}
            for i, ch in enumerate(CHANNELS):
                entry = {}
                for source, values in bounds.items():
                    big_l = values[i]
                    entry[source] = {
                        "L": big_l,
                        "k3_gt_L": bool(ctrl.k3[i] > big_l),
                        "levant_k3": 1.1 * big_l,
                        "levant_k1": 1.5 * math.sqrt(big_l),
                    }
                entry["k1"] = float(ctrl.k1[i])
                entry["k3"] = float(ctrl.k3[i])
                st[ch] = entry
            out["super_twisting"] = st
    return out


def format_gain_check(result: dict[str, Any]) -> str:
    """A readable report of :func:`check_gains`."""
    lines = ["Gain analysis of the adaptive super-twisting controller (Jin & Xian 2017, spec §5)", ""]
    lines.append("Paper's condition (37), second inequality: 4 k4 k3 > 11 k1^2 k2^2 + 13 k3 k2^2")
    lines.append("(first inequality k2 > 2 rho cannot be evaluated: rho is never defined)")
    for reading, data in result["readings"].items():
        label = "literal (as printed, acceleration level)" if reading == "literal" else "torque level (K/j)"
        lines.append(f"\n  {label}:")
        lines.append(f"    {'channel':<9}{'left':>11}{'right':>11}  result    s-loop wn [rad/s]  zeta")
        for ch, row in data["condition_37"].items():
            loop = data["s_loop"][ch]
            verdict = "holds" if row["holds"] else "FAILS"
            lines.append(
                f"    {ch:<9}{row['left']:11.3g}{row['right']:11.3g}  {verdict:<8}  "
                f"{loop['omega_n_radps']:10.2f}        {loop['zeta']:.2f}"
            )
    lines += [
        "",
        "Why (37) is not the condition that matters (spec §4.2, §5.2, §6):",
        "  * with d = 0 the Lyapunov derivative is dV0/dt = -[k1 k3 |s|^1/2 + k2 k3 |s| + k1 k4 |s|^3/2",
        "    + k2 k4 s^2 + (k1/(2|s|^1/2) + k2) w^2] < 0 for ALL positive gains: no condition is needed;",
        "  * (37) comes from writing the disturbance as d = rho s with bounded rho, which no bounded,",
        "    non-vanishing disturbance satisfies (rho = d/s grows without bound as s -> 0);",
        "  * it fails for pitch and altitude with the paper's own printed gains, and in every channel",
        "    at torque level, yet those gains work (see `tricopter reproduce jin2017`).",
        "",
        "The condition that matters: with xi = v + d, xi_dot = -K3 sgn s - K4 s + d_dot, so",
        "super-twisting needs k3 > L >= sup|d_dot| (acceleration level); Levant: k3 ~ 1.1 L, k1 ~ 1.5 sqrt(L).",
        "Stated bounds for the experiment (fan: ramp + 3 sigma of the 50 % 1 Hz gust rate; push: peak pi/0.1 s):",
        f"    {'channel':<9}{'k3':>8}{'L fan':>10}  k3>L   {'L push':>10}  k3>L   Levant k3, k1 for the fan",
    ]
    for ch, entry in result["super_twisting"].items():
        fan, push = entry["fan"], entry["push"]
        push_cells = (
            f"{push['L']:10.3g}  {'yes' if push['k3_gt_L'] else 'no':<5}" if push["L"] > 0 else f"{'-':>10}  {'-':<5}"
        )
        lines.append(
            f"    {ch:<9}{entry['k3']:8.3g}{fan['L']:10.3g}  {'yes' if fan['k3_gt_L'] else 'no':<5} "
            f"{push_cells}  "
            f"{fan['levant_k3']:.3g}, {fan['levant_k1']:.3g}  (have k1 = {entry['k1']:.3g})"
        )
    lines += [
        "",
        "So the printed gains do not give finite-time sliding under the fan's gusts (k3 < L): the",
        "result is practical (ultimately bounded) stability, with errors set by K1, K2 and Lambda; under",
        "the pushes no reasonable k3 dominates (L is in the thousands), and recovery is the loop's transient.",
    ]
    return "\n".join(lines)
