"""The vector environment and the Stable-Baselines3 adapter (skipped without the rl extra; the SB3
test also without stable-baselines3: pip install tricopter[sb3])."""

from __future__ import annotations

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium", reason="the rl extra (gymnasium) is not installed")

import tricopter  # noqa: E402,F401  (registers the environments)
from tricopter.rl.hover import HoverEnv  # noqa: E402
from tricopter.rl.vector import VectorHoverEnv  # noqa: E402

RANDOMIZE = {"mass": (0.85, 1.15), "inertia": (0.8, 1.2), "servo_tau": (0.5, 2.0), "wind": (0.5, 1.5)}
N = 6


def _actions(steps: int, n: int, scale: float) -> np.ndarray:
    return np.random.default_rng(11).uniform(-scale, scale, (steps, n, 4)).astype(np.float32)


def test_make_vec_builds_the_compiled_vector_env_and_declares_its_autoreset():
    v = gym.make_vec("tricopter/Hover-v0", num_envs=3, vectorization_mode="vector_entry_point", action_mode="rates")
    assert isinstance(v.unwrapped, VectorHoverEnv)
    assert v.metadata["autoreset_mode"] == gym.vector.AutoresetMode.NEXT_STEP
    obs, info = v.reset(seed=0)
    assert obs.shape == (3, 21) and obs.dtype == np.float32 and v.observation_space.contains(obs)
    assert info["_start_m"].all()
    same = gym.make_vec("tricopter/Track-v0", num_envs=2, vectorization_mode="sync")  # N single envs
    assert same.reset(seed=0)[0].shape == (2, 21)
    with pytest.raises(ValueError, match="autoreset_mode"):
        VectorHoverEnv(2, autoreset_mode="Disabled")


@pytest.mark.parametrize(("mode", "crash"), [("rates", (1, 0.8)), ("attitude", (0, -1.0))])
def test_the_sub_environments_are_single_environments_with_next_step_autoreset(mode, crash):
    """Sub-environment i reset with seed + i flies what a single env reset with seed + i flies,
    through terminations: the step after one ends returns the next episode's first observation
    (reward 0, no flags), as the single env's next reset() gives. Half the vehicles crash (rolled
    hard, or without thrust: terminated), and every episode lasts at most 0.8 s (truncated)."""
    steps = 200
    acts = _actions(steps, N, 0.5)
    acts[:, ::2, crash[0]] += crash[1]
    kw = {"action_mode": mode, "randomize": RANDOMIZE, "episode_s": 0.8}
    v = VectorHoverEnv(N, **kw)
    obs, info = v.reset(seed=20)
    singles = [HoverEnv(**kw) for _ in range(N)]
    s_obs = []
    for i, env in enumerate(singles):
        o, si = env.reset(seed=20 + i)
        s_obs.append(o)
        assert si["factors"] == {k: info["factors"][k][i] for k in RANDOMIZE}
    np.testing.assert_array_equal(obs, np.stack(s_obs))
    ended = np.zeros(N, dtype=bool)
    episodes = terminations = 0
    for t in range(steps):
        obs, reward, term, trunc, info = v.step(acts[t])
        for i, env in enumerate(singles):
            if ended[i]:
                o, si = env.reset()
                r, te, tr = 0.0, False, False
                # the autoreset step carries the new episode's draws and state, not the ended one's
                assert info["_factors"][i] and info["run_seed"][i] == si["run_seed"]
                assert {k: info["factors"][k][i] for k in RANDOMIZE} == si["factors"]
                assert info["t_s"][i] == 0.0 and all(p[i] == 0.0 for p in info["reward_parts"].values())
            else:
                assert "_factors" not in info or not info["_factors"][i]
                o, r, te, tr, _ = env.step(acts[t, i])
            np.testing.assert_array_equal(obs[i], o, err_msg=f"step {t} env {i}")
            assert (reward[i], term[i], trunc[i]) == (r, te, tr)
            ended[i] = te or tr
            episodes += ended[i]
            terminations += te
    assert episodes >= 2 * N and terminations >= 1


def test_same_step_autoreset_keeps_the_final_observation():
    steps = 100
    acts = _actions(steps, N, 0.5)
    acts[:, :, 1] += 0.5  # rolled hard: every vehicle crashes
    v = VectorHoverEnv(N, action_mode="rates", autoreset_mode="SameStep")
    v.reset(seed=5)
    singles = [HoverEnv(action_mode="rates") for _ in range(N)]
    for i, env in enumerate(singles):
        env.reset(seed=5 + i)
    seen = 0
    for t in range(steps):
        obs, _, term, _, info = v.step(acts[t])
        for i, env in enumerate(singles):
            o, _, te, tr, _ = env.step(acts[t, i])
            if te or tr:
                assert info["_final_obs"][i] and term[i] == te
                np.testing.assert_array_equal(info["final_obs"][i], o)
                assert info["final_info"]["termination"][i] == env_termination(te, tr, info, i)
                assert info["final_info"]["reward_parts"]["crash"][i] == (-100.0 if te else 0.0)
                o, si = env.reset()
                assert info["_run_seed"][i] and info["run_seed"][i] == si["run_seed"] and info["t_s"][i] == 0.0
                seen += 1
            else:
                assert "_final_obs" not in info or not info["_final_obs"][i]
            np.testing.assert_array_equal(obs[i], o)
    assert seen >= N


def env_termination(te: bool, tr: bool, info: dict, i: int) -> str:
    name = info["final_info"]["termination"][i]
    assert (name != "") == te  # a name on termination, none on truncation
    return name


def test_reset_mask_and_threads_change_nothing_else():
    a = VectorHoverEnv(80, action_mode="attitude", workers=1)  # >= 64: the threaded path when workers > 1
    b = VectorHoverEnv(80, action_mode="attitude", workers=2)
    acts = _actions(30, 80, 0.3)
    oa, _ = a.reset(seed=1)
    ob, _ = b.reset(seed=1)
    for t in range(30):
        oa = a.step(acts[t])[0]
        ob = b.step(acts[t])[0]
    np.testing.assert_array_equal(oa, ob)
    mask = np.zeros(80, dtype=bool)
    mask[[3, 50]] = True
    after, info = a.reset(options={"reset_mask": mask})
    assert info["_start_m"].tolist() == mask.tolist()
    np.testing.assert_array_equal(after[~mask], oa[~mask])  # the others keep flying
    assert np.abs(after[mask, 13:]).max() == 0.0  # fresh: trim command, no previous action
    with pytest.raises(ValueError, match="reset_mask"):
        a.reset(options={"reset_mask": np.zeros(80, dtype=bool)})


def test_episodes_keep_no_metrics():
    """A step's time goes to the flight, not to metrics nobody reads: the runs' metric records
    measure nothing."""
    env = VectorHoverEnv(2)
    m = env.batch.runs[0].metrics
    assert (m.n_windows, m.n_events, m.n_signals, m.position) == (0, 0, 0, 0)
    env.close()


def test_the_stable_baselines3_adapter_trains():
    pytest.importorskip("stable_baselines3", reason="stable-baselines3 is not installed (pip install tricopter[sb3])")
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecMonitor

    from tricopter.rl.sb3 import SB3VecEnv

    env = SB3VecEnv(4, action_mode="rates")
    env.seed(3)
    obs = env.reset()
    assert obs.shape == (4, 21)
    done_seen = False
    for _ in range(60):
        obs, _, dones, infos = env.step(np.random.default_rng(0).uniform(-1, 1, (4, 4)).astype(np.float32))
        for d, inf in zip(dones, infos, strict=True):
            if d:
                done_seen = True
                assert inf["terminal_observation"].shape == (21,) and inf["TimeLimit.truncated"] is False
    assert done_seen
    model = PPO("MlpPolicy", VecMonitor(env), n_steps=16, batch_size=32, n_epochs=1, seed=0, device="cpu")
    model.learn(total_timesteps=128)
    action, _ = model.predict(obs, deterministic=True)
    assert action.shape == (4, 4)
