"""``tricopter tune``: the study on a stub objective with a known minimum, a real 4-trial study, a
study stopped mid-trial and resumed with its finished trials intact, ``tuned.toml`` flown by
``run``, and bad input."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest
import tomli_w

from corpus import assert_refused, cli, files, write
from tricopter.errors import Interrupted
from tricopter.sweep import load_sweep
from tricopter.tune.problem import Score, make_problem, trial_table
from tricopter.tune.settings import TuneSettings, read_tune_settings
from tricopter.tune.study import run_study

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = {
    "duration_s": 1.0,
    "mount": "free",
    "seed": 1,
    "vehicle": {"preset": "jin2017"},
    "controller": {"kind": "pid"},
    "sensors": {"noiseless": True},
    "initial": {"position_m": [0.0, 0.0, 1.5]},
    "trajectory": {"kind": "hold", "point_m": [0.0, 0.0, 1.5]},
    "disturbances": [{"type": "push", "start_s": 0.2, "end_s": 0.3, "torque_B_Nm": [0.02, 0.0, 0.0]}],
    "metrics": {"from_s": 0.0},
}
SWEEP = {
    "scenario": "s.toml",
    "controllers": ["pid", "cascaded_pid"],
    "n_runs": 4,
    "seed": 5,
    "uncertain": {"mass": {"low": 0.9, "high": 1.1}},
    "metrics": {"windows": {"all": [0.0, 1.0]}},
    "success": {"all.pos_m.rms": 0.05},
    "tune": {"trials": 4, "runs_per_trial": 3, "held_out_runs": 3},
}


def _files(tmp: Path, sweep: dict | None = None) -> Path:
    write(tmp / "s.toml", SCENARIO)
    return write(tmp / "sw.toml", sweep or SWEEP)


def _problem(tmp: Path, **settings):
    path = _files(tmp)
    spec = load_sweep(path)
    table = json.loads(json.dumps(SWEEP))
    base = read_tune_settings(table, spec.success)
    return make_problem(spec, "pid", TuneSettings(**{**base.__dict__, **settings}))


# -- the study's plumbing on a stub -----------------------------------------------------------------
def _stub(minimum: dict[str, float], tunables=()):
    """An objective with its minimum 0 at ``minimum``: a quadratic bowl in each tunable's search
    coordinate (log or linear) normalised by its range."""
    import math

    spans = {t.name: (t.log, math.log(t.high / t.low) if t.log else t.high - t.low) for t in tunables}

    def run(problem, params):
        j = 0.0
        for k, v in minimum.items():
            log, span = spans.get(k, (True, 1.0))
            d = math.log(params[k] / v) if log else params[k] - v
            j += (d / span) ** 2
        return Score(j, 1.0, j, 1)

    return run


def test_the_study_finds_a_known_minimum(tmp_path):
    problem = _problem(tmp_path, trials=100, sampler="cmaes", position_loop=False)
    # a minimum far from the start (the design, near the top of most ranges), 15 % into each range
    target = {t.name: t.low**0.85 * t.high**0.15 if t.log else 0.85 * t.low + 0.15 * t.high for t in problem.tunables}
    outcome = run_study(problem, tmp_path / "study", evaluate_fn=_stub(target, problem.tunables))
    assert len(outcome.trials) == 100
    assert outcome.start["number"] == 0 and outcome.start["params"] == problem.start()
    assert outcome.best["objective"] < 0.05, (outcome.best, outcome.start)
    assert outcome.start["objective"] > 30 * outcome.best["objective"]
    for t in problem.tunables:
        assert outcome.best["params"][t.name] == pytest.approx(target[t.name], rel=0.2), t.name


def test_tpe_is_selectable_and_the_same_seed_gives_the_same_study(tmp_path):
    problem = _problem(tmp_path, trials=8, sampler="tpe", seed=3)
    target = {t.name: 1.0 if t.relative else t.low for t in problem.tunables}
    a = run_study(problem, tmp_path / "a", evaluate_fn=_stub(target))
    b = run_study(problem, tmp_path / "b", evaluate_fn=_stub(target))
    assert [r["params"] for r in a.trials] == [r["params"] for r in b.trials]


def test_a_study_stopped_mid_trial_resumes_with_every_finished_trial(tmp_path):
    problem = _problem(tmp_path, trials=6)
    target = {t.name: 1.0 if t.relative else t.low for t in problem.tunables}
    stub = _stub(target)
    calls = []

    def stopping(p, params):
        calls.append(params)
        if len(calls) == 4:
            raise KeyboardInterrupt  # Ctrl-C inside the fourth trial
        return stub(p, params)

    with pytest.raises(Interrupted, match="3 of 6 trials kept"):
        run_study(problem, tmp_path / "study", evaluate_fn=stopping)
    resumed = []

    def recording(p, params):
        resumed.append(params)
        return stub(p, params)

    outcome = run_study(problem, tmp_path / "study", evaluate_fn=recording)
    assert len(outcome.trials) == 6 and len(resumed) == 3
    assert resumed[0] == calls[3]  # the trial cut short flies again first
    assert [r["params"] for r in outcome.trials[:3]] == calls[:3]


def test_a_trial_left_running_by_a_dead_process_flies_again(tmp_path):
    """What kill -9 leaves: a RUNNING trial in the database and no process holding the lock."""
    import optuna

    problem = _problem(tmp_path, trials=3)
    stub = _stub({t.name: 1.0 if t.relative else t.low for t in problem.tunables})
    run_study(problem, tmp_path / "study", evaluate_fn=stub)  # 3 trials
    storage = optuna.storages.RDBStorage(f"sqlite:///{tmp_path / 'study' / 'study.db'}")
    study = optuna.load_study(study_name="tricopter-tune", storage=storage)
    orphan = study.ask({"roll_pitch_pair": optuna.distributions.FloatDistribution(0.5, 1.3, log=True)})
    problem5 = _problem(tmp_path, trials=5)
    seen = []
    outcome = run_study(
        problem5, tmp_path / "study", evaluate_fn=lambda p, params: (seen.append(params), stub(p, params))[1]
    )
    assert len(outcome.trials) == 5
    assert seen[0]["roll_pitch_pair"] == orphan.params["roll_pitch_pair"]
    assert [t.state for t in study.get_trials() if t.number == orphan.number] == [optuna.trial.TrialState.FAIL]


def test_a_study_of_another_problem_is_refused_without_restart(tmp_path):
    problem = _problem(tmp_path, trials=2)
    stub = _stub({t.name: 1.0 if t.relative else t.low for t in problem.tunables})
    run_study(problem, tmp_path / "study", evaluate_fn=stub)
    other = _problem(tmp_path, trials=2, quantile=0.5)  # another objective
    from tricopter.errors import OutputError

    with pytest.raises(OutputError, match="holds a study of another problem"):
        run_study(other, tmp_path / "study", evaluate_fn=stub)
    assert len(run_study(other, tmp_path / "study", evaluate_fn=stub, restart=True).trials) == 2


def test_a_trial_sets_exactly_its_gains(tmp_path):
    problem = _problem(tmp_path)
    params = {
        **problem.start(),
        "roll_pitch_pair": 1.2,
        "yaw_damping": 0.4,
        "position_bandwidth": 0.5,
        "position_integral": 3.0,
    }
    table = trial_table(problem, params)
    gains = table["controller"]["gains"]
    assert gains["pair_radps"] == pytest.approx([14 * 1.2, 14 * 1.2, 10.0, 6.0])
    assert gains["pair_damping"] == pytest.approx([0.55, 0.55, 0.4, 0.7])  # yaw's element, the rest the design's
    assert table["position_control"]["bandwidth_hz"] == pytest.approx(0.5 * 0.5)
    assert table["position_control"]["integral_ratio"] == pytest.approx(0.1 * 3.0)
    assert table["controller"]["design"] == "free_flight"


def test_the_objective_of_two_metrics_is_the_mean_of_their_quantiles(tmp_path):
    from tricopter.tune.problem import score

    problem = _problem(tmp_path, metrics=("all.pos_m.rms", "all.roll_deg.rms"), quantile=0.5)
    spec = _with_success_bounds(problem, {"all.pos_m.rms": 0.05, "all.roll_deg.rms": 2.0})
    rows = pd.DataFrame(
        {
            "termination": ["completed", "completed", "completed", "ground_impact"],
            "all.pos_m.rms": [0.01, 0.02, 0.10, float("nan")],
            "all.roll_deg.rms": [1.0, 3.0, 1.0, 1.0],
        }
    )
    s = score(rows, spec)
    # normalised: rms 0.2, 0.4, 2, 10 (not completed) -> median 1.2; roll 0.5, 1.5, 0.5, 10 -> 1.0
    # success: run 0 only (run 1's roll and run 2's rms exceed their bounds) -> 25 %
    assert s.quantile == pytest.approx((1.2 + 1.0) / 2)
    assert s.success_rate == pytest.approx(0.25)
    assert s.objective == pytest.approx(0.75 + 1.1)


def _with_success_bounds(problem, success):
    import dataclasses

    return dataclasses.replace(problem, spec=dataclasses.replace(problem.spec, success=success))


def test_metric_reads_one_name_or_a_list():
    success = {"a.x.rms": 1.0, "b.y.max_abs": 2.0}
    assert read_tune_settings({}, success).metrics == ("a.x.rms",)
    assert read_tune_settings({"tune": {"metric": "b.y.max_abs"}}, success).metrics == ("b.y.max_abs",)
    both = read_tune_settings({"tune": {"metric": ["b.y.max_abs", "a.x.rms"]}}, success)
    assert both.metrics == ("b.y.max_abs", "a.x.rms")


# -- a real study through the command line ----------------------------------------------------------
def test_a_four_trial_study_writes_everything_and_its_gains_fly(tmp_path, monkeypatch, capsys):
    _files(tmp_path)
    code, _, err = cli(
        ["tune", "sw.toml", "--controller", "pid", "--out", "t", "--workers", "1"], tmp_path, monkeypatch, capsys
    )
    assert code == 0, err
    for name in ("study.db", "tuned.toml", "trials.parquet", "tune.json", "report.md", "objective.png", "gains.png"):
        assert (tmp_path / "t" / name).is_file(), name
    trials = pd.read_parquet(tmp_path / "t" / "trials.parquet")
    assert list(trials["trial"]) == [0, 1, 2, 3] and trials["objective"].notna().all()
    summary = json.loads((tmp_path / "t" / "tune.json").read_text())
    assert summary["held_out"]["best"]["runs"] == 3 and summary["held_out_seed"] == 6
    assert summary["best"]["objective"] == trials["objective"].min()
    assert "trial 4 of 4" in err and "best J" in err
    # the tuned controller flies through run, and is the best trial's
    code, _, err = cli(["run", "s.toml", "--controller", "t/tuned.toml", "--out", "r", "--quiet", "--no-figures"],
                         tmp_path, monkeypatch, capsys)  # fmt: skip
    assert code == 0, err
    flown = json.loads((tmp_path / "r" / "summary.json").read_text())["scenario"]["controller"]
    best = summary["best"]["tuned_tables"]["controller"]
    assert flown["gains"] == best["gains"] and flown["kind"] == "pid"
    # the same command again finds the study finished: no trial flies, the files are written again
    code, _out, err = cli(
        ["tune", "sw.toml", "--controller", "pid", "--out", "t", "--workers", "1"], tmp_path, monkeypatch, capsys
    )
    assert code == 0 and " of 4: J =" not in err


def test_kill_9_mid_study_then_the_same_command_resumes(tmp_path):
    _files(tmp_path, {**SWEEP, "tune": {**SWEEP["tune"], "trials": 8}})
    cmd = [sys.executable, "-m", "tricopter", "tune", "sw.toml", "--controller", "cascaded_pid", "--out", "t",
           "--workers", "1"]  # fmt: skip
    env = {**os.environ, "PYTHONWARNINGS": "ignore"}
    proc = subprocess.Popen(cmd, cwd=tmp_path, env=env, stderr=subprocess.PIPE, text=True, start_new_session=True)
    deadline = time.monotonic() + 600
    lines = []
    while time.monotonic() < deadline:
        line = proc.stderr.readline()
        lines.append(line)
        if line.startswith("trial 2 of 8"):
            break
        assert line or proc.poll() is None, "".join(lines)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    done = subprocess.run(cmd, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    trials = pd.read_parquet(tmp_path / "t" / "trials.parquet")
    assert len(trials) == 8 and list(trials["trial"][:2]) == [0, 1]
    assert "Traceback" not in done.stderr


# -- bad input ---------------------------------------------------------------------------------------
BAD = [
    (
        "kind not in the sweep",
        ["--controller", "lqg"],
        {},
        ["--controller 'lqg' must be one of the sweep's controllers"],
    ),
    ("trials zero", ["--controller", "pid", "--trials", "0"], {}, ["--trials: must be an integer in (0, 100000]"]),
    ("tune not a table", ["--controller", "pid"], {"tune": 3}, ["tune must be a table"]),
    ("unknown tune key", ["--controller", "pid"], {"tune": {"trails": 3}}, ["tune.trails is not a known key"]),
    (
        "metric not a success column",
        ["--controller", "pid"],
        {"tune": {"metric": "all.roll_deg.rms"}},
        ["tune.metric", "must be one of the sweep's [success] columns"],
    ),
    (
        "a metric of the list not a success column",
        ["--controller", "pid"],
        {"tune": {"metric": ["all.pos_m.rms", "all.yaw_deg.rms"]}},
        ["tune.metric", "must be one of the sweep's [success] columns", "'all.yaw_deg.rms'"],
    ),
    ("metric list empty", ["--controller", "pid"], {"tune": {"metric": []}}, ["tune.metric", "non-empty list", "[]"]),
    ("metric a number", ["--controller", "pid"], {"tune": {"metric": 3}}, ["tune.metric", "got 3"]),
    (
        "metric named twice",
        ["--controller", "pid"],
        {"tune": {"metric": ["all.pos_m.rms", "all.pos_m.rms"]}},
        ["tune.metric names a column twice"],
    ),
    ("no success table", ["--controller", "pid"], {"success": ...}, ["must be one of the sweep's [success] columns"]),
    ("quantile", ["--controller", "pid"], {"tune": {"quantile": 1.5}}, ["tune.quantile must be in (0, 1], got 1.5"]),
    ("sampler", ["--controller", "pid"], {"tune": {"sampler": "grid"}}, ["tune.sampler must be one of 'cmaes', 'tpe'"]),
    ("scheduler form", ["--controller", "pid", "--scheduler", "host:1"], {}, ["--scheduler must be an address"]),
    (
        "workers with scheduler",
        ["--controller", "pid", "--scheduler", "tcp://127.0.0.1:1", "--workers", "1"],
        {},
        ["--workers sets cores on this machine"],
    ),
]


@pytest.mark.parametrize(("name", "options", "change", "needles"), BAD, ids=[c[0] for c in BAD])
def test_bad_tune_input_names_the_key(tmp_path, monkeypatch, capsys, name, options, change, needles):
    sweep = {k: v for k, v in {**SWEEP, **change}.items() if v is not ...}
    _files(tmp_path, sweep)
    before = files(tmp_path)
    code, _, err = cli(["tune", "sw.toml", "--out", "t", *options], tmp_path, monkeypatch, capsys)
    assert_refused(code, err, needles, before, tmp_path)


def test_validate_checks_the_tune_table(tmp_path, monkeypatch, capsys):
    _files(tmp_path, {**SWEEP, "tune": {"quantile": 0.0}})
    code, _, err = cli(["validate", "sw.toml"], tmp_path, monkeypatch, capsys)
    assert code == 2 and "tune.quantile must be in (0, 1], got 0.0" in err


def test_a_controller_file_of_the_wrong_form_is_refused(tmp_path, monkeypatch, capsys):
    write(tmp_path / "s.toml", SCENARIO)
    write(tmp_path / "c.toml", tomli_w.dumps({"controller": {"kind": "mpc"}, "vehicle": {"preset": "x"}}))
    before = files(tmp_path)
    code, _, err = cli(["run", "s.toml", "--controller", "c.toml", "--out", "o"], tmp_path, monkeypatch, capsys)
    assert_refused(
        code,
        err,
        ["--controller c.toml: vehicle is not a table of a controller file", "controller.kind must be one of"],
        before,
        tmp_path,
    )
