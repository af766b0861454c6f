"""The whole Yang, Cui & Yu (2013) reproduction: :func:`run_reproduction`.

It runs the PID and LQG studies and writes ``metrics.json``, ``metrics.md`` and the figures
(drawn by :mod:`tricopter.analysis.yang_plots`).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import control
import numpy as np

from ...control.loop_metrics import step_and_impulse
from ...params import VehicleParams, load_vehicle
from .models import channel_plants
from .report import _metrics_dict, metrics_markdown
from .studies import LqgChannel, PidLoop, lqg_study, pid_study

__all__ = ["run_reproduction"]


def _responses(pid: dict[str, dict[str, PidLoop]], lqg: dict[str, LqgChannel]) -> dict[str, Any]:
    """Time responses for the figures (long windows for the unit gains, short for the tuned loops)."""
    t_unit = np.linspace(0.0, 100.0, 20001)
    t_fast = np.linspace(0.0, 5.0, 2001)
    t_lqg = np.linspace(0.0, 10.0, 4001)
    data: dict[str, Any] = {"pid": {}, "lqg": {}}
    for ch, d in pid.items():
        data["pid"][ch] = {
            v: (t, control.step_response(loop.closed_loop, timepts=t).outputs)
            for v, loop in d.items()
            for t in [t_fast if v == "PID_tuned" else t_unit]
        }
    for ch, r in lqg.items():
        data["lqg"][ch] = {}
        for loop, sys in r.loops.items():
            step, impulse = step_and_impulse(sys, t_lqg)
            data["lqg"][ch][loop] = {"step": step, "impulse": impulse}
        data["lqg"][ch]["t"] = t_lqg
    return data


def run_reproduction(out_dir: str | Path, params: VehicleParams | None = None, figures: bool = True) -> dict[str, Any]:
    """Run the whole reproduction and write ``metrics.json``, ``metrics.md`` and the figures.

    Parameters
    ----------
    out_dir : str or Path
        Output directory (created).
    params : VehicleParams, optional
        The vehicle; the ``yang2013`` preset when omitted (the studies use K = 0).
    figures : bool
        Also draw the figures (P/PI/PID steps per channel; LQG step and impulse per channel).

    Returns
    -------
    dict
        The ``metrics.json`` content: ``pid`` → channel → variant → metrics, ``lqg`` → channel →
        loop → metrics, ``compensators`` → channel → ``printed``/``recovered``/``redesign``,
        ``lqg_weights`` and ``figures`` (file names).
    """
    params = load_vehicle("yang2013") if params is None else params
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    pid = pid_study(params)
    lqg = lqg_study(params)
    metrics = _metrics_dict(pid, lqg)
    metrics["figures"] = []
    if figures:
        from ...analysis.yang_plots import yang_figures

        paths = yang_figures(_responses(pid, lqg), out)
        metrics["figures"] = [p.name for p in paths]
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2, allow_nan=False), encoding="utf-8")
    (out / "metrics.md").write_text(metrics_markdown(metrics, channel_plants(params, K=0.0)), encoding="utf-8")
    return metrics
