"""Batched runs equal single runs; sweeps resume, run on Dask, and reject bad files."""

from __future__ import annotations

import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import tomli_w

from helpers import BASE, short_table
from tricopter.errors import ParameterError, ScenarioError
from tricopter.sim.batch import (
    BLOCK_PERIODS,
    BLOCK_RUNS,
    BLOCKS_PER_WORKER,
    Uncertain,
    apply_factors,
    block_size,
    sample_runs,
    simulate_batch,
)
from tricopter.sim.online_metrics import MetricSpec, metrics_from_result
from tricopter.sim.run import run_scenario
from tricopter.sim.scenario import scenario_from_table
from tricopter.sweep import load_sweep, run_sweep

UNCERTAIN = (
    Uncertain("thrust_coeff", "uniform", low=0.7, high=1.3),
    Uncertain("reaction_coeff", "uniform", low=0.7, high=1.3),
    Uncertain("mass", "uniform", low=0.8, high=1.2),
    Uncertain("inertia", "uniform", low=0.75, high=1.25),
    Uncertain("arms", "uniform", low=0.95, high=1.05),
    Uncertain("motor_tau", "uniform", low=0.8, high=1.5),
    Uncertain("servo_tau", "uniform", low=0.8, high=1.5),
    Uncertain("sensor_noise", "loguniform", low=0.5, high=2.0),
    Uncertain("torque_disturbance", "uniform", low=0.5, high=3.0),
)
SPEC = MetricSpec(
    windows={"hover": (0.5, 1.0), "fan": (1.0, 2.0), "push": (2.5, 4.0)},
    events={"push": 2.5},
    bands=(1.0, 1.0, 3.0, 0.05),
    hold_s=0.5,
    signals={"b_hat_2s": ("b_hat_N_per_kradps2", 2.0)},
)


@pytest.fixture(scope="module")
def scenario():
    return scenario_from_table(short_table("adaptive_st"), base_dir=BASE)


def test_runs_depend_only_on_seed_and_index():
    whole = sample_runs(UNCERTAIN, 9, range(6))
    part = sample_runs(UNCERTAIN, 9, [4, 2])
    pd.testing.assert_frame_equal(part.reset_index(drop=True), whole.iloc[[4, 2]].reset_index(drop=True))
    assert whole["seed"].nunique() == 6
    for u in UNCERTAIN:
        col = whole[f"f_{u.name}"]
        assert ((col >= u.low) & (col <= u.high)).all()
    assert not sample_runs(UNCERTAIN, 10, range(6)).equals(whole)


def _numpy_sample_runs(uncertain, seed, indices):
    """The reference: each run's factors and seed drawn by NumPy's own Generator."""
    rows = []
    for i in indices:
        rng = np.random.default_rng(np.random.SeedSequence(int(seed), spawn_key=(int(i),)))
        row = {"run": int(i), **{f"f_{u.name}": u.draw(rng) for u in uncertain}}
        row["seed"] = int(rng.integers(0, 2**63 - 1))
        rows.append(row)
    return pd.DataFrame(rows, columns=["run", *(f"f_{u.name}" for u in uncertain), "seed"])


@pytest.mark.parametrize("seed", [0, 9, 2**40 + 7, 2**63 - 1])
def test_compiled_sampling_equals_numpys_generators(seed):
    """The compiled draw (uniform, loguniform, normal, then the seed) is NumPy's value for value,
    for the first 2000 runs and the largest index."""
    uncertain = (
        Uncertain("mass", "uniform", 0.8, 1.2),
        Uncertain("inertia", "loguniform", 0.5, 2.0),
        Uncertain("motor_tau", "normal", mean=1.0, std=0.19),
        Uncertain("thrust_coeff", "uniform", 0.9, 0.9),
    )
    indices = [*range(2000), 2**32 - 1]
    pd.testing.assert_frame_equal(sample_runs(uncertain, seed, indices), _numpy_sample_runs(uncertain, seed, indices))


def test_a_normal_factor_is_redrawn_until_positive():
    """``mean - 5 std > 0`` makes a redraw rare; the compiled loop is checked on N(0, 1), half of
    whose draws are redrawn, against NumPy's loop."""
    from tricopter.sim.batch_loop import DIST_CODE, sample_runs_into
    from tricopter.streams import entropy_words

    idx = np.arange(500)
    factors, seeds = np.zeros((500, 1)), np.zeros(500, dtype=np.int64)
    sample_runs_into(entropy_words(4), np.array([DIST_CODE["normal"]]), np.zeros(1), np.ones(1), idx, factors, seeds)
    for i in idx:
        rng = np.random.default_rng(np.random.SeedSequence(4, spawn_key=(int(i),)))
        f = rng.normal(0.0, 1.0)
        while not f > 0.0:
            f = rng.normal(0.0, 1.0)
        assert factors[i, 0] == f and seeds[i] == rng.integers(0, 2**63 - 1)


def test_run_indices_beyond_a_spawn_key_word_are_refused():
    with pytest.raises(ValueError, match=r"run indices must be in \[0, 2\*\*32\)"):
        sample_runs(UNCERTAIN, 1, [2**32])


def test_apply_factors_scales_the_truth_only(scenario):
    f = {"thrust_coeff": 1.2, "inertia_y": 1.1, "arms": 0.9, "sensor_noise": 2.0, "torque_disturbance": 3.0}
    v = apply_factors(scenario, f)
    t, n = v.vehicle, scenario.vehicle
    assert t.rotor.thrust_coeff_Ns2prad2 == pytest.approx(1.2 * n.rotor.thrust_coeff_Ns2prad2)
    assert t.inertia_kgm2[1][1] == pytest.approx(1.1 * n.inertia_kgm2[1][1])
    assert t.inertia_kgm2[0][0] == pytest.approx(n.inertia_kgm2[0][0])
    assert t.geometry.l1_tail_m == pytest.approx(0.9 * n.geometry.l1_tail_m)
    assert v.sensors.yaw_white_rad == pytest.approx(2.0 * scenario.sensors.yaw_white_rad)
    assert v.sensors.attitude_drift_tau_s == scenario.sensors.attitude_drift_tau_s
    assert v.disturbance_specs[1]["torque_B_Nm"][0] == pytest.approx(
        3.0 * scenario.disturbance_specs[1]["torque_B_Nm"][0]
    )
    assert v.controller_model == scenario.controller_model  # the controller keeps its nominal model
    with pytest.raises(ParameterError):
        apply_factors(scenario, {"inertia_z": 4.0})  # Jz > Jx + Jy: not a rigid body


def test_batch_equals_single_runs(scenario):
    """The compiled per-run setup (factors, derived quantities, trim, streams from the seed) gives the
    runs that the validated, scaled scenario gives flown one by one."""
    runs = sample_runs(UNCERTAIN, 4, range(5))
    batch = simulate_batch(scenario, runs, metric_spec=SPEC, workers=2, stride=10)
    assert list(batch.rows["run"]) == list(range(5))
    for rec in batch.rows.to_dict("records"):
        factors = {u.name: rec[f"f_{u.name}"] for u in UNCERTAIN}
        single = run_scenario(apply_factors(scenario, factors), seed=rec["seed"])
        assert rec["termination"] == single.termination
        assert rec["t_end_s"] == single.t_end_s
        ref = metrics_from_result(single, SPEC)
        for k, v in ref.items():
            assert rec[k] == pytest.approx(v, rel=1e-9, abs=1e-12, nan_ok=True), k
        traj = batch.trajectories[rec["run"]]
        np.testing.assert_allclose(traj.state[:-1], single.state[:-1:10], rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(traj.state[-1], single.state[-1], rtol=1e-9, atol=1e-9)


def test_blocks_hold_enough_periods_and_leave_every_worker_several():
    lo, hi = BLOCK_RUNS
    assert block_size(10_000, 1, 100_000) == lo  # 200 s runs: the fewest
    assert block_size(10_000, 1, 1) == hi  # one period each: the most
    assert block_size(10_000, 1, 1000) == math.ceil(BLOCK_PERIODS / 1000)
    assert block_size(100, 2, 1) == math.ceil(100 / (2 * BLOCKS_PER_WORKER))  # the workers finish together
    assert block_size(1, 4, 1) == 1


def test_record_dtypes_are_one_object_per_structure():
    from tricopter.params import VEHICLE, record_dtype

    a = record_dtype(VEHICLE)
    assert record_dtype(VEHICLE) is a
    assert record_dtype(np.dtype(VEHICLE.descr, align=True)) is record_dtype(np.dtype(VEHICLE.descr, align=True))
    assert record_dtype(a) is a


def test_batch_records_invalid_vehicles(scenario):
    runs = pd.DataFrame({"run": [0, 1], "f_inertia_z": [1.0, 4.0], "seed": [1, 2]})
    rows = simulate_batch(scenario, runs, metric_spec=SPEC, workers=1).rows
    assert list(rows["termination"]) == ["completed", "invalid_parameters"]
    assert "inertia" in rows["error"].iloc[1]
    assert math.isnan(rows["hover.roll_deg.max_abs"].iloc[1])


@pytest.mark.parametrize(
    "factors",
    [
        {"f_mass": 1e3},  # 500 kg: within the mass range, but the rotors cannot lift it
        {"f_mass": 1e-3},  # 0.5 g: below the vehicle files' mass range
        {"f_motor_tau": 1e-3},  # a motor faster than the lag range allows
        {"f_servo_tau": 1e3},
        {"f_arm_tail": 1e3},  # a long tail arm: physical, both accept it
        {"f_inertia_x": 1e-3, "f_inertia_y": 1e-3},  # a body the triangle inequality forbids
        {"f_thrust_coeff": 1e3},
    ],
    ids=lambda f: ",".join(f),
)
def test_the_compiled_setup_refuses_what_a_vehicle_file_would(scenario, factors):
    """The batch's per-run check (compiled) and the validated objects (Python) agree on which
    sampled vehicles are not physical."""
    runs = pd.DataFrame({"run": [0], "seed": [1], **{k: [v] for k, v in factors.items()}})
    row = simulate_batch(scenario, runs, metric_spec=SPEC, workers=1).rows.iloc[0]
    from tricopter.dynamics.trim import trim

    try:
        variant = apply_factors(scenario, {k[2:]: v for k, v in factors.items()})
        trim(variant.vehicle, variant.mount)
        python_refuses = False
    except ParameterError:
        python_refuses = True
    assert (row["termination"] == "invalid_parameters") == python_refuses, row["error"]


def write_toml(path: Path, table: dict) -> None:
    path.write_bytes(tomli_w.dumps(table).encode())


def _write_sweep(tmp: Path, n_runs: int = 7, **extra) -> Path:
    write_toml(tmp / "short.toml", {**short_table("adaptive_st"), "seed": 3})
    table = {
        "scenario": "short.toml",
        "controllers": ["adaptive_st", "pid"],
        "n_runs": n_runs,
        "seed": 5,
        "chunk_size": 3,
        "uncertain": {
            "thrust_coeff": {"dist": "uniform", "low": 0.7, "high": 1.3},
            "torque_disturbance": {"dist": "loguniform", "low": 0.5, "high": 3.0},
            "inertia_x": {"dist": "normal", "mean": 1.0, "std": 0.1},
        },
        "metrics": {
            "hold_s": 0.5,
            "windows": {"hover": [0.5, 1.0], "fan": [1.0, 2.0], "push": [2.5, 4.0]},
            "events": {"push": 2.5},
            "signals": {"b_hat_2s": {"signal": "b_hat_N_per_kradps2", "time_s": 2.0}},
        },
        "success": {"fan.roll_deg.max_abs": 1.0, "recovery.push.roll_deg_s": 1.0},
        **extra,
    }
    path = tmp / "sweep.toml"
    write_toml(path, table)
    return path


def test_sweep_outputs_and_resume(tmp_path):
    spec = load_sweep(_write_sweep(tmp_path))
    full = tmp_path / "full"
    summary = run_sweep(spec, full, workers=2, show_progress=False)
    rows = pd.read_parquet(full / "runs.parquet")
    assert len(rows) == 14 and summary["complete"]
    assert set(rows["controller"]) == {"adaptive_st", "pid"}
    assert rows.loc[rows["controller"] == "pid", "b_hat_2s"].isna().all()  # pid has no b_hat
    assert rows.loc[rows["controller"] == "adaptive_st", "b_hat_2s"].notna().all()
    for name in ("summary.json", "summary.md", "metrics.png", "failure_adaptive_st.png", "failure_pid.png"):
        assert (full / name).is_file(), name
    per = summary["controllers"]["adaptive_st"]
    assert per["runs"] == 7 and 0.0 <= per["success_rate"] <= 1.0
    p = per["metrics"]["fan.roll_deg.max_abs"]
    assert p["p5"] <= p["p50"] <= p["p95"] <= p["max"]

    # interrupted after two chunks, then resumed: same rows, finished chunks not run again
    part = tmp_path / "part"
    first = run_sweep(spec, part, workers=1, show_progress=False, max_chunks=2)
    assert not first["complete"] and first["runs_done"] == 6
    done_files = sorted((part / "chunks").rglob("*.parquet"))
    stamps = {f: f.stat().st_mtime_ns for f in done_files}
    second = run_sweep(spec, part, workers=2, show_progress=False)
    assert second["complete"]
    assert all(f.stat().st_mtime_ns == stamps[f] for f in done_files)
    pd.testing.assert_frame_equal(pd.read_parquet(part / "runs.parquet"), rows)

    # more runs of the same sweep keep the finished chunks; a different sweep is refused
    more = load_sweep(_write_sweep(tmp_path, n_runs=9))
    kept = part / "chunks" / "adaptive_st" / "00000000-00000003.parquet"
    stamp = kept.stat().st_mtime_ns
    extended = run_sweep(more, part, workers=2, show_progress=False)
    assert extended["complete"] and extended["runs_done"] == 18 and kept.stat().st_mtime_ns == stamp
    names = sorted(p.name for p in (part / "chunks" / "pid").glob("*.parquet"))
    assert names[-1] == "00000007-00000009.parquet"  # only runs 7 and 8 were flown (run 6 kept)
    rows9 = pd.read_parquet(part / "runs.parquet")
    pd.testing.assert_frame_equal(rows9[rows9["run"] < 7].reset_index(drop=True), rows)
    other = load_sweep(_write_sweep(tmp_path, seed=6))
    with pytest.raises(ScenarioError, match="different sweep"):
        run_sweep(other, part, show_progress=False)


def test_sweep_on_dask_cluster_equals_local(tmp_path):
    distributed = pytest.importorskip("distributed")
    spec = load_sweep(_write_sweep(tmp_path, n_runs=4))
    local = run_sweep(spec, tmp_path / "local", workers=1, show_progress=False)
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=None
    ) as cluster:
        address = cluster.scheduler_address
        assert address.startswith("tcp://127.0.0.1:")
        remote = run_sweep(spec, tmp_path / "dask", scheduler=address, show_progress=False)
    assert local["complete"] and remote["complete"]
    pd.testing.assert_frame_equal(
        pd.read_parquet(tmp_path / "dask" / "runs.parquet"), pd.read_parquet(tmp_path / "local" / "runs.parquet")
    )


@pytest.mark.parametrize(
    ("change", "needle"),
    [
        ({"uncertain": {"thrust": {"low": 0.7, "high": 1.3}}}, "uncertain.thrust"),
        ({"uncertain": {"mass": {"dist": "gamma", "low": 0.7, "high": 1.3}}}, "uncertain.mass.dist"),
        ({"uncertain": {"mass": {"low": 1.3, "high": 0.7}}}, "low <= high"),
        ({"uncertain": {"mass": {"dist": "normal", "mean": 1.0, "std": 0.5}}}, "mean - 5 std > 0"),
        ({"success": {"fan.roll.max_abs": 1.0}}, "success.fan.roll.max_abs"),
        ({"controllers": ["adaptive_st", "mpc"]}, "controllers"),
        ({"n_runs": 0}, "n_runs"),
        ({"metrics": {"windows": {"w": [2.0, 1.0]}}}, "metrics.windows.w"),
        ({"metrics": {"signals": {"x": {"signal": "b_hat", "time_s": 1.0}}}}, "metrics.signals.x.signal"),
        ({"scenario": "missing.toml"}, "scenario"),
        ({"colour": "red"}, "colour"),
    ],
)
def test_bad_sweep_files_name_key_and_value(tmp_path, change, needle):
    path = _write_sweep(tmp_path)
    from tricopter.params import read_toml

    table = read_toml(path)
    for k, v in change.items():
        if isinstance(v, dict) and isinstance(table.get(k), dict) and k != "uncertain":
            table[k] = {**table[k], **v}
        else:
            table[k] = v
    write_toml(path, table)
    with pytest.raises(ScenarioError) as info:
        load_sweep(path)
    assert needle in str(info.value)


def test_sweep_cli_exit_codes(tmp_path):
    path = _write_sweep(tmp_path, n_runs=2)
    env = {**os.environ, "PYTHONWARNINGS": "ignore"}
    cmd = [sys.executable, "-m", "tricopter.cli", "sweep", str(path), "--out", str(tmp_path / "o"), "--quiet"]
    ok = subprocess.run(cmd, capture_output=True, text=True, env=env)
    assert ok.returncode == 0, ok.stderr
    assert "adaptive_st" in ok.stdout and (tmp_path / "o" / "runs.parquet").is_file()
    bad = subprocess.run(
        [*cmd[:-3], "--out", str(tmp_path / "p"), "--scheduler", "localhost:8786"], capture_output=True, text=True
    )
    assert bad.returncode == 2 and "tcp://HOST:PORT" in bad.stderr


def test_shipped_robustness_sweep_is_valid():
    spec = load_sweep(Path(__file__).resolve().parents[1] / "sweeps" / "jin2017_robustness.toml")
    assert spec.controllers == ("adaptive_st", "hinf")
    assert spec.n_runs >= 1000
    names = {u.name: u for u in spec.uncertain}
    assert {"thrust_coeff", "reaction_coeff", "mass", "inertia", "torque_disturbance"} <= names.keys()
    assert names["torque_disturbance"].low == 0.5 and names["torque_disturbance"].high == 3.0
    for kind, scen in spec.scenarios.items():
        assert scen.sim.duration_s == 200.0, kind


def test_fingerprint_follows_the_order_of_the_factors(tmp_path):
    from tricopter.params import read_toml

    a = load_sweep(_write_sweep(tmp_path))
    table = read_toml(tmp_path / "sweep.toml")
    table["uncertain"] = dict(reversed(list(table["uncertain"].items())))
    write_toml(tmp_path / "sweep.toml", table)
    b = load_sweep(tmp_path / "sweep.toml")
    assert a.fingerprint() != b.fingerprint()
    assert (
        sample_runs(a.uncertain, 5, [0]).iloc[0]["f_thrust_coeff"]
        != sample_runs(b.uncertain, 5, [0]).iloc[0]["f_thrust_coeff"]
    )


def test_a_chunk_of_invalid_vehicles_still_summarizes(tmp_path):
    path = _write_sweep(tmp_path, n_runs=2)
    from tricopter.params import read_toml

    table = read_toml(path)
    table["uncertain"]["inertia_z"] = {"dist": "uniform", "low": 4.0, "high": 5.0}  # never a rigid body
    write_toml(path, table)
    summary = run_sweep(load_sweep(path), tmp_path / "o", show_progress=False)
    rows = pd.read_parquet(tmp_path / "o" / "runs.parquet")
    assert (rows["termination"] == "invalid_parameters").all() and not rows["success"].any()
    assert summary["controllers"]["adaptive_st"]["terminations"] == {"invalid_parameters": 2}


@pytest.mark.parametrize(
    ("change", "needle"),
    [
        ({"uncertain": {"wind": {"low": 0.5, "high": 2.0}}}, "uncertain.wind"),
        ({"metrics": {"windows": {"late": [10.0, 20.0]}}}, "metrics.windows.late"),
        ({"metrics": {"signals": {"b": {"signal": "b_hat_N_per_kradps2", "time_s": 9.0}}}}, "metrics.signals.b.time_s"),
    ],
)
def test_sweep_inputs_that_would_do_nothing_are_errors(tmp_path, change, needle):
    from tricopter.params import read_toml

    path = _write_sweep(tmp_path)
    table = read_toml(path)
    for k, v in change.items():
        table[k] = {**table[k], **v}
    write_toml(path, table)
    with pytest.raises(ScenarioError) as info:
        load_sweep(path)
    assert needle in str(info.value)


def test_batch_arguments_are_checked(scenario):
    runs = sample_runs(UNCERTAIN, 1, range(1))
    with pytest.raises(ValueError, match="workers must be an integer >= 1"):
        simulate_batch(scenario, runs, workers=0)
    with pytest.raises(ValueError, match="stride must be an integer >= 0"):
        simulate_batch(scenario, runs, stride=-3)


def test_normal_factors_stay_positive():
    u = Uncertain("mass", "normal", mean=1.0, std=0.19)
    rng = np.random.default_rng(0)
    assert min(u.draw(rng) for _ in range(20000)) > 0.0


def test_sweep_cli_rejects_workers_with_a_scheduler(tmp_path):
    from tricopter.cli import main

    path = _write_sweep(tmp_path, n_runs=1)
    args = ["sweep", str(path), "--out", str(tmp_path / "o"), "--scheduler", "tcp://127.0.0.1:1", "--workers", "2"]
    assert main(args) == 2
    assert main(["sweep", str(path), "--out", str(tmp_path / "o"), "--scheduler", "tcp://127.0.0.1:1"]) == 2
