"""N vehicles of one scenario as RL environments, without Gymnasium: :class:`VehicleBatch`.

The scenario is packed once (:func:`tricopter.sim.batch.template_run`); a reset copies it into an
environment's RUN record with its start, factors and seed (:func:`~tricopter.rl.kernels.reset_block`,
as a sweep's run is set up), and a step flies every environment's action in one compiled call per
block of environments, the blocks on all the cores this process may use (the kernels release the
GIL). :class:`tricopter.rl.hover.HoverEnv` is one of them, :class:`tricopter.rl.vector.VectorHoverEnv`
N of them.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
import os
from collections.abc import Mapping
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .._threads import usable_cores
from ..control.cascaded_pid import CASCADED_PID_STATE, CascadedPID, CascadedPIDGains
from ..dynamics.plant import Mount
from ..dynamics.trim import trim
from ..errors import ScenarioError, ValidationIssue
from ..params import new_record, new_records, read_toml
from ..sim.batch import Uncertain, template_run
from ..sim.batch_loop import FACTOR_CODE, SETUP_OK
from ..sim.loop import LOG_ROW, REASONS
from ..sim.online_metrics import MetricSpec
from ..sim.run import build_controller
from ..sim.scenario import Scenario, scenario_from_table
from .kernels import AGENT, LEFT_VOLUME, MODES, N_PARTS, OBS_SIZE, reset_block, step_block

__all__ = [
    "DEFAULT_SCENARIO",
    "TERMINATIONS",
    "TRACK_SCENARIO",
    "EnvSettings",
    "VehicleBatch",
    "read_randomize",
    "read_scenario",
]

DEFAULT_SCENARIO = Path(__file__).resolve().parents[3] / "scenarios" / "rl" / "hover.toml"
TRACK_SCENARIO = DEFAULT_SCENARIO.parent / "track.toml"
TERMINATIONS = (*REASONS, "left_volume")
"""The names of the termination codes (``LEFT_VOLUME`` last)."""
assert TERMINATIONS.index("left_volume") == LEFT_VOLUME
MAX_REDRAWS = 100
"""Draws of an episode's factors before a vehicle that is never physical is an error."""


@dataclass(frozen=True)
class EnvSettings:
    """What an environment adds to its scenario (validated; every error names the key, the value
    and the allowed range).

    Attributes
    ----------
    action_mode : str
        ``"motors"``, ``"rates"`` or ``"attitude"`` (:mod:`tricopter.rl.kernels`).
    agent_rate_hz : float
        A divisor of the scenario's ``control_rate_hz``.
    episode_s : float
        The time limit (``truncated``).
    start_spread_m : float
        Each episode starts uniformly within this of the first reference point, per axis.
    observe : str
        ``"estimate"`` (what the scenario's controller would see) or ``"truth"``.
    max_rate_radps : tuple of 3 float
        Body rates at ``|a| = 1`` (``rates`` mode).
    max_angle_rad, max_yaw_rate_radps : float
        Roll/pitch and yaw rate at ``|a| = 1`` (``attitude`` mode).
    max_distance_m : float
        Leaving this TRUE distance of the reference terminates.
    w_distance_per_m, w_attitude_per_rad, w_action_rate, crash_penalty : float
        The default reward: ``1 - w_d tanh(|e_p| / 1 m) - w_a tilt - w_r |a - a_prev|^2``, plus
        ``crash_penalty`` on termination.
    """

    action_mode: str = "motors"
    agent_rate_hz: float = 100.0
    episode_s: float = 10.0
    start_spread_m: float = 0.5
    observe: str = "estimate"
    max_rate_radps: tuple[float, float, float] = (4.0, 4.0, 2.0)
    max_angle_rad: float = 0.5
    max_yaw_rate_radps: float = 1.0
    max_distance_m: float = 5.0
    w_distance_per_m: float = 1.0
    w_attitude_per_rad: float = 0.3
    w_action_rate: float = 0.05
    crash_penalty: float = -100.0

    @classmethod
    def of(cls, **settings) -> EnvSettings:
        """The settings of keyword arguments (an unknown name is a TypeError listing the known)."""
        unknown = set(settings) - set(cls.__dataclass_fields__)
        if unknown:
            raise TypeError(f"unknown setting(s) {sorted(unknown)}; known: {sorted(cls.__dataclass_fields__)}")
        return cls(**settings)

    def __post_init__(self) -> None:
        def bad(key, value, allowed, error=ValueError):
            raise error(f"{key} = {value!r} must be {allowed}")

        def number(key, value, allowed, ok):
            """A real number (a bool or anything else is a TypeError) for which ``ok`` holds."""
            if not _real(value):
                bad(key, value, f"{allowed} (got a {type(value).__name__})", TypeError)
            if not (math.isfinite(value) and ok(value)):
                bad(key, value, allowed)

        if self.action_mode not in MODES:
            bad("action_mode", self.action_mode, f"one of {MODES}")
        if self.observe not in ("estimate", "truth"):
            bad("observe", self.observe, "'estimate' or 'truth'")
        for key in ("agent_rate_hz", "episode_s", "max_angle_rad", "max_yaw_rate_radps", "max_distance_m"):
            number(key, getattr(self, key), "a finite number > 0", lambda v: v > 0)
        number("start_spread_m", self.start_spread_m, "a finite number >= 0", lambda v: v >= 0)
        if not self.max_angle_rad < math.pi / 2:
            bad("max_angle_rad", self.max_angle_rad, "< pi/2")
        if round(self.episode_s * self.agent_rate_hz) < 1:
            bad(
                "episode_s",
                self.episode_s,
                f"at least one agent step (1 / agent_rate_hz = {1 / self.agent_rate_hz:g} s)",
            )
        rates = self.max_rate_radps
        if isinstance(rates, (str, bytes)) or not isinstance(rates, (tuple, list, np.ndarray)):
            bad("max_rate_radps", rates, "3 finite numbers > 0 (a tuple)", TypeError)
        if not all(map(_real, rates)):
            bad("max_rate_radps", rates, "3 finite numbers > 0 (not strings or bools)", TypeError)
        if len(rates) != 3 or not all(math.isfinite(v) and v > 0 for v in rates):
            bad("max_rate_radps", rates, "3 finite numbers > 0")
        for key in ("w_distance_per_m", "w_attitude_per_rad", "w_action_rate"):
            number(key, getattr(self, key), "a finite number >= 0", lambda v: v >= 0)
        number("crash_penalty", self.crash_penalty, "a finite number <= 0", lambda v: v <= 0)


def _real(value) -> bool:
    """A real number that is not a bool."""
    return isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))


def read_randomize(randomize, scenario: Scenario) -> tuple[Uncertain, ...]:
    """The domain randomisation of ``randomize``: ``None``; a mapping ``{name: (low, high)}``
    (uniform) or ``{name: {dist, low, high}}`` / ``{name: {dist = "normal", mean, std}}``, as a
    sweep file's ``[uncertain]``; or the path of a sweep file (its ``[uncertain]``). Names are
    :data:`tricopter.sim.batch.UNCERTAIN`; each factor multiplies the scenario's TRUE value.

    Raises
    ------
    ScenarioError
        A file that cannot be read or has no ``[uncertain]``, an unknown name or distribution, a
        number out of range, or a factor that scales nothing in the scenario (wind without a wind
        disturbance); the message starts with ``randomize``.
    TypeError
        ``randomize`` of another type, or a name that is not a string.
    ValueError
        A factor that is neither ``(low, high)`` nor a table.
    """
    from ..sweep.spec import _scales_something, uncertain_from_table

    if randomize is None:
        return ()
    source = "randomize"
    if isinstance(randomize, (str, os.PathLike)):
        source = f"randomize {randomize}"
        table = _read(Path(randomize), "randomize")
        if "uncertain" not in table:
            raise ScenarioError("has no [uncertain] table of factors to randomise", source=source)
        randomize = table["uncertain"]
    if not isinstance(randomize, Mapping):
        raise TypeError(
            f"randomize must be None, a mapping {{name: (low, high)}} or a sweep file's path, got {randomize!r} "
            f"({type(randomize).__name__})"
        )
    table = {}
    for name, spec in randomize.items():
        if not isinstance(name, str):
            raise TypeError(f"randomize: a factor's name is a string (tricopter.sim.batch.UNCERTAIN), got {name!r}")
        if isinstance(spec, Mapping):
            table[name] = dict(spec)
        elif isinstance(spec, (tuple, list)) and len(spec) == 2:
            table[name] = {"dist": "uniform", "low": spec[0], "high": spec[1]}
        else:
            raise ValueError(f"randomize.{name} = {spec!r} must be (low, high) or a table {{dist, low, high}}")
    out = uncertain_from_table(table, source=source)
    nothing = [
        ValidationIssue(f"uncertain.{u.name}", f"scales nothing in {scenario.source}")
        for u in out
        if not _scales_something(u.name, scenario)
    ]
    if nothing:
        raise ScenarioError(nothing, source=source)
    return out


def _read(path: Path, argument: str) -> dict:
    """The TOML table of ``path``; a file that cannot be read is a ScenarioError naming the
    ``argument`` it came as."""
    try:
        return read_toml(path)
    except ScenarioError as exc:
        raise ScenarioError(list(exc.issues), source=f"{argument} {exc.source}") from None


def _count(key: str, value, none_means: str = "") -> int | None:
    """An integer >= 1 (a numpy integer too; a bool, a float or a string is a TypeError), or
    ``None`` where ``none_means`` says what that is."""
    if value is None and none_means:
        return None
    allowed = f"an integer >= 1{f' (or None for {none_means})' if none_means else ''}"
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise TypeError(f"{key} = {value!r} must be {allowed}, got a {type(value).__name__}")
    if value < 1:
        raise ValueError(f"{key} = {value!r} must be {allowed}")
    return int(value)


def read_scenario(scenario: str | os.PathLike) -> Scenario:
    """The scenario of an environment's ``scenario`` argument (a file's path).

    Raises
    ------
    TypeError
        Not a path (``str`` or ``os.PathLike``).
    ScenarioError
        A file that cannot be read or is not a scenario, every problem listed; the message starts
        with ``scenario`` and the path.
    """
    if not isinstance(scenario, (str, os.PathLike)):
        raise TypeError(
            f"scenario must be a scenario file's path (str or Path), got {scenario!r} ({type(scenario).__name__})"
        )
    path = Path(scenario)
    table = _read(path, "scenario")
    try:
        return scenario_from_table(table, base_dir=path.parent, source=str(path))
    except ScenarioError as exc:
        raise ScenarioError(list(exc.issues), source=f"scenario {exc.source}") from None


def _records(dtype: np.dtype, n: int) -> np.ndarray:
    """``n`` zeroed records as a plain structured array (cheaper to pass from Python than a
    recarray), of the one record dtype object of the structure (:func:`tricopter.params.record_dtype`:
    numba types an argument of a dtype object it has seen at once)."""
    return new_records(dtype, n).view(np.ndarray)


def _agent_record(scenario: Scenario, s: EnvSettings, periods: int) -> np.record:
    model = scenario.controller_model
    op = trim(model, Mount.FREE)
    ag = new_record(AGENT)
    ag.mode = MODES.index(s.action_mode)
    ag.periods = periods
    ag.max_steps = round(s.episode_s * s.agent_rate_hz)
    ag.observe_truth = s.observe == "truth"
    ag.track = scenario.trajectory is not None
    ag.goal_W_m[:] = scenario.initial.position_m
    ag.trim[:] = [*op.omega_radps, op.tilt_rad]
    ag.low[:] = [model.rotor.speed_min_radps] * 3 + [-model.servo.tilt_max_rad]
    ag.high[:] = [model.rotor.speed_max_radps] * 3 + [model.servo.tilt_max_rad]
    ag.max_rate_radps[:] = s.max_rate_radps
    ag.max_angle_rad = s.max_angle_rad
    ag.max_yaw_rate_radps = s.max_yaw_rate_radps
    ag.bounds[:] = [10.0] * 3 + [20.0] * 3 + [1.0] * 4 + [20.0] * 3 + [1.0] * 8
    ag.w_distance_per_m = s.w_distance_per_m
    ag.w_attitude_per_rad = s.w_attitude_per_rad
    ag.w_action_rate = s.w_action_rate
    ag.crash_penalty = s.crash_penalty
    ag.max_distance_m = s.max_distance_m
    return ag


class VehicleBatch:
    """``n`` environments of one scenario, stepped together (see the module docstring).

    Parameters
    ----------
    scenario : str or Path
        A scenario file.
    n : int
    settings : EnvSettings
    randomize : optional
        See :func:`read_randomize`.
    workers : int, optional
        Threads for a step (default: the usable cores; one thread below 64 environments).
    """

    def __init__(self, scenario: str | Path, n: int, settings: EnvSettings, randomize=None, workers: int | None = None):
        n = _count("num_envs", n)
        workers = _count("workers", workers, none_means="every core")
        sc = read_scenario(scenario)
        rate = sc.sim.control_rate_hz
        ratio = rate / settings.agent_rate_hz
        if not (abs(ratio - round(ratio)) < 1e-9 and round(ratio) >= 1):
            raise ValueError(
                f"agent_rate_hz = {settings.agent_rate_hz:g} must divide control_rate_hz = {rate:g} of {sc.source}"
            )
        self.scenario = sc
        self.settings = settings
        self.n = n
        self.periods = round(ratio)
        self.uncertain = read_randomize(randomize, sc)
        self.codes = np.array([FACTOR_CODE[u.name] for u in self.uncertain], dtype=np.int64)
        duration = settings.episode_s + 2.0 / settings.agent_rate_hz
        n_ctrl = math.ceil(duration * rate)
        padded = dataclasses.replace(sc, sim=dataclasses.replace(sc.sim, duration_s=n_ctrl / rate))
        packed = template_run(padded, metric_spec=MetricSpec(windows={}))  # an episode keeps no metrics
        template = _records(packed.dtype, 1)
        template[0] = packed
        self._template = template
        self.template = template[0]
        self.agent = _records(AGENT, 1)
        self.agent[0] = _agent_record(sc, settings, self.periods)
        controller = build_controller(sc) if sc.controller_kind == "cascaded_pid" else None
        inner = (
            controller
            if isinstance(controller, CascadedPID)
            else CascadedPID(sc.controller_model, CascadedPIDGains(), rate)
        )
        self.inner_gains = inner.gains
        self.cp = _records(inner.params.dtype, 1)
        self.cp[0] = inner.params
        self.runs = _records(template.dtype, n)
        self.css = _records(CASCADED_PID_STATE, n)
        self.k = np.zeros(n, dtype=np.int64)
        self.steps = np.zeros(n, dtype=np.int64)
        self.prev = np.zeros((n, 4))
        self.obs = np.zeros((n, OBS_SIZE), dtype=np.float32)
        self.reward = np.zeros(n)
        self.parts = np.zeros((n, N_PARTS))
        self.reason = np.full(n, -1, dtype=np.int64)
        self.truncated = np.zeros(n, dtype=bool)
        self.status = np.zeros(n, dtype=np.int64)
        self._all = np.ones(n, dtype=bool)
        self.starts = np.zeros((n, 3))
        self.factors = np.ones((n, len(self.codes)))
        self.seeds = np.zeros(n, dtype=np.int64)
        self._trim_actuators = sc.initial.actuators == "trim"
        self._sig = np.zeros(0)
        self._log = _records(LOG_ROW, 1)  # nothing is logged (stride 0)
        self._sig_log = np.zeros((1, 0))
        self.workers = 1 if n < 64 else min(workers or usable_cores(), n)
        self._pool = ThreadPoolExecutor(self.workers) if self.workers > 1 else None
        bounds = [math.ceil(n * j / self.workers) for j in range(self.workers + 1)]
        self._blocks = [(bounds[j], bounds[j + 1]) for j in range(self.workers)]

    # -- episodes ---------------------------------------------------------------------------
    def first_reference(self) -> np.ndarray:
        """Where an episode's reference starts (m, W)."""
        sc = self.scenario
        return np.asarray(sc.initial.position_m if sc.trajectory is None else sc.trajectory.at(0.0)[0:3], dtype=float)

    def reset(self, which: np.ndarray, rngs) -> list[dict]:
        """Reset environments ``which`` with draws from ``rngs[i]`` (a Generator per environment): the
        start offset, the factors (in order) and the run's seed; a vehicle outside the physical
        ranges is drawn again (at most :data:`MAX_REDRAWS` times). Returns each one's info."""
        which = np.asarray(which, dtype=np.int64)
        first = self.first_reference()
        ground = self.scenario.limits.ground_z_m + 0.3
        spread = self.settings.start_spread_m
        infos: dict[int, dict] = {}
        todo = which
        for attempt in range(MAX_REDRAWS):
            for i in todo:
                rng = rngs[i]
                start = first + rng.uniform(-spread, spread, 3)
                start[2] = max(start[2], ground)
                self.starts[i] = start
                self.factors[i] = [u.draw(rng) for u in self.uncertain]
                self.seeds[i] = int(rng.integers(0, 2**63 - 1))
            reset_block(
                self.agent, self.template, self.runs, self.css, self.k, self.steps, self.prev, todo,
                self.starts, self.codes, self.factors, self.seeds, self._trim_actuators, self.status, self.obs,
            )  # fmt: skip
            for i in todo:
                infos[int(i)] = {"redraws": attempt}
            todo = todo[self.status[todo] != SETUP_OK]
            if todo.size == 0:
                break
        else:
            names = ", ".join(f"{u.name}={f:.3g}" for u, f in zip(self.uncertain, self.factors[todo[0]], strict=True))
            raise ValueError(
                f"randomize: {MAX_REDRAWS} draws in a row gave a vehicle outside the physical ranges "
                f"(the last: {names}); narrow the ranges"
            )
        self.reason[which] = -1
        self.truncated[which] = False
        out = []
        for i in which:
            info = infos[int(i)]
            info.update(
                start_m=self.starts[i].tolist(), run_seed=int(self.seeds[i]),
                factors={u.name: float(f) for u, f in zip(self.uncertain, self.factors[i], strict=True)},
            )  # fmt: skip
            out.append(info)
        return out

    def step(self, actions: np.ndarray, active: np.ndarray | None = None) -> None:
        """One agent step of every environment (``actions`` shape ``(n, 4)``), or of those where
        ``active``; the results are in ``obs``, ``reward``, ``parts``, ``reason`` and ``truncated``."""
        acts = np.ascontiguousarray(actions, dtype=float)
        if acts.size != 4 * self.n:
            raise ValueError(f"actions of shape {acts.shape} must be ({self.n}, 4) for {self.n} environment(s)")
        acts = acts.reshape(self.n, 4)
        active = self._all if active is None else np.ascontiguousarray(active, dtype=bool)

        def block(i0: int, i1: int) -> None:
            step_block(
                self.agent, self.cp, self.runs, self.css, self.k, self.steps, self.prev, acts, active, i0, i1, self.obs,
                self.reward, self.parts, self.reason, self.truncated, self._sig, self._log, self._sig_log,
            )  # fmt: skip

        if self._pool is None:
            block(0, self.n)
        else:
            list(self._pool.map(lambda b: block(*b), self._blocks))

    def t_s(self) -> np.ndarray:
        """Each environment's time in its episode (s)."""
        return self.k / self.scenario.sim.control_rate_hz

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown()
            self._pool = None
