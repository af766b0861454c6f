"""Figures of a tuning study: the objective of every trial with the best so far and the held-out
value (``objective.png``), and each tunable's value per trial with the best marked (``gains.png``)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.ticker import ScalarFormatter

from .figure import plt

__all__ = ["tune_figures"]


def _objective(history: pd.DataFrame, best: int, held_out: float, path: Path) -> Path:
    fig, ax = plt.subplots(figsize=(9, 4.5), constrained_layout=True)
    t, j = history["trial"].to_numpy(), history["objective"].to_numpy(dtype=float)
    refused = history["refused"].astype(bool).to_numpy()
    ax.plot(t[~refused], j[~refused], "o", ms=4, color="C0", alpha=0.7, label="trial")
    if refused.any():
        ax.plot(t[refused], j[refused], "x", ms=5, color="C3", label="refused by the kind")
    ax.step(t, np.minimum.accumulate(j), where="post", color="k", lw=1.5, label="best so far")
    ax.axhline(held_out, color="C2", ls="--", lw=1.5, label=f"best, held-out draws ({held_out:.3g})")
    ax.plot([best], [j[t == best][0]], "*", ms=14, color="C1", label=f"best (trial {best})")
    ax.axhline(1.0, color="0.5", ls=":", lw=1.0)
    ax.set_yscale("log")
    ax.yaxis.set_major_formatter(ScalarFormatter())
    ax.yaxis.set_minor_formatter(ScalarFormatter())
    ax.set_xlabel("trial")
    ax.set_ylabel("objective (log; < 1: the quantile within its bound)")
    ax.set_title("tuning study: objective per trial")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _gains(history: pd.DataFrame, tunables, best: int, path: Path) -> Path:
    n = len(tunables)
    cols = min(3, n)
    rows = math.ceil(n / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 2.6 * rows), squeeze=False, constrained_layout=True)
    t = history["trial"].to_numpy()
    j = history["objective"].to_numpy(dtype=float)
    for ax, tun in zip(axes.ravel(), tunables, strict=False):
        v = history[f"p_{tun.name}"].to_numpy(dtype=float)
        sc = ax.scatter(t, v, c=np.log10(j), cmap="viridis_r", s=12)
        ax.plot([best], v[t == best], "*", ms=12, color="C1")
        ax.set_ylim(tun.low, tun.high)
        if tun.log:
            ax.set_yscale("log")
            ax.yaxis.set_major_formatter(ScalarFormatter())  # 0.6, 1, 2: factors read plainly
            ax.yaxis.set_minor_formatter(ScalarFormatter())
        ax.set_title(tun.name + (" (factor)" if tun.relative else ""), fontsize=9)
        ax.grid(True, alpha=0.3)
    for ax in axes.ravel()[n:]:
        ax.axis("off")
    fig.colorbar(sc, ax=axes, label="log10 objective", shrink=0.8)
    fig.suptitle("each tunable per trial (star: the best)", fontsize=10)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def tune_figures(history: pd.DataFrame, tunables, best: int, held_out: float, out_dir: Path) -> list[Path]:
    """``objective.png`` and ``gains.png`` of a study's ``history`` (``trials.parquet``) in ``out_dir``.

    Parameters
    ----------
    history : pandas.DataFrame
        ``trial``, ``objective``, ``refused`` and ``p_<tunable>`` columns.
    tunables : sequence of Tunable
    best : int
        The best trial's number.
    held_out : float
        Its objective on the held-out draws.
    out_dir : Path
    """
    out = Path(out_dir)
    return [
        _objective(history, best, held_out, out / "objective.png"),
        _gains(history, tunables, best, out / "gains.png"),
    ]
