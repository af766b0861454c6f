"""Gymnasium environments (skipped without the optional extra: pip install tricopter[rl])."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium", reason="the rl extra (gymnasium) is not installed")

import tricopter  # noqa: E402,F401  (registers the environments)
from tricopter.control.position import POSITION_STATE, PositionGains, position_control_into, position_params  # noqa: E402
from tricopter.errors import ScenarioError  # noqa: E402
from tricopter.params import new_record  # noqa: E402
from tricopter.references.setpoint import REF_SIZE  # noqa: E402
from tricopter.references.trajectory import Trajectory  # noqa: E402
from tricopter.rl.hover import HoverEnv  # noqa: E402
from tricopter.rotation import euler_from_quat  # noqa: E402
from tricopter.sim.run import build_controller  # noqa: E402


@pytest.mark.parametrize("mode", ["motors", "rates", "attitude"])
@pytest.mark.parametrize("env_id", ["tricopter/Hover-v0", "tricopter/Track-v0"])
def test_the_checker_passes_and_make_works(env_id, mode):
    from gymnasium.utils.env_checker import check_env

    env = gym.make(env_id, render_mode="rgb_array", action_mode=mode)
    check_env(env.unwrapped, skip_render_check=False)
    obs, _ = env.reset(seed=1)
    assert env.observation_space.contains(obs) and obs.dtype == np.float32
    frame = env.render()
    assert frame.ndim == 3 and frame.shape[2] == 3 and frame.dtype == np.uint8 and frame.std() > 0


def test_the_same_seed_gives_the_same_episode():
    def episode(seed):
        env = HoverEnv()
        obs, info = env.reset(seed=seed)
        rng = np.random.default_rng(0)
        out = [obs]
        for _ in range(200):
            obs, r, term, trunc, _ = env.step(rng.uniform(-0.2, 0.2, 4).astype(np.float32))
            out.append(np.append(obs, r))
            if term or trunc:
                break
        return np.concatenate(out), info

    a, ia = episode(7)
    b, ib = episode(7)
    c, _ = episode(8)
    np.testing.assert_array_equal(a, b)
    assert ia == ib and not np.array_equal(a[:21], c[:21])


def test_bad_arguments_are_refused():
    with pytest.raises(ValueError, match="agent_rate_hz"):
        HoverEnv(agent_rate_hz=70.0)
    with pytest.raises(ValueError, match="render_mode"):
        HoverEnv(render_mode="human")
    with pytest.raises(ValueError, match=r"action_mode = 'thrust' must be one of"):
        HoverEnv(action_mode="thrust")
    with pytest.raises(ValueError, match=r"max_angle_rad = 2.0 must be < pi/2"):
        HoverEnv(action_mode="attitude", max_angle_rad=2.0)
    with pytest.raises(TypeError, match="unknown setting"):
        HoverEnv(max_speed=3.0)
    with pytest.raises(ScenarioError, match=r"uncertain.mas .*choose from"):
        HoverEnv(randomize={"mas": (0.9, 1.1)})
    with pytest.raises(ScenarioError, match=r"uncertain.mass.low must be in \[0.001, 1000\], got 0.0"):
        HoverEnv(randomize={"mass": (0.0, 1.1)})
    with pytest.raises(ScenarioError, match=r"uncertain\.torque_disturbance scales nothing"):
        HoverEnv(randomize={"torque_disturbance": (0.5, 2.0)})  # the hover scenario has only wind
    with pytest.raises(ValueError, match="narrow the ranges"):
        HoverEnv(randomize={"mass": (900.0, 1000.0)}).reset(seed=0)  # never a physical vehicle


def test_randomization_draws_inside_its_ranges_and_reaches_the_plant(tmp_path):
    ranges = {"mass": (0.8, 1.2), "thrust_coeff": (0.9, 1.1), "motor_tau": (0.5, 2.0), "wind": (0.0 + 0.5, 2.0)}
    env = HoverEnv(randomize=ranges)
    nominal = env.scenario.vehicle
    seen = {name: [] for name in ranges}
    for seed in range(40):
        _, info = env.reset(seed=seed)
        for name, (lo, hi) in ranges.items():
            f = info["factors"][name]
            assert lo <= f <= hi
            seen[name].append(f)
        true = env.batch.runs[0]["vehicle"]
        assert true["mass_kg"] == pytest.approx(nominal.mass_kg * info["factors"]["mass"], rel=1e-12)
        assert true["motor_tau_s"] == pytest.approx(
            nominal.rotor.time_constant_s * info["factors"]["motor_tau"], rel=1e-12
        )
        # the actuators start at the TRUE vehicle's trim: the rotors hold its weight
        omega = env.batch.runs[0]["x"][13:16]
        assert float(true["thrust_coeff_Ns2prad2"] * np.sum(omega**2)) > 0.9 * true["mass_kg"] * 9.80665
    for name, (lo, hi) in ranges.items():  # spread over the range, not stuck at a value
        assert np.ptp(seen[name]) > 0.5 * (hi - lo)
    # a sweep file's [uncertain] works the same way, and says when a factor has nothing to scale
    sweep = tmp_path / "sweep.toml"
    sweep.write_text('[uncertain]\nmass = {dist = "normal", mean = 1.0, std = 0.05}\nwind = {low = 0.5, high = 1.5}\n')
    _, info = HoverEnv(randomize=sweep).reset(seed=0)
    assert set(info["factors"]) == {"mass", "wind"}
    shipped = Path(__file__).resolve().parents[1] / "sweeps" / "jin2017_robustness.toml"
    with pytest.raises(ScenarioError, match="torque_disturbance scales nothing"):
        HoverEnv(randomize=shipped)  # its pushes are not in the hover scenario


def _hold(mode, action, steps=100, **kw):
    """The TRUE state after holding ``action`` for ``steps`` agent steps from a hover start."""
    env = HoverEnv(action_mode=mode, observe="truth", start_spread_m=0.0, **kw)
    env.reset(seed=1)
    for _ in range(steps):
        _, _, term, _, info = env.step(np.asarray(action, dtype=np.float32))
        assert not term, info
    return env.batch.runs[0]["x"].copy()


def test_attitude_mode_flies_to_its_angle_and_yaw_rate_set_points():
    x = _hold("attitude", [0.0, 0.4, 0.0, 0.0])  # roll 0.4 * 0.5 rad
    roll, pitch, _ = euler_from_quat(x[6:10])
    assert roll == pytest.approx(0.2, abs=0.01) and abs(pitch) < 0.01
    assert x[4] < -1.0  # rolled right (body y is left): the thrust pushes the vehicle to -y
    x = _hold("attitude", [0.0, 0.0, -0.3, 0.5])
    _, pitch, _ = euler_from_quat(x[6:10])
    assert pitch == pytest.approx(-0.15, abs=0.01) and x[12] == pytest.approx(0.5, abs=0.05)  # yaw rate 0.5 rad/s


def test_rates_mode_flies_its_body_rates_and_collective():
    x = _hold("rates", [0.0, 0.0, 0.0, 0.5])
    assert x[12] == pytest.approx(0.5 * 2.0, abs=0.06) and np.abs(x[10:12]).max() < 0.02
    x = _hold("rates", [0.2, 0.0, 0.0, 0.0])  # 1.2 m g: 0.2 g up for 1 s, less the lags and drag
    assert 0.8 * 0.2 * 9.80665 < x[5] < 0.2 * 9.80665


@pytest.mark.parametrize("path", sorted((Path(__file__).resolve().parents[1] / "scenarios" / "rl").glob("*.toml")))
def test_every_shipped_rl_scenario_flies_an_episode_start(path):
    env = HoverEnv(path, action_mode="attitude")
    obs, _ = env.reset(seed=0)
    for _ in range(20):
        obs, r, term, trunc, _ = env.step(np.zeros(4, dtype=np.float32))
        assert not (term or trunc) and env.observation_space.contains(obs) and 0.0 < r <= 1.0  # alive, within 1 m
    with pytest.raises(ValueError, match=r"action of shape \(3,\) must be \(4,\)"):
        env.step(np.zeros(3, dtype=np.float32))


def test_actions_map_to_the_trim_and_the_limits_and_back():
    env = HoverEnv()
    np.testing.assert_allclose(env.command(np.zeros(4)), env._trim)
    np.testing.assert_allclose(env.command(np.ones(4)), env._high)
    np.testing.assert_allclose(env.command(-np.ones(4)), env._low)
    a = np.array([0.3, -0.7, 0.9, -0.2], dtype=np.float32)
    np.testing.assert_allclose(env.action_for(env.command(a)), a, atol=1e-6)


def _expert(env: HoverEnv):
    """The shipped cascaded PID under the position loop, on the observation (the estimate)."""
    controller = build_controller(env.scenario)
    pc = position_params(PositionGains(bandwidth_hz=0.5), env.scenario.controller_model, env.agent_rate_hz)
    ps = new_record(POSITION_STATE)
    trajectory = env.scenario.trajectory or Trajectory("hold", point_m=tuple(env.goal))
    tr = trajectory.record
    ref = np.zeros(REF_SIZE)
    controller.reset(np.random.default_rng(0))
    u_last = env._trim.copy()
    t = [0.0]

    def act(obs):
        y = np.zeros(12)
        y[0:3] = euler_from_quat(obs[6:10].astype(float))
        y[3:6] = obs[10:13]
        p_ref, v_ref = env.reference()  # the observation is relative to the reference
        y[6:9] = p_ref - obs[0:3]
        y[9:12] = obs[3:6] + v_ref
        position_control_into(pc, ps, tr, t[0], y, u_last, ref)
        for _ in range(env.periods):  # the controller at its own rate, on the agent's measurement
            u = np.asarray(controller.update(t[0], y, ref), dtype=float)
        u_last[:] = u
        t[0] += 1.0 / env.agent_rate_hz
        return env.action_for(u)

    return act


def _score(make_policy, seed: int, cls=HoverEnv) -> tuple[float, int]:
    """The return and length of one episode of ``make_policy(env)`` on a fresh ``cls()``."""
    env = cls()
    obs, _ = env.reset(seed=seed)
    policy = make_policy(env)
    total, n = 0.0, 0
    while True:
        obs, r, term, trunc, _ = env.step(policy(obs))
        total += r
        n += 1
        if term or trunc:
            return total, n


def test_the_reward_prefers_the_expert_to_a_random_policy():
    rng = np.random.default_rng(3)
    expert_returns, random_returns = [], []
    env = HoverEnv()
    for seed in (1, 2):
        r_exp, n_exp = _score(_expert, seed)
        r_rand, _ = _score(lambda env: lambda obs: rng.uniform(-1, 1, 4).astype(np.float32), seed)
        expert_returns.append(r_exp)
        random_returns.append(r_rand)
        assert n_exp == env.max_steps  # the expert flies the whole episode
    assert min(expert_returns) > 0.5 * env.max_steps  # mostly alive and near the goal
    assert max(random_returns) < 0.0 < min(expert_returns)
    assert math.isfinite(sum(expert_returns))


def test_track_follows_the_trajectory_and_rewards_the_expert():
    from tricopter.rl.hover import TrackEnv

    env = TrackEnv()
    env.reset(seed=4)
    p0, _ = env.reference()
    for _ in range(300):
        env.step(np.zeros(4, dtype=np.float32))
    p1, v1 = env.reference()
    assert np.linalg.norm(p1 - p0) > 1.0 and np.linalg.norm(v1) == pytest.approx(1.0, rel=1e-6)  # on the circle
    r_exp, n_exp = _score(_expert, 5, TrackEnv)
    rng = np.random.default_rng(1)
    r_rand, _ = _score(lambda env: lambda o: rng.uniform(-1, 1, 4).astype(np.float32), 5, TrackEnv)
    assert n_exp == env.max_steps and r_exp > 0.5 * env.max_steps and r_rand < 0.0
    with pytest.raises(ValueError, match="trajectory"):
        TrackEnv(scenario=HoverEnv().scenario.source)


def test_a_users_reward_replaces_the_default_and_sees_its_parts():
    seen = []

    def reward_fn(obs, action, info):
        seen.append((obs.copy(), action.copy(), info["reward_parts"]))
        return 10.0 * info["reward_parts"]["distance"]

    env = HoverEnv(reward_fn=reward_fn)
    default = HoverEnv()
    env.reset(seed=2)
    default.reset(seed=2)
    a = np.array([0.1, -0.1, 0.0, 0.05], dtype=np.float32)
    obs, r, *_ = env.step(a)
    obs_d, r_d, _, _, info_d = default.step(a)
    np.testing.assert_array_equal(obs, obs_d)  # the same flight
    assert r == pytest.approx(10.0 * info_d["reward_parts"]["distance"]) and r != r_d
    assert r_d == pytest.approx(sum(info_d["reward_parts"].values()))
    np.testing.assert_array_equal(seen[0][0], obs)
    np.testing.assert_allclose(seen[0][1], a)


def test_truth_observations_are_the_true_state_and_estimates_differ_from_it():
    truth = HoverEnv(observe="truth")
    estimate = HoverEnv()
    o_t, _ = truth.reset(seed=6)
    o_e, _ = estimate.reset(seed=6)
    for _ in range(50):
        o_t, *_ = truth.step(np.zeros(4, dtype=np.float32))
        o_e, *_ = estimate.step(np.zeros(4, dtype=np.float32))
    x = truth.batch.runs[0]["x"]
    np.testing.assert_allclose(o_t[0:3], truth.goal - x[0:3], atol=1e-6)  # float32
    np.testing.assert_allclose(o_t[3:6], x[3:6], atol=1e-6)
    np.testing.assert_allclose(o_t[6:10], x[6:10] * np.sign(x[6]), atol=1e-6)
    np.testing.assert_allclose(o_t[10:13], x[10:13], atol=1e-6)
    gap = np.abs(o_e[0:6] - o_t[0:6]).max()
    assert 1e-5 < gap < 0.2  # the ESKF's estimate: close to the truth, not equal to it


def test_a_non_finite_action_terminates_with_its_reason():
    env = HoverEnv(action_mode="attitude")
    env.reset(seed=0)
    obs, r, term, trunc, info = env.step(np.array([0.0, np.nan, 0.0, 0.0], dtype=np.float32))
    assert term and not trunc and info["termination"] == "nonfinite_command"
    assert np.all(np.isfinite(obs)) and obs[17:].tolist() == [0.0, 0.0, 0.0, 0.0]  # NaN kept out of the obs
    assert info["reward_parts"]["crash"] == -100.0 and np.isfinite(r) and r < -98.0
    assert info["t_s"] == pytest.approx(0.002)  # ended in its first control period, not at the step's end
    env.reset(seed=0)  # an infinite collective: the mixer would saturate it, the step must not
    *_, term, _, info = env.step(np.array([np.inf, 0.0, 0.0, 0.0], dtype=np.float32))
    assert term and info["termination"] == "nonfinite_command"
