"""What a sweep found: its rows gathered from the chunks, success, percentiles and ``summary.md``."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from ..sim.online_metrics import metric_columns
from .spec import SweepSpec
from .store import Chunk, read_chunk

__all__ = ["collect_rows", "summarize", "summary_markdown", "with_success"]

PERCENTILES = (5, 50, 95)


def collect_rows(out: Path, spec: SweepSpec, finished: dict[str, list[Chunk]], fingerprint: str) -> pd.DataFrame:
    """The rows of ``spec``'s runs (below ``n_runs``) from the checked chunks ``finished``, ordered
    by controller (as in the file) and run."""
    frames = []
    for kind in spec.controllers:
        for chunk in finished.get(kind, []):
            if chunk.start >= spec.n_runs:
                continue
            df, why = read_chunk(chunk.path(out), chunk, spec, fingerprint)
            if df is None:  # the lock keeps other processes out: only a failing disk gets here
                raise OSError(f"{chunk.path(out)} {why}")
            frames.append(df[df["run"] < spec.n_runs])
    if not frames:
        return pd.DataFrame()
    return pd.concat(frames, ignore_index=True)


def with_success(rows: pd.DataFrame, spec: SweepSpec) -> pd.DataFrame:
    """``rows`` with a ``success`` column: completed and within every bound of the file."""
    if rows.empty:
        return rows
    ok = rows["termination"] == "completed"
    for col, bound in spec.success.items():
        ok &= rows[col].fillna(np.inf) <= bound
    return rows.assign(success=ok)


def summarize(rows: pd.DataFrame, spec: SweepSpec) -> dict[str, Any]:
    """Success rate, termination counts and percentiles of every metric, per controller."""
    out: dict[str, Any] = {
        "source": spec.source,
        "n_runs": spec.n_runs,
        "seed": spec.seed,
        "uncertain": {
            u.name: {k: v for k, v in vars(u).items() if k != "name" and not _isnan(v)} for u in spec.uncertain
        },
        "success_bounds": spec.success,
        "controllers": {},
    }
    cols = metric_columns(spec.metrics)
    for kind in spec.controllers:
        sub = rows[rows["controller"] == kind] if len(rows) else rows
        if sub.empty:
            continue
        per: dict[str, Any] = {
            "runs": len(sub),
            "success_rate": float(sub["success"].mean()),
            "terminations": {str(k): int(v) for k, v in sub["termination"].value_counts().items()},
            "metrics": {},
        }
        for col in cols:
            vals = sub[col].to_numpy(dtype=float)
            vals = vals[np.isfinite(vals)]
            entry: dict[str, Any] = {"n": int(vals.size)}
            if vals.size:
                for q in PERCENTILES:
                    entry[f"p{q}"] = float(np.percentile(vals, q))
                entry["max"] = float(vals.max())
            per["metrics"][col] = entry
        out["controllers"][kind] = per
    return out


def _isnan(v: Any) -> bool:
    return isinstance(v, float) and math.isnan(v)


def summary_markdown(summary: dict[str, Any], spec: SweepSpec) -> str:
    """``summary.md``: success rates and the percentiles of the success metrics."""
    lines = [f"# Sweep {Path(spec.source).name}", ""]
    lines.append(
        f"{summary['runs_done']} of {summary['runs_total']} runs done"
        + ("" if summary["complete"] else " (incomplete: run the same command again to resume)")
    )
    lines += ["", "Uncertain factors (on the true vehicle, sensors and disturbances):", ""]
    for name, d in summary["uncertain"].items():
        lines.append(
            f"- `{name}`: " + ", ".join(f"{k} {v:g}" if isinstance(v, float) else f"{k} {v}" for k, v in d.items())
        )
    lines += ["", "| controller | runs | success | terminations |", "|---|---|---|---|"]
    for kind, per in summary["controllers"].items():
        terms = ", ".join(f"{k} {v}" for k, v in per["terminations"].items())
        lines.append(f"| {kind} | {per['runs']} | {100 * per['success_rate']:.1f} % | {terms} |")
    shown = list(spec.plot_metrics)
    for col in spec.success:
        if col not in shown:
            shown.append(col)
    lines += ["", "Percentiles (p5 / p50 / p95 / max):", ""]
    header = "| metric | bound | " + " | ".join(summary["controllers"]) + " |"
    lines += [header, "|---|---|" + "---|" * len(summary["controllers"])]
    for col in shown:
        cells = []
        for per in summary["controllers"].values():
            e = per["metrics"].get(col, {})
            cells.append(" / ".join(f"{e[k]:.3g}" for k in ("p5", "p50", "p95", "max")) if "p50" in e else "-")
        bound = spec.success.get(col)
        lines.append(f"| `{col}` | {'' if bound is None else f'{bound:g}'} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"
