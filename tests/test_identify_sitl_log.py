"""A real ArduCopter's SystemID log, recorded against the bridge and committed: read through
ArduPilot's own mixer and identified.

``tests/data/sitl_sysid_mislabelled.BIN``: ArduCopter (SITL, 4.7.0-dev) flew SystemID chirps on the
mixer's roll, pitch, yaw and thrust axes (10-13; 1-12 Hz, 12 s each) with the nominal generic_y3's
parameters, while the bridge served generic_y3 mis-labelled: mass 1.2 kg (+20 %), inertias x 1.3,
thrust coefficient 4.95e-6 (-10 %), motor time constant 45 ms (x 1.5), calm air. The log is cut to
the chirps (each from 1.5 s before SystemID starts), the records byte for byte as ArduPilot wrote
them.

``tests/data/sitl_sysid_sidd_3s.BIN``: 3 s of the same flight's pitch chirp (88-91 s after boot)
with SystemID's ``SIDD`` beside ``IMU``, and the EKF's ``XKF1`` of the whole flight (where the
ground was), cut the same way."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from tricopter.identify import LogError, identify, read_log
from tricopter.identify.dataflash import MODEL_ERROR_REL
from tricopter.identify.fit import UNKNOWNS
from tricopter.params import load_vehicle

LOG = Path(__file__).resolve().parent / "data" / "sitl_sysid_mislabelled.BIN"
SIDD_LOG = LOG.with_name("sitl_sysid_sidd_3s.BIN")
START = load_vehicle("generic_y3").replace(mass_kg=1.2)  # the mass is weighed; the rest is the preset's
SERVED = load_vehicle(
    "generic_y3",
    {
        "mass_kg": 1.2,
        "inertia_kgm2": [[0.01625, 0.0, 0.0], [0.0, 0.01625, 0.0], [0.0, 0.0, 0.0299]],
        "rotor": {"thrust_coeff_Ns2prad2": 4.95e-6, "time_constant_s": 0.045},
    },
)


@pytest.fixture(scope="module")
def log():
    return read_log(LOG, START)


def test_the_log_is_read_through_arducopters_mixer(log):
    assert 390.0 < 1.0 / np.median(np.diff(log.t_s)) < 410.0  # the loop rate
    said = "; ".join(log.excitation)
    for axis in ("mixer roll", "mixer pitch", "mixer yaw", "mixer thrust"):
        assert f"SystemID {axis}" in said
    assert "RCOU records reproduced" in said  # every 10 Hz RCOU record in flight, by the reader's own check
    assert log.airborne_s > 50.0
    assert log.gyro_filter_hz == 20.0 and log.params["MOT_YAW_SV_ANGLE"] == 30.0
    # hovering, the motors' commands are the served vehicle's hover speeds (ArduPilot's thrust linearisation)
    hover = np.median(log.command[log.airborne, :3], axis=0)
    b, m, g = SERVED.rotor.thrust_coeff_Ns2prad2, SERVED.mass_kg, SERVED.gravity_mps2
    assert np.sum(b * hover**2) == pytest.approx(m * g, rel=0.05)


def test_the_mislabelled_vehicle_is_found(log):
    """The issue's accuracy on the served truth, and the held-out fit. The 2-sigma intervals are
    not asserted here: this log was flown at speedup 1, out of lockstep (21 ms between the log and
    the physics), outside the flights the IMU's model error was measured on, and J_yy's interval
    is narrower than its error (1.4 %; docs/identify.md); the model error's part in each interval
    is. The project's own runs keep the truth inside every interval (tests/test_identify.py), and
    SITL flights read from SIDD do (tests/test_sitl_sysid.py). The reaction ratio, set by the hover's tail
    trim, is asserted within 0.5 % (0.01 % measured) now that the servo's PWM is quantised as
    ArduPilot does it (1.5 % off before: a microsecond on the tail's trim); the servo's own delay
    is asserted below 5 ms (0.8 ms measured)."""
    ident = identify(log, START)
    goal = {"b": 0.05, "J_xx": 0.05, "J_yy": 0.05, "J_zz": 0.10, "tau_motor": 0.10, "tau_servo": 0.15}
    for u in UNKNOWNS:
        if u.name not in goal:
            continue
        e, truth = ident.estimate(u.name), u.get(SERVED)
        assert e.determined
        assert abs(e.value / truth - 1.0) < goal[u.name], (e, truth)
        assert 0.0 < e.sigma < 0.1 * truth
        # the model error of an IMU-read ArduPilot log is in the interval (docs/identify.md)
        assert e.sigma_model == pytest.approx(MODEL_ERROR_REL["IMU"][u.name] * e.value)
        assert e.sigma == pytest.approx(math.hypot(e.sigma_statistical, e.sigma_model)) and e.sigma_statistical > 0.0
    assert abs(ident.estimate("c").value / SERVED.rotor.reaction_coeff_m - 1.0) < 0.005
    assert ident.estimate("drag_xy").determined is False  # a hover in calm air says little of it: held
    assert ident.vaf_heldout_pct["gyro_x"] > 90.0 and ident.vaf_heldout_pct["gyro_y"] > 90.0
    assert ident.vaf_heldout_start_pct["gyro_x"] < ident.vaf_heldout_pct["gyro_x"] - 20.0  # the preset is wrong
    assert 0.0 <= ident.input_delay_s < 0.05
    assert 0.0 <= ident.servo_delay_s < 0.005  # ArduPilot's servo output reaches the physics ~1 ms after the motors


def test_a_damaged_log_is_refused(tmp_path):
    cut = tmp_path / "cut.BIN"
    cut.write_bytes(LOG.read_bytes()[:200_000])  # the parameters and a few seconds: no flight to fit
    with pytest.raises(LogError) as info:
        identify(read_log(cut, START), START)
    assert "cut.BIN" in str(info.value)


def test_systemids_own_imu_record_is_read_in_the_right_units_and_frames():
    """SIDD holds the IMU's delta angle and velocity per loop (deg/s, m/s², FRD) before the
    20 Hz low-pass that IMU went through: SIDD through that low-pass is IMU, to 2-3 % of the
    pitch chirp's rate (the rest is the low-pass run at the sensor's 1 kHz, not the loop's 400 Hz).
    Degrees read as radians, or one axis not turned to FLU, would be off by 100 % and more."""
    import scipy.signal

    auto, imu = read_log(SIDD_LOG, START), read_log(SIDD_LOG, START, "IMU")
    assert "SIDD" in auto.excitation[-2] and "IMU at 400 Hz" in imu.excitation[-2]
    assert auto.gyro_filter_hz == 0.0 and imu.gyro_filter_hz == 20.0
    # SIDD is a loop's delta angle over its length: the replay takes the rates' mean over each loop
    assert auto.imu_delta_angles and auto.imu_window_s == pytest.approx(0.0025, rel=1e-3)
    assert not imu.imu_delta_angles and imu.imu_window_s == 0.0
    assert auto.model_error_rel == MODEL_ERROR_REL["SIDD"] and imu.model_error_rel == MODEL_ERROR_REL["IMU"]
    assert all(set(table) == {u.name for u in UNKNOWNS} for table in MODEL_ERROR_REL.values())  # every unknown's
    assert np.array_equal(auto.t_s, imu.t_s)  # written in the same loop
    sos = scipy.signal.butter(2, 20.0, fs=400.0, output="sos")
    for name in ("gyro_B_radps", "accel_B_mps2"):
        x = getattr(auto, name)
        filtered = scipy.signal.sosfilt(sos, x, axis=0, zi=scipy.signal.sosfilt_zi(sos)[:, :, None] * x[0])[0]
        error = (filtered - getattr(imu, name))[200:]  # past the filter's start
        spread = np.std(getattr(imu, name)[200:], axis=0)
        big = spread > 0.1 * spread.max()
        assert np.all(np.sqrt(np.mean(error**2, axis=0))[big] < 0.03 * spread[big]), name
    assert np.std(auto.gyro_B_radps[:, 1]) > 0.5  # the pitch chirp: ~0.7 rad/s RMS
    assert np.all(auto.airborne[auto.t_s > auto.t_s[0] + 0.1])  # 5 m up: the ground is in XKF1 between windows


def test_the_imu_source_is_checked():
    import argparse

    from tricopter.cli import identify as cli_identify
    from tricopter.identify.dataflash import IMU_SOURCES

    sub = argparse.ArgumentParser().add_subparsers()
    cli_identify.register(sub)
    imu = next(a for a in sub.choices["identify"]._actions if a.dest == "imu")
    assert tuple(imu.choices) == IMU_SOURCES  # the command line offers what the reader takes
    with pytest.raises(LogError, match="no SystemID data"):
        read_log(LOG, START, "SIDD")
    with pytest.raises(ValueError, match="imu must be one of auto, IMU, SIDD"):
        read_log(LOG, START, "sidd")
