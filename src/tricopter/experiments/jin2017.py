"""The 200 s test-bed experiment of Jin & Xian (2017), for the adaptive and the H∞ controller.

Both controllers fly ``scenarios/jin2017_experiment.toml`` with the same seed (so the same sensor
noise and fan gusts). Metrics are taken per phase of the experiment — ``hover`` (5-70 s),
``wind`` (70-100 s), ``push1`` (120-150 s), ``push2`` (150-200 s) — for the TRUE state
(``max_abs``, ``rms``) and the MEASURED state (``max_abs_meas``, ``rms_meas``, what the paper's
plots show). Recovery after a push is the time until the true error enters its band (roll and
pitch 1°, yaw 3°, altitude 5 cm) and stays there 2 s.
"""

from __future__ import annotations

import copy
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from ..analysis.metrics import CHANNELS, error_stats, recovery_time, tracking_errors
from ..errors import Interrupted
from ..params import read_toml
from ..sim.parallel import run_jobs
from ..sim.progress import percent_lines
from ..sim.results import SimResult
from ..sim.run import run_scenario
from ..sim.scenario import scenario_from_table, with_controller, with_controller_file

__all__ = [
    "CONTROLLERS",
    "PAPER",
    "PHASES",
    "PUSH_TIMES_S",
    "RECOVERY_BANDS",
    "acceptance",
    "experiment_metrics",
    "experiment_table",
    "metrics_markdown",
    "run_experiment",
    "shorten",
]

PHASES: dict[str, tuple[float, float]] = {
    "hover": (5.0, 70.0),
    "wind": (70.0, 100.0),
    "push1": (120.0, 150.0),
    "push2": (150.0, 200.0),
}
PUSH_TIMES_S: dict[str, float] = {"push1": 120.0, "push2": 150.0}
RECOVERY_BANDS: dict[str, float] = {"roll_deg": 1.0, "pitch_deg": 1.0, "yaw_deg": 3.0, "alt_m": 0.05}
RECOVERY_HOLD_S = 2.0
CONTROLLERS: tuple[str, ...] = ("adaptive_st", "hinf")
B_TRUE = 0.82  # the jin2017 preset's b and r = c b in N/(krad/s)^2; runs take them from the scenario
R_TRUE = 0.003

# What the paper reports (spec §9), for the table beside our numbers.
PAPER: dict[str, dict[str, str]] = {
    "adaptive_st": {
        "hover": "roll/pitch within ±1°, yaw within ±2°",
        "wind": "roll/pitch near 2°, yaw within ±3°",
        "recovery": "back near the set point about 5 s after each push",
        "estimates": "b_hat settles near 0.82 and r_hat near 0.003 after about 2 s",
    },
    "hinf": {
        "hover": "roll/pitch within ±1.5°, yaw within ±3°",
        "wind": "roll about 5°, yaw down to −10°",
        "recovery": "about 10 s to recover",
        "estimates": "—",
    },
}


def _default_scenario_path() -> Path:
    here = Path(__file__).resolve()
    for parent in here.parents:
        candidate = parent / "scenarios" / "jin2017_experiment.toml"
        if candidate.is_file():
            return candidate
    raise FileNotFoundError("scenarios/jin2017_experiment.toml not found next to the package")


def experiment_table(controller: str, scenario_path: Path | None = None) -> dict[str, Any]:
    """The experiment's scenario table with ``controller`` in the ``[controller]`` section."""
    return with_controller(read_toml(scenario_path or _default_scenario_path()), controller)


def prune_after(table: dict[str, Any], end_s: float) -> list[str]:
    """Drop, in place, the disturbances and reference steps of a scenario table that start at or
    after ``end_s`` (they would never act in a run that short), and start the metrics at 0 when
    they would start after it. Returns what was dropped, for a note to the user."""
    dropped = []
    kept = []
    for i, d in enumerate(table.get("disturbances", [])):
        start = d.get("start_s") if isinstance(d, dict) else None
        if isinstance(start, (int, float)) and start >= end_s:
            dropped.append(f"disturbances[{i}] ({d.get('type')} from {start:g} s)")
        else:
            kept.append(d)
    if "disturbances" in table:
        table["disturbances"] = kept
    reference = table.get("reference")
    if isinstance(reference, dict) and isinstance(reference.get("steps"), list):
        steps = []
        for i, st in enumerate(reference["steps"]):
            t = st.get("time_s") if isinstance(st, dict) else None
            if isinstance(t, (int, float)) and t >= end_s:
                dropped.append(f"reference.steps[{i}] (at {t:g} s)")
            else:
                steps.append(st)
        reference["steps"] = steps
    metrics = table.setdefault("metrics", {})
    if isinstance(metrics, dict) and metrics.get("from_s", 5.0) >= end_s:
        metrics["from_s"] = 0.0
    return dropped


def shorten(table: dict[str, Any], duration_s: float) -> dict[str, Any]:
    """Shorten an experiment table in place: ``duration_s``, and :func:`prune_after` it (metrics
    then start at 0 if the run ends before them)."""
    prune_after(table, duration_s)
    table["duration_s"] = float(duration_s)
    return table


def experiment_metrics(result: SimResult, b_true: float = B_TRUE, r_true: float = R_TRUE) -> dict[str, Any]:
    """Per-phase errors, push recoveries and (adaptive) estimate metrics of one run.

    ``b_true`` (N/(krad/s)²) and ``r_true`` (N m/(krad/s)²) are the plant's, for the estimates.
    """
    true_err = tracking_errors(result, "true")
    meas_err = tracking_errors(result, "meas")
    t = result.t_s
    phases: dict[str, Any] = {}
    for name, (t0, t1) in PHASES.items():
        per_channel = {}
        for i, ch in enumerate(CHANNELS):
            st = error_stats(t, true_err[:, i], t0, t1)
            meas = error_stats(t, meas_err[:, i], t0, t1)
            per_channel[ch] = {
                "max_abs": st["max_abs"],
                "rms": st["rms"],
                "mean": st["mean"],
                "max_abs_meas": meas["max_abs"],
                "rms_meas": meas["rms"],
            }
        phases[name] = per_channel
    recovery = {
        push: {
            ch: recovery_time(t, true_err[:, i], t_push, RECOVERY_BANDS[ch], RECOVERY_HOLD_S)
            for i, ch in enumerate(CHANNELS)
        }
        for push, t_push in PUSH_TIMES_S.items()
    }
    out: dict[str, Any] = {
        "termination_reason": result.termination,
        "t_end_s": result.t_end_s,
        "phases": phases,
        "recovery_s": recovery,
    }
    names = result.signal_names
    if "b_hat_N_per_kradps2" in names:
        b_hat = result.signals[:, names.index("b_hat_N_per_kradps2")]
        r_hat = result.signals[:, names.index("r_hat_Nm_per_kradps2")]

        def at(series: np.ndarray, t_s: float) -> float | None:
            return float(series[int(np.searchsorted(t, t_s))]) if t[-1] >= t_s else None

        out["b_hat_20s"] = at(b_hat, 20.0)
        out["b_hat_60s"] = at(b_hat, 60.0)
        out["r_hat_60s"] = at(r_hat, 60.0)
        final = b_hat[-1]
        outside = np.flatnonzero(np.abs(b_hat - final) > 0.05 * abs(final))
        out["b_hat_settle_s"] = float(t[outside[-1] + 1]) if outside.size else 0.0
        out["b_hat_final"] = float(final)
        out["r_hat_final"] = float(r_hat[-1])
        out["b_true"] = b_true
        out["r_true"] = r_true
    return out


def _run_one(args: tuple[str, Any, bool], stop: Callable[[], bool] | None = None) -> SimResult:
    controller, scenario, show_progress = args
    progress = percent_lines(f"  {controller:<12}")
    return run_scenario(scenario, progress=progress if show_progress else None, stop=stop)


def _fly(jobs: list, workers: int) -> list[SimResult]:
    """Each job in its own process (or here, for one worker); Ctrl-C or SIGTERM stops every run
    at its current moment and raises :class:`~tricopter.errors.Interrupted`."""
    runs, stopped = run_jobs(_run_one, jobs, workers)
    cut = [r for r in runs if r is None or r.termination == "interrupted"]
    if cut or stopped:
        at = ", ".join(
            f"{j[0]} at t = {r.t_end_s:.2f} s" if r is not None else f"{j[0]} not started"
            for j, r in zip(jobs, runs, strict=True)
        )
        raise Interrupted(f"interrupted ({at}): nothing written; run the command again to start over")
    return runs


def experiment_scenarios(
    controllers: tuple[str, ...] = CONTROLLERS,
    scenario_path: Path | None = None,
    *,
    seed: int | None = None,
    duration_s: float | None = None,
    notify=None,
    controller_files: dict[str, dict[str, Any]] | None = None,
) -> dict[str, Any]:
    """The validated scenario of each controller: the file checked as written first, then with
    ``seed`` and ``duration_s`` as the command-line options ``--seed`` and ``--duration`` (same
    ranges; problems name the option). A shortened
    experiment leaves out the disturbances and steps that would start after its end, and says so
    through ``notify(text)``. ``controller_files`` (by kind, as
    :func:`~tricopter.sim.scenario.read_controller_file` reads them) replace a kind's gains."""
    path = Path(scenario_path or _default_scenario_path())
    table = read_toml(path)
    scenario_from_table(table, base_dir=path.parent, source=str(path))
    overrides: dict[str, tuple[str, Any]] = {}
    if seed is not None:
        overrides["seed"] = ("--seed", seed)
    if duration_s is not None:
        overrides["duration_s"] = ("--duration", duration_s)
    out = {}
    for c in controllers:
        files = controller_files or {}
        t = with_controller_file(table, files[c]) if c in files else with_controller(copy.deepcopy(table), c)
        dropped = prune_after(t, duration_s) if duration_s is not None else []
        out[c] = scenario_from_table(t, base_dir=path.parent, source=f"{path} ({c})", overrides=overrides)
        if dropped and notify is not None and c == controllers[0]:  # said once the duration is known good
            notify(f"--duration {duration_s:g}: leaving out what starts after the end: {', '.join(dropped)}")
    return out


def run_experiment(
    seed: int | None = None,
    *,
    controllers: tuple[str, ...] = CONTROLLERS,
    scenario_path: Path | None = None,
    workers: int = 2,
    show_progress: bool = True,
    duration_s: float | None = None,
    notify: Callable[[str], None] | None = None,
    scenarios: dict[str, Any] | None = None,
) -> tuple[dict[str, SimResult], dict[str, Any]]:
    """Fly the experiment with each controller on the same seed, in parallel processes.

    Parameters
    ----------
    seed : int, optional
        Overrides the scenario's seed (the same for every controller).
    controllers : tuple of str
    scenario_path : Path, optional
        Default: ``scenarios/jin2017_experiment.toml``.
    workers : int
        Processes (1 runs in this process).
    show_progress : bool
    duration_s : float, optional
        Shorten the experiment (for quick looks and tests).
    notify : callable, optional
        Told what a shortened experiment leaves out.
    scenarios : dict of str to Scenario, optional
        Already validated by :func:`experiment_scenarios` (then ``controllers``, ``scenario_path``,
        ``seed`` and ``duration_s`` are not used).

    Returns
    -------
    results : dict of SimResult
    metrics : dict
        The ``metrics.json`` content.
    """
    if scenarios is None:
        scenarios = experiment_scenarios(controllers, scenario_path, seed=seed, duration_s=duration_s, notify=notify)
    controllers = tuple(scenarios)
    runs = _fly([(c, scenarios[c], show_progress) for c in controllers], workers)
    results = dict(zip(controllers, runs, strict=True))
    truth = scenarios[controllers[0]].vehicle
    krad2 = 1e6  # N s^2/rad^2 -> N/(krad/s)^2
    b_true = truth.rotor.thrust_coeff_Ns2prad2 * krad2
    r_true = truth.reaction_ratio * krad2
    metrics: dict[str, Any] = {c: experiment_metrics(r, b_true, r_true) for c, r in results.items()}
    if "adaptive_st" in metrics and results["adaptive_st"].t_end_s >= PHASES["push2"][1] - 1e-9:
        metrics["adaptive_st"]["acceptance"] = acceptance(metrics["adaptive_st"])
    metrics["seed"] = scenarios[controllers[0]].seed
    return results, metrics


def acceptance(m: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """The issue's targets for ``adaptive_st``, each ``{"value", "bound", "pass"}``.

    Hover (measured): roll, pitch <= 1 deg, yaw <= 2 deg; hover (true): roll, pitch <= 1 deg,
    yaw <= 3 deg, altitude RMS <= 5 cm; wind (true): roll, pitch <= 2 deg, yaw <= 3 deg; recovery
    after each push <= 5 s in roll, pitch and yaw; b_hat within 2 % of 0.82 by 20 s; r_hat within
    25 % of 0.003 at 60 s.
    """
    hover, wind = m["phases"]["hover"], m["phases"]["wind"]
    checks: dict[str, tuple[float | None, float]] = {
        "hover_meas_roll_deg": (hover["roll_deg"]["max_abs_meas"], 1.0),
        "hover_meas_pitch_deg": (hover["pitch_deg"]["max_abs_meas"], 1.0),
        "hover_meas_yaw_deg": (hover["yaw_deg"]["max_abs_meas"], 2.0),
        "hover_true_roll_deg": (hover["roll_deg"]["max_abs"], 1.0),
        "hover_true_pitch_deg": (hover["pitch_deg"]["max_abs"], 1.0),
        "hover_true_yaw_deg": (hover["yaw_deg"]["max_abs"], 3.0),
        "hover_alt_rms_m": (hover["alt_m"]["rms"], 0.05),
        "wind_true_roll_deg": (wind["roll_deg"]["max_abs"], 2.0),
        "wind_true_pitch_deg": (wind["pitch_deg"]["max_abs"], 2.0),
        "wind_true_yaw_deg": (wind["yaw_deg"]["max_abs"], 3.0),
    }
    for push, rec in m["recovery_s"].items():
        for ch in ("roll_deg", "pitch_deg", "yaw_deg"):
            checks[f"recovery_{push}_{ch}_s"] = (rec[ch], 5.0)
    b20 = m.get("b_hat_20s")
    r60 = m.get("r_hat_60s")
    b_true, r_true = m.get("b_true", B_TRUE), m.get("r_true", R_TRUE)
    checks["b_hat_20s_rel_err"] = (None if b20 is None else abs(b20 - b_true) / b_true, 0.02)
    checks["r_hat_60s_rel_err"] = (None if r60 is None else abs(r60 - r_true) / r_true, 0.25)
    return {
        name: {"value": value, "bound": bound, "pass": value is not None and value <= bound}
        for name, (value, bound) in checks.items()
    }


def _fmt(x: Any, digits: int = 2) -> str:
    if x is None:
        return "-"
    return f"{x:.{digits}f}"


def metrics_markdown(metrics: dict[str, Any]) -> str:
    """``metrics.md``: the phase tables of each controller beside the paper's reported numbers."""
    lines = [
        "# Jin & Xian (2017) experiment, reproduced",
        "",
        f"Seed {metrics.get('seed')}. Errors against the reference: true state (measured state in brackets,",
        "what the paper's plots show). Angles in degrees, altitude in metres.",
        "",
    ]
    for c in CONTROLLERS:
        if c not in metrics:
            continue
        m = metrics[c]
        lines += [f"## {c}", "", f"Run: {m['termination_reason']} at {m['t_end_s']:.1f} s.", ""]
        lines += ["| phase | channel | max abs | rms | paper |", "|---|---|---|---|---|"]
        for phase, chans in m["phases"].items():
            paper = PAPER[c].get(phase, "") if phase in ("hover", "wind") else ""
            for ch, st in chans.items():
                lines.append(
                    f"| {phase} | {ch} | {_fmt(st['max_abs'], 3)} ({_fmt(st['max_abs_meas'], 3)}) "
                    f"| {_fmt(st['rms'], 3)} ({_fmt(st['rms_meas'], 3)}) | {paper if ch == 'roll_deg' else ''} |"
                )
        lines += ["", "Recovery after the pushes (s; band roll/pitch 1°, yaw 3°, altitude 5 cm, held 2 s):", ""]
        lines += ["| push | roll | pitch | yaw | altitude | paper |", "|---|---|---|---|---|---|"]
        for push, rec in m["recovery_s"].items():
            cells = " | ".join("never" if rec[ch] is None else _fmt(rec[ch]) for ch in CHANNELS)
            lines.append(f"| {push} | {cells} | {PAPER[c]['recovery']} |")
        if "b_hat_60s" in m:
            lines += [
                "",
                f"Estimates: b_hat(20 s) = {_fmt(m['b_hat_20s'], 4)}, b_hat(60 s) = {_fmt(m['b_hat_60s'], 4)} "
                f"(true {m['b_true']}), settles (within 5 % of its final {m['b_hat_final']:.4f}) at "
                f"{m['b_hat_settle_s']:.2f} s; r_hat(60 s) = {_fmt(m['r_hat_60s'], 5)} (true {m['r_true']}), "
                f"final {m['r_hat_final']:.5f}. Paper: {PAPER[c]['estimates']}.",
            ]
        if "acceptance" in m:
            failed = [k for k, v in m["acceptance"].items() if not v["pass"]]
            lines += ["", f"Targets of the issue: {len(m['acceptance']) - len(failed)} of {len(m['acceptance'])} met."]
            lines += [
                f"- NOT met: {k} = {m['acceptance'][k]['value']} (bound {m['acceptance'][k]['bound']})" for k in failed
            ]
        lines.append("")
    return "\n".join(lines)


def write_outputs(results: dict[str, SimResult], metrics: dict[str, Any], out_dir: Path) -> list[Path]:
    """metrics.json, metrics.md, each run's timeseries/summary, and the figures."""
    from ..analysis.experiment_plots import experiment_figures
    from ..outputs import jsonable

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    (out / "metrics.json").write_text(json.dumps(jsonable(metrics), indent=2, allow_nan=False) + "\n")
    (out / "metrics.md").write_text(metrics_markdown(metrics))
    for c, r in results.items():
        r.save(out / c)
    return [out / "metrics.json", out / "metrics.md", *experiment_figures(results, out)]
