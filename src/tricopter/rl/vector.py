"""N tricopters as one ``gymnasium.vector.VectorEnv``: :class:`VectorHoverEnv`.

Every sub-environment is exactly a :class:`~tricopter.rl.hover.HoverEnv` (the same scenario,
settings, observation, reward and draws: sub-environment ``i`` reset with ``seed + i`` gives the
episode a single environment reset with ``seed + i`` gives), but all N are stepped in one compiled
call per block on all the usable cores (:class:`~tricopter.rl.core.VehicleBatch`).

Autoreset (``metadata["autoreset_mode"]``, Gymnasium's terms):

* ``NEXT_STEP`` (default): the step after a sub-environment ends resets it, ignoring its action
  and returning its first observation with reward 0 and neither flag set;
* ``SAME_STEP``: a sub-environment that ends is reset at once; the observation returned is its
  new episode's first, and ``info["final_obs"]`` (an object array, ``None`` where nothing ended)
  and ``info["final_info"]`` (with the masks ``info["_final_obs"]``, ``info["_final_info"]``) hold
  the last one's.

``info`` holds arrays over the sub-environments: ``reward_parts`` (a dict of arrays), ``t_s``,
``true_position_m`` (N, 3) and ``termination`` (the name, or ``""`` while going on); a reset's
info holds ``start_m``, ``run_seed``, ``redraws`` and ``factors`` (a dict of arrays) with a mask
``_<key>`` of the sub-environments reset. A step that autoresets some sub-environments carries
those keys for them too, and its ``reward_parts``, ``t_s``, ``true_position_m`` and
``termination`` of them describe their new episode (zero parts, time 0, the start); the ended
step's values are in ``final_info`` (``SameStep``) or were in the previous step's info
(``NextStep``).

Refused input is refused as by the single environment (:mod:`tricopter.rl.checks`: the same
checks, of the whole batch at once), and the environment is left as it was. The first ``reset()``
must reset every sub-environment; after a ``reward_fn`` that failed in the middle of a step the
next step is a :class:`~tricopter.rl.checks.ResetNeeded` until ``reset()``.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import ClassVar

import gymnasium as gym
import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from .checks import (
    ResetNeeded,
    needs_trajectory,
    real_array,
    reset_mask,
    reset_options,
    reward_function,
    reward_value,
    seed_list,
)
from .core import DEFAULT_SCENARIO, TERMINATIONS, TRACK_SCENARIO, EnvSettings, VehicleBatch
from .hover import observation_space
from .kernels import PART_NAMES

__all__ = ["VectorHoverEnv", "VectorTrackEnv"]

_NAMES = np.array([*TERMINATIONS, ""], dtype=object)


class VectorHoverEnv(VectorEnv):
    """See the module docstring.

    Parameters
    ----------
    num_envs : int
    scenario, randomize, reward_fn, **settings
        As :class:`~tricopter.rl.hover.HoverEnv`.
    autoreset_mode : str or gymnasium.vector.AutoresetMode
        ``"NextStep"`` (default) or ``"SameStep"``.
    workers : int, optional
        Threads (default: the usable cores; one below 64 environments).
    """

    metadata: ClassVar[dict] = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}
    _default_scenario: ClassVar[Path] = DEFAULT_SCENARIO
    _track: ClassVar[bool] = False  # the scenario must have a [trajectory]

    def __init__(
        self,
        num_envs: int = 16,
        scenario: str | Path | None = None,
        *,
        randomize=None,
        reward_fn: Callable[[np.ndarray, np.ndarray, dict], float] | None = None,
        autoreset_mode: str | AutoresetMode = AutoresetMode.NEXT_STEP,
        workers: int | None = None,
        render_mode: str | None = None,
        **settings,
    ):
        if render_mode is not None:
            raise ValueError(f"render_mode = {render_mode!r}: the vector environment does not render (use HoverEnv)")
        try:
            mode = AutoresetMode(autoreset_mode)
        except ValueError:
            raise ValueError(f"autoreset_mode = {autoreset_mode!r} must be 'NextStep' or 'SameStep'") from None
        if mode not in (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP):
            raise ValueError(f"autoreset_mode = {autoreset_mode!r} must be 'NextStep' or 'SameStep'")
        reward_fn = reward_function(reward_fn)
        s = EnvSettings.of(**settings)
        self.batch = VehicleBatch(
            self._default_scenario if scenario is None else scenario, num_envs, s, randomize, workers
        )
        if self._track:
            needs_trajectory(self.batch.scenario)
        num_envs = self.batch.n
        self.num_envs = num_envs
        self.settings = s
        self.reward_fn = reward_fn
        self.render_mode = None
        self.metadata = {**self.metadata, "autoreset_mode": mode}
        self.autoreset_mode = mode
        self.single_action_space = gym.spaces.Box(-1.0, 1.0, (4,), dtype=np.float32)
        self.single_observation_space = observation_space(self.batch)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self._rngs: list[np.random.Generator | None] = [None] * num_envs
        self._needs_reset = np.zeros(num_envs, dtype=bool)  # NEXT_STEP: ended last step
        self._in_episode = np.zeros(num_envs, dtype=bool)  # reset since built or since a failed step
        self._reset_needed: str | None = "step() before reset(): call reset() first"  # None: steppable

    # -- resets -------------------------------------------------------------------------------------
    def _reset_info(self, which: np.ndarray, infos: list[dict]) -> dict:
        n = self.num_envs
        mask = np.zeros(n, dtype=bool)
        mask[which] = True
        start = np.zeros((n, 3))
        seeds = np.zeros(n, dtype=np.int64)
        redraws = np.zeros(n, dtype=np.int64)
        factors = {u.name: np.full(n, np.nan) for u in self.batch.uncertain}
        for i, info in zip(which, infos, strict=True):
            start[i], seeds[i], redraws[i] = info["start_m"], info["run_seed"], info["redraws"]
            for name, v in info["factors"].items():
                factors[name][i] = v
        out = {"start_m": start, "run_seed": seeds, "redraws": redraws, "factors": factors}
        out.update({f"_{key}": mask for key in list(out)})
        return out

    def reset(self, *, seed: int | list[int | None] | None = None, options: dict | None = None):
        """Reset every sub-environment, or those of ``options["reset_mask"]`` (the first reset
        resets them all); ``seed``: ``None``, an integer ``s`` (sub-environment ``i`` gets
        ``s + i``) or one per sub-environment. Everything is checked before anything is reset."""
        n = self.num_envs
        seeds = seed_list(seed, n)
        options = reset_options(options, ("reset_mask",), type(self).__name__)
        mask = np.ones(n, dtype=bool) if "reset_mask" not in options else reset_mask(options["reset_mask"], n)
        left = np.flatnonzero(~mask & ~self._in_episode)
        if left.size:
            raise ValueError(
                f"options['reset_mask'] leaves sub-environments {left.tolist()} without an episode (never reset, "
                f"or their last step failed); reset them too"
            )
        which = np.flatnonzero(mask)
        for i in which:
            if seeds[i] is not None or self._rngs[i] is None:
                self._rngs[i], _ = seeding.np_random(seeds[i])
        self._in_episode[which] = False  # until their reset succeeds (it may not: see VehicleBatch.reset)
        self._reset_needed = "the last reset() failed; call reset() first"
        infos = self.batch.reset(which, self._rngs)
        self._needs_reset[which] = False
        self._in_episode[which] = True
        self._reset_needed = None
        return self.batch.obs.copy(), self._reset_info(which, infos)

    # -- steps --------------------------------------------------------------------------------------
    def _step_info(self) -> dict:
        b = self.batch
        return {
            "reward_parts": {name: b.parts[:, j].copy() for j, name in enumerate(PART_NAMES)},
            "t_s": b.t_s(),
            "true_position_m": b.runs["x"][:, 0:3].copy(),
            "termination": _NAMES[b.reason],  # reason -1 (going on) picks the last: ""
        }

    def _restarted(self, info: dict, which: np.ndarray, reset_infos: list[dict]) -> None:
        """``info`` of the sub-environments ``which`` just reset: their new episode's state (time 0,
        the start, no reward parts, no termination) and their reset's info (``start_m``, ``run_seed``,
        ``redraws``, ``factors``, with masks ``_<key>`` of the ones reset)."""
        b = self.batch
        for parts in info["reward_parts"].values():
            parts[which] = 0.0
        info["t_s"][which] = 0.0
        info["true_position_m"][which] = b.runs["x"][which, 0:3]
        info["termination"][which] = ""
        info.update(self._reset_info(which, reset_infos))

    def step(self, actions):
        """One agent step of every sub-environment (``actions``: ``(num_envs, 4)`` real numbers,
        checked as the single environment's action; see the module docstring)."""
        if self._reset_needed is not None:
            raise ResetNeeded(self._reset_needed)
        b = self.batch
        acts = real_array(actions, (self.num_envs, 4), "actions")
        restart = np.flatnonzero(self._needs_reset)  # NEXT_STEP: the ones that ended last step
        active = ~self._needs_reset
        b.step(acts, active)
        try:
            return self._finish_step(acts, restart, active)
        except Exception:  # in reward_fn or an autoreset: the step is half done, only a reset tidies it
            self._in_episode[:] = False
            self._reset_needed = (
                "the last step() failed after flying (its reward_fn or an autoreset); call reset() first"
            )
            raise

    def _finish_step(self, acts: np.ndarray, restart: np.ndarray, active: np.ndarray):
        """The rewards, flags, autoresets and infos of the step just flown."""
        b = self.batch
        info = self._step_info()
        reward = b.reward.copy()
        if self.reward_fn is not None:
            self._user_rewards(reward, acts, active, info)
        terminated = b.reason >= 0
        truncated = b.truncated.copy()
        if restart.size:
            self._restarted(info, restart, b.reset(restart, self._rngs))
            reward[restart] = 0.0
            terminated[restart] = False
            truncated[restart] = False
        done = np.flatnonzero(terminated | truncated)
        if self.autoreset_mode == AutoresetMode.SAME_STEP and done.size:
            final = np.full(self.num_envs, None, dtype=object)  # as Gymnasium's own vector envs
            for i in done:
                final[i] = b.obs[i].copy()
            mask = np.zeros(self.num_envs, dtype=bool)
            mask[done] = True
            final_info = {k: ({kk: vv.copy() for kk, vv in v.items()} if isinstance(v, dict) else v.copy())
                          for k, v in info.items()}  # fmt: skip
            final_info.update({f"_{k}": mask for k in list(final_info)})
            self._restarted(info, done, b.reset(done, self._rngs))
            info["final_obs"], info["_final_obs"] = final, mask
            info["final_info"], info["_final_info"] = final_info, mask
            self._needs_reset[:] = False
        else:
            self._needs_reset = terminated | truncated
        return b.obs.copy(), reward, terminated, truncated, info

    def _user_rewards(self, reward: np.ndarray, acts: np.ndarray, active: np.ndarray, info: dict) -> None:
        """``reward[i] = reward_fn(obs, action, info)`` of the sub-environments stepped, each checked."""
        b = self.batch
        for i in np.flatnonzero(active):
            one = {"reward_parts": {k: float(v[i]) for k, v in info["reward_parts"].items()},
                   "t_s": float(info["t_s"][i]), "true_position_m": info["true_position_m"][i].tolist(),
                   "termination": info["termination"][i] or None}  # fmt: skip
            reward[i] = reward_value(self.reward_fn(b.obs[i].copy(), np.clip(acts[i], -1, 1), one), int(i))

    def close_extras(self, **kwargs):
        self.batch.close()


class VectorTrackEnv(VectorHoverEnv):
    """N :class:`~tricopter.rl.hover.TrackEnv` (default ``scenarios/rl/track.toml``; a scenario
    without a ``[trajectory]`` is refused)."""

    _default_scenario: ClassVar[Path] = TRACK_SCENARIO
    _track: ClassVar[bool] = True
