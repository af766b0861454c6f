"""The compiled channel controllers (``pid``, ``lqg``, ``hinf``, ``cascaded_pid``) equal the readable ones.

Each readable controller, built the way the scenarios build it, and its port (``pack`` right after
``reset``, then the compiled ``update``) are driven side by side: open loop through a few hundred
varied ``(y, ref)`` samples (hover, large attitude errors, climbs and drops that saturate the
mixer, negative thrust demands, yaw across ±pi, large yaw errors at the tilt limit, fast spins,
reference rates and accelerations), and closed loop on the readable plant. Commands, signals and
(at the end) the internal state must agree to ``rtol = 1e-12``, except on rare steps where the
readable mixer is ill-conditioned (see :class:`_Comparison`).
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import control
import numpy as np
import pytest

from tricopter.control.cascaded_pid import CascadedPID
from tricopter.control.hinf import HinfController
from tricopter.control.pid import ChannelPID
from tricopter.dynamics.integrate import normalize_attitude, rk4_step
from tricopter.experiments.jin2017 import experiment_table
from tricopter.fast import ctrl_cascaded_pid, ctrl_hinf, ctrl_lqg, ctrl_pid
from tricopter.params import read_toml
from tricopter.rotation import euler_from_quat, wrap_angle
from tricopter.sim.scenario import build_controller, initial_state, load_scenario, scenario_from_table
from tricopter.state import EXT_SIZE, EXT_TORQUE_B, P_W, Q_WB, V_W, W_B

SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios"
RTOL = 1e-12
MODULES = {"pid": ctrl_pid, "lqg": ctrl_lqg, "hinf": ctrl_hinf, "cascaded_pid": ctrl_cascaded_pid}


def _jin2017(kind: str):
    """The jin2017 experiment with the controller ``kind`` (its nominal model kept)."""
    return scenario_from_table(experiment_table(kind), base_dir=SCENARIOS)


def _switched(name: str, kind: str):
    """A scenario file with another controller kind (its own gains dropped, the model kept)."""
    table = read_toml(SCENARIOS / name)
    table["controller"] = {"kind": kind, "model": table["controller"]["model"]}
    return scenario_from_table(table, base_dir=SCENARIOS)


def _augmented_hinf(c: HinfController) -> HinfController:
    """The jin2017 H∞ controller with channels of other orders: roll gets an extra (unobservable)
    state, yaw a 2-state oscillatory controller (no slow real mode: no back-calculation), altitude
    a 1-state one; the readable class builds its stacked state space from them (n = 5 + 4 + 2 + 1)."""
    d = c.design
    dt = 1.0 / c.rate_hz
    roll = d.channels[0].controller_discrete
    A = np.block([[np.asarray(roll.A), np.zeros((4, 1))], [np.zeros((1, 4)), np.full((1, 1), 0.3)]])
    B = np.vstack([np.asarray(roll.B), [[0.2, -0.1]]])
    C = np.hstack([np.asarray(roll.C), [[0.0]]])
    roll5 = control.ss(A, B, C, np.asarray(roll.D), dt)
    yaw2 = control.ss([[0.9, 0.2], [-0.2, 0.9]], [[1.0, 0.1], [0.0, 0.05]], [[0.05, 0.02]], [[0.5, 0.05]], dt)
    alt1 = control.ss([[0.9995]], [[0.02, 0.004]], [[40.0]], [[3.0, 1.2]], dt)
    systems = (roll5, d.channels[1].controller_discrete, yaw2, alt1)
    channels = tuple(dataclasses.replace(ch, controller_discrete=s) for ch, s in zip(d.channels, systems, strict=True))
    out = HinfController(c.model, c.config, c.rate_hz, design=dataclasses.replace(d, channels=channels))
    assert out._A.shape == (12, 12) and not out._L[:, 2].any() and out._L[:, [0, 1, 3]].any(axis=0).all()
    return out


@pytest.fixture(scope="module")
def hinf_jin2017():
    """The jin2017 H∞ baseline (one synthesis for the module)."""
    return build_controller(_jin2017("hinf"))


def _variant(name: str, hinf: HinfController):
    """``(kind, controller)`` of a variant of :data:`VARIANTS`."""
    if name == "pid/yang2013":
        return "pid", build_controller(load_scenario(SCENARIOS / "yang2013_steps_pid.toml"))
    if name == "pid/yang2013/no_anti_windup":
        c = build_controller(load_scenario(SCENARIOS / "yang2013_steps_pid.toml"))
        return "pid", ChannelPID(c.model, dataclasses.replace(c.gains, anti_windup=False), c.rate_hz)
    if name == "pid/jin2017":
        return "pid", build_controller(_jin2017("pid"))
    if name == "lqg/yang2013":
        return "lqg", build_controller(load_scenario(SCENARIOS / "yang2013_steps_lqg.toml"))
    if name == "lqg/jin2017":
        return "lqg", build_controller(_jin2017("lqg"))
    if name == "hinf/jin2017":
        return "hinf", HinfController(hinf.model, hinf.config, hinf.rate_hz, design=hinf.design)
    if name == "hinf/jin2017/no_antiwindup":
        config = dataclasses.replace(hinf.config, antiwindup=False)
        return "hinf", HinfController(hinf.model, config, hinf.rate_hz, design=hinf.design)
    if name == "hinf/jin2017/tracking_20ms":
        config = dataclasses.replace(hinf.config, antiwindup_tracking_s=0.02)
        return "hinf", HinfController(hinf.model, config, hinf.rate_hz, design=hinf.design)
    if name == "hinf/jin2017/orders_5_4_2_1":
        return "hinf", _augmented_hinf(hinf)
    if name == "cascaded_pid/jin2017":
        return "cascaded_pid", build_controller(load_scenario(SCENARIOS / "hover_pid.toml"))
    if name == "cascaded_pid/jin2017/rate_kd":
        c = build_controller(load_scenario(SCENARIOS / "hover_pid.toml"))
        gains = dataclasses.replace(c.gains, rate_kd=(0.4, 0.3, 0.2), rate_derivative_filter_s=0.02)
        return "cascaded_pid", CascadedPID(c.model, gains, c.rate_hz)
    if name == "cascaded_pid/yang2013":
        return "cascaded_pid", build_controller(_switched("yang2013_steps_pid.toml", "cascaded_pid"))
    raise AssertionError(name)


VARIANTS = [
    "pid/yang2013",
    "pid/yang2013/no_anti_windup",
    "pid/jin2017",
    "lqg/yang2013",
    "lqg/jin2017",
    "hinf/jin2017",
    "hinf/jin2017/no_antiwindup",
    "hinf/jin2017/tracking_20ms",
    "hinf/jin2017/orders_5_4_2_1",
    "cascaded_pid/jin2017",
    "cascaded_pid/jin2017/rate_kd",
    "cascaded_pid/yang2013",
]


@pytest.fixture(params=VARIANTS)
def variant(request, hinf_jin2017):
    return _variant(request.param, hinf_jin2017)


# -- inputs ------------------------------------------------------------------------------------

PHASES = (
    "hover",
    "tilt",
    "hover",
    "climb",
    "hover",
    "drop",
    "yaw_wrap",
    "yaw_large",
    "hover",
    "spin",
    "wild",
    "hover",
)
STEPS_PER_PHASE = 40


def _inputs(altitude_m: float, seed: int, dt_s: float):
    """``(t, y, ref)`` samples through :data:`PHASES`: a random walk of the measurement around
    each phase's operating point, with noise, and references with rates and accelerations."""
    rng = np.random.default_rng(seed)
    out = []
    k = 0
    for phase in PHASES:
        euler = rng.normal(0.0, 0.002, 3)
        w = rng.normal(0.0, 0.005, 3)
        alt, vz = altitude_m + rng.normal(0.0, 0.002), rng.normal(0.0, 0.005)
        ref_pos = np.array([0.0, 0.0, euler[2], altitude_m])
        ref_rate_std, ref_acc_std = 0.001, 0.001
        scale = 0.5 if phase == "wild" else 0.0003 if phase == "hover" else 0.005
        if phase == "tilt":
            euler[:2] = rng.choice([-1.0, 1.0], 2) * rng.uniform(0.3, 0.7, 2)
            w = rng.normal(0.0, 2.0, 3)
        elif phase == "climb":
            ref_pos[3] = altitude_m + 3.0
            ref_rate_std, ref_acc_std = 1.0, 2.0
        elif phase == "drop":
            alt, vz = altitude_m + 4.0, -3.0
        elif phase == "yaw_wrap":
            euler[2] = math.pi - 0.05
            ref_pos[2] = -math.pi + 0.04
        elif phase == "yaw_large":
            ref_pos[2] = euler[2] + rng.choice([-1.0, 1.0]) * 2.5
        elif phase == "spin":
            w = np.array([3.0, -2.0, 4.0]) * rng.uniform(0.7, 1.3, 3)
        elif phase == "wild":
            ref_rate_std, ref_acc_std = 2.0, 3.0
        for _ in range(STEPS_PER_PHASE):
            euler = euler + rng.normal(0.0, scale, 3)
            euler[1] = np.clip(euler[1], -1.2, 1.2)
            w = w + rng.normal(0.0, 10.0 * scale, 3)
            alt += rng.normal(0.0, scale)
            vz += rng.normal(0.0, 10.0 * scale)
            y = np.zeros(12)
            y[0:3] = euler
            y[2] = wrap_angle(y[2])
            y[3:6] = w
            y[6:9] = [rng.normal(0.0, 0.1), rng.normal(0.0, 0.1), alt]
            y[9:12] = [rng.normal(0.0, 0.1), rng.normal(0.0, 0.1), vz]
            ref = np.concatenate([ref_pos, rng.normal(0.0, ref_rate_std, 4), rng.normal(0.0, ref_acc_std, 4)])
            ref[2] = wrap_angle(ref[2])
            out.append((k * dt_s, y, ref))
            k += 1
    return out


def _thrust_demand(kind: str, controller, s: np.ndarray) -> float:
    """The collective (before tilt compensation, N) the controller asked the mixer for."""
    model = controller.model
    weight = model.mass_kg * model.gravity_mps2
    if kind == "pid":
        return weight + s[3] * model.mass_kg
    if kind == "cascaded_pid":
        return s[3]
    return weight + s[3]


def _state(kind: str, cp: np.ndarray, cs: np.ndarray) -> np.ndarray:
    """The state part of ``cs`` (without the scratch)."""
    if kind == "hinf":
        n = int(cp[ctrl_hinf.CP_N])
        return cs[ctrl_hinf.CS_X : ctrl_hinf.CS_X + n]
    return cs[: MODULES[kind].CS_ERR]


def _tolerances(u_ref, s_ref, rtol):
    """``(rtol, atol)`` of the rotor speeds, the tilt and the signals: the absolute floors are
    ``rtol`` of the full scale of the speeds, ``1e-2 rtol`` rad for the tilt and ``1e-2 rtol`` of
    the largest signal."""
    return (
        (rtol, rtol * (1.0 + np.abs(u_ref[:3]).max())),
        (rtol, 0.01 * rtol),
        (rtol, 0.01 * rtol * (1.0 + np.abs(s_ref).max())),
    )


class _Comparison:
    """Step-by-step comparison of the port with the readable controller.

    Commands and signals must be equal to ``RTOL``, except on a few steps (at most
    ``max_loose_fraction``) where they may differ by up to ``LOOSE``: the readable mixer is
    ill-conditioned in places (e.g. a collective at the end of an admissible interval that the
    roll/pitch bisection has shrunk to ~1e-8 N, or ``omega3`` at its lower clamp, where the interval
    end is a root of a near-tangent quadratic), and there a last-bit difference of the inputs (NumPy's
    BLAS products sum in another order, with FMA, than the compiled loops) moves the command by up
    to ~1e-10. Such a step then feeds its difference back through the controller state.
    """

    LOOSE = 1e-9

    def __init__(self, max_loose_fraction: float = 0.05):
        self.max_loose_fraction = max_loose_fraction
        self.loose_steps: list[int] = []
        self.n = 0

    @staticmethod
    def _close(u, u_ref, s, s_ref, rtol) -> bool:
        (r0, a0), (r1, a1), (r2, a2) = _tolerances(u_ref, s_ref, rtol)
        return (
            np.allclose(u[:3], u_ref[:3], rtol=r0, atol=a0)
            and np.allclose(u[3], u_ref[3], rtol=r1, atol=a1)
            and np.allclose(s, s_ref, rtol=r2, atol=a2)
        )

    def step(self, k, u, u_ref, s, s_ref) -> None:
        self.n += 1
        if self._close(u, u_ref, s, s_ref, RTOL):
            return
        (r0, a0), (r1, a1), (r2, a2) = _tolerances(u_ref, s_ref, self.LOOSE)
        np.testing.assert_allclose(u[:3], u_ref[:3], rtol=r0, atol=a0, err_msg=f"omega, step {k}")
        np.testing.assert_allclose(u[3], u_ref[3], rtol=r1, atol=a1, err_msg=f"tilt, step {k}")
        np.testing.assert_allclose(s, s_ref, rtol=r2, atol=a2, err_msg=f"signals, step {k}")
        self.loose_steps.append(k)

    def finish(self) -> None:
        assert len(self.loose_steps) <= self.max_loose_fraction * self.n, (
            f"{len(self.loose_steps)} of {self.n} steps equal only to {self.LOOSE:g}: {self.loose_steps}"
        )


# -- tests -------------------------------------------------------------------------------------


def test_layout_and_signal_counts(variant):
    kind, c = variant
    mod = MODULES[kind]
    c.reset(np.random.default_rng(0))
    cp, cs = mod.pack(c)
    assert mod.N_SIGNALS == len(c.signal_names)
    assert cp.dtype == cs.dtype == np.float64 and cp.ndim == cs.ndim == 1
    state = _state(kind, cp, cs).copy()
    if kind == "lqg":
        assert state[ctrl_lqg.CS_FIRST] == 1.0  # the first update initializes the estimates
        state[ctrl_lqg.CS_FIRST] = 0.0
    assert np.all(state == 0.0)  # every other state starts at zero after reset
    assert np.all(np.isfinite(cp[: ctrl_pid.MIX_SIZE]))
    if kind == "hinf":
        n = c._A.shape[0]
        assert cp.size == ctrl_hinf._offsets(n)[-1] and cs.size == ctrl_hinf.CS_X + 2 * n
        assert cp[ctrl_hinf.CP_BLOCKS + 4] == n


def test_open_loop_sequence_equals_readable(variant):
    """A few hundred varied samples: commands, signals and the final state equal the readable."""
    kind, c = variant
    mod = MODULES[kind]
    c.reset(np.random.default_rng(0))
    cp, cs = mod.pack(c)
    u = np.empty(4)
    s = np.empty(mod.N_SIGNALS)
    altitude = 2.0 if c.model.mass_kg > 2.0 else 1.0
    tilt_max = c._mix.mixer.tilt_max_rad if kind == "hinf" else c.mix.mixer.tilt_max_rad
    saturated = at_tilt_limit = negative_thrust = 0
    compare = _Comparison(max_loose_fraction=0.02)
    for k, (t, y, ref) in enumerate(_inputs(altitude, seed=2024, dt_s=1.0 / c.rate_hz)):
        u_ref = np.asarray(c.update(t, y, ref), dtype=float)
        s_ref = c.signals()
        mod.update(t, y, ref, cp, cs, u, s)
        compare.step(k, u, u_ref, s, s_ref)
        saturated += s_ref[-1] == 1.0
        at_tilt_limit += abs(abs(u_ref[3]) - tilt_max) < 1e-12
        negative_thrust += _thrust_demand(kind, c, s_ref) < 0.0
    compare.finish()
    n = len(PHASES) * STEPS_PER_PHASE
    # the sequence exercises the mixer's limits and the anti-windup, but not only them (the LQG,
    # whose observer expects the prescribed measurements to follow its commands, stays saturated
    # after the first saturating phase: its unsaturated steps are the first hover phase)
    assert 0.1 * n < saturated < n - 0.75 * STEPS_PER_PHASE, saturated
    assert at_tilt_limit > 0 and negative_thrust > 0, (at_tilt_limit, negative_thrust)
    _, cs_expected = mod.pack(c)
    got, expected = _state(kind, cp, cs), _state(kind, cp, cs_expected)
    np.testing.assert_allclose(got, expected, rtol=RTOL, atol=0.01 * RTOL * (1.0 + np.abs(expected).max()))


CLOSED_LOOP = {
    "pid": lambda: load_scenario(SCENARIOS / "yang2013_steps_pid.toml"),
    "lqg": lambda: load_scenario(SCENARIOS / "yang2013_steps_lqg.toml"),
    "hinf": lambda: _jin2017("hinf"),
    "cascaded_pid": lambda: load_scenario(SCENARIOS / "hover_pid.toml"),
}


@pytest.mark.parametrize("kind", sorted(CLOSED_LOOP))
def test_closed_loop_on_the_readable_plant(kind, hinf_jin2017):
    """0.8 s on the readable plant (RK4 substeps, the readable controller's command applied) with a
    roll and altitude reference step and a torque push that saturates the mixer; the port, fed the
    same noiseless ``y``, gives the same commands and signals."""
    scenario = CLOSED_LOOP[kind]()
    c = hinf_jin2017 if kind == "hinf" else build_controller(scenario)
    mod = MODULES[kind]
    c.reset(np.random.default_rng(0))
    cp, cs = mod.pack(c)
    u = np.empty(4)
    s = np.empty(mod.N_SIGNALS)
    params = scenario.vehicle
    dt_control = 1.0 / c.rate_hz
    n_sub = 4
    x = initial_state(scenario)
    ext = np.zeros(EXT_SIZE)
    push = np.array([200.0, -150.0, 100.0]) * np.diag(params.J)  # rad/s^2 times the inertia
    saturated = 0
    compare = _Comparison()
    for k in range(round(0.8 / dt_control)):
        t = k * dt_control
        y = np.concatenate([euler_from_quat(x[Q_WB]), x[W_B], x[P_W], x[V_W]])
        ref = scenario.reference(t)
        if t >= 0.3:
            ref[0] += 0.15
            ref[3] += 0.3
        u_ref = np.asarray(c.update(t, y, ref), dtype=float)
        s_ref = c.signals()
        mod.update(t, y, ref, cp, cs, u, s)
        compare.step(k, u, u_ref, s, s_ref)
        saturated += s_ref[-1] == 1.0
        ext[EXT_TORQUE_B] = push if 0.5 <= t < 0.55 else 0.0
        for _ in range(n_sub):
            x = normalize_attitude(rk4_step(x, u_ref, params, dt_control / n_sub, ext, scenario.mount))
    assert np.all(np.isfinite(x))
    compare.finish()
    assert 0.1 * (k + 1) < saturated < 0.9 * (k + 1), saturated  # the push and the steps saturate the mixer


def test_hinf_pack_rejects_a_coupled_state_space(hinf_jin2017):
    c = HinfController(hinf_jin2017.model, hinf_jin2017.config, hinf_jin2017.rate_hz, design=hinf_jin2017.design)
    c._A = c._A.copy()
    c._A[0, -1] = 1e-3  # roll's first state driven by an altitude state
    with pytest.raises(ValueError, match="block-diagonal"):
        ctrl_hinf.pack(c)
