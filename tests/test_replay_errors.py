"""A corpus of bad inputs against ``tricopter replay`` and ``tricopter sweep-run``, and the
temporary files a killed writer leaves.

Each case copies a saved run and a finished sweep (made once for the module) into a fresh
directory, breaks what it is about, runs the command line in this process and checks: exit 2,
the option (or file) named with its value and the allowed range, no traceback, and nothing
written. Rendering and flying are replaced by a tripwire in the corpus, so "refused before any
frame is drawn / anything is flown" is checked, not assumed.

The temporary files: a writer killed mid-write leaves its temporary file; the next run of the
same command removes what a dead writer left and nothing of a live one.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from corpus import assert_refused, changed, cli, files, write
from helpers import signals_as_from_a_terminal
from test_outputs import _without_root_override
from tricopter.sim.run import run_scenario
from tricopter.sim.scenario import scenario_from_table
from tricopter.sweep import load_sweep, run_sweep

ENV = {**os.environ, "PYTHONWARNINGS": "ignore"}
SCENARIO = {
    "duration_s": 0.5,
    "mount": "testbed",
    "seed": 1,
    "vehicle": {"preset": "jin2017"},
    "controller": {"kind": "cascaded_pid"},
    "reference": {"altitude_m": 1.0},
    "initial": {"position_m": [0.0, 0.0, 1.0]},
    "disturbances": [{"type": "push", "start_s": 0.05, "end_s": 0.1, "torque_B_Nm": [0.1, 0.0, 0.0]}],
}
SWEEP = {
    "scenario": "s.toml",
    "controllers": ["cascaded_pid", "adaptive_st"],
    "n_runs": 2,
    "seed": 3,
    "chunk_size": 1,
    "uncertain": {"mass": {"low": 0.9, "high": 1.1}},
}


@pytest.fixture(scope="module")
def made(tmp_path_factory) -> Path:
    """``run`` (a 0.5 s flight saved as ``tricopter run`` saves it) and ``sweep`` (finished, 2 x 2 runs)."""
    root = tmp_path_factory.mktemp("made")
    write(root / "s.toml", SCENARIO)
    run_scenario(scenario_from_table(SCENARIO, source="s.toml")).save(root / "run")
    write(root / "sw.toml", SWEEP)
    run_sweep(load_sweep(root / "sw.toml"), root / "sweep", workers=1, show_progress=False)
    return root


@pytest.fixture
def case(made, tmp_path) -> Path:
    """A fresh directory holding copies of ``run`` and ``sweep``."""
    shutil.copytree(made / "run", tmp_path / "run")
    shutil.copytree(made / "sweep", tmp_path / "sweep")
    return tmp_path


@pytest.fixture
def tripwire(monkeypatch):
    """Drawing a frame or flying a run fails the case: refusals come before any work."""

    def drawn(*args, **kwargs):
        raise AssertionError("a frame was drawn for a refused replay")

    def flown(*args, **kwargs):
        raise AssertionError("a run was flown for a refused sweep-run")

    monkeypatch.setattr("tricopter.replay.animation.ReplayFigure.__init__", drawn)
    monkeypatch.setattr("tricopter.replay.recording.write_rrd", drawn)
    monkeypatch.setattr("tricopter.sweep.again.simulate_batch", flown)


def _json(path: Path, edit) -> None:
    path.write_text(json.dumps(edit(json.loads(path.read_text()))))


def _parquet(path: Path, edit) -> None:
    edit(pd.read_parquet(path)).to_parquet(path, index=False)


def _truncate(path: Path) -> None:
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])


def _summary(t: Path, **changes) -> None:
    _json(t / "run" / "summary.json", lambda s: changed(s, changes))


def _no_ffmpeg(monkeypatch) -> None:
    import matplotlib

    monkeypatch.setitem(matplotlib.rcParams, "animation.ffmpeg_path", "no-such-ffmpeg-here")


def _no_rerun(monkeypatch) -> None:
    monkeypatch.setitem(sys.modules, "rerun", None)  # as if rerun-sdk were not installed


# -- replay: options (name, setup(tmp) or None, extra argv, needles, monkeypatch or None) ------------
GIF = ["replay", "run", "--format", "gif", "--quiet"]
REPLAY_OPTION_CASES = [
    ("fps zero", None, ["--fps", "0"], ["--fps: must be a finite number in (0, 120], got 0"], None),
    ("fps too high", None, ["--fps", "500"], ["--fps: must be a finite number in (0, 120], got 500"], None),
    ("fps nan", None, ["--fps", "nan"], ["--fps: must be a finite number in (0, 120]", "nan"], None),
    ("fps text", None, ["--fps", "fast"], ["--fps: must be a finite number", "'fast'"], None),
    ("speed zero", None, ["--speed", "0"], ["--speed: must be a finite number in (0, 100], got 0"], None),
    ("speed negative", None, ["--speed", "-1"], ["--speed: must be a finite number in (0, 100], got -1"], None),
    ("speed too high", None, ["--speed", "1000"], ["--speed: must be a finite number in (0, 100], got 1000"], None),
    ("speed inf", None, ["--speed", "inf"], ["--speed: must be a finite number in (0, 100]", "inf"], None),
    (
        "speed tiny: frames without bound",
        None,
        ["--speed", "1e-9"],
        ["--fps 25", "--speed 1e-09", "frames", "at most", "--from-s/--to-s"],
        None,
    ),
    (
        "fps high and speed low: too many frames",
        None,
        ["--fps", "120", "--speed", "0.005"],
        ["--fps 120", "--speed 0.005", "12001 frames", "at most"],
        None,
    ),
    (
        "too many frames in a window",
        None,
        ["--fps", "120", "--speed", "0.002", "--from-s", "0.1", "--to-s", "0.3"],
        ["--fps 120", "--speed 0.002", "0.1 to 0.3 s", "12001 frames", "at most"],
        None,
    ),
    ("window empty", None, ["--from-s", "0.3", "--to-s", "0.3"], ["--from-s = 0.3", "--to-s = 0.3", "from < to"], None),
    (
        "window reversed",
        None,
        ["--from-s", "0.4", "--to-s", "0.2"],
        ["--from-s = 0.4", "--to-s = 0.2", "from < to"],
        None,
    ),
    ("from after the end", None, ["--from-s", "5"], ["--from-s = 5", "0.5"], None),
    ("to after the end", None, ["--to-s", "5"], ["--to-s = 5", "0.5"], None),
    ("to at the start", None, ["--to-s", "0"], ["--to-s = 0", "0.5"], None),
    ("window beyond the run", None, ["--from-s", "2", "--to-s", "3"], ["--from-s = 2", "--to-s = 3", "0.5"], None),
    ("from negative", None, ["--from-s", "-1"], ["--from-s: must be a finite number >= 0, got -1"], None),
    ("to nan", None, ["--to-s", "nan"], ["--to-s: must be a finite number >= 0", "nan"], None),
    ("format unknown", None, ["--format", "webm"], ["--format", "invalid choice: 'webm'"], None),
    ("mp4 without ffmpeg", None, ["--format", "mp4"], ["--format mp4 needs ffmpeg", "--format gif"], _no_ffmpeg),
    ("rrd without rerun-sdk", None, ["--format", "rrd"], ["--format rrd needs rerun-sdk", "--format gif"], _no_rerun),
    ("out empty", None, ["--out", ""], ["--out", "got ''"], None),
    (
        "out under a file",
        lambda t: write(t / "f.txt", "x"),
        ["--out", "f.txt/r.gif"],
        ["--out", "f.txt is an existing file, not a directory"],
        None,
    ),
    ("out of another kind", None, ["--out", "r.png"], ["--out = 'r.png'", ".rrd, .gif or .mp4"], None),
    ("out of another format", None, ["--out", "r.mp4"], ["--out = 'r.mp4'", "--format gif"], None),
    ("out with a NUL", None, ["--out", "a\x00b.gif"], ["--out", "NUL"], None),
    (
        "out names a directory",
        lambda t: (t / "d.gif").mkdir(),
        ["--out", "d.gif"],
        ["--out", "d.gif is a directory"],
        None,
    ),
    (
        "out of mp4 without ffmpeg",
        None,
        ["--out", "r.mp4", "--format", "mp4"],
        ["--format mp4 needs ffmpeg"],
        _no_ffmpeg,
    ),
    (
        "default place taken by a directory",
        lambda t: (t / "run" / "replay.gif").mkdir(),
        [],
        ["run/replay.gif is a directory", "--out"],
        None,
    ),
    ("scenario missing", None, ["--scenario", "nope.toml"], ["--scenario", "nope.toml", "cannot read file"], None),
    (
        "scenario invalid",
        lambda t: write(t / "bad.toml", changed(SCENARIO, {"mount": "ceiling"})),
        ["--scenario", "bad.toml"],
        ["--scenario", "bad.toml", "mount must be one of"],
        None,
    ),
    ("unknown option", None, ["--fast"], ["unrecognized arguments: --fast"], None),
]


@pytest.mark.parametrize(
    ("name", "setup", "extra", "needles", "patch"), REPLAY_OPTION_CASES, ids=[c[0] for c in REPLAY_OPTION_CASES]
)
def test_replay_options(case, tripwire, monkeypatch, capsys, name, setup, extra, needles, patch):
    if setup is not None:
        setup(case)
    if patch is not None:
        patch(monkeypatch)
    argv = [*GIF, *extra]
    if "--format" in extra:  # the case's own format
        argv = ["replay", "run", "--quiet", *extra]
    before = files(case)
    code, _, err = cli(argv, case, monkeypatch, capsys)
    assert_refused(code, err, needles, before, case)


def test_replay_without_a_directory(case, tripwire, monkeypatch, capsys):
    before = files(case)
    code, _, err = cli(["replay"], case, monkeypatch, capsys)
    assert_refused(code, err, ["the following arguments are required: dir"], before, case)


def test_the_frame_bound_is_the_named_limit_at_its_edge(made):
    from tricopter.replay import MAX_FRAMES
    from tricopter.replay.flight import load_flight

    fps = 120.0
    speed = 0.5 * fps / (MAX_FRAMES - 1)  # the whole 0.5 s run in MAX_FRAMES frames
    assert MAX_FRAMES - 1 <= load_flight(made / "run", fps=fps, speed=speed).n_frames <= MAX_FRAMES
    with pytest.raises(ValueError, match=f"at most {MAX_FRAMES}") as exc:
        load_flight(made / "run", fps=fps, speed=speed / 1.01)
    assert f"{math.floor(0.5 * fps / (speed / 1.01) + 1e-9) + 1} frames" in str(exc.value)


# -- replay: run directories (name, setup(tmp), RUN_DIR, needles) ----------------------------------
def _without(name: str):
    return lambda t: (t / "run" / name).unlink()


def _drop_column(col: str):
    return lambda t: _parquet(t / "run" / "timeseries.parquet", lambda df: df.drop(columns=[col]))


def _no_rows(t: Path) -> None:
    _parquet(t / "run" / "timeseries.parquet", lambda df: df.iloc[0:0])
    _summary(t, n_samples=0)


def _parent_of_runs(t: Path) -> None:
    shutil.copytree(t / "run", t / "parent" / "a")


REPLAY_DIR_CASES = [
    ("missing", None, "nope", ["nope does not exist"]),
    ("a file", lambda t: write(t / "f.txt", "x"), "f.txt", ["f.txt is a file, not a results directory"]),
    ("empty", lambda t: (t / "empty").mkdir(), "empty", ["empty holds no summary.json and no timeseries.parquet"]),
    ("a directory of runs", _parent_of_runs, "parent", ["parent holds no", "give one of them, e.g. parent/a"]),
    ("a sweep's directory", None, "sweep", ["sweep is a sweep's directory", "tricopter sweep-run sweep"]),
    ("no timeseries", _without("timeseries.parquet"), "run", ["run holds no timeseries.parquet"]),
    ("no summary", _without("summary.json"), "run", ["run holds no summary.json"]),
    (
        "timeseries truncated",
        lambda t: _truncate(t / "run" / "timeseries.parquet"),
        "run",
        ["run/timeseries.parquet is damaged: not a readable Parquet file"],
    ),
    (
        "timeseries emptied",
        lambda t: write(t / "run" / "timeseries.parquet", b""),
        "run",
        ["run/timeseries.parquet is damaged"],
    ),
    (
        "timeseries of text",
        lambda t: write(t / "run" / "timeseries.parquet", "t_s,p_W_z_m\n0,1\n"),
        "run",
        ["run/timeseries.parquet is damaged"],
    ),
    ("timeseries lost a column", _drop_column("p_W_z_m"), "run", ["run/timeseries.parquet is damaged", "p_W_z_m"]),
    ("timeseries without rows", _no_rows, "run", ["run/timeseries.parquet has no samples to replay"]),
    (
        "summary not JSON",
        lambda t: write(t / "run" / "summary.json", "{not json"),
        "run",
        ["run/summary.json is damaged: not JSON"],
    ),
    ("summary truncated", lambda t: _truncate(t / "run" / "summary.json"), "run", ["run/summary.json is damaged"]),
    (
        "summary of other rows",
        lambda t: _summary(t, n_samples=3),
        "run",
        ["run/timeseries.parquet is damaged: has", "rows where summary.json says 3"],
    ),
    ("summary without scenario", lambda t: _summary(t, scenario={}), "run", ["names no scenario", "--scenario FILE"]),
    (
        "summary scenario with a vehicle file gone",
        lambda t: _summary(t, **{"scenario.vehicle": {"file": "gone.toml"}}),
        "run",
        ["run/summary.json: cannot resolve the vehicle", "gone.toml", "--scenario FILE"],
    ),
    (
        "summary scenario invalid",
        lambda t: _summary(t, **{"scenario.controller.kind": "mpc"}),
        "run",
        ["run/summary.json: cannot resolve the vehicle", "controller.kind", "--scenario FILE"],
    ),
    (
        "summary sweep run not a table",
        lambda t: _summary(t, **{"metrics.sweep_run": 3}),
        "run",
        ["run/summary.json is damaged", "metrics.sweep_run"],
    ),
    (
        "summary factor unknown",
        lambda t: _summary(t, **{"metrics.sweep_run": {"factors": {"colour": 2.0}}}),
        "run",
        ["run/summary.json is damaged", "metrics.sweep_run.factors", "'colour'"],
    ),
    (
        "summary factor negative",
        lambda t: _summary(t, **{"metrics.sweep_run": {"factors": {"mass": -1.0}}}),
        "run",
        ["run/summary.json is damaged", "metrics.sweep_run.factors.mass", "-1"],
    ),
    ("NUL in the name", None, "a\x00b", ["cannot read", "NUL"]),
    ("name too long", None, "x" * 300, ["cannot read", "too long"]),
]


@pytest.mark.parametrize(
    ("name", "setup", "run_dir", "needles"), REPLAY_DIR_CASES, ids=[c[0] for c in REPLAY_DIR_CASES]
)
def test_replay_run_directories(case, tripwire, monkeypatch, capsys, name, setup, run_dir, needles):
    if setup is not None:
        setup(case)
    before = files(case)
    code, _, err = cli(["replay", run_dir, "--format", "gif", "--quiet"], case, monkeypatch, capsys)
    assert_refused(code, err, needles, before, case)


# -- unwritable places (the permission bits hold for root only without CAP_DAC_OVERRIDE) -----------
def _as_a_user(argv: list[str], cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run(
        [*_without_root_override(), sys.executable, "-m", "tricopter.cli", *argv],
        cwd=cwd,
        capture_output=True,
        text=True,
        env=ENV,
        preexec_fn=signals_as_from_a_terminal,
        timeout=300,
    )


UNWRITABLE_CASES = [
    (
        "replay of a run in a read-only directory",
        ["replay", "ro", "--format", "gif"],
        ["ro", "permission denied", "--out"],
    ),
    (
        "replay --out in a read-only directory",
        ["replay", "run", "--out", "ro/r.gif"],
        ["--out", "ro", "permission denied"],
    ),
    (
        "sweep-run --out in a read-only directory",
        ["sweep-run", "sweep", "--controller", "cascaded_pid", "--run", "0", "--out", "ro/again"],
        ["--out cannot create ro/again in", "permission denied"],
    ),
]


@pytest.mark.parametrize(("name", "argv", "needles"), UNWRITABLE_CASES, ids=[c[0] for c in UNWRITABLE_CASES])
def test_unwritable_places_are_refused_before_any_work(case, name, argv, needles):
    ro = case / "ro"
    shutil.copytree(case / "run", ro)
    ro.chmod(0o555)
    try:
        before = files(case)
        done = _as_a_user(argv, case)
        assert_refused(done.returncode, done.stderr, needles, before, case)
        assert " %" not in done.stderr  # no progress bar: no frame was drawn
    finally:
        ro.chmod(0o755)


# -- sweep-run (name, setup(tmp) or None, argv changes, needles) ------------------------------------
def _sweep_json(**changes):
    return lambda t: _json(t / "sweep" / "sweep.json", lambda s: changed(s, changes))


def _runs(edit):
    return lambda t: _parquet(t / "sweep" / "runs.parquet", edit)


def _again(**given) -> list[str]:
    args = {"dir": "sweep", "--controller": "cascaded_pid", "--run": "0", "--out": "again", **given}
    argv = ["sweep-run", args.pop("dir")]
    for option, value in args.items():
        if value is not None:
            argv += [option, value]
    return argv


def _tamper_factor(df: pd.DataFrame) -> pd.DataFrame:
    df = df.copy()
    df.loc[0, "f_mass"] = 1.0
    return df


SWEEP_RUN_CASES = [
    (
        "controller not the sweep's",
        None,
        _again(**{"--controller": "lqg"}),
        ["--controller = 'lqg' must be one of the sweep's ['cascaded_pid', 'adaptive_st']"],
    ),
    ("controller empty", None, _again(**{"--controller": ""}), ["--controller = '' must be one of the sweep's"]),
    (
        "controller missing",
        None,
        _again(**{"--controller": None}),
        ["the following arguments are required: --controller"],
    ),
    ("run beyond", None, _again(**{"--run": "2"}), ["--run = 2 must be a run of the sweep: an integer in [0, 1]"]),
    ("run negative", None, _again(**{"--run": "-1"}), ["--run: must be an integer >= 0, got -1"]),
    ("run text", None, _again(**{"--run": "x"}), ["--run: must be an integer >= 0, got 'x'"]),
    ("run fraction", None, _again(**{"--run": "1.5"}), ["--run: must be an integer >= 0, got '1.5'"]),
    ("run huge", None, _again(**{"--run": str(10**30)}), ["--run = 1" + "0" * 30, "[0, 1]"]),
    ("dir missing", None, _again(dir="nope"), ["nope does not exist"]),
    (
        "dir a file",
        lambda t: write(t / "f.txt", "x"),
        _again(dir="f.txt"),
        ["f.txt is a file, not a sweep's directory"],
    ),
    ("dir empty", lambda t: (t / "empty").mkdir(), _again(dir="empty"), ["empty is not a finished sweep: sweep.json"]),
    ("dir a run", None, _again(dir="run"), ["run is not a finished sweep: sweep.json is missing"]),
    (
        "sweep unfinished",
        lambda t: (t / "sweep" / "runs.parquet").unlink(),
        _again(),
        ["sweep is not a finished sweep: runs.parquet is missing"],
    ),
    (
        "sweep.json not JSON",
        lambda t: write(t / "sweep" / "sweep.json", "{"),
        _again(),
        ["sweep/sweep.json is damaged"],
    ),
    ("sweep.json empty", lambda t: write(t / "sweep" / "sweep.json", ""), _again(), ["sweep/sweep.json is damaged"]),
    ("sweep.json a list", lambda t: write(t / "sweep" / "sweep.json", "[]"), _again(), ["sweep/sweep.json is damaged"]),
    ("sweep.json sweep not a table", _sweep_json(sweep=[1, 2]), _again(), ["sweep/sweep.json is damaged", "'sweep'"]),
    ("sweep.json source not text", _sweep_json(source=3), _again(), ["sweep/sweep.json is damaged", "'source'"]),
    (
        "sweep.json holds an invalid sweep",
        _sweep_json(**{"sweep.n_runs": 0}),
        _again(),
        ["sweep/sweep.json", "n_runs must be an integer in [1, 1e+07], got 0"],
    ),
    (
        "sweep.json names a scenario gone",
        _sweep_json(source="/nowhere/at/all/sw.toml"),
        _again(),
        ["sweep/sweep.json: the sweep it names cannot be rebuilt here", "cannot read file"],
    ),
    (
        "runs.parquet truncated",
        lambda t: _truncate(t / "sweep" / "runs.parquet"),
        _again(),
        ["sweep/runs.parquet cannot be read"],
    ),
    ("runs.parquet emptied", lambda t: write(t / "sweep" / "runs.parquet", b""), _again(), ["sweep/runs.parquet"]),
    (
        "runs.parquet without its run column",
        _runs(lambda df: df.drop(columns=["run"])),
        _again(),
        ["sweep/runs.parquet is damaged", "lacks the columns ['run']"],
    ),
    (
        "runs.parquet without its controller column",
        _runs(lambda df: df.drop(columns=["controller"])),
        _again(),
        ["sweep/runs.parquet is damaged", "lacks the columns ['controller']"],
    ),
    (
        "runs.parquet with runs as text",
        _runs(lambda df: df.assign(run=df["run"].astype(str))),
        _again(),
        ["sweep/runs.parquet is damaged", "its run column"],
    ),
    (
        "runs.parquet lost a row",
        _runs(lambda df: df[~((df["controller"] == "cascaded_pid") & (df["run"] == 1))]),
        _again(**{"--run": "1"}),
        ["sweep/runs.parquet holds no row of cascaded_pid run 1"],
    ),
    (
        "runs.parquet without the controller's rows",
        _runs(lambda df: df[df["controller"] != "cascaded_pid"]),
        _again(),
        ["sweep/runs.parquet holds no ", "cascaded_pid"],
    ),
    ("runs.parquet of other factors", _runs(_tamper_factor), _again(), ["does not match its sweep.json"]),
    ("out missing", None, _again(**{"--out": None}), ["the following arguments are required: --out"]),
    ("out empty", None, _again(**{"--out": ""}), ["--out must name a directory, got ''"]),
    (
        "out a file",
        lambda t: write(t / "f.txt", "x"),
        _again(**{"--out": "f.txt"}),
        ["--out", "f.txt is an existing file, not a directory"],
    ),
    (
        "out under a file",
        lambda t: write(t / "f.txt", "x"),
        _again(**{"--out": "f.txt/again"}),
        ["--out cannot create f.txt/again", "is a file, not a directory"],
    ),
    ("out with a NUL", None, _again(**{"--out": "a\x00b"}), ["--out must be a usable path", "NUL"]),
    ("out the sweep itself", None, _again(**{"--out": "sweep"}), ["--out", "sweep holds a sweep (sweep.json)"]),
]


@pytest.mark.parametrize(("name", "setup", "argv", "needles"), SWEEP_RUN_CASES, ids=[c[0] for c in SWEEP_RUN_CASES])
def test_sweep_run(case, tripwire, monkeypatch, capsys, name, setup, argv, needles):
    if setup is not None:
        setup(case)
    before = files(case)
    code, _, err = cli(argv, case, monkeypatch, capsys)
    assert_refused(code, err, needles, before, case)


# -- temporary files: a dead writer's removed by the next run, a live writer's left alone -----------
_DIES = """
import os, signal, sys
from pathlib import Path
from tricopter.outputs import temporary_beside
with temporary_beside(Path(sys.argv[1]), sys.argv[2]) as (tmp, fd):
    os.write(fd, b"half of it")
    print(tmp, flush=True)
    os.kill(os.getpid(), signal.SIGKILL)
"""


def _dead_writer(target: Path, suffix: str = "") -> Path:
    """The temporary file of a writer of ``target`` that was SIGKILLed mid-write."""
    done = subprocess.run([sys.executable, "-c", _DIES, str(target), suffix], capture_output=True, text=True, env=ENV)
    assert done.returncode == -signal.SIGKILL, done.stderr
    left = Path(done.stdout.strip())
    assert left.is_file() and left.parent == target.parent
    return left


def _live_writer(target: Path, suffix: str = ""):
    from tricopter.outputs import temporary_beside

    return temporary_beside(target, suffix)


def _wait_for(predicate, proc: subprocess.Popen, timeout_s: float = 60.0) -> None:
    t0 = time.monotonic()
    while not predicate():
        if proc.poll() is not None:
            raise AssertionError(f"the process ended first: {proc.returncode} {proc.stderr.read()}")
        if time.monotonic() - t0 > timeout_s:
            raise AssertionError("timed out")
        time.sleep(0.05)


def test_a_replay_killed_mid_render_leaves_a_temporary_that_the_next_replay_removes(case, monkeypatch, capsys):
    run = case / "run"
    proc = subprocess.Popen(  # 1251 frames: minutes of drawing, killed long before
        [sys.executable, "-m", "tricopter.cli", "replay", "run", "--format", "gif", "--speed", "0.01", "--quiet"],
        cwd=case,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=ENV,
    )
    try:
        _wait_for(lambda: any(run.glob(".replay.gif*")), proc)
    finally:
        proc.kill()
        proc.communicate(timeout=60)
    left = list(run.glob(".replay.gif*"))
    assert left and not (run / "replay.gif").exists()
    code, _, err = cli(["replay", "run", "--format", "gif", "--fps", "2", "--quiet"], case, monkeypatch, capsys)
    assert code == 0, err
    assert (run / "replay.gif").is_file()
    assert not [p for p in left if p.exists()]
    assert not list(run.glob(".replay*"))


def test_the_next_replay_removes_dead_writers_temporaries_and_leaves_a_live_ones(case, monkeypatch, capsys):
    run = case / "run"
    dead = _dead_writer(run / "replay.gif", ".gif")
    dead_rrd = _dead_writer(run / "replay.rrd", ".rrd")
    legacy = write(run / ".replay.gif.tmp.gif", b"")  # the name of versions that did not lock it
    with _live_writer(run / "replay.gif", ".gif") as (live, _):
        code, _, err = cli(["replay", "run", "--format", "gif", "--fps", "2", "--quiet"], case, monkeypatch, capsys)
        assert code == 0, err
        assert live.is_file()  # a concurrent replay's, still being written
        assert not dead.exists() and not dead_rrd.exists() and not legacy.exists()
    assert not live.exists()  # its writer removed it on the way out
    assert (run / "replay.gif").is_file()


def _chunk_dir(t: Path) -> Path:
    return t / "sweep" / "chunks" / "cascaded_pid"


def test_a_resumed_sweep_removes_every_temporary_a_killed_sweep_left(case, made):
    chunks = _chunk_dir(case)
    left = [
        _dead_writer(chunks / "00000000-00000001.parquet"),
        _dead_writer(case / "sweep" / "runs.parquet"),
        write(chunks / ".00000001-00000002.parquet.k3j9x0qa.tmp", b"PAR1"),  # older versions' names
        write(chunks / "00000001-00000002.parquet.tmp", b"PAR1"),
    ]
    notes: list[str] = []
    summary = run_sweep(
        load_sweep(made / "sw.toml"), case / "sweep", workers=1, show_progress=False, notify=notes.append
    )
    assert summary["complete"]
    assert not [p for p in left if p.exists()]
    assert not list((case / "sweep").rglob("*.tmp"))
    pd.testing.assert_frame_equal(
        pd.read_parquet(case / "sweep" / "runs.parquet"), pd.read_parquet(made / "sweep" / "runs.parquet")
    )


def test_a_sweep_refused_by_a_live_one_leaves_its_temporaries(case, made, monkeypatch, capsys):
    from tricopter.sweep.store import sweep_lock

    with sweep_lock(case / "sweep", notify=lambda text: None):
        with _live_writer(_chunk_dir(case) / "00000000-00000001.parquet") as (live, _):
            before = files(case)
            code, _, err = cli(["sweep", str(made / "sw.toml"), "--out", "sweep", "--quiet"], case, monkeypatch, capsys)
            assert code == 2 and "is in use by another sweep" in err, err
            assert live.is_file() and files(case) == before


def test_without_file_locks_a_temporary_is_judged_by_its_writers_pid(case, made, monkeypatch):
    import errno
    import fcntl

    chunks = _chunk_dir(case)
    dead = _dead_writer(chunks / "00000000-00000001.parquet")
    legacy = write(chunks / ".00000001-00000002.parquet.k3j9x0qa.tmp", b"PAR1")  # no pid: cannot be judged

    def no_locks(fd, op):
        raise OSError(errno.ENOLCK, "No locks available")

    monkeypatch.setattr(fcntl, "flock", no_locks)
    with _live_writer(chunks / "00000001-00000002.parquet") as (live, _):  # this process: alive
        notes: list[str] = []
        run_sweep(load_sweep(made / "sw.toml"), case / "sweep", workers=1, show_progress=False, notify=notes.append)
        assert any("cannot lock" in n for n in notes)
        assert live.is_file() and legacy.is_file()
        assert not dead.exists()


@pytest.mark.parametrize("command", ["sweep-run", "run"])
def test_a_results_directory_loses_a_dead_writers_temporaries_on_the_next_save(case, monkeypatch, capsys, command):
    out = case / "again"
    out.mkdir()
    dead = _dead_writer(out / "timeseries.parquet")
    with _live_writer(out / "summary.json") as (live, _):
        if command == "run":
            write(case / "s.toml", SCENARIO)
            argv = ["run", "s.toml", "--out", "again", "--no-figures", "--quiet"]
        else:
            argv = [*_again(), "--no-figures"]
        code, _, err = cli(argv, case, monkeypatch, capsys)
        assert code == 0, err
        assert live.is_file() and not dead.exists()
    assert (out / "timeseries.parquet").is_file() and not list(out.glob(".*tmp*"))


def test_a_replay_that_cannot_be_written_after_the_checks_goes_to_a_temporary_directory(case, monkeypatch, capsys):
    import errno

    from tricopter.replay.animation import ReplayFigure

    run = case / "run"
    write_frames = ReplayFigure.write

    def disk_full_in_the_run(self, path, fmt, progress=None):
        if Path(path).parent == run:
            raise OSError(errno.ENOSPC, "No space left on device")
        return write_frames(self, path, fmt, progress)

    monkeypatch.setattr(ReplayFigure, "write", disk_full_in_the_run)
    code, out, err = cli(["replay", "run", "--format", "gif", "--fps", "2", "--quiet"], case, monkeypatch, capsys)
    assert code == 1, err
    assert "error: cannot write run/replay.gif: No space left on device; the replay is in " in err
    where = Path(err.split("the replay is in ")[1].strip())
    try:
        assert where.name == "replay.gif" and where.is_file() and where.stat().st_size > 0
        assert f"wrote {where}" in out
        assert sorted(p.name for p in run.iterdir()) == ["summary.json", "timeseries.parquet"]  # no part left
    finally:
        shutil.rmtree(where.parent)
