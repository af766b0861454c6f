"""Trajectories and the position loop in front of an attitude/altitude kind."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from helpers import BASE, with_changes
from tricopter.dynamics.trim import trim
from tricopter.errors import ScenarioError
from tricopter.references.trajectory import Trajectory
from tricopter.sim.batch import simulate_batch
from tricopter.sim.online_metrics import MetricSpec
from tricopter.sim.run import run_scenario
from tricopter.sim.scenario import scenario_from_table

HOLD = {
    "duration_s": 12.0,
    "mount": "free",
    "seed": 1,
    "vehicle": {"preset": "jin2017"},
    "controller": {"kind": "cascaded_pid"},
    "initial": {"position_m": [0.0, 0.0, 1.5]},
    "sensors": {"kind": "flight"},
    "estimator": {"kind": "eskf"},
    "trajectory": {"kind": "hold", "point_m": [0.0, 0.0, 1.5]},
}
P = ["p_W_x_m", "p_W_y_m", "p_W_z_m"]
TP = ["traj_p_W_x_m", "traj_p_W_y_m", "traj_p_W_z_m"]


@pytest.mark.parametrize(
    "trajectory",
    [
        Trajectory("circle", point_m=(1.0, -2.0, 1.5), radius_m=2.0, speed_mps=2.5, phase_deg=30.0, ramp_s=1.5),
        Trajectory("circle", radius_m=1.0, speed_mps=-1.0, ramp_s=0.7, start_s=0.5, yaw="along_path"),
        Trajectory("figure_eight", amplitude_m=(2.0, 1.0), speed_mps=3.0, ramp_s=2.0, yaw="along_path"),
        Trajectory("steps", steps=((1.0, (1.0, 0.5, 2.0)), (2.5, (0.0, -1.0, 1.0))), smoothing_s=0.4),
    ],
    ids=["circle", "circle_cw_along", "figure_eight", "steps"],
)
def test_trajectory_derivatives_match_finite_differences(trajectory):
    """Velocity, acceleration, jerk and yaw rate against central differences of the next lower
    derivative (an independent check of the closed forms)."""
    h = 1e-4
    for t in np.linspace(0.05, 4.0, 40):
        now, ahead, behind = trajectory.at(t), trajectory.at(t + h), trajectory.at(t - h)
        for lower, upper in ((slice(0, 3), slice(3, 6)), (slice(3, 6), slice(6, 9)), (slice(6, 9), slice(9, 12))):
            numeric = (ahead[lower] - behind[lower]) / (2 * h)
            np.testing.assert_allclose(now[upper], numeric, atol=2e-4 * (1 + np.abs(numeric).max()), err_msg=str(t))
        if trajectory.yaw == "along_path" and np.hypot(now[3], now[4]) > 0.2:
            dyaw = math.remainder(ahead[12] - behind[12], 2 * math.pi) / (2 * h)
            assert now[13] == pytest.approx(dyaw, abs=1e-3)


def test_trajectory_speeds_are_what_was_asked():
    circle = Trajectory("circle", radius_m=2.0, speed_mps=2.0, ramp_s=1.0)
    assert np.hypot(*circle.at(5.0)[3:5]) == pytest.approx(2.0, rel=1e-12)
    assert np.hypot(*circle.at(0.0)[3:5]) == 0.0  # the ramp starts from rest
    eight = Trajectory("figure_eight", amplitude_m=(2.0, 1.0), speed_mps=3.0, ramp_s=1.0)
    speeds = [np.hypot(*eight.at(t)[3:5]) for t in np.linspace(2.0, 12.0, 4001)]
    assert max(speeds) == pytest.approx(3.0, rel=1e-4)


def _fly(table: dict):
    result = run_scenario(scenario_from_table(table, base_dir=BASE))
    assert result.termination == "completed"
    df = result.to_dataframe()
    late = df["t_s"] >= 4.0
    err = df[P].to_numpy() - df[TP].to_numpy()
    return df, err[late]


def test_holding_a_point_on_the_estimate_leans_for_the_tail():
    df, err = _fly(HOLD)
    assert np.sqrt((err**2).sum(axis=1).mean()) < 0.01
    assert np.abs(err.mean(axis=0)).max() < 0.003
    scenario = scenario_from_table(HOLD, base_dir=BASE)
    trim_roll = trim(scenario.controller_model, scenario.mount).roll_rad
    assert abs(trim_roll) > math.radians(2.0)  # the tricopter's hover is not level
    lean = df["pos_ctrl_lean_rad"].to_numpy()[df["t_s"] >= 4.0]
    assert lean.mean() == pytest.approx(trim_roll, abs=math.radians(0.3))


def test_without_the_lean_and_the_integrator_the_tail_pushes_it_off_by_g_tan_roll_over_kp():
    table = with_changes(HOLD, **{"position_control.k_i": 0.0, "position_control.lean_for_side_force": False})
    _, err = _fly(table)
    scenario = scenario_from_table(table, base_dir=BASE)
    roll = trim(scenario.vehicle, scenario.mount).roll_rad
    k_p = scenario.position_gains.resolved()[0]
    expected = scenario.vehicle.gravity_mps2 * math.tan(roll) / k_p  # the side force's acceleration over k_p
    assert abs(expected) > 0.01
    assert err.mean(axis=0)[1] == pytest.approx(expected, rel=0.2)
    # either the lean or the integrator takes it away (the integrator within these 12 s at 0.8 Hz:
    # at the cascaded PID's default 0.5 Hz it is four times slower)
    for change in ({"position_control.k_i": 0.0}, {"position_control.lean_for_side_force": False}):
        _, err = _fly(with_changes(HOLD, **change, **{"position_control.bandwidth_hz": 0.8}))
        assert abs(err.mean(axis=0)[1]) < 0.003


def test_a_circle_is_tracked_to_centimetres():
    table = with_changes(
        HOLD, trajectory={"kind": "circle", "center_m": [-2.0, 0.0, 1.5], "radius_m": 2.0, "speed_mps": 2.0}
    )
    df, err = _fly(table)
    assert np.sqrt((err[:, :2] ** 2).sum(axis=1).mean()) < 0.02
    speed = np.hypot(df["v_W_x_mps"], df["v_W_y_mps"]).to_numpy()[df["t_s"] >= 4.0]
    assert speed.mean() == pytest.approx(2.0, rel=0.02)


def test_a_circle_with_the_heading_along_the_path():
    table = with_changes(
        HOLD,
        trajectory={"kind": "circle", "center_m": [-2.0, 0.0, 1.5], "speed_mps": 1.0, "yaw": "along_path"},
        **{"initial.yaw_deg": 90.0, "position_control.bandwidth_hz": 0.4},
    )
    df, err = _fly(table)
    assert np.sqrt((err[:, :2] ** 2).sum(axis=1).mean()) < 0.03
    late = df["t_s"] >= 4.0
    heading_error = np.angle(np.exp(1j * (df["yaw_rad"] - df["traj_yaw_rad"])))[late]
    assert np.degrees(np.abs(heading_error)).max() < 5.0
    assert np.ptp(np.unwrap(df["yaw_rad"].to_numpy())) > 1.5 * math.pi  # through the +-180 deg wrap


def test_a_batch_with_a_trajectory_equals_single_runs():
    circle = {"kind": "circle", "center_m": [-2.0, 0.0, 1.5], "ramp_s": 0.5}  # at speed within the 1 s
    table = with_changes(HOLD, duration_s=1.0, trajectory=circle)
    scenario = scenario_from_table(table, base_dir=BASE)
    runs = pd.DataFrame({"run": [0, 1], "seed": [4, 5]})
    batch = simulate_batch(scenario, runs, metric_spec=MetricSpec(), workers=1, stride=1)
    for rec in batch.rows.to_dict("records"):
        single = run_scenario(scenario, seed=rec["seed"])
        traj = batch.trajectories[rec["run"]]
        assert traj.extra_names == single.extra_names
        np.testing.assert_allclose(traj.extra, single.extra, rtol=1e-12, atol=1e-12, equal_nan=True)


@pytest.mark.parametrize(
    ("change", "needle"),
    [
        ({"reference": {"altitude_m": 1.0}}, "reference cannot be given together with [trajectory]"),
        ({"mount": "testbed"}, "trajectory needs mount = 'free'"),
        ({"trajectory": {"kind": "spiral"}}, "trajectory.kind must be one of"),
        ({"trajectory": {"kind": "circle", "speed_mps": 0.0}}, "trajectory.speed_mps must not be 0"),
        ({"trajectory": {"kind": "hold", "radius_m": 2.0}}, "trajectory.radius_m is not a key of kind = 'hold'"),
        ({"trajectory": {"kind": "steps"}}, "trajectory.steps kind = 'steps' needs at least one"),
        (
            {"trajectory": {"kind": "steps", "steps": [{"time_s": 20.0, "position_m": [0.0, 0.0, 1.0]}]}},
            "trajectory.steps[0].time_s must be < duration_s = 12",
        ),
        ({"trajectory": {"kind": "circle", "start_s": 30.0}}, "trajectory.start_s must be < duration_s"),
        ({"trajectory": {"kind": "hold", "yaw": "along_path", "yaw_deg": 10.0}}, "yaw_deg is used only with"),
        ({"position_control": {"max_tilt_deg": 80.0}}, "position_control.max_tilt_deg must be in (0, 60]"),
    ],
)
def test_bad_trajectory_tables_name_the_key(change, needle):
    table = {**HOLD, **change}
    with pytest.raises(ScenarioError) as err:
        scenario_from_table(table, base_dir=BASE)
    assert needle in str(err.value)


def test_position_control_without_a_trajectory_is_refused():
    table = {k: v for k, v in HOLD.items() if k != "trajectory"}
    table = {**table, "reference": {"altitude_m": 1.5}, "position_control": {"bandwidth_hz": 0.5}}
    with pytest.raises(ScenarioError, match="position_control is used only with a"):
        scenario_from_table(table, base_dir=BASE)


# -- the drag fed forward through the wind the integral is explained as ------------------------------
WINDY_CIRCLE = with_changes(
    HOLD,
    duration_s=20.0,
    controller={"kind": "pid"},
    trajectory={"kind": "circle", "center_m": [-2.0, 0.0, 1.5], "radius_m": 2.0, "speed_mps": 2.0, "ramp_s": 2.0},
    disturbances=[
        {"type": "wind_steady", "start_s": 0.0, "end_s": 20.0, "velocity_W_mps": [3.0, 1.0, 0.0], "ramp_s": 1.0}
    ],
)


def test_a_steady_wind_is_explained_as_itself_and_its_drag_fed_forward():
    """In a steady 3.2 m/s wind the circle's airspeed runs from 1.2 to 5.2 m/s: the drag the loop
    feeds forward must be the plant's, and the wind it is explained as the wind that blows (the
    nominal model's drag is the true one here)."""
    df, err = _fly(WINDY_CIRCLE)
    late = df["t_s"] >= 12.0
    wind = df.loc[late, ["pos_ctrl_wind_W_x_mps", "pos_ctrl_wind_W_y_mps"]].to_numpy()
    assert wind.mean(axis=0) == pytest.approx([3.0, 1.0], abs=0.25)
    # the drag fed forward against the true drag on the reference's airspeed (per body axis, at the
    # vehicle's heading, which stays near 0 on this circle)
    scenario = scenario_from_table(WINDY_CIRCLE, base_dir=BASE)
    quad = scenario.vehicle.drag.quadratic_Ns2pm2
    air = df.loc[late, ["traj_v_W_x_mps", "traj_v_W_y_mps"]].to_numpy() - [3.0, 1.0]
    true = np.abs(air) * air * np.asarray(quad[:2]) / scenario.vehicle.mass_kg
    fed = df.loc[late, ["pos_ctrl_drag_ff_x_mps2", "pos_ctrl_drag_ff_y_mps2"]].to_numpy()
    assert np.abs(true).max() > 0.3  # the drag changes by more than 0.3 m/s^2 around the circle
    assert np.sqrt(((fed - true) ** 2).mean()) < 0.1 * np.sqrt((true**2).mean())
    # and the circle is followed far closer than without it
    _, err_off = _fly(with_changes(WINDY_CIRCLE, **{"position_control.drag_feedforward": False}))
    rms, rms_off = (np.sqrt((e[:, :2] ** 2).sum(axis=1).mean()) for e in (err, err_off))
    assert rms < 0.35 * rms_off, (rms, rms_off)


def test_without_the_drag_feed_forward_nothing_is_explained_as_wind():
    df, _ = _fly(with_changes(WINDY_CIRCLE, **{"position_control.drag_feedforward": False}))
    for c in ("pos_ctrl_wind_W_x_mps", "pos_ctrl_wind_W_y_mps", "pos_ctrl_drag_ff_x_mps2", "pos_ctrl_drag_ff_y_mps2"):
        assert (df[c] == 0.0).all()


@pytest.mark.parametrize(
    ("linear", "quadratic", "fed"),
    [
        ((0.0, 0.0, 0.0), (0.018, 0.018, 0.03), 1),
        ((0.1, 0.1, 0.0), (0.0, 0.0, 0.0), 1),
        ((0.1, 0.0, 0.0), (0.0, 0.0, 0.0), 0),  # no drag along body y: no slope to explain wind by
        ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0),
    ],
)
def test_the_drag_is_fed_forward_only_with_drag_on_both_horizontal_axes(linear, quadratic, fed):
    from tricopter.control.position import PositionGains, position_params
    from tricopter.params import load_vehicle

    model = load_vehicle("jin2017").replace(
        **{"drag.linear_Nspm": list(linear), "drag.quadratic_Ns2pm2": list(quadratic)}
    )
    assert position_params(PositionGains(), model, 500.0).drag_ff == fed
