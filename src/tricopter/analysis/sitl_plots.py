"""The figure of an ArduPilot SITL flight: the PWM ArduPilot sent, and where the vehicle went."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

__all__ = ["is_sitl_flight", "plot_sitl"]

_ROLES = ("front-right", "front-left", "rear")


def _channel_names(result) -> dict[int, str]:
    """Each driven channel's role, from the flight's ``[sitl]`` table (its defaults when the
    scenario recorded none): ``{channel: "4 rear"}``."""
    table = result.scenario.get("sitl") if isinstance(result.scenario, dict) else None
    table = table if isinstance(table, dict) else {}
    motors, servo = table.get("motor_channels", [1, 2, 4]), table.get("servo_channel", 7)
    if not (isinstance(motors, list) and len(motors) == 3 and all(isinstance(c, int) for c in motors)):
        motors = [1, 2, 4]
    names = {c: f"{c} {role}" for c, role in zip(motors, _ROLES, strict=True)}
    if isinstance(servo, int):
        names[servo] = f"{servo} tail servo"
    return names


def is_sitl_flight(result) -> bool:
    """Whether ``result`` was flown by ArduPilot through the bridge (it logs ``pwm*_us``)."""
    return "pwm1_us" in result.signal_names


def plot_sitl(result, path: Path) -> Path:
    """PWM of the driven channels, the TRUE position (north, east, height) over time and the path
    seen from above."""
    t = result.t_s
    fig = plt.figure(figsize=(14, 7), constrained_layout=True)
    grid = fig.add_gridspec(2, 2, width_ratios=[2, 1])
    ax_pwm = fig.add_subplot(grid[0, 0])
    ax_pos = fig.add_subplot(grid[1, 0], sharex=ax_pwm)
    ax_top = fig.add_subplot(grid[:, 1])
    names = _channel_names(result)
    for i in range(len(result.signal_names)):
        ch = i + 1
        pwm = result.signals[:, i]
        if np.count_nonzero(pwm > 0) > 0.5 * pwm.size:  # driven (ArduPilot starts every channel at 1000)
            ax_pwm.plot(t, pwm, lw=0.8, label=names.get(ch, f"{ch}"))
    ax_pwm.set_ylabel("PWM from ArduPilot [µs]")
    ax_pwm.legend(fontsize=8, ncol=4)
    ax_pwm.grid(True, alpha=0.3)
    x, y, z = result.state[:, 0], result.state[:, 1], result.state[:, 2]
    ax_pos.plot(t, y - y[0], label="north [m]")
    ax_pos.plot(t, x - x[0], label="east [m]")
    ax_pos.plot(t, z, label="height [m]")
    ax_pos.set_xlabel("physics time [s]")
    ax_pos.set_ylabel("TRUE position [m]")
    ax_pos.legend(fontsize=8)
    ax_pos.grid(True, alpha=0.3)
    ax_top.plot(x - x[0], y - y[0], lw=0.9)
    ax_top.plot([0.0], [0.0], "ko", label="home")
    ax_top.set_xlabel("east [m]")
    ax_top.set_ylabel("north [m]")
    ax_top.set_aspect("equal", adjustable="datalim")
    ax_top.set_title("from above")
    ax_top.legend(fontsize=8)
    ax_top.grid(True, alpha=0.3)
    fig.suptitle(f"ArduPilot SITL flight ({result.termination}, {t[-1]:.1f} s)")
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
