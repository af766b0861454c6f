"""A vehicle as one flat float64 vector, the form compiled kernels take.

The order is :data:`PARAM_NAMES`; indices are the module-level ``P_*`` constants. A batch of
vehicles is a ``(N, PARAM_SIZE)`` array, one row per sampled vehicle.
"""

from __future__ import annotations

import numpy as np

from ..params import VehicleParams

__all__ = ["PARAM_NAMES", "PARAM_SIZE", "pack_vehicle"]

PARAM_NAMES: tuple[str, ...] = (
    "mass_kg",
    "gravity_mps2",
    *(f"J_{i}{j}" for i in range(3) for j in range(3)),
    *(f"J_inv_{i}{j}" for i in range(3) for j in range(3)),
    "l1_tail_m",
    "l2_lateral_m",
    "l3_front_m",
    "rotor_height_m",
    "thrust_coeff_Ns2prad2",
    "reaction_coeff_m",
    "speed_min_radps",
    "speed_max_radps",
    "motor_tau_s",
    "tilt_max_rad",
    "tilt_rate_max_radps",
    "servo_tau_s",
    "drag_lin_x",
    "drag_lin_y",
    "drag_lin_z",
    "drag_quad_x",
    "drag_quad_y",
    "drag_quad_z",
    "cp_x_m",
    "cp_y_m",
    "cp_z_m",
    "tail_side_force",
    "tail_reaction_pitch",
    # reciprocals, so the plant multiplies instead of dividing (a division is ~4x a step's cost)
    "inv_mass_per_kg",
    "inv_motor_tau_per_s",
    "inv_servo_tau_per_s",
)
PARAM_SIZE = len(PARAM_NAMES)
_INDEX = {name: i for i, name in enumerate(PARAM_NAMES)}
P_MASS = _INDEX["mass_kg"]
P_G = _INDEX["gravity_mps2"]
P_J = _INDEX["J_00"]
P_JINV = _INDEX["J_inv_00"]
P_L1 = _INDEX["l1_tail_m"]
P_L2 = _INDEX["l2_lateral_m"]
P_L3 = _INDEX["l3_front_m"]
P_H = _INDEX["rotor_height_m"]
P_K = _INDEX["thrust_coeff_Ns2prad2"]
P_C = _INDEX["reaction_coeff_m"]
P_WMIN = _INDEX["speed_min_radps"]
P_WMAX = _INDEX["speed_max_radps"]
P_TAU_M = _INDEX["motor_tau_s"]
P_TILT_MAX = _INDEX["tilt_max_rad"]
P_RATE_MAX = _INDEX["tilt_rate_max_radps"]
P_TAU_S = _INDEX["servo_tau_s"]
P_DLIN = _INDEX["drag_lin_x"]
P_DQUAD = _INDEX["drag_quad_x"]
P_CP = _INDEX["cp_x_m"]
P_SIDE = _INDEX["tail_side_force"]
P_REACT = _INDEX["tail_reaction_pitch"]
P_INV_MASS = _INDEX["inv_mass_per_kg"]
P_INV_TAU_M = _INDEX["inv_motor_tau_per_s"]
P_INV_TAU_S = _INDEX["inv_servo_tau_per_s"]


def pack_vehicle(params: VehicleParams) -> np.ndarray:
    """The vehicle as a ``(PARAM_SIZE,)`` float64 vector in the order of :data:`PARAM_NAMES`."""
    g, r, s, d, e = params.geometry, params.rotor, params.servo, params.drag, params.effects
    return np.array(
        [
            params.mass_kg,
            params.gravity_mps2,
            *params.J.ravel(),
            *params.J_inv.ravel(),
            g.l1_tail_m,
            g.l2_lateral_m,
            g.l3_front_m,
            g.rotor_height_m,
            r.thrust_coeff_Ns2prad2,
            r.reaction_coeff_m,
            r.speed_min_radps,
            r.speed_max_radps,
            r.time_constant_s,
            s.tilt_max_rad,
            s.rate_max_radps,
            s.time_constant_s,
            *d.linear_Nspm,
            *d.quadratic_Ns2pm2,
            *d.center_of_pressure_B_m,
            float(e.tail_side_force),
            float(e.tail_reaction_pitch),
            1.0 / params.mass_kg,
            1.0 / r.time_constant_s,
            1.0 / s.time_constant_s,
        ],
        dtype=np.float64,
    )
