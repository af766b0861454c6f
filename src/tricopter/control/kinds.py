"""How a controller kind is described to the scenario loader (no controller imports here)."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, get_type_hints

from .._schema import TableReader
from ..params import VehicleParams
from .base import Controller

__all__ = ["DESIGNS", "POSITIVE", "ControllerKind", "Tunable", "one_of", "read_gains", "within"]

DESIGNS: tuple[str, ...] = ("paper", "free_flight")
"""The designs a scenario can ask a kind for (``[controller] design``): its published one, for the
test bed it was published on, and one for free flight, made from the model for a position loop in
front of it. A kind with one design flies it for both."""

POSITIVE = {"positive": True}
"""Field metadata: the gain must be > 0 (see :func:`read_gains`)."""


def within(low: float, high: float) -> dict:
    """Field metadata: the gain (each item of a tuple) must be in ``[low, high]``, the range in which
    its design is well posed (see :func:`read_gains`)."""
    return {"range": (low, high)}


@dataclass(frozen=True)
class Tunable:
    """A gain the tuner (``tricopter tune``) may move, declared by its kind beside its gains.

    Attributes
    ----------
    name : str
        The tuner's name for it (a column of the study's history), e.g. ``"roll_pitch_pair"``.
    key : tuple of str
        Its key path in the scenario's ``[controller]`` table, e.g. ``("gains", "pair_radps")``.
    indices : tuple of int
        For a per-channel key, the elements it sets (``(0, 1)``: roll and pitch together); empty
        for a scalar key.
    low, high : float
        Its range (inclusive).
    log : bool
        Searched on a log scale.
    relative : bool
        The value searched is a factor on the design's own value of each element it sets (so that
        a declaration suits any vehicle and ties channels of different size), not the gain itself.
    """

    name: str
    key: tuple[str, ...]
    indices: tuple[int, ...]
    low: float
    high: float
    log: bool = True
    relative: bool = True


@dataclass(frozen=True)
class ControllerKind:
    """How to read and build one kind of controller.

    Attributes
    ----------
    name : str
    read : callable
        ``read(table_reader) -> config`` (records issues on the reader, returns None if invalid);
        a kind with a free-flight design is also called as ``read(table_reader, defaults)`` with
        that design's default configuration.
    build : callable
        ``build(config, model, rate_hz) -> Controller``.
    position_bandwidth_hz : float
        Default ``[position_control] bandwidth_hz`` in front of the kind with its default gains.
        The position loop crosses over near ``1.9 * 2 pi * bandwidth_hz``; there the kind's closed
        attitude loop must lag by well under the loop's 73 deg (its phase margin with an ideal inner
        loop).
    free_flight : object, optional
        The default configuration of the kind's free-flight design (None: the kind has one design).
    free_flight_position_bandwidth_hz : float, optional
        ``position_bandwidth_hz`` in front of the free-flight design.
    tunables : tuple of Tunable
        What ``tricopter tune`` may move, by design name (``{"paper": (...), "free_flight": (...)}``;
        a design missing from it has none).
    """

    name: str
    read: Callable[..., Any]
    build: Callable[[Any, VehicleParams, float], Controller]
    position_bandwidth_hz: float = 0.8
    free_flight: Any = None
    free_flight_position_bandwidth_hz: float | None = None
    tunables: dict[str, tuple[Tunable, ...]] = field(default_factory=dict)

    def read_config(self, reader: TableReader, design: str) -> Any:
        """The configuration of ``design`` (one of :data:`DESIGNS`), its defaults replaced by what
        the scenario's ``[controller]`` table gives (issues recorded on ``reader``)."""
        if design == "free_flight" and self.free_flight is not None:
            return self.read(reader, self.free_flight)
        return self.read(reader)

    def position_bandwidth(self, design: str) -> float:
        """The default position-loop bandwidth (Hz) in front of ``design``."""
        if design == "free_flight" and self.free_flight_position_bandwidth_hz is not None:
            return self.free_flight_position_bandwidth_hz
        return self.position_bandwidth_hz


def one_of(*choices: str) -> dict:
    """Field metadata: a text gain (a method's name) must be one of ``choices`` (see :func:`read_gains`)."""
    return {"choices": choices}


def read_gains(reader: TableReader, cls: type, defaults: Any = None) -> Any:
    """Read a frozen gains dataclass from ``reader``: every field optional (its value in
    ``defaults``, else the class default), unknown keys rejected. Numbers and tuples of numbers must
    be ``>= 0``, or ``> 0`` where the field's metadata says ``{"positive": True}``, or in ``[low,
    high]`` where it is :func:`within`; text must be one of the field's :func:`one_of` choices."""
    hints = get_type_hints(cls)
    values: dict[str, Any] = {}
    ok = True
    for f in dataclasses.fields(cls):
        hint = hints[f.name]
        default = f.default if defaults is None else getattr(defaults, f.name)
        if "range" in f.metadata:
            bounds = {"ge": f.metadata["range"][0], "le": f.metadata["range"][1]}
        else:
            bounds = {"gt": 0.0} if f.metadata.get("positive") else {"ge": 0.0}
        if getattr(hint, "__origin__", None) is tuple:
            v = reader.vector(f.name, len(hint.__args__), default, **bounds)
        elif hint is bool:
            v = reader.boolean(f.name, default)
        elif hint is str:
            v = reader.string(f.name, default, choices=f.metadata["choices"])
        else:
            v = reader.number(f.name, default, **bounds)
        ok &= v is not None
        values[f.name] = v
    reader.finish()
    return cls(**values) if ok else None
