"""A 3-D picture of the vehicle for ``render_mode = "rgb_array"``: its three arms, the two front
rotors and the tail rotor drawn TILTED (its disc turned about the tail arm), and the goal; the
geometry is the replay's (:mod:`tricopter.replay.geometry`)."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from ..replay.geometry import disc_B, disc_radius_m, rotor_normals_B, to_world, vehicle_span_m
from ..state import P_W, Q_WB, TILT

__all__ = ["vehicle_image"]

_SIZE_PX = 320


def vehicle_image(x: np.ndarray, vehicle, goal_m: np.ndarray) -> np.ndarray:
    """An ``(H, W, 3)`` uint8 image of the vehicle in state ``x`` near ``goal_m``."""
    g = vehicle.geometry
    p, q = x[P_W], x[Q_WB]
    hubs = g.rotor_positions_B_m
    normals = rotor_normals_B(float(x[TILT][0]))
    radius = disc_radius_m(g)
    fig = plt.figure(figsize=(_SIZE_PX / 80, _SIZE_PX / 80), dpi=80)
    ax = fig.add_subplot(projection="3d")
    for i in range(3):
        arm = to_world(np.array([[0.0, 0.0, 0.0], hubs[i]]), p, q)
        ax.plot(arm[:, 0], arm[:, 1], arm[:, 2], color="k", lw=2)
        disc = to_world(disc_B(hubs[i], normals[i], radius), p, q)
        ax.plot(disc[:, 0], disc[:, 1], disc[:, 2], color="C3" if i == 2 else "C0", lw=1.5)
    ax.scatter(*goal_m, color="C2", marker="x", s=40)
    span = max(2.0 * vehicle_span_m(g), 0.6)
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
