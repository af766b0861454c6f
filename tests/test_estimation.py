"""The estimators in the loop: the truth plant, the flight sensors and a controller that sees only
the estimate. Consistency over a Monte Carlo, convergence from a large error, a GNSS glitch and
outage, the complementary baseline, and the Jin & Xian experiment flown on the ESKF."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from scipy.spatial.transform import Rotation
from scipy.stats import chi2

from helpers import BASE, with_changes
from tricopter.errors import ScenarioError
from tricopter.estimation.estimator import EST_LOG_NAMES
from tricopter.sim.batch import simulate_batch
from tricopter.sim.online_metrics import MetricSpec
from tricopter.sim.run import run_scenario
from tricopter.sim.scenario import scenario_from_table

HOVER = {
    "duration_s": 10.0,
    "dt_s": 0.001,
    "control_rate_hz": 500,
    "mount": "free",
    "seed": 3,
    "vehicle": {"preset": "jin2017"},
    "controller": {"kind": "cascaded_pid"},
    "reference": {"altitude_m": 1.5},
    "initial": {"position_m": [0.0, 0.0, 1.5]},
    "sensors": {"kind": "flight"},
    "estimator": {"kind": "eskf"},
}
AXES = "xyz"


def _hover(**changes) -> dict:
    return with_changes(HOVER, **changes)


def _errors(df: pd.DataFrame) -> dict[str, np.ndarray]:
    """Truth minus estimate: position and velocity (W), attitude as the body-frame rotation vector
    from the estimate to the truth (``q_true = q_est (x) exp(dtheta)``)."""
    p = df[[f"p_W_{a}_m" for a in AXES]].to_numpy() - df[[f"est_p_W_{a}_m" for a in AXES]].to_numpy()
    v = df[[f"v_W_{a}_mps" for a in AXES]].to_numpy() - df[[f"est_v_W_{a}_mps" for a in AXES]].to_numpy()
    q = df[[f"q_WB_{c}" for c in "xyzw"]].to_numpy()
    est = Rotation.from_euler("ZYX", df[["est_yaw_rad", "est_pitch_rad", "est_roll_rad"]].to_numpy())
    theta = (est.inv() * Rotation.from_quat(q)).as_rotvec()
    return {"p": p, "v": v, "theta": theta}


def _sigmas(df: pd.DataFrame) -> dict[str, np.ndarray]:
    return {
        "p": df[[f"est_sigma_p_W_{a}_m" for a in AXES]].to_numpy(),
        "v": df[[f"est_sigma_v_W_{a}_mps" for a in AXES]].to_numpy(),
        "theta": df[[f"est_sigma_theta_{a}_rad" for a in AXES]].to_numpy(),
    }


def test_the_eskf_in_the_loop_follows_the_truth_and_its_columns_are_logged():
    result = run_scenario(scenario_from_table(_hover(), base_dir=BASE))
    assert result.termination == "completed"
    assert set(EST_LOG_NAMES) <= set(result.extra_names)
    df = result.to_dataframe()
    late = df["t_s"] >= 3.0
    e = _errors(df)
    assert np.abs(e["p"][late]).max() < 0.01  # mocap: millimetres
    # in a hover the tilt and the accelerometer bias are one unknown (0.065 m/s^2 of bias is
    # 0.38 deg of tilt): the tilt error is what that bias leaves, and the filter knows it
    assert np.degrees(np.abs(e["theta"][late])).max() < 1.5
    sigma = _sigmas(df)["theta"][late]
    assert (np.abs(e["theta"][late]) < 3.5 * sigma).mean() > 0.99
    assert np.degrees(sigma[-1, 2]) < 0.5  # the magnetometer holds the heading
    # the controller saw the estimate, not the sensors
    np.testing.assert_allclose(df["meas_roll_rad"], df["est_roll_rad"], atol=1e-12)
    np.testing.assert_allclose(df["meas_p_W_x_m"], df["est_p_W_x_m"], atol=1e-12)


def test_the_eskf_is_consistent_over_a_monte_carlo_of_closed_loop_flights():
    """30 hover flights, each with its own sensor biases, noise and initial error drawn from the
    filter's initial covariance: at every logged time, the mean over runs of each error component
    squared over its variance lies in the chi-square 95 % interval of a mean of 30 (the filter is
    neither overconfident nor wildly pessimistic)."""
    n = 30
    scenario = scenario_from_table(_hover(duration_s=8.0), base_dir=BASE)
    runs = pd.DataFrame({"run": range(n), "seed": range(100, 100 + n)})
    batch = simulate_batch(scenario, runs, metric_spec=MetricSpec(), workers=2, stride=50)
    assert (batch.rows["termination"] == "completed").all()
    frames = [batch.trajectories[i].to_dataframe() for i in range(n)]
    lo, hi = chi2.ppf([0.025, 0.975], n) / n
    for block in ("p", "v"):
        nees = np.mean([(_errors(f)[block] / _sigmas(f)[block]) ** 2 for f in frames], axis=0)  # (t, 3)
        inside = (nees >= lo) & (nees <= hi)
        assert inside.mean() > 0.85, (block, inside.mean(axis=0), nees.mean(axis=0))
        assert 0.6 < nees.mean() < 1.5, (block, nees.mean(axis=0))
    # In a hover the tilt error settles to what the accelerometer bias leaves (nearly constant in a
    # run), so its times are one draw of 30 biases, not many: the mean over the runs of each
    # axis's time-averaged normalized error squared must lie in the 99 % interval of a mean of 30.
    lo99, hi99 = chi2.ppf([0.005, 0.995], n) / n
    late = frames[0]["t_s"].to_numpy() >= 2.0
    per_run = np.array([np.mean((_errors(f)["theta"] / _sigmas(f)["theta"])[late] ** 2, axis=0) for f in frames])
    nees_theta = per_run.mean(axis=0)
    assert np.all((nees_theta > lo99) & (nees_theta < hi99)), (nees_theta, lo99, hi99)


def test_the_eskf_converges_from_30_degrees_and_5_metres():
    """The vehicle hovers open loop at its trim while the filter starts 30 deg off in roll and
    5 m off in position, with the default biases; stated bound: within 1 deg and 0.1 m by 6 s."""

    class HoldTrim:
        rate_hz, signal_names = 500.0, ()

        def __init__(self, u):
            self.u = u

        def reset(self, rng):
            pass

        def update(self, t_s, y, ref):
            return self.u

        def signals(self):
            return np.zeros(0)

    from tricopter.dynamics.trim import trim

    table = _hover(duration_s=10.0)
    table["estimator"].update(
        initial_attitude_error_deg=[30.0, 0.0, 0.0],
        initial_position_error_m=[3.0, -4.0, 0.0],
        draw_initial_error=False,
        align_s=3.0,
    )
    scenario = scenario_from_table(table, base_dir=BASE)
    op = trim(scenario.vehicle, scenario.mount)
    result = run_scenario(scenario, controller=HoldTrim(np.r_[op.omega_radps, op.tilt_rad]))
    df = result.to_dataframe()
    e = _errors(df)
    att = np.degrees(np.linalg.norm(e["theta"], axis=1))
    pos = np.linalg.norm(e["p"], axis=1)
    assert att[0] == pytest.approx(30.0, abs=1e-6) and pos[0] == pytest.approx(5.0, abs=1e-9)
    t = df["t_s"].to_numpy()
    within = (att < 1.0) & (pos < 0.1)
    first = t[np.argmax(np.logical_and.accumulate(within[::-1])[::-1])]  # from here on it stays within
    assert within[t >= 6.0].all(), first
    # the gyro biases (drawn per run, 2.9e-3 rad/s std) found to 3e-4 rad/s by the end; the
    # vertical accelerometer bias too (the horizontal ones are one unknown with the tilt in a hover)
    b_g = (
        df[[f"est_b_g_{a}_radps" for a in AXES]].to_numpy()
        - df[[f"imu_gyro_bias_B_{a}_radps" for a in AXES]].to_numpy()
    )
    assert np.abs(b_g[-1]).max() < 3e-4 and np.abs(b_g[0]).max() > 1e-3
    b_az = df["est_b_a_z_mps2"].to_numpy() - df["imu_accel_bias_B_z_mps2"].to_numpy()
    assert abs(b_az[-1]) < 0.01


def _gnss(**position) -> dict:
    table = _hover(duration_s=40.0)
    table["sensors"]["position"] = {"source": "gnss", **position}
    return table


def test_a_gnss_glitch_is_rejected_and_an_outage_coasts_and_recovers():
    table = _gnss(glitch_s=[10.0, 12.0], glitch_m=[20.0, 0.0, 0.0], outage_s=[20.0, 30.0])
    result = run_scenario(scenario_from_table(table, base_dir=BASE))
    assert result.termination == "completed"
    df = result.to_dataframe()
    t = df["t_s"].to_numpy()
    e = np.linalg.norm(_errors(df)["p"], axis=1)
    sigma_x = df["est_sigma_p_W_x_m"].to_numpy()
    rejected = df["est_rejected_position"].to_numpy()
    # 2 s of 10 Hz samples 20 m off: all rejected, the estimate not pulled
    assert rejected[t < 10.0].max() == 0
    assert rejected[(t > 12.5) & (t < 19.0)].min() >= 19
    glitch = (t > 10.0) & (t < 12.5)
    assert e[glitch].max() < 2.0 + e[(t > 8.0) & (t < 10.0)].max()
    # the outage: the covariance grows while the vehicle coasts, and shrinks again after it
    before = sigma_x[(t > 19.0) & (t < 20.0)].mean()
    end_of_outage = sigma_x[(t > 29.5) & (t < 30.1)].mean()
    after = sigma_x[(t > 38.0)].mean()
    assert end_of_outage > 3.0 * before and after < 1.5 * before
    assert e[t > 35.0].max() < 3.0  # back to GNSS-grade


def test_the_complementary_baseline_flies_with_a_looser_estimate():
    table = _hover(estimator={"kind": "complementary"})
    result = run_scenario(scenario_from_table(table, base_dir=BASE))
    assert result.termination == "completed"
    df = result.to_dataframe()
    late = df["t_s"] >= 5.0
    e = _errors(df)
    att = np.degrees(np.abs(e["theta"][late]))
    assert att[:, :2].max() < 1.0 and att[:, 2].max() < 3.0
    assert np.abs(e["p"][late]).max() < 0.05
    assert df["est_sigma_p_W_x_m"].isna().all()  # no covariance
    # the ESKF does better where it can: position, velocity and heading (the tilt of both is
    # limited by the accelerometer bias a hover cannot tell from tilt)
    eskf = _errors(run_scenario(scenario_from_table(_hover(), base_dir=BASE)).to_dataframe())

    def rms(x):
        return np.sqrt((x[late] ** 2).mean(axis=0))

    assert np.all(rms(eskf["p"]) < 0.2 * rms(e["p"])) and np.all(rms(eskf["v"]) < rms(e["v"]))
    assert rms(eskf["theta"])[2] < 0.3 * rms(e["theta"])[2]


def test_the_jin2017_experiment_on_flight_sensors_and_the_eskf_meets_its_targets():
    """Issue 3's hover and wind bounds on the TRUE state, with the test bed's direct measurements
    replaced by an IMU, magnetometer, barometer and mocap through the ESKF."""
    from tricopter.experiments.jin2017 import _default_scenario_path, acceptance, experiment_metrics, experiment_table

    t = experiment_table("adaptive_st")
    t["sensors"] = {"kind": "flight"}
    t["estimator"] = {"kind": "eskf"}
    s = scenario_from_table(t, base_dir=_default_scenario_path().parent)
    r = run_scenario(s)
    truth = s.vehicle
    m = experiment_metrics(r, truth.rotor.thrust_coeff_Ns2prad2 * 1e6, truth.reaction_ratio * 1e6)
    checks = acceptance(m)
    on_the_truth = [k for k in checks if k.startswith(("hover_true", "hover_alt", "wind_true", "recovery"))]
    failed = {k: checks[k]["value"] for k in on_the_truth if not checks[k]["pass"]}
    assert not failed


@pytest.mark.parametrize(
    ("change", "needle"),
    [
        ({"sensors": {}}, "estimator.kind 'eskf' needs the flight sensors"),
        ({"estimator": {"kind": "kalman"}}, "estimator.kind must be one of 'none', 'eskf', 'complementary'"),
        (
            {
                "sensors": {
                    "kind": "flight",
                    "position": {"source": "gnss", "latency_s": 0.2},
                    "imu": {"rate_hz": 1000.0},
                },
                "estimator": {"kind": "eskf", "filter_rate_hz": 1000.0},
            },
            "sensors.position.latency_s = 0.2 s, which must be <= 127 filter periods = 0.127 s at "
            "filter_rate_hz = 1000",
        ),
        (
            {
                "sensors": {"kind": "flight", "position": {"source": "gnss", "latency_s": 0.6}},
                "estimator": {"kind": "eskf", "filter_rate_hz": 250.0},
            },
            "sensors.position.latency_s = 0.6 s, which must be <= 127 filter periods = 0.508 s at filter_rate_hz = 250",
        ),
        (
            {"estimator": {"kind": "eskf", "filter_rate_hz": 150.0}},
            "estimator.filter_rate_hz must be sensors.imu.rate_hz = 500 divided by a whole number (500, 250, 166.667, "
            "125, 100, ...)",
        ),
        (
            {"estimator": {"kind": "eskf", "filter_rate_hz": 1000.0}},
            "estimator.filter_rate_hz must be in (0, 500], got 1000",
        ),
        (
            {"estimator": {"kind": "complementary", "filter_rate_hz": 100.0}},
            "estimator.filter_rate_hz is not a known key of kind = 'complementary': it is a key of kind = 'eskf'",
        ),
        (
            {"sensors": {"kind": "flight", "position": {"rate_hz": 1000.0}, "baro": {"latency_s": 0.1}}},
            "sensors.position.rate_hz = 1000 Hz holds 110 samples in the ESKF's 0.1 s horizon",
        ),
        ({"estimator": {"kind": "eskf", "k_p": 1.0}}, "estimator.k_p is not a known key"),
        ({"estimator": {"kind": "complementary", "gate_sigma": 3.0}}, "estimator.gate_sigma is not a known key"),
        ({"estimator": {"kind": "eskf", "gate_sigma": 0.5}}, "estimator.gate_sigma must be in [1, 1e+06]"),
        ({"estimator": {"kind": "eskf", "velocity_std_mps": [0.1, 0.1, 0.1]}}, "measures no velocity"),
        (
            {"estimator": {"kind": "eskf", "initial_attitude_error_deg": [720.0, 0.0, 0.0]}},
            "estimator.initial_attitude_error_deg[0] must be in [-180, 180]",
        ),
        (
            {
                "sensors": {"kind": "flight", "position": {"source": "rtk", "rate_hz": 2.0}},
                "estimator": {"kind": "complementary", "position_bandwidth_hz": 1.0},
            },
            "estimator.position_bandwidth_hz must be <= sensors.position.rate_hz / (4 pi) = 0.1592 Hz",
        ),
        (
            {"sensors": {"kind": "flight", "imu": {"bias_model": "gauss_markov", "gyro_bias_walk_radps_rts": 1e-4}}},
            "sensors.imu.gyro_bias_walk_radps_rts is used only with bias_model = 'random_walk'",
        ),
        (
            {"sensors": {"kind": "flight", "rangefinder": {"min_m": 0.0}}},
            "sensors.rangefinder.min_m must be in (0, 1000]",
        ),
    ],
)
def test_bad_estimator_tables_name_the_key(change, needle):
    table = {**HOVER, **change}
    with pytest.raises(ScenarioError) as err:
        scenario_from_table(table, base_dir=BASE)
    assert needle in str(err.value)


class _Hold:
    """A Python controller holding one command (the flight does not depend on the estimate)."""

    rate_hz, signal_names = 500.0, ()

    def __init__(self, u):
        self.u = np.asarray(u, dtype=float)

    def reset(self, rng):
        pass

    def update(self, t_s, y, ref):
        return self.u

    def signals(self):
        return np.zeros(0)


def test_choosing_an_estimator_changes_no_sensor_sample():
    from tricopter.sensors.flight import FLIGHT_LOG_NAMES

    frames = {}
    for kind in ("none", "eskf", "complementary"):
        table = _hover(duration_s=1.0, estimator={"kind": kind})
        table["sensors"]["position"] = {"source": "gnss"}
        result = run_scenario(scenario_from_table(table, base_dir=BASE), controller=_Hold([600.0, 600.0, 600.0, 0.0]))
        frames[kind] = result.to_dataframe()[list(FLIGHT_LOG_NAMES)]
    pd.testing.assert_frame_equal(frames["none"], frames["eskf"])
    pd.testing.assert_frame_equal(frames["none"], frames["complementary"])


def test_a_batch_with_an_estimator_equals_single_runs_and_keeps_the_filter_model():
    """The sensor_noise factor scales the sensors, not what the filter assumes of them, alike in
    the compiled batch and in a single run of the scaled scenario."""
    from tricopter.sim.batch import apply_factors

    table = _hover(duration_s=1.0)
    table["sensors"]["position"] = {"source": "gnss"}
    scenario = scenario_from_table(table, base_dir=BASE)
    runs = pd.DataFrame({"run": [0, 1], "f_sensor_noise": [0.5, 2.0], "seed": [5, 6]})
    batch = simulate_batch(scenario, runs, metric_spec=MetricSpec(), workers=1, stride=1)
    for rec in batch.rows.to_dict("records"):
        variant = apply_factors(scenario, {"sensor_noise": rec["f_sensor_noise"]})
        assert variant.estimator == scenario.estimator
        single = run_scenario(variant, seed=rec["seed"])
        traj = batch.trajectories[rec["run"]]
        np.testing.assert_allclose(traj.state, single.state, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(traj.extra, single.extra, rtol=1e-12, atol=1e-12, equal_nan=True)


def test_the_complementary_filter_starts_on_gnss_without_a_kick():
    table = _hover(duration_s=5.0, estimator={"kind": "complementary"})
    table["sensors"]["position"] = {"source": "gnss"}
    result = run_scenario(scenario_from_table(table, base_dir=BASE))
    assert result.termination == "completed"
    df = result.to_dataframe()
    assert np.abs(_errors(df)["v"]).max() < 1.0  # a 1 s "first interval" once made it 20 m/s off
    assert np.linalg.norm(_errors(df)["p"], axis=1).max() < 4.0  # GNSS-grade


def test_noiseless_sensors_and_the_eskf_agree():
    table = _hover(duration_s=5.0)
    table["sensors"]["noiseless"] = True
    result = run_scenario(scenario_from_table(table, base_dir=BASE))
    df = result.to_dataframe()
    assert df[[f"est_rejected_{s}" for s in ("position", "baro", "heading")]].iloc[-1].sum() == 0
    late = df["t_s"] >= 2.0
    assert np.abs(_errors(df)["p"][late]).max() < 1e-3


def test_a_coarse_plant_step_clamps_the_default_rates_and_flies():
    table = _hover(duration_s=1.0, dt_s=0.004, control_rate_hz=250)
    scenario = scenario_from_table(table, base_dir=BASE)
    assert scenario.sensors.imu.rate_hz == 250.0 and scenario.sensors.position.rate_hz == 200.0
    assert run_scenario(scenario).termination == "completed"
    table = _hover(duration_s=1.0, dt_s=0.01, control_rate_hz=100)
    scenario = scenario_from_table(table, base_dir=BASE)
    assert scenario.sensors.position.rate_hz == 100.0  # the default 200 Hz, at most the plant's rate
    assert run_scenario(scenario).termination == "completed"


def test_an_outage_from_the_start_keeps_the_fix_taken_before_it():
    table = _hover(duration_s=0.5, estimator={"kind": "none"})
    table["sensors"]["position"] = {"outage_s": [0.0, 0.3]}
    df = run_scenario(scenario_from_table(table, base_dir=BASE)).to_dataframe()
    assert np.isfinite(df["pos_p_W_z_m"]).all()
    assert np.unique(df["pos_p_W_z_m"][df["t_s"] < 0.3]).size == 1


def test_gauss_markov_biases_stay_inside_the_eskfs_bands():
    table = _hover(duration_s=20.0)
    table["sensors"]["imu"] = {"bias_model": "gauss_markov", "bias_tau_s": 60.0}
    df = run_scenario(scenario_from_table(table, base_dir=BASE)).to_dataframe()
    late = df["t_s"] >= 5.0
    err = (
        df[[f"est_b_g_{a}_radps" for a in AXES]].to_numpy()
        - df[[f"imu_gyro_bias_B_{a}_radps" for a in AXES]].to_numpy()
    )
    sigma = df[[f"est_sigma_b_g_{a}_radps" for a in AXES]].to_numpy()
    assert (np.abs(err[late]) <= 3.0 * sigma[late]).mean() > 0.9
