"""Fixed-step integration of the truth plant and the ground contact.

The plant is integrated with classical RK4 at a fixed step, the actuator command and the external
input held constant over the step. Ground contact is not part of the smooth dynamics: after each
step, :func:`resolve_ground` keeps the vehicle on or above the ground plane.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..params import VehicleParams
from ..state import I_P_Z, I_V_Z, P_W, Q_WB, V_W, W_B
from .plant import NO_EXTERNAL, Mount, derivatives

__all__ = ["GroundContact", "normalize_attitude", "resolve_ground", "rk4_step"]


def rk4_step(
    x: np.ndarray,
    u: np.ndarray,
    params: VehicleParams,
    dt_s: float,
    ext: np.ndarray = NO_EXTERNAL,
    mount: Mount = Mount.FREE,
) -> np.ndarray:
    """One classical Runge-Kutta step of :func:`~tricopter.dynamics.plant.derivatives`.

    ``u`` and ``ext`` are held over the step (zero-order hold). The quaternion is *not*
    renormalised here (see :func:`normalize_attitude`), so the integrator's own accuracy can be
    tested.
    """
    k1 = derivatives(x, u, params, ext, mount)
    k2 = derivatives(x + 0.5 * dt_s * k1, u, params, ext, mount)
    k3 = derivatives(x + 0.5 * dt_s * k2, u, params, ext, mount)
    k4 = derivatives(x + dt_s * k3, u, params, ext, mount)
    return x + (dt_s / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def normalize_attitude(x: np.ndarray) -> np.ndarray:
    """Project the quaternion of ``x`` back to unit norm (in place; returns ``x``)."""
    q = x[Q_WB]
    x[Q_WB] = q / np.sqrt(q @ q)
    return x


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


NO_CONTACT = GroundContact(False, 0.0)


def resolve_ground(x_prev: np.ndarray, x_new: np.ndarray, ground_z_m: float = 0.0) -> tuple[np.ndarray, GroundContact]:
    """Keep the vehicle on or above the ground plane ``z = ground_z_m``.

    When a step would take the centre of mass below the plane, the vehicle sits still: it keeps
    the position and attitude it had before the step, with its height on the plane and zero
    linear and angular velocity, while the actuator states evolve as integrated. As soon as the
    rotors lift it, the next step leaves the plane by itself.

    Returns
    -------
    x : numpy.ndarray, shape (STATE_SIZE,)
        The resolved state (``x_new`` itself when there is no contact).
    contact : GroundContact
    """
    if x_new[I_P_Z] >= ground_z_m:
        return x_new, NO_CONTACT
    # an impact is the arrival from above; a vehicle already resting reports none
    impact = max(0.0, -float(x_new[I_V_Z])) if x_prev[I_P_Z] > ground_z_m else 0.0
    x = x_new.copy()
    x[P_W] = x_prev[P_W]
    x[I_P_Z] = ground_z_m
    x[Q_WB] = x_prev[Q_WB]
    x[V_W] = 0.0
    x[W_B] = 0.0
    return x, GroundContact(True, impact)
