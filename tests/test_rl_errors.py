"""A corpus of bad inputs against every public entry point of the RL environments (skipped without
the rl extra: pip install tricopter[rl]).

Each case calls one entry point (a constructor, ``gymnasium.make``, ``reset``, ``step``, ``render``,
a user's ``reward_fn``, the Stable-Baselines3 adapter) with one bad input and checks that it is
refused with a ``ValueError`` or ``TypeError`` (a subclass of one; ``ResetNeeded`` for a step out of
order) whose message names the argument, what it must be and what came. Where the call acts on an
environment, the environment is still usable afterwards and, where ``untouched``, the failed call
changed nothing: the next good step and the next unseeded reset give what they give on a twin
environment that never saw the bad call.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium", reason="the rl extra (gymnasium) is not installed")

import tricopter  # noqa: E402,F401  (registers the environments)
from tricopter.rl.core import DEFAULT_SCENARIO  # noqa: E402
from tricopter.rl.hover import HoverEnv, TrackEnv  # noqa: E402
from tricopter.rl.vector import VectorHoverEnv, VectorTrackEnv  # noqa: E402

N = 3
RESET_NEEDED = (gym.error.ResetNeeded, RuntimeError)
UNKNOWN_NAME = (AttributeError, ValueError)
SWEEP_TEXT = "[uncertain]\nmass = {low = 0.9, high = 1.1}\n"


@dataclass(frozen=True)
class Case:
    """One bad input: ``call()``, or ``call(env)`` on ``env()``, must raise every one of
    ``errors`` with each of ``needles`` in its message."""

    name: str
    call: Callable
    errors: tuple[type[BaseException], ...]
    needles: tuple[str, ...]
    env: Callable[[], object] | None = None
    untouched: bool = True  # the failed call left the environment as it was
    usable: bool = True  # after a reset, the environment takes a good step
    fresh: bool = False  # ``env()`` was never reset
    needs: str | None = None  # an optional package the case needs


# -- the environments the calls act on ---------------------------------------------------------------
def hover(**kw) -> HoverEnv:
    """A single environment in the middle of an episode."""
    env = HoverEnv(**kw)
    env.reset(seed=0)
    env.step(np.array([0.1, -0.1, 0.05, 0.0], dtype=np.float32))
    return env


def started(make: Callable, **kw):
    """``make(**kw)`` just reset."""
    env = make(**kw)
    env.reset(seed=0)
    return env


def fresh_hover(**kw) -> HoverEnv:
    return HoverEnv(**kw)


def ended_hover() -> HoverEnv:
    """A single environment whose episode ended (terminated: a non-finite action)."""
    env = HoverEnv()
    env.reset(seed=0)
    assert env.step(np.array([np.nan, 0.0, 0.0, 0.0]))[2]
    return env


def truncated_hover() -> HoverEnv:
    """A single environment whose episode reached its time limit (two steps)."""
    env = HoverEnv(episode_s=0.02)
    env.reset(seed=0)
    env.step(np.zeros(4))
    assert env.step(np.zeros(4))[3]
    return env


def vector(**kw) -> VectorHoverEnv:
    """A vector environment of N in the middle of its episodes."""
    env = VectorHoverEnv(N, **kw)
    env.reset(seed=0)
    env.step(np.full((N, 4), 0.05, dtype=np.float32))
    return env


def fresh_vector(**kw) -> VectorHoverEnv:
    return VectorHoverEnv(N, **kw)


def _sb3_class():
    from tricopter.rl.sb3 import SB3VecEnv

    return SB3VecEnv


def sb3():
    env = _sb3_class()(N)
    env.seed(0)
    env.reset()
    return env


def _sweep(tmp: Path) -> Path:
    path = tmp / "sweep.toml"
    path.write_text(SWEEP_TEXT)
    return path


def _tmp() -> Path:
    import tempfile

    return Path(tempfile.mkdtemp(prefix="tricopter-rl-errors-"))


def _returns(value):
    """A reward function that returns ``value``."""

    def reward_fn(obs, action, info):
        return value

    return reward_fn


ZEROS = np.zeros(4, dtype=np.float32)
ZEROS_N = np.zeros((N, 4), dtype=np.float32)

# -- constructors and gymnasium.make ---------------------------------------------------------------------
CONSTRUCTORS = [
    Case(
        "scenario missing",
        lambda: HoverEnv("/nonexistent/hover.toml"),
        (ValueError,),
        ("scenario", "/nonexistent/hover.toml", "cannot read"),
    ),
    Case("scenario a directory", lambda: HoverEnv(_tmp()), (ValueError,), ("scenario", "is a directory")),
    Case(
        "scenario not a scenario (a sweep file)",
        lambda: HoverEnv(_sweep(_tmp())),
        (ValueError,),
        ("scenario", "sweep.toml", "vehicle is required"),
    ),
    Case("scenario of the wrong type", lambda: HoverEnv(3), (TypeError,), ("scenario", "3", "int", "path")),
    Case(
        "vector scenario missing",
        lambda: VectorHoverEnv(2, "/nonexistent/hover.toml"),
        (ValueError,),
        ("scenario", "/nonexistent/hover.toml"),
    ),
    Case(
        "Track-v0 on a scenario without a trajectory",
        lambda: TrackEnv(scenario=DEFAULT_SCENARIO),
        (ValueError,),
        ("scenario", "hover.toml", "[trajectory]"),
    ),
    Case(
        "vector Track-v0 on a scenario without a trajectory",
        lambda: VectorTrackEnv(2, DEFAULT_SCENARIO),
        (ValueError,),
        ("scenario", "hover.toml", "[trajectory]"),
    ),
    Case(
        "agent_rate_hz not dividing the control rate",
        lambda: HoverEnv(agent_rate_hz=70.0),
        (ValueError,),
        ("agent_rate_hz = 70", "divide", "500"),
    ),
    Case(
        "agent_rate_hz above the control rate",
        lambda: HoverEnv(agent_rate_hz=1000.0),
        (ValueError,),
        ("agent_rate_hz = 1000", "500"),
    ),
    Case("agent_rate_hz a bool", lambda: HoverEnv(agent_rate_hz=True), (TypeError,), ("agent_rate_hz", "True")),
    Case(
        "agent_rate_hz a string",
        lambda: HoverEnv(agent_rate_hz="100"),
        (TypeError,),
        ("agent_rate_hz", "'100'", "number"),
    ),
    Case(
        "vector agent_rate_hz not dividing",
        lambda: VectorHoverEnv(2, agent_rate_hz=70.0),
        (ValueError,),
        ("agent_rate_hz = 70", "divide"),
    ),
    Case("episode_s zero", lambda: HoverEnv(episode_s=0.0), (ValueError,), ("episode_s = 0", "> 0")),
    Case("episode_s nan", lambda: HoverEnv(episode_s=math.nan), (ValueError,), ("episode_s = nan", "finite")),
    Case(
        "episode_s shorter than an agent step",
        lambda: HoverEnv(episode_s=0.001),
        (ValueError,),
        ("episode_s = 0.001", "agent step", "0.01"),
    ),
    Case("episode_s a string", lambda: HoverEnv(episode_s="10"), (TypeError,), ("episode_s", "'10'")),
    Case("start_spread_m a string", lambda: HoverEnv(start_spread_m="a"), (TypeError,), ("start_spread_m", "'a'")),
    Case(
        "start_spread_m negative", lambda: HoverEnv(start_spread_m=-1.0), (ValueError,), ("start_spread_m = -1", ">= 0")
    ),
    Case("max_rate_radps a number", lambda: HoverEnv(max_rate_radps=4.0), (TypeError,), ("max_rate_radps", "4.0", "3")),
    Case(
        "max_rate_radps of two",
        lambda: HoverEnv(max_rate_radps=(4.0, 4.0)),
        (ValueError,),
        ("max_rate_radps", "(4.0, 4.0)", "3"),
    ),
    Case(
        "max_rate_radps of strings",
        lambda: HoverEnv(max_rate_radps=("4", "4", "2")),
        (TypeError,),
        ("max_rate_radps", "'4'"),
    ),
    Case("w_action_rate a string", lambda: HoverEnv(w_action_rate="a"), (TypeError,), ("w_action_rate", "'a'")),
    Case("crash_penalty positive", lambda: HoverEnv(crash_penalty=5.0), (ValueError,), ("crash_penalty = 5", "<= 0")),
    Case(
        "max_angle_rad past pi/2", lambda: HoverEnv(max_angle_rad=2.0), (ValueError,), ("max_angle_rad = 2.0", "pi/2")
    ),
    Case(
        "action_mode unknown",
        lambda: HoverEnv(action_mode="thrust"),
        (ValueError,),
        ("action_mode = 'thrust'", "motors"),
    ),
    Case(
        "action_mode of the wrong type", lambda: HoverEnv(action_mode=3), (ValueError,), ("action_mode = 3", "motors")
    ),
    Case("observe unknown", lambda: HoverEnv(observe="state"), (ValueError,), ("observe = 'state'", "truth")),
    Case(
        "render_mode human",
        lambda: HoverEnv(render_mode="human"),
        (ValueError,),
        ("render_mode", "'human'", "rgb_array"),
    ),
    Case(
        "vector render_mode",
        lambda: VectorHoverEnv(2, render_mode="rgb_array"),
        (ValueError,),
        ("render_mode", "'rgb_array'"),
    ),
    Case("reward_fn not callable", lambda: HoverEnv(reward_fn=3), (TypeError,), ("reward_fn", "3", "callable")),
    Case(
        "reward_fn of two arguments",
        lambda: HoverEnv(reward_fn=lambda obs, info: 0.0),
        (TypeError,),
        ("reward_fn", "(obs, action, info)"),
    ),
    Case(
        "vector reward_fn not callable",
        lambda: VectorHoverEnv(2, reward_fn="distance"),
        (TypeError,),
        ("reward_fn", "'distance'", "callable"),
    ),
    Case("randomize a number", lambda: HoverEnv(randomize=3), (TypeError,), ("randomize", "int")),
    Case("randomize a list", lambda: HoverEnv(randomize=[("mass", (0.9, 1.1))]), (TypeError,), ("randomize", "list")),
    Case(
        "randomize an unknown factor",
        lambda: HoverEnv(randomize={"mas": (0.9, 1.1)}),
        (ValueError,),
        ("randomize", "mas", "choose from"),
    ),
    Case(
        "randomize low above high",
        lambda: HoverEnv(randomize={"mass": (1.1, 0.9)}),
        (ValueError,),
        ("randomize", "mass", "low", "high"),
    ),
    Case(
        "randomize one number",
        lambda: HoverEnv(randomize={"mass": 1.0}),
        (ValueError,),
        ("randomize.mass = 1.0", "(low, high)"),
    ),
    Case(
        "randomize a triple",
        lambda: HoverEnv(randomize={"mass": (0.9, 1.0, 1.1)}),
        (ValueError,),
        ("randomize.mass", "(0.9, 1.0, 1.1)"),
    ),
    Case(
        "randomize strings",
        lambda: HoverEnv(randomize={"mass": ("a", "b")}),
        (ValueError,),
        ("randomize", "mass.low", "'a'"),
    ),
    Case(
        "randomize nan",
        lambda: HoverEnv(randomize={"mass": (math.nan, 1.1)}),
        (ValueError,),
        ("randomize", "mass.low", "nan"),
    ),
    Case(
        "randomize a name that is not a string",
        lambda: HoverEnv(randomize={3: (0.9, 1.1)}),
        (TypeError,),
        ("randomize", "3", "name"),
    ),
    Case(
        "randomize a missing file",
        lambda: HoverEnv(randomize="/nonexistent/sweep.toml"),
        (ValueError,),
        ("randomize", "/nonexistent/sweep.toml", "cannot read"),
    ),
    Case(
        "randomize a file without [uncertain]",
        lambda: HoverEnv(randomize=DEFAULT_SCENARIO),
        (ValueError,),
        ("randomize", "hover.toml", "[uncertain]"),
    ),
    Case(
        "randomize an unknown distribution",
        lambda: HoverEnv(randomize={"mass": {"dist": "gamma", "low": 0.9, "high": 1.1}}),
        (ValueError,),
        ("randomize", "mass.dist", "'gamma'", "uniform"),
    ),
    Case(
        "randomize an unknown key",
        lambda: HoverEnv(randomize={"mass": {"low": 0.9, "high": 1.1, "foo": 1}}),
        (ValueError,),
        ("randomize", "mass.foo", "allowed"),
    ),
    Case(
        "randomize a factor that scales nothing",
        lambda: HoverEnv(randomize={"torque_disturbance": (0.5, 2.0)}),
        (ValueError,),
        ("randomize", "torque_disturbance", "scales nothing"),
    ),
    Case("an unknown setting", lambda: HoverEnv(max_speed=3.0), (TypeError,), ("max_speed", "known", "episode_s")),
    Case(
        "gymnasium.make with an unknown keyword",
        lambda: gym.make("tricopter/Hover-v0", foo=1),
        (TypeError,),
        ("foo", "known"),
    ),
    Case(
        "gymnasium.make with a bad setting",
        lambda: gym.make("tricopter/Track-v0", action_mode="thrust"),
        (ValueError,),
        ("action_mode = 'thrust'",),
    ),
    Case(
        "gymnasium.make_vec with an unknown keyword",
        lambda: gym.make_vec("tricopter/Hover-v0", 2, vectorization_mode="vector_entry_point", foo=1),
        (TypeError,),
        ("foo", "known"),
    ),
    Case("num_envs zero", lambda: VectorHoverEnv(0), (ValueError,), ("num_envs = 0", ">= 1")),
    Case("num_envs a bool", lambda: VectorHoverEnv(True), (TypeError,), ("num_envs", "True", "integer")),
    Case("num_envs a float", lambda: VectorHoverEnv(2.0), (TypeError,), ("num_envs", "2.0", "integer")),
    Case("num_envs a string", lambda: VectorHoverEnv("4"), (TypeError,), ("num_envs", "'4'", "integer")),
    Case("workers zero", lambda: VectorHoverEnv(2, workers=0), (ValueError,), ("workers = 0", ">= 1")),
    Case("workers a bool", lambda: VectorHoverEnv(2, workers=True), (TypeError,), ("workers", "True")),
    Case("workers a string", lambda: VectorHoverEnv(2, workers="2"), (TypeError,), ("workers", "'2'")),
    Case(
        "autoreset_mode Disabled",
        lambda: VectorHoverEnv(2, autoreset_mode="Disabled"),
        (ValueError,),
        ("autoreset_mode = 'Disabled'", "NextStep", "SameStep"),
    ),
    Case(
        "autoreset_mode a number",
        lambda: VectorHoverEnv(2, autoreset_mode=3),
        (ValueError,),
        ("autoreset_mode = 3", "NextStep"),
    ),
]

# -- reset ---------------------------------------------------------------------------------------------
RESETS = [
    Case("seed a string", lambda e: e.reset(seed="1"), (TypeError,), ("seed", "'1'", "integer"), hover),
    Case("seed negative", lambda e: e.reset(seed=-1), (ValueError,), ("seed = -1", ">= 0"), hover),
    Case("seed a float", lambda e: e.reset(seed=1.5), (TypeError,), ("seed", "1.5", "integer"), hover),
    Case("seed a bool", lambda e: e.reset(seed=True), (TypeError,), ("seed", "True", "integer"), hover),
    Case("seed an array", lambda e: e.reset(seed=np.array([1, 2])), (TypeError,), ("seed", "array", "integer"), hover),
    Case("options not a dict", lambda e: e.reset(options=3), (TypeError,), ("options", "3", "dict"), hover),
    Case(
        "options of an unknown key", lambda e: e.reset(options={"foo": 1}), (ValueError,), ("options", "'foo'"), hover
    ),
    Case(
        "options reset_mask on a single env",
        lambda e: e.reset(options={"reset_mask": np.ones(1, dtype=bool)}),
        (ValueError,),
        ("options", "'reset_mask'"),
        hover,
    ),
    Case("vector seed a string", lambda e: e.reset(seed="55"), (TypeError,), ("seed", "'55'"), vector),
    Case("vector seed negative", lambda e: e.reset(seed=-1), (ValueError,), ("seed = -1", ">= 0"), vector),
    Case("vector seed a float", lambda e: e.reset(seed=1.5), (TypeError,), ("seed", "1.5"), vector),
    Case("vector seed a bool", lambda e: e.reset(seed=True), (TypeError,), ("seed", "True"), vector),
    Case(
        "vector seeds of the wrong length",
        lambda e: e.reset(seed=[1, 2]),
        (ValueError,),
        ("seed", "2 seeds", f"num_envs = {N}"),
        vector,
    ),
    Case("vector seeds with a string", lambda e: e.reset(seed=[1, "a", 3]), (TypeError,), ("seed[1]", "'a'"), vector),
    Case(
        "vector seeds with a negative one",
        lambda e: e.reset(seed=[1, -2, 3]),
        (ValueError,),
        ("seed[1] = -2", ">= 0"),
        vector,
    ),
    Case("vector options not a dict", lambda e: e.reset(options=3), (TypeError,), ("options", "3", "dict"), vector),
    Case(
        "vector options of an unknown key",
        lambda e: e.reset(options={"reset_msk": np.ones(N, dtype=bool)}),
        (ValueError,),
        ("options", "'reset_msk'", "reset_mask"),
        vector,
    ),
    Case(
        "reset_mask of the wrong shape",
        lambda e: e.reset(options={"reset_mask": np.ones(2, dtype=bool)}),
        (ValueError,),
        ("reset_mask", "shape (2,)", f"({N},)"),
        vector,
    ),
    Case(
        "reset_mask of ints",
        lambda e: e.reset(options={"reset_mask": np.ones(N, dtype=int)}),
        (TypeError,),
        ("reset_mask", "int64", "bool"),
        vector,
    ),
    Case(
        "reset_mask all False",
        lambda e: e.reset(options={"reset_mask": np.zeros(N, dtype=bool)}),
        (ValueError,),
        ("reset_mask", "True"),
        vector,
    ),
    Case(
        "reset_mask before every sub-environment was reset",
        lambda e: e.reset(options={"reset_mask": np.array([True, False, False])}),
        (ValueError,),
        ("reset_mask", "never reset", "[1, 2]"),
        fresh_vector,
        fresh=True,
    ),
]

# -- step and render -----------------------------------------------------------------------------------------
BAD_ACTIONS = [  # (name, action, error, needles, needles of N of them for the vector env)
    ("a string", "abc", TypeError, ("'abc'", "<U3"), ("<U3",)),
    ("strings", ["0", "0", "0", "0"], TypeError, ("<U1",), ("<U1",)),
    ("complex", np.zeros(4, dtype=complex), TypeError, ("complex128",), ("complex128",)),
    ("objects", np.zeros(4, dtype=object), TypeError, ("object",), ("object",)),
    ("bools", np.zeros(4, dtype=bool), TypeError, ("bool",), ("bool",)),
    ("None", None, TypeError, ("None",), ("None",)),
    ("a dict", {"a0": 0.0}, TypeError, ("dict",), ("object",)),
    ("ragged", [[0.0, 0.0], [0.0]], ValueError, ("[[0.0, 0.0], [0.0]]",), ("[[[0.0, 0.0], [0.0]]",)),
]
STEPS = [
    Case("step before reset", lambda e: e.step(ZEROS), RESET_NEEDED, ("reset()",), fresh_hover, fresh=True),
    Case(
        "step after termination",
        lambda e: e.step(ZEROS),
        RESET_NEEDED,
        ("terminated", "nonfinite_command", "reset()"),
        ended_hover,
        untouched=False,
    ),
    Case(
        "step after truncation",
        lambda e: e.step(ZEROS),
        RESET_NEEDED,
        ("truncated", "reset()"),
        truncated_hover,
        untouched=False,
    ),
    *[
        Case(f"action {name}", lambda e, a=a: e.step(a), (err,), ("action", *needles), hover)
        for name, a, err, needles, _ in BAD_ACTIONS
    ],
    Case("action a scalar", lambda e: e.step(0.5), (ValueError,), ("action", "shape ()", "(4,)"), hover),
    Case("action of three", lambda e: e.step(np.zeros(3)), (ValueError,), ("action", "shape (3,)", "(4,)"), hover),
    Case(
        "action a batch of one", lambda e: e.step(np.zeros((1, 4))), (ValueError,), ("action", "(1, 4)", "(4,)"), hover
    ),
    Case("command of three", lambda e: e.command(np.zeros(3)), (ValueError,), ("action", "(3,)", "(4,)"), hover),
    Case("command of a string", lambda e: e.command("abc"), (TypeError,), ("action", "'abc'"), hover),
    Case(
        "action_for of three",
        lambda e: e.action_for([500.0, 500.0, 500.0]),
        (ValueError,),
        ("command", "(3,)", "(4,)"),
        hover,
    ),
    Case(
        "action_for complex",
        lambda e: e.action_for(np.zeros(4, dtype=complex)),
        (TypeError,),
        ("command", "complex128"),
        hover,
    ),
    Case(
        "render before reset",
        lambda e: e.render(),
        RESET_NEEDED,
        ("render", "reset()"),
        lambda: HoverEnv(render_mode="rgb_array"),
        fresh=True,
    ),
    Case("render with a mode (the old API)", lambda e: e.render("human"), (TypeError,), ("render", "given"), hover),
    Case("vector step before reset", lambda e: e.step(ZEROS_N), RESET_NEEDED, ("reset()",), fresh_vector, fresh=True),
    *[
        Case(f"vector actions {name}", lambda e, a=a: e.step([a] * N), (err,), ("actions", *needles), vector)
        for name, a, err, _, needles in BAD_ACTIONS
    ],
    Case(
        "vector actions complex array",
        lambda e: e.step(np.zeros((N, 4), dtype=np.complex64)),
        (TypeError,),
        ("actions", "complex64"),
        vector,
    ),
    Case("vector actions one string", lambda e: e.step("abc"), (TypeError,), ("actions", "'abc'"), vector),
    Case(
        "vector actions flat",
        lambda e: e.step(np.zeros(4 * N)),
        (ValueError,),
        ("actions", f"({4 * N},)", f"({N}, 4)"),
        vector,
    ),
    Case(
        "vector actions transposed",
        lambda e: e.step(np.zeros((4, N))),
        (ValueError,),
        ("actions", f"(4, {N})", f"({N}, 4)"),
        vector,
    ),
    Case("vector actions of one env", lambda e: e.step(ZEROS), (ValueError,), ("actions", "(4,)", f"({N}, 4)"), vector),
    Case(
        "gymnasium.make: step with a string",
        lambda e: e.step("abc"),
        (TypeError,),
        ("action", "'abc'"),
        lambda: _made(),
    ),
    Case(
        "gymnasium.make: reset with a string seed",
        lambda e: e.reset(seed="1"),
        (TypeError,),
        ("seed", "'1'"),
        lambda: _made(),
    ),
]


def _made():
    env = gym.make("tricopter/Hover-v0")
    env.reset(seed=0)
    return env


# -- a user's reward function -----------------------------------------------------------------------------
REWARDS = [
    Case(
        "reward_fn returns nan",
        lambda e: e.step(ZEROS),
        (ValueError,),
        ("reward_fn", "nan", "finite"),
        lambda: started(HoverEnv, reward_fn=_returns(math.nan)),
        untouched=False,
        usable=False,
    ),
    Case(
        "reward_fn returns inf",
        lambda e: e.step(ZEROS),
        (ValueError,),
        ("reward_fn", "inf", "finite"),
        lambda: started(HoverEnv, reward_fn=_returns(math.inf)),
        untouched=False,
        usable=False,
    ),
    Case(
        "reward_fn returns a string",
        lambda e: e.step(ZEROS),
        (TypeError,),
        ("reward_fn", "'1.5'", "str"),
        lambda: started(HoverEnv, reward_fn=_returns("1.5")),
        untouched=False,
        usable=False,
    ),
    Case(
        "reward_fn returns None",
        lambda e: e.step(ZEROS),
        (TypeError,),
        ("reward_fn", "None"),
        lambda: started(HoverEnv, reward_fn=_returns(None)),
        untouched=False,
        usable=False,
    ),
    Case(
        "reward_fn returns an array",
        lambda e: e.step(ZEROS),
        (TypeError,),
        ("reward_fn", "array"),
        lambda: started(HoverEnv, reward_fn=_returns(np.ones(2))),
        untouched=False,
        usable=False,
    ),
    Case(
        "vector reward_fn returns nan",
        lambda e: e.step(ZEROS_N),
        (ValueError,),
        ("reward_fn", "nan", "finite"),
        lambda: started(VectorHoverEnv, num_envs=N, reward_fn=_returns(math.nan)),
        untouched=False,
        usable=False,
    ),
    Case(
        "vector reward_fn returns a string",
        lambda e: e.step(ZEROS_N),
        (TypeError,),
        ("reward_fn", "'1'"),
        lambda: started(VectorHoverEnv, num_envs=N, reward_fn=_returns("1")),
        untouched=False,
        usable=False,
    ),
]

# -- the Stable-Baselines3 adapter ----------------------------------------------------------------------------
SB3 = "stable_baselines3"
SB3_CASES = [
    Case(
        "SB3 autoreset_mode",
        lambda: _sb3_class()(2, autoreset_mode="NextStep"),
        (TypeError,),
        ("autoreset_mode", "SameStep"),
        needs=SB3,
    ),
    Case(
        "SB3 step_async of the wrong shape",
        lambda e: e.step_async(np.zeros((2, 4))),
        (ValueError,),
        ("actions", "(2, 4)", f"({N}, 4)"),
        sb3,
        needs=SB3,
    ),
    Case(
        "SB3 step_async of strings",
        lambda e: e.step_async([["a"] * 4] * N),
        (TypeError,),
        ("actions", "<U1"),
        sb3,
        needs=SB3,
    ),
    Case("SB3 step_wait without step_async", lambda e: e.step_wait(), (RuntimeError,), ("step_async",), sb3, needs=SB3),
    Case(
        "SB3 set_attr of an unknown name",
        lambda e: e.set_attr("reward_func", None),
        UNKNOWN_NAME,
        ("set_attr", "'reward_func'", "reward_fn"),
        sb3,
        needs=SB3,
    ),
    Case(
        "SB3 set_attr on some indices",
        lambda e: e.set_attr("reward_fn", None, indices=[0]),
        (ValueError,),
        ("set_attr", "indices", "[0]"),
        sb3,
        needs=SB3,
    ),
    Case(
        "SB3 get_attr of an unknown name",
        lambda e: e.get_attr("foo"),
        UNKNOWN_NAME,
        ("get_attr", "'foo'"),
        sb3,
        needs=SB3,
    ),
    Case(
        "SB3 env_method of an unknown name",
        lambda e: e.env_method("rest"),
        UNKNOWN_NAME,
        ("env_method", "'rest'", "reset"),
        sb3,
        needs=SB3,
    ),
    Case(
        "SB3 env_method of an attribute",
        lambda e: e.env_method("num_envs"),
        (TypeError,),
        ("env_method", "'num_envs'", "not a method"),
        sb3,
        needs=SB3,
    ),
    Case(
        "SB3 reset with options",
        lambda e: (e.set_options({"foo": 1}), e.reset()),
        (ValueError,),
        ("options", "'foo'"),
        sb3,
        untouched=False,
        needs=SB3,
    ),
]

CASES = [*CONSTRUCTORS, *RESETS, *STEPS, *REWARDS, *SB3_CASES]


def _step_good(env):
    """A good step's observation (every kind of environment here)."""
    if hasattr(env, "step_async") or isinstance(env.unwrapped, VectorHoverEnv):
        return env.step(np.zeros((env.num_envs, 4), dtype=np.float32))[0]
    return env.step(ZEROS)[0]


def _reset_obs(env, seed=None):
    if hasattr(env, "step_async"):  # SB3: the seed is set before the reset
        if seed is not None:
            env.seed(seed)
        return env.reset()
    return env.reset(seed=seed)[0]


def test_the_corpus_names_are_unique():
    names = [c.name for c in CASES]
    assert len(names) == len(set(names)), sorted(n for n in names if names.count(n) > 1)


@pytest.mark.parametrize("case", CASES, ids=lambda c: c.name)
def test_bad_input_is_refused_naming_the_argument_and_what_came(case: Case):
    if case.needs:
        pytest.importorskip(case.needs, reason=f"{case.needs} is not installed")
    env = case.env() if case.env is not None else None
    with pytest.raises(BaseException) as caught:
        case.call() if env is None else case.call(env)
    exc = caught.value
    assert all(isinstance(exc, e) for e in case.errors), f"{type(exc).__mro__} is not all of {case.errors}: {exc}"
    assert isinstance(exc, (ValueError, TypeError, RuntimeError)), type(exc).__mro__
    message = str(exc)
    missing = [n for n in case.needles if n not in message]
    assert not missing, f"{missing} not in {message!r}"
    if env is None:
        return
    if case.untouched:  # the failed call changed nothing: the env goes on as a twin that never saw it
        twin = case.env()
        if not case.fresh:
            np.testing.assert_array_equal(_step_good(env), _step_good(twin))
        seed = {"seed": 5} if case.fresh else {}  # unseeded: the same draws, so np_random was untouched
        np.testing.assert_array_equal(_reset_obs(env, **seed), _reset_obs(twin, **seed))
    obs = _reset_obs(env, seed=1)  # usable again after a reset
    assert np.all(np.isfinite(obs))
    if case.usable:
        assert np.all(np.isfinite(_step_good(env)))


# -- what is accepted, and the documented behaviour kept ------------------------------------------------------
def test_every_real_array_form_of_an_action_flies_the_same_step():
    """A list, a tuple, float32, float64 and integer arrays are one action; strings are not."""
    a = [0.0, 1.0, -1.0, 0.0]
    forms = [a, tuple(a), np.array(a, dtype=np.float32), np.array(a), np.array(a, dtype=np.int64)]
    outs = []
    for form in forms:
        env = HoverEnv()
        env.reset(seed=3)
        outs.append(env.step(form)[0])
    for out in outs[1:]:
        np.testing.assert_array_equal(out, outs[0])


def test_out_of_range_actions_are_clipped_alike_by_the_single_and_the_vector_env():
    wild = np.array([[2.0, -3.0, 0.5, 1e9], [-1e300, 1.5, -0.2, 0.0], [0.3, 0.3, 0.3, 0.3]])
    clipped = np.clip(wild, -1.0, 1.0)
    seen = []

    def reward_fn(obs, action, info):
        seen.append(np.asarray(action).copy())
        return 0.0

    v = VectorHoverEnv(N, reward_fn=reward_fn)
    v.reset(seed=4)
    obs_wild, *_ = v.step(wild)
    np.testing.assert_array_equal(np.stack(seen), clipped)  # the reward sees the clipped action
    np.testing.assert_array_equal(obs_wild[:, 17:], clipped.astype(np.float32))  # and so does the observation
    for i in range(N):
        single = HoverEnv()
        single.reset(seed=4 + i)
        np.testing.assert_array_equal(single.step(wild[i])[0], obs_wild[i])
        again = HoverEnv()
        again.reset(seed=4 + i)
        np.testing.assert_array_equal(again.step(clipped[i])[0], obs_wild[i])


def test_a_non_finite_action_ends_only_its_sub_environment_in_the_vector_env():
    v = VectorHoverEnv(N)
    v.reset(seed=0)
    acts = np.zeros((N, 4))
    acts[1, 2] = np.inf
    _, reward, term, trunc, info = v.step(acts)
    assert term.tolist() == [False, True, False] and not trunc.any()
    assert info["termination"].tolist() == ["", "nonfinite_command", ""]
    assert np.isfinite(reward).all() and reward[1] < -98.0


def test_seeds_are_integers_of_any_size_and_numpy_integers_are_python_integers():
    env = HoverEnv()
    big = 2**100
    a, _ = env.reset(seed=big)
    b, _ = env.reset(seed=big)
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(env.reset(seed=np.int64(7))[0], env.reset(seed=7)[0])
    v = VectorHoverEnv(N)
    np.testing.assert_array_equal(v.reset(seed=np.array([7, 8, 9]))[0], v.reset(seed=[7, 8, 9])[0])
    np.testing.assert_array_equal(v.reset(seed=np.int64(7))[0], v.reset(seed=7)[0])
    np.testing.assert_array_equal(v.reset(seed=[7, None, 9])[0][[0, 2]], v.reset(seed=7)[0][[0, 2]])
    assert VectorHoverEnv(np.int64(2)).num_envs == 2 and type(VectorHoverEnv(np.int64(2)).num_envs) is int


def test_empty_options_are_accepted_and_gymnasiums_sync_vector_env_still_takes_a_reset_mask():
    env = HoverEnv()
    np.testing.assert_array_equal(env.reset(seed=1, options={})[0], env.reset(seed=1, options=None)[0])
    sync = gym.make_vec("tricopter/Hover-v0", num_envs=2, vectorization_mode="sync")
    first, _ = sync.reset(seed=0)
    sync.step(np.full((2, 4), 0.1, dtype=np.float32))
    after, _ = sync.reset(options={"reset_mask": np.array([True, False])})  # popped by the sync env
    np.testing.assert_array_equal(after[0, 17:], np.zeros(4))  # reset: no previous action
    assert not np.array_equal(after[1], first[1])  # the other one flew on


def test_the_vector_env_needs_a_reset_after_a_failed_reward_fn_and_then_flies_on():
    calls = []

    def flaky(obs, action, info):
        calls.append(1)
        if len(calls) == 2:
            raise KeyError("the user's bug")
        return 1.0

    v = VectorHoverEnv(N, reward_fn=flaky)
    v.reset(seed=0)
    with pytest.raises(KeyError):  # the user's own exception passes through unchanged
        v.step(ZEROS_N)
    with pytest.raises(gym.error.ResetNeeded, match="reward_fn"):
        v.step(ZEROS_N)
    with pytest.raises(ValueError, match="never reset, or their last step failed"):
        v.reset(options={"reset_mask": np.array([True, False, False])})
    v.reset()
    _, reward, *_ = v.step(ZEROS_N)
    assert reward.tolist() == [1.0] * N


def test_a_single_env_ends_its_episode_until_reset():
    env = ended_hover()
    with pytest.raises(RuntimeError, match="terminated: nonfinite_command"):  # RuntimeError, as before
        env.step(ZEROS)
    env.reset()
    assert not env.step(ZEROS)[2]


def test_sb3s_attribute_checks_on_the_vector_env():
    """The checks SB3VecEnv's get_attr, set_attr and env_method make (testable without SB3)."""
    from tricopter.rl.checks import UnknownAttributeError, attribute, every_index

    v = VectorHoverEnv(2)
    assert attribute(v, "num_envs", "get_attr") == 2
    assert attribute(v, "reset", "env_method", method=True) == v.reset
    unknown = r"set_attr: VectorHoverEnv has no attribute 'reward_func'.*reward_fn"
    with pytest.raises(UnknownAttributeError, match=unknown):
        attribute(v, "reward_func", "set_attr")
    with pytest.raises(AttributeError):  # what SB3's has_attr catches
        attribute(v, "render_modes", "get_attr")
    with pytest.raises(TypeError, match="'num_envs' of VectorHoverEnv is not a method"):
        attribute(v, "num_envs", "env_method", method=True)
    every_index(None, 2, "set_attr")
    every_index(range(2), 2, "set_attr")
    every_index([1, 0], 2, "set_attr")
    with pytest.raises(ValueError, match=r"set_attr: indices = \[0\]"):
        every_index([0], 2, "set_attr")
    with pytest.raises(ValueError, match="indices = 1"):
        every_index(1, 2, "env_method")


@pytest.mark.parametrize("make", [HoverEnv, lambda **kw: VectorHoverEnv(2, **kw)], ids=["single", "vector"])
def test_a_reset_that_fails_leaves_the_env_needing_a_reset(make):
    env = make(randomize={"mass": (900.0, 1000.0)})  # never a physical vehicle
    with pytest.raises(ValueError, match="narrow the ranges"):
        env.reset(seed=0)
    with pytest.raises(gym.error.ResetNeeded, match=r"the last reset\(\) failed"):
        env.step(np.zeros(env.action_space.shape))
