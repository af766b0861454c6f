"""``tricopter/Hover-v0`` and ``tricopter/Track-v0``: reach and hold a point, or follow a
trajectory, on the compiled plant.

A Gymnasium environment on the same compiled parts as every run (the truth plant, the flight
sensors, the estimator, the disturbances and wind of a scenario file; :mod:`tricopter.sim.loop`):
one agent step holds the action over ``control_rate_hz / agent_rate_hz`` control periods, each
measured (sensors and estimator on their own clocks), turned into a command by the action mode's
inner loops (:mod:`tricopter.rl.kernels`) and flown. The single environment is a
:class:`~tricopter.rl.core.VehicleBatch` of one; the vector environment
(:class:`tricopter.rl.vector.VectorHoverEnv`) is N of them in one compiled call.

Action (float32, [-1, 1]^4), by ``action_mode``:

* ``"motors"``: rotor speeds 1-3 and the tail tilt, 0 at the NOMINAL model's hover trim and +-1 at
  the rotor's and servo's limits (piecewise linear either side of the trim);
* ``"rates"``: collective thrust ``m g (1 + a0)`` (nominal ``m``) and body rates
  ``a[1:4] * max_rate_radps`` (default 4, 4, 2 rad/s), through the cascaded PID's rate loop;
* ``"attitude"``: collective, roll and pitch ``a * max_angle_rad`` (0.5 rad) and yaw rate
  ``a3 * max_yaw_rate_radps`` (1 rad/s), through its angle and rate loops.

Then the plant's lags and limits. A scenario with a ``[trajectory]`` (``Track-v0``'s default
``scenarios/rl/track.toml``: a circle) makes the reference move: the compiled loop evaluates it
every period (:mod:`tricopter.references.trajectory`), and the episode starts near its first
point; without one the reference is the point ``[initial] position_m``.

Observation (float32, 21), each clipped to a finite bound (non-finite values become 0):

====  ======================================================================  =========  =====
idx   value                                                                   unit       bound
====  ======================================================================  =========  =====
0-2   reference minus position (W, ENU)                                       m          10
3-5   velocity minus the reference's (W)                                      m/s        20
6-9   attitude quaternion ``[w, x, y, z]``, body FLU to world ENU, ``w >= 0``  1          1
10-12 body rates (B, FLU)                                                     rad/s      20
13-16 the last command: rotor speeds 1-3 and tilt on the ``motors`` scale     1          1
17-20 the previous action                                                     1          1
====  ======================================================================  =========  =====

Position, velocity, attitude and rates are what the scenario's controller would see (the
estimate, with an ``[estimator]``; else the sensors), never the truth, unless ``observe="truth"``.

Reward per step (the TRUE state): ``1 - tanh(|e_p| / 1 m) - 0.3 tilt / 1 rad - 0.05 |a - a_prev|^2``
(alive, distance, attitude and action-rate terms) and -100 on a crash, each in
``info["reward_parts"]`` (weights in :class:`~tricopter.rl.core.EnvSettings`); a
``reward_fn(obs, action, info) -> float`` replaces it. ``terminated`` on ground impact, the
attitude limit, a non-finite state or command, or the vehicle leaving 5 m of the reference
(``info["termination"]`` names it); ``truncated`` at ``episode_s`` only.

Refused input (:mod:`tricopter.rl.checks`): a ``TypeError`` for a value of the wrong kind, a
``ValueError`` for the wrong shape or value, each naming the argument, what it must be and what
came, and the environment left as it was; a step or render before ``reset()``, or a step after the
episode ended, is a :class:`~tricopter.rl.checks.ResetNeeded`. An action outside [-1, 1] is
clipped; a non-finite one ends the episode (``nonfinite_command``).

Randomness: ``reset(seed=...)`` seeds the environment's ``np_random``; each episode draws from it
its start (uniform within ``start_spread_m`` of the first reference point), its domain
randomisation (``randomize``: the sweeps' uncertain factors on the TRUE vehicle, sensors,
disturbances and wind, :func:`~tricopter.rl.core.read_randomize`; the values in
``info["factors"]``) and its run's seed (sensor noise, estimator start, turbulence).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import ClassVar

import gymnasium as gym
import numpy as np

from .checks import (
    ResetNeeded,
    needs_trajectory,
    real_array,
    reset_options,
    reward_function,
    reward_value,
    seed_value,
)
from .core import DEFAULT_SCENARIO, TERMINATIONS, TRACK_SCENARIO, EnvSettings, VehicleBatch
from .kernels import OBS_SIZE, PART_NAMES, motors_map_into

__all__ = ["DEFAULT_SCENARIO", "OBS_SIZE", "TRACK_SCENARIO", "HoverEnv", "TrackEnv", "observation_space"]


def observation_space(batch: VehicleBatch) -> gym.spaces.Box:
    """The observation's Box (its finite bounds)."""
    bounds = batch.agent[0]["bounds"].astype(np.float32)
    return gym.spaces.Box(-bounds, bounds, dtype=np.float32)


class HoverEnv(gym.Env):
    """See the module docstring.

    Parameters
    ----------
    scenario : str or Path, optional
        A scenario file (vehicle, sensors, estimator, disturbances, wind, termination); default
        ``scenarios/rl/hover.toml``. Its ``[initial] position_m`` is the goal.
    randomize : optional
        Domain randomisation: ``{name: (low, high)}``, a sweep-style ``[uncertain]`` table, or a
        sweep file's path (:func:`~tricopter.rl.core.read_randomize`).
    reward_fn : callable, optional
        ``reward_fn(obs, action, info) -> float`` instead of the default reward.
    render_mode : str, optional
        ``"rgb_array"``: a 3-D picture of the vehicle with its tilted tail.
    **settings
        The fields of :class:`~tricopter.rl.core.EnvSettings`: ``action_mode`` (``"motors"``,
        ``"rates"``, ``"attitude"``), ``agent_rate_hz`` (100, a divisor of the scenario's
        ``control_rate_hz``), ``episode_s`` (10), ``start_spread_m``, ``observe``
        (``"estimate"``, ``"truth"``), ``max_rate_radps``, ``max_angle_rad``,
        ``max_yaw_rate_radps``, ``max_distance_m`` and the reward's weights.
    """

    metadata: ClassVar[dict] = {"render_modes": ["rgb_array"], "render_fps": 25}
    _default_scenario: ClassVar[Path] = DEFAULT_SCENARIO
    _track: ClassVar[bool] = False  # the scenario must have a [trajectory]

    def __init__(
        self,
        scenario: str | Path | None = None,
        *,
        randomize=None,
        reward_fn: Callable[[np.ndarray, np.ndarray, dict], float] | None = None,
        render_mode: str | None = None,
        **settings,
    ):
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode = {render_mode!r} must be None or 'rgb_array'")
        reward_fn = reward_function(reward_fn)
        s = EnvSettings.of(**settings)
        self.batch = VehicleBatch(self._default_scenario if scenario is None else scenario, 1, s, randomize)
        if self._track:
            needs_trajectory(self.batch.scenario)
        self.scenario = self.batch.scenario
        self.settings = s
        self.periods = self.batch.periods
        self.agent_rate_hz = float(s.agent_rate_hz)
        self.max_steps = int(self.batch.agent[0]["max_steps"])
        self.reward_fn = reward_fn
        self.render_mode = render_mode
        self.goal = np.asarray(self.scenario.initial.position_m, dtype=float)
        ag = self.batch.agent[0]
        self._trim, self._low, self._high = ag["trim"].copy(), ag["low"].copy(), ag["high"].copy()
        self.action_space = gym.spaces.Box(-1.0, 1.0, (4,), dtype=np.float32)
        self.observation_space = observation_space(self.batch)
        self._reset_done = False
        self._reset_needed: str | None = "step() before reset(): call reset() first"  # None: steppable

    # -- the motors mode's map ------------------------------------------------------------------
    def command(self, action: np.ndarray) -> np.ndarray:
        """The plant's command ``[w1, w2, w3, tilt]`` of a ``motors`` action (see the module
        docstring; :func:`tricopter.rl.kernels.motors_map_into`, the map the steps use)."""
        out = np.empty(4)
        motors_map_into(self.batch.agent, real_array(action, (4,), "action"), False, out)
        return out

    def action_for(self, command: np.ndarray) -> np.ndarray:
        """The ``motors`` action (float32) whose :meth:`command` is ``command`` (clipped to the
        limits): how a conventional controller's output becomes an action."""
        out = np.empty(4)
        c = real_array(command, (4,), "command", "rotor speeds 1-3 (rad/s) and the tail tilt (rad)")
        motors_map_into(self.batch.agent, c, True, out)
        return out.astype(np.float32)

    def reference(self) -> tuple[np.ndarray, np.ndarray]:
        """The reference position and velocity now (m, m/s, W): the trajectory's as the loop
        evaluated it for this period, or the held point."""
        if self.scenario.trajectory is None or not self._reset_done:
            return self.goal, np.zeros(3)
        traj = self.batch.runs[0]["position_state"]["traj"]
        return traj[0:3].copy(), traj[3:6].copy()

    # -- the Gymnasium API ------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start an episode (see the module docstring): ``seed`` (``None`` or an integer >= 0)
        seeds ``np_random``; there are no ``options`` (``None`` or ``{}``; a key is refused)."""
        seed = seed_value(seed)
        reset_options(options, (), type(self).__name__)
        super().reset(seed=seed)
        self._reset_needed = "the last reset() failed; call reset() first"  # until it succeeds (it may not)
        (info,) = self.batch.reset(np.zeros(1, dtype=np.int64), [self.np_random])
        info["reference_m"] = self.batch.first_reference().tolist()
        self._reset_done = True
        self._reset_needed = None
        return self.batch.obs[0].copy(), info

    def step(self, action):
        """One agent step of ``action`` (4 real numbers; see the module docstring). After the
        episode ends (``terminated`` or ``truncated``) the next step is a
        :class:`~tricopter.rl.checks.ResetNeeded` until ``reset()``; so is the step after one whose
        ``reward_fn`` failed (that step was flown)."""
        if self._reset_needed is not None:
            raise ResetNeeded(self._reset_needed)
        a = real_array(action, (4,), "action")
        b = self.batch
        b.step(a.reshape(1, 4))
        code = int(b.reason[0])
        truncated = bool(b.truncated[0])
        obs = b.obs[0].copy()
        info = {
            "reward_parts": dict(zip(PART_NAMES, b.parts[0].tolist(), strict=True)),
            "t_s": float(b.t_s()[0]),
            "true_position_m": b.runs[0]["x"][0:3].tolist(),
            "termination": TERMINATIONS[code] if code >= 0 else None,
        }
        if code >= 0 or truncated:
            how = (
                f"terminated: {info['termination']}"
                if code >= 0
                else f"truncated: the time limit episode_s = {self.settings.episode_s:g} s"
            )
            self._reset_needed = f"step() after the episode ended ({how}, at t = {info['t_s']:g} s); call reset() first"
        if self.reward_fn is None:
            reward = float(b.reward[0])
        else:
            try:
                reward = reward_value(self.reward_fn(obs, np.clip(a, -1, 1), info))
            except Exception:
                self._reset_needed = "the last step()'s reward_fn failed (that step was flown); call reset() first"
                raise
        return obs, reward, code >= 0, truncated, info

    def render(self):
        """The ``rgb_array`` picture (``None`` without a ``render_mode``); before ``reset()`` a
        :class:`~tricopter.rl.checks.ResetNeeded`."""
        if self.render_mode != "rgb_array":
            return None
        if not self._reset_done:
            raise ResetNeeded("render() before reset(): there is no vehicle to draw yet; call reset() first")
        from .render import vehicle_image

        return vehicle_image(self.batch.runs[0]["x"], self.scenario.vehicle, self.reference()[0])

    def close(self):
        self.batch.close()


class TrackEnv(HoverEnv):
    """``tricopter/Track-v0``: :class:`HoverEnv` on a scenario with a ``[trajectory]`` (default
    ``scenarios/rl/track.toml``, a circle of 1.5 m radius at 1 m/s; one without is refused)."""

    _default_scenario: ClassVar[Path] = TRACK_SCENARIO
    _track: ClassVar[bool] = True
