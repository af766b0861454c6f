"""Sweeps against faults and each other: Ctrl-C, SIGKILL, damaged chunks, two processes, stale locks.

Every test compares rows with those of an uninterrupted sweep of the same file, so "resumes
exactly" means the same ``runs.parquet``, not merely a complete one.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
import tomli_w

from helpers import signals_as_from_a_terminal
from tricopter.experiments.jin2017 import experiment_table, shorten
from tricopter.sweep import load_sweep, run_sweep
from tricopter.sweep.store import sweep_lock

ROOT = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "PYTHONWARNINGS": "ignore"}
FLIGHT_S = 100.0  # long enough (tens of ms per run) that a signal lands mid-sweep


def _sweep_file(tmp: Path, *, n_runs: int, duration_s: float, seed: int = 11, name: str = "sweep.toml") -> Path:
    scenario = {**shorten(experiment_table("cascaded_pid"), duration_s), "seed": 2}
    (tmp / "scenario.toml").write_bytes(tomli_w.dumps(scenario).encode())
    table = {
        "scenario": "scenario.toml",
        "controllers": ["cascaded_pid"],
        "n_runs": n_runs,
        "seed": seed,
        "chunk_size": 2,
        "uncertain": {
            "thrust_coeff": {"low": 0.8, "high": 1.2},
            "mass": {"low": 0.9, "high": 1.1},
        },
        "metrics": {"windows": {"all": [1.0, duration_s]}},
        "success": {"all.roll_deg.max_abs": 2.0},
    }
    path = tmp / name
    path.write_bytes(tomli_w.dumps(table).encode())
    return path


def _cli(*args: str) -> list[str]:
    return [sys.executable, "-m", "tricopter.cli", *args]


def _wait_for(predicate, timeout_s: float = 120.0, proc: subprocess.Popen | None = None) -> None:
    t0 = time.monotonic()
    while not predicate():
        if proc is not None and proc.poll() is not None:
            raise AssertionError(f"the process ended first: {proc.returncode} {proc.stderr.read()}")
        if time.monotonic() - t0 > timeout_s:
            raise AssertionError("timed out")
        time.sleep(0.02)


def _chunks(out: Path) -> list[Path]:
    return sorted((out / "chunks").rglob("*.parquet"))


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """An uninterrupted sweep: its file and rows."""
    tmp = tmp_path_factory.mktemp("reference")
    path = _sweep_file(tmp, n_runs=24, duration_s=FLIGHT_S)
    run_sweep(load_sweep(path), tmp / "out", workers=1, show_progress=False)
    return path, pd.read_parquet(tmp / "out" / "runs.parquet")


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM, signal.SIGKILL])
def test_a_signal_mid_sweep_then_resume_equals_an_uninterrupted_sweep(tmp_path, reference, sig):
    path, rows = reference
    out = tmp_path / "out"
    proc = subprocess.Popen(
        _cli("sweep", str(path), "--out", str(out), "--workers", "1", "--quiet"),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=ENV,
        preexec_fn=signals_as_from_a_terminal,
    )
    _wait_for(lambda: len(_chunks(out)) >= 2, proc=proc)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=60)
    kept = len(_chunks(out))
    assert 2 <= kept < 12, "the signal came too late to test anything"
    assert "Traceback" not in err
    if sig == signal.SIGKILL:
        assert proc.returncode == -signal.SIGKILL
    else:
        assert proc.returncode == 130, err
        saved = int(err.split("interrupted: ")[1].split(" of ")[0])
        assert saved == 2 * kept and "of 24 runs saved" in err and "run the same command to resume" in err
    again = subprocess.run(
        _cli("sweep", str(path), "--out", str(out), "--workers", "1", "--quiet"),
        capture_output=True,
        text=True,
        env=ENV,
        preexec_fn=signals_as_from_a_terminal,
    )
    assert again.returncode == 0, again.stderr
    if sig == signal.SIGKILL:  # its lock was never released by itself: the kernel did
        assert "stopped without finishing" in again.stderr
    pd.testing.assert_frame_equal(pd.read_parquet(out / "runs.parquet"), rows)
    assert not list(out.rglob("*.tmp"))


def _rewrite(path: Path, transform) -> None:
    table = pq.read_table(path)
    pq.write_table(transform(table).replace_schema_metadata(table.schema.metadata), path)


def test_damaged_chunks_are_found_and_flown_again(tmp_path, reference):
    path, rows = reference
    out = tmp_path / "out"
    run_sweep(load_sweep(path), out, workers=1, show_progress=False)
    chunks = _chunks(out)
    truncated, emptied, dropped, foreign, misnamed = chunks[0], chunks[2], chunks[4], chunks[6], chunks[8]
    data = truncated.read_bytes()
    truncated.write_bytes(data[: len(data) // 2])
    emptied.write_bytes(b"")
    _rewrite(dropped, lambda t: t.slice(0, 1))  # still valid Parquet, one run lost
    other = _sweep_file(tmp_path, n_runs=24, duration_s=FLIGHT_S, seed=99, name="other.toml")
    run_sweep(load_sweep(other), tmp_path / "other", workers=1, show_progress=False, max_chunks=4)
    foreign.write_bytes(_chunks(tmp_path / "other")[3].read_bytes())  # same runs, another sweep
    misnamed.rename(misnamed.with_name("00000100-00000102.parquet"))  # runs 16, 17 under another name

    notes: list[str] = []
    summary = run_sweep(load_sweep(path), out, workers=1, show_progress=False, notify=notes.append)
    text = "\n".join(notes)
    assert "00000000-00000002.parquet not a readable Parquet file" in text
    assert "00000004-00000006.parquet not a readable Parquet file" in text
    assert "00000008-00000010.parquet holds 1 of its 2 runs" in text
    assert "00000012-00000014.parquet belongs to another sweep" in text
    assert "00000100-00000102.parquet holds cascaded_pid runs 16..18, not what its name says" in text
    assert summary["complete"] and summary["runs_done"] == 24
    pd.testing.assert_frame_equal(pd.read_parquet(out / "runs.parquet"), rows)
    assert len(list(out.rglob("*.damaged"))) == 5
    # the run after that finds nothing wrong
    notes.clear()
    run_sweep(load_sweep(path), out, workers=1, show_progress=False, notify=notes.append)
    assert notes == []


def test_rows_with_a_changed_factor_are_not_this_sweeps(tmp_path, reference):
    path, rows = reference
    out = tmp_path / "out"
    run_sweep(load_sweep(path), out, workers=1, show_progress=False)
    chunk = _chunks(out)[1]

    def tamper(t: pa.Table) -> pa.Table:
        i = t.schema.get_field_index("f_mass")
        return t.set_column(i, "f_mass", pa.array([1.0] * t.num_rows))

    _rewrite(chunk, tamper)
    notes: list[str] = []
    run_sweep(load_sweep(path), out, workers=1, show_progress=False, notify=notes.append)
    assert any("its f_mass column differs from the sweep's plan" in n for n in notes)
    pd.testing.assert_frame_equal(pd.read_parquet(out / "runs.parquet"), rows)


def test_a_second_sweep_into_a_busy_directory_is_refused(tmp_path, reference):
    from tricopter.cli import main

    path, _ = reference
    out = tmp_path / "out"
    out.mkdir()
    with sweep_lock(out, notify=lambda text: None):
        assert main(["sweep", str(path), "--out", str(out), "--quiet"]) == 2
    assert not (out / "chunks").exists()  # refused before flying


def test_two_sweeps_started_at_once_into_one_directory(tmp_path, reference):
    path, rows = reference
    out = tmp_path / "out"
    cmd = _cli("sweep", str(path), "--out", str(out), "--workers", "1", "--quiet")
    procs = [subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=ENV) for _ in "ab"]
    results = [(p.wait(timeout=300), p.stderr.read()) for p in procs]
    codes = sorted(code for code, _ in results)
    refused = [err for code, err in results if code == 2]
    if codes == [0, 0]:  # one finished before the other took the lock: both saw the whole sweep
        pytest.skip("the two processes did not overlap on this machine")
    assert codes == [0, 2], results
    assert "is in use by another sweep (pid " in refused[0] and "Traceback" not in refused[0]
    pd.testing.assert_frame_equal(pd.read_parquet(out / "runs.parquet"), rows)


def test_a_stale_lock_is_taken_over(tmp_path, reference):
    path, rows = reference
    out = tmp_path / "out"
    out.mkdir()
    holder = {"pid": 999999, "host": "elsewhere", "started": 0.0, "command": "tricopter sweep (killed)"}
    (out / ".lock").write_text(json.dumps(holder))
    notes: list[str] = []
    run_sweep(load_sweep(path), out, workers=1, show_progress=False, notify=notes.append)
    assert any("stopped without finishing (pid 999999 on elsewhere" in n for n in notes)
    pd.testing.assert_frame_equal(pd.read_parquet(out / "runs.parquet"), rows)
    assert (out / ".lock").read_text() == ""  # released on the way out


def test_plan_is_lazy(reference):
    import itertools

    from tricopter.sweep.store import plan

    spec = load_sweep(reference[0], {"n_runs": ("--n-runs", 10_000_000)})
    todo = plan({}, spec)
    first = list(itertools.islice(todo, 3))
    assert [(c.start, c.stop) for c in first] == [(0, 2), (2, 4), (4, 6)]
    assert not isinstance(todo, list)
