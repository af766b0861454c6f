"""The mixer of spec §2.5-§2.6: Phi, its closed-form inverse, limits and their priority.

Feasibility is judged here independently of :mod:`tricopter.allocation`: a wrench is reachable
when ``u = Phi^{-1} w`` (solved with numpy) maps to rotor speeds in ``[w_min, w_max]`` and
``|tilt| <= tilt_max``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tricopter import load_vehicle
from tricopter.allocation import (
    MixerModel,
    actuators_from_u,
    allocate,
    phi_b_matrix,
    phi_inverse,
    phi_matrix,
    phi_r_matrix,
    u_from_actuators,
    wrench_from_actuators,
)

JIN = load_vehicle("jin2017")
YANG = load_vehicle("yang2013")
MIXERS = {"jin2017": MixerModel.from_vehicle(JIN), "yang2013": MixerModel.from_vehicle(YANG)}
SETTINGS = settings(max_examples=60, deadline=None)

mixer_s = st.sampled_from(sorted(MIXERS)).map(MIXERS.get)


def feasible(tau, forces_N, model: MixerModel) -> np.ndarray:
    """Which collective thrusts ``forces_N`` (array) can be realised together with ``tau``."""
    forces_N = np.atleast_1d(np.asarray(forces_N, dtype=float))
    w = np.vstack(
        [np.broadcast_to(np.asarray(tau, dtype=float)[:, None], (3, forces_N.size)), forces_N / model.mass_kg]
    )
    u = np.linalg.solve(phi_matrix(model), w)
    lo, hi = model.speed_min_radps**2, model.speed_max_radps**2
    w3sq = np.hypot(u[2], u[3])
    return (
        (u[0] >= lo)
        & (u[0] <= hi)
        & (u[1] >= lo)
        & (u[1] <= hi)
        & (u[3] > 0.0)
        & (np.abs(np.arctan2(u[2], u[3])) <= model.tilt_max_rad)
        & (w3sq >= lo)
        & (w3sq <= hi)
    )


def max_thrust(model: MixerModel) -> float:
    return 3.0 * model.thrust_coeff_Ns2prad2 * model.speed_max_radps**2


# --- Phi and its inverse ---------------------------------------------------------------------------


def test_phi_matrix_is_spec_eq10():
    m = MIXERS["jin2017"]
    b, r = m.thrust_coeff_Ns2prad2, m.reaction_ratio_Nms2prad2
    l1, l2, l3, mass = 0.06, 0.14, 0.19, 0.5
    expected = np.array(
        [
            [-b * l2, b * l2, 0.0, 0.0],
            [-b * l3, -b * l3, 0.0, b * l1],
            [r, -r, -b * l1, -r],
            [b / mass, b / mass, 0.0, b / mass],
        ]
    )
    np.testing.assert_allclose(phi_matrix(m), expected, rtol=1e-15, atol=0)
    np.testing.assert_allclose(b * phi_b_matrix(m) + r * phi_r_matrix(), expected, rtol=1e-15, atol=0)
    assert r == pytest.approx(0.00366 * 8.2e-7, rel=1e-15)


def test_phi_agrees_with_the_plant_torques_without_the_dropped_effects():
    """Phi u is the plant's rotor wrench when the side force and reaction pitch are switched off."""
    from tricopter.dynamics import rotor_wrench

    p = JIN.replace(**{"effects.tail_side_force": False, "effects.tail_reaction_pitch": False})
    m = MixerModel.from_vehicle(p)
    omega, tilt = np.array([900.0, 1300.0, 2200.0]), -0.2
    force, torque = rotor_wrench(omega, tilt, p)
    w = wrench_from_actuators(omega, tilt, m)
    np.testing.assert_allclose(w[:3], torque, rtol=1e-12)
    np.testing.assert_allclose(w[3], force[2], rtol=1e-12)


b_s = st.floats(1e-7, 1e-4)
c_s = st.floats(0.0, 0.05)


@SETTINGS
@given(
    model=mixer_s,
    b=b_s,
    c=c_s,
    w=st.tuples(st.floats(-5, 5), st.floats(-5, 5), st.floats(-5, 5), st.floats(-50, 50)).map(np.array),
)
def test_closed_form_inverse_equals_linear_solve(model, b, c, w):
    m = model.with_coefficients(b, c * b)
    u_solve = np.linalg.solve(phi_matrix(m), w)
    u = phi_inverse(w, m)
    np.testing.assert_allclose(u, u_solve, rtol=1e-9, atol=1e-9 * np.abs(u_solve).max())
    np.testing.assert_allclose(phi_matrix(m) @ u, w, rtol=1e-9, atol=1e-9 * np.abs(w).max())


@SETTINGS
@given(
    b=b_s,
    c=c_s,
    l1=st.floats(0.01, 1.0),
    l2=st.floats(0.01, 1.0),
    l3=st.floats(0.01, 1.0),
    mass=st.floats(0.1, 10.0),
)
def test_determinant_of_phi(b, c, l1, l2, l3, mass):
    m = MixerModel(b, c * b, l1, l2, l3, mass, 100.0, 3000.0, 0.7)
    expected = -2.0 * b**4 * l1 * l2 * (l1 + l3) / mass
    assert np.linalg.det(phi_matrix(m)) == pytest.approx(expected, rel=1e-9)


def test_mixer_from_vehicle_and_with_coefficients():
    m = MIXERS["yang2013"]
    assert (m.l1_m, m.l2_m, m.l3_m, m.mass_kg) == (1.0, 1.0, 0.5, 5.4)
    assert (m.speed_min_radps, m.speed_max_radps) == (80.0, 670.0)
    assert m.tilt_max_rad == pytest.approx(math.radians(30.0))
    est = MixerModel.from_vehicle(YANG, thrust_coeff_Ns2prad2=7e-5, reaction_ratio_Nms2prad2=1e-6)
    assert est == m.with_coefficients(7e-5, 1e-6)
    assert est.thrust_coeff_Ns2prad2 == 7e-5 and est.l1_m == m.l1_m


# --- round trip inside the limits ------------------------------------------------------------------


@st.composite
def inner_actuators(draw, model_name=None):
    """Actuator states inside the limits with a margin of 5 % of the speed range and 2° of tilt."""
    name = draw(st.sampled_from(sorted(MIXERS))) if model_name is None else model_name
    m = MIXERS[name]
    margin = 0.05 * (m.speed_max_radps - m.speed_min_radps)
    sp = st.floats(m.speed_min_radps + margin, m.speed_max_radps - margin)
    omega = np.array([draw(sp), draw(sp), draw(sp)])
    tilt = draw(st.floats(-m.tilt_max_rad + math.radians(2.0), m.tilt_max_rad - math.radians(2.0)))
    return m, omega, tilt


@SETTINGS
@given(state=inner_actuators(), priority=st.sampled_from(["attitude", "elementwise"]))
def test_allocation_round_trip_inside_the_limits(state, priority):
    m, omega, tilt = state
    w = wrench_from_actuators(omega, tilt, m)
    a = allocate(w, m, priority)
    np.testing.assert_allclose(a.omega_radps, omega, rtol=1e-9)
    assert a.tilt_rad == pytest.approx(tilt, abs=1e-9)
    assert not a.saturated
    assert a.yaw_scale == 1.0 and a.roll_pitch_scale == 1.0
    np.testing.assert_allclose(a.wrench_applied, w, rtol=1e-9, atol=1e-12)
    u = u_from_actuators(omega, tilt)
    np.testing.assert_allclose(a.u_applied, u, rtol=1e-9, atol=1e-9 * np.abs(u).max())


def test_round_trip_with_slow_tail_rotor_at_large_tilt():
    """omega3 near its minimum at a large tilt is inside the limits and must round-trip."""
    m = MIXERS["jin2017"]
    omega, tilt = np.array([1500.0, 1500.0, 110.0]), math.radians(35.0)  # inside every limit
    a = allocate(wrench_from_actuators(omega, tilt, m), m)
    assert not a.saturated
    np.testing.assert_allclose(a.omega_radps, omega, rtol=1e-9)


# --- priority when the demand is out of reach ---------------------------------------------------


def test_excess_collective_is_given_up_before_the_torques():
    m = MIXERS["jin2017"]
    desired = np.array([0.01, -0.02, 0.005, 40.0])  # 40 N > 25 N, all three rotors at full speed
    a = allocate(desired, m)
    assert a.saturated
    assert a.yaw_scale == 1.0 and a.roll_pitch_scale == 1.0
    np.testing.assert_allclose(a.wrench_applied[:3], desired[:3], rtol=1e-9, atol=1e-12)
    F = a.wrench_applied[3]
    assert 0.0 < F < desired[3]
    # the collective is the largest one compatible with these torques
    assert feasible(desired[:3], F * (1.0 - 1e-9), m)[0]
    assert not feasible(desired[:3], np.linspace(F * 1.001, max_thrust(m), 2000), m).any()
    assert math.isclose(a.omega_radps.max(), m.speed_max_radps, rel_tol=1e-9)


def test_thrust_below_the_minimum_speed_is_raised_not_the_torques():
    m = MIXERS["jin2017"]
    desired = np.array([0.001, 0.0, 0.0, 0.01])  # 0.01 N is less than three rotors at w_min give
    a = allocate(desired, m, collective_boost=1e9)
    assert a.saturated
    np.testing.assert_allclose(a.wrench_applied[:3], desired[:3], atol=1e-12)
    assert a.wrench_applied[3] > desired[3]
    assert a.omega_radps.min() == pytest.approx(m.speed_min_radps, rel=1e-9)


@pytest.mark.parametrize("boost", [1.25, 1e9])
@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_unreachable_yaw_is_scaled_and_the_scale_is_maximal(sign, boost):
    """Yaw beyond reach: roll and pitch are met, yaw is cut to the most any admissible collective allows.

    The collective may rise at most to ``boost`` times the demand, so "admissible" means
    ``0 <= F <= boost * F_desired``.
    """
    m = MIXERS["jin2017"]
    tau = np.array([0.02, -0.03, sign * 2.0])
    weight = JIN.mass_kg * JIN.gravity_mps2
    desired = np.array([*tau, weight])
    a = allocate(desired, m, collective_boost=boost)
    assert a.saturated
    assert 0.0 < a.yaw_scale < 1.0 and a.roll_pitch_scale == 1.0
    np.testing.assert_allclose(a.wrench_applied[:2], tau[:2], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(a.wrench_applied[2], a.yaw_scale * tau[2], rtol=1e-6)
    assert a.wrench_applied[3] <= min(boost * weight, max_thrust(m)) * (1.0 + 1e-9)
    # maximal: 0.1 % more yaw can be met by no admissible collective, 0.1 % less by some
    forces = np.linspace(0.0, min(boost * weight, max_thrust(m)), 200001)
    more = np.array([tau[0], tau[1], 1.001 * a.yaw_scale * tau[2]])
    less = np.array([tau[0], tau[1], 0.999 * a.yaw_scale * tau[2]])
    assert not feasible(more, forces, m).any()
    assert feasible(less, forces, m).any()
    # and asking for still more yaw never delivers more
    b = allocate(np.array([*tau[:2], 1.5 * tau[2], desired[3]]), m, collective_boost=boost)
    assert abs(b.wrench_applied[2]) <= abs(a.wrench_applied[2]) * (1.0 + 1e-6)


def test_more_collective_buys_more_yaw():
    m = MIXERS["jin2017"]
    desired = np.array([0.0, 0.0, 2.0, JIN.mass_kg * JIN.gravity_mps2])
    capped = allocate(desired, m, collective_boost=1.0)
    free = allocate(desired, m, collective_boost=1e9)
    assert capped.wrench_applied[3] <= desired[3] * (1.0 + 1e-9)
    assert free.wrench_applied[2] > capped.wrench_applied[2] > 0.0


def test_unreachable_roll_and_pitch_are_scaled_after_yaw():
    m = MIXERS["jin2017"]
    desired = np.array([5.0, -5.0, 0.5, 5.0])
    a = allocate(desired, m)
    assert a.saturated and a.yaw_scale == 0.0 and 0.0 < a.roll_pitch_scale < 1.0
    # the direction of the roll-pitch demand is kept
    np.testing.assert_allclose(a.wrench_applied[:2], a.roll_pitch_scale * desired[:2], rtol=1e-6)
    np.testing.assert_allclose(a.wrench_applied[2], 0.0, atol=1e-9)


huge = st.floats(-1e4, 1e4) | st.floats(-1e-3, 1e-3) | st.sampled_from([0.0, 1e9, -1e9])


@SETTINGS
@given(
    model=mixer_s,
    w=st.tuples(huge, huge, huge, huge | st.floats(0.0, 300.0)).map(np.array),
    priority=st.sampled_from(["attitude", "elementwise"]),
)
def test_outputs_always_within_limits(model, w, priority):
    a = allocate(w, model, priority)
    tol = 1e-9 * model.speed_max_radps
    assert np.all(a.omega_radps >= model.speed_min_radps - tol)
    assert np.all(a.omega_radps <= model.speed_max_radps + tol)
    assert abs(a.tilt_rad) <= model.tilt_max_rad + 1e-12
    assert np.all(np.isfinite(a.u_applied)) and np.all(np.isfinite(a.wrench_applied))
    np.testing.assert_allclose(a.u_applied, u_from_actuators(a.omega_radps, a.tilt_rad), rtol=1e-12)
    np.testing.assert_allclose(
        a.wrench_applied, wrench_from_actuators(a.omega_radps, a.tilt_rad, model), rtol=1e-9, atol=1e-12
    )
    assert 0.0 <= a.yaw_scale <= 1.0 and 0.0 <= a.roll_pitch_scale <= 1.0
    if not a.saturated:
        np.testing.assert_allclose(a.wrench_applied, w, rtol=1e-8, atol=1e-10)


@SETTINGS
@given(state=inner_actuators(), scale=st.floats(0.01, 1.0))
def test_attitude_priority_meets_any_reachable_torque(state, scale):
    """A torque of a feasible actuator state is met whatever positive collective is asked for.

    (With the collective free to rise: ``collective_boost`` large. A demand of 0 N caps the
    collective at 0, where no torque can be made.)
    """
    m, omega, tilt = state
    w = wrench_from_actuators(omega, tilt, m)
    desired = w.copy()
    desired[3] = scale * 3.0 * max_thrust(m)
    a = allocate(desired, m, collective_boost=1e9)
    np.testing.assert_allclose(a.wrench_applied[:3], w[:3], rtol=1e-7, atol=1e-9 * np.abs(w[:3]).max())


@SETTINGS
@given(
    model=mixer_s,
    tau=st.tuples(*[st.floats(-2.0, 2.0)] * 3).map(np.array),
    weight_frac=st.floats(0.5, 3.0),
    boost=st.floats(1.0, 2.0),
)
def test_collective_never_rises_above_the_boost(model, tau, weight_frac, boost):
    force = weight_frac * model.mass_kg * 9.81
    a = allocate(np.array([*tau, force]), model, collective_boost=boost)
    assert a.wrench_applied[3] <= boost * force * (1.0 + 1e-9)


@SETTINGS
@given(model=mixer_s, w=st.tuples(*[st.floats(-3.0, 3.0)] * 3, st.floats(-10.0, 100.0)).map(np.array))
def test_elementwise_priority_is_plain_clamping(model, w):
    a = allocate(w, model, "elementwise")
    omega, tilt, u_applied = actuators_from_u(phi_inverse(np.array([*w[:3], w[3] / model.mass_kg]), model), model)
    np.testing.assert_array_equal(a.omega_radps, omega)
    assert a.tilt_rad == tilt
    np.testing.assert_array_equal(a.u_applied, u_applied)
    assert a.yaw_scale == 1.0 and a.roll_pitch_scale == 1.0


def test_actuators_from_u_clamps_in_the_spec_order():
    m = MIXERS["jin2017"]
    lo, hi = m.speed_min_radps, m.speed_max_radps
    # u1 below, u2 above the range; u4 < 0 (thrust pointing down) is raised to just above 0,
    # which puts the tilt at +90° before it is clamped to its limit; omega3^2 = |(u3, 0+)|
    omega, tilt, u_a = actuators_from_u(np.array([-5.0, 2.0 * hi**2, 1e6, -1e6]), m)
    np.testing.assert_allclose(omega[:2], [lo, hi])
    assert tilt == pytest.approx(m.tilt_max_rad)
    np.testing.assert_allclose(omega[2], 1000.0, rtol=1e-12)
    np.testing.assert_allclose(u_a, u_from_actuators(omega, tilt))
    omega, tilt, _ = actuators_from_u(np.array([lo**2, lo**2, -1e9, 1e9]), m)
    assert tilt == pytest.approx(-m.tilt_max_rad) and omega[2] == pytest.approx(hi)


def test_invalid_priority_raises_value_error():
    with pytest.raises(ValueError, match="priority must be 'attitude' or 'elementwise', got 'yaw'"):
        allocate(np.array([0.0, 0.0, 0.0, 5.0]), MIXERS["jin2017"], "yaw")
