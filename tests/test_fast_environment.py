"""The compiled sensors, disturbances and reference equal the readable ones, draw for draw.

Packing hands the readable object's Generators to the kernels, so every comparison builds two
identical readable objects reset from identically seeded streams: one is driven as the
reference, the other is packed.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from tricopter.disturbances import DisturbanceSet, DrydenWind, GustWind, Push, SteadyWind, WrenchWindow
from tricopter.fast.environment import (
    DP_GEN,
    DP_NDRAW,
    DP_TYPE,
    DP_WIDTH,
    DS_WIDTH,
    MAX_DISTURBANCES,
    MAX_RANDOM_DISTURBANCES,
    SS_SIZE,
    TYPE_DRYDEN,
    TYPE_GUST_WIND,
    TYPE_NONE,
    TYPE_PUSH,
    TYPE_STEADY_WIND,
    TYPE_WRENCH,
    euler_from_quat_fast,
    measure_fast,
    pack_disturbances,
    pack_reference,
    pack_sensors,
    reference_fast,
    sample_disturbances_fast,
    scale_disturbances,
    wrap_angle_fast,
)
from tricopter.references import REF_SIZE, ReferenceStep, SetpointSchedule
from tricopter.rotation import euler_from_quat, quat_from_euler, quat_normalize, wrap_angle
from tricopter.sensors.suite import MEAS_SIZE, SensorConfig, SensorSuite
from tricopter.sim.scenario import build_disturbances, load_scenario
from tricopter.state import EXT_SIZE, P_W, Q_WB, STATE_SIZE, V_W, W_B

SCENARIOS = Path(__file__).resolve().parent.parent / "scenarios"
RTOL, ATOL = 1e-12, 1e-15
DT = 1e-3


def assert_close(got, expected):
    np.testing.assert_allclose(got, expected, rtol=RTOL, atol=ATOL)


# ---------------------------------------------------------------------------------------------
# scalar helpers


def test_wrap_angle_matches_the_readable_one():
    rng = np.random.default_rng(1)
    special = [0.0, -0.0, math.pi, -math.pi, 2 * math.pi, -2 * math.pi, 3 * math.pi, -3 * math.pi, 1e-300, -1e-300]
    special += [np.nextafter(math.pi, 4.0), np.nextafter(-math.pi, -4.0), 7.0 * math.pi, 1e6, -1e6]
    values = np.concatenate([special, rng.uniform(-20.0, 20.0, 2000), rng.normal(0.0, 1e3, 200)])
    for a in values:
        got, expected = wrap_angle_fast(float(a)), wrap_angle(float(a))
        assert got == expected, (a, got, expected)


def test_euler_from_quat_matches_the_readable_one():
    rng = np.random.default_rng(2)
    quats = [quat_normalize(rng.normal(size=4)) for _ in range(500)]
    quats += [quat_from_euler([0.3, s * math.pi / 2, -2.0]) for s in (1.0, -1.0)]  # gimbal lock, clipped asin
    quats += [np.array([1.0, 0.0, 0.0, 0.0]), np.array([0.0, 0.0, 0.0, 1.0]), np.array([0.0, 1.0, 0.0, 0.0])]
    for q in quats:
        got = np.array(euler_from_quat_fast(*map(float, q)))
        assert_close(got, euler_from_quat(q))


# ---------------------------------------------------------------------------------------------
# sensors

SENSOR_CONFIGS = {
    "default": SensorConfig(),
    "noiseless": SensorConfig.noiseless(),
    "gyro_drift": SensorConfig(gyro_drift_radps=0.01, gyro_drift_tau_s=3.0, attitude_drift_tau_s=0.5),
    "white_only": SensorConfig(roll_pitch_drift_rad=0.0, yaw_drift_rad=0.0, yaw_white_rad=0.2),
}


def random_state(rng: np.random.Generator, k: int) -> np.ndarray:
    x = np.zeros(STATE_SIZE)
    x[P_W], x[V_W], x[W_B] = rng.normal(size=3), rng.normal(size=3), rng.normal(size=3)
    if k % 3 == 0:
        # yaw at +-pi so that noise and drift push the measured yaw across the wrap
        x[Q_WB] = quat_from_euler([rng.normal(0.0, 0.2), rng.normal(0.0, 0.2), math.pi * (1.0 - 2.0 * (k % 2))])
    else:
        x[Q_WB] = quat_normalize(rng.normal(size=4))
    return x


@pytest.mark.parametrize("name", sorted(SENSOR_CONFIGS))
def test_measure_equals_the_readable_suite(name):
    config, seed = SENSOR_CONFIGS[name], 7
    readable, packed = SensorSuite(config, 1.0 / 500.0), SensorSuite(config, 1.0 / 500.0)
    readable.reset(np.random.default_rng(seed))
    packed.reset(np.random.default_rng(seed))
    sp, ss, (g_att, g_gyro, g_white) = pack_sensors(packed)
    assert ss.shape == (SS_SIZE,)
    rng = np.random.default_rng(3)
    y = np.empty(MEAS_SIZE)
    wrapped = 0
    for k in range(600):
        x = random_state(rng, k)
        expected = readable.measure(x)
        measure_fast(x, sp, ss, g_att, g_gyro, g_white, y)
        assert_close(y, expected)
        wrapped += abs(expected[2]) > 3.0
    assert_close(ss[:3], readable.attitude_drift.value)
    assert_close(ss[3:], readable.gyro_drift.value)
    if name == "noiseless":
        assert np.all(ss == 0.0)
    else:
        assert wrapped > 50


def test_pack_sensors_needs_a_reset():
    with pytest.raises(ValueError, match="reset"):
        pack_sensors(SensorSuite(SensorConfig(), 0.002))


# ---------------------------------------------------------------------------------------------
# disturbances


def members(kind: str) -> list:
    """Fresh members for one case (built twice per test: readable and packed)."""
    wrench = WrenchWindow([0.01, 0.008, -0.005], [0.0, 0.02, -0.05], 0.05, 0.25, ramp_s=0.03)
    gusty = WrenchWindow([0.01, -0.008, 0.005], [0.1, 0.0, -0.05], 0.02, 0.3, 0.05, 0.5, 2.0)
    gusty_no_ramp = WrenchWindow([0.2, 0.1, 0.0], [0.0, 0.0, 1.0], 0.1, 0.2, 0.0, 0.3, 5.0)
    push = Push([0.8, 0.0, 0.4], 0.1, 0.2)
    steady = SteadyWind([2.0, -1.0, 0.5], 0.05, 0.3, 0.04)
    steady_no_ramp = SteadyWind([0.0, 3.0, 0.0], 0.1, 0.15)
    gust = GustWind([4.0, 1.0, -0.5], 0.08, 0.28)
    dryden = DrydenWind([1.0, 0.5, 0.0], [1.5, 1.0, 0.7], [200.0, 100.0, 50.0], 5.0, 0.02, 0.35, 0.05)
    dryden_always = DrydenWind([0.0, 0.0, 0.2], [0.5, 0.5, 0.5], [10.0, 5.0, 2.0], 3.0, -1.0, 1e9)
    cases = {
        "wrench": [wrench],
        "wrench_gusts": [gusty, gusty_no_ramp],
        "push": [push],
        "steady": [steady, steady_no_ramp],
        "gust_wind": [gust],
        "dryden": [dryden],
        "dryden_always": [dryden_always],
        "empty": [],
        "all": [wrench, gusty, push, steady, gust, dryden, dryden_always, steady_no_ramp, gusty_no_ramp],
    }
    return cases[kind]


def twin_sets(kind: str, seed: int = 11) -> tuple[DisturbanceSet, DisturbanceSet]:
    readable, packed = DisturbanceSet(members(kind)), DisturbanceSet(members(kind))
    readable.reset(np.random.default_rng(seed), DT)
    packed.reset(np.random.default_rng(seed), DT)
    return readable, packed


def sample_times() -> np.ndarray:
    # the simulator's times (k * t_ctrl + j * dt), crossing every window edge, plus exact edges
    t = np.array([k * 0.002 + j * DT for k in range(200) for j in range(2)])
    return np.concatenate([[-0.5, 0.0], t, [0.1, 0.2, 0.25, 0.3, 0.35, 0.5]])


@pytest.mark.parametrize(
    "kind", ["wrench", "wrench_gusts", "push", "steady", "gust_wind", "dryden", "dryden_always", "empty", "all"]
)
def test_sample_equals_the_readable_set(kind):
    readable, packed = twin_sets(kind)
    dp, ds, gens, n = pack_disturbances(packed)
    assert dp.shape == (MAX_DISTURBANCES, DP_WIDTH) and ds.shape == (MAX_DISTURBANCES, DS_WIDTH)
    assert len(gens) == MAX_RANDOM_DISTURBANCES and n == len(readable.members)
    ext = np.empty(EXT_SIZE)
    nonzero = 0
    for t in sample_times():
        expected = readable.sample(float(t))
        sample_disturbances_fast(float(t), n, dp, ds, gens, ext)
        assert_close(ext, expected)
        nonzero += bool(np.any(expected != 0.0))
    assert nonzero > 50 or kind == "empty"
    # the streams stayed in step: the next draws agree
    for m, member in enumerate(readable.members):
        if dp[m, DP_NDRAW] > 0:
            slot = int(dp[m, DP_GEN])
            assert np.random.Generator(gens[slot]).standard_normal() == member._rng.standard_normal()


def test_kernels_also_take_generators():
    # pack_* hand back bit generators; the Generators that own them draw the same stream
    readable, packed = twin_sets("all")
    dp, ds, bit_gens, n = pack_disturbances(packed)
    drawing = [d for m, d in enumerate(packed.members) if dp[m, DP_NDRAW] > 0]
    gens = tuple(d._rng for d in drawing)
    gens += (np.random.default_rng(0),) * (MAX_RANDOM_DISTURBANCES - len(gens))
    for slot, d in enumerate(drawing):
        assert bit_gens[slot] is d._rng.bit_generator
    ext = np.empty(EXT_SIZE)
    for t in sample_times():
        sample_disturbances_fast(float(t), n, dp, ds, gens, ext)
        assert_close(ext, readable.sample(float(t)))
    suite_r, suite_p = SensorSuite(SensorConfig(), 0.002), SensorSuite(SensorConfig(), 0.002)
    suite_r.reset(np.random.default_rng(4))
    suite_p.reset(np.random.default_rng(4))
    sp, ss, _ = pack_sensors(suite_p)
    g = (suite_p.attitude_drift._rng, suite_p.gyro_drift._rng, suite_p._rng_white)
    y, rng = np.empty(MEAS_SIZE), np.random.default_rng(0)
    for k in range(50):
        x = random_state(rng, k)
        measure_fast(x, sp, ss, *g, y)
        assert_close(y, suite_r.measure(x))


def test_type_codes():
    _, packed = twin_sets("all")
    dp, _, _, n = pack_disturbances(packed)
    codes = [
        TYPE_WRENCH,
        TYPE_WRENCH,
        TYPE_PUSH,
        TYPE_STEADY_WIND,
        TYPE_GUST_WIND,
        TYPE_DRYDEN,
        TYPE_DRYDEN,
        TYPE_STEADY_WIND,
        TYPE_WRENCH,
    ]
    assert list(dp[:n, DP_TYPE]) == codes
    assert np.all(dp[n:, DP_TYPE] == TYPE_NONE)


def test_scenario_disturbances_equal_the_readable_set():
    specs = load_scenario(SCENARIOS / "jin2017_experiment.toml").disturbance_specs
    readable, packed = build_disturbances(specs), build_disturbances(specs)
    readable.reset(np.random.default_rng(5), DT)
    packed.reset(np.random.default_rng(5), DT)
    dp, ds, gens, n = pack_disturbances(packed)
    ext = np.empty(EXT_SIZE)
    times = np.concatenate([np.arange(69.5, 72.0, DT), np.arange(99.0, 100.5, DT), np.arange(119.9, 120.3, DT)])
    for t in times:
        sample_disturbances_fast(float(t), n, dp, ds, gens, ext)
        assert_close(ext, readable.sample(float(t)))


def test_too_many_disturbances_are_refused():
    dset = DisturbanceSet([Push([0.1, 0.0, 0.0], 0.0, 1.0) for _ in range(MAX_DISTURBANCES + 1)])
    dset.reset(np.random.default_rng(0), DT)
    with pytest.raises(ValueError, match=f"at most {MAX_DISTURBANCES}.* has {MAX_DISTURBANCES + 1}"):
        pack_disturbances(dset)


def test_pack_disturbances_needs_a_reset():
    with pytest.raises(ValueError, match="reset"):
        pack_disturbances(DisturbanceSet(members("dryden")))


def scaled_members(tf: float, ws: float) -> list:
    """The members of case "all" with magnitudes scaled as scale_disturbances documents."""
    base = members("all")
    out = []
    for d in base:
        if isinstance(d, WrenchWindow):
            out.append(
                WrenchWindow(
                    tf * d.mean[3:6],
                    tf * d.mean[0:3],
                    d.start_s,
                    d.end_s,
                    d.ramp_s,
                    d.gust_fraction,
                    d.gust_bandwidth_hz,
                )
            )
        elif isinstance(d, Push):
            out.append(Push(tf * d.peak[3:6], d.start_s, d.end_s))
        elif isinstance(d, SteadyWind):
            out.append(SteadyWind(ws * d.velocity[6:9], d.start_s, d.end_s, d.ramp_s))
        elif isinstance(d, GustWind):
            out.append(GustWind(ws * d.peak[6:9], d.start_s, d.end_s))
        else:
            out.append(DrydenWind(ws * d.mean, ws * d.sigma, d.length, d.airspeed, d.start_s, d.end_s, d.ramp_s))
    return out


@pytest.mark.parametrize(("tf", "ws"), [(1.0, 1.0), (2.5, 0.3), (0.0, 1.7), (-1.0, 0.0)])
def test_scale_disturbances_equals_scaled_readable_members(tf, ws):
    readable = DisturbanceSet(scaled_members(tf, ws))
    readable.reset(np.random.default_rng(13), DT)
    _, packed = twin_sets("all", seed=13)
    dp, ds, gens, n = pack_disturbances(packed)
    scaled = scale_disturbances(dp, n, tf, ws)
    assert scaled is not dp and np.array_equal(dp, pack_disturbances(twin_sets("all", seed=13)[1])[0])
    if tf == 1.0 and ws == 1.0:
        assert np.array_equal(scaled, dp)
    ext = np.empty(EXT_SIZE)
    for t in sample_times():
        sample_disturbances_fast(float(t), n, scaled, ds, gens, ext)
        # C is scaled after its product with sigma: equal to rounding
        np.testing.assert_allclose(ext, readable.sample(float(t)), rtol=1e-12, atol=1e-14)


# ---------------------------------------------------------------------------------------------
# reference

SCHEDULES = {
    "constant": SetpointSchedule([0.0, 0.0, 0.3, 1.0]),
    "raw_steps": SetpointSchedule(
        [0.1, -0.1, 0.0, 1.0],
        [
            ReferenceStep(0.5, (0.2, np.nan, np.nan, 1.5)),
            ReferenceStep(0.2, (np.nan, 0.1, 3.0, np.nan)),
            ReferenceStep(0.5, (np.nan, np.nan, -3.0, np.nan)),
            ReferenceStep(0.9, (0.0, 0.0, 0.0, 0.0)),
        ],
    ),
    "smoothed": SetpointSchedule(
        [0.0, 0.0, 0.0, 0.5],
        [
            ReferenceStep(0.1, (0.2, np.nan, np.nan, np.nan)),
            ReferenceStep(0.3, (np.nan, -0.15, 1.0, 1.2)),
            ReferenceStep(0.3, (np.nan, np.nan, np.nan, 0.8)),
            ReferenceStep(0.7, (0.0, 0.0, np.nan, np.nan)),
        ],
        smoothing_s=0.08,
    ),
    "smoothed_nan_only": SetpointSchedule(
        [0.0, 0.1, 0.2, 0.3], [ReferenceStep(0.2, (np.nan, np.nan, np.nan, np.nan))], smoothing_s=0.5
    ),
}


@pytest.mark.parametrize("name", sorted(SCHEDULES))
def test_reference_equals_the_readable_schedule(name):
    schedule = SCHEDULES[name]
    rp = pack_reference(schedule)
    out = np.full(REF_SIZE, np.nan)
    times = np.concatenate([[-1.0, 0.0, 0.1, 0.2, 0.3, 0.5, 0.7, 0.9], np.arange(0.0, 1.2, 0.0013), [50.0]])
    for t in times:
        reference_fast(float(t), rp, out)
        assert_close(out, schedule(float(t)))


def test_too_many_random_disturbances_are_refused():
    members = [WrenchWindow([0.01, 0, 0], [0, 0, 0], 0.0, 1.0, 0.0, 0.5) for _ in range(MAX_RANDOM_DISTURBANCES + 1)]
    dset = DisturbanceSet(members)
    dset.reset(np.random.default_rng(0), 1e-3)
    with pytest.raises(ValueError, match=f"at most {MAX_RANDOM_DISTURBANCES} random disturbances"):
        pack_disturbances(dset)
