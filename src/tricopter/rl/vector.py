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
        s = EnvSettings.of(**settings)
        self.batch = VehicleBatch(self._default() if scenario is None else scenario, num_envs, s, randomize, workers)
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
        self._needs_reset = np.zeros(num_envs, dtype=bool)
        self._was_reset = False

    @staticmethod
    def _default() -> Path:
        return DEFAULT_SCENARIO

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
        n = self.num_envs
        if seed is None:
            seeds = [None] * n
        elif isinstance(seed, (int, np.integer)):
            seeds = [int(seed) + i for i in range(n)]
        else:
            seeds = list(seed)
            if len(seeds) != n:
                raise ValueError(f"seed: {len(seeds)} seeds given for num_envs = {n}")
        mask = np.ones(n, dtype=bool)
        if options is not None and "reset_mask" in options:
            mask = np.asarray(options["reset_mask"])
            if mask.shape != (n,) or mask.dtype != np.bool_ or not mask.any():
                raise ValueError(
                    f"options['reset_mask'] must be a bool array of shape ({n},) with a True, got {mask!r}"
                )
        which = np.flatnonzero(mask)
        for i in which:
            if seeds[i] is not None or self._rngs[i] is None:
                self._rngs[i], _ = seeding.np_random(seeds[i])
        infos = self.batch.reset(which, self._rngs)
        self._needs_reset[which] = False
        self._was_reset = True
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
        if not self._was_reset:
            raise RuntimeError("call reset() before step()")
        b = self.batch
        acts = np.asarray(actions, dtype=float)
        if acts.shape != (self.num_envs, 4):
            raise ValueError(f"actions of shape {acts.shape} must be ({self.num_envs}, 4)")
        restart = np.flatnonzero(self._needs_reset)  # NEXT_STEP: the ones that ended last step
        active = ~self._needs_reset
        b.step(acts, active)
        info = self._step_info()
        reward = b.reward.copy()
        if self.reward_fn is not None:
            for i in np.flatnonzero(active):
                one = {"reward_parts": {k: float(v[i]) for k, v in info["reward_parts"].items()},
                       "t_s": float(info["t_s"][i]), "true_position_m": info["true_position_m"][i].tolist(),
                       "termination": info["termination"][i] or None}  # fmt: skip
                reward[i] = float(self.reward_fn(b.obs[i].copy(), np.clip(acts[i], -1, 1), one))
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

    def close_extras(self, **kwargs):
        self.batch.close()


class VectorTrackEnv(VectorHoverEnv):
    """N :class:`~tricopter.rl.hover.TrackEnv` (default ``scenarios/rl/track.toml``)."""

    @staticmethod
    def _default() -> Path:
        return TRACK_SCENARIO
