"""The Jin & Xian experiment: metrics code on synthetic signals, and the reproduction itself."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from tricopter.analysis.metrics import error_stats, recovery_time
from tricopter.experiments.jin2017 import PHASES, experiment_metrics, metrics_markdown
from tricopter.references.setpoint import REF_SIZE
from tricopter.rotation import quat_from_euler
from tricopter.sensors.suite import MEAS_EULER, MEAS_P_W, MEAS_SIZE
from tricopter.sim.results import SimResult
from tricopter.state import EXT_SIZE, I_P_Z, INPUT_SIZE, Q_WB, STATE_SIZE


def test_error_stats_known_answers():
    t = np.arange(0.0, 10.0, 0.001)
    err = 2.0 * np.sin(2 * math.pi * t)
    st = error_stats(t, err, 1.0, 9.0)
    assert st["max_abs"] == pytest.approx(2.0, rel=1e-5)
    assert st["rms"] == pytest.approx(math.sqrt(2.0), rel=1e-4)
    assert st["mean"] == pytest.approx(0.0, abs=1e-9)
    assert error_stats(t, err, 20.0, 30.0)["max_abs"] is None


def test_recovery_time_known_answers():
    t = np.arange(0.0, 30.0, 0.002)
    tau = 1.5
    err = np.where(t >= 10.0, 10.0 * np.exp(-(t - 10.0) / tau), 0.0)
    # enters the 1-deg band after tau ln 10 and stays
    assert recovery_time(t, err, 10.0, 1.0, 2.0) == pytest.approx(tau * math.log(10.0), abs=0.003)
    # a later excursion inside the hold window restarts the clock
    bumped = err + np.where((t > 15.0) & (t < 15.2), 3.0, 0.0)
    assert recovery_time(t, bumped, 10.0, 1.0, 2.0) == pytest.approx(5.2, abs=0.003)
    # never: the error stays out of the band
    assert recovery_time(t, np.full_like(t, 5.0), 10.0, 1.0, 2.0) is None
    # the hold must fit in the record
    assert recovery_time(t, err, 10.0, 1.0, 25.0) is None


def _synthetic(t, roll_deg, alt_err_m, b_hat):
    n = t.size
    state = np.zeros((n, STATE_SIZE))
    state[:, Q_WB] = quat_from_euler(np.stack([np.radians(roll_deg), 0 * t, 0 * t], axis=-1))
    state[:, I_P_Z] = 1.0 + alt_err_m
    meas = np.zeros((n, MEAS_SIZE))
    meas[:, MEAS_EULER][:, 0] = np.radians(roll_deg) + 0.01  # a constant measurement bias
    meas[:, MEAS_P_W] = state[:, :3]
    ref = np.zeros((n, REF_SIZE))
    ref[:, 3] = 1.0
    names = ("b_hat_N_per_kradps2", "r_hat_Nm_per_kradps2")
    signals = np.stack([b_hat, np.full(n, 0.003)], axis=-1)
    z = np.zeros((n, INPUT_SIZE))
    return SimResult(t, state, meas, ref, z, z, np.zeros((n, EXT_SIZE)), signals, names, "completed", float(t[-1]))


def test_experiment_metrics_on_synthetic_signals():
    t = np.arange(0.0, 200.0, 0.01)
    roll = np.where((t >= 70) & (t < 100), 1.5 * np.sin(t), 0.5 * np.sin(t))
    roll = roll + np.where(t >= 120.0, 12.0 * np.exp(-(t - 120.0) / 0.8), 0.0)
    alt = np.where(t < 5.0, -0.3, 0.02 * np.cos(t))
    b_hat = 0.82 - 0.22 * np.exp(-t / 3.0)
    m = experiment_metrics(_synthetic(t, roll, alt, b_hat))
    assert set(m["phases"]) == set(PHASES)
    assert m["phases"]["hover"]["roll_deg"]["max_abs"] == pytest.approx(0.5, rel=1e-3)
    assert m["phases"]["hover"]["roll_deg"]["max_abs_meas"] == pytest.approx(0.5 + math.degrees(0.01), rel=1e-3)
    assert m["phases"]["wind"]["roll_deg"]["max_abs"] == pytest.approx(1.5, rel=1e-3)
    assert m["phases"]["hover"]["alt_m"]["rms"] == pytest.approx(0.02 / math.sqrt(2), rel=0.02)
    # roll enters the 1 deg band when 12 exp(-t/0.8) + 0.5 sin(t) stays below 1
    rec = m["recovery_s"]["push1"]["roll_deg"]
    assert 0.8 * math.log(12.0 / 1.5) < rec < 0.8 * math.log(12.0 / 0.5) + 1.0
    assert m["recovery_s"]["push1"]["pitch_deg"] == 0.0
    assert m["b_hat_60s"] == pytest.approx(0.82, abs=1e-6)
    # b_hat within 5 % of 0.82 from t = 3 ln(0.22 / 0.041)
    assert m["b_hat_settle_s"] == pytest.approx(3.0 * math.log(0.22 / (0.05 * 0.82)), abs=0.02)
    json.dumps(m)
    assert "| hover | roll_deg |" in metrics_markdown({"adaptive_st": m, "seed": 1})


@pytest.fixture(scope="module")
def reproduction(tmp_path_factory):
    from tricopter.experiments.jin2017 import run_experiment, write_outputs

    results, metrics = run_experiment(show_progress=False)
    out = tmp_path_factory.mktemp("jin2017")
    paths = write_outputs(results, metrics, out)
    return results, metrics, out, paths


def test_reproduction_meets_the_issue_targets(reproduction):
    """The 200 s experiment with the default seed: every target of the issue for adaptive_st
    (hover, wind, push recovery, b_hat by 20 s, r_hat at 60 s) and a completed H∞ run."""
    _, metrics, _, _ = reproduction
    failed = {k: v for k, v in metrics["adaptive_st"]["acceptance"].items() if not v["pass"]}
    assert not failed
    assert metrics["hinf"]["termination_reason"] == "completed"
    # the H∞ baseline is a real design: it holds the hover about as well as the adaptive controller
    hover = metrics["hinf"]["phases"]["hover"]
    assert hover["roll_deg"]["max_abs"] < 1.5 and hover["pitch_deg"]["max_abs"] < 1.5
    for push in ("push1", "push2"):
        for ch in ("roll_deg", "pitch_deg", "yaw_deg"):
            assert metrics["hinf"]["recovery_s"][push][ch] is not None


def test_reproduction_files(reproduction):
    _, _, out, paths = reproduction
    data = json.loads((out / "metrics.json").read_text())
    assert set(data) >= {"adaptive_st", "hinf"}
    for c in ("adaptive_st", "hinf"):
        assert set(data[c]["phases"]) == {"hover", "wind", "push1", "push2"}
        for ch in ("roll_deg", "pitch_deg", "yaw_deg", "alt_m"):
            assert set(data[c]["phases"]["hover"][ch]) >= {"max_abs", "rms", "max_abs_meas", "rms_meas"}
        assert set(data[c]["recovery_s"]) == {"push1", "push2"}
    for key in ("b_hat_60s", "r_hat_60s", "b_hat_settle_s"):
        assert isinstance(data["adaptive_st"][key], float)
    md = (out / "metrics.md").read_text()
    assert "## adaptive_st" in md and "## hinf" in md and "paper" in md
    pngs = [p for p in paths if p.suffix == ".png"]
    assert len(pngs) >= 7 and all(p.stat().st_size > 10_000 for p in pngs)


def _alt_result(t, alt, ref_alt):
    n = t.size
    state = np.zeros((n, STATE_SIZE))
    state[:, Q_WB] = [1.0, 0.0, 0.0, 0.0]
    state[:, I_P_Z] = alt
    ref = np.zeros((n, REF_SIZE))
    ref[:, 3] = ref_alt
    meas = np.zeros((n, MEAS_SIZE))
    z = np.zeros((n, INPUT_SIZE))
    return SimResult(t, state, meas, ref, z, z, np.zeros((n, EXT_SIZE)), np.zeros((n, 0)), (), "completed", t[-1])


def test_step_metrics_known_answers():
    from scipy import signal

    from tricopter.analysis.metrics import step_metrics
    from tricopter.references.setpoint import ReferenceStep, SetpointSchedule

    t = np.arange(0.0, 20.0, 0.001)
    nan = math.nan
    # an output that follows a smoothed reference exactly: no overshoot, and it settles when the
    # smoothed reference itself is within 2 % of the FINAL set point: 1 - (1 + x) e^-x = 0.98
    T = 0.3
    sched = SetpointSchedule((0.0, 0.0, 0.0, 1.0), [ReferenceStep(2.0, (nan, nan, nan, 3.0))], smoothing_s=T)
    ref = np.array([sched(tt)[3] for tt in t])
    (m,) = step_metrics(_alt_result(t, ref, ref), sched)
    x98 = 5.8339  # root of 1 - (1 + x) exp(-x) = 0.98
    assert m["overshoot_pct"] == pytest.approx(0.0, abs=1e-9)
    assert m["settling_s"] == pytest.approx(x98 * T, abs=2e-3)
    assert m["steady_offset"] == pytest.approx(0.0, abs=1e-9)
    # a second-order response (zeta 0.5, wn 2) to a raw 2 m step: overshoot exp(-pi zeta/sqrt(1-zeta^2))
    sched = SetpointSchedule((0.0, 0.0, 0.0, 1.0), [ReferenceStep(2.0, (nan, nan, nan, 3.0))])
    ref = np.array([sched(tt)[3] for tt in t])
    after = t >= 2.0
    sys2 = signal.TransferFunction([4.0], [1.0, 2.0, 4.0])
    _, y = signal.step(sys2, T=t[after] - 2.0)
    alt = np.ones_like(t)
    alt[after] += 2.0 * y
    (m,) = step_metrics(_alt_result(t, alt, ref), sched)
    assert m["overshoot_pct"] == pytest.approx(100.0 * math.exp(-math.pi * 0.5 / math.sqrt(0.75)), abs=0.05)
    import control

    expected = control.step_info(control.tf([4.0], [1.0, 2.0, 4.0]), T=t[after] - 2.0, SettlingTimeThreshold=0.02)
    assert m["settling_s"] == pytest.approx(expected["SettlingTime"], abs=0.01)
    # the same response 0.1 m short of the set point: that offset, and never inside the 2 % band
    alt[after] -= 0.1 * (1.0 - np.exp(-(t[after] - 2.0)))
    (m,) = step_metrics(_alt_result(t, alt, ref), sched)
    assert m["steady_offset"] == pytest.approx(0.1, abs=1e-4)
    assert m["settling_s"] is None


def test_a_controller_file_replaces_the_papers_gains_of_its_kind_only():
    """``reproduce jin2017 --controller FILE``: that kind flies the file's gains (the scenario's
    nominal model kept), the other kind the paper's."""
    from tricopter.experiments.jin2017 import experiment_scenarios

    paper = experiment_scenarios(("adaptive_st", "hinf"))
    files = {"adaptive_st": {"controller": {"kind": "adaptive_st", "gains": {"lambda_": [4.0, 4.5, 5.0, 1.5]}}}}
    tuned = experiment_scenarios(("adaptive_st", "hinf"), controller_files=files)
    assert tuned["adaptive_st"].controller_config.lambda_ == (4.0, 4.5, 5.0, 1.5)
    assert paper["adaptive_st"].controller_config.lambda_ == (5.5, 6.0, 6.5, 1.0)
    assert tuned["hinf"].controller_config == paper["hinf"].controller_config
    assert tuned["adaptive_st"].controller_model == paper["adaptive_st"].controller_model


def test_check_gains_reads_a_controller_files_gains(tmp_path, capsys):
    """``check-gains --gains FILE`` analyses the file's gains (tricopter tune's tuned.toml)."""
    from tricopter.cli import main

    (tmp_path / "g.toml").write_text(
        '[controller]\nkind = "adaptive_st"\n[controller.gains]\nk3 = [0.03, 0.02, 0.012, 0.5]\n'
    )
    assert main(["check-gains", "--json"]) == 0
    default = json.loads(capsys.readouterr().out)
    assert main(["check-gains", "--json", "--gains", str(tmp_path / "g.toml")]) == 0
    given = json.loads(capsys.readouterr().out)
    k3 = given["readings"]["literal"]["k_acc"]["k3"]
    assert k3[:2] == pytest.approx([0.03, 0.02])
    assert default["readings"]["literal"]["k_acc"]["k3"][:2] != pytest.approx([0.03, 0.02])
