"""Sensor models of :mod:`tricopter.sensors` (spec §7: white noise plus Gauss-Markov drift).

Expected numbers come from the spec's noise levels written out here in degrees and from the
closed-form statistics of a first-order Gauss-Markov process (stationary std ``sigma``, lag-k
autocorrelation ``exp(-k dt / tau)``), never from an earlier output of the code under test.
Every statistical test uses a fixed seed; its tolerance is about four standard errors of the
estimator for the sample size used, worked out in a comment next to it.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from tricopter.sensors import (
    MEAS_EULER,
    MEAS_NAMES,
    MEAS_P_W,
    MEAS_SIZE,
    MEAS_V_W,
    MEAS_W_B,
    GaussMarkov,
    SensorConfig,
    SensorSuite,
)
from tricopter.state import make_state

PI = math.pi
I_ROLL, I_PITCH, I_YAW = MEAS_EULER.start, MEAS_EULER.start + 1, MEAS_EULER.start + 2


def autocorrelation(e: np.ndarray, lag: int) -> np.ndarray:
    """Sample autocorrelation of each column of ``e`` (shape (n, k)) at ``lag`` samples."""
    d = e - e.mean(axis=0)
    return np.mean(d[:-lag] * d[lag:], axis=0) / np.mean(d * d, axis=0)


def run(suite: SensorSuite, x: np.ndarray, n: int) -> np.ndarray:
    return np.array([suite.measure(x) for _ in range(n)])


# ---------------------------------------------------------------------------------------------
# GaussMarkov


def test_gauss_markov_first_sample_is_stationary_over_resets():
    sigma = np.array([0.7, 2.0])
    gm = GaussMarkov(sigma, tau_s=1.0, dt_s=0.5)
    rng = np.random.default_rng(11)
    n = 20_000
    first = np.empty((n, 2))
    after_one_step = np.empty((n, 2))
    for i in range(n):
        gm.reset(rng)
        first[i] = gm.value
        after_one_step[i] = gm.step()
    # n = 20000 independent draws: the relative standard error of a sample std is 1/sqrt(2n) =
    # 0.5 %, of the mean sigma/sqrt(n) = 0.7 % of sigma; tolerances 2.5 % and 3 % (about 4-5 SE).
    # A reset that started from zero would give std 0 here.
    np.testing.assert_allclose(first.std(axis=0), sigma, rtol=0.025)
    np.testing.assert_allclose(after_one_step.std(axis=0), sigma, rtol=0.025)
    np.testing.assert_allclose(first.mean(axis=0), 0.0, atol=0.03 * sigma.max())
    # correlation between the initial value and the first step is a = exp(-dt/tau);
    # SE (1 - a^2)/sqrt(n) < 0.006, tolerance 0.025
    r = [np.corrcoef(first[:, c], after_one_step[:, c])[0, 1] for c in range(2)]
    np.testing.assert_allclose(r, math.exp(-0.5), atol=0.025)


def test_gauss_markov_std_stays_sigma_and_autocorrelation_is_exponential():
    # Many independent channels advanced together. dt/tau = 0.4 is coarse on purpose: an
    # Euler-type drive sigma*sqrt(2 dt/tau) would settle at 1.2 sigma and a pole 1 - dt/tau
    # instead of exp(-dt/tau) would give lag-1 correlation 0.60 instead of 0.67.
    n_channels = 20_000
    sigma = 1.3
    dt_s, tau_s = 0.2, 0.5
    gm = GaussMarkov(np.full(n_channels, sigma), tau_s=tau_s, dt_s=dt_s)
    gm.reset(np.random.default_rng(5))
    n_steps = 120
    b = np.empty((n_steps + 1, n_channels))
    b[0] = gm.value
    for k in range(1, n_steps + 1):
        b[k] = gm.step()
    # std over 20000 channels: relative SE 1/sqrt(2*20000) = 0.5 %, tolerance 2.5 %
    for k in (0, 1, 10, 60, n_steps):
        assert b[k].std() == pytest.approx(sigma, rel=0.025), k
    # correlation across channels between samples k apart: exp(-k dt/tau);
    # SE (1 - rho^2)/sqrt(20000) < 0.007, tolerance 0.03
    for j0 in (0, 50):
        for lag in (1, 3, 10):
            r = np.corrcoef(b[j0], b[j0 + lag])[0, 1]
            assert r == pytest.approx(math.exp(-lag * dt_s / tau_s), abs=0.03), (j0, lag)


def test_gauss_markov_long_single_channel_series():
    # one channel over 100000 samples of dt/tau = 0.1: the drift has ~10000 correlation times.
    dt_s, tau_s, sigma = 0.1, 1.0, 0.4
    gm = GaussMarkov(np.array([sigma]), tau_s=tau_s, dt_s=dt_s)
    gm.reset(np.random.default_rng(2024))
    b = np.array([gm.step()[0] for _ in range(100_000)])[:, None]
    # var(s^2)/sigma^4 ~ (2/N)(1+a^2)/(1-a^2) = 2*10.5/1e5 -> relative SE of s ~ 0.7 %; tol 3 %
    assert b.std() == pytest.approx(sigma, rel=0.03)
    # Bartlett: SE of r_k <= sqrt((1+a^2)/((1-a^2) N)) ~ 0.015; tolerance 0.06
    for lag in (1, 5, 10, 20):
        assert autocorrelation(b, lag)[0] == pytest.approx(math.exp(-lag * dt_s / tau_s), abs=0.06), lag


# ---------------------------------------------------------------------------------------------
# Default levels of the Jin & Xian test bed


def test_default_config_is_the_test_bed_levels():
    c = SensorConfig()
    d2r = PI / 180.0
    assert c.roll_pitch_white_rad == pytest.approx(0.15 * d2r)
    assert c.roll_pitch_drift_rad == pytest.approx(0.20 * d2r)
    assert c.yaw_white_rad == pytest.approx(0.3 * d2r)
    assert c.yaw_drift_rad == pytest.approx(0.9 * d2r)
    assert c.attitude_drift_tau_s == 2.0
    assert c.gyro_white_radps == pytest.approx(0.3 * d2r)
    assert c.altitude_white_m == 0.005
    assert c.vertical_speed_white_mps == 0.01


def test_measurement_layout_matches_names():
    assert len(MEAS_NAMES) == MEAS_SIZE
    assert MEAS_NAMES[MEAS_EULER] == ("meas_roll_rad", "meas_pitch_rad", "meas_yaw_rad")
    assert all("w_B" in n for n in MEAS_NAMES[MEAS_W_B])
    assert all("p_W" in n for n in MEAS_NAMES[MEAS_P_W])
    assert all("v_W" in n for n in MEAS_NAMES[MEAS_V_W])
    covered = sorted(i for s in (MEAS_EULER, MEAS_W_B, MEAS_P_W, MEAS_V_W) for i in range(MEAS_SIZE)[s])
    assert covered == list(range(MEAS_SIZE))


@pytest.fixture(scope="module")
def default_errors():
    """Measured minus true over a long run at a fixed true state, default (test-bed) levels.

    dt = 0.1 s and 100000 samples: 10000 s, i.e. 5000 drift correlation times (tau = 2 s).
    """
    dt_s = 0.1
    euler = np.array([0.1, -0.2, 0.3])
    w_B = np.array([0.5, -0.3, 0.2])
    p_W = np.array([1.0, -2.0, 0.9])
    v_W = np.array([0.2, 0.1, -0.05])
    x = make_state(p_W_m=p_W, v_W_mps=v_W, euler_rad=euler, w_B_radps=w_B)
    suite = SensorSuite(SensorConfig(), dt_s)
    suite.reset(np.random.default_rng(314159))
    y = run(suite, x, 100_000)
    truth = np.concatenate([euler, w_B, p_W, v_W])
    return dt_s, y - truth


def test_default_error_std_per_channel(default_errors):
    _, e = default_errors
    d2r = PI / 180.0
    rp = math.hypot(0.15, 0.20) * d2r
    yaw = math.hypot(0.3, 0.9) * d2r
    gyro = 0.3 * d2r
    expected = np.array([rp, rp, yaw, gyro, gyro, gyro, 0.02, 0.02, 0.005, 0.05, 0.05, 0.01])
    std = e.std(axis=0)
    # Attitude: the drift part dominates the estimator's spread. With a = exp(-0.05),
    # var(s_drift^2)/sigma_d^4 ~ (2/N)(1+a^2)/(1-a^2) = 2*20/1e5 -> relative SE of the total std
    # ~ 0.5*f*2 % <= 0.9 % (f = drift share of the variance, 0.64 roll/pitch, 0.9 yaw); tol 4 %.
    np.testing.assert_allclose(std[MEAS_EULER], expected[MEAS_EULER], rtol=0.04)
    # White channels: relative SE 1/sqrt(2N) = 0.22 %; tolerance 1 %
    np.testing.assert_allclose(std[3:], expected[3:], rtol=0.01)
    # no bias: SE of the mean <= sigma*sqrt((1+a)/((1-a)N)) ~ 0.02 sigma for the drift
    np.testing.assert_allclose(e.mean(axis=0) / expected, 0.0, atol=0.1)


def test_default_attitude_drift_is_correlated_white_channels_are_not(default_errors):
    dt_s, e = default_errors
    lag = round(1.0 / dt_s)  # 1 s
    r = autocorrelation(e, lag)
    d2r = PI / 180.0
    rp_share = 0.20**2 / (0.15**2 + 0.20**2)
    yaw_share = 0.9**2 / (0.3**2 + 0.9**2)
    expected = np.array([rp_share, rp_share, yaw_share]) * math.exp(-1.0 / 2.0)
    # Bartlett's formula for white + AR(1) with these shares gives SE(r_10) ~ 0.0075 for
    # N = 1e5; tolerance 0.04. A white-only or tau = 1 s drift would be off by >= 0.15.
    np.testing.assert_allclose(r[MEAS_EULER], expected, atol=0.04)
    # and at 4 s the drift correlation has decayed to share*exp(-2)
    r4 = autocorrelation(e, 4 * lag)
    np.testing.assert_allclose(r4[MEAS_EULER], expected * math.exp(-1.5), atol=0.04)
    # Pure white channels: SE of r_k is 1/sqrt(N) = 0.003; tolerance 0.015 at lags of 1 and 10
    assert np.all(np.abs(autocorrelation(e[:, 3:], 1)) < 0.015)
    assert np.all(np.abs(r[3:]) < 0.015)
    # the white part of the attitude error shows in the first differences:
    # var(e[k+1]-e[k]) = 2 white^2 + 2 drift^2 (1 - a); relative SE ~ sqrt(2/N)·(few) < 1 %
    a = math.exp(-dt_s / 2.0)
    de = np.diff(e[:, MEAS_EULER], axis=0)
    white = np.array([0.15, 0.15, 0.3]) * d2r
    drift = np.array([0.20, 0.20, 0.9]) * d2r
    np.testing.assert_allclose(de.var(axis=0), 2 * white**2 + 2 * drift**2 * (1 - a), rtol=0.03)


# ---------------------------------------------------------------------------------------------
# Noiseless sensors and random streams


def test_noiseless_config_measures_the_true_quantities():
    config = SensorConfig.noiseless()
    suite = SensorSuite(config, 0.002)
    suite.reset(np.random.default_rng(0))
    euler = np.array([0.1, -0.2, 2.9])
    w_B = np.array([0.5, -0.6, 0.7])
    p_W = np.array([1.5, -2.0, 0.7])
    v_W = np.array([0.3, -0.4, 0.05])
    x = make_state(p_W_m=p_W, v_W_mps=v_W, euler_rad=euler, w_B_radps=w_B, omega_radps=(900.0,) * 3)
    for _ in range(5):
        y = suite.measure(x)
        np.testing.assert_allclose(y[MEAS_EULER], euler, rtol=0, atol=1e-12)
        np.testing.assert_array_equal(y[MEAS_W_B], w_B)
        np.testing.assert_array_equal(y[MEAS_P_W], p_W)
        np.testing.assert_array_equal(y[MEAS_V_W], v_W)


def test_suite_leaves_the_global_numpy_random_state_alone():
    x = make_state(euler_rad=(0.1, 0.0, -0.4), p_W_m=(0.0, 0.0, 1.0))
    outputs = []
    for global_seed in (1, 2):
        np.random.seed(global_seed)  # noqa: NPY002 - the global state is what is under test
        before = np.random.get_state()  # noqa: NPY002
        suite = SensorSuite(SensorConfig(), 0.002)
        suite.reset(np.random.default_rng(99))
        outputs.append(run(suite, x, 200))
        after = np.random.get_state()  # noqa: NPY002
        assert before[0] == after[0]
        np.testing.assert_array_equal(before[1], after[1])
        assert before[2:] == after[2:]
    # and the global seed has no influence on the measurements
    np.testing.assert_array_equal(outputs[0], outputs[1])


def test_same_seed_same_sequence_other_seed_differs():
    x = make_state(euler_rad=(0.05, 0.1, 1.0), w_B_radps=(0.1, 0.2, 0.3), p_W_m=(0.0, 0.0, 1.0))
    sequences = {}
    for name, seed in (("a", 7), ("b", 7), ("c", 8)):
        suite = SensorSuite(SensorConfig(), 0.002)
        suite.reset(np.random.default_rng(seed))
        sequences[name] = run(suite, x, 300)
    np.testing.assert_array_equal(sequences["a"], sequences["b"])
    # another seed changes every noisy channel (all twelve are noisy with the default levels)
    assert np.all(np.any(sequences["a"] != sequences["c"], axis=0))
    # and not only by a shift: the sequences are uncorrelated samples of the same noise
    assert np.mean(sequences["a"] == sequences["c"]) == 0.0


def test_reset_with_a_fresh_generator_restarts_the_sequence():
    x = make_state(euler_rad=(0.0, 0.0, 0.5))
    suite = SensorSuite(SensorConfig(), 0.002)
    suite.reset(np.random.default_rng(3))
    first = run(suite, x, 100)
    suite.reset(np.random.default_rng(3))
    second = run(suite, x, 100)
    np.testing.assert_array_equal(first, second)


@pytest.mark.parametrize("true_yaw", [PI - 0.002, -PI + 0.002])
def test_measured_yaw_wraps_into_minus_pi_pi(true_yaw):
    x = make_state(euler_rad=(0.0, 0.0, true_yaw))
    suite = SensorSuite(SensorConfig(), 0.1)
    suite.reset(np.random.default_rng(17))
    yaw = run(suite, x, 5000)[:, I_YAW]
    assert np.all(yaw > -PI)
    assert np.all(yaw <= PI)
    # the yaw error (std ~ 0.95 deg = 0.017 rad) crosses ±180° often from 0.002 rad away:
    # both signs must occur, otherwise the test would not exercise the wrap
    assert np.any(yaw > 0.0)
    assert np.any(yaw < 0.0)
    # wrapped back, the error is the small sensor error, never a 2 pi jump
    err = np.array([math.remainder(v - true_yaw, 2 * PI) for v in yaw])
    yaw_sigma = math.hypot(0.3, 0.9) * PI / 180.0
    assert np.max(np.abs(err)) < 6 * yaw_sigma
    assert np.max(np.abs(yaw - true_yaw)) > PI  # some samples really were wrapped
