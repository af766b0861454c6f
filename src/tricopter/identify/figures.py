"""The figures of an identification: the held-out flight against the model, the residuals and the
correlations, the estimates with their intervals."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..analysis.figure import finish, plt
from .fit import CHANNELS, Identification

__all__ = ["plot_estimates", "plot_heldout", "plot_residuals"]

_LABELS = (
    "roll rate [deg/s]",
    "pitch rate [deg/s]",
    "yaw rate [deg/s]",
    "specific force x [m/s²]",
    "specific force y [m/s²]",
    "specific force z [m/s²]",
)
_SCALE = (math.degrees(1.0),) * 3 + (1.0,) * 3


def _with_gaps(t: np.ndarray, seg: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``t, y`` with a NaN between segments, so that a line does not join them."""
    cut = np.flatnonzero(np.diff(seg) != 0) + 1
    return np.insert(t, cut, np.nan), np.insert(y, cut, np.nan)


def plot_heldout(ident: Identification, path: Path) -> Path:
    """The held-out segments: logged against the model flown from each segment's logged start."""
    h = ident.heldout
    fig, axes = plt.subplots(6, 1, figsize=(11, 11), sharex=True)
    for i, ax in enumerate(axes):
        t, m = _with_gaps(h["t_s"], h["segment"], h["measured"][:, i] * _SCALE[i])
        _, y = _with_gaps(h["t_s"], h["segment"], h["simulated"][:, i] * _SCALE[i])
        ax.plot(t, m, color="0.55", lw=0.7, label="logged")
        ax.plot(t, y, color="C0", lw=1.0, label="identified model")
        ax.set_ylabel(_LABELS[i], fontsize=8)
        ax.set_title(f"VAF {ident.vaf_heldout_pct[CHANNELS[i]]:.1f} %", fontsize=8, loc="right")
        ax.grid(alpha=0.3)
    axes[0].legend(loc="upper left", fontsize=8, ncol=2)
    axes[-1].set_xlabel("time [s] (held-out segments only)")
    fig.suptitle(
        f"Held-out segments ({ident.n_heldout_segments} × {ident.segment_s:g} s, never fitted): the log and the "
        "identified "
        "model, each segment flown from its logged start",
        fontsize=10,
    )
    fig.tight_layout()
    return finish(fig, path)


def plot_residuals(ident: Identification, path: Path) -> Path:
    """Residual distributions on the held-out segments, and the estimates' correlations."""
    h = ident.heldout
    fig = plt.figure(figsize=(12, 6))
    grid = fig.add_gridspec(2, 5)
    for i in range(6):
        ax = fig.add_subplot(grid[i // 3, i % 3])
        r = (h["measured"][:, i] - h["simulated"][:, i]) * _SCALE[i]
        r = r[np.isfinite(r)]
        ax.hist(r, bins=60, color="C0", alpha=0.8)
        ax.set_title(f"{_LABELS[i]}\nRMS {np.sqrt(np.mean(r**2)) if r.size else float('nan'):.3g}", fontsize=8)
        ax.tick_params(labelsize=7)
    ax = fig.add_subplot(grid[:, 3:])
    names = [e.name for e in ident.estimates if e.determined]
    c = ident.correlation
    im = ax.imshow(c, vmin=-1, vmax=1, cmap="RdBu_r")
    ax.set_xticks(range(len(names)), names, rotation=60, fontsize=8)
    ax.set_yticks(range(len(names)), names, fontsize=8)
    for i in range(len(names)):
        for j in range(len(names)):
            ax.text(j, i, f"{c[i, j]:.2f}", ha="center", va="center", fontsize=6)
    fig.colorbar(im, ax=ax, shrink=0.8, label="correlation of the estimates")
    fig.suptitle(
        "Residuals on the held-out segments (logged − model) and how the estimates are correlated", fontsize=10
    )
    fig.tight_layout()
    return finish(fig, path)


def plot_estimates(ident: Identification, path: Path) -> Path:
    """Each estimate relative to the starting vehicle's value, with its 2-sigma interval."""
    fig, ax = plt.subplots(figsize=(9, 4.5))
    for i, e in enumerate(ident.estimates):
        ratio = e.value / e.start if e.start else float("nan")
        if e.determined:
            ax.errorbar(i, ratio, yerr=2.0 * e.sigma / e.start if e.start else 0.0, fmt="o", color="C0", capsize=4)
        else:
            ax.plot(i, ratio, "o", mfc="none", color="0.5")
            ax.annotate(
                "not determined",
                (i, ratio),
                textcoords="offset points",
                xytext=(0, 8),
                ha="center",
                fontsize=7,
                color="0.4",
            )
    ax.axhline(1.0, color="k", lw=0.8, ls="--")
    ax.set_xticks(range(len(ident.estimates)), [e.name for e in ident.estimates], rotation=30, fontsize=8)
    ax.set_ylabel(f"estimate / {ident.start.name}'s value")
    ax.grid(alpha=0.3)
    ax.set_title("The estimates with their 2σ intervals, relative to the starting vehicle", fontsize=10)
    fig.tight_layout()
    return finish(fig, path)
