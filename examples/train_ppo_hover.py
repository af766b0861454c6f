"""Learn ``tricopter/Hover-v0`` with PPO (Stable-Baselines3) under domain randomisation.

Needs the optional extra: ``pip install -e '.[sb3]'`` (Stable-Baselines3 and torch). Run::

    .venv/bin/python examples/train_ppo_hover.py --timesteps 1000000 --out out/ppo_hover

N vehicles step in one compiled call (:class:`tricopter.rl.sb3.SB3VecEnv`) in the ``attitude``
action mode (collective, roll, pitch, yaw rate; the cascaded PID's angle and rate loops do the
rest) on flight sensors through the ESKF, with the vehicle's mass, inertia, thrust coefficient,
motor and servo lags and the wind drawn anew for every episode. Every ``--eval-every`` steps the
deterministic policy flies ``--eval-episodes`` held-out episodes (their own seeds, randomised the
same way); at the end the run writes

* ``model.zip`` (the policy) and ``vecnormalize.pkl`` (its observation normalisation, SB3's
  ``VecNormalize``), ``progress.json`` (wall time, steps, evaluation returns and hover
  errors over training) and ``eval.parquet`` (the final evaluation's trajectories, 100 Hz);
* ``training.png`` (evaluation return and hover error against steps) and ``hover.png`` (the final
  policy's distance to the goal over time in every evaluation episode).

The hover error is the TRUE distance to the goal averaged over the last 5 s of each 10 s episode.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

RANDOMIZE = {
    "mass": (0.9, 1.1),
    "inertia": (0.8, 1.2),
    "thrust_coeff": (0.9, 1.1),
    "motor_tau": (0.7, 1.5),
    "servo_tau": (0.7, 1.5),
    "wind": (0.5, 2.0),
}


def evaluate(model, normalize, episodes: int, seed: int, mode: str) -> tuple[dict, list[dict]]:
    """The deterministic policy on ``episodes`` single environments seeded ``seed + i``
    (``normalize``: the training's observation normalisation, frozen)."""
    from tricopter.rl.hover import HoverEnv

    returns, errors, lengths, rows = [], [], [], []
    for i in range(episodes):
        env = HoverEnv(action_mode=mode, randomize=RANDOMIZE)
        obs, _ = env.reset(seed=seed + i)
        total, step, dist = 0.0, 0, []
        while True:
            action, _ = model.predict(normalize(obs), deterministic=True)
            obs, r, term, trunc, step_info = env.step(action)
            total += r
            step += 1
            d = float(np.linalg.norm(np.asarray(step_info["true_position_m"]) - env.goal))
            dist.append(d)
            rows.append({"episode": i, "t_s": step_info["t_s"], "distance_m": d})
            if term or trunc:
                break
        returns.append(total)
        lengths.append(step)
        tail = dist[len(dist) // 2 :] if not term else dist
        errors.append(float(np.mean(tail)) if not term else float("nan"))
    summary = {
        "return_mean": float(np.mean(returns)),
        "return_min": float(np.min(returns)),
        "episodes_flown_to_the_end": int(sum(n == env.max_steps for n in lengths)),
        "hover_error_m_mean": float(np.nanmean(errors)) if np.isfinite(errors).any() else float("nan"),
        "hover_error_m_max": float(np.nanmax(errors)) if np.isfinite(errors).any() else float("nan"),
    }
    return summary, rows


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--timesteps", type=int, default=1_000_000)
    p.add_argument("--num-envs", type=int, default=32)
    p.add_argument("--mode", default="attitude", choices=("motors", "rates", "attitude"))
    p.add_argument("--eval-every", type=int, default=100_000)
    p.add_argument("--eval-episodes", type=int, default=8)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", type=Path, default=Path("out/ppo_hover"))
    args = p.parse_args(argv)
    for key in ("timesteps", "num_envs", "eval_every", "eval_episodes"):
        if getattr(args, key) < 1:
            p.error(f"--{key.replace('_', '-')} = {getattr(args, key)} must be >= 1")
    try:
        import torch
        from stable_baselines3 import PPO
        from stable_baselines3.common.callbacks import BaseCallback
        from stable_baselines3.common.vec_env import VecMonitor, VecNormalize
    except ImportError:
        print("this example needs Stable-Baselines3: pip install -e '.[sb3]'", file=sys.stderr)
        return 2
    import pandas as pd

    from tricopter.rl.sb3 import SB3VecEnv

    torch.set_num_threads(1)  # the simulation takes the other core; a small MLP gains nothing from two
    args.out.mkdir(parents=True, exist_ok=True)
    raw = SB3VecEnv(args.num_envs, action_mode=args.mode, randomize=RANDOMIZE)
    raw.seed(args.seed)
    env = VecNormalize(VecMonitor(raw), norm_obs=True, norm_reward=True, gamma=0.99)
    model = PPO(
        "MlpPolicy", env, n_steps=256, batch_size=2048, n_epochs=5, gamma=0.99, gae_lambda=0.95,
        learning_rate=3e-4, ent_coef=0.0, clip_range=0.2, policy_kwargs={"net_arch": [64, 64], "log_std_init": -1.0},
        seed=args.seed, device="cpu", verbose=0,
    )  # fmt: skip
    history: list[dict] = []
    t0 = time.perf_counter()

    class Evaluate(BaseCallback):
        def __init__(self):
            super().__init__()
            self.next_at = args.eval_every

        def _on_step(self) -> bool:
            if self.num_timesteps >= self.next_at:
                self.next_at += args.eval_every
                summary, _ = evaluate(self.model, env.normalize_obs, args.eval_episodes, 10_000, args.mode)
                summary.update(steps=self.num_timesteps, wall_s=time.perf_counter() - t0)
                history.append(summary)
                print(json.dumps(summary), flush=True)
            return True

    model.learn(total_timesteps=args.timesteps, callback=Evaluate())
    wall = time.perf_counter() - t0
    final, rows = evaluate(model, env.normalize_obs, args.eval_episodes, 10_000, args.mode)
    model.save(args.out / "model.zip")
    env.save(str(args.out / "vecnormalize.pkl"))
    pd.DataFrame(rows).to_parquet(args.out / "eval.parquet")
    result = {"timesteps": int(model.num_timesteps), "wall_s": wall, "steps_per_s": model.num_timesteps / wall,
              "num_envs": args.num_envs, "mode": args.mode, "randomize": RANDOMIZE, "final": final,
              "history": history}  # fmt: skip
    (args.out / "progress.json").write_text(json.dumps(result, indent=2))
    _figures(args.out, history, pd.DataFrame(rows), final)
    print(json.dumps({k: v for k, v in result.items() if k != "history"}, indent=2))
    return 0


def _figures(out: Path, history: list[dict], rows, final: dict) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if history:
        fig, (a, b) = plt.subplots(1, 2, figsize=(10, 3.6))
        steps = [h["steps"] / 1e6 for h in history]
        a.plot(steps, [h["return_mean"] for h in history], "o-", label="mean")
        a.plot(steps, [h["return_min"] for h in history], "s--", label="worst")
        a.axhline(1000, color="0.6", lw=0.8)
        a.set(xlabel="environment steps (millions)", ylabel="evaluation return (max 1000)", title="PPO on Hover-v0")
        a.legend()
        b.semilogy(steps, [h["hover_error_m_mean"] for h in history], "o-", label="mean")
        b.semilogy(steps, [h["hover_error_m_max"] for h in history], "s--", label="worst")
        b.set(xlabel="environment steps (millions)", ylabel="hover error, last 5 s (m)", title="true distance to goal")
        b.legend()
        fig.tight_layout()
        fig.savefig(out / "training.png", dpi=120)
        plt.close(fig)
    fig, ax = plt.subplots(figsize=(7, 3.6))
    for ep, g in rows.groupby("episode"):
        ax.plot(g["t_s"], g["distance_m"], lw=1, label=f"episode {ep}" if ep < 4 else None)
    ax.set(xlabel="t (s)", ylabel="true distance to goal (m)",
           title=f"learned policy, randomised vehicles: hover error {final['hover_error_m_mean']:.3f} m")  # fmt: skip
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "hover.png", dpi=120)
    plt.close(fig)


if __name__ == "__main__":
    raise SystemExit(main())
