"""Figures of a sweep: metric distributions per controller and the failure region over factors."""

from __future__ import annotations

import itertools
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

__all__ = ["save_sweep_figures"]

_COLORS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple")


def _metric_figure(rows: pd.DataFrame, spec, path: Path) -> Path:
    cols = list(spec.plot_metrics)
    n = len(cols)
    ncols = min(3, n)
    nrows = (n + ncols - 1) // ncols
    fig, axes = plt.subplots(nrows, ncols, figsize=(4.8 * ncols, 3.4 * nrows), squeeze=False)
    for ax, col in zip(axes.flat, cols, strict=False):
        data = [rows.loc[rows["controller"] == k, col].to_numpy(dtype=float) for k in spec.controllers]
        finite = np.concatenate([d[np.isfinite(d)] for d in data]) if data else np.array([])
        if finite.size == 0:
            ax.text(0.5, 0.5, "no finite values", ha="center", transform=ax.transAxes)
        else:
            bins = np.histogram_bin_edges(finite, bins=30)
            for i, (kind, d) in enumerate(zip(spec.controllers, data, strict=True)):
                d = d[np.isfinite(d)]
                ax.hist(d, bins=bins, alpha=0.55, color=_COLORS[i % len(_COLORS)], label=f"{kind} (n={d.size})")
        bound = spec.success.get(col)
        if bound is not None:
            ax.axvline(bound, color="k", ls="--", lw=1.0, label=f"bound {bound:g}")
        ax.set_title(col, fontsize=9)
        ax.set_ylabel("runs")
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7)
    for ax in list(axes.flat)[n:]:
        ax.set_visible(False)
    fig.suptitle(f"Metric distributions ({len(rows)} runs; NaN = no samples or never recovered)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _failure_figure(rows: pd.DataFrame, spec, kind: str, path: Path) -> Path | None:
    factors = [f"f_{u.name}" for u in spec.uncertain]
    sub = rows[rows["controller"] == kind]
    if sub.empty or not factors:
        return None
    pairs = list(itertools.combinations(factors, 2)) or [(factors[0], factors[0])]
    ncols = min(4, len(pairs))
    nrows = (len(pairs) + ncols - 1) // ncols
    fig, axes = plt.subplots(nrows, ncols, figsize=(3.8 * ncols, 3.4 * nrows), squeeze=False)
    ok = sub["success"].to_numpy(dtype=bool)
    for ax, (a, b) in zip(axes.flat, pairs, strict=False):
        xa, xb = sub[a].to_numpy(dtype=float), sub[b].to_numpy(dtype=float)
        ax.scatter(xa[ok], xb[ok], s=6, color="tab:green", alpha=0.5, label=f"success ({ok.sum()})")
        ax.scatter(xa[~ok], xb[~ok], s=12, color="tab:red", marker="x", label=f"failure ({(~ok).sum()})")
        ax.set_xlabel(a[2:] + " factor")
        ax.set_ylabel(b[2:] + " factor")
    for ax in list(axes.flat)[len(pairs) :]:
        ax.set_visible(False)
    axes.flat[0].legend(fontsize=7)
    fig.suptitle(f"{kind}: success and failure over pairs of sampled factors", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def figure_names(controllers) -> list[str]:
    """The names of the figures :func:`save_sweep_figures` may write."""
    return ["metrics.png", *(f"failure_{kind}.png" for kind in controllers)]


def save_sweep_figures(rows: pd.DataFrame, spec, out_dir: str | Path) -> list[Path]:
    """Write ``metrics.png`` and ``failure_<controller>.png`` into ``out_dir``."""
    out = Path(out_dir)
    metrics_name, *failure_names = figure_names(spec.controllers)
    paths = [_metric_figure(rows, spec, out / metrics_name)]
    for kind, name in zip(spec.controllers, failure_names, strict=True):
        p = _failure_figure(rows, spec, kind, out / name)
        if p is not None:
            paths.append(p)
    return paths
