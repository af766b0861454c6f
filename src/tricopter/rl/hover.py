"""``tricopter/Hover-v0`` and ``tricopter/Track-v0``: reach and hold a point, or follow a
trajectory, with the rotor speeds and the tail tilt.

A Gymnasium environment on the same compiled parts as every run (the truth plant, the flight
sensors, the estimator, the disturbances and wind of a scenario file; :mod:`tricopter.sim.loop`):
one agent step holds the action over ``control_rate_hz / agent_rate_hz`` control periods, each
measured (sensors and estimator on their own clocks) and flown by the loop's own period.

Action (float32, [-1, 1]^4, mode ``"motors"``): rotor speeds 1-3 and the tail tilt, 0 at the
NOMINAL model's hover trim and +-1 at the rotor's and servo's limits (piecewise linear either side
of the trim), then the plant's lags and limits.

A scenario with a ``[trajectory]`` (``Track-v0``'s default ``scenarios/rl/track.toml``: a circle)
makes the reference move: the compiled loop evaluates it every period
(:mod:`tricopter.references.trajectory`), and the episode starts near its first point; without one
the reference is the point ``[initial] position_m``.

Observation (float32, 17): the reference minus the estimated position (m, W), the estimated
velocity minus the reference's (m/s, W; the velocity itself when holding a point), the estimated
attitude as a quaternion ``[w, x, y, z]`` (body FLU to world ENU, ``w >=
0``), the estimated body rates (rad/s), and the previous action; each clipped to its finite bound
(10 m, 20 m/s, 1, 20 rad/s, 1). What the controller of a scenario would see (the estimate, with an
``[estimator]``), never the truth.

Reward per step: ``1 - |e_p| / 1 m - 0.3 tilt / 1 rad - 0.05 |a - a_prev|^2`` (alive, distance,
attitude and action-rate terms, each in ``info["reward_parts"]``), and -100 on a crash; a
``reward_fn(obs, action, info) -> float`` replaces it. ``terminated`` on ground impact, the
attitude limit, a non-finite state, or the estimate leaving 5 m of the goal; ``truncated`` at
``episode_s`` only.

Randomness: ``reset(seed=...)`` seeds the environment's ``np_random``; each episode draws its
start offset (uniform within ``start_spread_m`` of the goal) and its run's seed (sensor noise,
estimator start, turbulence) from it.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path
from typing import ClassVar

import gymnasium as gym
import numba as nb
import numpy as np

from ..dynamics.plant import Mount
from ..dynamics.trim import trim
from ..params import new_records, read_toml
from ..rotation import quat_from_euler
from ..sim.loop import GOING_ON, LOG_ROW, REASONS, fly_period, measure_period
from ..sim.run import initial_state
from ..sim.scenario import build_disturbances, scenario_from_table
from ..sim.simulator import SimConfig, pack_run, run_streams

__all__ = ["DEFAULT_SCENARIO", "OBS_SIZE", "TRACK_SCENARIO", "HoverEnv", "TrackEnv"]

DEFAULT_SCENARIO = Path(__file__).resolve().parents[3] / "scenarios" / "rl" / "hover.toml"
TRACK_SCENARIO = DEFAULT_SCENARIO.parent / "track.toml"
OBS_SIZE = 17
_BOUNDS = np.array([10.0] * 3 + [20.0] * 3 + [1.0] * 4 + [20.0] * 3 + [1.0] * 4, dtype=np.float32)
_CRASH_PENALTY = -100.0
_MAX_DISTANCE_M = 5.0


@nb.njit(cache=True, error_model="numpy")
def _fly_periods(runs, u, k0, n, sig, log, sig_log):
    """``n`` control periods of ``runs[0]`` from period ``k0`` with the command ``u`` held, each
    measured (the sensors and estimator) and flown, then the measurement at period ``k0 + n`` for
    the observation; returns the reason (-1 while going on). ``n = 0`` only measures."""
    run = runs[0]
    reason = GOING_ON
    for k in range(k0, k0 + n):
        if k > k0:  # period k0 was measured at the end of the last call (or by the reset)
            measure_period(run, k)
        for i in range(4):
            run.u[i] = u[i]
        reason, _, _ = fly_period(run, sig, k, 0, log, sig_log, 0)
        if reason != GOING_ON:
            break
    measure_period(run, k0 + n)
    return reason


class HoverEnv(gym.Env):
    """See the module docstring.

    Parameters
    ----------
    scenario : str or Path, optional
        A scenario file (vehicle, sensors, estimator, disturbances, wind, termination); default
        ``scenarios/rl/hover.toml``. Its ``[initial] position_m`` is the goal.
    agent_rate_hz : float
        A divisor of the scenario's ``control_rate_hz``.
    episode_s : float
    start_spread_m : float
        The start is drawn uniformly within this of the goal on each axis.
    reward_fn : callable, optional
        ``reward_fn(obs, action, info) -> float`` instead of the default reward.
    render_mode : str, optional
        ``"rgb_array"``: a 3-D picture of the vehicle with its tilted tail.
    """

    metadata: ClassVar[dict] = {"render_modes": ["rgb_array"], "render_fps": 25}

    def __init__(
        self,
        scenario: str | Path | None = None,
        agent_rate_hz: float = 100.0,
        episode_s: float = 10.0,
        start_spread_m: float = 0.5,
        reward_fn: Callable[[np.ndarray, np.ndarray, dict], float] | None = None,
        render_mode: str | None = None,
    ):
        path = Path(scenario) if scenario is not None else DEFAULT_SCENARIO
        self.scenario = scenario_from_table(read_toml(path), base_dir=path.parent, source=str(path))
        rate = self.scenario.sim.control_rate_hz
        ratio = rate / agent_rate_hz
        if not (agent_rate_hz > 0 and abs(ratio - round(ratio)) < 1e-9 and round(ratio) >= 1):
            raise ValueError(f"agent_rate_hz = {agent_rate_hz:g} must divide control_rate_hz = {rate:g}")
        if not episode_s > 0:
            raise ValueError(f"episode_s must be > 0, got {episode_s:g}")
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.periods = round(ratio)
        self.agent_rate_hz = float(agent_rate_hz)
        self.max_steps = round(episode_s * agent_rate_hz)
        self.start_spread_m = float(start_spread_m)
        self.reward_fn = reward_fn
        self.render_mode = render_mode
        self.goal = np.asarray(self.scenario.initial.position_m, dtype=float)
        model = self.scenario.controller_model
        op = trim(model, Mount.FREE)
        self._trim = np.array([*op.omega_radps, op.tilt_rad])
        self._low = np.array([model.rotor.speed_min_radps] * 3 + [-model.servo.tilt_max_rad])
        self._high = np.array([model.rotor.speed_max_radps] * 3 + [model.servo.tilt_max_rad])
        self.action_space = gym.spaces.Box(-1.0, 1.0, (4,), dtype=np.float32)
        self.observation_space = gym.spaces.Box(-_BOUNDS, _BOUNDS, dtype=np.float32)
        self._disturbances = build_disturbances(self.scenario.disturbance_specs)
        self._config = SimConfig(duration_s=episode_s + 1.0, dt_s=self.scenario.sim.dt_s, control_rate_hz=rate)
        self._sig = np.zeros(0)
        self._log = new_records(LOG_ROW, 1).view(np.ndarray)  # no rows are logged (stride 0)
        self._sig_log = np.zeros((1, 0))
        self._u = np.zeros(4)
        self.runs = None

    # -- the action and the observation -------------------------------------------------------
    def command(self, action: np.ndarray) -> np.ndarray:
        """The plant's command ``[w1, w2, w3, tilt]`` of an action (see the module docstring)."""
        a = np.clip(np.asarray(action, dtype=float), -1.0, 1.0)
        return np.where(a >= 0.0, self._trim + a * (self._high - self._trim), self._trim + a * (self._trim - self._low))

    def action_for(self, command: np.ndarray) -> np.ndarray:
        """The action (float32) whose :meth:`command` is ``command`` (clipped to the limits): how a
        conventional controller's output becomes an action."""
        c = np.clip(np.asarray(command, dtype=float), self._low, self._high)
        up = (c - self._trim) / np.maximum(self._high - self._trim, 1e-12)
        down = (c - self._trim) / np.maximum(self._trim - self._low, 1e-12)
        return np.clip(np.where(c >= self._trim, up, down), -1.0, 1.0).astype(np.float32)

    def reference(self) -> tuple[np.ndarray, np.ndarray]:
        """The reference position and velocity now (m, m/s, W): the trajectory's as the loop
        evaluated it for this period, or the held point."""
        if self.scenario.trajectory is None or self.runs is None:
            return self.goal, np.zeros(3)
        traj = self.runs[0]["position_state"]["traj"]
        return traj[0:3].copy(), traj[3:6].copy()

    def _observe(self) -> np.ndarray:
        y = self.runs[0]["y"]
        q = quat_from_euler(y[0:3])
        if q[0] < 0.0:
            q = -q
        p_ref, v_ref = self.reference()
        obs = np.concatenate([p_ref - y[6:9], y[9:12] - v_ref, q, y[3:6], self._prev])
        return np.clip(obs, -_BOUNDS, _BOUNDS).astype(np.float32)

    # -- the Gymnasium API ------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        rng = self.np_random
        first = self.goal if self.scenario.trajectory is None else self.scenario.trajectory.at(0.0)[0:3]
        start = first + rng.uniform(-self.start_spread_m, self.start_spread_m, 3)
        start[2] = max(start[2], self.scenario.limits.ground_z_m + 0.3)
        x0 = initial_state(self.scenario)
        x0[0:3] = start
        run_seed = int(rng.integers(0, 2**63 - 1))
        streams, _ = run_streams(np.random.default_rng(run_seed), len(self._disturbances.members))
        packed = pack_run(
            self.scenario.vehicle, self.scenario.sensors, self._disturbances, self.scenario.reference, x0,
            self._config, streams, mount=self.scenario.mount, limits=self.scenario.limits,
            estimator=self.scenario.estimator, trajectory=self.scenario.trajectory,
            position_gains=self.scenario.position_gains, nominal_model=self.scenario.controller_model,
        )  # fmt: skip
        self.runs = np.zeros(1, dtype=packed.dtype)
        self.runs[0] = packed
        self._k = 0
        self._steps = 0
        self._prev = np.zeros(4)
        _fly_periods(self.runs, self._u, 0, 0, self._sig, self._log, self._sig_log)
        info = {"start_m": start.tolist(), "run_seed": run_seed, "reference_m": first.tolist()}
        return self._observe(), info

    def step(self, action):
        if self.runs is None:
            raise RuntimeError("call reset() before step()")
        a = np.clip(np.asarray(action, dtype=float).reshape(4), -1.0, 1.0)
        self._u[:] = self.command(a)
        reason = _fly_periods(self.runs, self._u, self._k, self.periods, self._sig, self._log, self._sig_log)
        self._k += self.periods
        self._steps += 1
        run = self.runs[0]
        x = run["x"]
        y = run["y"]
        distance = float(np.linalg.norm(self.reference()[0] - y[6:9]))
        tilt = float(math.acos(max(-1.0, min(1.0, math.cos(y[0]) * math.cos(y[1])))))
        rate_pen = float(np.sum((a - self._prev) ** 2))
        parts = {"alive": 1.0, "distance": -distance, "attitude": -0.3 * tilt, "action_rate": -0.05 * rate_pen}
        terminated = reason != GOING_ON or distance > _MAX_DISTANCE_M or not np.all(np.isfinite(x))
        why = REASONS[reason] if reason != GOING_ON else ("left_volume" if distance > _MAX_DISTANCE_M else None)
        if terminated:
            parts["crash"] = _CRASH_PENALTY
        self._prev = a
        obs = self._observe()
        info = {"reward_parts": parts, "t_s": self._k / self.scenario.sim.control_rate_hz,
                "true_position_m": x[0:3].tolist(), "termination": why}  # fmt: skip
        reward = float(sum(parts.values())) if self.reward_fn is None else float(self.reward_fn(obs, a, info))
        truncated = not terminated and self._steps >= self.max_steps
        return obs, reward, bool(terminated), bool(truncated), info

    def render(self):
        if self.render_mode != "rgb_array" or self.runs is None:
            return None
        from .render import vehicle_image

        return vehicle_image(self.runs[0]["x"], self.scenario.vehicle, self.reference()[0])


class TrackEnv(HoverEnv):
    """``tricopter/Track-v0``: :class:`HoverEnv` on a scenario with a ``[trajectory]`` (default
    ``scenarios/rl/track.toml``, a circle of 1.5 m radius at 1 m/s)."""

    def __init__(self, scenario: str | Path | None = None, **kwargs):
        super().__init__(TRACK_SCENARIO if scenario is None else scenario, **kwargs)
        if self.scenario.trajectory is None:
            raise ValueError(f"{scenario}: Track-v0 needs a scenario with a [trajectory]")
