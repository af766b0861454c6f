"""H∞ baseline: generalized plant, synthesis, margins checked independently, stability with the
mixer's b mismatch, the compiled controller (its records, its update against the discrete design
and against the documented anti-windup law, channels of other orders, the order limit), anti-windup,
configuration reading, and a closed-loop hover on the jin2017 test bed."""

from __future__ import annotations

import dataclasses
import json
import math
import tomllib
from pathlib import Path

import control
import numpy as np
import pytest

from tricopter._schema import TableReader
from tricopter.analysis.metrics import tracking_errors
from tricopter.control import hinf
from tricopter.control.channels import ChannelMixer, channel_errors
from tricopter.control.hinf import HINF_MAX_ORDER, HinfController
from tricopter.control.hinf_config import CHANNELS, HinfConfig, HinfWeights
from tricopter.control.hinf_design import design_hinf, generalized_plant
from tricopter.control.hinf_report import design_to_dict, format_design
from tricopter.errors import ParameterError
from tricopter.params import load_vehicle
from tricopter.references.setpoint import REF_SIZE
from tricopter.sensors.suite import MEAS_EULER, MEAS_P_W, MEAS_SIZE, MEAS_V_W, MEAS_W_B
from tricopter.sim.run import run_scenario
from tricopter.sim.scenario import scenario_from_table

ROOT = Path(__file__).resolve().parents[1]
RATE_HZ = 500.0
SPEC_CROSSOVER_RADPS = {"roll": 9.0, "pitch": 7.6, "yaw": 7.7, "altitude": 3.0}  # spec §7
TRUE_OVER_PRIOR_B = 0.82 / 0.6  # spec §7: the mixer's fixed b against the true one


@pytest.fixture(scope="module")
def jin():
    return load_vehicle("jin2017")


@pytest.fixture(scope="module")
def design(jin):
    return design_hinf(jin, HinfConfig(), RATE_HZ)


def _inertias(model):
    return (*np.diag(model.J), model.mass_kg)


def _plant(inertia: float, lag_s: float) -> control.StateSpace:
    """``u -> [y, y_dot]`` of ``J y'' = u / (tau s + 1)``, written here independently of hinf.py."""
    return control.ss(
        [[0.0, 1.0, 0.0], [0.0, 0.0, 1.0 / inertia], [0.0, 0.0, -1.0 / lag_s]],
        [[0.0], [0.0], [1.0 / lag_s]],
        np.eye(2, 3),
        np.zeros((2, 1)),
    )


def _freqresp(sys: control.StateSpace, s: np.ndarray) -> np.ndarray:
    """``C (sI - A)^-1 B + D`` at every ``s``, shape ``(n, outputs, inputs)`` (plain numpy)."""
    A, B, C, D = (np.asarray(m, dtype=float) for m in (sys.A, sys.B, sys.C, sys.D))
    x = np.linalg.solve(s[:, None, None] * np.eye(A.shape[0]) - A, np.broadcast_to(B, (s.size, *B.shape)))
    return C @ x + D


def _sweep_margins(K: control.StateSpace, inertia: float, lag_s: float, gain: float = 1.0):
    """Crossover, phase margin and the upper and lower gain margins from a dense sweep of
    ``L(jw) = gain K(jw) [G(jw); jw G(jw)]`` with ``G = 1 / (J s^2 (tau s + 1))``."""
    w = np.logspace(-4, 5, 90_001)
    s = 1j * w
    G = 1.0 / (inertia * s**2 * (lag_s * s + 1.0))
    Kjw = _freqresp(K, s)
    L = gain * (Kjw[:, 0, 0] * G + Kjw[:, 0, 1] * s * G)
    log_mag = np.log(np.abs(L))
    phase = np.unwrap(np.angle(L))

    def interp(i, f):  # linear interpolation in log w of the zero of f between i and i+1
        t = f[i] / (f[i] - f[i + 1])
        return math.exp(math.log(w[i]) + t * (math.log(w[i + 1]) - math.log(w[i]))), t

    i = np.flatnonzero(np.diff(np.sign(log_mag)))
    assert i.size == 1, "one gain crossover expected"
    wc, t = interp(i[0], log_mag)
    pm = math.degrees(phase[i[0]] + t * (phase[i[0] + 1] - phase[i[0]])) + 180.0
    pm = (pm + 180.0) % 360.0 - 180.0
    turns = (phase - math.pi) / (2.0 * math.pi)
    upper, lower = math.inf, -math.inf
    for j in np.flatnonzero(np.diff(np.floor(turns))):
        k = max(math.floor(turns[j]), math.floor(turns[j + 1]))
        _, t = interp(j, turns - k)
        gm_db = -20.0 * (log_mag[j] + t * (log_mag[j + 1] - log_mag[j])) / math.log(10.0)
        if gm_db > 0.0:
            upper = min(upper, gm_db)
        else:
            lower = max(lower, gm_db)
    return wc, pm, upper, lower


# -- the generalized plant ---------------------------------------------------------------------


def test_generalized_plant_matches_its_block_diagram():
    """P built as state space == P evaluated from the block diagram, at a few frequencies."""
    J, tau, eps = 0.027, 0.031, 1e-3
    w = HinfWeights(bandwidth_radps=20.0, effort_corner_radps=6.0, effort_rolloff_radps=150.0, disturbance=0.7)
    P = generalized_plant(J, tau, w, eps)
    for omega in (0.01, 0.7, 9.0, 300.0):
        s = 1j * omega
        W1 = w.w1 * (s / w.peak_sensitivity + w.bandwidth_radps) / (s + w.integral_leak * w.bandwidth_radps)
        lo, hi = w.effort_corner_radps, w.effort_rolloff_radps
        W2 = (w.w2 / J) * (hi / lo) * (s + lo) / (s + hi)
        expected = np.zeros((4, 4), dtype=complex)
        # columns: d, n_pos, n_rate, u; rows: z1, z2, e, e_rate
        for col, (d, n_pos, n_rate, u) in enumerate(np.eye(4)):
            v = (u / (tau * s + 1.0) / J + w.disturbance * d) / (s + eps)
            y = v / (s + eps)
            e = -y - w.noise_pos * n_pos
            expected[:, col] = [W1 * e, W2 * u, e, -v - w.noise_rate * n_rate]
        np.testing.assert_allclose(_freqresp(P, np.array([s]))[0], expected, rtol=1e-10, atol=1e-14)
    # the weights' transfer functions are the documented ones
    np.testing.assert_allclose(w.performance_weight()(0.7j), w.w1 * (0.35j + 20.0) / (0.7j + 0.02))
    np.testing.assert_allclose(w.effort_weight(J)(9j), (1.0 / J) * 25.0 * (9j + 6.0) / (9j + 150.0))


# -- synthesis, stability, margins -------------------------------------------------------------


def test_design_settings_follow_the_spec(design, jin):
    assert design.actuator_lag_s == pytest.approx(0.031)  # 30 ms motors + half a 2 ms sample
    assert design.mixer_thrust_coeff_Ns2prad2 == 6e-7
    assert design.mixer_reaction_ratio_Nms2prad2 == 0.0
    assert design.gain_mismatch == pytest.approx(TRUE_OVER_PRIOR_B)
    assert tuple(ch.name for ch in design.channels) == CHANNELS
    assert [ch.inertia for ch in design.channels] == pytest.approx(_inertias(jin))
    for ch in design.channels:
        assert ch.controller.ninputs == 2 and ch.controller.noutputs == 1
        assert ch.controller_discrete.dt == pytest.approx(1.0 / RATE_HZ)
        # the residualized controller still achieves (essentially) the synthesis gamma
        assert ch.gamma_reduced == pytest.approx(ch.gamma, rel=1e-3)
        assert all(p > 10.0 * math.pi * RATE_HZ for p in ch.residualized_poles)


@pytest.mark.parametrize("gain", [1.0, TRUE_OVER_PRIOR_B])
def test_closed_loops_are_stable_continuous_and_discrete(design, gain):
    """With the true double integrator and the design lag, at the design gain and at 0.82/0.6."""
    dt = 1.0 / RATE_HZ
    for ch in design.channels:
        G = _plant(ch.inertia, design.actuator_lag_s)
        poles = control.feedback(G, gain * ch.controller).poles()
        assert np.max(poles.real) < -0.1, ch.name
        z = control.feedback(control.c2d(G, dt, "zoh"), gain * ch.controller_discrete).poles()
        assert np.max(np.abs(z)) < 1.0, ch.name
        reported = (
            (ch.closed_loop_max_real, ch.discrete_pole_radius)
            if gain == 1.0
            else (ch.closed_loop_max_real_mismatch, ch.discrete_pole_radius_mismatch)
        )
        assert reported == pytest.approx((np.max(poles.real), np.max(np.abs(z))), rel=1e-6)


def test_reported_margins_equal_an_independent_sweep(design):
    for ch in design.channels:
        for gain, m in ((1.0, ch.margins), (design.gain_mismatch, ch.margins_mismatch)):
            wc, pm, upper, lower = _sweep_margins(ch.controller, ch.inertia, design.actuator_lag_s, gain)
            assert m.crossover_radps == pytest.approx(wc, rel=1e-4), ch.name
            assert m.phase_margin_deg == pytest.approx(pm, abs=0.01), ch.name
            assert m.lower_gain_margin_db == pytest.approx(lower, abs=0.01), ch.name
            if math.isinf(m.gain_margin_db):
                assert math.isinf(upper), ch.name
            else:
                assert m.gain_margin_db == pytest.approx(upper, abs=0.01), ch.name


def test_crossovers_near_the_spec_with_good_margins(design):
    for ch in design.channels:
        target = SPEC_CROSSOVER_RADPS[ch.name]
        assert 0.6 * target < ch.margins.crossover_radps < 1.4 * target, ch.name
        for m in (ch.margins, ch.margins_discrete, ch.margins_mismatch):
            assert m.phase_margin_deg >= 40.0, ch.name
            assert m.gain_margin_db >= 6.0, ch.name  # the upper margin: room to grow
            assert m.lower_gain_margin_db <= -6.0, ch.name  # and to shrink
        # the discrete loop (Tustin controller, zero-order hold) loses little phase at 500 Hz
        assert ch.margins.phase_margin_deg - ch.margins_discrete.phase_margin_deg < 2.0


def test_near_integral_action(design):
    """Controller gain from the angle (or height) error is very large at DC: a constant input
    disturbance of 1 rad/s^2 (15-27 mN m, more than the spec's wind) or 1 m/s^2 leaves an offset
    below 0.1 deg or 5 mm."""
    for ch in design.channels:
        K_e = ch.controller[0, 0]
        dc = float(np.real(K_e.dcgain()))
        at_crossover = abs(complex(np.squeeze(K_e(1j * ch.margins.crossover_radps))))
        assert dc > 50.0 * at_crossover, ch.name
        offset = ch.inertia * 1.0 / dc  # steady-state error (rad or m) under 1 rad/s^2 (1 m/s^2)
        assert offset < (0.005 if ch.name == "altitude" else math.radians(0.1)), ch.name
        # the near-integrator is W1's pole at A w_b
        w = ch.weights
        assert np.min(np.abs(ch.controller.poles())) == pytest.approx(w.integral_leak * w.bandwidth_radps, rel=0.05)


def test_discrete_controller_is_the_tustin_map(design):
    """K_d(e^{jwT}) == K(j (2/T) tan(wT/2)) exactly (bilinear transform without prewarping)."""
    T = 1.0 / RATE_HZ
    w = np.array([0.1, 3.0, 30.0, 600.0])
    for ch in design.channels:
        Kd = _freqresp(ch.controller_discrete, np.exp(1j * w * T))
        K = _freqresp(ch.controller, 1j * (2.0 / T) * np.tan(w * T / 2.0))
        np.testing.assert_allclose(Kd, K, rtol=1e-7)


def test_yang2013_design_works_with_its_own_lag():
    yang = load_vehicle("yang2013")
    d = design_hinf(yang, HinfConfig(mixer_thrust_coeff_Ns2prad2=None), RATE_HZ)
    assert d.actuator_lag_s == pytest.approx(0.061)
    assert d.gain_mismatch == 1.0
    for ch in d.channels:
        assert ch.closed_loop_max_real < 0.0 and ch.discrete_pole_radius < 1.0, ch.name
        assert ch.margins.phase_margin_deg >= 45.0, ch.name
        assert ch.margins_discrete.gain_margin_db >= 6.0, ch.name


def test_the_jin2017_prior_b_on_yang2013_is_flagged(design):
    yang = load_vehicle("yang2013")
    d = design_hinf(yang, HinfConfig(), RATE_HZ)
    assert d.gain_mismatch > 100.0  # 7.9e-5 against 6e-7: the mixer would saturate at once
    with pytest.warns(UserWarning, match="mixer_thrust_coeff_Ns2prad2"):
        HinfController(yang, HinfConfig(), RATE_HZ, design=d)
    with pytest.raises(ValueError, match="not made for this model"):
        HinfController(yang, HinfConfig(), RATE_HZ, design=design)


# -- the controller ----------------------------------------------------------------------------


def _level_measurement(roll_rad=0.0, p_radps=0.0, h_m=1.0, vz_mps=0.0):
    y = np.zeros(MEAS_SIZE)
    y[MEAS_EULER] = [roll_rad, 0.0, 0.0]
    y[MEAS_W_B] = [p_radps, 0.0, 0.0]
    y[MEAS_P_W.start + 2] = h_m
    y[MEAS_V_W.start + 2] = vz_mps
    return y


def test_controller_outputs_equal_its_discrete_design_when_unsaturated(design, jin):
    """The stacked, slow-mode realization run by the controller == python-control's simulation of
    each channel's discrete controller (roll and altitude excited, pitch and yaw at rest)."""
    ctrl = HinfController(jin, HinfConfig(), RATE_HZ, design=design)
    ctrl.reset(np.random.default_rng(0))
    rng = np.random.default_rng(3)
    n = 400
    roll, p = 0.02 * rng.standard_normal(n), 0.1 * rng.standard_normal(n)
    h, vz = 1.0 + 0.01 * rng.standard_normal(n), 0.02 * rng.standard_normal(n)
    ref = np.zeros(REF_SIZE)
    ref[3] = 1.0
    out = np.empty((n, len(ctrl.signal_names)))
    for k in range(n):
        ctrl.update(k / RATE_HZ, _level_measurement(roll[k], p[k], h[k], vz[k]), ref)
        out[k] = ctrl.signals()
    assert not out[:, 4].any()
    t = np.arange(n) / RATE_HZ
    for col, ch, e in ((0, design.channel("roll"), [-roll, -p]), (3, design.channel("altitude"), [1.0 - h, -vz])):
        expected = control.forced_response(ch.controller_discrete, t, np.array(e)).outputs
        np.testing.assert_allclose(out[:, col], np.squeeze(expected), rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(out[:, [1, 2]], 0.0, atol=1e-15)
    assert ctrl.signal_names == ("tau_x_Nm", "tau_y_Nm", "tau_z_Nm", "dthrust_N", "saturated")


@pytest.mark.parametrize("antiwindup", [True, False])
def test_antiwindup_releases_the_near_integrator_after_saturation(design, jin, antiwindup):
    """2 s at a 2 m height error saturates the collective; when the error vanishes, the
    back-calculation has kept the slow mode near the realisable thrust and the command recovers
    within a second, while without it the wound-up mode keeps the mixer saturated."""
    ctrl = HinfController(jin, HinfConfig(antiwindup=antiwindup), RATE_HZ, design=design)
    ctrl.reset(np.random.default_rng(0))
    y = _level_measurement(h_m=1.0)
    ref = np.zeros(REF_SIZE)
    ref[3] = 3.0
    sig = []
    for k in range(1500):
        if k == 1000:
            ref[3] = 1.0
        ctrl.update(k / RATE_HZ, y, ref)
        sig.append(ctrl.signals())
    sig = np.array(sig)
    assert sig[900:1000, 4].all()  # saturated while the error lasts
    if antiwindup:
        assert sig[999, 3] < 5.0  # near the ~3.2 N the mixer can add to the weight
        assert not sig[1250:, 4].any()
        assert abs(sig[-1, 3]) < 0.5
    else:
        assert sig[999, 3] > 7.0  # the near-integrator kept integrating
        assert sig[1250:, 4].all()
        assert sig[-1, 3] > 3.0


def _with_channels(c: HinfController, systems, **config_changes) -> HinfController:
    """``c``'s controller with other discrete channel controllers (and configuration changes)."""
    d = c.design
    channels = tuple(dataclasses.replace(ch, controller_discrete=k) for ch, k in zip(d.channels, systems, strict=True))
    config = dataclasses.replace(c.config, **config_changes)
    return HinfController(c.model, config, c.rate_hz, design=dataclasses.replace(d, channels=channels))


def _other_orders(c: HinfController) -> tuple[control.StateSpace, ...]:
    """Channels of orders 5, 4, 2, 1: roll with an extra (unobservable) state, pitch as designed,
    yaw a 2-state oscillatory controller (no slow real mode: no back-calculation), altitude 1 state."""
    d = c.design
    dt = 1.0 / c.rate_hz
    roll = d.channels[0].controller_discrete
    A = np.block([[np.asarray(roll.A), np.zeros((4, 1))], [np.zeros((1, 4)), np.full((1, 1), 0.3)]])
    B = np.vstack([np.asarray(roll.B), [[0.2, -0.1]]])
    C = np.hstack([np.asarray(roll.C), [[0.0]]])
    roll5 = control.ss(A, B, C, np.asarray(roll.D), dt)
    yaw2 = control.ss([[0.9, 0.2], [-0.2, 0.9]], [[1.0, 0.1], [0.0, 0.05]], [[0.05, 0.02]], [[0.5, 0.05]], dt)
    alt1 = control.ss([[0.9995]], [[0.02, 0.004]], [[40.0]], [[3.0, 1.2]], dt)
    return roll5, d.channels[1].controller_discrete, yaw2, alt1


def test_records_hold_the_slow_mode_form_and_the_back_calculation_gains(design, jin):
    """Per channel: the first state is the slow real mode, decoupled from the others; ``L`` acts on
    it alone with ``l = (lambda_s - exp(-dt/T_t)) / c_s``; the realization is the discrete design's."""
    T_t = 0.05
    ctrl = HinfController(jin, HinfConfig(antiwindup_tracking_s=T_t), RATE_HZ, design=design)
    rho = math.exp(-1.0 / RATE_HZ / T_t)
    T = 1.0 / RATE_HZ
    for ch, rec in zip(design.channels, ctrl.params.channel, strict=True):
        n = int(rec.n_states)
        assert n == ch.controller_discrete.nstates == 4, ch.name
        A, B, C, D, L = rec.A[:n, :n], rec.B[:n], rec.C[:n], rec.D, rec.L[:n]
        # nothing outside the used block
        assert not rec.A[n:].any() and not rec.A[:, n:].any() and not rec.B[n:].any() and not rec.C[n:].any()
        lam = A[0, 0]
        assert lam == pytest.approx(max(np.linalg.eigvals(np.asarray(ch.controller_discrete.A)).real), rel=1e-12)
        assert 0.999 < lam < 1.0, ch.name  # the near-integrator of W1
        np.testing.assert_allclose(A[0, 1:], 0.0, atol=1e-9 * np.abs(A).max())
        np.testing.assert_allclose(A[1:, 0], 0.0, atol=1e-9 * np.abs(A).max())
        assert L[0] == pytest.approx((lam - rho) / C[0], rel=1e-12) and not L[1:].any(), ch.name
        assert not rec.L[n:].any()
        # the same transfer function as the design's discrete controller
        ss = control.ss(A, B, C.reshape(1, n), D.reshape(1, 2), T)
        z = np.exp(1j * np.array([0.1, 5.0, 300.0]) * T)
        np.testing.assert_allclose(_freqresp(ss, z), _freqresp(ch.controller_discrete, z), rtol=1e-9)
    off = HinfController(jin, HinfConfig(antiwindup=False), RATE_HZ, design=design)
    assert not off.params.channel["L"].any()
    np.testing.assert_array_equal(off.params.channel["A"], ctrl.params.channel["A"])


def test_channels_of_other_orders_equal_their_discrete_controllers(design, jin):
    """Orders 5, 4, 2, 1 in one controller: each channel's effort == python-control's simulation of
    its discrete controller (unsaturated), and only the channels with a slow real mode get an ``L``."""
    base = HinfController(jin, HinfConfig(), RATE_HZ, design=design)
    systems = _other_orders(base)
    ctrl = _with_channels(base, systems)
    assert list(ctrl.params.channel["n_states"]) == [5, 4, 2, 1]
    L = ctrl.params.channel["L"]
    assert L[[0, 1, 3]].any(axis=1).all() and not L[2].any()
    ctrl.reset()
    rng = np.random.default_rng(5)
    n = 300
    roll, p = 0.02 * rng.standard_normal(n), 0.1 * rng.standard_normal(n)
    h, vz = 1.0 + 0.01 * rng.standard_normal(n), 0.02 * rng.standard_normal(n)
    ref = np.zeros(REF_SIZE)
    ref[3] = 1.0
    ref[2] = 0.01  # a small yaw error for the 2-state yaw controller
    out = np.empty((n, len(ctrl.signal_names)))
    for k in range(n):
        ctrl.update(k / RATE_HZ, _level_measurement(roll[k], p[k], h[k], vz[k]), ref)
        out[k] = ctrl.signals()
    assert not out[:, 4].any()
    t = np.arange(n) / RATE_HZ
    zeros = np.zeros(n)
    inputs = ([-roll, -p], [zeros, zeros], [np.full(n, 0.01), zeros], [1.0 - h, -vz])
    for col, (sys, e) in enumerate(zip(systems, inputs, strict=True)):
        expected = control.forced_response(sys, t, np.array(e)).outputs
        np.testing.assert_allclose(out[:, col], np.squeeze(expected), rtol=1e-9, atol=1e-12, err_msg=CHANNELS[col])


@pytest.mark.parametrize("orders", ["designed", "5_4_2_1"])
def test_each_update_follows_the_documented_law(design, jin, orders):
    """Every update of a run that saturates the mixer now and then, against the equations
    written with NumPy from the records: ``effort = C x + D [e, e_rate]`` per channel, the mixer's
    command, and ``x+ = A x + B [e, e_rate] + L delta`` while saturated (``delta`` = realised -
    demanded effort, only a cut for the altitude channel)."""
    ctrl = HinfController(jin, HinfConfig(antiwindup_tracking_s=0.02), RATE_HZ, design=design)
    if orders != "designed":
        ctrl = _with_channels(ctrl, _other_orders(ctrl), antiwindup_tracking_s=0.02)
    mixer = ChannelMixer(jin, ctrl.mixer)
    rng = np.random.default_rng(11)
    ref = np.zeros(REF_SIZE)
    ref[3] = 1.0
    n_saturated, n = 0, 600
    for k in range(n):
        if k % 100 == 0:  # steps that saturate the mixer for a while
            ref[:4] = [rng.uniform(-0.4, 0.4), rng.uniform(-0.4, 0.4), rng.uniform(-1.0, 1.0), rng.uniform(0.0, 3.0)]
        y = _level_measurement(0.05 * rng.standard_normal(), 0.3 * rng.standard_normal(), 1.0, 0.1)
        y[MEAS_EULER.start + 1] = 0.05 * rng.standard_normal()
        x = ctrl.state.x.copy()
        u = ctrl.update(k / RATE_HZ, y, ref)
        sig = ctrl.signals()
        errors = channel_errors(y, ref)
        effort = np.empty(4)
        x_next = np.zeros_like(x)
        u_mix, applied, saturated = mixer.command(sig[:4], y)
        delta = applied - sig[:4]
        delta[3] = min(delta[3], 0.0)
        for ch, rec in enumerate(ctrl.params.channel):
            m = int(rec.n_states)
            e = np.array([errors.error[ch], errors.error_rate[ch]])
            effort[ch] = rec.C[:m] @ x[ch, :m] + rec.D @ e
            x_next[ch, :m] = rec.A[:m, :m] @ x[ch, :m] + rec.B[:m] @ e + (rec.L[:m] * delta[ch] if saturated else 0.0)
        np.testing.assert_allclose(sig[:4], effort, rtol=1e-12, atol=1e-12)
        np.testing.assert_array_equal(u, u_mix)
        assert sig[4] == float(saturated)
        scale = np.maximum(np.abs(x), np.abs(x_next)).max(axis=1, keepdims=True) + 1e-9
        np.testing.assert_allclose(ctrl.state.x / scale, x_next / scale, rtol=0.0, atol=1e-12)
        n_saturated += saturated
    assert n_saturated >= 50, n_saturated
    if orders == "designed":  # both regimes, many times each (the made-up channels keep the mixer saturated)
        assert n - n_saturated >= 50, n_saturated
    # reset: back to the start of a run
    ctrl.reset()
    assert not ctrl.state.x.any()


def test_a_channel_beyond_the_record_size_is_refused(design, jin):
    base = HinfController(jin, HinfConfig(), RATE_HZ, design=design)
    dt = 1.0 / RATE_HZ
    big = HINF_MAX_ORDER + 1
    too_many = control.ss(0.5 * np.eye(big), np.ones((big, 2)), np.ones((1, big)), np.zeros((1, 2)), dt)
    systems = [ch.controller_discrete for ch in base.design.channels]
    with pytest.raises(ValueError, match=rf"yaw channel.*{big} states.*HINF_MAX_ORDER = {HINF_MAX_ORDER}"):
        _with_channels(base, [*systems[:2], too_many, *systems[3:]])
    one_input = control.ss([[0.5]], [[1.0]], [[1.0]], [[0.0]], dt)
    with pytest.raises(ValueError, match=r"roll channel.*\[error, error rate\]"):
        _with_channels(base, [one_input, *systems[1:]])
    # the designs themselves fit with room to spare
    assert max(ch.controller_discrete.nstates for ch in design.channels) < HINF_MAX_ORDER


def test_the_python_protocol_flies_the_same_run(jin):
    """The class's ``update`` is the compiled one: a run flown a period at a time through the
    protocol (a plain wrapper) equals the compiled loop's."""
    table = tomllib.loads((ROOT / "scenarios" / "hover_pid.toml").read_text())
    table["duration_s"] = 1.0
    table["controller"] = {"kind": "hinf", "model": {"preset": "jin2017"}}
    s = scenario_from_table(table, base_dir=ROOT / "scenarios")
    ctrl = HinfController(s.controller_model, HinfConfig(), s.sim.control_rate_hz)

    class Wrapped:
        rate_hz, signal_names = ctrl.rate_hz, ctrl.signal_names
        reset, update, signals = ctrl.reset, ctrl.update, ctrl.signals

    compiled = run_scenario(s, seed=1, controller=ctrl)
    protocol = run_scenario(s, seed=1, controller=Wrapped())
    for a in ("state", "command", "signals"):
        np.testing.assert_array_equal(getattr(protocol, a), getattr(compiled, a), err_msg=a)
    assert np.abs(compiled.signals[:, :4]).max() > 0.0


def test_hover_on_the_testbed(jin):
    """jin2017 on the test bed with its sensor noise, from (5, -4, 8) deg at 0.7 m to hover at 1 m:
    roll and pitch within 1.5 deg and altitude within 5 cm after 5 s, true state. The mixer's
    b = 0.6 against the true 0.82."""
    table = tomllib.loads((ROOT / "scenarios" / "hover_pid.toml").read_text())
    table["duration_s"] = 10.0
    table["controller"]["model"] = {"preset": "jin2017"}  # kind stays: the simulator gets the object
    s = scenario_from_table(table, base_dir=ROOT / "scenarios")
    ctrl = HinfController(s.controller_model, HinfConfig(), s.sim.control_rate_hz)
    assert ctrl.design.gain_mismatch == pytest.approx(TRUE_OVER_PRIOR_B)
    r = run_scenario(s, seed=0, controller=ctrl)
    assert r.termination == "completed"
    err = tracking_errors(r, "true")
    assert err[0, :3] == pytest.approx([5.0, -4.0, 8.0], abs=1e-6)
    after = r.t_s >= 5.0
    assert np.max(np.abs(err[after, 0])) < 1.5
    assert np.max(np.abs(err[after, 1])) < 1.5
    assert np.max(np.abs(err[after, 3])) < 0.05
    assert r.signal_names == ctrl.signal_names


# -- configuration -----------------------------------------------------------------------------


def _read(table: dict):
    issues = []
    config = hinf.HINF_KIND.read(TableReader(table, "controller", issues))
    return config, issues


def test_config_reader_defaults_and_overrides():
    config, issues = _read({})
    assert not issues and config == HinfConfig()
    config, issues = _read(
        {
            "hinf": {
                "actuator_lag_s": 0.04,
                "mixer_thrust_coeff_Ns2prad2": "model",
                "antiwindup": False,
                "pitch": {"bandwidth_radps": 20.0, "noise_rate": 0.01},
            }
        }
    )
    assert not issues
    assert config.actuator_lag_s == 0.04 and config.mixer_thrust_coeff_Ns2prad2 is None and not config.antiwindup
    assert config.pitch.bandwidth_radps == 20.0 and config.pitch.noise_rate == 0.01
    # keys not given keep the channel's own defaults
    assert config.pitch.effort_corner_radps == HinfConfig().pitch.effort_corner_radps
    assert config.roll == HinfConfig().roll


@pytest.mark.parametrize(
    ("table", "path", "text"),
    [
        ({"hinf": {"roll": {"bandwith_radps": 5.0}}}, "controller.hinf.roll.bandwith_radps", "not a known key"),
        ({"hinf": {"gamma": 1.0}}, "controller.hinf.gamma", "not a known key"),
        ({"hinf": {"yaw": {"noise_pos": -1.0}}}, "controller.hinf.yaw.noise_pos", "> 0"),
        (
            {"hinf": {"altitude": {"effort_rolloff_radps": 0.5}}},
            "controller.hinf.altitude.effort_rolloff_radps",
            "effort_corner_radps",
        ),
        ({"hinf": {"roll": {"integral_leak": 2.0}}}, "controller.hinf.roll.integral_leak", "(0, 1)"),
        ({"hinf": {"mixer_thrust_coeff_Ns2prad2": "nominal"}}, "controller.hinf.mixer_thrust_coeff_Ns2prad2", "model"),
        ({"hinf": {"actuator_lag_s": 0.0}}, "controller.hinf.actuator_lag_s", "(0, 1]"),
        ({"hinf": {"antiwindup": 1}}, "controller.hinf.antiwindup", "true or false"),
    ],
)
def test_config_reader_rejects_bad_values_naming_the_key(table, path, text):
    config, issues = _read(table)
    assert config is None
    assert any(i.path == path and text in i.message for i in issues), issues


def test_python_api_validates_too():
    with pytest.raises(ParameterError, match="effort_rolloff_radps"):
        HinfWeights(effort_corner_radps=10.0, effort_rolloff_radps=5.0)
    with pytest.raises(ParameterError, match="integrator_shift_radps"):
        HinfConfig(integrator_shift_radps=0.0)


def test_public_names_are_importable_from_hinf():
    from tricopter.control.hinf import HinfConfig as Config
    from tricopter.control.hinf import design_hinf as design
    from tricopter.control.hinf import design_to_dict as to_dict
    from tricopter.control.hinf import format_design as report

    assert (Config, design, to_dict, report) == (HinfConfig, design_hinf, design_to_dict, format_design)
    assert hinf.HinfWeights is HinfWeights and hinf.generalized_plant is generalized_plant


def test_kind_builds_the_controller(jin):
    kind = hinf.HINF_KIND
    assert kind.name == "hinf"
    ctrl = kind.build(HinfConfig(), jin, RATE_HZ)
    assert isinstance(ctrl, HinfController) and ctrl.rate_hz == RATE_HZ


# -- reporting ---------------------------------------------------------------------------------


def test_report_and_dict(design):
    text = format_design(design)
    for ch in design.channels:
        assert ch.name in text
        assert f"{ch.margins.crossover_radps:6.2f}" in text
        assert f"{ch.margins.phase_margin_deg:5.1f}" in text
    assert "W1" in text and "W2" in text and "gamma" in text and f"{design.gain_mismatch:.3f}" in text
    d = json.loads(json.dumps(design_to_dict(design)))
    assert d["gain_mismatch"] == pytest.approx(TRUE_OVER_PRIOR_B)
    for ch in design.channels:
        entry = d["channels"][ch.name]
        assert entry["margins"]["crossover_radps"] == pytest.approx(ch.margins.crossover_radps)
        assert entry["gamma"] == pytest.approx(ch.gamma)
        assert np.array(entry["controller_discrete"]["A"]).shape == (ch.controller_discrete.nstates,) * 2
