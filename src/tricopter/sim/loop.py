"""The simulation loop, compiled once: sensors -> controller (held over the period) -> plant.

One control period of ``1 / control_rate_hz`` holds the command while the plant takes ``n_sub``
RK4 steps of ``dt_s``; the disturbances are sampled at the start of every plant step and held over
it. The run stops at the end, or when the command or the state is not finite, the vehicle hits
the ground too fast, or the tilt passes its limit; everything is logged once per control period
(every ``stride``-th), and the last row always holds the final state, so a diverging run keeps
everything up to that moment.

Everything a run needs and changes lives in one :data:`RUN` record (the true vehicle, the sensors,
the disturbances, the reference, the random streams, the online metrics, the state and the
scratch), so a run can be advanced in chunks (for progress bars and Ctrl-C) with exactly the
result of one call, and a batch is an array of them. The controller is the one part that differs
from kind to kind: :func:`advance_body` takes the kind's compiled ``update`` as its first argument,
and each kind compiles its own copy through a three-line wrapper (see
:mod:`tricopter.control.cascaded_pid`, and ``docs/controllers.md``)::

    @nb.njit(cache=True, nogil=True)
    def advance(run, cp, cs, sig, k0, k1, n_ctrl, stride, log, sig_log, row):
        return advance_body(update, run, cp, cs, sig, k0, k1, n_ctrl, stride, log, sig_log, row)

A Python controller (the :class:`~tricopter.control.base.Controller` protocol) runs through the same
record, a period at a time: :func:`measure_period` gives it the measurement and reference,
:func:`fly_period` applies its command (:mod:`tricopter.sim.simulator`).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from ..control.position import (
    POSITION_CONTROL,
    POSITION_LOG_SIZE,
    POSITION_STATE,
    position_control_into,
    position_log_into,
)
from ..disturbances.models import (
    DISTURBANCE,
    DISTURBANCE_STATE,
    MAX_DISTURBANCES,
    active_window,
    sample_disturbances_into,
)
from ..dynamics.integrate import plant_step_into
from ..estimation.estimator import (
    EST_LOG_SIZE,
    ESTIMATOR,
    NONE,
    estimate_output_into,
    estimator_log_into,
    estimator_step_into,
)
from ..params import VEHICLE
from ..references.setpoint import REF_SIZE, REFERENCE, reference_into
from ..references.trajectory import TRAJECTORY
from ..rotation import EULER_MEMO_SIZE, euler_from_quat_core, quat_midpoint_core
from ..sensors.flight import (
    FLIGHT_LOG_SIZE,
    FLIGHT_SENSORS,
    FLIGHT_STATE,
    direct_measurement_into,
    flight_log_into,
    sample_flight_into,
)
from ..sensors.suite import MEAS_SIZE, N_SENSOR_STREAMS, SENSOR_PARAMS, SENSOR_STATE, measure_into
from ..state import EXT_SIZE, INPUT_SIZE, Q_WB, STATE_SIZE, V_W
from ..streams import STREAM_SIZE
from .online_metrics import METRICS, fold_sample_into, fold_touchdown_into

__all__ = [
    "ESTIMATOR_STREAM",
    "EXTRA_SIZE",
    "FLIGHT",
    "LOG_ROW",
    "N_STREAMS",
    "REASONS",
    "RUN",
    "TESTBED_SENSORS",
    "advance_body",
    "derive_run",
    "final_row",
    "fly_period",
    "measure_period",
    "rows_for",
]

REASONS: tuple[str, ...] = (
    "completed",
    "nonfinite_state",
    "nonfinite_command",
    "attitude_limit",
    "ground_impact",
    "interrupted",
)
"""Why a run ended, by the code the loop returns (-1 while it goes on)."""
COMPLETED, NONFINITE_STATE, NONFINITE_COMMAND, ATTITUDE_LIMIT, GROUND_IMPACT, INTERRUPTED = range(6)
GOING_ON = -1

TESTBED_SENSORS, FLIGHT = 0, 1
"""``RUN.sensor_kind``: the test bed's direct measurements, or the flight sensors."""
EXTRA_POSITION = FLIGHT_LOG_SIZE + EST_LOG_SIZE
EXTRA_SIZE = EXTRA_POSITION + POSITION_LOG_SIZE
"""Logged channels beyond the measurement: the flight sensors' latest samples, the estimator's
``est_*`` columns, the trajectory and the position loop's (each part written when it is used)."""

ESTIMATOR_STREAM = N_SENSOR_STREAMS + MAX_DISTURBANCES
"""The estimator's own stream (its initial error): the sensor generator's child 3, last in the
array, so that choosing an estimator changes no sensor's or disturbance's sequence."""
N_STREAMS = ESTIMATOR_STREAM + 1
"""A run's random streams: the sensors' three, one per disturbance member, the estimator's."""
DISTURBANCE_STREAMS = N_SENSOR_STREAMS

RUN = np.dtype(
    [
        # timing and termination
        ("n_ctrl", "i8"),  # control periods of the whole run
        ("t_ctrl_s", "f8"),
        ("dt_s", "f8"),  # plant step
        ("n_sub", "i8"),  # plant steps per control period
        ("mount", "i8"),  # 0 free flight, 1 test bed
        ("max_tilt_rad", "f8"),
        ("ground_impact_speed_mps", "f8"),
        ("ground_z_m", "f8"),
        # derived once: sine and tangent of the tilt limit shrunk by 1e-9 (0 at >= 90 deg) for a
        # cheap inside-the-limit test, and the span of the disturbances' windows
        ("tilt_sin_safe", "f8"),
        ("tilt_tan_safe", "f8"),
        ("disturbance_from_s", "f8"),
        ("disturbance_to_s", "f8"),
        # the parts
        ("vehicle", VEHICLE),  # the TRUE vehicle
        ("sensor_kind", "i8"),  # TESTBED_SENSORS or FLIGHT
        ("sensors", SENSOR_PARAMS),
        ("sensor_state", SENSOR_STATE),
        ("flight", FLIGHT_SENSORS),
        ("flight_state", FLIGHT_STATE),
        ("estimator", ESTIMATOR),
        ("n_disturbances", "i8"),
        ("disturbances", DISTURBANCE, (MAX_DISTURBANCES,)),
        ("disturbance_state", DISTURBANCE_STATE, (MAX_DISTURBANCES,)),
        ("reference", REFERENCE),
        ("trajectory", TRAJECTORY),
        ("position", POSITION_CONTROL),  # active: the outer loop makes the inner kind's set points
        ("position_state", POSITION_STATE),
        ("streams", "u8", (N_STREAMS, STREAM_SIZE)),
        ("metrics", METRICS),
        # what changes from period to period
        ("x", "f8", (STATE_SIZE,)),  # true state
        ("u", "f8", (INPUT_SIZE,)),  # the controller's command, held
        ("u_applied", "f8", (INPUT_SIZE,)),  # the command within the actuator limits
        ("y", "f8", (MEAS_SIZE,)),
        ("ref", "f8", (REF_SIZE,)),
        ("ext", "f8", (EXT_SIZE,)),  # the disturbance input of the current plant step
        ("ext_row", "f8", (EXT_SIZE,)),  # ... and of the period's first step (logged)
        # scratch
        ("x_new", "f8", (STATE_SIZE,)),
        ("rk4", "f8", (5, STATE_SIZE)),
        ("v_before_W", "f8", (3,)),  # velocity before the plant step (for the accelerometer)
        ("a_W", "f8", (3,)),  # the plant's acceleration over the last step
        ("q_mid", "f8", (4,)),  # the attitude half-way through it
        ("euler_memo", "f8", (EULER_MEMO_SIZE,)),  # the true attitude's angles (sensors, metrics)
    ],
    align=True,
)
"""Everything one run needs and changes (see the module docstring)."""

LOG_ROW = np.dtype(
    [
        ("t_s", "f8"),
        ("state", "f8", (STATE_SIZE,)),
        ("measurement", "f8", (MEAS_SIZE,)),
        ("reference", "f8", (REF_SIZE,)),
        ("command", "f8", (INPUT_SIZE,)),
        ("applied", "f8", (INPUT_SIZE,)),
        ("external", "f8", (EXT_SIZE,)),
        ("extra", "f8", (EXTRA_SIZE,)),  # flight sensors' latest samples (zero with the test bed's)
    ],
    align=True,
)
"""One logged sample (the controller's signals go to a separate ``(rows, n_signals)`` array)."""

_Q, _V = Q_WB.start, V_W.start


def rows_for(n_ctrl: int, stride: int) -> int:
    """Log rows of a run of ``n_ctrl`` periods logged every ``stride`` (0: none)."""
    return 0 if stride <= 0 else (n_ctrl - 1) // stride + 2


@nb.njit(cache=True, inline="always")
def _tilt_exceeded(x, max_tilt, sin_safe, tan_safe):
    """``|roll| > max_tilt or |pitch| > max_tilt``; the ``asin``/``atan2`` are skipped when a cheap
    test with a 1e-9 margin (``sin_safe``, ``tan_safe``: sine and tangent of the limit shrunk by
    it, 0 when the limit is >= 90 deg) already shows both angles inside."""
    w, qx, qy, qz = x[_Q], x[_Q + 1], x[_Q + 2], x[_Q + 3]
    sin_pitch = 2.0 * (w * qy - qz * qx)
    num = 2.0 * (w * qx + qy * qz)
    den = 1.0 - 2.0 * (qx * qx + qy * qy)
    if abs(sin_pitch) < sin_safe and den > 0.0 and abs(num) < tan_safe * den:
        return False
    roll, pitch, _ = euler_from_quat_core(w, qx, qy, qz)
    return abs(roll) > max_tilt or abs(pitch) > max_tilt


@nb.njit(cache=True, inline="always")
def _sample(run, t, lo, hi, ext):
    """The disturbances at ``t`` (zero without drawing outside every member's window)."""
    if t <= lo or t >= hi:
        for i in range(EXT_SIZE):
            ext[i] = 0.0
    else:
        sample_disturbances_into(
            t, run.n_disturbances, run.disturbances, run.disturbance_state, run.streams[DISTURBANCE_STREAMS:], ext
        )


@nb.njit(cache=True, inline="always")
def _log(run, t, sig, stride, k, log, sig_log, row):
    if stride > 0 and k % stride == 0:
        r = log[row]
        r.t_s = t
        r.state[:] = run.x
        r.measurement[:] = run.y
        r.reference[:] = run.ref
        r.command[:] = run.u
        r.applied[:] = run.u_applied
        r.external[:] = run.ext_row
        _log_extra(run, r.extra)
        sig_log[row, :] = sig
        return row + 1
    return row


@nb.njit(cache=True, inline="always")
def _saturate(run):
    p = run.vehicle
    if run.position.active and run.position_state.landed:  # a mission is over: the motors idle
        for i in range(3):
            run.u[i] = p.speed_min_radps
        run.u[3] = 0.0
    for i in range(3):
        run.u_applied[i] = min(max(run.u[i], p.speed_min_radps), p.speed_max_radps)
    run.u_applied[3] = min(max(run.u[3], -p.tilt_max_rad), p.tilt_max_rad)


@nb.njit(cache=True)
def derive_run(run):
    """Fill the derived fields of a packed run (after its limits and disturbances are set)."""
    safe = run.max_tilt_rad * (1.0 - 1e-9)
    run.tilt_sin_safe = math.sin(safe) if safe < 0.5 * math.pi else 0.0
    run.tilt_tan_safe = math.tan(safe) if safe < 0.5 * math.pi else 0.0
    run.disturbance_from_s, run.disturbance_to_s = active_window(run.n_disturbances, run.disturbances)


@nb.njit(cache=True, inline="always")
def _log_extra(run, extra):
    if run.sensor_kind == FLIGHT:
        flight_log_into(run.flight_state, extra[:FLIGHT_LOG_SIZE])
        if run.estimator.kind != NONE:
            estimator_log_into(run.estimator, extra[FLIGHT_LOG_SIZE:EXTRA_POSITION])
    if run.position.active:
        position_log_into(run.position_state, extra[EXTRA_POSITION:])


@nb.njit(cache=True, inline="always")
def _reference(run, t):
    """The inner kind's set points at ``t``: the schedule's, or the position loop's from the
    trajectory and the estimate (after :func:`_measure`)."""
    if run.position.active:
        position_control_into(run.position, run.position_state, run.trajectory, t, run.y, run.u, run.ref)
    else:
        reference_into(t, run.reference, run.ref)


@nb.njit(cache=True, inline="always")
def _measure(run):
    """What the controller sees now: the test bed's sensors sampled, or the flight sensors' latest
    samples (taken on their own clocks in :func:`fly_period`)."""
    if run.sensor_kind == FLIGHT and run.estimator.kind != NONE:
        estimate_output_into(run.estimator, run.y)
    elif run.sensor_kind == FLIGHT:
        direct_measurement_into(run.flight, run.flight_state, run.y)
    else:
        measure_into(run.x, run.sensors, run.sensor_state, run.streams[:N_SENSOR_STREAMS], run.y, run.euler_memo)


@nb.njit(cache=True, error_model="numpy")
def measure_period(run, k):
    """The measurement and reference at the start of period ``k`` into ``run.y`` and ``run.ref``."""
    _measure(run)
    _reference(run, k * run.t_ctrl_s)


@nb.njit(cache=True, inline="always")
def _mid_step(run):
    """The plant's acceleration over the step just taken, ``(v - v_before) / dt``, and the attitude
    half-way through it (the normalised mean of the quaternions before and after), for the IMU."""
    for i in range(3):
        run.a_W[i] = (run.x[_V + i] - run.v_before_W[i]) / run.dt_s
    q, x = run.q_mid, run.x
    q[0], q[1], q[2], q[3] = quat_midpoint_core(q[0], q[1], q[2], q[3], x[_Q], x[_Q + 1], x[_Q + 2], x[_Q + 3])


@nb.njit(cache=True, error_model="numpy")
def fly_period(run, sig, k, stride, log, sig_log, row):
    """Period ``k`` with the command in ``run.u`` (after :func:`measure_period` and the controller):
    log it, fold it into the metrics, and take the plant steps.

    Returns
    -------
    reason : int
        -1 while the run goes on, else an index of :data:`REASONS`.
    t_end : float
    row : int
        Rows written so far.
    """
    t = k * run.t_ctrl_s
    lo, hi = run.disturbance_from_s, run.disturbance_to_s
    _saturate(run)
    _sample(run, t, lo, hi, run.ext)
    run.ext_row[:] = run.ext
    row = _log(run, t, sig, stride, k, log, sig_log, row)
    fold_sample_into(run.metrics, t, run.x, run.y, run.ref, sig, run.position_state.traj, run.euler_memo)
    for i in range(INPUT_SIZE):
        if not math.isfinite(run.u[i]):
            return NONFINITE_COMMAND, t, row
    flight = run.sensor_kind == FLIGHT
    for j in range(run.n_sub):
        if j:
            _sample(run, t + j * run.dt_s, lo, hi, run.ext)
        if flight:
            for i in range(3):
                run.v_before_W[i] = run.x[_V + i]
            for i in range(4):
                run.q_mid[i] = run.x[_Q + i]
        finite, impact = plant_step_into(
            run.x, run.u, run.vehicle, run.ext, run.dt_s, run.mount, run.ground_z_m, run.x_new, run.rk4
        )
        t_now = t + (j + 1) * run.dt_s
        if not finite:
            return NONFINITE_STATE, t_now, row
        if flight:
            _mid_step(run)
            new = sample_flight_into(
                run.flight, run.flight_state, run.streams[:N_SENSOR_STREAMS], t_now, run.x, run.a_W, run.q_mid
            )
            estimator_step_into(run.estimator, run.flight_state, new)
        fold_touchdown_into(run.metrics, impact)
        if impact > run.ground_impact_speed_mps:
            return GROUND_IMPACT, t_now, row
        if _tilt_exceeded(run.x, run.max_tilt_rad, run.tilt_sin_safe, run.tilt_tan_safe):
            return ATTITUDE_LIMIT, t_now, row
    return GOING_ON, (k + 1) * run.t_ctrl_s, row


@nb.njit(cache=True, error_model="numpy")
def final_row(run, sig, reason, t_end, stride, log, sig_log, row):
    """The final row of a run that ended with ``reason`` at ``t_end``: the state there with its
    measurement and reference; the command and signals held; the disturbance sampled at the end
    only if the run completed. (A run that ended on a non-finite command has logged that command
    as its last row already.) Returns the rows written."""
    if reason == NONFINITE_COMMAND:
        return row
    _measure(run)
    _reference(run, t_end)
    if reason == COMPLETED:
        members, states, streams = run.disturbances, run.disturbance_state, run.streams[DISTURBANCE_STREAMS:]
        sample_disturbances_into(t_end, run.n_disturbances, members, states, streams, run.ext_row)
    if stride > 0:
        r = log[row]
        r.t_s = t_end
        r.state[:] = run.x
        r.measurement[:] = run.y
        r.reference[:] = run.ref
        r.command[:] = run.u
        r.applied[:] = run.u_applied
        r.external[:] = run.ext_row
        _log_extra(run, r.extra)
        sig_log[row, :] = sig
        row += 1
    fold_sample_into(run.metrics, t_end, run.x, run.y, run.ref, sig, run.position_state.traj, run.euler_memo)
    return row


@nb.njit(cache=True, inline="always")
def advance_body(update, run, cp, cs, sig, k0, k1, n_ctrl, stride, log, sig_log, row):
    """Run control periods ``k0 <= k < k1`` of a run of ``n_ctrl`` periods with the compiled
    controller ``update(t_s, y, ref, cp, cs, u_out, sig_out)``, and write the final row when the
    run ends (``advance_body(..., k, k, k, ...)`` ends a run at period ``k``).

    Parameters
    ----------
    update : compiled function
        The controller kind's update.
    run : numpy.record
        :data:`RUN`, advanced in place.
    cp, cs : numpy.record
        The controller's parameters and state (``cs`` advanced).
    sig : numpy.ndarray
        The controller's signals of its last update (held between updates).
    k0, k1, n_ctrl : int
    stride : int
        Log every ``stride``-th period (0: no rows, but every sample still folds into the metrics).
    log, sig_log : numpy.ndarray
        :data:`LOG_ROW` rows and ``(rows, n_signals)`` signals, from row ``row`` on.
    row : int

    Returns
    -------
    reason : int
        -1 while the run goes on, else an index of :data:`REASONS`.
    t_end : float
    row : int
        Rows written so far.
    """
    reason = GOING_ON
    t_end = n_ctrl * run.t_ctrl_s
    for k in range(k0, k1):
        measure_period(run, k)
        update(k * run.t_ctrl_s, run.y, run.ref, cp, cs, run.u, sig)
        reason, t_end, row = fly_period(run, sig, k, stride, log, sig_log, row)
        if reason != GOING_ON:
            break
    if reason == GOING_ON and k1 >= n_ctrl:
        reason, t_end = COMPLETED, n_ctrl * run.t_ctrl_s
    if reason != GOING_ON:
        row = final_row(run, sig, reason, t_end, stride, log, sig_log, row)
    return reason, t_end, row
