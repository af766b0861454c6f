"""Stable-Baselines3's ``VecEnv`` on the vector environment: :class:`SB3VecEnv` (needs the optional
``stable-baselines3``; ``pip install tricopter[sb3]``).

SB3 resets a finished sub-environment in the same step and reads the last observation from
``infos[i]["terminal_observation"]``, with ``infos[i]["TimeLimit.truncated"]`` telling a time limit
from a termination (so that it bootstraps the value there): the adapter runs a
:class:`~tricopter.rl.vector.VectorHoverEnv` in Gymnasium's ``SAME_STEP`` mode and translates.
Wrap it in SB3's ``VecMonitor`` for episode returns in the training log.

Refused as by the vector environment (:mod:`tricopter.rl.checks`): ``step_async`` checks its
actions at once; ``step_wait`` without a ``step_async`` before it is a ``RuntimeError``; reset
options (``set_options``) are refused (and dropped), there are none; ``get_attr``, ``set_attr`` and
``env_method`` of a name the vector environment does not have are an
:class:`~tricopter.rl.checks.UnknownAttributeError` (an ``AttributeError`` and a ``ValueError``).
One object holds every sub-environment, so ``set_attr`` and ``env_method`` act on all of them at
once (``env_method`` calls the method once and returns its result for each index), and
``indices`` other than all of them are refused.
"""

from __future__ import annotations

import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

from .checks import attribute, every_index, real_array, reset_options
from .vector import VectorHoverEnv, VectorTrackEnv

__all__ = ["SB3VecEnv"]


class SB3VecEnv(VecEnv):
    """N tricopters as an SB3 ``VecEnv`` (see the module docstring).

    Parameters
    ----------
    num_envs : int
    track : bool
        ``Track-v0``'s vector environment instead of ``Hover-v0``'s.
    **kwargs
        As :class:`~tricopter.rl.vector.VectorHoverEnv` (``autoreset_mode`` is ``SameStep``).
    """

    def __init__(self, num_envs: int, track: bool = False, **kwargs):
        if "autoreset_mode" in kwargs:
            raise TypeError("autoreset_mode is SameStep for Stable-Baselines3; do not set it")
        cls = VectorTrackEnv if track else VectorHoverEnv
        self.venv = cls(num_envs, autoreset_mode="SameStep", **kwargs)
        super().__init__(self.venv.num_envs, self.venv.single_observation_space, self.venv.single_action_space)
        self._actions = None
        self._started = False

    def reset(self) -> np.ndarray:
        options, self._options = self._options, [{} for _ in range(self.num_envs)]  # used up, refused or not
        for one in options:
            reset_options(one, (), type(self).__name__)
        seeds = None if all(s is None for s in self._seeds) else self._seeds
        obs, info = self.venv.reset(seed=seeds if (seeds is not None or not self._started) else None)
        self._started = True
        self.reset_infos = [
            {"factors": {k: float(v[i]) for k, v in info["factors"].items()}, "run_seed": int(info["run_seed"][i])}
            for i in range(self.num_envs)
        ]
        self._reset_seeds()
        self._reset_options()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = real_array(actions, (self.num_envs, 4), "actions")

    def step_wait(self):
        if self._actions is None:
            raise RuntimeError("step_wait() without a step_async(actions) before it")
        actions, self._actions = self._actions, None
        obs, reward, terminated, truncated, info = self.venv.step(actions)
        dones = terminated | truncated
        infos = []
        final = info.get("final_info", info)
        for i in range(self.num_envs):
            one = {"termination": final["termination"][i] or None, "t_s": float(final["t_s"][i])}
            if dones[i]:
                one["terminal_observation"] = info["final_obs"][i]
                one["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
                self.reset_infos[i] = {
                    "factors": {k: float(v[i]) for k, v in info["factors"].items()},
                    "run_seed": int(info["run_seed"][i]),
                }
            infos.append(one)
        return obs, reward.astype(np.float32), dones, infos

    def close(self) -> None:
        self.venv.close()

    # -- the attribute and method plumbing SB3 asks of every VecEnv (one object holds them all) --
    def get_attr(self, attr_name, indices=None):
        value = attribute(self.venv, attr_name, "get_attr")
        return [value for _ in self._get_indices(indices)]

    def set_attr(self, attr_name, value, indices=None):
        every_index(indices, self.num_envs, "set_attr")
        attribute(self.venv, attr_name, "set_attr")
        setattr(self.venv, attr_name, value)

    def env_method(self, method_name, *method_args, indices=None, **method_kwargs):
        every_index(indices, self.num_envs, "env_method")
        result = attribute(self.venv, method_name, "env_method", method=True)(*method_args, **method_kwargs)
        return [result for _ in self._get_indices(indices)]

    def env_is_wrapped(self, wrapper_class, indices=None):
        return [False for _ in self._get_indices(indices)]
