"""The standard figures of a run: attitude, altitude, actuators, disturbances, and the estimation
and SITL figures where the run has them."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..references.setpoint import REF_POS
from ..sensors.suite import MEAS_EULER, MEAS_P_W, MEAS_V_W
from ..state import EXT_FORCE_B, EXT_TORQUE_B, EXT_WIND_W, I_P_Z, I_TILT, I_V_Z, OMEGA, U_OMEGA, U_TILT
from ..state import N_ROTORS as _N
from .figure import REF, TRUE, decorate, plt, seen

__all__ = ["plot_actuators", "plot_altitude", "plot_attitude", "plot_disturbances", "save_figures"]


def plot_attitude(result, path: Path | None = None, xlim: tuple[float, float] | None = None):
    """Roll, pitch and yaw (deg): true, measured (or estimated) and reference."""
    fig, axes = plt.subplots(3, 1, sharex=True, figsize=(9, 7), constrained_layout=True)
    t = result.t_s
    true = np.degrees(result.euler_rad)
    meas = np.degrees(result.measurement[:, MEAS_EULER])
    ref = np.degrees(result.reference[:, REF_POS][:, :3])
    for i, (ax, name) in enumerate(zip(axes, ("roll", "pitch", "yaw"), strict=True)):
        ax.plot(t, meas[:, i], **seen(result))
        ax.plot(t, true[:, i], **TRUE)
        ax.plot(t, ref[:, i], **REF)
        ax.set_ylabel(f"{name} [deg]")
    axes[0].legend(loc="upper right", fontsize=8, ncol=3)
    return decorate(fig, axes, result, "Attitude", xlim, path)


def plot_altitude(result, path: Path | None = None, xlim: tuple[float, float] | None = None):
    """Altitude (m) and vertical speed (m/s): true, measured and reference."""
    fig, axes = plt.subplots(2, 1, sharex=True, figsize=(9, 5), constrained_layout=True)
    t = result.t_s
    axes[0].plot(t, result.measurement[:, MEAS_P_W][:, 2], **seen(result))
    axes[0].plot(t, result.state[:, I_P_Z], **TRUE)
    axes[0].plot(t, result.reference[:, REF_POS][:, 3], **REF)
    axes[0].set_ylabel("altitude [m]")
    axes[1].plot(t, result.measurement[:, MEAS_V_W][:, 2], **seen(result))
    axes[1].plot(t, result.state[:, I_V_Z], **TRUE)
    axes[1].set_ylabel("vertical speed [m/s]")
    axes[0].legend(loc="lower right", fontsize=8, ncol=3)
    return decorate(fig, axes, result, "Altitude", xlim, path)


def plot_actuators(result, path: Path | None = None, xlim: tuple[float, float] | None = None):
    """Rotor speeds (krad/s) and tail tilt (deg): actuator state and command."""
    fig, axes = plt.subplots(2, 1, sharex=True, figsize=(9, 6), constrained_layout=True)
    t = result.t_s
    for i in range(_N):
        color = f"C{i}"
        axes[0].plot(t, result.command[:, U_OMEGA][:, i] / 1e3, color=color, lw=0.5, alpha=0.5)
        axes[0].plot(t, result.state[:, OMEGA][:, i] / 1e3, color=color, lw=1.2, label=f"rotor {i + 1}")
    axes[0].set_ylabel("rotor speed [krad/s]")
    axes[0].legend(loc="upper right", fontsize=8, ncol=3, title="thin: command", title_fontsize=7)
    axes[1].plot(t, np.degrees(result.command[:, U_TILT]), color="0.6", lw=0.6, label="command")
    axes[1].plot(t, np.degrees(result.state[:, I_TILT]), color="C3", lw=1.2, label="servo")
    axes[1].set_ylabel("tail tilt [deg]")
    axes[1].legend(loc="upper right", fontsize=8)
    return decorate(fig, axes, result, "Actuators", xlim, path)


def plot_disturbances(result, path: Path | None = None):
    """Disturbance torque (mN m), force (N) and wind (m/s) as applied."""
    fig, axes = plt.subplots(3, 1, sharex=True, figsize=(9, 6), constrained_layout=True)
    t = result.t_s
    for ax, sl, scale, label in (
        (axes[0], EXT_TORQUE_B, 1e3, "torque in B [mN m]"),
        (axes[1], EXT_FORCE_B, 1.0, "force in B [N]"),
        (axes[2], EXT_WIND_W, 1.0, "wind in W [m/s]"),
    ):
        for i, axis in enumerate("xyz"):
            ax.plot(t, result.external[:, sl][:, i] * scale, lw=0.8, label=axis)
        ax.set_ylabel(label)
        ax.legend(loc="upper right", fontsize=8, ncol=3)
    return decorate(fig, axes, result, "Disturbances", None, path)


def save_figures(result, out_dir: str | Path) -> list[Path]:
    """Write the standard figures of a run into ``out_dir``; returns their paths."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = [
        plot_attitude(result, out / "attitude.png"),
        plot_altitude(result, out / "altitude.png"),
        plot_actuators(result, out / "actuators.png"),
    ]
    if np.any(result.external != 0.0):
        paths.append(plot_disturbances(result, out / "disturbances.png"))
    from .estimation import has_estimate

    if has_estimate(result):
        from .estimation_plots import plot_estimation

        paths.append(plot_estimation(result, out / "estimation.png"))
    from .sitl_plots import is_sitl_flight, plot_sitl

    if is_sitl_flight(result):
        paths.append(plot_sitl(result, out / "sitl.png"))
    return paths
