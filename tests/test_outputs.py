"""Results are never lost: unwritable outputs refused before flying, a failed save falls back to a
temporary directory, damaged results are reported by file, Ctrl-C keeps the run so far, a closed
pipe ends quietly."""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from helpers import signals_as_from_a_terminal
from tricopter._schema import shown_beyond
from tricopter.cli import main
from tricopter.errors import OutputError, ResultsError
from tricopter.outputs import check_output_dir
from tricopter.sim.results import SimResult
from tricopter.sim.run import run_scenario
from tricopter.sim.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]
HOVER = ROOT / "scenarios" / "hover_pid.toml"
EXPERIMENT = ROOT / "scenarios" / "jin2017_experiment.toml"
ENV = {**os.environ, "PYTHONWARNINGS": "ignore"}


def _cli(*args: str) -> list[str]:
    return [sys.executable, "-m", "tricopter.cli", *args]


def _without_root_override() -> list[str]:
    """A command prefix under which the permission bits hold (root ignores them)."""
    if os.geteuid() != 0:
        return []
    if shutil.which("setpriv") is None:
        pytest.skip("running as root without setpriv: a read-only directory cannot be made")
    drop = "-dac_override,-dac_read_search"
    return ["setpriv", f"--inh-caps={drop}", f"--bounding-set={drop}", "--"]


@pytest.fixture
def read_only(tmp_path):
    d = tmp_path / "ro"
    d.mkdir()
    d.chmod(0o555)
    yield d
    d.chmod(0o755)


@pytest.mark.parametrize("target", ["ro", "ro/new/deeper"])
def test_run_into_an_unwritable_directory_is_refused_before_flying(tmp_path, read_only, target):
    out = tmp_path / target
    proc = subprocess.run(
        [*_without_root_override(), *_cli("run", str(HOVER), "--out", str(out))],
        capture_output=True,
        text=True,
        env=ENV,
        preexec_fn=signals_as_from_a_terminal,
    )
    assert proc.returncode == 2, proc.stderr
    assert "--out cannot" in proc.stderr and "permission denied" in proc.stderr
    assert " %" not in proc.stderr  # no progress: nothing was flown
    assert "Traceback" not in proc.stderr
    assert list(read_only.iterdir()) == []


def test_check_output_dir_creates_nothing(tmp_path):
    assert check_output_dir(tmp_path / "a" / "b") == tmp_path / "a" / "b"
    assert list(tmp_path.iterdir()) == []
    (tmp_path / "f").write_text("x")
    with pytest.raises(OutputError, match="is an existing file"):
        check_output_dir(tmp_path / "f")
    with pytest.raises(OutputError, match="must name a directory"):
        check_output_dir("  ")


def test_a_finished_run_that_cannot_be_saved_goes_to_a_temporary_directory(tmp_path, monkeypatch, capsys):
    out = tmp_path / "wanted"
    real_save = SimResult.save

    def failing(self, directory):
        if Path(directory) == out:
            raise PermissionError(13, "Permission denied")
        return real_save(self, directory)

    monkeypatch.setattr(SimResult, "save", failing)
    scenario = ROOT / "scenarios" / "wind_testbed_pid.toml"
    code = main(["run", str(scenario), "--out", str(out), "--quiet", "--no-figures"])
    err = capsys.readouterr().err
    assert code == 1, err
    assert f"cannot write to {out}: permission denied; the results are in " in err
    kept = Path(err.split("the results are in ")[1].split()[0])
    try:
        saved = SimResult.load(kept)
        assert saved.termination == "completed" and saved.t_end_s == pytest.approx(saved.t_s[-1])
        fresh = run_scenario(load_scenario(scenario))
        np.testing.assert_array_equal(saved.state, fresh.state)
    finally:
        shutil.rmtree(kept)


# -- damaged results ------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def results_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("results")
    s = load_scenario(HOVER)
    s = dataclasses.replace(s, sim=dataclasses.replace(s.sim, duration_s=0.2), metrics_from_s=0.0)
    run_scenario(s).save(d / "run")
    return d / "run"


def _damage(d: Path, how: str) -> None:
    ts, summary = d / "timeseries.parquet", d / "summary.json"
    if how == "truncated parquet":
        ts.write_bytes(ts.read_bytes()[:500])
    elif how == "empty parquet":
        ts.write_bytes(b"")
    elif how == "summary not json":
        summary.write_text('{"termination_reason": "compl')
    elif how == "summary not utf-8":
        summary.write_bytes(b"\xff\xfe{}")
    elif how == "summary a list":
        summary.write_text("[1, 2]")
    elif how == "summary without a key":
        data = json.loads(summary.read_text())
        del data["signal_names"]
        summary.write_text(json.dumps(data))
    elif how == "column dropped":
        pd.read_parquet(ts).drop(columns=["p_W_z_m"]).to_parquet(ts)
    elif how == "rows dropped":
        pd.read_parquet(ts).iloc[:-10].to_parquet(ts)
    elif how == "text in a column":
        df = pd.read_parquet(ts)
        df["p_W_z_m"] = "x"
        df.to_parquet(ts)
    elif how == "summary missing":
        summary.unlink()
    elif how == "summary nested too deep":
        summary.write_text("[" * 100_000 + "]" * 100_000)
    elif how == "end time huge":
        data = json.loads(summary.read_text())
        data["t_end_s"] = 1e300
        summary.write_text(json.dumps(data))
    elif how == "times not increasing":
        df = pd.read_parquet(ts)
        df["t_s"] = df["t_s"].to_numpy()[::-1]
        df.to_parquet(ts)


DAMAGE = {
    "truncated parquet": "timeseries.parquet is damaged: not a readable Parquet file",
    "empty parquet": "timeseries.parquet is damaged: not a readable Parquet file",
    "summary not json": "summary.json is damaged: not JSON",
    "summary not utf-8": "summary.json is damaged: not UTF-8 text",
    "summary a list": "summary.json is damaged: not a JSON object",
    "summary without a key": "summary.json is damaged: 'signal_names' is missing",
    "column dropped": "timeseries.parquet is damaged: lacks the columns ['p_W_z_m']",
    "rows dropped": "timeseries.parquet is damaged: has 91 rows where summary.json says 101",
    "text in a column": "timeseries.parquet is damaged: holds non-numeric data",
    "summary missing": "holds no summary.json: not a results directory",
    "summary nested too deep": "summary.json is damaged",
    "end time huge": "summary.json is damaged: 't_end_s' must be in [0, 1e+06], got 1e+300",
    "times not increasing": "timeseries.parquet is damaged: its t_s column is not a finite increasing time",
}


@pytest.mark.parametrize("how", list(DAMAGE))
def test_plot_on_damaged_results_names_the_file(tmp_path, results_dir, capsys, how):
    d = tmp_path / "run"
    shutil.copytree(results_dir, d)
    _damage(d, how)
    before = sorted(p.name for p in d.iterdir())
    assert main(["plot", str(d)]) == 2
    err = capsys.readouterr().err
    assert DAMAGE[how] in err and "Traceback" not in err
    assert sorted(p.name for p in d.iterdir()) == before
    with pytest.raises(ResultsError):
        SimResult.load(d)


def test_plot_draws_a_run_with_values_beyond_what_a_figure_can_show(tmp_path, results_dir, capsys):
    d = tmp_path / "run"
    shutil.copytree(results_dir, d)
    ts = d / "timeseries.parquet"
    df = pd.read_parquet(ts)
    df.loc[df.index[-5:], "p_W_z_m"] = 1e300  # a diverging run's last samples
    df.to_parquet(ts)
    assert main(["plot", str(d), "--out", str(tmp_path / "fig")]) == 0
    figures = sorted((tmp_path / "fig").glob("*.png"))
    assert figures and all(p.stat().st_size > 10_000 for p in figures)
    assert "Traceback" not in capsys.readouterr().err


def test_a_run_with_its_standard_streams_closed_still_saves(tmp_path):
    out = tmp_path / "o"
    cmd = " ".join(_cli("run", str(HOVER), "--out", str(out))) + " <&- >&- 2>&-"
    proc = subprocess.run(["sh", "-c", cmd], env=ENV, timeout=600)
    assert proc.returncode == 0
    assert SimResult.load(out).termination == "completed"


def test_plot_points_into_a_reproduction(tmp_path, results_dir, capsys):
    shutil.copytree(results_dir, tmp_path / "adaptive_st")
    assert main(["plot", str(tmp_path)]) == 2
    assert f"give one of them, e.g. {tmp_path / 'adaptive_st'}" in capsys.readouterr().err


# -- interrupted runs -----------------------------------------------------------------------------
class _PlainPython:
    """A Python object of the Controller protocol (not a compiled kind) around a compiled one."""

    def __init__(self, inner):
        self.inner, self.rate_hz, self.signal_names = inner, inner.rate_hz, inner.signal_names

    def reset(self, rng):
        self.inner.reset(rng)

    def update(self, t_s, y, ref):
        return self.inner.update(t_s, y, ref)

    def signals(self):
        return self.inner.signals()


@pytest.mark.parametrize("loop", ["compiled", "python controller"])
def test_a_stopped_run_keeps_exactly_what_it_flew(loop):
    from tricopter.sim.run import build_controller

    s = load_scenario(ROOT / "scenarios" / "wind_testbed_pid.toml")
    s = dataclasses.replace(s, sim=dataclasses.replace(s.sim, duration_s=4.0), metrics_from_s=0.0)

    def controller():
        c = build_controller(s)
        return c if loop == "compiled" else _PlainPython(c)

    full = run_scenario(s, controller=controller())
    polls = [0]

    def stop() -> bool:  # polled per chunk of 1 % (compiled) or per period (a Python controller)
        polls[0] += 1
        return polls[0] > (1200 if loop == "python controller" else 37)

    cut = run_scenario(s, controller=controller(), stop=stop)
    assert cut.termination == "interrupted" and 0.0 < cut.t_end_s < full.t_end_s
    n = cut.t_s.size - 1  # every row but the final one is a row of the full run
    np.testing.assert_array_equal(cut.state[:n], full.state[:n])
    np.testing.assert_array_equal(cut.command[:n], full.command[:n])
    assert cut.t_s[-1] == cut.t_end_s
    i = int(np.searchsorted(full.t_s, cut.t_end_s))
    np.testing.assert_allclose(cut.state[-1], full.state[i], rtol=0, atol=0)


def _long(tmp_path: Path, source: Path, duration_s: float) -> Path:
    """``source`` flown ``duration_s`` (long enough to interrupt a compiled run by hand)."""
    text = source.read_text()
    lines = [f"duration_s = {duration_s}" if line.startswith("duration_s") else line for line in text.splitlines()]
    out = tmp_path / source.name
    out.write_text("\n".join(lines) + "\n")
    return out


def _wait_for_line(proc: subprocess.Popen, needle: str, timeout_s: float = 120.0) -> str:
    seen = ""
    t0 = time.monotonic()
    while needle not in seen:
        line = proc.stderr.readline()
        if not line and proc.poll() is not None:
            raise AssertionError(f"ended first ({proc.returncode}): {seen}")
        seen += line
        if time.monotonic() - t0 > timeout_s:
            raise AssertionError(f"timed out: {seen}")
    return seen


def test_ctrl_c_on_run_saves_the_run_so_far(tmp_path):
    out = tmp_path / "o"
    proc = subprocess.Popen(
        _cli("run", str(_long(tmp_path, HOVER, 3000.0)), "--out", str(out), "--no-figures"),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=ENV,
        preexec_fn=signals_as_from_a_terminal,
    )
    seen = _wait_for_line(proc, "20 %")
    proc.send_signal(signal.SIGINT)
    _, rest = proc.communicate(timeout=60)
    err = seen + rest
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "interrupted at t = " in err and f"saved in {out}" in err
    saved = SimResult.load(out)
    assert saved.termination == "interrupted" and 600.0 <= saved.t_end_s < 3000.0
    assert saved.t_s[-1] == pytest.approx(saved.t_end_s)


def test_ctrl_c_on_reproduce_stops_both_processes_cleanly(tmp_path):
    out = tmp_path / "o"
    proc = subprocess.Popen(
        _cli("reproduce", "jin2017", "--out", str(out), "--scenario", str(_long(tmp_path, EXPERIMENT, 4000.0))),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=ENV,
        preexec_fn=signals_as_from_a_terminal,
        start_new_session=True,
    )
    seen = _wait_for_line(proc, "10 %")
    os.killpg(proc.pid, signal.SIGINT)  # as a terminal's Ctrl-C: the whole process group
    _, rest = proc.communicate(timeout=60)
    err = seen + rest
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "KeyboardInterrupt" not in err
    assert "interrupted (adaptive_st at t = " in err and "nothing written" in err
    assert not out.exists()


def test_a_closed_pipe_ends_quietly(tmp_path):
    for args in (("trim", "--vehicle", "jin2017"), ("validate", str(HOVER))):
        proc = subprocess.Popen(_cli(*args), stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=ENV)
        proc.stdout.close()  # the reader is gone before the first line
        err = proc.stderr.read().decode()
        proc.wait(timeout=60)
        assert proc.returncode == 141, err
        assert "Traceback" not in err and "BrokenPipeError" not in err


def test_rounded_limits_show_which_side_they_are_on():
    assert shown_beyond(3200.0004, 3200.0) == "3200.0004"
    assert shown_beyond(3199.9996, 3200.0) == "3199.9996"
    assert shown_beyond(3500.0, 3200.0) == "3500"
    assert shown_beyond(-30.00001, -30.0) == "-30.00001"
