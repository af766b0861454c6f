"""The compiled mixer (tricopter.fast.mixer) equals the readable allocation and channel mixer."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tricopter import load_vehicle
from tricopter.allocation import (
    MixerModel,
    _force_intervals,
    _largest_feasible_scale,
    actuators_from_u,
    allocate,
    phi_inverse,
)
from tricopter.control.channels import ChannelMixer, channel_errors
from tricopter.fast.mixer import (
    MP_SIZE,
    actuators_from_u_fast,
    allocate_fast,
    channel_command_fast,
    channel_errors_fast,
    force_intervals_core,
    pack_mixer,
    phi_inverse_fast,
    wrap_angle_fast,
)
from tricopter.rotation import wrap_angle

JIN = load_vehicle("jin2017")
YANG = load_vehicle("yang2013")
VEHICLES = {"jin2017": JIN, "yang2013": YANG}
MIXERS = {
    "jin2017": MixerModel.from_vehicle(JIN),
    "yang2013": MixerModel.from_vehicle(YANG),
    # the adaptive controller's mixer: estimates in krad/s units, converted to SI
    "jin2017_estimate": MixerModel.from_vehicle(JIN).with_coefficients(0.35e-6, 0.02e-6),
    "jin2017_negative_r": MixerModel.from_vehicle(JIN).with_coefficients(1.02e-6, -0.008e-6),
}
RTOL = 1e-12
SETTINGS = settings(max_examples=300, deadline=None)
mixer_s = st.sampled_from(sorted(MIXERS))


def scales(model: MixerModel) -> tuple[float, float]:
    """A torque scale (N m) and the maximum collective (N) of a mixer."""
    f_max = model.thrust_coeff_Ns2prad2 * model.speed_max_radps**2
    return f_max * max(model.l2_m, model.l3_m), 3.0 * f_max


def wrench_from_fractions(model: MixerModel, frac) -> np.ndarray:
    tau_s, f_max = scales(model)
    return np.array([frac[0] * tau_s, frac[1] * tau_s, frac[2] * tau_s, frac[3] * f_max])


def close(fast, slow, scale=1.0):
    np.testing.assert_allclose(fast, slow, rtol=RTOL, atol=1e-14 * scale)


frac_s = st.tuples(
    st.floats(-1.2, 1.2),
    st.floats(-1.2, 1.2),
    st.floats(-1.2, 1.2),
    st.floats(-0.5, 1.5),
)
# near hover: small torques, collective 0.7-1.3 x weight (as fraction of the maximum collective)
small_frac_s = st.tuples(st.floats(-0.02, 0.02), st.floats(-0.02, 0.02), st.floats(-0.02, 0.02), st.floats(0.7, 1.3))


def test_pack_mixer_is_the_fields_in_order():
    model = MIXERS["jin2017"]
    mp = pack_mixer(model)
    assert mp.shape == (MP_SIZE,) and mp.dtype == np.float64
    assert list(mp) == [getattr(model, f) for f in MixerModel.__dataclass_fields__]


@given(angle=st.one_of(st.floats(-50.0, 50.0), st.sampled_from([math.pi, -math.pi, 3 * math.pi, 0.0, -0.0])))
@SETTINGS
def test_wrap_angle(angle):
    assert wrap_angle_fast(angle) == wrap_angle(angle)


@given(name=mixer_s, frac=frac_s)
@SETTINGS
def test_phi_inverse(name, frac):
    model = MIXERS[name]
    w = wrench_from_fractions(model, frac)
    w[3] /= model.mass_kg
    out = np.empty(4)
    phi_inverse_fast(w[0], w[1], w[2], w[3], pack_mixer(model), out)
    expected = phi_inverse(w, model)
    close(out, expected, np.abs(expected).max())


@given(
    name=mixer_s,
    u=st.tuples(st.floats(-0.5, 1.5), st.floats(-0.5, 1.5), st.floats(-1.5, 1.5), st.floats(-0.5, 1.5)),
)
@SETTINGS
def test_actuators_from_u(name, u):
    """Element-wise clamps: speeds below/above limits, u4 <= 0, tilt beyond its limit."""
    model = MIXERS[name]
    u = np.array(u) * model.speed_max_radps**2
    omega, tilt, u_applied = actuators_from_u(u, model)
    omega_f, ua_f = np.empty(3), np.empty(4)
    tilt_f = actuators_from_u_fast(u, pack_mixer(model), omega_f, ua_f)
    close(omega_f, omega, model.speed_max_radps)
    close(ua_f, u_applied, model.speed_max_radps**2)
    assert tilt_f == pytest.approx(tilt, rel=RTOL, abs=1e-15)


def check_allocation(model: MixerModel, w: np.ndarray, priority: str, boost: float):
    alloc = allocate(w, model, priority=priority, collective_boost=boost)
    omega, ua, wa = np.empty(3), np.empty(4), np.empty(4)
    tilt, saturated, yaw_scale, rp_scale = allocate_fast(
        w, pack_mixer(model), priority == "attitude", boost, omega, ua, wa
    )
    _, f_max = scales(model)
    close(omega, alloc.omega_radps, model.speed_max_radps)
    close(ua, alloc.u_applied, model.speed_max_radps**2)
    close(wa, alloc.wrench_applied, f_max)
    assert tilt == pytest.approx(alloc.tilt_rad, rel=RTOL, abs=1e-15)
    assert saturated == alloc.saturated
    assert yaw_scale == alloc.yaw_scale
    assert rp_scale == alloc.roll_pitch_scale
    return alloc


@given(
    name=mixer_s,
    frac=frac_s,
    priority=st.sampled_from(["attitude", "elementwise"]),
    boost=st.sampled_from([1.0, 1.3, 2.0, math.inf]),
)
@SETTINGS
def test_allocate_any_wrench(name, frac, priority, boost):
    """Feasible, saturating, infeasible-torque and negative-thrust demands."""
    check_allocation(MIXERS[name], wrench_from_fractions(MIXERS[name], frac), priority, boost)


@given(
    name=st.sampled_from(["jin2017", "yang2013"]),
    frac=small_frac_s,
    priority=st.sampled_from(["attitude", "elementwise"]),
)
@SETTINGS
def test_allocate_feasible_wrench(name, frac, priority):
    """Near hover: the plain inverse (the fast path of the attitude priority)."""
    model = MIXERS[name]
    w = wrench_from_fractions(model, frac)
    w[3] = frac[3] * model.mass_kg * 9.8
    alloc = check_allocation(model, w, priority, 2.0)
    assert not alloc.saturated


def test_allocate_covers_every_branch():
    """A deterministic sweep hits feasible, collective-only cuts, yaw cuts and roll/pitch cuts;
    every result equals the readable one."""
    rng = np.random.default_rng(5)
    hits = dict(feasible=0, collective=0, yaw=0, roll_pitch=0, negative_thrust=0)
    for model in MIXERS.values():
        for _ in range(800):
            frac = rng.uniform([-1.5, -1.5, -1.5, -0.5], [1.5, 1.5, 1.5, 1.5]) * rng.choice([1.0, 0.3, 0.03])
            w = wrench_from_fractions(model, frac)
            boost = float(rng.choice([1.0, 2.0, math.inf]))
            alloc = check_allocation(model, w, "attitude", boost)
            check_allocation(model, w, "elementwise", boost)
            hits["feasible"] += not alloc.saturated
            hits["collective"] += alloc.saturated and alloc.yaw_scale == 1.0
            hits["yaw"] += 0.0 < alloc.yaw_scale < 1.0
            hits["roll_pitch"] += alloc.roll_pitch_scale < 1.0
            hits["negative_thrust"] += w[3] < 0.0
    assert all(n > 5 for n in hits.values()), hits


def test_two_force_intervals():
    """omega3 >= omega_min splits the admissible collectives in two (only with a large reaction
    ratio, r = 0.3 b here); demands in and around the gap allocate as the readable code does."""
    model = MIXERS["jin2017"].with_coefficients(8.2e-7, 0.3 * 8.2e-7)
    mp = pack_mixer(model)
    rng = np.random.default_rng(2)
    n_two = 0
    for _ in range(400):
        tau = rng.uniform([0.0, -0.05, -0.012], [0.006, -0.03, -0.004])
        expected = _force_intervals(tau, model, math.inf)
        n, lo0, hi0, lo1, hi1 = force_intervals_core(
            tau[0], tau[1], tau[2], model.thrust_coeff_Ns2prad2, model.reaction_ratio_Nms2prad2, mp, math.inf
        )
        assert n == len(expected)
        for (lo, hi), (elo, ehi) in zip([(lo0, hi0), (lo1, hi1)][:n], expected, strict=True):
            assert lo == pytest.approx(elo, rel=RTOL) and hi == pytest.approx(ehi, rel=RTOL)
        if n == 2:
            n_two += 1
            for force in np.linspace(expected[0][0] - 0.01, expected[1][1] + 0.01, 9):
                check_allocation(model, np.array([*tau, force]), "attitude", math.inf)
    assert n_two > 10


@given(name=mixer_s, frac=frac_s, cap=st.sampled_from([math.inf, 2.0, 10.0, 60.0, 0.1]))
@SETTINGS
def test_force_intervals(name, frac, cap):
    model = MIXERS[name]
    w = wrench_from_fractions(model, frac)
    expected = _force_intervals(w[:3], model, cap)
    n, lo0, hi0, lo1, hi1 = force_intervals_core(w[0], w[1], w[2], *pack_mixer(model)[:2], pack_mixer(model), cap)
    assert n == len(expected)
    got = [(lo0, hi0), (lo1, hi1)][:n]
    for (lo, hi), (elo, ehi) in zip(got, expected, strict=True):
        assert lo == pytest.approx(elo, rel=RTOL, abs=1e-12) and hi == pytest.approx(ehi, rel=RTOL, abs=1e-12)


def test_largest_feasible_scale_matches():
    from tricopter.fast.mixer import _largest_feasible_scale as fast_scale

    rng = np.random.default_rng(11)
    n_found = 0
    for model in MIXERS.values():
        mp = pack_mixer(model)
        for _ in range(100):
            t0, t1, t2, _ = wrench_from_fractions(model, rng.uniform([-2, -2, -2, 0], [2, 2, 2, 1.5]))
            for yaw_only in (True, False):
                if yaw_only:
                    expected = _largest_feasible_scale(
                        lambda k, t=(t0, t1, t2): np.array([*t[:2], k * t[2]]), model, 40.0
                    )
                else:
                    expected = _largest_feasible_scale(
                        lambda k, t=(t0, t1): np.array([k * t[0], k * t[1], 0.0]), model, 40.0
                    )
                got = fast_scale(t0, t1, t2, yaw_only, mp[0], mp[1], mp, 40.0)
                assert got == (-1.0 if expected is None else expected)
                n_found += expected is not None and 0.0 < expected < 1.0
    assert n_found > 10


def test_collective_boost_below_one_is_rejected():
    with pytest.raises(ValueError, match="collective_boost"):
        allocate_fast(np.zeros(4), pack_mixer(MIXERS["jin2017"]), True, 0.5, np.empty(3), np.empty(4), np.empty(4))


measurement_s = st.tuples(
    st.floats(-1.2, 1.2),
    st.floats(-1.2, 1.2),
    st.floats(-4.0, 4.0),
    *(st.floats(-5.0, 5.0) for _ in range(3)),
    *(st.floats(-3.0, 3.0) for _ in range(6)),
)
reference_s = st.tuples(
    st.floats(-0.5, 0.5),
    st.floats(-0.5, 0.5),
    st.floats(-4.0, 4.0),
    st.floats(-1.0, 3.0),
    *(st.floats(-2.0, 2.0) for _ in range(8)),
)


@given(y=measurement_s, ref=reference_s)
@SETTINGS
def test_channel_errors(y, ref):
    """Errors and rates, yaw wrapped (yaw reference and measurement up to ±4 rad)."""
    y, ref = np.array(y), np.array(ref)
    expected = channel_errors(y, ref)
    err, rate = np.empty(4), np.empty(4)
    channel_errors_fast(y, ref, err, rate)
    close(err, expected.error, 10.0)
    close(rate, expected.error_rate, 100.0)
    np.testing.assert_array_equal(ref[8:12], expected.ref_acc)


@given(
    vehicle=st.sampled_from(sorted(VEHICLES)),
    y=measurement_s,
    effort=st.tuples(st.floats(-1.2, 1.2), st.floats(-1.2, 1.2), st.floats(-1.2, 1.2), st.floats(-1.5, 1.5)),
)
@SETTINGS
def test_channel_command(vehicle, y, effort):
    """Gyroscopic term, tilt-compensation floor (|roll|, |pitch| up to 1.2 rad), weight
    feed-forward, attitude-priority allocation incl. negative collective demands."""
    params = VEHICLES[vehicle]
    mixer = MixerModel.from_vehicle(params)
    tau_s, f_max = scales(mixer)
    effort = np.array(effort) * np.array([tau_s, tau_s, tau_s, f_max])
    y = np.array(y)
    u, applied, saturated = ChannelMixer(params, mixer).command(effort, channel_errors(y, np.zeros(12)))
    u_f, applied_f = np.empty(4), np.empty(4)
    sat_f = channel_command_fast(
        effort, y, pack_mixer(mixer), params.mass_kg, params.gravity_mps2, params.J.ravel(), u_f, applied_f
    )
    close(u_f, u, mixer.speed_max_radps)
    close(applied_f, applied, f_max)
    assert sat_f == saturated
