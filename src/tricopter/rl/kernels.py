"""The compiled agent step of the RL environments: N vehicles per call, no Gymnasium.

One agent step of environment ``i`` holds its action over ``periods`` control periods of the
simulation loop (:func:`tricopter.sim.loop.measure_period` and :func:`~tricopter.sim.loop.fly_period`,
the same functions every run, batch and sweep flies), with the action turned into the plant's
command every period by :func:`command_into`:

* ``MOTORS``: ``[w1, w2, w3, tilt]``, 0 at the NOMINAL hover trim and +-1 at the limits
  (piecewise linear either side of the trim);
* ``RATES``: ``[collective, wx, wy, wz]``: the collective thrust ``m g (1 + a0)`` along body z and
  body-rate set points ``a[1:4] * max_rate``, flown by the cascaded PID's rate loop
  (:func:`tricopter.control.cascaded_pid.rate_loop_into`) and mixer on the nominal model;
* ``ATTITUDE``: ``[collective, roll, pitch, yaw rate]``: roll and pitch set points
  ``a * max_angle`` and a yaw-rate set point ``a3 * max_yaw_rate``, flown by the cascaded PID's
  angle loop (:func:`~tricopter.control.cascaded_pid.body_rate_setpoint`), then the rate loop.

The inner loops run at the control rate on what the controller sees (``run.y``: the estimate, or
the sensors); the collective is the thrust magnitude (no tilt compensation: that is the agent's).

The observation (:data:`OBS_SIZE` float32) and the default reward are computed here too; the
reward and the volume check use the TRUE state (privileged, as in training; the agent never sees
it unless ``observe_truth``). The distance term is ``-w tanh(|e_p| / 1 m)``: as steep as
``-|e_p|`` near the goal, and bounded, so that flying on far from the goal still pays more per
step than ending the episode with the crash penalty.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from ..control.cascaded_pid import body_rate_setpoint, rate_loop_commit, rate_loop_into
from ..control.channels import MIN_TILT_COMPENSATION, channel_command_into
from ..control.pid_element import pid_reset
from ..rotation import quat_from_euler_core
from ..sim.batch_loop import SETUP_OK, setup_run
from ..sim.loop import GOING_ON, REASONS, fly_period, measure_period
from ..state import P_W, Q_WB, V_W, W_B

__all__ = [
    "AGENT",
    "ATTITUDE",
    "LEFT_VOLUME",
    "MODES",
    "MOTORS",
    "N_PARTS",
    "OBS_SIZE",
    "PART_NAMES",
    "RATES",
    "command_into",
    "motors_map_into",
    "reset_block",
    "step_block",
]

MODES = ("motors", "rates", "attitude")
MOTORS, RATES, ATTITUDE = range(3)
LEFT_VOLUME = len(REASONS)
"""The termination code of leaving the stated volume (after the loop's :data:`REASONS`)."""
OBS_SIZE = 21
PART_NAMES = ("alive", "distance", "attitude", "action_rate", "crash")
N_PARTS = len(PART_NAMES)

AGENT = np.dtype(
    [
        ("mode", "i8"),
        ("periods", "i8"),  # control periods per agent step
        ("max_steps", "i8"),
        ("observe_truth", "i8"),
        ("track", "i8"),  # 1: the reference is the trajectory (run.position_state.traj)
        ("goal_W_m", "f8", (3,)),
        ("trim", "f8", (4,)),  # the nominal hover command and the actuator limits
        ("low", "f8", (4,)),
        ("high", "f8", (4,)),
        ("max_rate_radps", "f8", (3,)),
        ("max_angle_rad", "f8"),
        ("max_yaw_rate_radps", "f8"),
        ("bounds", "f8", (OBS_SIZE,)),
        ("w_distance_per_m", "f8"),
        ("w_attitude_per_rad", "f8"),
        ("w_action_rate", "f8"),
        ("crash_penalty", "f8"),
        ("max_distance_m", "f8"),
    ],
    align=True,
)
"""What every environment of a vector shares: the action mode, the rates, the observation bounds
and the reward's weights."""

_P, _V, _Q, _W = P_W.start, V_W.start, Q_WB.start, W_B.start


@nb.njit(cache=True, error_model="numpy", inline="always")
def _normalized(ag, i, c):
    """The motors-map coordinate (-1..1) of command ``c`` of actuator ``i``."""
    t = ag.trim[i]
    if c >= t:
        d = ag.high[i] - t
    else:
        d = t - ag.low[i]
    v = (c - t) / max(d, 1e-12)
    return min(max(v, -1.0), 1.0)


@nb.njit(cache=True, error_model="numpy", inline="always")
def _motor(ag, i, a):
    """The motors-map command of actuator ``i`` for action ``a`` (in [-1, 1])."""
    t = ag.trim[i]
    if a >= 0.0:
        return t + a * (ag.high[i] - t)
    return t + a * (t - ag.low[i])


@nb.njit(cache=True, error_model="numpy")
def motors_map_into(ag_arr, values, inverse, out):
    """The motors map of the four ``values`` into ``out``: actions (clipped) to commands, or with
    ``inverse`` commands to actions (clipped to [-1, 1]); what :func:`command_into` and the
    observation use."""
    ag = ag_arr[0]
    for i in range(4):
        if inverse:
            out[i] = _normalized(ag, i, values[i])
        else:
            out[i] = _motor(ag, i, min(max(values[i], -1.0), 1.0))


@nb.njit(cache=True, error_model="numpy", inline="always")
def command_into(ag, cp, cs, a, run):
    """The plant's command ``run.u`` of action ``a`` (clipped) in the agent's mode (see the module
    docstring), from the measurement ``run.y``; advances the inner loops' state ``cs``."""
    if ag.mode == MOTORS:
        for i in range(4):
            run.u[i] = _motor(ag, i, a[i])
        return
    y = run.y
    if ag.mode == RATES:
        wd0 = a[1] * ag.max_rate_radps[0]
        wd1 = a[2] * ag.max_rate_radps[1]
        wd2 = a[3] * ag.max_rate_radps[2]
    else:
        e0 = a[1] * ag.max_angle_rad - y[0]
        e1 = a[2] * ag.max_angle_rad - y[1]
        yaw_rate = a[3] * ag.max_yaw_rate_radps
        wd0, wd1, wd2 = body_rate_setpoint(cp.attitude_kp_per_s, e0, e1, 0.0, 0.0, 0.0, yaw_rate, y[0], y[1])
    effort, applied = cs.effort, cs.applied
    rate_loop_into(cp, cs, wd0, wd1, wd2, y, effort)
    weight = cp.mix.mass_kg * cp.mix.gravity_mps2
    tilt_comp = max(math.cos(y[0]) * math.cos(y[1]), MIN_TILT_COMPENSATION)
    effort[3] = weight * (1.0 + a[0]) * tilt_comp - weight  # the mixer divides by tilt_comp again
    b, r = cp.mix.mixer.thrust_coeff_Ns2prad2, cp.mix.mixer.reaction_ratio_Nms2prad2
    saturated = channel_command_into(effort, y, cp.mix, b, r, run.u, applied)
    rate_loop_commit(cp, cs, saturated, applied)


@nb.njit(cache=True, error_model="numpy", inline="always")
def _reference(ag, run):
    """The reference position and velocity now (the trajectory's as the loop evaluated it)."""
    if ag.track:
        tr = run.position_state.traj
        return tr[0], tr[1], tr[2], tr[3], tr[4], tr[5]
    return ag.goal_W_m[0], ag.goal_W_m[1], ag.goal_W_m[2], 0.0, 0.0, 0.0


@nb.njit(cache=True, error_model="numpy", inline="always")
def _put(obs, j, v, bound):
    """``obs[j] = v`` within ``+-bound``; a non-finite value becomes 0 (a diverged estimate)."""
    if not math.isfinite(v):
        v = 0.0
    obs[j] = min(max(v, -bound), bound)


@nb.njit(cache=True, error_model="numpy", inline="always")
def observe_into(ag, run, prev, obs):
    """The observation (see :mod:`tricopter.rl.env`) of ``run`` into ``obs`` (float32, OBS_SIZE)."""
    rx, ry, rz, rvx, rvy, rvz = _reference(ag, run)
    bd = ag.bounds
    if ag.observe_truth:
        x = run.x
        p0, p1, p2 = x[_P], x[_P + 1], x[_P + 2]
        v0, v1, v2 = x[_V], x[_V + 1], x[_V + 2]
        qw, qx, qy, qz = x[_Q], x[_Q + 1], x[_Q + 2], x[_Q + 3]
        w0, w1, w2 = x[_W], x[_W + 1], x[_W + 2]
    else:
        y = run.y
        p0, p1, p2 = y[6], y[7], y[8]
        v0, v1, v2 = y[9], y[10], y[11]
        qw, qx, qy, qz = quat_from_euler_core(y[0], y[1], y[2])
        w0, w1, w2 = y[3], y[4], y[5]
    if qw < 0.0:
        qw, qx, qy, qz = -qw, -qx, -qy, -qz
    vals = (rx - p0, ry - p1, rz - p2, v0 - rvx, v1 - rvy, v2 - rvz, qw, qx, qy, qz, w0, w1, w2)
    for j in range(13):
        _put(obs, j, vals[j], bd[j])
    for i in range(4):
        _put(obs, 13 + i, _normalized(ag, i, run.u[i]), bd[13 + i])
        _put(obs, 17 + i, prev[i], bd[17 + i])


@nb.njit(cache=True, error_model="numpy", inline="always")
def _true_error(ag, run):
    """The TRUE distance to the reference (m) and tilt of body z from world z (rad)."""
    rx, ry, rz, _, _, _ = _reference(ag, run)
    x = run.x
    d = math.sqrt((rx - x[_P]) ** 2 + (ry - x[_P + 1]) ** 2 + (rz - x[_P + 2]) ** 2)
    qx, qy = x[_Q + 1], x[_Q + 2]
    c = 1.0 - 2.0 * (qx * qx + qy * qy)  # the (3, 3) entry of R_WB
    return d, math.acos(min(max(c, -1.0), 1.0))


@nb.njit(cache=True, nogil=True, error_model="numpy")
def step_block(
    ag_arr, cp_arr, runs, css, k, steps, prev, actions, active, i0, i1, obs, reward, parts, reason, truncated, sig,
    log, sig_log,
):  # fmt: skip
    """One agent step of environments ``i0 <= i < i1``.

    Parameters
    ----------
    ag_arr, cp_arr : numpy.ndarray
        One-element arrays of :data:`AGENT` and the cascaded PID's parameters (the nominal model).
    runs, css : numpy.ndarray
        RUN records and the inner loops' states, one per environment, advanced in place.
    k, steps : numpy.ndarray of int64
        Control periods flown and agent steps taken, per environment.
    prev, actions : numpy.ndarray, shape (N, 4)
        The previous action (replaced by this one) and this one (float, clipped here).
    active : numpy.ndarray of bool
        The environments to step (the others are left as they are).
    obs : numpy.ndarray of float32, shape (N, OBS_SIZE)
    reward : numpy.ndarray, shape (N,)
    parts : numpy.ndarray, shape (N, N_PARTS)
        The default reward's terms (:data:`PART_NAMES`).
    reason : numpy.ndarray of int64
        -1 while going on, else an index of :data:`REASONS` or :data:`LEFT_VOLUME`.
    truncated : numpy.ndarray of bool
        The time limit reached (and not terminated).
    sig, log, sig_log : numpy.ndarray
        The loop's (unused, unlogged) signal and log buffers.
    """
    ag, cp = ag_arr[0], cp_arr[0]
    a = np.empty(4)
    for i in range(i0, i1):
        if not active[i]:
            continue
        run, cs = runs[i], css[i]
        for j in range(4):
            v = actions[i, j]
            a[j] = min(max(v, -1.0), 1.0) if math.isfinite(v) else v  # NaN stays: a non-finite command
        finite = math.isfinite(a[0]) and math.isfinite(a[1]) and math.isfinite(a[2]) and math.isfinite(a[3])
        r = GOING_ON
        k0 = k[i]
        flown = 0
        for j in range(ag.periods):
            if j > 0:  # period k0 was measured at the end of the last step (or by the reset)
                measure_period(run, k0 + j)
            command_into(ag, cp, cs, a, run)
            if not finite:  # a non-finite action is a non-finite command in every mode (the mixer
                run.u[0] = math.nan  # would saturate an infinite collective to a finite one)
            r, _, _ = fly_period(run, sig, k0 + j, 0, log, sig_log, 0)
            flown = j + 1
            if r != GOING_ON:
                break
        k[i] = k0 + flown  # a step that ended early ends at the period it ended in
        steps[i] += 1
        measure_period(run, k[i])
        distance, tilt = _true_error(ag, run)
        if r == GOING_ON and not distance <= ag.max_distance_m:
            r = LEFT_VOLUME
        rate_pen = 0.0
        for j in range(4):
            rate_pen += (a[j] - prev[i, j]) ** 2 if math.isfinite(a[j]) else 0.0
        p = parts[i]
        p[0] = 1.0
        p[1] = -ag.w_distance_per_m * math.tanh(distance) if math.isfinite(distance) else 0.0
        p[2] = -ag.w_attitude_per_rad * tilt if math.isfinite(tilt) else 0.0
        p[3] = -ag.w_action_rate * rate_pen
        p[4] = ag.crash_penalty if r != GOING_ON else 0.0
        reward[i] = p[0] + p[1] + p[2] + p[3] + p[4]
        reason[i] = r
        truncated[i] = r == GOING_ON and steps[i] >= ag.max_steps
        for j in range(4):
            prev[i, j] = a[j] if math.isfinite(a[j]) else 0.0
        observe_into(ag, run, prev[i], obs[i])


@nb.njit(cache=True, nogil=True, error_model="numpy")
def reset_block(
    ag_arr, template, runs, css, k, steps, prev, which, starts, codes, factors, seeds, trim_actuators, status, obs,
):  # fmt: skip
    """Reset environments ``which``: each from ``template`` with its start position
    ``starts[i]``, its factors on the TRUE vehicle, sensors and disturbances, re-trimmed and its
    streams seeded from ``seeds[i]`` (:func:`tricopter.sim.batch_loop.setup_run`, as a batch's run),
    the inner loops zeroed, and measured at period 0; ``status[i]`` is a ``SETUP_*``."""
    ag = ag_arr[0]
    for n in range(which.shape[0]):
        i = which[n]
        runs[i] = template
        run, cs = runs[i], css[i]
        for j in range(3):
            run.x[_P + j] = starts[i, j]
        status[i] = setup_run(run, codes, factors[i], seeds[i], trim_actuators, 1.0)
        for j in range(3):
            pid_reset(cs.rate_pid[j])
        pid_reset(cs.altitude_pid)
        for j in range(4):
            run.u[j] = ag.trim[j]
            prev[i, j] = 0.0
        k[i] = 0
        steps[i] = 0
        if status[i] == SETUP_OK:
            measure_period(run, 0)
            observe_into(ag, run, prev[i], obs[i])
