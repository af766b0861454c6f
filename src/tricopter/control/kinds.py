"""How a controller kind is described to the scenario loader (no controller imports here)."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, get_type_hints

from .._schema import TableReader
from ..params import VehicleParams
from .base import Controller

__all__ = ["POSITIVE", "ControllerKind", "read_gains", "within"]

POSITIVE = {"positive": True}
"""Field metadata: the gain must be > 0 (see :func:`read_gains`)."""


def within(low: float, high: float) -> dict:
    """Field metadata: the gain (each item of a tuple) must be in ``[low, high]``, the range in which
    its design is well posed (see :func:`read_gains`)."""
    return {"range": (low, high)}


@dataclass(frozen=True)
class ControllerKind:
    """How to read and build one kind of controller.

    Attributes
    ----------
    name : str
    read : callable
        ``read(table_reader) -> config`` (records issues on the reader, returns None if invalid).
    build : callable
        ``build(config, model, rate_hz) -> Controller``.
    position_bandwidth_hz : float
        Default ``[position_control] bandwidth_hz`` in front of the kind with its default gains.
        The position loop crosses over near ``1.9 * 2 pi * bandwidth_hz``; there the kind's closed
        attitude loop must lag by well under the loop's 73 deg (its phase margin with an ideal inner
        loop).
    """

    name: str
    read: Callable[[TableReader], Any]
    build: Callable[[Any, VehicleParams, float], Controller]
    position_bandwidth_hz: float = 0.8


def read_gains(reader: TableReader, cls: type) -> Any:
    """Read a frozen gains dataclass from ``reader``: every field optional (the class default),
    unknown keys rejected. Numbers and tuples of numbers must be ``>= 0``, or ``> 0`` where the
    field's metadata says ``{"positive": True}``, or in ``[low, high]`` where it is :func:`within`."""
    hints = get_type_hints(cls)
    values: dict[str, Any] = {}
    ok = True
    for f in dataclasses.fields(cls):
        hint = hints[f.name]
        if "range" in f.metadata:
            bounds = {"ge": f.metadata["range"][0], "le": f.metadata["range"][1]}
        else:
            bounds = {"gt": 0.0} if f.metadata.get("positive") else {"ge": 0.0}
        if getattr(hint, "__origin__", None) is tuple:
            v = reader.vector(f.name, len(hint.__args__), f.default, **bounds)
        elif hint is bool:
            v = reader.boolean(f.name, f.default)
        else:
            v = reader.number(f.name, f.default, **bounds)
        ok &= v is not None
        values[f.name] = v
    reader.finish()
    return cls(**values) if ok else None
