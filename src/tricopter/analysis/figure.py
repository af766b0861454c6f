"""What every figure of a run shares: matplotlib without a screen, the line styles of truth,
measurement and reference, the title, the end-of-run marker, values too large to draw left out."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from .estimation import has_estimate

__all__ = ["MEAS", "REF", "SHOWN_MAX", "TRUE", "decorate", "finish", "plt", "seen"]

TRUE = {"color": "C0", "lw": 1.2, "label": "true"}
MEAS = {"color": "0.6", "lw": 0.6, "alpha": 0.8, "label": "measured"}


def seen(result) -> dict:
    """The style of what the controller saw: the measurement, or an estimator's estimate."""
    return {**MEAS, "label": "estimated"} if has_estimate(result) else MEAS


REF = {"color": "k", "lw": 1.0, "ls": "--", "label": "reference"}


def _title(fig, result, what: str) -> None:
    desc = result.scenario.get("description", "") if result.scenario else ""
    desc = desc if isinstance(desc, str) else ""
    end = "" if result.completed else f"  [stopped: {result.termination} at {result.t_end_s:.3f} s]"
    fig.suptitle(f"{what}{' — ' + desc if desc else ''}{end}", fontsize=10)


def _mark_end(axes, result) -> None:
    if not result.completed:
        for ax in axes:
            ax.axvline(result.t_end_s, color="r", lw=1.0, ls=":")


SHOWN_MAX = 1e12
"""Largest magnitude drawn: a diverging run ends with values no figure can scale to (1e300 and
more); beyond this they are left out of the line and said so on the axes."""


def _leave_out_the_unshowable(ax) -> None:
    hidden = False
    for line in ax.get_lines():
        y = np.asarray(line.get_ydata(), dtype=float)
        beyond = np.abs(y) > SHOWN_MAX  # inf too; NaN is not drawn anyway
        if beyond.any():
            line.set_ydata(np.where(beyond, np.nan, y))
            hidden = True
    if hidden:
        ax.relim()
        ax.autoscale_view()
        ax.text(0.01, 0.03, f"values beyond ±{SHOWN_MAX:g} not drawn", transform=ax.transAxes, fontsize=7, color="r")


def decorate(fig, axes, result, what: str, xlim, path: Path | None):
    """Grid, time axis, end-of-run marker and title shared by every figure; save or return."""
    for ax in axes:
        _leave_out_the_unshowable(ax)
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel("time [s]")
    if xlim:
        axes[-1].set_xlim(*xlim)
    _mark_end(axes, result)
    _title(fig, result, what)
    return finish(fig, path)


def finish(fig, path: Path | None):
    """Save ``fig`` to ``path`` and close it (its path), or return it when no path is given."""
    if path is None:
        return fig
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)
