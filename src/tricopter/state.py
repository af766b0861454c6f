"""The one flat state layout shared by every part of the package.

The truth plant's state is a float64 vector of length :data:`STATE_SIZE` (a batch adds leading
axes). Every module, Python or compiled, addresses it through the slices defined here, never
through literal indices.

=========  =====  ============================================  =========
slice      size   meaning                                       unit
=========  =====  ============================================  =========
``P_W``    3      position of the centre of mass in W          m
``V_W``    3      velocity of the centre of mass in W           m/s
``Q_WB``   4      attitude quaternion ``[w, x, y, z]``          --
``W_B``    3      angular velocity of B relative to W, in B     rad/s
``OMEGA``  3      rotor speeds (rotor 1, 2, 3; actuator state)  rad/s
``TILT``   1      tail tilt angle about B_x (servo state)       rad
=========  =====  ============================================  =========

The actuator command (the plant's input) is a vector of length :data:`INPUT_SIZE`:
``[omega1_cmd, omega2_cmd, omega3_cmd, tilt_cmd]`` in rad/s and rad.
"""

from __future__ import annotations

import numpy as np

from .rotation import euler_from_quat, quat_from_euler

__all__ = [
    "INPUT_NAMES",
    "INPUT_SIZE",
    "I_P_Z",
    "I_TILT",
    "I_V_Z",
    "N_ROTORS",
    "OMEGA",
    "P_W",
    "P_W_XY",
    "Q_WB",
    "STATE_NAMES",
    "STATE_SIZE",
    "TILT",
    "U_OMEGA",
    "U_TILT",
    "V_W",
    "V_W_XY",
    "W_B",
    "make_state",
]

N_ROTORS = 3

P_W = slice(0, 3)
V_W = slice(3, 6)
Q_WB = slice(6, 10)
W_B = slice(10, 13)
OMEGA = slice(13, 13 + N_ROTORS)
I_TILT = 13 + N_ROTORS
TILT = slice(I_TILT, I_TILT + 1)
STATE_SIZE = I_TILT + 1
P_W_XY = slice(P_W.start, P_W.start + 2)
V_W_XY = slice(V_W.start, V_W.start + 2)
I_P_Z = P_W.start + 2
I_V_Z = V_W.start + 2

U_OMEGA = slice(0, N_ROTORS)
U_TILT = N_ROTORS
INPUT_SIZE = N_ROTORS + 1

STATE_NAMES: tuple[str, ...] = (
    "p_W_x_m",
    "p_W_y_m",
    "p_W_z_m",
    "v_W_x_mps",
    "v_W_y_mps",
    "v_W_z_mps",
    "q_WB_w",
    "q_WB_x",
    "q_WB_y",
    "q_WB_z",
    "w_B_x_radps",
    "w_B_y_radps",
    "w_B_z_radps",
    *(f"omega{i + 1}_radps" for i in range(N_ROTORS)),
    "tilt_rad",
)

INPUT_NAMES: tuple[str, ...] = (
    *(f"omega{i + 1}_radps" for i in range(N_ROTORS)),
    "tilt_rad",
)


def make_state(
    p_W_m=(0.0, 0.0, 0.0),
    v_W_mps=(0.0, 0.0, 0.0),
    euler_rad=(0.0, 0.0, 0.0),
    w_B_radps=(0.0, 0.0, 0.0),
    omega_radps=(0.0,) * N_ROTORS,
    tilt_rad: float = 0.0,
) -> np.ndarray:
    """Build a state vector from readable pieces.

    Parameters
    ----------
    p_W_m, v_W_mps : array_like, shape (3,)
        Position (m) and velocity (m/s) in the world frame.
    euler_rad : array_like, shape (3,)
        Z-Y-X Euler angles ``[roll, pitch, yaw]`` in rad, converted to ``q_WB``.
    w_B_radps : array_like, shape (3,)
        Body angular velocity (rad/s).
    omega_radps : array_like, shape (3,)
        Rotor speeds (rad/s).
    tilt_rad : float
        Tail tilt angle (rad).

    Returns
    -------
    numpy.ndarray, shape (STATE_SIZE,)
    """
    x = np.zeros(STATE_SIZE)
    x[P_W] = p_W_m
    x[V_W] = v_W_mps
    x[Q_WB] = quat_from_euler(np.asarray(euler_rad, dtype=float))
    x[W_B] = w_B_radps
    x[OMEGA] = omega_radps
    x[I_TILT] = tilt_rad
    return x


def euler_of(x: np.ndarray) -> np.ndarray:
    """Z-Y-X Euler angles ``[roll, pitch, yaw]`` (rad) of state(s) ``x``, shape ``(..., 3)``."""
    return euler_from_quat(np.asarray(x)[..., Q_WB])


__all__.append("euler_of")

# External input to the plant, held over one integration step (disturbances, wind).
EXT_FORCE_B = slice(0, 3)
"""Disturbance force on the centre of mass, in B (N)."""
EXT_TORQUE_B = slice(3, 6)
"""Disturbance torque, in B (N m)."""
EXT_WIND_W = slice(6, 9)
"""Air velocity in W (m/s); acts through the body drag."""
EXT_SIZE = 9
EXT_NAMES: tuple[str, ...] = (
    "dist_force_B_x_N",
    "dist_force_B_y_N",
    "dist_force_B_z_N",
    "dist_torque_B_x_Nm",
    "dist_torque_B_y_Nm",
    "dist_torque_B_z_Nm",
    "wind_W_x_mps",
    "wind_W_y_mps",
    "wind_W_z_mps",
)
__all__ += ["EXT_FORCE_B", "EXT_NAMES", "EXT_SIZE", "EXT_TORQUE_B", "EXT_WIND_W"]
