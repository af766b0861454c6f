"""Identification from a flight log: the replay's IMU is the flight sensors' own, a mis-labelled
vehicle's parameters are found again from a noisy flight, the command writes what it says, and a
log that cannot be used is refused with what is missing."""

from __future__ import annotations

import json
import math
import re

import numpy as np
import pytest

from corpus import assert_refused, cli, files
from tricopter.identify import LogError, flight_log_from_run, identify, read_log
from tricopter.identify.fit import UNKNOWNS, segments
from tricopter.identify.replay import replay_outputs_into
from tricopter.params import load_vehicle
from tricopter.sim.results import SimResult
from tricopter.sim.run import run_scenario
from tricopter.sim.scenario import scenario_from_table
from tricopter.state import Q_WB, V_W, W_B

TRUTH = load_vehicle("jin2017")


def doublets(duration_s: float, per_axis: int) -> tuple[list[dict], float]:
    """Doublets on roll, pitch, yaw and altitude (absolute set points), ``per_axis`` of each."""
    steps, t = [], 1.5
    for axis, amp, base in (
        ("roll_deg", 8.0, 0.0),
        ("pitch_deg", 8.0, 0.0),
        ("yaw_deg", 10.0, 0.0),
        ("altitude_m", 0.2, 2.0),
    ):
        for k in range(per_axis):
            w = 0.25 + 0.3 * k
            steps += [
                {"time_s": t, axis: base + amp},
                {"time_s": t + w, axis: base - amp},
                {"time_s": t + 2 * w, axis: base},
            ]
            t += 2 * w + 0.5
    return [s for s in steps if s["time_s"] < duration_s], t


def sysid_table(duration_s: float = 16.0, noiseless: bool = False, per_axis: int = 2) -> dict:
    steps, _ = doublets(duration_s, per_axis)
    sensors = {"kind": "flight", "position": {"source": "mocap"}}
    if noiseless:
        sensors["noiseless"] = True
    return {
        "description": "doublets for identification",
        "duration_s": duration_s,
        "dt_s": 0.001,
        "control_rate_hz": 500,
        "seed": 5,
        "mount": "free",
        "vehicle": {"preset": "jin2017"},
        "controller": {"kind": "cascaded_pid"},
        "reference": {"altitude_m": 2.0, "smoothing_s": 0.03, "steps": steps},
        "initial": {"position_m": [0.0, 0.0, 2.0]},
        "sensors": sensors,
        "estimator": {"kind": "eskf"},
    }


def _fly(table: dict, out):
    result = run_scenario(scenario_from_table(table))
    assert result.completed, result.termination
    result.save(out)
    return out


@pytest.fixture(scope="module")
def noisy_run(tmp_path_factory):
    return _fly(sysid_table(), tmp_path_factory.mktemp("sysid") / "run")


@pytest.fixture(scope="module")
def clean_run(tmp_path_factory):
    return _fly(sysid_table(8.0, noiseless=True, per_axis=1), tmp_path_factory.mktemp("sysid_clean") / "run")


def guessed() -> object:
    """The jin2017 vehicle mis-labelled: every unknown off by 20-50 % (mass and geometry kept)."""
    J = TRUTH.inertia_kgm2
    return TRUTH.replace(
        **{
            "rotor.thrust_coeff_Ns2prad2": TRUTH.rotor.thrust_coeff_Ns2prad2 * 0.8,
            "rotor.reaction_coeff_m": TRUTH.rotor.reaction_coeff_m * 1.3,
            "rotor.time_constant_s": TRUTH.rotor.time_constant_s * 0.6,
            "servo.time_constant_s": TRUTH.servo.time_constant_s * 1.5,
            "inertia_kgm2": [[J[0][0] * 1.4, 0, 0], [0, J[1][1] * 0.7, 0], [0, 0, J[2][2] * 1.3]],
            "drag.quadratic_Ns2pm2": [0.01, 0.01, 0.05],
        }
    )


def test_replay_reads_what_the_flight_sensors_imu_reads(clean_run):
    """Restarted from the TRUE state at each segment, the replay's body rates and specific force
    are the flight sensors' own IMU samples (noiseless, biases removed): the IMU's mean over its
    period, the specific force from the velocity change over each plant step."""
    run = SimResult.load(clean_run)
    log = flight_log_from_run(clean_run)
    n = run.t_s.size
    starts = np.arange(250, n - 10, 250)  # compared from 1 s on, after a lead-in (as identification's)
    body = np.concatenate([run.state[starts][:, V_W], run.state[starts][:, Q_WB], run.state[starts][:, W_B]], axis=1)
    w, f = np.zeros((n, 3)), np.zeros((n, 3))
    ends = np.append(starts[1:], n)
    jump = np.zeros(starts.size, bool)
    segs = (starts, ends, jump, body, w, f)
    done = replay_outputs_into(TRUTH.record, run.t_s, run.command, 1e-3, log.imu_window_s, False, *segs)
    assert done == n
    col = run.extra_names.index
    gyro = run.extra[:, col("imu_gyro_B_x_radps") : col("imu_gyro_B_x_radps") + 3]
    gyro = gyro - run.extra[:, col("imu_gyro_bias_B_x_radps") : col("imu_gyro_bias_B_x_radps") + 3]
    accel = run.extra[:, col("imu_accel_B_x_mps2") : col("imu_accel_B_x_mps2") + 3]
    accel = accel - run.extra[:, col("imu_accel_bias_B_x_mps2") : col("imu_accel_bias_B_x_mps2") + 3]
    sel = slice(500, None)
    moving = np.std(gyro[sel], axis=0)
    assert np.all(moving > 0.1)  # the doublets move every axis
    assert np.sqrt(np.mean((gyro[sel] - w[sel]) ** 2, axis=0)).max() < 1e-4
    assert np.sqrt(np.mean((accel[sel] - f[sel]) ** 2, axis=0)).max() < 2e-3
    # a vehicle off by 20 % reads differently: the comparison can fail
    v = guessed().record
    replay_outputs_into(v, run.t_s, run.command, 1e-3, log.imu_window_s, False, *segs)
    assert np.sqrt(np.mean((gyro[sel] - w[sel]) ** 2, axis=0)).max() > 1e-2


def test_replay_of_an_integrating_imu_is_the_mean_rate_over_each_sample(clean_run):
    """An IMU that reports delta angles (ArduPilot's SIDD) reads the mean rate over its period: the
    replay's trapezoidal mean over 1 ms steps, and over one step per sample (a DataFlash log's
    replay), is that mean as a 0.05 ms-step replay's is (within 1 % and 3 % of the rate's spread),
    where the mean of the steps' end values (the flight sensors' model) and the rate at the sample
    are off by over twice and four times as much; the specific force is the mean over the steps
    either way."""
    run = SimResult.load(clean_run)
    n = run.t_s.size
    starts = np.arange(250, n - 10, 250)
    body = np.concatenate([run.state[starts][:, V_W], run.state[starts][:, Q_WB], run.state[starts][:, W_B]], axis=1)
    ends, jump = np.append(starts[1:], n), np.zeros(starts.size, bool)
    period = float(np.median(np.diff(run.t_s)))

    def replay(step_s, window_s, delta_angles):
        w, f = np.zeros((n, 3)), np.zeros((n, 3))
        assert replay_outputs_into(TRUTH.record, run.t_s, run.command, step_s, window_s, delta_angles,
                                   starts, ends, jump, body, w, f) == n  # fmt: skip
        keep = np.ones(n, bool)
        keep[:500] = False
        keep[starts] = False  # a restart's first sample is the step into it
        return w[keep], f[keep]

    w_mean, f_mean = replay(5e-5, period, False)  # the continuous mean, to 0.025 ms
    spread = np.std(w_mean, axis=0)

    def error(w):
        return np.sqrt(np.mean((w - w_mean) ** 2, axis=0)) / spread

    w_trapezoid, f_trapezoid = replay(1e-3, period, True)
    w_one_step, _ = replay(period, period, True)
    step_ends, at_sample = error(replay(1e-3, period, False)[0]), error(replay(1e-3, 0.0, False)[0])
    assert error(w_trapezoid).max() < 0.01 and error(w_one_step).max() < 0.03, (error(w_trapezoid), error(w_one_step))
    assert np.all(step_ends > 2.0 * error(w_trapezoid)), (step_ends, error(w_trapezoid))
    assert np.all(at_sample > 4.0 * error(w_trapezoid)), (at_sample, error(w_trapezoid))
    assert np.all(np.sqrt(np.mean((f_trapezoid - f_mean) ** 2, axis=0)) < 1e-3 * np.std(f_mean, axis=0))


def test_segments_leave_the_lead_in_and_hold_out_every_fourth(noisy_run):
    log = flight_log_from_run(noisy_run)
    segs, use = segments(log, 1.0)
    assert use[0] == 0 and np.all(use[1:] != 0)
    assert log.t_s[segs[0, 1]] - log.t_s[segs[0, 0]] == pytest.approx(1.0, abs=0.003)
    assert np.all(segs[1:, 0] == segs[:-1, 1])  # consecutive, no sample twice
    assert [int(u) for u in use[1:9]] == [1, 1, 1, 2, 1, 1, 1, 2]


def test_a_mislabelled_vehicle_is_found_from_a_noisy_flight(noisy_run):
    log = flight_log_from_run(noisy_run)
    start = guessed()
    said = []
    ident = identify(log, start, progress=said.append)
    assert any("flights of the log" in s for s in said)
    tolerance = {"b": 0.01, "J_xx": 0.01, "J_yy": 0.01, "J_zz": 0.02, "tau_motor": 0.02, "tau_servo": 0.05, "c": 0.05}
    for u in UNKNOWNS:
        e = ident.estimate(u.name)
        truth = u.get(TRUTH)
        assert e.start == pytest.approx(u.get(start))
        if u.name in tolerance:
            assert e.determined, e
            assert abs(e.value / truth - 1.0) < tolerance[u.name], (e, truth)
            assert abs(e.value - truth) <= 2.0 * e.sigma, (e, truth)  # inside the stated 2-sigma interval
            assert 0.0 < e.sigma < 0.05 * truth  # and the interval says something
            assert e.sigma_model == 0.0 and e.sigma_statistical == e.sigma  # a run's log: no model error known
    for ch in ("gyro_x", "gyro_y", "gyro_z", "accel_z"):
        assert ident.vaf_heldout_pct[ch] > 95.0, ident.vaf_heldout_pct
    # the identified vehicle is the vehicle file's own type, validated, with the start's mass and arms
    v = ident.vehicle
    assert v.mass_kg == start.mass_kg and v.geometry == start.geometry
    assert v.rotor.thrust_coeff_Ns2prad2 == pytest.approx(ident.estimate("b").value)
    assert np.all(np.abs(ident.correlation) <= 1.0 + 1e-9) and np.allclose(np.diag(ident.correlation), 1.0)
    assert 0.0 <= ident.servo_delay_s < 5e-4  # the plant's servo has no dead time of its own


def test_the_command_writes_a_vehicle_that_flies(noisy_run, tmp_path, monkeypatch, capsys):
    guess = tmp_path / "guess.toml"
    import tomli_w

    guess.write_text(tomli_w.dumps(guessed().to_table()))
    code, out, err = cli(
        ["identify", str(noisy_run), "--out", "ident", "--vehicle", str(guess)], tmp_path, monkeypatch, capsys
    )
    assert code == 0, err
    d = tmp_path / "ident"
    assert {
        "vehicle.toml",
        "report.md",
        "identification.json",
        "heldout.parquet",
        "heldout.png",
        "residuals.png",
        "estimates.png",
    } <= files(d)
    v = load_vehicle(d / "vehicle.toml")
    assert v.rotor.thrust_coeff_Ns2prad2 == pytest.approx(TRUTH.rotor.thrust_coeff_Ns2prad2, rel=0.01)
    summary = json.loads((d / "identification.json").read_text())
    assert summary["estimates"]["J_xx"]["value"] == pytest.approx(v.inertia_kgm2[0][0])
    assert summary["vaf_heldout_pct"]["gyro_x"] > 95.0
    report = (d / "report.md").read_text()
    assert "| J_xx |" in report and "±" in report
    assert "J_xx" in out and "held-out VAF" in out
    # a scenario flies the identified vehicle file
    table = sysid_table(1.0)
    table["reference"]["steps"] = []
    table["vehicle"] = {"file": str(d / "vehicle.toml")}
    assert run_scenario(scenario_from_table(table)).completed


def test_a_log_without_excitation_names_the_axis(tmp_path):
    table = sysid_table(6.0)
    table["reference"]["steps"] = [s for s in table["reference"]["steps"] if "roll_deg" in s and s["time_s"] < 5.0]
    table["sensors"]["noiseless"] = True
    run = _fly(table, tmp_path / "roll_only")
    with pytest.raises(LogError) as info:
        identify(flight_log_from_run(run), TRUTH)
    text = str(info.value)
    assert "no excitation on" in text and "pitch" in text and "yaw" in text and "roll (" not in text


def test_a_log_too_short_says_how_long_it_must_be(tmp_path):
    run = _fly(sysid_table(4.4, per_axis=1), tmp_path / "short")
    log = flight_log_from_run(run)
    with pytest.raises(LogError, match=r"needs at least 4 \(5 s in the air\)"):
        identify(log, TRUTH, segment_s=1.0)


def test_bad_logs_are_refused(tmp_path, monkeypatch, capsys, clean_run):
    (tmp_path / "text.BIN").write_text("not a log\n")
    (tmp_path / "truncated.BIN").write_bytes(b"\xa3\x95\x80\x80\x00")
    (tmp_path / "empty_dir").mkdir()
    testbed = tmp_path / "testbed"
    SimResult.load(clean_run).with_metadata(scenario={**SimResult.load(clean_run).scenario, "mount": "testbed"}).save(
        testbed
    )
    before = files(tmp_path)
    cases = [
        (["identify", "missing.BIN", "--out", "o", "--vehicle", "jin2017"], ["missing.BIN", "does not exist"]),
        (
            ["identify", "text.BIN", "--out", "o", "--vehicle", "jin2017"],
            ["text.BIN", "neither a run directory nor a DataFlash log"],
        ),
        (["identify", "truncated.BIN", "--out", "o", "--vehicle", "jin2017"], ["truncated.BIN"]),
        (["identify", "truncated.BIN", "--out", "o"], ["--vehicle is needed"]),
        (["identify", "empty_dir", "--out", "o"], ["empty_dir", "not a run directory"]),
        (["identify", "testbed", "--out", "o"], ["testbed", "free flight"]),
        (["identify", str(clean_run), "--out", "o", "--segment-s", "0.1"], ["--segment-s", "0.1"]),
        (["identify", str(clean_run), "--out", "o", "--mass-kg", "-1"], ["--mass-kg", "-1"]),
        (["identify", str(clean_run), "--out", "o", "--vehicle", "nosuch"], ["nosuch"]),
    ]
    for argv, needles in cases:
        code, _, err = cli(argv, tmp_path, monkeypatch, capsys)
        assert_refused(code, err, needles, before, tmp_path)


def test_a_run_without_flight_sensors_names_what_to_add(tmp_path):
    table = sysid_table(2.0)
    del table["sensors"], table["estimator"]
    table["reference"]["steps"] = []
    run = _fly(table, tmp_path / "testbed_sensors")
    with pytest.raises(LogError, match=r"flight sensors"):
        read_log(run)


def test_frd_flu_conversion_is_its_own_inverse():
    from tricopter.rotation import frd_to_flu

    v = np.array([[1.0, 2.0, 3.0], [-0.5, 0.0, 9.81]])
    assert np.allclose(frd_to_flu(frd_to_flu(v)), v)
    assert np.allclose(frd_to_flu([0.0, 0.0, -9.81]), [0.0, 0.0, 9.81])  # an IMU at rest, FRD -> FLU
    assert math.isclose(float(frd_to_flu([1.0, 1.0, 1.0])[0]), 1.0)


def _tricopter_params(**changes) -> dict:
    """The parameters ``tricopter sitl params`` writes for generic_y3, as a log holds them."""
    from tricopter.sim.sitl_table import SitlConfig
    from tricopter.sitl.params import ardupilot_params

    p = {k: float(v) for k, v in ardupilot_params(load_vehicle("generic_y3"), SitlConfig(servo_channel=7)).items()}
    p.update(changes)
    return {k: v for k, v in p.items() if v is not None}


def test_a_logs_outputs_must_be_a_tricopters():
    from tricopter.identify.dataflash import output_model

    model = output_model(_tricopter_params(), "x.BIN")
    assert model.motor_channels == (1, 2, 4) and model.servo_channel == 7
    cases = [
        ({"SERVO4_FUNCTION": 0.0}, "SERVOn_FUNCTION = 36"),
        ({"SERVO7_FUNCTION": 0.0}, "SERVOn_FUNCTION = 39"),
        ({"MOT_PWM_MIN": 0.0}, "MOT_PWM_MIN = 0"),
        ({"MOT_SPIN_MAX": 0.3}, "MOT_SPIN_MAX = 0.3, outside [0.6, 1]"),
        ({"SERVO7_TRIM": 2100.0}, "SERVO7_MIN/TRIM/MAX"),
        ({"MOT_THST_EXPO": None}, "lacks the parameter MOT_THST_EXPO"),
    ]
    for change, needle in cases:
        with pytest.raises(LogError, match=re.escape(needle)):
            output_model(_tricopter_params(**change), "x.BIN")


def test_the_mixer_reproduces_pwm_and_finds_the_compensation_gain():
    """ArduPilot's output stage from synthetic mixer inputs: the gain that made a PWM is found
    again from it, and a roll input raises the left motor and lowers the right one."""
    from tricopter.identify.ardupilot_mixer import compensation_gain_from_outputs, pwm_from_mixer_inputs

    params = _tricopter_params()
    rng = np.random.default_rng(4)
    n = 200
    inputs = (
        rng.uniform(-0.1, 0.1, n),
        rng.uniform(-0.1, 0.1, n),
        rng.uniform(-0.2, 0.2, n),
        rng.uniform(0.35, 0.5, n),
    )
    avg_max, lift, battery = np.full(n, 0.6), np.full(n, 0.97), np.full(n, 0.98)
    gain = rng.uniform(1.0, 1.1, n)
    motors, _ = pwm_from_mixer_inputs(*inputs, avg_max, gain, lift, battery, params, 7)
    found = compensation_gain_from_outputs(inputs, avg_max, lift, battery, params, 7, motors)
    assert np.abs(found - gain).max() < 2e-3  # one microsecond of the motors' range
    one = (np.array([0.1]), np.zeros(1), np.zeros(1), np.array([0.4]))
    m, s = pwm_from_mixer_inputs(*one, np.full(1, 0.6), np.ones(1), np.ones(1), np.ones(1), params, 7)
    assert m[0, 1] > m[0, 2] > m[0, 0] and s[0] == params["SERVO7_TRIM"]  # left up, right down; rear between


def test_the_servos_pwm_is_truncated_towards_its_trim_as_ardupilot_does():
    """``SRV_Channel::pwm_from_angle``: whole centidegrees, then the offset from the trim in whole
    µs towards the trim, on both sides (rounding the PWM itself down would put every negative
    tilt 1 µs further out, which a hover's tail trim turns into a 1.6 % error in c)."""
    from tricopter.identify.ardupilot_mixer import pwm_from_mixer_inputs

    params = _tricopter_params()
    trim = params["SERVO7_TRIM"]
    assert params["SERVO7_MAX"] - trim == trim - params["SERVO7_MIN"]  # a symmetric range
    yaw = np.linspace(0.003, 0.4, 300)
    z, o = np.zeros(yaw.size), np.ones(yaw.size)
    offsets = []
    for sign in (1.0, -1.0):
        args = (z, z, sign * yaw, 0.4 * o, 0.6 * o, o, o, o, params, 7)
        whole, exact = pwm_from_mixer_inputs(*args)[1], pwm_from_mixer_inputs(*args, whole_us=False)[1]
        offset, offset_exact = sign * (whole - trim), sign * (exact - trim)
        assert np.all(offset == np.round(offset)) and np.all(offset >= 0.0)
        assert np.all(offset <= offset_exact + 1e-9) and np.all(offset_exact - offset < 1.2)
        offsets.append(offset)
    assert np.array_equal(*offsets)  # the same tilt either way: the same distance from the trim


def test_systemids_record_alone_is_read_and_must_be_every_loops():
    """A log with SIDD and no IMU message at all is read from SIDD (deg/s to rad/s, FRD to FLU);
    SIDD every fourth loop (ArduCopter's default LOG_BITMASK, without ATTITUDE_FAST) is refused."""
    from tricopter.identify.dataflash import _imu

    def data(hz: float) -> dict:
        t_us = np.arange(400) * 1e6 / hz
        sidd = {"TimeUS": t_us, "Gx": np.full(400, 57.29577951308232), "Gy": np.zeros(400), "Gz": np.zeros(400),
                "Ax": np.zeros(400), "Ay": np.zeros(400), "Az": np.full(400, -9.8)}  # fmt: skip
        empty = np.zeros(0)
        imu = {k: empty for k in ("TimeUS", "I", "GyrX", "GyrY", "GyrZ", "AccX", "AccY", "AccZ")}
        return {"IMU": imu, "SIDD": sidd}

    t, gyro, accel, filtered, how = _imu(data(400.0), {"SCHED_LOOP_RATE": 400.0}, "x.BIN", "auto")
    assert t.size == 400 and not filtered and "SIDD at 400 Hz" in how
    np.testing.assert_allclose(gyro[0], [1.0, 0.0, 0.0])  # 57.3 deg/s about forward is 1 rad/s about x (FLU)
    np.testing.assert_allclose(accel[0], [0.0, 0.0, 9.8])  # FRD's -9.8 down is +9.8 up
    with pytest.raises(LogError, match="ATTITUDE_FAST and ATTITUDE_MED"):
        _imu(data(100.0), {"SCHED_LOOP_RATE": 400.0}, "x.BIN", "auto")
    with pytest.raises(LogError, match="has 0 IMU samples"):
        _imu(data(400.0), {"SCHED_LOOP_RATE": 400.0}, "x.BIN", "IMU")


def test_the_servo_at_its_limit_is_its_max_pwm_and_offsets_truncate_as_ardupilot_computes_them():
    """``SRV_Channel::pwm_from_angle`` by hand on a 400 µs half-range (1100/1500/1900) with
    ``MOT_YAW_SV_ANGLE`` 30: the pivot at its limit (3000 cdeg) is 1900 µs exactly, not 1899 (30° through
    radians is 2999.9999999999995 cdeg); a pivot of 12.3456° is 1234 cdeg, offset trunc(1234 * 400 / 3000); one of
    29.995° is 2999 cdeg, 1899 µs."""
    from tricopter.identify.ardupilot_mixer import pwm_from_mixer_inputs

    params = _tricopter_params(SERVO7_MIN=1100.0, SERVO7_TRIM=1500.0, SERVO7_MAX=1900.0, MOT_YAW_SV_ANGLE=30.0)
    o = np.ones(1)
    rest = (0.4 * o, 0.6 * o, o, o, o, params, 7)
    for sign, limit in ((1.0, 1900.0), (-1.0, 1100.0)):
        _, s = pwm_from_mixer_inputs(0 * o, 0 * o, sign * 2.0 * o, *rest)  # saturated: the pivot at its limit
        assert s[0] == limit
    y = math.sin(math.radians(12.3456)) / math.sin(math.radians(30.0))  # the mixer's asin(y sin alpha_max)
    _, s = pwm_from_mixer_inputs(0 * o, 0 * o, y * o, *rest)
    assert s[0] == 1500.0 + math.trunc(1234 * 400 / 3000)  # 1664
    _, s = pwm_from_mixer_inputs(0 * o, 0 * o, -y * o, *rest)
    assert s[0] == 1500.0 - math.trunc(1234 * 400 / 3000)  # 1336: towards the trim, not 1335
    y = math.sin(math.radians(29.995)) / math.sin(math.radians(30.0))  # 2999 cdeg: 399.87 µs out, truncated
    _, s = pwm_from_mixer_inputs(0 * o, 0 * o, y * o, *rest)
    assert s[0] == 1899.0  # a 2999-cdeg range would make it 2999 / 2999 of 400 µs: 1900
