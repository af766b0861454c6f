"""Pure physics of the truth plant: rigid body, rotors, actuators, integration, trim, linearization."""

from .integrate import GroundContact, resolve_ground, rk4_step
from .linearize import linearize, numerical_jacobian
from .plant import Mount, derivatives, rotor_wrench
from .trim import TrimResult, trim

__all__ = [
    "GroundContact",
    "Mount",
    "TrimResult",
    "derivatives",
    "linearize",
    "numerical_jacobian",
    "resolve_ground",
    "rk4_step",
    "rotor_wrench",
    "trim",
]
