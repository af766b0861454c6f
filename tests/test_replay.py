"""3-D replays (GIF always; the Rerun recording where rerun-sdk is installed: pip install -e '.[replay]')
and a sweep's run flown again (tricopter sweep-run)."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

from helpers import short_table
from tricopter.cli import main
from tricopter.replay import replay
from tricopter.replay.animation import ReplayFigure, ffmpeg_available
from tricopter.replay.flight import load_flight
from tricopter.rotation import quat_to_rotmat
from tricopter.sim.run import run_scenario
from tricopter.sim.scenario import scenario_from_table
from tricopter.sweep import load_sweep, run_sweep


@pytest.fixture(scope="module")
def free_run(tmp_path_factory):
    """A short free flight (jin2017 push experiment off the bench) with wind, saved as `tricopter run` saves."""
    table = short_table("adaptive_st", 3.0)
    table["mount"] = "free"
    table["disturbances"].append(
        {"type": "wind_steady", "start_s": 0.5, "end_s": 3.0, "ramp_s": 0.2, "velocity_W_mps": [2.0, -1.0, 0.0]}
    )
    out = tmp_path_factory.mktemp("replay") / "free"
    run_scenario(scenario_from_table(table, source="free.toml")).save(out)
    return out


def _plane_normal(points: np.ndarray) -> np.ndarray:
    centred = points - points.mean(axis=0)
    return np.linalg.svd(centred)[2][-1]


def test_the_drawn_vehicle_is_where_the_log_says_with_its_tail_tilted_as_logged(free_run):
    log = pd.read_parquet(free_run / "timeseries.parquet")  # read on its own, not through the replay
    flight = load_flight(free_run, fps=10.0)
    fig = ReplayFigure(flight)
    try:
        tilts = flight.tilt_rad
        for k in (0, int(np.argmax(np.abs(tilts))), flight.n_frames - 1):
            artists = fig.draw(k)
            row = log.iloc[int(np.searchsorted(log["t_s"], flight.t_s[k] + 1e-9, side="right")) - 1]
            p = row[["p_W_x_m", "p_W_y_m", "p_W_z_m"]].to_numpy(float)
            q = row[["q_WB_w", "q_WB_x", "q_WB_y", "q_WB_z"]].to_numpy(float)
            for arm in fig.arms:  # every arm starts at the centre of mass
                xs, ys, zs = arm.get_data_3d()
                np.testing.assert_allclose([xs[0], ys[0], zs[0]], p, atol=1e-12)
            xs, ys, zs = fig.discs[2].get_data_3d()  # the tail's disc as drawn
            n_B = quat_to_rotmat(q).T @ _plane_normal(np.column_stack([xs, ys, zs]))
            n_B *= np.sign(n_B[2])
            assert abs(n_B[0]) < 1e-9  # turned about the tail arm (B x) only
            assert np.arctan2(n_B[1], n_B[2]) == pytest.approx(row["tilt_rad"], abs=1e-9)
            for line in fig.thrusts:  # the arrows point up along the rotor axes
                xs, ys, zs = line.get_data_3d()
                assert zs[1] > zs[0]
            assert fig.title in artists and f"{row['tilt_rad'] * 180 / np.pi:+5.1f} deg" in fig.title.get_text()
        assert np.ptp(tilts) > np.radians(1.0)  # the tail moved: the check above is not of a constant
    finally:
        fig.close()


def test_the_gif_has_the_frames_and_size_asked_for(free_run):
    path = replay(free_run, "gif", fps=8.0, speed=0.5, from_s=1.0, to_s=2.0)
    assert path == free_run / "replay.gif"
    from PIL import Image

    with Image.open(path) as im:
        assert im.size == (720, 405)
        assert im.n_frames == 17  # 1 s of flight at half speed: 2 s at 8 frames/s, both ends shown
        im.seek(8)
        frame = np.asarray(im.convert("RGB"))
    assert frame.std() > 10  # a picture, not a blank
    assert not list(free_run.glob(".replay*"))  # no temporary left


def test_replay_refuses_bad_options_and_missing_tools_clearly(free_run, tmp_path, capsys):
    assert main(["replay", str(free_run), "--from-s", "2", "--to-s", "1", "--quiet"]) == 2
    assert "--from-s = 2 and --to-s = 1 must satisfy 0 <= from < to <= 3" in capsys.readouterr().err
    assert main(["replay", str(tmp_path / "none"), "--format", "gif"]) == 2
    assert "does not exist" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:
        main(["replay", str(free_run), "--fps", "500"])
    assert exc.value.code == 2 and "--fps: must be a finite number in (0, 120], got 500" in capsys.readouterr().err
    if not ffmpeg_available():
        assert main(["replay", str(free_run), "--format", "mp4"]) == 2
        assert "needs ffmpeg on the PATH" in capsys.readouterr().err
    try:
        import rerun  # noqa: F401
    except ImportError:
        assert main(["replay", str(free_run), "--format", "rrd"]) == 2
        assert "pip install -e '.[replay]'" in capsys.readouterr().err


def test_the_rerun_recording_reads_back_with_its_entities_frames_and_tilt(free_run, tmp_path):
    pytest.importorskip("rerun", reason="rerun-sdk is not installed (pip install -e '.[replay]')")
    import rerun.chunk as rc

    from tricopter.replay.recording import ENTITIES

    path = replay(free_run, "rrd", fps=20.0, out=tmp_path / "r.rrd")
    flight = load_flight(free_run, fps=20.0)
    store = rc.RrdReader(path).store()
    entities = set(store.schema().entity_paths())
    assert {f"/{e}" for e in ENTITIES} <= entities and "/plots/tilt_rad" in entities
    angles, times = [], []
    for chunk in store.stream().to_chunks():
        if chunk.entity_path == "/world/vehicle/tail":
            batch = chunk.to_record_batch()
            names = batch.schema.names
            col = batch.column(next(i for i, n in enumerate(names) if "rotation_axis_angle" in n))
            angles += [v[0]["angle"] for v in col.to_pylist()]
            stamps = batch.column(names.index("t")).to_pylist()
            times += [t.total_seconds() if hasattr(t, "total_seconds") else t / 1e9 for t in stamps]
    assert len(angles) == flight.n_frames
    order = np.argsort(times)
    np.testing.assert_allclose(np.asarray(times)[order], flight.t_s, atol=1e-6)
    np.testing.assert_allclose(-np.asarray(angles)[order], flight.tilt_rad, atol=1e-6)  # float32 on disk


@pytest.fixture(scope="module")
def finished_sweep(tmp_path_factory):
    from test_batch_sweep import _write_sweep

    tmp = tmp_path_factory.mktemp("sweep")
    spec = load_sweep(_write_sweep(tmp, n_runs=4))
    run_sweep(spec, tmp / "out", workers=1, show_progress=False)
    return tmp / "out"


def test_sweep_run_flies_a_run_again_with_the_metrics_of_its_row_and_replays_it(finished_sweep, tmp_path, capsys):
    out = tmp_path / "again"
    assert main(["sweep-run", str(finished_sweep), "--controller", "pid", "--run", "2", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "all equal" in text and f"tricopter replay {out}" in text
    rows = pd.read_parquet(finished_sweep / "runs.parquet")
    row = rows[(rows["controller"] == "pid") & (rows["run"] == 2)].iloc[0]
    import json

    summary = json.loads((out / "summary.json").read_text())
    again = summary["metrics"]["sweep"]
    metric_cols = [c for c in again if c not in ("termination", "error")]
    assert len(metric_cols) > 20
    compared = 0
    for c in metric_cols:  # the row written by the sweep, the run flown again: equal, bit for bit
        a, b = row[c], again[c]
        if b is None:  # JSON has no NaN: a metric with no value
            assert a is None or np.isnan(a), c
        elif isinstance(b, str):
            assert a == b, c
        else:
            assert float(a) == float(b), (c, a, b)
            compared += 1
    assert compared > 20
    assert summary["termination_reason"] == row["termination"] == again["termination"]
    assert summary["seed"] == int(row["seed"])
    log = pd.read_parquet(out / "timeseries.parquet")
    assert log["t_s"].iloc[-1] == pytest.approx(row["t_end_s"]) and len(log) > 1000  # every period kept
    factors = summary["metrics"]["sweep_run"]["factors"]
    assert factors["thrust_coeff"] == row["f_thrust_coeff"]
    flight = load_flight(out, fps=5.0)  # its own vehicle: the nominal b times its factor
    nominal = load_sweep(finished_sweep.parent / "sweep.toml").scenarios["pid"].vehicle
    b = nominal.rotor.thrust_coeff_Ns2prad2 * row["f_thrust_coeff"]
    assert flight.vehicle.rotor.thrust_coeff_Ns2prad2 == pytest.approx(b, rel=1e-12)
    assert replay(out, "gif", fps=2.0).is_file()
    # bad input: a controller or a run the sweep does not hold, a directory that is no sweep
    assert (
        main(["sweep-run", str(finished_sweep), "--controller", "lqg", "--run", "0", "--out", str(tmp_path / "x")]) == 2
    )
    assert "--controller = 'lqg' must be one of the sweep's ['adaptive_st', 'pid']" in capsys.readouterr().err
    assert (
        main(["sweep-run", str(finished_sweep), "--controller", "pid", "--run", "4", "--out", str(tmp_path / "x")]) == 2
    )
    assert "--run = 4 must be a run of the sweep: an integer in [0, 3]" in capsys.readouterr().err
    assert main(["sweep-run", str(tmp_path), "--controller", "pid", "--run", "0", "--out", str(tmp_path / "x")]) == 2
    assert "is not a finished sweep: sweep.json is missing" in capsys.readouterr().err


def test_each_controller_of_reproduce_replays(tmp_path):
    out = tmp_path / "jin"
    cmd = [sys.executable, "-m", "tricopter", "reproduce", "jin2017", "--duration", "3", "--out", str(out),
           "--controllers", "adaptive_st"]  # fmt: skip
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    path = replay(out / "adaptive_st", "gif", fps=3.0)
    from PIL import Image

    with Image.open(path) as im:
        assert im.n_frames == 10
