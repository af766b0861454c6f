"""Minimum-snap paths, missions (take-off, waypoints, landing) and the tracking suite."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest
from scipy.special import roots_legendre

from helpers import with_changes
from tricopter.errors import ScenarioError
from tricopter.references.min_snap import N_COEF, evaluate, min_snap_coefficients, peak_speed_accel, timed_min_snap
from tricopter.references.trajectory import Trajectory
from tricopter.sim.batch import simulate_batch
from tricopter.sim.online_metrics import MetricSpec, metrics_from_result
from tricopter.sim.run import run_scenario
from tricopter.sim.scenario import scenario_from_table

POINTS = np.array([[0.0, 0.0, 1.5], [2.0, 0.0, 1.5], [2.0, 2.0, 2.0], [0.0, 2.0, 1.5], [-1.0, 0.5, 1.0]])
WAYPOINTS = [[2.0, 0.0, 1.5], [2.0, 2.0, 2.0], [0.0, 2.0, 1.5], [-2.0, 0.0, 1.0], [0.0, -2.0, 1.5], [0.0, 0.0, 1.5]]
TURN = {"time_s": 1.0, "duration_s": 1.0, "change_deg": 90.0}
MISSION = {
    "duration_s": 30.0,
    "mount": "free",
    "seed": 3,
    "vehicle": {"preset": "jin2017"},
    "controller": {"kind": "cascaded_pid"},
    "initial": {"position_m": [0.0, 0.0, 0.0]},
    "sensors": {"kind": "flight"},
    "estimator": {"kind": "eskf"},
    "trajectory": {"kind": "mission", "waypoints_m": WAYPOINTS, "max_speed_mps": 3.0, "max_accel_mps2": 2.5},
    "metrics": {"from_s": 0.0},
}


# -- minimum snap ---------------------------------------------------------------------------------
def test_one_segment_rest_to_rest_is_the_known_septic():
    """From rest to rest in one segment the minimum-snap polynomial is 35u^4 - 84u^5 + 70u^6 - 20u^7."""
    coef = min_snap_coefficients(np.array([[0.0, 0.0, 0.0], [1.0, -2.0, 3.0]]), np.array([2.0]))
    septic = np.array([0, 0, 0, 0, 35.0, -84.0, 70.0, -20.0])
    for axis, d in enumerate((1.0, -2.0, 3.0)):
        np.testing.assert_allclose(coef[0, axis], d * septic, atol=1e-9)


def _snap_cost_matrix(T: np.ndarray, nodes: int = 12) -> np.ndarray:
    """The snap integral's quadratic form in the coefficients of one axis, by Gauss-Legendre
    quadrature (exact for these degrees): an independent route to the optimum."""
    x, w = roots_legendre(nodes)
    u, w = 0.5 * (x + 1.0), 0.5 * w
    n = T.size
    H = np.zeros((N_COEF * n, N_COEF * n))
    for i in range(n):
        rows = np.zeros((u.size, N_COEF))
        for k in range(4, N_COEF):
            rows[:, k] = math.perm(k, 4) * u ** (k - 4) / T[i] ** 4
        H[N_COEF * i : N_COEF * (i + 1), N_COEF * i : N_COEF * (i + 1)] = rows.T @ (rows * (w * T[i])[:, None])
    return H


def test_min_snap_is_the_minimiser_of_the_snap_integral():
    """The library solves the optimality conditions (C6 continuity); here the snap integral itself
    is minimised over every spline through the points with C3 continuity and rest at both ends
    (an equality-constrained QP by its KKT system): the same coefficients."""
    T = np.array([1.3, 2.0, 0.9, 1.7])
    n = T.size
    coef = min_snap_coefficients(POINTS, T)
    H = _snap_cost_matrix(T)
    for axis in range(3):
        A, b = [], []

        def row(i, u, d):
            r = np.zeros(N_COEF * n)
            for k in range(d, N_COEF):
                r[N_COEF * i + k] = math.perm(k, d) * u ** (k - d) / T[i] ** d
            return r

        for i in range(n):
            A += [row(i, 0.0, 0), row(i, 1.0, 0)]
            b += [POINTS[i, axis], POINTS[i + 1, axis]]
        for d in (1, 2, 3):
            A += [row(0, 0.0, d), row(n - 1, 1.0, d)]
            b += [0.0, 0.0]
        for i in range(n - 1):
            for d in (1, 2, 3):
                A.append(row(i, 1.0, d) - row(i + 1, 0.0, d))
                b.append(0.0)
        A, b = np.array(A), np.array(b)
        kkt = np.block([[2 * H, A.T], [A, np.zeros((A.shape[0], A.shape[0]))]])
        sol = np.linalg.lstsq(kkt, np.concatenate([np.zeros(N_COEF * n), b]), rcond=None)[0][: N_COEF * n]
        np.testing.assert_allclose(coef[:, axis, :].ravel(), sol, atol=1e-6 * (1 + np.abs(sol).max()))


def test_min_snap_passes_its_points_and_is_smooth():
    T = np.array([1.3, 2.0, 0.9, 1.7])
    coef = min_snap_coefficients(POINTS, T, v_end=np.array([0.0, 0.0, -0.3]))
    knots = np.concatenate([[0.0], np.cumsum(T)])
    np.testing.assert_allclose(evaluate(coef, T, knots), POINTS, atol=1e-9)
    np.testing.assert_allclose(evaluate(coef, T, [knots[-1]], 1), [[0.0, 0.0, -0.3]], atol=1e-9)
    for d in range(1, 7):  # continuous through every interior point up to the sixth derivative
        before, after = evaluate(coef, T, knots[1:-1] - 1e-9, d), evaluate(coef, T, knots[1:-1] + 1e-9, d)
        np.testing.assert_allclose(before, after, atol=1e-5 * 10**d)


@pytest.mark.parametrize(("v_max", "a_max"), [(3.0, 2.5), (1.0, 5.0), (0.5, 0.5)])
def test_timing_meets_the_limits_with_one_binding(v_max, a_max):
    coef, T = timed_min_snap(POINTS, v_max, a_max)
    v, a = peak_speed_accel(coef, T)
    assert v <= v_max * (1 + 1e-6) and a <= a_max * (1 + 1e-6)
    assert max(v / v_max, a / a_max) == pytest.approx(1.0, rel=1e-3)
    # densely between the samples too
    t = np.linspace(0.0, T.sum(), 20001)
    assert np.linalg.norm(evaluate(coef, T, t, 1), axis=1).max() <= v_max * 1.01


def test_mission_trajectory_is_continuous_to_the_jerk_and_lands_at_the_touchdown_speed():
    """The compiled trajectory of a mission against central differences, and its phases."""
    tr = Trajectory("mission", point_m=(0.0, 0.0, 0.0), waypoints_m=tuple(map(tuple, WAYPOINTS)),
                    max_speed_mps=3.0, max_accel_mps2=2.5)  # fmt: skip
    t0, _, _, land_from = tr.segments
    h = 1e-5
    for t in np.linspace(0.01, tr.end_s + 3.0, 400):
        now, ahead, behind = tr.at(t), tr.at(t + h), tr.at(t - h)
        for lo, hi in ((slice(0, 3), slice(3, 6)), (slice(3, 6), slice(6, 9)), (slice(6, 9), slice(9, 12))):
            if abs(t - tr.end_s) < 2 * h or abs(t - tr.end_s - 2.5) < 2 * h:
                continue  # the descent's continuation starts with a step in the jerk and stops at the floor
            np.testing.assert_allclose(now[hi], (ahead[lo] - behind[lo]) / (2 * h), atol=2e-3, err_msg=str(t))
    assert tr.at(0.0)[:3] == pytest.approx([0.0, 0.0, 0.0])
    assert tr.at(t0[1])[:3] == pytest.approx([0.0, 0.0, 1.5])  # straight up first
    assert tr.at(tr.end_s)[:6] == pytest.approx([0.0, 0.0, 0.0, 0.0, 0.0, -0.2], abs=1e-9)
    assert tr.at(tr.end_s + 1.0)[2] == pytest.approx(-0.2)  # goes on below the ground ...
    assert tr.at(tr.end_s + 10.0)[2] == pytest.approx(-0.5)  # ... and stops 0.5 m under it
    assert land_from == pytest.approx(t0[-2])
    speeds = np.linalg.norm([tr.at(t)[3:6] for t in np.linspace(0.0, tr.end_s, 3000)], axis=1)
    assert speeds.max() <= 3.0 * (1 + 1e-3)


# -- missions flown ---------------------------------------------------------------------------
@pytest.fixture(scope="module")
def mission():
    scenario = scenario_from_table(MISSION)
    return scenario, run_scenario(scenario)


def test_mission_takes_off_flies_lands_gently_and_completes(mission):
    scenario, r = mission
    assert r.termination == "completed"
    contact = r.metrics["contact"]
    assert contact["touchdowns"] == 1  # one arrival: no bounce
    assert 0.1 <= contact["touchdown_speed_mps"] <= 0.3
    landed = r.extra[:, r.extra_names.index("pos_ctrl_landed")]
    i_land = int(np.argmax(landed > 0.5))
    assert landed[-1] == 1.0 and r.t_s[i_land] > scenario.trajectory.end_s - 1.0
    # it flew: the path went through the waypoints at 1-2 m
    assert r.state[:, 2].max() > 1.9
    # after the landing the motors idle, the tail is level, the vehicle sits at the landing point
    p = scenario.vehicle.rotor.speed_min_radps
    np.testing.assert_allclose(r.applied[i_land + 1 :, :3], p)
    np.testing.assert_allclose(r.applied[i_land + 1 :, 3], 0.0)
    assert np.linalg.norm(r.state[-1, :3]) < 0.05
    assert np.all(r.state[i_land:, 2] == 0.0)


def test_touchdown_speed_is_the_plant_speed_just_before_contact(mission):
    _, r = mission
    on_ground = r.state[:, 2] <= 0.0
    airborne = np.flatnonzero(~on_ground)
    last_air = airborne[-1]
    # one control period before the contact: within the 2 ms the descent changes little
    assert -r.state[last_air, 5] == pytest.approx(r.metrics["contact"]["touchdown_speed_mps"], abs=0.02)


def test_mission_tracks_within_the_goal_until_the_descent_ends(mission):
    from tricopter.analysis.tracking import tracking_position_metrics

    scenario, r = mission
    m = tracking_position_metrics(r, 0.0, scenario.trajectory.end_s, (0.0, 0.0, 0.0))
    assert m["rms_pos_m"] < 0.05 and m["final_error_m"] < 0.05 and m["landed"]


def test_the_estimate_follows_the_vehicle_onto_the_ground(mission):
    """The IMU sees the touchdown (its sample is the mean over its interval): the ESKF neither
    keeps descending nor rejects the mocap afterwards."""
    _, r = mission
    assert abs(r.measurement[-1, 8] - r.state[-1, 2]) < 0.01
    assert r.extra[-1, r.extra_names.index("est_rejected_position")] == 0


def test_the_imu_reading_is_the_mean_over_its_interval():
    """At 500 Hz on a 1 kHz plant, a touchdown stops the vehicle within one plant step: the mean
    specific force over the IMU's interval carries that velocity change (noiseless sensors)."""
    table = with_changes(MISSION, **{"sensors.noiseless": True})
    r = run_scenario(scenario_from_table(table))
    fz = r.extra[:, r.extra_names.index("imu_accel_B_z_mps2")]
    i = int(np.flatnonzero(r.state[:, 2] > 0.0)[-1])  # last airborne row
    window = slice(i - 5, i + 6)
    g = 9.8
    # the excess over gravity integrates to the stopped descent speed (about 0.2 m/s)
    dv = np.sum(fz[window] - g) * 0.002
    assert dv == pytest.approx(r.metrics["contact"]["touchdown_speed_mps"], rel=0.35)


def test_land_detector_does_not_fire_before_the_descent(mission):
    scenario, r = mission
    landed = r.extra[:, r.extra_names.index("pos_ctrl_landed")]
    assert landed[r.t_s < scenario.trajectory.segments[3]].max() == 0.0


def test_a_far_start_approaches_at_the_bounded_speed():
    """A hold point 4 m away: the approach speed stays near max_correction_speed_mps (2 m/s) and
    it arrives without overshooting far or winding up. (At 0.8 Hz the cascaded PID's outer loop
    keeps only about 5 deg of phase margin and falls into a limit cycle of some 0.4 m after such a
    transient, with the feedback acceleration at its limit; 0.45 Hz keeps 30 deg.)"""
    table = with_changes(MISSION, duration_s=14.0, **{"initial.position_m": [0.0, 0.0, 1.5]})
    table["trajectory"] = {"kind": "hold", "point_m": [4.0, 0.0, 1.5]}
    table["position_control"] = {"bandwidth_hz": 0.45}
    with pytest.warns(UserWarning, match="trajectory starts 4 m from initial.position_m"):
        scenario = scenario_from_table(table)
    r = run_scenario(scenario)
    speed = np.linalg.norm(r.state[:, 3:5], axis=1)
    assert r.termination == "completed"
    assert 1.5 < speed.max() < 2.4
    assert r.state[:, 0].max() < 4.15
    assert np.linalg.norm(r.state[-1, :2] - [4.0, 0.0]) < 0.02


# -- validation -------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("changes", "key", "text"),
    [
        ({"trajectory.kind": "waypoints", "trajectory.waypoints_m": [[0.0, 0.0, 1.0]]}, "trajectory.waypoints_m", "2"),
        ({"trajectory.waypoints_m": [[1.0, 0.0, 1.0], [1.0, 0.0, 1.0]]}, "trajectory.waypoints_m[1]", "within 1 mm"),
        ({"trajectory.waypoints_m": [[1.0, 0.0]]}, "trajectory.waypoints_m", "[x, y, z]"),
        ({"trajectory.max_speed_mps": 0.0}, "trajectory.max_speed_mps", "(0, 30]"),
        ({"trajectory.radius_m": 2.0}, "trajectory.radius_m", "is not a key of kind = 'mission'"),
        ({"duration_s": 10.0}, "trajectory.waypoints_m", "longer than duration_s"),
        ({"trajectory.touchdown_speed_mps": 0.9}, "trajectory.touchdown_speed_mps", "below max_descent_speed_mps"),
        ({"trajectory.look_at_m": [1.0, 1.0]}, "trajectory.look_at_m", "only with yaw = 'look_at'"),
        ({"trajectory.yaw": "along_path", "trajectory.yaw_turns": [TURN]}, "trajectory.yaw_turns", "only with yaw"),
        ({"trajectory.yaw_turns": [{**TURN, "change_deg": 0.0}]}, "trajectory.yaw_turns[0].change_deg", "not be 0"),
        ({"position_control.max_feedback_accel_mps2": -1.0}, "position_control.max_feedback_accel_mps2", "(0, 100]"),
    ],
)
def test_bad_mission_keys_are_named(changes, key, text):
    with pytest.raises(ScenarioError) as exc:
        scenario_from_table(with_changes(MISSION, **changes))
    assert any(i.path == key and text in i.message for i in exc.value.issues), exc.value.issues


# -- metrics of batches and the suite ---------------------------------------------------------
def test_online_position_channels_equal_the_offline_ones():
    scenario = scenario_from_table(MISSION)
    spec = MetricSpec(windows={"all": (0.0, math.inf), "late": (6.0, 12.0)}, position=True)
    r = run_scenario(scenario, metric_spec=spec)
    online, offline = r.metrics["online"], metrics_from_result(r, spec)
    for key, value in offline.items():
        assert online[key] == pytest.approx(value, rel=1e-9, abs=1e-12), key
    assert online["all.pos_m.max_abs"] > 0.0 and online["touchdowns"] == 1.0
    assert online["touchdown_speed_mps"] == r.metrics["contact"]["touchdown_speed_mps"]


def test_a_batch_keeps_position_channels_and_touchdowns():
    from tricopter.sim.batch import sample_runs
    from tricopter.sweep.spec import Uncertain

    scenario = scenario_from_table(MISSION)
    runs = sample_runs((Uncertain("mass", "uniform", low=0.95, high=1.05),), 5, range(2))
    # the flight until the descent reaches the ground (after it the reference goes on below it)
    spec = MetricSpec(windows={"flight": (0.0, scenario.trajectory.end_s)}, position=True)
    df = simulate_batch(scenario, runs, workers=1, metric_spec=spec).rows
    assert "flight.pos_m.rms" in df.columns and "touchdown_speed_mps" in df.columns
    assert (df["termination"] == "completed").all()
    assert (df["touchdowns"] >= 1).all() and (df["touchdown_speed_mps"] <= 0.3).all()
    assert (df["flight.pos_m.rms"] < 0.05).all() and (df["flight.pos_m.rms_meas"] < 0.05).all()


def test_tracking_cli_writes_the_suite(tmp_path):
    out = tmp_path / "suite"
    done = subprocess.run(
        [sys.executable, "-m", "tricopter", "tracking", "--out", str(out), "--cases", "circle", "mission",
         "--controllers", "cascaded_pid", "--workers", "1", "--quiet"],
        capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    metrics = json.loads((out / "metrics.json").read_text())
    circle = metrics["circle"]["cascaded_pid"]
    for key in ("rms_pos_m", "max_pos_m", "p95_pos_m", "mean_offset_m", "rms_est_err_m", "max_tilt_deg"):
        assert isinstance(circle[key], float)
    assert circle["termination_reason"] == "completed" and circle["rms_pos_m"] <= 0.02
    assert circle["max_pos_m"] >= circle["p95_pos_m"] >= circle["rms_pos_m"] * 0.5
    mission = metrics["mission"]["cascaded_pid"]
    assert mission["touchdown_speed_mps"] <= 0.3 and mission["final_error_m"] <= 0.05
    assert all(mission["goals_met"].values())
    assert "| circle |" in (out / "metrics.md").read_text()
    for name in ("overview.png", "circle.png", "mission.png"):
        assert (out / name).stat().st_size > 20_000


# -- the inner kinds under the position loop --------------------------------------------------
@pytest.mark.parametrize(
    ("kind", "design", "bandwidth"),
    [
        ("cascaded_pid", "free_flight", 0.5),
        ("cascaded_pid", "paper", 0.5),
        ("adaptive_st", "paper", 0.4),
        ("lqg", "paper", 0.2),
        ("pid", "paper", 0.1),
        ("pid", "free_flight", 0.5),
        ("hinf", "paper", 0.1),
    ],
)
def test_each_kind_brings_its_outer_bandwidth_and_a_file_can_override_it(kind, design, bandwidth):
    table = with_changes(MISSION, **{"controller.kind": kind, "controller.design": design})
    assert scenario_from_table(table).position_gains.bandwidth_hz == bandwidth
    table["position_control"] = {"bandwidth_hz": 0.33}
    assert scenario_from_table(table).position_gains.bandwidth_hz == 0.33


def test_roll_and_pitch_accelerations_are_fed_forward():
    """On a circle the set points' roll and pitch accelerations are the rates' derivatives."""
    table = with_changes(MISSION, duration_s=8.0, **{"sensors.noiseless": True})
    table["initial"] = {"position_m": [0.0, 0.0, 1.5]}
    table["trajectory"] = {"kind": "circle", "center_m": [-2.0, 0.0, 1.5], "radius_m": 2.0, "speed_mps": 2.0}
    r = run_scenario(scenario_from_table(table))
    t, rate, acc = r.t_s, r.reference[:, 4:6], r.reference[:, 8:10]
    sel = (t > 0.5) & (t < 1.5)  # the speed ramps up: the feed-forward angles change
    numeric = np.gradient(rate, t, axis=0)
    assert np.abs(acc[sel]).max() > 0.05
    np.testing.assert_allclose(acc[sel], numeric[sel], atol=0.02 * np.abs(numeric[sel]).max() + 1e-3)


def test_a_yaw_turn_leans_for_the_tails_side_force():
    """A 180 deg turn in 3 s needs up to J_zz yaw'' / l1 = 0.6 N from the tail sideways; with the
    lean fed forward from the nominal model the cascaded PID holds the point within 5 cm."""
    from tricopter.analysis.tracking import tracking_position_metrics

    table = with_changes(MISSION, duration_s=12.0, **{"initial.position_m": [0.0, 0.0, 1.5]})
    table["trajectory"] = {"kind": "hold", "point_m": [0.0, 0.0, 1.5],
                           "yaw_turns": [{"time_s": 5.0, "duration_s": 3.0, "change_deg": 180.0}]}  # fmt: skip
    r = run_scenario(scenario_from_table(table))
    m = tracking_position_metrics(r, 3.0)
    assert r.termination == "completed" and m["max_pos_m"] < 0.05
    lean = r.extra[:, r.extra_names.index("pos_ctrl_lean_rad")]
    t = r.t_s
    # accelerating the turn (yaw'' > 0) needs F_y < 0: the lean goes more negative, then positive
    before = lean[(t > 3.0) & (t < 5.0)].mean()
    assert lean[(t > 5.4) & (t < 5.9)].mean() < before - math.radians(2.0)
    assert lean[(t > 7.1) & (t < 7.6)].mean() > before + math.radians(2.0)
