"""Flight sensors: the accelerometer against physics (rest, free fall, a coordinated turn), noise
levels against their densities, latencies, the rangefinder's geometry, seeded streams, batches."""

from __future__ import annotations

import copy
import math

import numpy as np
import pandas as pd
import pytest
from scipy.spatial.transform import Rotation

from helpers import BASE, with_changes
from tricopter.dynamics.plant import drag_wrench, rotor_wrench
from tricopter.sensors.flight import FLIGHT_LOG_NAMES
from tricopter.sim.batch import apply_factors, simulate_batch
from tricopter.sim.online_metrics import MetricSpec
from tricopter.sim.run import run_scenario
from tricopter.sim.scenario import scenario_from_table

ACCEL = ["imu_accel_B_x_mps2", "imu_accel_B_y_mps2", "imu_accel_B_z_mps2"]
GYRO = ["imu_gyro_B_x_radps", "imu_gyro_B_y_radps", "imu_gyro_B_z_radps"]

TABLE = {
    "duration_s": 0.2,
    "dt_s": 0.001,
    "control_rate_hz": 500,
    "mount": "free",
    "seed": 4,
    "vehicle": {"preset": "jin2017"},
    "controller": {"kind": "cascaded_pid"},
    "reference": {"altitude_m": 1.0},
    "initial": {"position_m": [0.0, 0.0, 20.0]},
    "sensors": {"kind": "flight", "noiseless": True},
    "termination": {"max_tilt_deg": 89.0},
}


def _table(**changes) -> dict:
    return with_changes(TABLE, **changes)


class Hold:
    """A Python controller that holds one actuator command (the vehicle flies open loop)."""

    signal_names: tuple[str, ...] = ()

    def __init__(self, u, rate_hz: float = 500.0):
        self.u, self.rate_hz = np.asarray(u, dtype=float), rate_hz

    def reset(self, rng):
        pass

    def update(self, t_s, y, ref):
        return self.u

    def signals(self):
        return np.zeros(0)


def _fly(table: dict, u, *, seed=None) -> tuple[pd.DataFrame, object]:
    scenario = scenario_from_table(table, base_dir=BASE)
    result = run_scenario(scenario, controller=Hold(u, table["control_rate_hz"]), seed=seed)
    return result.to_dataframe(), scenario


def _R(df: pd.DataFrame, i: int) -> Rotation:
    w, x, y, z = (df[f"q_WB_{c}"].iloc[i] for c in "wxyz")
    return Rotation.from_quat([x, y, z, w])


IDLE = [100.0, 100.0, 100.0, 0.0]  # the rotors' minimum speed, no tilt


def test_at_rest_on_tilted_ground_it_reads_the_negated_gravity_in_the_body():
    table = _table(
        **{"initial.position_m": [0.0, 0.0, 0.0], "initial.roll_deg": 10.0, "initial.pitch_deg": -5.0},
        **{"initial.yaw_deg": 30.0, "initial.actuators": "explicit", "initial.omega_radps": [100.0] * 3},
        **{"initial.tilt_deg": 0.0},
    )
    df, scenario = _fly(table, IDLE)
    assert np.all(df["p_W_z_m"] == 0.0) and np.all(df["v_W_z_mps"] == 0.0)  # it sat there
    g = scenario.vehicle.gravity_mps2
    expected = Rotation.from_euler("ZYX", [30.0, -5.0, 10.0], degrees=True).inv().apply([0.0, 0.0, g])
    np.testing.assert_allclose(df[ACCEL].to_numpy(), np.tile(expected, (len(df), 1)), atol=1e-9)
    assert expected[1] > 1.0 and expected[0] > 0.5  # the tilt shows: not a level reading


def test_in_free_fall_it_reads_only_the_non_gravitational_forces():
    no_drag = {"vehicle.overrides": {"drag": {"quadratic_Ns2pm2": [0.0, 0.0, 0.0]}}}
    idle = {"initial.actuators": "explicit", "initial.omega_radps": [100.0] * 3, "initial.tilt_deg": 0.0}
    table = _table(**no_drag, **idle, duration_s=1.0)
    df, scenario = _fly(table, IDLE)
    v = scenario.vehicle
    for i in (1, len(df) // 2, len(df) - 1):
        omega = df[["omega1_radps", "omega2_radps", "omega3_radps"]].iloc[i].to_numpy()
        force_B, _ = rotor_wrench(omega, float(df["tilt_rad"].iloc[i]), v)
        np.testing.assert_allclose(df[ACCEL].iloc[i].to_numpy(), force_B / v.mass_kg, atol=1e-6)
    assert np.abs(df[ACCEL].to_numpy()[1:]).max() < 0.1  # idle rotors: nearly weightless (t = 0 reads at rest)
    assert df["v_W_z_mps"].iloc[-1] < -9.0  # and it did fall

    # with drag, after a second of falling: rotors plus the drag of the plant, over g
    df, scenario = _fly(_table(**idle, duration_s=1.0), IDLE)
    i = len(df) - 1
    R = _R(df, i)
    v_B = R.inv().apply(np.array(df[["v_W_x_mps", "v_W_y_mps", "v_W_z_mps"]].iloc[i], dtype=float))
    omega = df[["omega1_radps", "omega2_radps", "omega3_radps"]].iloc[i].to_numpy()
    drag_B, _ = drag_wrench(v_B, scenario.vehicle)
    rotors_B, _ = rotor_wrench(omega, float(df["tilt_rad"].iloc[i]), scenario.vehicle)
    expected = (drag_B + rotors_B) / scenario.vehicle.mass_kg
    assert expected[2] > 0.5  # the drag of a 9 m/s fall is felt
    np.testing.assert_allclose(df[ACCEL].iloc[i].to_numpy(), expected, rtol=2e-3, atol=1e-3)


def test_in_a_coordinated_turn_it_reads_the_load_factor_along_the_body_z_axis():
    """Banked at 25 deg at 6 m/s with the rotors' thrust m g / cos(bank) along body z: the
    accelerometer reads (0, 0, g / cos(bank)) and the acceleration is the centripetal V^2 / r."""
    bank, speed = math.radians(25.0), 6.0
    table = _table(
        **{"vehicle.overrides": {"drag": {"quadratic_Ns2pm2": [0.0, 0.0, 0.0]}, "effects": {"tail_side_force": False}}},
        **{"initial.roll_deg": 25.0, "initial.velocity_mps": [speed, 0.0, 0.0], "duration_s": 0.02},
    )
    scenario = scenario_from_table(table, base_dir=BASE)
    v = scenario.vehicle
    G = v.gravity_mps2
    # rotor speeds for thrust m g / cos(bank) and no roll or pitch torque (tilt 0): linear in omega^2
    cols = np.array(
        [np.r_[rotor_wrench(e * 1.0, 0.0, v)[0][2], rotor_wrench(e * 1.0, 0.0, v)[1][:2]] for e in np.eye(3)]
    )
    omega_sq = np.linalg.solve(cols.T, [v.mass_kg * G / math.cos(bank), 0.0, 0.0])
    omega = np.sqrt(omega_sq)
    radius = speed**2 / (G * math.tan(bank))
    turn_rate = -speed / radius  # clockwise seen from above: the lift leans towards -y
    w_B = Rotation.from_euler("x", bank).inv().apply([0.0, 0.0, turn_rate])
    table["initial"].update(
        actuators="explicit", omega_radps=list(omega), tilt_deg=0.0, body_rate_degps=list(np.degrees(w_B))
    )
    df, _ = _fly(table, [*omega, 0.0])
    f = np.array(df[ACCEL].iloc[1], dtype=float)
    np.testing.assert_allclose(f, [0.0, 0.0, G / math.cos(bank)], rtol=1e-9, atol=1e-5)
    # and the vehicle is in that turn: its acceleration is the centripetal w x v, of size V^2 / r
    v_W = df[["v_W_x_mps", "v_W_y_mps", "v_W_z_mps"]].to_numpy()
    a_W = (v_W[2] - v_W[1]) / (df["t_s"].iloc[2] - df["t_s"].iloc[1])
    centripetal = np.cross([0.0, 0.0, turn_rate], 0.5 * (v_W[1] + v_W[2]))
    assert np.linalg.norm(centripetal) == pytest.approx(speed**2 / radius, rel=1e-4)
    np.testing.assert_allclose(a_W, centripetal, atol=1e-3)


def test_white_noise_levels_follow_the_noise_densities():
    sensors = {
        "kind": "flight",
        "imu": {"gyro_bias_walk_radps_rts": 0.0, "accel_bias_walk_mps2_rts": 0.0},
    }
    table = _table(
        **{"initial.position_m": [0.0, 0.0, 0.0], "initial.actuators": "explicit", "initial.omega_radps": [100.0] * 3},
        **{"initial.tilt_deg": 0.0, "duration_s": 20.0, "sensors": sensors},
    )
    df, scenario = _fly(table, IDLE)
    imu = scenario.sensors.imu
    gyro = df[GYRO].to_numpy()
    accel = df[ACCEL].to_numpy()
    n = len(df)
    for data, density in ((gyro, imu.gyro_noise_density_radps_rthz), (accel, imu.accel_noise_density_mps2_rthz)):
        expected = density * math.sqrt(imu.rate_hz)
        std = data.std(axis=0, ddof=1)
        np.testing.assert_allclose(std, expected, rtol=4.0 / math.sqrt(2 * n))  # 4 sigma of a std estimate
    # the bias is one draw per run: the mean sits off zero by about the initial std
    offset = gyro.mean(axis=0)
    assert np.all(np.abs(offset) < 5 * imu.gyro_bias_initial_radps) and np.any(np.abs(offset) > 1e-4)


def test_a_position_sample_is_available_one_latency_after_it_was_taken():
    table = _table(
        **{"control_rate_hz": 1000, "initial.velocity_mps": [0.0, 0.0, 3.0], "duration_s": 0.3},
        sensors={"kind": "flight", "noiseless": True, "position": {"rate_hz": 200.0, "latency_s": 0.015}},
    )
    df, _ = _fly(table, IDLE)
    t = df["t_s"].to_numpy()
    for i in range(20, len(df), 7):
        taken = math.floor((t[i] - 0.015) / 0.005 + 1e-9) * 0.005  # the newest sample whose latency has passed
        j = round(taken / 0.001)
        assert df["pos_p_W_z_m"].iloc[i] == pytest.approx(df["p_W_z_m"].iloc[j], abs=1e-12), t[i]
    # a velocity-measuring source reports the truth's velocity at the same delay
    table["sensors"]["position"] = {"source": "rtk", "rate_hz": 10.0, "latency_s": 0.1}
    table["sensors"].pop("noiseless")
    df, _ = _fly(table, IDLE)
    i = len(df) - 1  # t = 0.3: the sample taken at 0.2 s
    assert df["pos_v_W_z_mps"].iloc[i] == pytest.approx(df["v_W_z_mps"].iloc[200], abs=0.5)
    assert df["pos_p_W_z_m"].iloc[i] == pytest.approx(df["p_W_z_m"].iloc[200], abs=0.1)


def test_the_rangefinder_measures_along_the_tilted_body_axis():
    table = _table(
        **{"initial.position_m": [0.0, 0.0, 5.0], "initial.roll_deg": 20.0, "initial.pitch_deg": 10.0},
        sensors={"kind": "flight", "noiseless": True, "rangefinder": {"latency_s": 0.0, "rate_hz": 500.0}},
    )
    df, _ = _fly(table, IDLE)
    roll, pitch = df["roll_rad"].to_numpy(), df["pitch_rad"].to_numpy()
    np.testing.assert_allclose(df["range_m"], df["p_W_z_m"] / (np.cos(roll) * np.cos(pitch)), rtol=1e-9)
    table["initial"]["position_m"] = [0.0, 0.0, 0.05]  # below its minimum range: no reading
    df, _ = _fly(table, IDLE)
    assert np.isnan(df["range_m"].iloc[0])


def test_a_gnss_glitch_and_outage_show_in_the_samples():
    position = {"source": "gnss", "glitch_s": [0.3, 0.5], "glitch_m": [20.0, 0.0, 0.0], "outage_s": [0.6, 0.8]}
    table = _table(duration_s=1.0, sensors={"kind": "flight", "position": position})
    df, _ = _fly(table, IDLE)
    x = df["pos_p_W_x_m"].to_numpy()
    t = df["t_s"].to_numpy()
    in_glitch = (t >= 0.3 + 0.1 + 0.1) & (t < 0.5 + 0.1)  # samples taken in the window, seen 0.1 s later
    assert np.all(x[in_glitch] > 15.0) and np.all(np.abs(x[t < 0.35]) < 10.0)
    held = (t >= 0.6 + 0.1) & (t < 0.8 + 0.1)  # no new sample: the last one held
    assert np.unique(x[held]).size == 1


def test_same_seed_same_samples_and_one_noise_off_leaves_the_others():
    table = _table(duration_s=0.5, sensors={"kind": "flight"})
    a, _ = _fly(table, IDLE, seed=9)
    b, _ = _fly(table, IDLE, seed=9)
    pd.testing.assert_frame_equal(a, b)
    c, _ = _fly(table, IDLE, seed=10)
    assert not np.allclose(a[ACCEL], c[ACCEL])
    quiet = copy.deepcopy(table)
    quiet["sensors"]["baro"] = {"noise_m": 0.0}
    d, _ = _fly(quiet, IDLE, seed=9)
    pd.testing.assert_frame_equal(
        a[GYRO + ACCEL + ["mag_yaw_rad", "pos_p_W_x_m"]], d[GYRO + ACCEL + ["mag_yaw_rad", "pos_p_W_x_m"]]
    )
    assert not np.allclose(a["baro_alt_m"], d["baro_alt_m"])


def test_flight_sensors_in_a_batch_equal_single_runs():
    table = _table(duration_s=0.4, sensors={"kind": "flight", "position": {"source": "gnss"}})
    table["controller"] = {"kind": "cascaded_pid"}
    table["initial"]["position_m"] = [0.0, 0.0, 1.0]
    scenario = scenario_from_table(table, base_dir=BASE)
    runs = pd.DataFrame({"run": [0, 1], "f_sensor_noise": [0.5, 2.0], "f_mass": [1.0, 1.1], "seed": [3, 4]})
    batch = simulate_batch(scenario, runs, metric_spec=MetricSpec(), workers=1, stride=1)
    for rec in batch.rows.to_dict("records"):
        single = run_scenario(
            apply_factors(scenario, {"sensor_noise": rec["f_sensor_noise"], "mass": rec["f_mass"]}), seed=rec["seed"]
        )
        traj = batch.trajectories[rec["run"]]
        assert rec["termination"] == single.termination
        np.testing.assert_allclose(traj.state, single.state, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(traj.measurement, single.measurement, rtol=1e-12, atol=1e-12)


def test_results_keep_the_sensor_columns(tmp_path):
    from tricopter.sim.results import SimResult

    scenario = scenario_from_table(_table(sensors={"kind": "flight"}), base_dir=BASE)
    result = run_scenario(scenario, controller=Hold(IDLE))
    result.save(tmp_path)
    back = SimResult.load(tmp_path)
    assert back.extra_names == FLIGHT_LOG_NAMES
    np.testing.assert_array_equal(back.extra, result.extra)
    hover = scenario_from_table({**TABLE, "sensors": {}}, base_dir=BASE)
    assert run_scenario(hover).extra_names == ()  # the test bed's sensors add no columns
