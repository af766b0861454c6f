"""tricopter: modelling, simulation and control of tilt-rotor tricopter UAVs."""

from importlib.metadata import PackageNotFoundError, version

from . import _cache  # noqa: F401  (first: compiled functions below find their cache directory)

try:
    __version__ = version("tricopter")
except PackageNotFoundError:  # running from a source tree without installation
    __version__ = "0.0.0+unknown"

from .errors import ParameterError, ScenarioError, TricopterError
from .params import VehicleParams, load_vehicle

__all__ = [
    "ParameterError",
    "ScenarioError",
    "TricopterError",
    "VehicleParams",
    "__version__",
    "load_vehicle",
]
