"""The replay as a Rerun recording (``rerun-sdk``, the optional extra ``tricopter[replay]``):
:func:`write_rrd`, written headless to a ``.rrd`` file for ``rerun replay.rrd``.

Entities (world ENU, z up; timeline ``t`` in flight seconds):

* ``world/vehicle``: the body's pose (``Transform3D``), with ``arms`` and ``front_rotors`` (static,
  in B), ``tail`` (its own pose in B: at the tail hub, turned about B x by the logged tilt) holding
  ``tail/disc`` (static), and ``thrust`` (``Arrows3D`` in B: each rotor's thrust along its axis,
  the vehicle's length at its weight), and ``torque`` (the disturbance torque in B, a vehicle
  length at the weight times the tail arm);
* ``world/trail`` (the path so far), ``world/path`` and ``world/trajectory`` (static: the whole
  window's path and the run's trajectory, when it had one), ``world/wind`` (an arrow from the
  vehicle, 0.25 vehicle lengths per m/s);
* ``plots/<name>``: the attitude, altitude, rotor speeds, tilt and errors as ``Scalars``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .flight import Flight
from .geometry import arrow_scales, disc_B, disc_radius_m, rotor_normals_B

__all__ = ["ENTITIES", "write_rrd"]

ENTITIES = (
    "world/vehicle",
    "world/vehicle/arms",
    "world/vehicle/front_rotors",
    "world/vehicle/tail",
    "world/vehicle/tail/disc",
    "world/vehicle/thrust",
    "world/vehicle/torque",
    "world/trail",
    "world/path",
    "world/wind",
)
"""The entities every recording holds (``world/trajectory`` and ``plots/*`` besides)."""
_TRAIL_POINTS = 400


def write_rrd(flight: Flight, path: Path, progress=None) -> Path:
    """Write the recording of ``flight`` to ``path`` (see the module docstring)."""
    import rerun as rr

    f = flight
    g = f.vehicle.geometry
    hubs = g.rotor_positions_B_m
    radius = disc_radius_m(g)
    scale = arrow_scales(f.vehicle)
    rec = rr.RecordingStream("tricopter_replay")
    rec.save(str(path))
    rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    arms = [np.array([[0.0, 0.0, 0.0], hubs[i]]) for i in range(3)]
    rec.log("world/vehicle/arms", rr.LineStrips3D(arms, colors=[(30, 30, 30)], radii=0.008), static=True)
    up = np.array([0.0, 0.0, 1.0])
    fronts = [disc_B(hubs[i], up, radius) for i in range(2)]
    rec.log("world/vehicle/front_rotors", rr.LineStrips3D(fronts, colors=[(31, 119, 180)], radii=0.005), static=True)
    disc = disc_B(np.zeros(3), up, radius)  # in the tail's own frame
    rec.log("world/vehicle/tail/disc", rr.LineStrips3D([disc], colors=[(214, 39, 40)], radii=0.005), static=True)
    rec.log("world/path", rr.LineStrips3D([f.path_W_m], colors=[(255, 127, 14, 90)], radii=0.003), static=True)
    if f.reference_W_m is not None:
        ref = rr.LineStrips3D([f.reference_W_m], colors=[(140, 140, 140)], radii=0.003)
        rec.log("world/trajectory", ref, static=True)
    stride = max(1, len(f.path_W_m) // _TRAIL_POINTS)
    for k in range(f.n_frames):
        rec.set_time("t", duration=float(f.t_s[k]))
        w, x, y, z = f.q_WB[k]
        rec.log("world/vehicle", rr.Transform3D(translation=f.p_W_m[k], quaternion=rr.Quaternion(xyzw=[x, y, z, w])))
        tilt = float(f.tilt_rad[k])
        turn = rr.RotationAxisAngle(axis=[1.0, 0.0, 0.0], angle=rr.Angle(rad=-tilt))  # z -> [0, sin, cos]
        rec.log("world/vehicle/tail", rr.Transform3D(translation=hubs[2], rotation=turn))
        normals = rotor_normals_B(tilt)
        vectors = normals * (f.thrust_N[k] * scale.per_N)[:, None]
        rec.log("world/vehicle/thrust", rr.Arrows3D(origins=hubs, vectors=vectors, colors=[(148, 103, 189)]))
        upto = int(np.searchsorted(f.path_t_s, f.t_s[k] + 1e-9, side="right"))
        trail = f.path_W_m[: max(1, upto) : stride]
        rec.log("world/trail", rr.LineStrips3D([trail], colors=[(255, 127, 14)], radii=0.004))
        wind = f.wind_W_mps[k] * scale.per_mps
        rec.log("world/wind", rr.Arrows3D(origins=[f.p_W_m[k]], vectors=[wind], colors=[(44, 160, 44)]))
        torque = f.torque_B_Nm[k] * scale.per_Nm
        rec.log(
            "world/vehicle/torque", rr.Arrows3D(origins=[[0.0, 0.0, 0.0]], vectors=[torque], colors=[(140, 86, 75)])
        )
        for name, values in f.series.items():
            rec.log(f"plots/{name}", rr.Scalars(float(values[k])))
        if progress is not None:
            progress(k + 1)
    rec.flush()
    rec.disconnect()
    return path
