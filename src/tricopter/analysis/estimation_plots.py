"""The estimation figure: each error component over time with the estimator's ±3σ band."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .estimation import ESTIMATE_BLOCKS, estimation_errors
from .figure import decorate, plt

__all__ = ["plot_estimation"]

_SCALE = {"p": (1e3, "mm"), "v": (1e3, "mm/s"), "theta": (np.degrees(1.0), "deg")}


def plot_estimation(result, path: Path | None = None, xlim: tuple[float, float] | None = None):
    """Truth minus estimate of position, velocity and attitude (rows) per axis (columns), with the
    filter's ±3σ band where it has a covariance."""
    fig, axes = plt.subplots(3, 3, sharex=True, figsize=(11, 7), constrained_layout=True)
    t = result.t_s
    settled = t >= t[0] + 0.1 * (t[-1] - t[0]) if t.size else t.astype(bool)
    for row, (block, (err, sigma)) in enumerate(estimation_errors(result).items()):
        scale, unit = _SCALE[block]
        name = ESTIMATE_BLOCKS[block][0]
        for col, axis in enumerate("xyz"):
            ax = axes[row, col]
            if np.any(np.isfinite(sigma[:, col])):
                band = 3.0 * sigma[:, col] * scale
                ax.fill_between(t, -band, band, color="C1", alpha=0.25, lw=0, label="±3σ")
            ax.plot(t, err[:, col] * scale, color="C0", lw=0.8, label="truth − estimate")
            ax.axhline(0.0, color="k", lw=0.5)
            # the scale of the settled 90 %: the start's transient may leave the axes
            seen = np.concatenate([np.abs(err[settled, col]), 3.0 * sigma[settled, col]]) * scale
            seen = seen[np.isfinite(seen)]
            if seen.size and seen.max() > 0.0:
                lim = 1.3 * seen.max()
                ax.set_ylim(-lim, lim)
                if np.nanmax(np.abs(err[:, col]) * scale) > lim:
                    ax.text(0.01, 0.92, "start clipped", transform=ax.transAxes, fontsize=7, color="0.4")
            ax.set_ylabel(f"{name} {axis} [{unit}]" if block != "theta" else f"δθ {axis} [{unit}]")
    axes[0, 0].legend(loc="upper right", fontsize=8)
    for ax in axes[-1]:
        ax.set_xlabel("time [s]")
    return decorate(fig, list(axes.ravel()), result, "Estimation error", xlim, path)
