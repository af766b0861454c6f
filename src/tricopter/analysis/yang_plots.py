"""Figures of the Yang, Cui & Yu (2013) reproduction, analogous to the paper's Figs. 8-19.

The responses are computed in :mod:`tricopter.experiments.yang2013`; this module only draws them.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

__all__ = ["yang_figures"]

_TITLES = {
    "z": "z (position)",
    "zdot": "ż (climb rate)",
    "phi": "φ (roll)",
    "theta": "θ (pitch)",
    "psi": "ψ (yaw)",
}
_PAPER_FIGS_PID = {"z": "Fig. 8", "zdot": "Fig. 8", "phi": "Fig. 9", "theta": "Fig. 9", "psi": "Figs. 10-11"}
_PAPER_FIGS_LQG = {
    "z": "Figs. 14-15",
    "zdot": "Figs. 14-15",
    "phi": "Figs. 16-17",
    "theta": "Figs. 16-17",
    "psi": "Figs. 18-19",
}
_PID_STYLE = {
    "P": ("P(1)", "C0", "-"),
    "PI": ("PI(1,1)", "C1", "--"),
    "PID_unit": ("PID(1,1,1)", "C2", "-"),
    "PID_tuned": ("PID tuned", "C3", "-"),
}
_LQG_STYLE = {
    "printed_on_physical": ("printed K(s) on the physical plant", "C3", "-"),
    "as_designed": ("printed K(s) on the inverted-gain plant (as designed)", "0.5", "--"),
    "redesign": ("redesign, 2-DOF state reference", "C0", "-"),
    "redesign_1dof": ("redesign, K(s) in the error path", "C2", ":"),
}
_YLIM = (-1.0, 3.0)  # unstable responses are drawn until they leave this window
_IMPULSE_YLIM = (-3.5, 3.5)


def _until_exit(y: np.ndarray, lim: tuple[float, float]) -> np.ndarray:
    """The response up to its first exit from the plot window, NaN after (diverging curves stop)."""
    y = np.array(np.ravel(y), dtype=float)
    out = np.flatnonzero((y < lim[0]) | (y > lim[1]))
    if out.size:
        y[out[0] + 1 :] = np.nan
    return y


def _pid_figure(ch: str, curves: dict[str, tuple[np.ndarray, np.ndarray]], path: Path) -> Path:
    fig, (ax_unit, ax_tuned) = plt.subplots(1, 2, figsize=(11, 4), constrained_layout=True)
    for variant, (t, y) in curves.items():
        label, color, ls = _PID_STYLE[variant]
        ax = ax_tuned if variant == "PID_tuned" else ax_unit
        ax.plot(t, _until_exit(y, _YLIM), color=color, ls=ls, lw=1.2, label=label)
    for ax, title in ((ax_unit, "unit gains (paper)"), (ax_tuned, "tuned PID, 2 s (2 %)")):
        ax.axhline(1.0, color="k", lw=0.6, ls=":")
        ax.set_ylim(*_YLIM)
        ax.set_xlabel("time [s]")
        ax.set_title(title, fontsize=10)
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper right", fontsize=8)
    ax_unit.set_ylabel(f"{_TITLES[ch]} step response")
    ax_tuned.axhspan(0.98, 1.02, color="C3", alpha=0.1, lw=0)
    fig.suptitle(f"{_TITLES[ch]}: P, PI, PID step responses (cf. paper {_PAPER_FIGS_PID[ch]})", fontsize=11)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _lqg_figure(ch: str, data: dict[str, Any], path: Path) -> Path:
    t = data["t"]
    fig, (ax_step, ax_imp) = plt.subplots(1, 2, figsize=(11, 4), constrained_layout=True)
    for loop, resp in data.items():
        if loop == "t":
            continue
        label, color, ls = _LQG_STYLE[loop]
        ax_step.plot(t, _until_exit(resp["step"], _YLIM), color=color, ls=ls, lw=1.2, label=label)
        ax_imp.plot(t, _until_exit(resp["impulse"], _IMPULSE_YLIM), color=color, ls=ls, lw=1.2, label=label)
    ax_step.axhline(1.0, color="k", lw=0.6, ls=":")
    ax_step.axhspan(0.98, 1.02, color="C0", alpha=0.1, lw=0)
    ax_step.set_ylim(*_YLIM)
    ax_step.set_ylabel(f"{_TITLES[ch]} step response")
    ax_imp.set_ylabel(f"{_TITLES[ch]} impulse response")
    ax_imp.set_ylim(*_IMPULSE_YLIM)
    for ax in (ax_step, ax_imp):
        ax.set_xlabel("time [s]")
        ax.grid(True, alpha=0.3)
    ax_step.legend(loc="upper right", fontsize=7)
    fig.suptitle(f"{_TITLES[ch]}: LQG step and impulse responses (cf. paper {_PAPER_FIGS_LQG[ch]})", fontsize=11)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def yang_figures(responses: dict[str, Any], out_dir: Path) -> list[Path]:
    """Draw the P/PI/PID step figures and the LQG step and impulse figures, one per channel.

    Parameters
    ----------
    responses : dict
        ``{"pid": channel → variant → (t, y), "lqg": channel → {"t": t, loop → {"step": y,
        "impulse": y}}}`` as built by the reproduction.
    out_dir : Path
        Directory for the PNG files.

    Returns
    -------
    list of Path
        ``pid_step_<channel>.png`` and ``lqg_<channel>.png``.
    """
    out_dir = Path(out_dir)
    paths = [_pid_figure(ch, curves, out_dir / f"pid_step_{ch}.png") for ch, curves in responses["pid"].items()]
    paths += [_lqg_figure(ch, data, out_dir / f"lqg_{ch}.png") for ch, data in responses["lqg"].items()]
    return paths
