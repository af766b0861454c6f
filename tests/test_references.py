"""Set-point schedules of :mod:`tricopter.references`.

Without smoothing the expectations are the step values written out by hand. With smoothing the
position is checked against scipy's step response of ``1/(T s + 1)^2`` and the closed-form value
``1 - 2/e`` at one time constant, and the rate and acceleration slots against central finite
differences of the position and rate slots — never against an earlier output of the code.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import signal

from tricopter.references import REF_ACC, REF_NAMES, REF_POS, REF_RATE, REF_SIZE, ReferenceStep, SetpointSchedule

NAN = math.nan
INITIAL = (0.0, 0.0, 0.0, 1.0)


def test_reference_layout():
    assert len(REF_NAMES) == REF_SIZE == 12
    assert REF_NAMES[REF_POS] == ("ref_roll_rad", "ref_pitch_rad", "ref_yaw_rad", "ref_alt_m")
    assert REF_NAMES[REF_RATE][3] == "ref_alt_rate_mps"
    assert REF_NAMES[REF_ACC][0] == "ref_roll_acc_radps2"


# ---------------------------------------------------------------------------------------------
# Raw steps


@pytest.fixture
def raw_schedule():
    # given out of order on purpose; the 10 s step leaves roll NaN, so its roll must come from
    # the 5 s step, which is only right once the steps are sorted by time
    steps = [
        ReferenceStep(10.0, (NAN, 0.1, NAN, NAN)),
        ReferenceStep(20.0, (NAN, NAN, 0.3, NAN)),
        ReferenceStep(5.0, (0.2, NAN, NAN, 1.5)),
        ReferenceStep(30.0, (-0.1, NAN, NAN, 1.5)),
    ]
    return SetpointSchedule(INITIAL, steps)


@pytest.mark.parametrize(
    ("t", "eta"),
    [
        (0.0, INITIAL),
        (4.999, INITIAL),
        (5.0, (0.2, 0.0, 0.0, 1.5)),
        (7.0, (0.2, 0.0, 0.0, 1.5)),
        (9.999, (0.2, 0.0, 0.0, 1.5)),
        (10.0, (0.2, 0.1, 0.0, 1.5)),
        (15.0, (0.2, 0.1, 0.0, 1.5)),
        (20.0, (0.2, 0.1, 0.3, 1.5)),
        (29.0, (0.2, 0.1, 0.3, 1.5)),
        (30.0, (-0.1, 0.1, 0.3, 1.5)),
        (1000.0, (-0.1, 0.1, 0.3, 1.5)),
    ],
)
def test_raw_steps_are_piecewise_constant(raw_schedule, t, eta):
    ref = raw_schedule(t)
    assert ref.shape == (REF_SIZE,)
    np.testing.assert_allclose(ref[REF_POS], eta, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(ref[REF_RATE], 0.0)
    np.testing.assert_array_equal(ref[REF_ACC], 0.0)


def test_order_of_steps_does_not_matter():
    steps = [
        ReferenceStep(3.0, (NAN, NAN, NAN, 2.0)),
        ReferenceStep(1.0, (0.1, -0.1, NAN, NAN)),
        ReferenceStep(2.0, (NAN, 0.05, 0.4, NAN)),
    ]
    a = SetpointSchedule(INITIAL, steps)
    b = SetpointSchedule(INITIAL, sorted(steps, key=lambda s: s.time_s))
    c = SetpointSchedule(INITIAL, steps[::-1])
    for t in np.linspace(0.0, 4.0, 81):
        np.testing.assert_array_equal(a(t), b(t))
        np.testing.assert_array_equal(a(t), c(t))
    np.testing.assert_allclose(a(3.5)[REF_POS], (0.1, 0.05, 0.4, 2.0), atol=1e-15)


def test_no_steps_is_the_initial_set_point():
    sched = SetpointSchedule((0.01, -0.02, 0.5, 0.8))
    for t in (0.0, 1.0, 1e6):
        np.testing.assert_array_equal(sched(t)[REF_POS], (0.01, -0.02, 0.5, 0.8))
        np.testing.assert_array_equal(sched(t)[REF_RATE.start :], 0.0)


# ---------------------------------------------------------------------------------------------
# Smoothed steps


T_SMOOTH = 0.5
ALT_STEP = 0.6  # altitude 1.0 -> 1.6 m at t0
T0 = 2.0


@pytest.fixture
def smooth_schedule():
    steps = [ReferenceStep(T0, (NAN, NAN, NAN, 1.0 + ALT_STEP)), ReferenceStep(T0 + 0.3, (0.2, NAN, -0.4, NAN))]
    return SetpointSchedule(INITIAL, steps, smoothing_s=T_SMOOTH)


def test_smoothed_step_one_time_constant_after(smooth_schedule):
    ref = smooth_schedule(T0 + T_SMOOTH)
    # response of 1/(Ts+1)^2 at t = T: 1 - (1 + 1) e^{-1}
    assert ref[REF_POS][3] == pytest.approx(1.0 + ALT_STEP * (1.0 - 2.0 / math.e), rel=1e-12)
    # and before the step nothing moves
    np.testing.assert_array_equal(smooth_schedule(T0 - 1e-9), np.concatenate([INITIAL, np.zeros(8)]))


def test_smoothed_step_matches_scipy_step_response(smooth_schedule):
    # independent reference: scipy's step response of 1/(T^2 s^2 + 2 T s + 1)
    system = signal.lti([1.0], [T_SMOOTH**2, 2.0 * T_SMOOTH, 1.0])
    tau = np.linspace(0.0, 6.0, 301)
    _, y = signal.step(system, T=tau)
    alt = np.array([smooth_schedule(T0 + s)[REF_POS][3] for s in tau])
    np.testing.assert_allclose(alt, 1.0 + ALT_STEP * y, rtol=0, atol=1e-6)


def test_smoothed_derivatives_are_finite_differences(smooth_schedule):
    h = 1e-5
    # central differences: truncation ~ h^2 |f'''| / 6 ~ 1e-10 * A/T^3, round-off ~ 1e-16/h;
    # both far below the 1e-5 relative tolerance. Skip the kinks at the step times.
    t_grid = np.linspace(0.0, 8.0, 1601)
    t_grid = t_grid[np.min(np.abs(t_grid[:, None] - np.array([T0, T0 + 0.3])), axis=1) > 10 * h]
    rate_scale = np.abs(ALT_STEP) / T_SMOOTH
    for t in t_grid:
        ref = smooth_schedule(t)
        plus, minus = smooth_schedule(t + h), smooth_schedule(t - h)
        fd_rate = (plus[REF_POS] - minus[REF_POS]) / (2 * h)
        fd_acc = (plus[REF_RATE] - minus[REF_RATE]) / (2 * h)
        np.testing.assert_allclose(ref[REF_RATE], fd_rate, rtol=1e-5, atol=1e-5 * rate_scale)
        np.testing.assert_allclose(ref[REF_ACC], fd_acc, rtol=1e-5, atol=1e-5 * rate_scale / T_SMOOTH)
    # the rate really is non-trivial: peak A/(e T) at one time constant after the step
    assert smooth_schedule(T0 + T_SMOOTH)[REF_RATE][3] == pytest.approx(ALT_STEP / (math.e * T_SMOOTH), rel=1e-12)


def test_smoothed_position_and_rate_are_continuous_at_the_step(smooth_schedule):
    eps = 1e-9
    before, after = smooth_schedule(T0 - eps), smooth_schedule(T0 + eps)
    np.testing.assert_allclose(after[REF_POS], before[REF_POS], atol=1e-12)
    np.testing.assert_allclose(after[REF_RATE], before[REF_RATE], atol=1e-8)
    # the acceleration jumps to A/T^2 (the prefilter's input is a step)
    assert after[REF_ACC][3] == pytest.approx(ALT_STEP / T_SMOOTH**2, rel=1e-6)


def test_smoothed_steps_settle_on_the_final_values(smooth_schedule):
    ref = smooth_schedule(T0 + 40 * T_SMOOTH)
    np.testing.assert_allclose(ref[REF_POS], (0.2, 0.0, -0.4, 1.0 + ALT_STEP), rtol=0, atol=1e-14)
    np.testing.assert_allclose(ref[REF_RATE], 0.0, atol=1e-14)
    np.testing.assert_allclose(ref[REF_ACC], 0.0, atol=1e-13)
    # the untouched pitch channel never moves
    for t in np.linspace(0.0, 10.0, 101):
        r = smooth_schedule(t)
        assert r[1] == 0.0
        assert r[REF_RATE][1] == 0.0
        assert r[REF_ACC][1] == 0.0


def test_overlapping_smoothed_steps_superpose():
    # two altitude steps 0.2 s apart, the second before the first has settled
    T = 0.4
    sched = SetpointSchedule(
        INITIAL, [ReferenceStep(1.0, (NAN, NAN, NAN, 2.0)), ReferenceStep(1.2, (NAN,) * 3 + (1.5,))], T
    )

    def unit(s):
        return 0.0 if s < 0 else 1.0 - (1.0 + s / T) * math.exp(-s / T)

    for t in np.linspace(0.0, 5.0, 51):
        expected = 1.0 + 1.0 * unit(t - 1.0) - 0.5 * unit(t - 1.2)
        assert sched(t)[REF_POS][3] == pytest.approx(expected, abs=1e-14)
