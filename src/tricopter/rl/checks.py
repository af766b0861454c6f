"""What the Gymnasium environments refuse, checked in one place for the single environment, the
vector environment and the Stable-Baselines3 adapter.

The rule: a value of the wrong kind is a ``TypeError``, one of the right kind but the wrong shape
or value a ``ValueError``; each message names the argument, says what it must be and shows what
came (:func:`shown`). A refused call changes nothing: every check runs before the environment
does anything (no step flown, no generator reseeded). A step's checks are a type, dtype and shape
comparison of the whole batch (no Python loop over the sub-environments).

Not refused, as documented: a non-finite action entry (the step flies it, and the episode ends
with ``termination == "nonfinite_command"``) and an action outside [-1, 1] (clipped to it, in
the single and the vector environment alike, before anything sees it).

The settings, the scenario and the domain randomisation are checked where they are read,
:class:`~tricopter.rl.core.EnvSettings`, :class:`~tricopter.rl.core.VehicleBatch` and
:func:`~tricopter.rl.core.read_randomize`, under the same rule.
"""

from __future__ import annotations

import difflib
import inspect
import math
import numbers
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Any

import numpy as np
from gymnasium.error import ResetNeeded as _GymnasiumResetNeeded

__all__ = [
    "ResetNeeded",
    "UnknownAttributeError",
    "attribute",
    "every_index",
    "needs_trajectory",
    "real_array",
    "reset_mask",
    "reset_options",
    "reward_function",
    "reward_value",
    "seed_list",
    "seed_value",
    "shown",
]

_REAL_KINDS = frozenset("fiu")  # float, signed and unsigned integer dtypes
_ACTION_RANGE = "real numbers in [-1, 1]"


class ResetNeeded(_GymnasiumResetNeeded, RuntimeError):
    """A ``step()`` (or ``render()``) that needs a ``reset()`` first: before the first one, after
    the episode ended, or after a ``reward_fn`` that failed in the middle of a step.

    It is Gymnasium's own ``gymnasium.error.ResetNeeded`` (what its ``OrderEnforcing`` wrapper
    raises for ``gymnasium.make``'s environments) and a ``RuntimeError`` (what these environments
    raised before), so that either ``except`` catches it.
    """


class UnknownAttributeError(AttributeError, ValueError):
    """A name the environment has no attribute or method of (Stable-Baselines3's ``get_attr``,
    ``set_attr``, ``env_method``): an ``AttributeError``, as SB3's ``has_attr`` expects, and a
    ``ValueError`` like every other refused argument (as numpy's ``AxisError`` is both a
    ``ValueError`` and an ``IndexError``)."""


def shown(value: Any, limit: int = 80) -> str:
    """``repr(value)`` cut to ``limit`` characters, with its type's name unless it is an array
    (whose repr says it): how every message here shows what came."""
    text = repr(value)
    if len(text) > limit:
        text = text[: limit - 3] + "..."
    return text if isinstance(value, np.ndarray) else f"{text} ({type(value).__name__})"


def real_array(value: Any, shape: tuple[int, ...], name: str, meaning: str = _ACTION_RANGE) -> np.ndarray:
    """``value`` as a float64 array of ``shape`` (no copy when it is one), or the error that says
    why not.

    Parameters
    ----------
    value : array_like
        An action (``(4,)``), a batch of them (``(N, 4)``) or a command.
    shape : tuple of int
        The shape it must have.
    name : str
        The argument's name in the messages (``"action"``, ``"actions"``, ``"command"``).
    meaning : str
        What its entries are, for the messages.

    Returns
    -------
    numpy.ndarray of float64, shape ``shape``

    Raises
    ------
    TypeError
        Not real numbers: strings, bools, complex numbers, objects (``None``, a dict, numbers in
        an object array), so nothing is converted behind the caller's back.
    ValueError
        Another shape, or nested lists of unequal lengths.
    """
    array = value
    if type(array) is not np.ndarray:
        try:
            array = np.asarray(value)
        except (ValueError, TypeError) as exc:  # ragged nesting
            raise ValueError(
                f"{name} must be an array of shape {shape} of {meaning}, got {shown(value)}: {exc}"
            ) from None
    if array.dtype.kind not in _REAL_KINDS:
        raise TypeError(
            f"{name} must be a float or integer array of shape {shape} ({meaning}), got dtype {array.dtype}: "
            f"{shown(value)}"
        )
    if array.shape != shape:
        raise ValueError(f"{name} of shape {array.shape} must be {shape} ({meaning}), got {shown(value)}")
    return array.astype(np.float64, copy=False)


def seed_value(seed: Any, name: str = "seed") -> int | None:
    """``seed`` as Gymnasium's seeding takes it: ``None`` or a Python ``int >= 0`` (any size; a
    numpy integer is converted). A bool, a float, a string or an array is a ``TypeError``, a
    negative integer a ``ValueError``."""
    if seed is None:
        return None
    if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)):
        raise TypeError(f"{name} must be None or an integer >= 0, got {shown(seed)}")
    if seed < 0:
        raise ValueError(f"{name} = {seed} must be an integer >= 0 (or None)")
    return int(seed)


def seed_list(seed: Any, n: int) -> list[int | None]:
    """The seeds of ``n`` sub-environments: from ``None`` (each keeps its generator, or gets a
    random one), an integer ``s`` (sub-environment ``i`` gets ``s + i``) or a sequence of ``n``,
    each ``None`` or an integer (:func:`seed_value`; the error names the index)."""
    if seed is None:
        return [None] * n
    if isinstance(seed, (int, np.integer)) and not isinstance(seed, (bool, np.bool_)):
        first = seed_value(seed)
        return [first + i for i in range(n)]
    if isinstance(seed, (str, bytes)) or not isinstance(seed, (Sequence, np.ndarray)):
        raise TypeError(
            f"seed must be None, an integer >= 0 (sub-environment i gets seed + i) or a sequence of "
            f"num_envs = {n} (each None or an integer >= 0), got {shown(seed)}"
        )
    seeds = list(seed)
    if len(seeds) != n:
        raise ValueError(f"seed: {len(seeds)} seeds given for num_envs = {n}")
    return [seed_value(s, f"seed[{i}]") for i, s in enumerate(seeds)]


def reset_options(options: Any, known: Iterable[str], owner: str) -> dict:
    """``reset``'s ``options``: ``None`` or a mapping of only the ``known`` keys (an unknown key
    is refused, never ignored); a copy."""
    if options is None:
        return {}
    if not isinstance(options, Mapping):
        raise TypeError(f"options must be a dict (or None), got {shown(options)}")
    known = tuple(known)
    unknown = [key for key in options if key not in known]
    if unknown:
        takes = f"{owner} takes only {list(known)}" if known else f"{owner} takes no reset options"
        raise ValueError(f"options: unknown key(s) {unknown!r}; {takes}")
    return dict(options)


def reset_mask(value: Any, n: int) -> np.ndarray:
    """``options["reset_mask"]``: a bool array of shape ``(n,)`` with at least one True."""
    mask = value
    if type(mask) is not np.ndarray:
        try:
            mask = np.asarray(value)
        except (ValueError, TypeError) as exc:
            raise ValueError(
                f"options['reset_mask'] must be a bool array of shape ({n},), got {shown(value)}: {exc}"
            ) from None
    if mask.dtype != np.bool_:
        raise TypeError(
            f"options['reset_mask'] must be a bool array of shape ({n},), got dtype {mask.dtype}: {shown(value)}"
        )
    if mask.shape != (n,):
        raise ValueError(f"options['reset_mask'] of shape {mask.shape} must be ({n},) (one bool per sub-environment)")
    if not mask.any():
        raise ValueError("options['reset_mask'] must have at least one True (a sub-environment to reset), got none")
    return mask


def reward_function(reward_fn: Any) -> Callable | None:
    """``reward_fn``: ``None`` or a callable that takes ``(obs, action, info)``."""
    if reward_fn is None:
        return None
    if not callable(reward_fn):
        raise TypeError(
            f"reward_fn must be None or a callable reward_fn(obs, action, info) -> float, got {shown(reward_fn)}"
        )
    try:
        signature = inspect.signature(reward_fn)
    except (TypeError, ValueError):  # no signature to read (some builtins): its first call tells
        return reward_fn
    try:
        signature.bind(None, None, None)
    except TypeError as exc:
        raise TypeError(
            f"reward_fn{signature} must take three positional arguments (obs, action, info): {exc}"
        ) from None
    return reward_fn


def reward_value(value: Any, index: int | None = None) -> float:
    """What a ``reward_fn`` returned, as a float: a finite real number (a numpy scalar or a 0-d
    array too); anything else (a bool, a string, ``None``, an array) is a ``TypeError``, a
    non-finite number a ``ValueError``. ``index``: the sub-environment's, for the message."""
    if isinstance(value, np.ndarray) and value.ndim == 0:
        value = value[()]
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        raise TypeError(f"reward_fn{_of(index)} must return a real number, got {shown(value)}")
    reward = float(value)
    if not math.isfinite(reward):
        raise ValueError(f"reward_fn{_of(index)} returned {reward}; a reward must be a finite real number")
    return reward


def _of(index: int | None) -> str:
    return "" if index is None else f" (sub-environment {index})"


def needs_trajectory(scenario) -> None:
    """``Track-v0``'s scenario must have a ``[trajectory]``."""
    if scenario.trajectory is None:
        raise ValueError(
            f"scenario {scenario.source} has no [trajectory]: Track-v0 follows one (Hover-v0 holds a point)"
        )


def attribute(obj: Any, name: Any, call: str, method: bool = False) -> Any:
    """``getattr(obj, name)`` for SB3's ``get_attr``, ``set_attr`` and ``env_method`` (``call``):
    an unknown name is an :class:`UnknownAttributeError` naming the close ones; with ``method``,
    something that is not callable is a ``TypeError``."""
    if not isinstance(name, str):
        raise TypeError(f"{call}: the name must be a string, got {shown(name)}")
    try:
        value = getattr(obj, name)
    except AttributeError:
        public = [n for n in dir(obj) if not n.startswith("_")]
        close = difflib.get_close_matches(name, public, n=3)
        hint = f"did you mean {' or '.join(map(repr, close))}?" if close else f"it has {', '.join(public)}"
        raise UnknownAttributeError(f"{call}: {type(obj).__name__} has no attribute {name!r}; {hint}") from None
    if method and not callable(value):
        raise TypeError(
            f"{call}: {name!r} of {type(obj).__name__} is not a method (it is {shown(value)}); read it with get_attr"
        )
    return value


def every_index(indices: Any, n: int, call: str) -> None:
    """SB3's ``indices`` of a call that can only act on all ``n`` sub-environments at once (they
    share one object): ``None`` or every index."""
    if indices is None:
        return
    chosen = [indices] if isinstance(indices, (int, np.integer)) else list(indices)
    if sorted(int(i) for i in chosen) != list(range(n)):
        raise ValueError(
            f"{call}: indices = {shown(indices)}: the {n} sub-environments share one object, so {call} "
            f"acts on all of them at once (indices=None)"
        )
