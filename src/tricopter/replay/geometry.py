"""The drawn vehicle: its arms, rotor discs and thrust directions (one place for every picture:
the replays and the RL environments' ``rgb_array``).

Rotor hubs in B are :attr:`tricopter.params.GeometryParams.rotor_positions_B_m` (rotors 1, 2 front
right and left, 3 the tail); the front rotors push along B z, the tail rotor along
``n3 = [0, sin(tilt), cos(tilt)]`` (:mod:`tricopter.dynamics.plant`): its disc turns about the tail
arm (B x) by the tilt.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..rotation import quat_to_rotmat

__all__ = ["ArrowScales", "arrow_scales", "disc_B", "disc_radius_m", "rotor_normals_B", "to_world", "vehicle_span_m"]


def rotor_normals_B(tilt_rad: float) -> np.ndarray:
    """Unit thrust directions of rotors 1-3 in B, shape (3, 3)."""
    return np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 1.0], [0.0, math.sin(tilt_rad), math.cos(tilt_rad)]])


def disc_radius_m(geometry) -> float:
    """The drawn rotor disc radius: a third of the shorter arm spacing."""
    return 0.35 * min(geometry.l2_lateral_m, geometry.l3_front_m + geometry.l1_tail_m)


def vehicle_span_m(geometry) -> float:
    """Front-to-tail length of the vehicle (m)."""
    return geometry.l3_front_m + geometry.l1_tail_m


@dataclass(frozen=True)
class ArrowScales:
    """Drawn arrow lengths (m) per unit: a rotor's thrust (the vehicle's length at its weight), the
    wind (0.25 vehicle lengths per m/s) and a disturbance torque (a vehicle length at the weight
    times the tail arm)."""

    per_N: float
    per_mps: float
    per_Nm: float


def arrow_scales(vehicle) -> ArrowScales:
    """The :class:`ArrowScales` of a vehicle (every replay draws with these)."""
    size = vehicle_span_m(vehicle.geometry)
    weight_N = vehicle.mass_kg * vehicle.gravity_mps2
    return ArrowScales(size / weight_N, 0.25 * size, size / (weight_N * vehicle.geometry.l1_tail_m))


def disc_B(center_B: np.ndarray, normal_B: np.ndarray, radius_m: float, n: int = 25) -> np.ndarray:
    """``n`` points (closed: the last is the first) of a rotor disc around ``center_B``
    perpendicular to ``normal_B``, shape (n, 3)."""
    normal = np.asarray(normal_B, dtype=float) / np.linalg.norm(normal_B)
    a = np.cross(normal, [1.0, 0.0, 0.0])  # the tail disc turns about B x; x itself lies in every disc
    if np.linalg.norm(a) < 1e-9:
        a = np.cross(normal, [0.0, 1.0, 0.0])
    a /= np.linalg.norm(a)
    b = np.cross(normal, a)
    t = np.linspace(0.0, 2.0 * math.pi, n)
    return np.asarray(center_B)[None, :] + radius_m * (np.cos(t)[:, None] * a + np.sin(t)[:, None] * b)


def to_world(points_B: np.ndarray, p_W: np.ndarray, q_WB: np.ndarray, scale: float = 1.0) -> np.ndarray:
    """Body points (drawn ``scale`` times their size about the centre of mass) in W."""
    return scale * np.asarray(points_B) @ quat_to_rotmat(np.asarray(q_WB)).T + np.asarray(p_W)
