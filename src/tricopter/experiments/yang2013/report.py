"""The reproduction report: the ``metrics.json`` content and ``metrics.md``.

Our numbers beside what the paper states (:data:`PAPER`) and the notes' tables
(:data:`NOTES_PID`, :data:`NOTES_LQG`): :func:`_metrics_dict` builds ``metrics.json`` from the
studies and :func:`metrics_markdown` writes ``metrics.md`` from it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import control
import numpy as np

from .compensators import ZpkForm
from .lqg import LqgDesign
from .models import CHANNELS
from .polynomials import _tf_str
from .recovery import GainSolution
from .studies import LqgChannel, PidLoop

__all__ = ["NOTES_LQG", "NOTES_PID", "PAPER", "metrics_markdown"]


# What the paper states (Sec. 5-7), for the report beside our numbers.
PAPER: dict[str, str] = {
    "model": "G(s) = C(sI − A)⁻¹B with m = 5.4 kg, l = 1 m, Ix = Iy = 0.92, Iz = 0.78 (eqs. 13-15; the printed "
    "transfer functions are lost in the text)",
    "pid": "PID with gain k = 1, t = 0-100 s: the oscillation settles in about 80-100 s; long settling, many "
    "oscillations, large overshoot (Sec. 7; Figs. 8-11: Z with k = 1 over 0-2.5 s, φ/θ P, PI, PID over 0-18 s)",
    "lqg": "the controlled curves stay within 1.5 and balance in about 2 s (Sec. 7; Figs. 14-19)",
    "z": "Z channel compensator 66.53/(S+173) (Figs. 14-15)",
    "phi": "φ and θ compensator 73.12(S+0.5279)/(S+4.885+4.731i) (Figs. 16-17)",
    "theta": "φ and θ compensator 73.12(S+0.5279)/(S+4.885+4.731i) (Figs. 16-17)",
    "psi": "ψ compensator 74.16(S+0.5217)/(S+4.583+4.426i) (Figs. 18-19)",
}
PAPER["zdot"] = PAPER["z"]

# Notes §3 table: (rise_s, overshoot_pct, settling_s) or a status word.
NOTES_PID: dict[str, dict[str, Any]] = {
    "z": {"P": "undamped", "PI": "unstable", "PID_unit": "unstable", "PID_tuned": (0.25, 25.9, 2.00)},
    "phi": {"P": "undamped", "PI": "unstable", "PID_unit": (0.69, 65.8, 71.2), "PID_tuned": (0.25, 25.9, 2.00)},
    "theta": {"P": "undamped", "PI": "unstable", "PID_unit": (0.69, 65.8, 71.2), "PID_tuned": (0.25, 25.9, 2.00)},
    "psi": {"P": "undamped", "PI": "unstable", "PID_unit": (0.62, 59.1, 31.4), "PID_tuned": (0.25, 25.9, 2.00)},
    "zdot": {
        "P": (11.9, 0.0, 21.1),
        "PI": (2.5, 55.0, 38.7),
        "PID_unit": (3.1, 48.0, 42.3),
        "PID_tuned": (1.10, 0.0, 1.96),
    },
}
# Notes §4 table: (rise_s, overshoot_pct, settling_s) of the printed compensators.
NOTES_LQG: dict[str, dict[str, Any]] = {
    "zdot": {"as_designed": (1.05, 0.0, 1.87), "printed_on_physical": (30.8, 0.0, 54.9)},
    "z": {"printed_on_physical": "unstable (±0.27i)"},
    "phi": {"as_designed": (0.64, 24.5, 5.20), "printed_on_physical": (0.55, 24.0, 4.95)},
    "theta": {"as_designed": (0.64, 24.5, 5.20), "printed_on_physical": (0.55, 24.0, 4.95)},
    "psi": {"as_designed": (0.65, 25.4, 5.23), "printed_on_physical": (0.43, 32.1, 4.55)},
}


def _gain_solution_dict(s: GainSolution) -> dict[str, Any]:
    return {
        "k": list(s.k),
        "L": list(s.L),
        "Q_over_R": list(s.q),
        "W_over_V": list(s.w),
        "admissible": s.admissible,
        "min_weight": s.min_weight,
    }


def _metrics_dict(pid: dict[str, dict[str, PidLoop]], lqg: dict[str, LqgChannel]) -> dict[str, Any]:
    out: dict[str, Any] = {
        "pid": {
            ch: {
                v: {**loop.metrics.to_dict(), "gains": [loop.gains.kp, loop.gains.ki, loop.gains.kd]}
                for v, loop in d.items()
            }
            for ch, d in pid.items()
        },
        "lqg": {ch: {k: m.to_dict() for k, m in r.metrics.items()} for ch, r in lqg.items()},
        "compensators": {},
        "lqg_weights": {},
    }
    for ch, r in lqg.items():
        out["compensators"][ch] = {
            "printed": r.printed.to_dict(),
            "recovered": r.recovery.design.zpk.to_dict(),
            "redesign": r.redesign.zpk.to_dict(),
            "recovered_error_pct": r.recovery.errors,
        }
        fit_design, fit_err = r.physical_fit
        out["lqg_weights"][ch] = {
            "design_gain_b": r.recovery.b,
            "recovered": {**_gain_solution_dict(r.recovery.chosen)},
            "inverse_solutions": [_gain_solution_dict(s) for s in r.recovery.solutions],
            "physical_gain_b": 1.0 / r.recovery.b,
            "physical_solutions": [_gain_solution_dict(s) for s in r.physical_solutions],
            "physical_admissible": bool(any(s.admissible for s in r.physical_solutions)),
            "physical_best_psd_fit": {
                "Q_over_R": list(fit_design.q),
                "W_over_V": list(fit_design.w),
                "error_pct": fit_err,
            },
            "redesign": {
                "Q_over_R": list(r.redesign.q),
                "W_over_V_input_noise": list(r.redesign.w),
                "k": r.redesign.k.ravel().tolist(),
                "L": r.redesign.L.ravel().tolist(),
                "regulator_wc_radps": _regulator_wc(r.redesign),
            },
        }
    return out


def _regulator_wc(d: LqgDesign) -> float:
    return float(d.b * d.k[0, 0] if d.order == 1 else math.sqrt(d.b * d.k[0, 0]))


def _fmt(v: Any, spec: str = ".3g") -> str:
    return "—" if v is None else format(v, spec)


def _metric_cells(m: dict[str, Any]) -> str:
    if not m["stable"]:
        return f"{m['status']} | | |"
    return (
        f"{_fmt(m['rise_s'], '#.3g')} s | {_fmt(m['overshoot_pct'], '.3g')} % | "
        f"{_fmt(m['settling_s'], '#.3g')} s | {_fmt(m['peak'], '#.3g')}"
    )


def _notes_cell(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, str):
        return v
    return f"{v[0]:g} s / {v[1]:g} % / {v[2]:g} s"


def metrics_markdown(metrics: dict[str, Any], plants: dict[str, control.TransferFunction]) -> str:
    """``metrics.md``: our numbers beside the paper's statements and the notes' tables.

    Parameters
    ----------
    metrics : dict
        The ``metrics.json`` content.
    plants : dict
        :func:`channel_plants` of the vehicle.

    Returns
    -------
    str
    """
    lines = [
        "# Yang, Cui & Yu (2013): reproduction",
        "",
        "Reading: docs/yang2013-notes.md. Closed loops are unity feedback unless marked 2-DOF; settling is 2 %.",
        "",
        "## Linear model (linearized from the nonlinear plant, level hover, K = 0)",
        "",
        f"Paper: {PAPER['model']}.",
        "",
        "| channel | ours | notes §2 |",
        "|---|---|---|",
    ]
    expected = {"z": "0.1852/s²", "zdot": "0.1852/s", "phi": "1.087/s²", "theta": "1.087/s²", "psi": "1.282/s²"}
    for ch, tf in plants.items():
        lines.append(f"| {CHANNELS[ch].label} | {_tf_str(tf)} | {expected[ch]} |")
    lines += [
        "",
        "## PID (parallel form, derivative filter Tf = Kd/(10 Kp))",
        "",
        f"Paper: {PAPER['pid']}.",
        "",
        "| channel | variant | gains (Kp, Ki, Kd) | rise | overshoot | settling | peak | notes §3 (tr / OS / ts) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for ch, d in metrics["pid"].items():
        for v, m in d.items():
            g = ", ".join(f"{x:.3g}" for x in m["gains"])
            lines.append(f"| {ch} | {v} | {g} | {_metric_cells(m)} | {_notes_cell(NOTES_PID[ch].get(v))} |")
    lines += [
        "",
        "## LQG compensators",
        "",
        "Recovered = weights back-solved from the printed coefficients on the inverted gains (b = m, I/l), then",
        "re-derived with control.lqr / control.lqe. Physical = the same inversion on b = 1/m, l/I.",
        "",
        "| channel | paper | printed | recovered | max error | Q/R | W/V | physical: admissible? "
        "least negative weight | best PSD fit on physical (max error) | redesign |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for ch, c in metrics["compensators"].items():
        w = metrics["lqg_weights"][ch]
        rec = w["recovered"]
        min_phys = max(s["min_weight"] for s in w["physical_solutions"])
        fit = w["physical_best_psd_fit"]
        lines.append(
            f"| {ch} | {PAPER[ch]} | {_zpk_text(c['printed'])} | {_zpk_text(c['recovered'])} | "
            f"{c['recovered_error_pct']['max_pct']:.2g} % | {_vec(rec['Q_over_R'])} | {_vec(rec['W_over_V'])} | "
            f"{'yes' if w['physical_admissible'] else 'no'}, {min_phys:.3g} | "
            f"{fit['error_pct']['max_pct']:.2g} % | {_zpk_text(c['redesign'])} |"
        )
    lines += [
        "",
        "## LQG closed loops",
        "",
        f"Paper: {PAPER['lqg']}. printed_on_physical: printed compensator on the physical plant; as_designed: on the",
        "inverted-gain plant it was designed for (z: the ż loop on m/s); redesign: 2-DOF state reference on the",
        "physical plant; redesign_1dof: the same compensator in the error path.",
        "",
        "| channel | loop | rise | overshoot | settling | peak | max abs impulse | notes §4 (tr / OS / ts) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for ch, d in metrics["lqg"].items():
        for loop, m in d.items():
            imp = _fmt(m["impulse_peak_abs"])
            lines.append(
                f"| {ch} | {loop} | {_metric_cells(m)} | {imp} | {_notes_cell(NOTES_LQG.get(ch, {}).get(loop))} |"
            )
    lines += ["", "## Findings", "", *_findings(metrics), ""]
    return "\n".join(lines)


def _findings(metrics: dict[str, Any]) -> list[str]:
    w, c, lqg = metrics["lqg_weights"], metrics["compensators"], metrics["lqg"]
    worst = max(c[ch]["recovered_error_pct"]["max_pct"] for ch in ("zdot", "phi", "psi"))
    q1 = ", ".join(f"{w[ch]['recovered']['Q_over_R'][0]:.4g}" for ch in ("zdot", "phi", "psi"))
    w_phi, w_psi = np.array(w["phi"]["recovered"]["W_over_V"]), np.array(w["psi"]["recovered"]["W_over_V"])
    shared = 100.0 * float(np.max(np.abs(w_phi - w_psi) / np.abs(w_phi)))

    def least_negative(ch):
        return max(s["min_weight"] for s in w[ch]["physical_solutions"])

    red, one = lqg["phi"]["redesign"], lqg["phi"]["redesign_1dof"]
    return [
        f"- Inverted gains (b = m, I/l): every printed compensator is an LQG design with positive weights, "
        f"re-derived by control.lqr/lqe to {worst:.1g} %. Q/R(1,1) = {q1} (ż, φ, ψ); the φ and ψ Kalman "
        f"filters agree to {shared:.2g} % (W/V = {_vec(w_phi)}).",
        f"- Physical gains (b = 1/m, l/I): φ/θ need a weight of {least_negative('phi'):.3g} (closest "
        f"positive-weight fit {w['phi']['physical_best_psd_fit']['error_pct']['max_pct']:.2g} %), ψ "
        f"{least_negative('psi'):.3g} (closest fit {w['psi']['physical_best_psd_fit']['error_pct']['max_pct']:.2g} %)."
        f" Z admits positive weights, but the printed compensator then settles in "
        f"{_fmt(lqg['zdot']['printed_on_physical']['settling_s'], '#.3g')} s on ż and is "
        f"{lqg['z']['printed_on_physical']['status']} on z.",
        "- Redesign on the physical plants: the 2-DOF state-reference loop settles in "
        f"{_fmt(red['settling_s'], '#.3g')} s "
        f"with {_fmt(red['overshoot_pct'], '.2g')} % overshoot; the same compensator in the error path settles in "
        f"{_fmt(one['settling_s'], '#.3g')} s with {_fmt(one['overshoot_pct'], '.3g')} %.",
    ]


def _vec(v: Sequence[float]) -> str:
    return "diag(" + ", ".join(f"{x:.4g}" for x in v) + ")"


def _zpk_text(d: dict[str, Any]) -> str:
    zeros = [complex(*z) if isinstance(z, list) else complex(z) for z in d["zeros"]]
    poles = [complex(re, im) for re, im in d["poles"]]
    return ZpkForm(d["gain"], tuple(zeros), tuple(poles)).text()
