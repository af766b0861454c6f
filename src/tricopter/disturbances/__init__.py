"""Disturbances: body wrench windows, pushes and wind, combinable."""

from .models import (
    Disturbance,
    DisturbanceSet,
    DrydenWind,
    GustWind,
    Push,
    SteadyWind,
    WrenchWindow,
    window_envelope,
)

__all__ = [
    "Disturbance",
    "DisturbanceSet",
    "DrydenWind",
    "GustWind",
    "Push",
    "SteadyWind",
    "WrenchWindow",
    "window_envelope",
]
