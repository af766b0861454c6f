"""tricopter: modelling, simulation and control of tilt-rotor tricopter UAVs."""

from . import _cache  # noqa: F401  (first: compiled functions find their cache directory)
from ._version import __version__
from .rl.registration import install as _install_envs

_install_envs()  # tricopter/Hover-v0 for Gymnasium, once it is imported (it is not imported here)

_EXPORTS = {
    "ParameterError": "errors",
    "ScenarioError": "errors",
    "TricopterError": "errors",
    "VehicleParams": "params",
    "load_vehicle": "params",
}
"""Loaded on first use, so that ``import tricopter`` (and the command's start) stays light."""


def __getattr__(name: str):
    if name in _EXPORTS:
        import importlib

        value = getattr(importlib.import_module(f".{_EXPORTS[name]}", __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'tricopter' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted([*globals(), *_EXPORTS])


__all__ = [
    "ParameterError",
    "ScenarioError",
    "TricopterError",
    "VehicleParams",
    "__version__",
    "load_vehicle",
]
