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


def plot_heldout(ident: Identification, path: Path) -> Path:
    """The held-out segments that move each axis most: the log, the identified model and the
    start vehicle's model, each flown from the segment's logged start."""
    h = ident.heldout
    rows = (0, 1, 2, 5)  # roll, pitch, yaw rate, vertical specific force
    per_row = 3
    fig, axes = plt.subplots(len(rows), per_row, figsize=(13, 10), squeeze=False)
    seg = h["segment"]
    for r, c in enumerate(rows):
        spread = [np.std(h["measured"][seg == j, c]) for j in range(int(seg.max()) + 1)] if seg.size else []
        chosen = sorted(np.argsort(spread)[::-1][:per_row]) if spread else []
        for col in range(per_row):
            ax = axes[r, col]
            if col >= len(chosen):
                ax.set_visible(False)
                continue
            sel = np.flatnonzero(seg == chosen[col])[1:]  # its first sample is the step into it, not yet restarted
            t = h["t_s"][sel]
            ax.plot(t, h["measured"][sel, c] * _SCALE[c], color="0.55", lw=0.8, label="logged")
            ax.plot(t, h["start"][sel, c] * _SCALE[c], color="C3", lw=0.9, ls="--", label=f"{ident.start.name} (start)")
            ax.plot(t, h["simulated"][sel, c] * _SCALE[c], color="C0", lw=1.1, label="identified")
            ax.grid(alpha=0.3)
            ax.tick_params(labelsize=7)
            if col == 0:
                ax.set_ylabel(_LABELS[c], fontsize=8)
            if r == len(rows) - 1:
                ax.set_xlabel("time [s]", fontsize=8)
        name = CHANNELS[c]
        axes[r, 0].set_title(
            f"held-out VAF {ident.vaf_heldout_pct[name]:.1f} % (start {ident.vaf_heldout_start_pct[name]:.1f} %)",
            fontsize=8,
            loc="left",
        )
    axes[0, 0].legend(loc="lower left", fontsize=7)
    fig.suptitle(
        f"Held-out segments (never fitted) that move each axis most: the log, the identified model and "
        f"{ident.start.name}'s, each flown from the segment's logged start",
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
