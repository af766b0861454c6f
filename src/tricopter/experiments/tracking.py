"""The tracking suite: every case of ``scenarios/tracking/`` flown by every inner kind.

Each case is a scenario file (the jin2017 vehicle in free flight, flight sensors with mocap-grade
position unless the case says otherwise, the ESKF, noise on) whose ``[metrics] from_s`` is its
stated settling time; the suite flies it with each inner kind under the position loop (the
file's own ``[controller]`` replaced, its default gains, the same seed) and measures the TRUE
position against the trajectory (:mod:`tricopter.analysis.tracking`). A mission is measured until
its descent reaches the ground, plus its touchdown speed and final error. The goals are the
issue's, for the best kind; every kind is reported.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from ..analysis.tracking import position_errors, tilt_deg, tracking_position_metrics
from ..control.registry import CONTROLLER_KINDS
from ..errors import Interrupted, ScenarioError
from ..params import read_toml
from ..rotation import euler_from_quat
from ..sim.parallel import run_jobs
from ..sim.run import run_scenario
from ..sim.scenario import Scenario, scenario_from_table, with_controller, with_controller_file
from ..state import OMEGA, P_W, Q_WB, TILT

__all__ = [
    "CASES",
    "GOALS",
    "KINDS",
    "case_scenarios",
    "metrics_markdown",
    "run_suite",
    "suite_dir",
    "write_outputs",
]

CASES: tuple[str, ...] = (
    "hover_wind",
    "circle",
    "circle_wind",
    "figure_eight",
    "yaw_turn",
    "mission",
    "gnss_hover",
)
KINDS: tuple[str, ...] = ("adaptive_st", "cascaded_pid", "hinf", "lqg", "pid")
GOALS: dict[str, dict[str, float]] = {
    "hover_wind": {"rms_pos_m": 0.025, "max_pos_m": 0.08, "mean_offset_m": 0.01},
    "circle": {"rms_pos_m": 0.02},
    "circle_wind": {"rms_pos_m": 0.04},
    "figure_eight": {"rms_pos_m": 0.05},
    "yaw_turn": {"max_pos_m": 0.05},
    "mission": {"rms_pos_m": 0.05, "touchdown_speed_mps": 0.3, "final_error_m": 0.05},
    "gnss_hover": {},
}
"""Upper bounds per case (the issue's goals for the best kind); ``gnss_hover``: no divergence."""
_DECIMATE_HZ = 50.0


def suite_dir() -> Path:
    """``scenarios/tracking`` of the source tree."""
    return Path(__file__).resolve().parents[3] / "scenarios" / "tracking"


def case_scenarios(
    cases: tuple[str, ...] = CASES,
    kinds: tuple[str, ...] = KINDS,
    directory: Path | None = None,
    controller_files: dict[str, dict[str, Any]] | None = None,
) -> dict[tuple[str, str], Scenario]:
    """``{(case, kind): scenario}``, each case file flown by each kind (with its default gains, or
    those of ``controller_files[kind]``, :func:`~tricopter.sim.scenario.read_controller_file`).

    Raises
    ------
    tricopter.errors.ScenarioError
        A case file that is missing or invalid (its problems named), or that has no
        ``[trajectory]`` to measure the position against.
    """
    directory = suite_dir() if directory is None else Path(directory)
    out: dict[tuple[str, str], Scenario] = {}
    for case in cases:
        path = directory / f"{case}.toml"
        table = read_toml(path)
        for kind in kinds:
            files = controller_files or {}
            t = with_controller_file(table, files[kind]) if kind in files else with_controller(table, kind)
            out[case, kind] = scenario_from_table(t, base_dir=path.parent, source=str(path))
            if out[case, kind].trajectory is None:
                raise ScenarioError(
                    "the tracking suite needs a [trajectory] (it measures the position against it)", source=str(path)
                )
    return out


def _landing(scenario: Scenario) -> tuple[float, tuple[float, float, float] | None]:
    tr = scenario.trajectory
    if tr is not None and tr.kind == "mission":
        return tr.end_s, tuple(tr.land_m if tr.land_m is not None else tr.point_m)
    return math.inf, None


def fly_case(job: tuple[str, str, Scenario], stop: Callable[[], bool] | None = None) -> dict[str, Any]:
    """Fly one case with one kind: its metrics and a decimated trace for the figures."""
    case, kind, scenario = job
    result = run_scenario(scenario, stop=stop)
    until, land = _landing(scenario)
    metrics = tracking_position_metrics(result, scenario.metrics_from_s, until, land)
    step = max(1, round(scenario.sim.control_rate_hz / _DECIMATE_HZ))
    err, _ = position_errors(result)
    p_true = result.state[:, P_W]
    trace = {
        "t_s": result.t_s[::step],
        "p_true": p_true[::step],
        "p_ref": (p_true - err)[::step],
        "p_est": result.measurement[::step, 6:9],
        "euler_deg": np.degrees(euler_from_quat(result.state[::step, Q_WB])),
        "ref_deg": np.degrees(result.reference[::step, :3]),
        "omega_radps": result.state[::step, OMEGA],
        "tilt_deg": np.degrees(result.state[::step, TILT][:, 0]),
        "body_tilt_deg": tilt_deg(result)[::step],
        "error_m": np.linalg.norm(err, axis=1)[::step],
    }
    return {"case": case, "kind": kind, "metrics": metrics, "trace": trace, "from_s": scenario.metrics_from_s}


def _verdict(case: str, m: dict[str, Any]) -> dict[str, bool]:
    out = {}
    for key, bound in GOALS[case].items():
        v = m.get(key)
        out[key] = v is not None and m["termination_reason"] == "completed" and v <= bound
    if case == "gnss_hover":
        out["completed"] = m["termination_reason"] == "completed"
    return out


def run_suite(
    cases: tuple[str, ...] = CASES,
    kinds: tuple[str, ...] = KINDS,
    workers: int = 2,
    notify: Callable[[str], None] | None = None,
    directory: Path | None = None,
    controller_files: dict[str, dict[str, Any]] | None = None,
) -> tuple[dict[str, Any], dict[tuple[str, str], dict[str, Any]]]:
    """Fly the suite; ``(metrics, traces)`` with ``metrics = {case: {kind: {...}}}`` (each with its
    ``goals_met``) and ``traces[(case, kind)]`` for the figures.

    Raises
    ------
    Interrupted
        On Ctrl-C or SIGTERM (nothing is written).
    """
    bad = [k for k in kinds if k not in CONTROLLER_KINDS]
    if bad:
        raise ValueError(f"unknown controller kinds {bad}; choose from {sorted(CONTROLLER_KINDS)}")
    scenarios = case_scenarios(cases, kinds, directory, controller_files)
    jobs = [(case, kind, scenarios[case, kind]) for case in cases for kind in kinds]

    def done(i: int, out: dict[str, Any]) -> None:
        if notify is not None:
            m = out["metrics"]
            rms = m.get("rms_pos_m")
            what = f"RMS {100 * rms:.2f} cm" if rms is not None else "no samples"
            notify(f"[{i + 1}/{len(jobs)}] {out['case']} / {out['kind']}: {m['termination_reason']}, {what}")

    outs, stopped = run_jobs(fly_case, jobs, workers, done)
    if stopped or any(o is None or o["metrics"]["termination_reason"] == "interrupted" for o in outs):
        raise Interrupted("interrupted: nothing written; run the command again to start over")
    metrics: dict[str, Any] = {case: {} for case in cases}
    traces = {}
    for o in outs:
        m = dict(o["metrics"])
        m["goals_met"] = _verdict(o["case"], m)
        metrics[o["case"]][o["kind"]] = m
        traces[o["case"], o["kind"]] = o
    return metrics, traces


_GOAL_NAMES = {"rms_pos_m": "RMS", "max_pos_m": "max", "mean_offset_m": "offset", "final_error_m": "final"}


def _goal(key: str, bound: float) -> str:
    if key == "touchdown_speed_mps":
        return f"touchdown ≤ {bound:g} m/s"
    return f"{_GOAL_NAMES[key]} ≤ {100 * bound:g} cm"


def _cm(v: Any) -> str:
    return "—" if v is None else f"{100.0 * v:.2f}"


def metrics_markdown(metrics: dict[str, Any]) -> str:
    """The case × controller table (cm; the goals beside), then each mission's landing."""
    kinds = sorted({k for case in metrics.values() for k in case})
    lines = [
        "# Tracking suite",
        "",
        "TRUE position against the trajectory after each case's settling time (`from_s`); RMS / max of",
        "the distance in cm; ✓ where the case's goals are met. Mocap-grade position and the ESKF unless",
        "the case says otherwise; jin2017 vehicle, free flight, noise on.",
        "",
        "| case | goal | " + " | ".join(kinds) + " |",
        "|---|---|" + "---|" * len(kinds),
    ]
    for case, by_kind in metrics.items():
        goal = ", ".join(_goal(k, v) for k, v in GOALS.get(case, {}).items())
        cells = []
        for kind in kinds:
            m = by_kind.get(kind)
            if m is None:
                cells.append("")
                continue
            ok = all(m["goals_met"].values()) if m["goals_met"] else m["termination_reason"] == "completed"
            end = "" if m["termination_reason"] == "completed" else f" ({m['termination_reason']})"
            cells.append(f"{_cm(m['rms_pos_m'])} / {_cm(m['max_pos_m'])}{' ✓' if ok else ''}{end}")
        lines.append(f"| {case} | {goal or 'no divergence'} | " + " | ".join(cells) + " |")
    lines += ["", "Mean offset / RMS estimation error (cm), largest tilt (deg):", ""]
    lines += ["| case | " + " | ".join(kinds) + " |", "|---|" + "---|" * len(kinds)]
    for case, by_kind in metrics.items():
        cells = []
        for kind in kinds:
            m = by_kind.get(kind, {})
            tilt = m.get("max_tilt_deg")
            offset, est = _cm(m.get("mean_offset_m")), _cm(m.get("rms_est_err_m"))
            cells.append(f"{offset} / {est}, {tilt:.1f}°" if tilt is not None else "—")
        lines.append(f"| {case} | " + " | ".join(cells) + " |")
    for case, by_kind in metrics.items():
        if not any("touchdown_speed_mps" in m for m in by_kind.values()):
            continue
        lines += ["", f"Landing ({case}): touchdown speed (m/s), final error (cm), landed:", ""]
        lines += ["| | " + " | ".join(kinds) + " |", "|---|" + "---|" * len(kinds)]
        cells = []
        for kind in kinds:
            m = by_kind.get(kind, {})
            v = m.get("touchdown_speed_mps")
            cells.append(f"{v:.3f}, {_cm(m.get('final_error_m'))}, {m.get('landed')}" if v is not None else "—")
        lines.append(f"| {case} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def write_outputs(metrics: dict[str, Any], traces: dict, out_dir: Path) -> list[Path]:
    """``metrics.json``, ``metrics.md`` and the figures under ``out_dir``."""
    from ..analysis.tracking_plots import tracking_figures
    from ..outputs import jsonable

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    (out / "metrics.json").write_text(json.dumps(jsonable(metrics), indent=2, allow_nan=False) + "\n")
    (out / "metrics.md").write_text(metrics_markdown(metrics), encoding="utf-8")
    return [out / "metrics.json", out / "metrics.md", *tracking_figures(metrics, traces, out, GOALS)]
