"""One step of the truth plant: RK4, the quaternion kept unit, the ground contact.

The plant is integrated with classical RK4 at a fixed step, the actuator command and the external
input held over the step (:func:`~tricopter.dynamics.plant.rk4_step_into`). After each step the
quaternion is renormalised and :func:`ground_contact_into` keeps the vehicle on or above the ground
plane; :func:`plant_step_into` does all three, as the simulation loop does. ``rk4_step`` (in
:mod:`~tricopter.dynamics.plant`) leaves the quaternion alone, so the integrator's own accuracy
can be tested.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba as nb
import numpy as np

from ..state import I_P_Z, I_V_Z, P_W, Q_WB, V_W, W_B
from .plant import rk4_step, rk4_step_into

__all__ = [
    "GroundContact",
    "ground_contact_into",
    "normalize_attitude",
    "normalize_attitude_into",
    "plant_step_into",
    "resolve_ground",
    "rk4_step",
]

_P, _V, _Q, _W, _PZ, _VZ = P_W.start, V_W.start, Q_WB.start, W_B.start, I_P_Z, I_V_Z
NO_IMPACT = -1.0
"""What :func:`ground_contact_into` returns when the step did not reach the ground."""


@nb.njit(cache=True, inline="always")
def normalize_attitude_into(x):
    """Project the quaternion of ``x`` back to unit norm, in place."""
    qn = math.sqrt(x[_Q] * x[_Q] + x[_Q + 1] * x[_Q + 1] + x[_Q + 2] * x[_Q + 2] + x[_Q + 3] * x[_Q + 3])
    inv_qn = 1.0 / qn
    for i in range(4):
        x[_Q + i] = x[_Q + i] * inv_qn


@nb.njit(cache=True, inline="always")
def ground_contact_into(x_prev, x_new, ground_z_m):
    """Keep the vehicle on or above the ground plane ``z = ground_z_m``, in place on ``x_new``.

    When a step would take the centre of mass below the plane, the vehicle sits still: it keeps
    the position and attitude it had before the step, with its height on the plane and zero
    linear and angular velocity, while the actuator states evolve as integrated. As soon as the
    rotors lift it, the next step leaves the plane by itself.

    Returns
    -------
    float
        :data:`NO_IMPACT` (-1) without contact; else the downward speed at which it reached the
        ground in this step (0 when it was already resting on it).
    """
    if x_new[_PZ] >= ground_z_m:
        return NO_IMPACT
    # an impact is the arrival from above; a vehicle already resting reports none
    impact = max(0.0, -x_new[_VZ]) if x_prev[_PZ] > ground_z_m else 0.0
    for i in range(3):
        x_new[_P + i] = x_prev[_P + i]
        x_new[_V + i] = 0.0
        x_new[_W + i] = 0.0
    x_new[_PZ] = ground_z_m
    for i in range(4):
        x_new[_Q + i] = x_prev[_Q + i]
    return impact


@nb.njit(cache=True, inline="always")
def plant_step_into(x, u, p, ext, dt, mount, ground_z_m, x_new, work):
    """One step of the loop: RK4, the quaternion renormalised, the ground contact; ``x`` becomes
    the new state (unless it is not finite: then ``x`` holds it and the contact is not resolved).

    Returns
    -------
    finite : bool
    impact : float
        As :func:`ground_contact_into`.
    """
    rk4_step_into(x, u, p, ext, dt, mount, x_new, work)
    for i in range(x.shape[0]):
        if not math.isfinite(x_new[i]):
            for j in range(x.shape[0]):
                x[j] = x_new[j]
            return False, NO_IMPACT
    normalize_attitude_into(x_new)
    impact = ground_contact_into(x, x_new, ground_z_m)
    for i in range(x.shape[0]):
        x[i] = x_new[i]
    return True, impact


# -- Python ---------------------------------------------------------------------------------------------------
def normalize_attitude(x: np.ndarray) -> np.ndarray:
    """Project the quaternion of ``x`` back to unit norm (in place; returns ``x``)."""
    _normalize(x)
    return x


@nb.njit(cache=True)
def _normalize(x):
    normalize_attitude_into(x)


@dataclass(frozen=True)
class GroundContact:
    """Outcome of :func:`resolve_ground` for one step.

    Attributes
    ----------
    in_contact : bool
        The vehicle is resting on the ground after the step.
    impact_speed_mps : float
        Downward speed at which it reached the ground in this step (0 if it did not, or was
        already resting on it).
    """

    in_contact: bool
    impact_speed_mps: float


def resolve_ground(x_prev: np.ndarray, x_new: np.ndarray, ground_z_m: float = 0.0) -> tuple[np.ndarray, GroundContact]:
    """:func:`ground_contact_into` on a copy of ``x_new``: the resolved state and the contact."""
    x = np.array(x_new, dtype=float)
    impact = _contact(np.asarray(x_prev, dtype=float), x, float(ground_z_m))
    if impact == NO_IMPACT:
        return x, GroundContact(False, 0.0)
    return x, GroundContact(True, impact)


@nb.njit(cache=True)
def _contact(x_prev, x_new, ground_z_m):
    return ground_contact_into(x_prev, x_new, ground_z_m)
