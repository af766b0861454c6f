"""Disturbance models of :mod:`tricopter.disturbances` (spec §7: fan, pushes, wind).

Expected values are written out from the models' definitions (trapezoid envelope, half-sine
pulse and its impulse ``2 peak D / pi``, 1 − cos gust, first-order gust filter, the MIL-F-8785C
Dryden correlation functions ``exp(-tau/T)`` and ``(1 - tau/(2T)) exp(-tau/T)`` with
``T = L / V``), never from an earlier output of the code. Statistical tests use fixed seeds and
tolerances of about four standard errors or more for the sample size, stated next to each.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from tricopter.disturbances import (
    DisturbanceSet,
    DrydenWind,
    GustWind,
    Push,
    SteadyWind,
    WrenchWindow,
    window_envelope,
)
from tricopter.state import EXT_FORCE_B, EXT_NAMES, EXT_SIZE, EXT_TORQUE_B, EXT_WIND_W

# The fan of spec §7: mean body torque (10, 8, 5) mN m, -0.05 N vertically, 70-100 s, 1 s ramps
FAN_TORQUE = np.array([0.010, 0.008, 0.005])
FAN_FORCE = np.array([0.0, 0.0, -0.05])


def autocorrelation(e: np.ndarray, lag: int) -> np.ndarray:
    """Sample autocorrelation of each column of ``e`` (shape (n, k)) at ``lag`` samples."""
    d = e - e.mean(axis=0)
    return np.mean(d[:-lag] * d[lag:], axis=0) / np.mean(d * d, axis=0)


def test_ext_slots_match_their_names():
    # the slot tests below address the layout by slice; pin the slices to the names once
    assert EXT_NAMES[EXT_FORCE_B] == ("dist_force_B_x_N", "dist_force_B_y_N", "dist_force_B_z_N")
    assert EXT_NAMES[EXT_TORQUE_B] == ("dist_torque_B_x_Nm", "dist_torque_B_y_Nm", "dist_torque_B_z_Nm")
    assert EXT_NAMES[EXT_WIND_W] == ("wind_W_x_mps", "wind_W_y_mps", "wind_W_z_mps")
    assert len(EXT_NAMES) == EXT_SIZE


# ---------------------------------------------------------------------------------------------
# window_envelope


@pytest.mark.parametrize(
    ("t", "expected"),
    [
        (-1.0, 0.0),
        (69.0, 0.0),
        (70.0, 0.0),
        (70.25, 0.25),
        (70.5, 0.5),
        (70.75, 0.75),
        (71.0, 1.0),
        (85.0, 1.0),
        (99.0, 1.0),
        (99.25, 0.75),
        (99.75, 0.25),
        (100.0, 0.0),
        (130.0, 0.0),
    ],
)
def test_window_envelope_trapezoid(t, expected):
    assert window_envelope(t, 70.0, 100.0, 1.0) == pytest.approx(expected, abs=1e-12)


def test_window_envelope_without_ramp_and_with_overlapping_ramps():
    assert window_envelope(1.0, 1.0, 2.0, 0.0) == 0.0
    assert window_envelope(1.0 + 1e-9, 1.0, 2.0, 0.0) == 1.0
    assert window_envelope(1.5, 1.0, 2.0, 0.0) == 1.0
    assert window_envelope(2.0, 1.0, 2.0, 0.0) == 0.0
    # ramps longer than half the window: a triangle that never reaches 1
    assert window_envelope(1.5, 1.0, 2.0, 1.0) == pytest.approx(0.5)
    assert window_envelope(1.25, 1.0, 2.0, 1.0) == pytest.approx(0.25)
    assert window_envelope(1.75, 1.0, 2.0, 1.0) == pytest.approx(0.25)


# ---------------------------------------------------------------------------------------------
# WrenchWindow (the fan)


def test_wrench_window_without_gusts_is_the_mean_wrench_in_its_slots():
    fan = WrenchWindow(FAN_TORQUE, FAN_FORCE, start_s=70.0, end_s=100.0, ramp_s=1.0)
    fan.reset(np.random.default_rng(0), 0.002)
    for t in (75.0, 85.0, 99.0):
        ext = fan.sample(t)
        np.testing.assert_allclose(ext[EXT_TORQUE_B], FAN_TORQUE, rtol=1e-15)
        np.testing.assert_allclose(ext[EXT_FORCE_B], FAN_FORCE, rtol=1e-15)
        np.testing.assert_array_equal(ext[EXT_WIND_W], 0.0)
    # on the ramps the wrench is scaled by the envelope
    np.testing.assert_allclose(fan.sample(70.25)[EXT_TORQUE_B], 0.25 * FAN_TORQUE, rtol=1e-12)
    np.testing.assert_allclose(fan.sample(99.5)[EXT_FORCE_B], 0.5 * FAN_FORCE, rtol=1e-12)
    for t in (0.0, 69.99, 70.0, 100.0, 120.0):
        np.testing.assert_array_equal(fan.sample(t), np.zeros(EXT_SIZE))


@pytest.fixture(scope="module")
def gusty_fan():
    """The fan with 50 % first-order gusts of 1 Hz, sampled at dt = 0.01 s for 1000 s.

    The gust correlation time is 1/(2 pi 1 Hz) = 0.159 s, so the run spans ~6300 of them.
    """
    dt_s = 0.01
    n = 100_000
    fan = WrenchWindow(FAN_TORQUE, FAN_FORCE, 0.0, 2.0 * n * dt_s, ramp_s=0.0, gust_fraction=0.5, gust_bandwidth_hz=1.0)
    fan.reset(np.random.default_rng(2017), dt_s)
    ext = np.array([fan.sample((k + 1) * dt_s) for k in range(n)])
    return dt_s, ext


def test_wrench_window_gust_std_and_correlation_time(gusty_fan):
    dt_s, ext = gusty_fan
    np.testing.assert_array_equal(ext[:, EXT_WIND_W], 0.0)
    # force x and y have zero mean, so no multiplicative gust there
    np.testing.assert_array_equal(ext[:, EXT_FORCE_B][:, :2], 0.0)
    mean = np.concatenate([FAN_TORQUE, FAN_FORCE[2:]])
    wrench = np.concatenate([ext[:, EXT_TORQUE_B], ext[:, EXT_FORCE_B][:, 2:]], axis=1)
    rel = wrench / mean - 1.0
    # a = exp(-2 pi 0.01) = 0.939: var(s^2)/s^4 ~ (2/N)(1+a^2)/(1-a^2) = 2*15.9/1e5, relative SE
    # of the std ~ 0.9 %; tolerance 4 %
    np.testing.assert_allclose(rel.std(axis=0), 0.5, rtol=0.04)
    # autocorrelation at one correlation time (16 samples ~ 0.16 s) is exp(-2 pi f k dt);
    # Bartlett SE ~ sqrt(15.9/1e5) = 0.013 per channel; tolerance 0.05
    tau_c = 1.0 / (2.0 * math.pi * 1.0)
    for lag in (4, 16, 48):
        np.testing.assert_allclose(autocorrelation(rel, lag), math.exp(-lag * dt_s / tau_c), atol=0.05)
    # estimated correlation time from the lag-16 value, pooled over the four channels
    r16 = autocorrelation(rel, 16).mean()
    assert -16 * dt_s / math.log(r16) == pytest.approx(tau_c, rel=0.1)


def test_wrench_window_gust_mean_is_the_mean_wrench(gusty_fan):
    _, ext = gusty_fan
    # SE of the mean of an AR(1) with std 0.5: 0.5*sqrt((1+a)/((1-a) N)) = 0.5*0.018 = 0.9 %
    # of the mean; tolerance 4 %
    np.testing.assert_allclose(ext[:, EXT_TORQUE_B].mean(axis=0), FAN_TORQUE, rtol=0.04)
    assert ext[:, EXT_FORCE_B][:, 2].mean() == pytest.approx(FAN_FORCE[2], rel=0.04)


def test_wrench_window_gust_is_zero_outside_and_seeded():
    def seq(seed):
        fan = WrenchWindow(FAN_TORQUE, FAN_FORCE, 1.0, 3.0, ramp_s=0.5, gust_fraction=0.5)
        fan.reset(np.random.default_rng(seed), 0.01)
        return np.array([fan.sample(0.01 * k) for k in range(400)])

    a, b, c = seq(1), seq(1), seq(2)
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)
    t = 0.01 * np.arange(400)
    outside = (t <= 1.0) | (t >= 3.0)
    np.testing.assert_array_equal(a[outside], 0.0)
    assert np.all(a[~outside][:, EXT_TORQUE_B] != 0.0)


# ---------------------------------------------------------------------------------------------
# Push


@pytest.mark.parametrize("torque", [(0.8, 0.0, 0.4), (-0.3, 1.0, -0.4)])
def test_push_is_a_half_sine_with_the_right_peak_and_impulse(torque):
    torque = np.array(torque)
    start, duration = 120.0, 0.1
    push = Push(torque, start, start + duration)
    push.reset(np.random.default_rng(0), 0.002)
    mid = push.sample(start + duration / 2)
    np.testing.assert_allclose(mid[EXT_TORQUE_B], torque, rtol=1e-14)
    np.testing.assert_array_equal(mid[EXT_FORCE_B], 0.0)
    np.testing.assert_array_equal(mid[EXT_WIND_W], 0.0)
    # a quarter of the way in: sin(pi/4)
    np.testing.assert_allclose(push.sample(start + duration / 4)[EXT_TORQUE_B], torque / math.sqrt(2), rtol=1e-12)
    # impulse by the midpoint rule with 20000 cells (error ~ (pi h/D)^2/24 ~ 1e-9 relative)
    n = 20_000
    h = duration / n
    t = start + h * (np.arange(n) + 0.5)
    impulse = h * sum(push.sample(ti) for ti in t)
    np.testing.assert_allclose(impulse[EXT_TORQUE_B], torque * 2.0 * duration / math.pi, rtol=1e-8, atol=1e-14)
    for t_out in (0.0, start - 1e-6, start, start + duration, start + duration + 1e-6, 200.0):
        np.testing.assert_array_equal(push.sample(t_out), np.zeros(EXT_SIZE))


# ---------------------------------------------------------------------------------------------
# Deterministic wind


def test_steady_wind_fills_only_the_wind_slot():
    v = np.array([1.67, -0.4, 0.1])
    wind = SteadyWind(v, 10.0, 20.0, ramp_s=2.0)
    wind.reset(np.random.default_rng(0), 0.002)
    ext = wind.sample(15.0)
    np.testing.assert_allclose(ext[EXT_WIND_W], v, rtol=1e-15)
    np.testing.assert_array_equal(ext[EXT_FORCE_B], 0.0)
    np.testing.assert_array_equal(ext[EXT_TORQUE_B], 0.0)
    np.testing.assert_allclose(wind.sample(10.5)[EXT_WIND_W], 0.25 * v, rtol=1e-12)
    np.testing.assert_allclose(wind.sample(19.0)[EXT_WIND_W], 0.5 * v, rtol=1e-12)
    np.testing.assert_array_equal(wind.sample(9.0), 0.0)
    np.testing.assert_array_equal(wind.sample(20.0), 0.0)


def test_one_minus_cosine_gust():
    v = np.array([3.0, 0.0, -1.0])
    start, end = 5.0, 7.0
    gust = GustWind(v, start, end)
    gust.reset(np.random.default_rng(0), 0.002)
    peak = gust.sample(6.0)
    np.testing.assert_allclose(peak[EXT_WIND_W], v, rtol=1e-15)
    np.testing.assert_array_equal(peak[EXT_FORCE_B], 0.0)
    np.testing.assert_array_equal(peak[EXT_TORQUE_B], 0.0)
    # a quarter and three quarters in: (1 - cos(pi/2))/2 = 1/2
    np.testing.assert_allclose(gust.sample(5.5)[EXT_WIND_W], 0.5 * v, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(gust.sample(6.5)[EXT_WIND_W], 0.5 * v, rtol=1e-12, atol=1e-15)
    # zero at both ends, and it starts smoothly: ~ V (pi dt / D)^2 just inside
    np.testing.assert_array_equal(gust.sample(start), 0.0)
    np.testing.assert_array_equal(gust.sample(end), 0.0)
    eps = 1e-3
    np.testing.assert_allclose(gust.sample(start + eps)[EXT_WIND_W], v * (math.pi * eps / 2.0) ** 2, rtol=1e-5)
    np.testing.assert_allclose(gust.sample(end - eps)[EXT_WIND_W], v * (math.pi * eps / 2.0) ** 2, rtol=1e-5)
    assert np.all(np.abs(gust.sample(5.9)[EXT_WIND_W]) <= np.abs(v))


# ---------------------------------------------------------------------------------------------
# Dryden turbulence

DT_DRYDEN = 0.01
MEAN_W = np.array([1.0, -0.5, 0.2])
SIGMA_W = np.array([0.8, 0.5, 0.3])
LENGTH_M = np.array([1.0, 1.0, 1.0])
AIRSPEED = 2.0  # T = L/V = 0.5 s on every axis: 50 samples per correlation time


def make_dryden(**overrides):
    kwargs = dict(
        mean_W_mps=MEAN_W,
        sigma_mps=SIGMA_W,
        length_scale_m=LENGTH_M,
        airspeed_mps=AIRSPEED,
        start_s=0.0,
        end_s=1e9,
    )
    kwargs.update(overrides)
    return DrydenWind(**kwargs)


def dryden_series(seed: int, n: int) -> np.ndarray:
    wind = make_dryden()
    wind.reset(np.random.default_rng(seed), DT_DRYDEN)
    return np.array([wind.sample((k + 1) * DT_DRYDEN)[EXT_WIND_W] for k in range(n)])


@pytest.fixture(scope="module")
def dryden_long():
    # 200000 samples of 0.01 s: 2000 s, 4000 correlation times T = 0.5 s
    return dryden_series(8785, 200_000)


def test_dryden_std_and_mean(dryden_long):
    v = dryden_long
    # std: var(s^2)/sigma^4 ~ (2/N) sum_j rho_j^2 <= (2/N)(T/dt) = 5e-4 -> relative SE of the
    # std <= 1.1 %; tolerance 5 %
    np.testing.assert_allclose(v.std(axis=0), SIGMA_W, rtol=0.05)
    # mean: SE = sigma sqrt(int rho / T_run) with int rho = 2T (u) or T (v, w): <= 0.022 sigma;
    # tolerance 0.1 sigma
    np.testing.assert_allclose(v.mean(axis=0), MEAN_W, atol=0.1 * SIGMA_W.min())
    assert np.all(np.abs(v.mean(axis=0) - MEAN_W) < 0.1 * SIGMA_W)


def test_dryden_correlation_functions(dryden_long):
    v = dryden_long
    T = LENGTH_M[0] / AIRSPEED
    lag = round(T / DT_DRYDEN)
    # Bartlett SE of r_50 for this u process ~ 0.012 (N = 2e5); tolerance 0.05
    r = autocorrelation(v, lag)
    assert r[0] == pytest.approx(math.exp(-1.0), abs=0.05)
    # v and w (second-order forms): rho(tau) = (1 - tau/(2T)) exp(-tau/T) -> exp(-1)/2 at T,
    # zero at 2T; the u form would give exp(-2) = 0.135 at 2T
    np.testing.assert_allclose(r[1:], 0.5 * math.exp(-1.0), atol=0.05)
    r2 = autocorrelation(v, 2 * lag)
    assert r2[0] == pytest.approx(math.exp(-2.0), abs=0.05)
    np.testing.assert_allclose(r2[1:], 0.0, atol=0.05)


def test_dryden_starts_stationary():
    # 100 resets x 3 axes normalised by sigma: 300 independent draws, relative SE of the std
    # 1/sqrt(600) = 4.1 %; tolerance 17 %. A start from rest would give 0.
    wind = make_dryden()
    rng = np.random.default_rng(99)
    draws = []
    for _ in range(100):
        wind.reset(rng, DT_DRYDEN)
        draws.append(wind.turbulence() / SIGMA_W)
    assert np.std(draws) == pytest.approx(1.0, rel=0.17)


def test_dryden_seed_reproduces_other_seed_differs():
    a, b, c = dryden_series(4, 300), dryden_series(4, 300), dryden_series(5, 300)
    np.testing.assert_array_equal(a, b)
    assert np.all(np.any(a != c, axis=0))


def test_dryden_without_turbulence_is_the_ramped_mean():
    wind = make_dryden(sigma_mps=np.zeros(3), start_s=1.0, end_s=5.0, ramp_s=1.0)
    wind.reset(np.random.default_rng(0), DT_DRYDEN)
    np.testing.assert_array_equal(wind.sample(0.5), 0.0)
    np.testing.assert_allclose(wind.sample(1.5)[EXT_WIND_W], 0.5 * MEAN_W, rtol=1e-12)
    np.testing.assert_allclose(wind.sample(3.0)[EXT_WIND_W], MEAN_W, rtol=1e-12)
    out = wind.sample(3.01)
    np.testing.assert_array_equal(out[EXT_FORCE_B], 0.0)
    np.testing.assert_array_equal(out[EXT_TORQUE_B], 0.0)


# ---------------------------------------------------------------------------------------------
# DisturbanceSet


def deterministic_members():
    return [
        WrenchWindow(FAN_TORQUE, FAN_FORCE, 1.0, 3.0, ramp_s=0.5),
        Push([0.8, 0.0, 0.4], 2.0, 2.1),
        SteadyWind([1.67, 0.0, 0.0], 0.5, 2.5, ramp_s=0.2),
        GustWind([0.0, 2.0, -0.5], 1.5, 2.5),
    ]


def test_set_of_deterministic_members_is_their_sum():
    members = deterministic_members()
    dset = DisturbanceSet(deterministic_members())
    dset.reset(np.random.default_rng(0), 0.002)
    for m in members:
        m.reset(np.random.default_rng(1), 0.002)
    t_grid = np.linspace(0.0, 3.5, 701)
    total = np.array([dset.sample(t) for t in t_grid])
    expected = np.array([sum(m.sample(t) for m in members) for t in t_grid])
    np.testing.assert_allclose(total, expected, rtol=1e-14, atol=1e-15)
    # it is not trivially zero: every member contributes somewhere on the grid
    assert np.abs(total[:, EXT_TORQUE_B]).max() > 0.5  # the push
    assert np.abs(total[:, EXT_WIND_W][:, 1]).max() == pytest.approx(2.0, rel=1e-3)  # the gust peak


def stochastic_pair():
    return [make_dryden(), WrenchWindow(FAN_TORQUE, FAN_FORCE, 0.0, 1e9, gust_fraction=0.5)]


def member_sequences(dset: DisturbanceSet, seed: int, n: int = 300) -> list[np.ndarray]:
    """Reset ``dset`` with ``seed`` and record each member's own output."""
    dset.reset(np.random.default_rng(seed), DT_DRYDEN)
    seqs = [[] for _ in dset.members]
    for k in range(n):
        for i, m in enumerate(dset.members):
            seqs[i].append(m.sample((k + 1) * DT_DRYDEN))
    return [np.array(s) for s in seqs]


def test_set_gives_member_i_the_ith_spawned_child():
    # What DisturbanceSet guarantees: member i is reset with child i of rng.spawn(len(members)).
    seed = 21
    dset = DisturbanceSet(stochastic_pair())
    dset.reset(np.random.default_rng(seed), DT_DRYDEN)
    refs = stochastic_pair()
    for ref, child in zip(refs, np.random.default_rng(seed).spawn(2), strict=True):
        ref.reset(child, DT_DRYDEN)
    for k in range(300):
        t = (k + 1) * DT_DRYDEN
        np.testing.assert_allclose(dset.sample(t), refs[0].sample(t) + refs[1].sample(t), rtol=1e-14, atol=1e-15)


def test_set_streams_appending_keeps_inserting_shifts():
    seed = 33
    base = member_sequences(DisturbanceSet(stochastic_pair()), seed)
    # the two stochastic members draw from different streams (their gust/turbulence processes
    # are uncorrelated: |corr| of 300 samples of a 0.5 s process is well below 0.5 by chance)
    assert not np.array_equal(base[0], base[1])
    # appending a deterministic member leaves every earlier member's stream unchanged
    appended = member_sequences(DisturbanceSet([*stochastic_pair(), Push([1.0, 0.0, 0.0], 0.1, 0.2)]), seed)
    np.testing.assert_array_equal(appended[0], base[0])
    np.testing.assert_array_equal(appended[1], base[1])
    # inserting one in front shifts the stochastic members to the next child: their sequences
    # change (streams follow the position, not the member) -- documented behaviour
    inserted = member_sequences(DisturbanceSet([Push([1.0, 0.0, 0.0], 0.1, 0.2), *stochastic_pair()]), seed)
    assert not np.array_equal(inserted[1], base[0])
    assert not np.array_equal(inserted[2], base[1])


def test_two_identical_stochastic_members_are_independent():
    seqs = member_sequences(DisturbanceSet([make_dryden(), make_dryden()]), 8, n=20_000)
    # 20000 samples = 200 s = 400 correlation times: SE of a cross-correlation ~ sqrt(2T/T_run)
    # ~ 0.07 for u (int rho^2 = T); tolerance 0.3
    for axis in range(3):
        r = np.corrcoef(seqs[0][:, EXT_WIND_W][:, axis], seqs[1][:, EXT_WIND_W][:, axis])[0, 1]
        assert abs(r) < 0.3, axis


def test_set_same_seed_reproduces():
    def run(seed):
        dset = DisturbanceSet([*stochastic_pair(), *deterministic_members()])
        dset.reset(np.random.default_rng(seed), DT_DRYDEN)
        return np.array([dset.sample(k * DT_DRYDEN) for k in range(1, 350)])

    a, b, c = run(5), run(5), run(6)
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)
