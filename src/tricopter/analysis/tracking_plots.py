"""Figures of the tracking suite: per case, the paths (3-D and from above: reference, truth of
every kind, the estimate of the best), the position error of every kind, and the best kind's
attitude and actuators; and an overview of every case's RMS error against its goal."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

__all__ = ["tracking_figures"]

_COLORS = {"adaptive_st": "C0", "cascaded_pid": "C1", "hinf": "C3", "lqg": "C2", "pid": "C4"}


def _best(by_kind: dict) -> str:
    """The kind with the smallest RMS among those that completed (else the first)."""
    done = {k: m["rms_pos_m"] for k, m in by_kind.items() if m["termination_reason"] == "completed" and m["rms_pos_m"]}
    return min(done, key=done.get) if done else next(iter(by_kind))


def _case_figure(case: str, by_kind: dict, traces: dict, path: Path) -> Path:
    best = _best(by_kind)
    fig = plt.figure(figsize=(15, 9), constrained_layout=True)
    grid = fig.add_gridspec(3, 3)
    ax3 = fig.add_subplot(grid[0:2, 0], projection="3d")
    top = fig.add_subplot(grid[0:2, 1])
    err = fig.add_subplot(grid[0, 2])
    att = fig.add_subplot(grid[1, 2])
    act = fig.add_subplot(grid[2, 2])
    tilt = fig.add_subplot(grid[2, 0:2])
    ref = traces[case, best]["trace"]
    for ax in (ax3, top):
        p = ref["p_ref"]
        args = (p[:, 0], p[:, 1], p[:, 2]) if ax is ax3 else (p[:, 0], p[:, 1])
        ax.plot(*args, color="k", lw=1.2, ls="--", label="reference")
    for kind, m in by_kind.items():
        tr = traces[case, kind]["trace"]
        color = _COLORS.get(kind, "0.5")
        bad = m["termination_reason"] != "completed"
        label = f"{kind} (true){' — ' + m['termination_reason'] if bad else ''}"
        p = tr["p_true"]
        ax3.plot(p[:, 0], p[:, 1], p[:, 2], color=color, lw=0.9, label=label)
        top.plot(p[:, 0], p[:, 1], color=color, lw=0.9, label=label)
        err.semilogy(tr["t_s"], np.maximum(tr["error_m"], 1e-4), color=color, lw=0.8, label=kind)
    pe = ref["p_est"]
    ax3.plot(pe[:, 0], pe[:, 1], pe[:, 2], color=_COLORS.get(best, "0.5"), lw=0.6, ls=":", label=f"{best} (estimate)")
    top.plot(pe[:, 0], pe[:, 1], color=_COLORS.get(best, "0.5"), lw=0.6, ls=":", label=f"{best} (estimate)")
    # keep the view on the reference: a diverged kind must not shrink it to a dot
    p = ref["p_ref"]
    span = max(float(np.ptp(p[:, 0])), float(np.ptp(p[:, 1])), 1.0)
    c = 0.5 * (p.max(axis=0) + p.min(axis=0))
    for ax in (ax3, top):
        ax.set_xlim(c[0] - 0.75 * span, c[0] + 0.75 * span)
        ax.set_ylim(c[1] - 0.75 * span, c[1] + 0.75 * span)
    ax3.set_zlim(0.0, max(2.5, float(p[:, 2].max()) + 0.5))
    ax3.set_xlabel("x [m]")
    ax3.set_ylabel("y [m]")
    ax3.set_title("3-D path (vertical axis: z [m])")
    top.set_aspect("equal", adjustable="box")
    top.set_xlabel("x [m]")
    top.set_ylabel("y [m]")
    top.set_title("from above")
    top.grid(True, alpha=0.3)
    top.legend(fontsize=7, loc="upper right")
    from_s = traces[case, best]["from_s"]
    err.axvline(from_s, color="0.4", lw=0.8, ls=":")
    err.set_ylabel("|p - p_ref| [m] (true)")
    err.set_title(f"position error (measured from {from_s:g} s)")
    err.grid(True, which="both", alpha=0.3)
    err.legend(fontsize=7, ncol=2)
    t = ref["t_s"]
    for i, (name, color) in enumerate((("roll", "C0"), ("pitch", "C1"), ("yaw", "C2"))):
        att.plot(t, ref["euler_deg"][:, i], color=color, lw=0.9, label=name)
        att.plot(t, np.degrees(np.unwrap(np.radians(ref["ref_deg"][:, i]))) if name == "yaw" else ref["ref_deg"][:, i],
                 color=color, lw=0.7, ls="--")  # fmt: skip
    att.set_ylabel("[deg]")
    att.set_title(f"attitude of {best} (dashed: set points of the position loop)")
    att.legend(fontsize=7, ncol=3)
    att.grid(True, alpha=0.3)
    for i in range(3):
        act.plot(t, ref["omega_radps"][:, i], lw=0.8, label=f"rotor {i + 1}")
    act.set_ylabel("rotor speed [rad/s]")
    act.set_xlabel("t [s]")
    act.set_title(f"actuators of {best}")
    act2 = act.twinx()
    act2.plot(t, ref["tilt_deg"], color="k", lw=0.8, label="tail tilt")
    act2.set_ylabel("tail tilt [deg]")
    act.legend(fontsize=7, loc="upper left", ncol=3)
    act2.legend(fontsize=7, loc="upper right")
    act.grid(True, alpha=0.3)
    for kind in by_kind:
        tr = traces[case, kind]["trace"]
        tilt.plot(tr["t_s"], tr["body_tilt_deg"], color=_COLORS.get(kind, "0.5"), lw=0.8, label=kind)
    tilt.set_ylabel("body tilt from vertical [deg]")
    tilt.set_xlabel("t [s]")
    tilt.grid(True, alpha=0.3)
    tilt.legend(fontsize=7, ncol=5)
    fig.suptitle(f"tracking: {case} (best: {best}, RMS {100 * by_kind[best]['rms_pos_m']:.2f} cm)")
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _overview(metrics: dict, goals: dict, path: Path) -> Path:
    cases = list(metrics)
    kinds = sorted({k for c in metrics.values() for k in c})
    fig, ax = plt.subplots(figsize=(12, 5), constrained_layout=True)
    width = 0.8 / len(kinds)
    for j, kind in enumerate(kinds):
        vals = []
        for case in cases:
            m = metrics[case].get(kind)
            ok = m is not None and m["termination_reason"] == "completed" and m["rms_pos_m"] is not None
            vals.append(m["rms_pos_m"] if ok else np.nan)
        x = np.arange(len(cases)) + (j - (len(kinds) - 1) / 2) * width
        ax.bar(x, vals, width, color=_COLORS.get(kind, "0.5"), label=kind)
        for xi, case in zip(x, cases, strict=True):
            m = metrics[case].get(kind)
            if m is not None and m["termination_reason"] != "completed":
                ax.text(xi, 1.2e-3, "×", ha="center", va="bottom", color=_COLORS.get(kind, "0.5"), fontsize=12)
    for i, case in enumerate(cases):
        goal = goals.get(case, {}).get("rms_pos_m")
        if goal:
            ax.hlines(goal, i - 0.45, i + 0.45, color="k", lw=1.5, ls="--")
    ax.set_yscale("log")
    ax.set_ylim(1e-3, None)
    ax.set_xticks(range(len(cases)), cases)
    ax.set_ylabel("RMS position error [m] (true)")
    ax.set_title("tracking suite: RMS error per case and inner kind (dashed: goal; ×: did not complete)")
    ax.grid(True, axis="y", which="both", alpha=0.3)
    ax.legend(ncol=len(kinds), fontsize=8)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def tracking_figures(metrics: dict, traces: dict, out_dir: Path, goals: dict | None = None) -> list[Path]:
    """``overview.png`` and ``CASE.png`` for every case under ``out_dir``; ``goals`` (``{case:
    {metric: upper bound}}``, the suite's) are drawn as dashed lines on the overview."""
    out = Path(out_dir)
    paths = [_overview(metrics, goals or {}, out / "overview.png")]
    for case, by_kind in metrics.items():
        paths.append(_case_figure(case, by_kind, traces, out / f"{case}.png"))
    return paths
