"""A 3-D picture of the vehicle for ``render_mode = "rgb_array"``: its three arms, the two front
rotors and the tail rotor drawn TILTED (its disc turned about the tail arm), and the goal."""

from __future__ import annotations

import math

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from ..rotation import quat_to_rotmat
from ..state import P_W, Q_WB, TILT

__all__ = ["vehicle_image"]

_SIZE_PX = 320


def _disc(center_B: np.ndarray, normal_B: np.ndarray, radius: float, n: int = 24) -> np.ndarray:
    """Points of a rotor disc (body frame) around ``center_B`` perpendicular to ``normal_B``."""
    a = np.cross(normal_B, [1.0, 0.0, 0.0])
    a /= np.linalg.norm(a)
    b = np.cross(normal_B, a)
    t = np.linspace(0.0, 2.0 * math.pi, n)
    return center_B[None, :] + radius * (np.cos(t)[:, None] * a + np.sin(t)[:, None] * b)


def vehicle_image(x: np.ndarray, vehicle, goal_m: np.ndarray) -> np.ndarray:
    """An ``(H, W, 3)`` uint8 image of the vehicle in state ``x`` near ``goal_m``."""
    g = vehicle.geometry
    R = quat_to_rotmat(x[Q_WB])
    p = x[P_W]
    tilt = float(x[TILT][0])
    rotors_B = {
        "front right": np.array([g.l3_front_m, -g.l2_lateral_m, g.rotor_height_m]),
        "front left": np.array([g.l3_front_m, g.l2_lateral_m, g.rotor_height_m]),
        "tail": np.array([-g.l1_tail_m, 0.0, g.rotor_height_m]),
    }
    normals_B = {"front right": np.array([0.0, 0.0, 1.0]), "front left": np.array([0.0, 0.0, 1.0]),
                 "tail": np.array([0.0, math.sin(tilt), math.cos(tilt)])}  # fmt: skip
    radius = 0.35 * min(g.l2_lateral_m, g.l3_front_m + g.l1_tail_m)
    fig = plt.figure(figsize=(_SIZE_PX / 80, _SIZE_PX / 80), dpi=80)
    ax = fig.add_subplot(projection="3d")
    for name, c in rotors_B.items():
        arm = np.array([[0.0, 0.0, 0.0], c]) @ R.T + p
        ax.plot(arm[:, 0], arm[:, 1], arm[:, 2], color="k", lw=2)
        disc = _disc(c, normals_B[name], radius) @ R.T + p
        ax.plot(disc[:, 0], disc[:, 1], disc[:, 2], color="C3" if name == "tail" else "C0", lw=1.5)
    ax.scatter(*goal_m, color="C2", marker="x", s=40)
    span = max(2.0 * (g.l3_front_m + g.l1_tail_m), 0.6)
    c = 0.5 * (p + np.asarray(goal_m))
    half = max(span, float(np.max(np.abs(p - goal_m))) + span / 2)
    ax.set_xlim(c[0] - half, c[0] + half)
    ax.set_ylim(c[1] - half, c[1] + half)
    ax.set_zlim(c[2] - half, c[2] + half)
    ax.set_xticks([])
    ax.set_yticks([])
    ax.set_zticks([])
    fig.tight_layout(pad=0.1)
    fig.canvas.draw()
    image = np.asarray(fig.canvas.buffer_rgba())[:, :, :3].copy()
    plt.close(fig)
    return image
