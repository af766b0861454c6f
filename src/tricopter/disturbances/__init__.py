"""Disturbances: body wrench windows, pushes and wind, combinable."""

from .models import (
    DisturbanceSet,
    DrydenWind,
    GustWind,
    Push,
    SteadyWind,
    WrenchWindow,
    window_envelope,
)

__all__ = [
    "DisturbanceSet",
    "DrydenWind",
    "GustWind",
    "Push",
    "SteadyWind",
    "WrenchWindow",
    "window_envelope",
]
