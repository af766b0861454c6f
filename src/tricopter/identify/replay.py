"""The logged commands flown through the truth plant, segment by segment, compiled.

Output error needs the model's body rates and specific force at every logged sample for a
candidate vehicle. The plant (:func:`~tricopter.dynamics.integrate.plant_step_into`, the one
implementation) is flown through the whole log with the logged command held from each sample to
the next. The actuator states (rotor speeds, tilt) run on through the whole log: they depend on
the commands only. The rigid body is restarted at the start of every segment from the log's own
attitude, velocity and body rates, so the open-loop integration of the rates (a free vehicle's
rates integrate the torque) never runs longer than one segment.

The outputs are what an IMU at the centre of mass reads, as the project's flight sensors and the
ArduPilot bridge compute it: over each plant step ``i`` of length ``dt`` (from ``x_{i-1}`` to
``x_i``),

1. ``w_i = x_i[W_B]`` (rad/s, B), the rates at its end; for an IMU that integrates its gyro
   (``delta_angles``: a delta angle over its period, as ArduPilot's ``SIDD``),
   ``w_i = (x_{i-1}[W_B] + x_i[W_B]) / 2``, the mean over the step (trapezoidal);
2. ``f_i = R(q_mid)^T ((v_i - v_{i-1}) / dt + g e_z)`` (m/s², B), the mean specific force in
   the body axes at its middle (``q_mid`` the normalised mean of its end quaternions): the same
   two cores as the flight sensors and the bridge (:func:`~tricopter.rotation.quat_midpoint_core`,
   :func:`~tricopter.rotation.specific_force_body_core`);
3. a sample is the mean of 1-2 over the steps of its window (``window_s``, an IMU's period); at
   the first sample after a jump (a new airborne stretch), the values at it (``v_dot`` from the
   plant's derivative).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from ..dynamics.integrate import plant_step_into
from ..dynamics.plant import Mount, derivatives_work_into
from ..rotation import quat_midpoint_core, specific_force_body_core
from ..state import I_TILT, OMEGA, Q_WB, STATE_SIZE, V_W, W_B

__all__ = ["BODY_SIZE", "replay_outputs_into"]

BODY_SIZE = 10
"""A segment's restart values: ``[v_W (3), q_WB (4), w_B (3)]``."""
_V, _Q, _W, _OM, _TL = V_W.start, Q_WB.start, W_B.start, OMEGA.start, I_TILT
_FREE = int(Mount.FREE)
_NO_GROUND = -1e300


@nb.njit(cache=True, error_model="numpy", nogil=True)
def replay_outputs_into(
    p, t_s, u, max_step_s, window_s, delta_angles, seg_start, seg_end, seg_jump, seg_body, out_w, out_f
):
    """Fly the plant ``p`` (a VEHICLE record) through the log's segments and write its outputs.

    Parameters
    ----------
    p : numpy.record
        The candidate vehicle.
    t_s : numpy.ndarray, shape (n,)
        Sample times, increasing.
    u : numpy.ndarray, shape (n, 4)
        The command held from ``t_s[k]`` to ``t_s[k + 1]``.
    max_step_s : float
        Longest RK4 step: a sample interval is split into equal steps no longer than this.
    window_s : float
        The outputs are the means over the steps of the last ``window_s`` before each sample (an
        IMU's sample is the mean over its period); 0 for the values at the sample.
    delta_angles : bool
        Each step's rate is its trapezoidal mean (an IMU reporting delta angles), not its end value
        (module docstring, 1), and a sample is the mean over the whole interval since the one
        before, whatever ``window_s`` says (a delta angle covers the time since the last one).
    seg_start, seg_end : numpy.ndarray of int, shape (S,)
        Increasing sample ranges ``[start, end)`` where the body restarts.
    seg_jump : numpy.ndarray of bool, shape (S,)
        Whether the plant jumps to the segment (its actuators set to the command there, nothing
        flown since the segment before: a new airborne stretch); otherwise it is flown through
        the samples between. The first segment always jumps.
    seg_body : numpy.ndarray, shape (S, BODY_SIZE)
        The restart values (:data:`BODY_SIZE`).
    out_w, out_f : numpy.ndarray, shape (n, 3)
        Body rates and specific force at each segment sample (other rows are left alone).

    Returns
    -------
    int
        ``n`` when every state was finite, else the sample where one was not (rows from there on
        are not written).
    """
    n = t_s.shape[0]
    x = np.zeros(STATE_SIZE)
    x_new = np.empty(STATE_SIZE)
    work = np.empty((5, STATE_SIZE))
    d = np.empty(STATE_SIZE)
    ext = np.zeros(9)
    acc = np.empty(6)
    v0 = np.empty(3)
    q0 = np.empty(4)
    w0 = np.empty(3)
    last = -1  # the sample the state is at
    for s in range(seg_start.shape[0]):
        a, b_end = seg_start[s], seg_end[s]
        if s == 0 or seg_jump[s]:
            for i in range(3):
                x[_OM + i] = min(max(u[a, i], p.speed_min_radps), p.speed_max_radps)
            x[_TL] = min(max(u[a, 3], -p.tilt_max_rad), p.tilt_max_rad)
            _restart(x, seg_body[s])
            derivatives_work_into(x, u[a], p, ext, _FREE, d, work)
            f = specific_force_body_core(x[_Q], x[_Q + 1], x[_Q + 2], x[_Q + 3], d[_V], d[_V + 1], d[_V + 2],
                                         p.gravity_mps2)  # fmt: skip
            for i in range(3):
                out_w[a, i] = x[_W + i]
                out_f[a, i] = f[i]
            last = a
        for k in range(last + 1, b_end):
            h = t_s[k] - t_s[k - 1]
            m = max(1, math.ceil(h / max_step_s - 1e-9))
            dt = h / m
            n_avg = m if delta_angles else min(m, max(1, round(window_s / dt)))  # a delta angle: the whole interval
            for i in range(6):
                acc[i] = 0.0
            for j in range(m):
                for i in range(3):
                    v0[i] = x[_V + i]
                    w0[i] = x[_W + i]
                for i in range(4):
                    q0[i] = x[_Q + i]
                finite, _impact = plant_step_into(x, u[k - 1], p, ext, dt, _FREE, _NO_GROUND, x_new, work)
                if not finite:
                    return k
                if j >= m - n_avg:
                    _step_outputs_add(x, v0, q0, w0, delta_angles, dt, p.gravity_mps2, acc)
            if k == a:  # a segment that follows on: its first value is the step into it, then the restart
                _restart(x, seg_body[s])
            if k >= a:
                inv = 1.0 / n_avg
                for i in range(3):
                    out_w[k, i] = acc[i] * inv
                    out_f[k, i] = acc[3 + i] * inv
        last = max(last, b_end - 1)
    return n


@nb.njit(cache=True, inline="always")
def _restart(x, body):
    """The body part of ``x`` from a segment's restart values."""
    for i in range(3):
        x[_V + i] = body[i]
        x[_W + i] = body[7 + i]
    for i in range(4):
        x[_Q + i] = body[3 + i]


@nb.njit(cache=True, inline="always")
def _step_outputs_add(x, v0, q0, w0, delta_angles, dt, g, acc):
    """Add one plant step's IMU values (module docstring, 1-2) to ``acc``: the rates at its end
    (with ``delta_angles``, their mean over it from ``w0`` at its start), the mean specific force
    over it in the body axes at its middle."""
    inv_dt = 1.0 / dt
    qw, qx, qy, qz = quat_midpoint_core(q0[0], q0[1], q0[2], q0[3], x[_Q], x[_Q + 1], x[_Q + 2], x[_Q + 3])
    f = specific_force_body_core(qw, qx, qy, qz, (x[_V] - v0[0]) * inv_dt, (x[_V + 1] - v0[1]) * inv_dt,
                                 (x[_V + 2] - v0[2]) * inv_dt, g)  # fmt: skip
    for i in range(3):
        acc[i] += 0.5 * (w0[i] + x[_W + i]) if delta_angles else x[_W + i]
        acc[3 + i] += f[i]
