"""Figures of the Jin & Xian experiment in the paper's layout (Figs. 3-6) plus zooms."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from ..state import I_TILT, OMEGA
from .metrics import CHANNELS, tracking_errors

__all__ = ["experiment_figures"]

_LABELS = {"roll_deg": "roll [deg]", "pitch_deg": "pitch [deg]", "yaw_deg": "yaw [deg]", "alt_m": "altitude error [m]"}
_COLORS = {"adaptive_st": "C0", "hinf": "C3"}
_WIND = (70.0, 100.0)
_PUSHES = (120.0, 150.0)


def _events(ax) -> None:
    ax.axvspan(*_WIND, color="C2", alpha=0.08, lw=0)
    for t in _PUSHES:
        ax.axvline(t, color="0.4", lw=0.8, ls=":")


def _attitude_altitude(result, name: str, path: Path) -> Path:
    meas = tracking_errors(result, "meas")
    true = tracking_errors(result, "true")
    fig, axes = plt.subplots(4, 1, sharex=True, figsize=(10, 8), constrained_layout=True)
    for i, (ax, ch) in enumerate(zip(axes, CHANNELS, strict=True)):
        ax.plot(result.t_s, meas[:, i], color="0.6", lw=0.5, label="measured (as in the paper)")
        ax.plot(result.t_s, true[:, i], color=_COLORS.get(name, "C0"), lw=1.0, label="true")
        ax.set_ylabel(_LABELS[ch])
        ax.grid(True, alpha=0.3)
        _events(ax)
    axes[0].legend(loc="upper right", fontsize=8, ncol=2)
    axes[-1].set_xlabel("time [s]  (shaded: fan 70-100 s; dotted: pushes)")
    fig.suptitle(f"{name}: attitude and altitude errors (paper Figs. 3-4)", fontsize=11)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _estimates(result, path: Path) -> Path:
    names = result.signal_names
    b = result.signals[:, names.index("b_hat_N_per_kradps2")]
    r = result.signals[:, names.index("r_hat_Nm_per_kradps2")]
    fig, axes = plt.subplots(2, 1, sharex=True, figsize=(10, 5), constrained_layout=True)
    axes[0].plot(result.t_s, b, color="C0", label="b_hat")
    axes[0].axhline(0.82, color="k", ls="--", lw=0.8, label="true b = 0.82")
    axes[0].set_ylabel("b_hat [N/(krad/s)²]")
    axes[1].plot(result.t_s, r * 1e3, color="C1", label="r_hat")
    axes[1].axhline(3.0, color="k", ls="--", lw=0.8, label="true r = 0.003")
    axes[1].set_ylabel("r_hat [1e-3 N m/(krad/s)²]")
    for ax in axes:
        ax.grid(True, alpha=0.3)
        ax.legend(loc="lower right", fontsize=8)
        _events(ax)
    axes[-1].set_xlabel("time [s]")
    fig.suptitle("adaptive_st: parameter estimates (paper Fig. 5)", fontsize=11)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _actuators(results, path: Path) -> Path:
    fig, axes = plt.subplots(len(results), 2, figsize=(12, 3.2 * len(results)), constrained_layout=True, squeeze=False)
    for row, (name, r) in enumerate(results.items()):
        for i in range(3):
            axes[row, 0].plot(r.t_s, r.state[:, OMEGA][:, i] / 1e3, lw=0.7, label=f"rotor {i + 1}")
        axes[row, 0].set_ylabel(f"{name}\nrotor speed [krad/s]")
        axes[row, 0].legend(loc="upper right", fontsize=7, ncol=3)
        axes[row, 1].plot(r.t_s, np.degrees(r.state[:, I_TILT]), color="C3", lw=0.7)
        axes[row, 1].set_ylabel("tail tilt [deg]")
        for ax in axes[row]:
            ax.grid(True, alpha=0.3)
            _events(ax)
    for ax in axes[-1]:
        ax.set_xlabel("time [s]")
    fig.suptitle("rotor speeds and tail tilt (paper Fig. 6)", fontsize=11)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _zoom(results, t0: float, t1: float, title: str, path: Path) -> Path:
    fig, axes = plt.subplots(4, 1, sharex=True, figsize=(9, 8), constrained_layout=True)
    for name, r in results.items():
        err = tracking_errors(r, "true")
        mask = (r.t_s >= t0) & (r.t_s <= t1)
        for i, ax in enumerate(axes):
            ax.plot(r.t_s[mask], err[mask, i], color=_COLORS.get(name, None), lw=1.0, label=name)
    for ax, ch in zip(axes, CHANNELS, strict=True):
        ax.set_ylabel(_LABELS[ch])
        ax.grid(True, alpha=0.3)
        _events(ax)
        ax.set_xlim(t0, t1)
    axes[0].legend(loc="upper right", fontsize=8)
    axes[-1].set_xlabel("time [s]")
    fig.suptitle(f"{title}: true errors", fontsize=11)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def experiment_figures(results: dict, out_dir: str | Path) -> list[Path]:
    """Write the experiment figures for ``results`` (controller name -> SimResult)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = [_attitude_altitude(r, name, out / f"fig_attitude_altitude_{name}.png") for name, r in results.items()]
    if "adaptive_st" in results:
        paths.append(_estimates(results["adaptive_st"], out / "fig_estimates.png"))
    paths.append(_actuators(results, out / "fig_actuators.png"))
    paths.append(_zoom(results, 65.0, 105.0, "fan wind 70-100 s", out / "fig_zoom_wind.png"))
    paths.append(_zoom(results, 118.0, 135.0, "push at 120 s", out / "fig_zoom_push1.png"))
    paths.append(_zoom(results, 148.0, 165.0, "push at 150 s", out / "fig_zoom_push2.png"))
    return paths
