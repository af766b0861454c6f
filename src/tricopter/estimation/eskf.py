"""An error-state (multiplicative) extended Kalman filter for a multirotor, on a delayed fusion horizon.

The filter follows Solà, *Quaternion kinematics for the error-state Kalman filter* (2017), in its
local-error form, and the delayed-horizon structure of PX4 EKF2 / ArduPilot EKF3.

Conventions
    World W z up (``g_W = [0, 0, -g]``), body B x forward, y left, z up; ``q_WB = [w, x, y, z]``
    rotates body vectors into W. The gyro measures ``w_B + b_g + n`` (rad/s), the accelerometer the
    specific force ``f_B = R^T (a_W - g_W) + b_a + n`` (m/s^2; ``[0, 0, +g]`` at rest, level).
Nominal state
    ``p_W`` (m), ``v_W`` (m/s), ``q_WB``, ``b_g`` (rad/s), ``b_a`` (m/s^2).
Error state (15, :data:`ERR_SIZE`; slices ``ERR_*``)
    ``[dp, dv, dtheta, dbg, dba]``, with the attitude error local (in B): ``q_true = q_hat ⊗
    exp(dtheta)``. Its covariance ``P`` is 15 x 15.
Propagation (at the filter rate, from down-sampled IMU deltas)
    Each interval between two IMU samples gives raw (uncorrected) deltas, second order in the
    step: the rotation vector ``phi = (w0 + w1) dt / 2 + (w0 x w1) dt^2 / 12`` (trapezoid plus the
    coning term, exact to third order for a linearly varying rate), and the velocity and position
    increments in the frame at the interval's start, ``dv = (f0 + R(phi) f1) dt / 2`` and
    ``dp = (f0 / 3 + R(phi) f1 / 6) dt^2`` (exact for a linear specific force). A sample stamped
    with the reset time starts the integration (it is the first end point); otherwise the first
    interval uses its end sample alone. The down-sampler composes ``imu_per_filter`` intervals
    into one delta of the filter period (PX4 EKF2's and ArduPilot EKF3's down-sampled delta angles
    and velocities): ``dp += dv dt_k + R(Phi) dp_k``, ``dv += R(Phi) dv_k`` and the rotation vector
    ``Phi <- Phi + phi + Phi x phi / 2 + (Phi x (Phi x phi) + phi x (phi x Phi)) / 12`` (the
    Baker-Campbell-Hausdorff series to third order; exact for a fixed axis). A delta of length
    ``T`` moves the state, with the bias estimates applied to first order: ``phi_c = Phi - b_g T``,
    ``dv_c = dv - b_a T - (phi_c x b_a) T / 2 - (b_g x dv) T / 2``, ``dp_c = dp - b_a T^2 / 2``;
    ``p += v T + R dp_c + g_W T^2 / 2``, ``v += R dv_c + g_W T``, ``q <- q ⊗ exp(phi_c)``. With
    ``imu_per_filter = 1`` (the filter at the IMU rate) this is the IMU-rate strapdown. The
    covariance follows ``P <- F P F^T + Q`` once per delta with Solà's first-order transition
    (local error): ``Fpv = I T``, ``Fvθ = -R [f]x T``, ``Fvba = -R T``, ``Fθθ = R(phi_c)^T``,
    ``Fθbg = -I T``, with ``R`` the attitude at the start of the step and ``f = dv_c / T`` the
    mean bias-corrected specific force; ``Q`` is the diagonal of ``density^2 T`` (gyro and
    accelerometer white noise; isotropic, so ``R Q R^T = Q``) and ``walk^2 T`` (bias random
    walks). ``F P F^T`` is computed in place as 3 x 3 block row operations followed by the same
    column operations, touching only the blocks of ``F`` that differ from the identity (about 800
    multiply-adds; measured 2.5x faster than a dense ``F @ P @ F.T`` in compiled code): the column
    operations on the rows of ``p``, ``v`` and ``theta`` only (the bias rows are the transpose of
    the bias columns the row operations made), then that block is symmetrized. At the default
    100 Hz filter rate (500 Hz IMU) the covariance is
    propagated five times less often than the samples arrive.
Measurements (sensor codes)
    :data:`POSITION` ``p_W`` (3), :data:`VELOCITY` ``v_W`` (3), :data:`BARO` altitude ``z`` (1),
    :data:`HEADING` the Z-Y-X yaw (1; innovation wrapped to ``(-pi, pi]``; its row of ``H`` is the
    derivative of ``atan2(R10, R00)`` under ``R <- R (I + [dtheta]x)``). Each vector is fused by
    sequential scalar updates in the symmetric form ``P <- P - u u^T / S`` (``u = P h^T``, which
    equals the Joseph form for the optimal gain and is symmetric by construction), with the
    innovation of each scalar corrected by the error already estimated from the vector's earlier
    axes (so the sequence equals the batch update). The queued samples one filter step reaches are
    fused together: those of one sensor share their rows of ``H`` and are fused as one update, the
    mean of their innovations with each axis's noise variance divided by their number (the batch
    update of the stacked samples), and the error of every sensor fused there is injected into the
    nominal state once and reset, which makes them one batch update. A sample fused on arrival (the
    filter already at its grid time) or late is an update and an injection of its own. So a
    200 Hz position source with a 5 ms latency costs a 100 Hz filter on a 10 ms horizon one update
    per step; with a latency of a whole number of filter periods (0, 10 ms) every other sample
    arrives when the filter is at its grid time and is fused at once, as before. The covariance reset
    Jacobian ``G = blockdiag(I, I, I - [dtheta / 2]x, I, I)`` **is applied** (``P <- G P G^T``:
    the covariance of the new attitude error is expressed about the corrected attitude).
Innovation gate
    Before fusing, each sample's test ratio ``nu^2 / (gate_sigma^2 S)`` is computed per axis with
    the prior covariance, or, after other sensors fused at the same grid time, with their posterior
    and the innovation about their error (the PX4 convention: above 1 fails); if any axis fails, or the value is
    not finite, the whole sample is rejected and counted in ``rejected[sensor]``. The largest
    ratios of the samples last gated together are kept in ``test_ratio[sensor]`` for logging.
Alignment phase (``align_s`` after a reset; 0 by default)
    A first-order error model is a poor guide while the attitude is tens of degrees off: the part
    of the specific-force error along the estimated thrust axis is second order in ``dtheta``, so a
    filter that learns its biases from the first sample absorbs it into ``b_a`` and ``b_g``, turns
    overconfident, and its gate then locks the aiding out (a start 30° off in roll, pitch and yaw
    is lost that way). During the alignment phase, as PX4 EKF2 inhibits bias learning until its
    tilt is aligned, the biases are *considered* rather than estimated (Schmidt-Kalman: their gain
    rows are zero, their own covariance block is left as it is, the cross-covariances are updated)
    and the gate is open. About 3 s brings such a start within 1° (``tests/test_eskf.py``).
Delayed fusion horizon
    The filter's state lives at ``t_s = t_now - delay_s`` (``delay_s`` rounded up to whole filter
    periods, :data:`IMU_BUFFER_CAPACITY` - 1 at most), on the filter's grid. Each completed delta
    is pushed into a ring buffer; the delta that falls out of the horizon propagates the filter. A
    measurement is handed over with its *sample* time when it becomes available and is fused at
    the grid time at or just before that time: at once if the filter is there (or past it), else
    queued (a ring of :data:`MEAS_QUEUE_CAPACITY` per sensor; a full ring drops its oldest,
    counted in ``dropped``) until the filter reaches the step that contains it. One a full filter
    period or more behind the filter's time (its latency exceeds ``delay_s``) is counted in
    ``late``. Every measurement's prediction is moved from the filter's time to its own sample
    time, ``dt = t_s - t_sample`` (negative before it): position and altitude by ``-v dt + a
    dt^2 / 2``, velocity by ``-a dt``, the heading by ``-rate dt`` with the rate ``(sin(roll) w_y +
    cos(roll) w_z) / cos(pitch)``, ``a`` and ``w`` the means of the last filter step. So a
    correction reaches the output no later than ``delay_s`` after its sample was taken, whatever
    the filter rate (with the filter at the IMU rate and the samples on the IMU's grid, ``dt = 0``).
Output predictor (at the IMU rate)
    The current-time estimate is the filter's state propagated through the buffered deltas and the
    down-sampler's partial one with the same step. It is recomputed from the filter's state after
    every correction (``delay_steps + 1`` steps at most) and otherwise stepped with each new
    sample's own interval; between corrections the two propagate the same samples, so the output is
    a re-propagation of the filter's state at all times (PX4's complementary output observer
    would be smoother; the recomputation costs about a microsecond and has no tuning).

Everything per sample is compiled (``numba``) and works on two records: :data:`ESKF_PARAMS` (built
by :func:`eskf_params`) and :data:`ESKF_STATE` (``tricopter.params.new_record(ESKF_STATE)``, set by
:func:`eskf_reset_into`). The controller-facing output is the MEAS layout of
:mod:`tricopter.sensors.suite`: ``[roll, pitch, yaw, w_B (gyro - b_g), p_W, v_W]``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numba as nb
import numpy as np

from ..errors import ParameterError, ValidationIssue
from ..params import new_record
from ..rotation import euler_from_quat_core, quat_exp_core, quat_mul_core, rotmat_core, wrap_angle_core
from ..sensors.suite import MEAS_EULER, MEAS_P_W, MEAS_V_W, MEAS_W_B

__all__ = [
    "BARO",
    "ERR_BA",
    "ERR_BG",
    "ERR_P",
    "ERR_SIZE",
    "ERR_THETA",
    "ERR_V",
    "ESKF_LOG_NAMES",
    "ESKF_LOG_SIZE",
    "ESKF_PARAMS",
    "ESKF_STATE",
    "HEADING",
    "IMU_BUFFER_CAPACITY",
    "MEAS_QUEUE_CAPACITY",
    "N_SENSORS",
    "POSITION",
    "SENSOR_NAMES",
    "SENSOR_SIZES",
    "VELOCITY",
    "eskf_imu_into",
    "eskf_log_into",
    "eskf_measure_into",
    "eskf_output_into",
    "eskf_params",
    "eskf_reset_into",
    "imu_samples_per_filter_step",
    "whole_fractions",
]

POSITION, VELOCITY, BARO, HEADING = 0, 1, 2, 3
"""Sensor codes of :func:`eskf_measure_into` (indices of the per-sensor arrays of the state)."""
N_SENSORS = 4
SENSOR_NAMES = ("position", "velocity", "baro", "heading")
SENSOR_SIZES = (3, 3, 1, 1)
"""Values of a measurement of each sensor (``value[:size]``)."""
_MAX_MEAS = 3

ERR_P = slice(0, 3)
ERR_V = slice(3, 6)
ERR_THETA = slice(6, 9)
ERR_BG = slice(9, 12)
ERR_BA = slice(12, 15)
ERR_SIZE = 15
_DP, _DV, _DT, _DBG, _DBA = ERR_P.start, ERR_V.start, ERR_THETA.start, ERR_BG.start, ERR_BA.start

IMU_BUFFER_CAPACITY = 128
"""IMU samples the delayed horizon can hold: ``delay_steps <= IMU_BUFFER_CAPACITY - 1``."""
MEAS_QUEUE_CAPACITY = 32
"""Measurements of one sensor that can wait for the horizon: ``rate delay_s`` must stay below it."""

_EULER, _W_B, _P_W, _V_W = MEAS_EULER.start, MEAS_W_B.start, MEAS_P_W.start, MEAS_V_W.start
_EPS_S = 1e-9  # a time reached within rounding
_MIN_YAW_DEN = 1e-8  # cos(pitch)^2 below this: heading undefined (gimbal lock), not fused

ESKF_PARAMS = np.dtype(
    [
        ("imu_period_s", "f8"),  # nominal; the steps use the samples' own time stamps
        ("filter_period_s", "f8"),  # imu_per_filter IMU periods
        ("imu_per_filter", "i8"),  # IMU intervals composed into one delta of the filter
        ("gravity_mps2", "f8"),
        ("gyro_noise_density_radps_rthz", "f8"),
        ("accel_noise_density_mps2_rthz", "f8"),
        ("gyro_bias_walk_radps_rts", "f8"),
        ("accel_bias_walk_mps2_rts", "f8"),
        ("position_std_m", "f8", (3,)),
        ("velocity_std_mps", "f8", (3,)),
        ("baro_std_m", "f8"),
        ("heading_std_rad", "f8"),
        ("gate_sigma", "f8"),
        ("align_s", "f8"),  # after a reset: no gate, biases not learned
        ("delay_s", "f8"),  # delay_steps filter periods
        ("delay_steps", "i8"),
    ],
    align=True,
)
"""The filter's parameters (SI; :func:`eskf_params` builds and validates them)."""

ESKF_STATE = np.dtype(
    [
        # the filter on the delayed horizon
        ("t_s", "f8"),
        ("p_W", "f8", (3,)),  # m
        ("v_W", "f8", (3,)),  # m/s
        ("q_WB", "f8", (4,)),
        ("b_g", "f8", (3,)),  # rad/s
        ("b_a", "f8", (3,)),  # m/s^2
        ("P", "f8", (ERR_SIZE, ERR_SIZE)),
        ("acc_W_last", "f8", (3,)),  # the mean a_W (m/s^2) of the last filter step (take-backs)
        ("w_B_last", "f8", (3,)),  # its mean bias-corrected body rate (rad/s)
        # the down-sampler: the last IMU sample and the delta being composed
        ("last_gyro_radps", "f8", (3,)),
        ("last_accel_mps2", "f8", (3,)),
        ("has_last", "i8"),
        ("part_dt_s", "f8"),
        ("part_phi", "f8", (3,)),
        ("part_dv", "f8", (3,)),
        ("part_dp", "f8", (3,)),
        ("part_count", "i8"),
        # completed deltas inside the horizon (a ring, oldest at buf_head)
        ("buf_t_s", "f8", (IMU_BUFFER_CAPACITY,)),  # the end of each delta
        ("buf_dt_s", "f8", (IMU_BUFFER_CAPACITY,)),
        ("buf_phi", "f8", (IMU_BUFFER_CAPACITY, 3)),
        ("buf_dv", "f8", (IMU_BUFFER_CAPACITY, 3)),
        ("buf_dp", "f8", (IMU_BUFFER_CAPACITY, 3)),
        ("buf_head", "i8"),
        ("buf_count", "i8"),
        # the output predictor: the current-time estimate
        ("out_t_s", "f8"),
        ("out_p_W", "f8", (3,)),
        ("out_v_W", "f8", (3,)),
        ("out_q_WB", "f8", (4,)),
        ("gyro_latest_radps", "f8", (3,)),
        # measurements waiting for the horizon (a ring per sensor)
        ("queue_t_s", "f8", (N_SENSORS, MEAS_QUEUE_CAPACITY)),
        ("queue_value", "f8", (N_SENSORS, MEAS_QUEUE_CAPACITY, _MAX_MEAS)),
        ("queue_head", "i8", (N_SENSORS,)),
        ("queue_count", "i8", (N_SENSORS,)),
        # bookkeeping
        ("fused", "i8", (N_SENSORS,)),
        ("rejected", "i8", (N_SENSORS,)),
        ("late", "i8", (N_SENSORS,)),
        ("dropped", "i8", (N_SENSORS,)),
        ("imu_skipped", "i8"),
        ("align_until_s", "f8"),  # the alignment ends when the delayed filter reaches it
        ("test_ratio", "f8", (N_SENSORS, _MAX_MEAS)),  # the largest nu^2 / (gate^2 S) of the samples last gated
        # scratch of the propagation and the updates (no allocation on the IMU's path)
        ("work_F", "f8", (3, 3, 3)),
        ("work_delta", "f8", (10,)),  # one interval's [dt, phi, dv, dp]
        ("work_h", "f8", (_MAX_MEAS, ERR_SIZE)),
        ("work_nu", "f8", (_MAX_MEAS,)),  # the sum of the accepted innovations
        ("work_nu_k", "f8", (_MAX_MEAS,)),  # one sample's
        ("work_s", "f8", (_MAX_MEAS,)),  # each axis's innovation variance
        ("work_values", "f8", (MEAS_QUEUE_CAPACITY, _MAX_MEAS)),  # the samples fused together
        ("work_t_s", "f8", (MEAS_QUEUE_CAPACITY,)),
        ("work_r", "f8", (_MAX_MEAS,)),
        ("work_dx", "f8", (ERR_SIZE,)),
        ("work_u", "f8", (ERR_SIZE,)),
        ("work_idx", "i8", (ERR_SIZE,)),
    ],
    align=True,
)
"""The filter's state: the delayed filter, the down-sampler, the buffer of deltas, the output
predictor, the measurement queues and counters."""

_AXES = ("x", "y", "z")
ESKF_LOG_NAMES: tuple[str, ...] = (
    *(f"est_p_W_{a}_m" for a in _AXES),
    *(f"est_v_W_{a}_mps" for a in _AXES),
    "est_roll_rad",
    "est_pitch_rad",
    "est_yaw_rad",
    *(f"est_b_g_{a}_radps" for a in _AXES),
    *(f"est_b_a_{a}_mps2" for a in _AXES),
    *(f"est_sigma_p_W_{a}_m" for a in _AXES),
    *(f"est_sigma_v_W_{a}_mps" for a in _AXES),
    *(f"est_sigma_theta_{a}_rad" for a in _AXES),
    *(f"est_sigma_b_g_{a}_radps" for a in _AXES),
    *(f"est_sigma_b_a_{a}_mps2" for a in _AXES),
    *(f"est_rejected_{s}" for s in SENSOR_NAMES),
    *(f"est_test_ratio_{s}" for s in SENSOR_NAMES),
)
"""Logged columns (:func:`eskf_log_into`): the current-time estimate, the biases, the 1-sigma of
the delayed filter's 15 error states (attitude: the body-frame error ``dtheta``), the rejected
measurement samples per sensor and the largest test ratio of each sensor's samples last gated."""
ESKF_LOG_SIZE = len(ESKF_LOG_NAMES)
_LOG_SIGMA = ESKF_LOG_NAMES.index("est_sigma_p_W_x_m")
_LOG_REJECTED = ESKF_LOG_NAMES.index("est_rejected_position")
_LOG_RATIO = ESKF_LOG_NAMES.index("est_test_ratio_position")


# -- parameters ------------------------------------------------------------------------------------
def _issue(key: str, message: str, value) -> ParameterError:
    return ParameterError(ValidationIssue(f"eskf.{key}", f"{message}, got {value!r}"))


def _number(key: str, value) -> float:
    try:
        return float(value)
    except (TypeError, ValueError):
        raise _issue(key, "must be a number", value) from None


def _positive(key: str, value: float, allow_inf: bool = False) -> float:
    v = _number(key, value)
    if not (v > 0.0) or (math.isinf(v) and not allow_inf):
        raise _issue(key, "must be > 0 and finite" if not allow_inf else "must be > 0", value)
    return v


def _non_negative(key: str, value: float) -> float:
    v = _number(key, value)
    if not (0.0 <= v < math.inf):
        raise _issue(key, "must be >= 0 and finite", value)
    return v


def _per_axis(key: str, value: float | Sequence[float]) -> tuple[float, float, float]:
    try:
        a = np.atleast_1d(np.asarray(value, dtype=float))
    except (TypeError, ValueError):
        raise _issue(key, "must be a number or 3 numbers (x, y, z)", value) from None
    if a.shape == (1,):
        a = np.repeat(a, 3)
    if a.shape != (3,):
        raise _issue(key, "must be a number or 3 numbers (x, y, z)", value)
    return tuple(_positive(f"{key}[{i}]", a[i]) for i in range(3))


def imu_samples_per_filter_step(imu_rate_hz: float, filter_rate_hz: float) -> int | None:
    """``imu_rate_hz / filter_rate_hz`` when it is a whole number >= 1 (to 1e-9), else None."""
    ratio = imu_rate_hz / filter_rate_hz
    per = round(ratio)
    return per if per >= 1 and abs(ratio - per) <= 1e-9 * ratio else None


def whole_fractions(imu_rate_hz: float, n: int = 5) -> str:
    """The first ``n`` filter rates an IMU rate allows, for messages: ``"500, 250, 166.667, ..."``."""
    return ", ".join(f"{imu_rate_hz / k:g}" for k in range(1, n + 1))


def eskf_params(
    *,
    imu_rate_hz: float,
    gyro_noise_density_radps_rthz: float,
    accel_noise_density_mps2_rthz: float,
    gyro_bias_walk_radps_rts: float,
    accel_bias_walk_mps2_rts: float,
    position_std_m: float | Sequence[float],
    velocity_std_mps: float | Sequence[float],
    baro_std_m: float,
    heading_std_rad: float,
    gate_sigma: float = 5.0,
    align_s: float = 0.0,
    delay_s: float = 0.0,
    gravity_mps2: float = 9.80665,
    filter_rate_hz: float | None = None,
) -> np.record:
    """The :data:`ESKF_PARAMS` record of the filter's own model (SI units), validated.

    Parameters
    ----------
    imu_rate_hz : float
        Nominal IMU rate (Hz).
    gyro_noise_density_radps_rthz, accel_noise_density_mps2_rthz : float
        White-noise densities the filter assumes (rad/s/sqrt(Hz), m/s^2/sqrt(Hz)); ``>= 0``.
    gyro_bias_walk_radps_rts, accel_bias_walk_mps2_rts : float
        Bias random-walk intensities (rad/s/sqrt(s), m/s^2/sqrt(s)); ``>= 0``.
    position_std_m, velocity_std_mps : float or sequence of 3 float
        Measurement noise std of each axis (m, m/s), one number for all three or ``(x, y, z)``.
    baro_std_m, heading_std_rad : float
        Measurement noise std of the barometric altitude (m) and of the heading (rad).
    gate_sigma : float
        Innovation gate in standard deviations (``inf``: no gate).
    align_s : float
        Length of the alignment phase after a reset (s, ``>= 0``): no gate, biases not learned.
    delay_s : float
        The fusion horizon's delay (s): the largest latency of the sensors fused. Rounded up to
        whole filter periods; at most ``IMU_BUFFER_CAPACITY - 1`` periods.
    gravity_mps2 : float
        Magnitude of gravity (m/s^2).
    filter_rate_hz : float, optional
        The rate (Hz) of the delayed filter's steps (state and covariance), a whole fraction of the
        IMU rate (``imu_rate_hz / filter_rate_hz`` an integer); the output predictor always runs at
        the IMU rate. ``None``: the IMU rate.

    Returns
    -------
    numpy.record
        An :data:`ESKF_PARAMS` record.

    Raises
    ------
    tricopter.errors.ParameterError
        (a ``ValueError``) naming the bad key, e.g. ``eskf.baro_std_m must be > 0 and finite, got 0``.
    """
    rate = _positive("imu_rate_hz", imu_rate_hz)
    ep = new_record(ESKF_PARAMS)
    ep.imu_period_s = 1.0 / rate
    f_rate = rate if filter_rate_hz is None else _positive("filter_rate_hz", filter_rate_hz)
    per = imu_samples_per_filter_step(rate, f_rate)
    if per is None:
        message = f"must be the IMU rate {rate:g} Hz divided by a whole number ({whole_fractions(rate)}, ...)"
        raise _issue("filter_rate_hz", message, filter_rate_hz)
    ep.imu_per_filter = per
    ep.filter_period_s = per / rate
    ep.gravity_mps2 = _positive("gravity_mps2", gravity_mps2)
    ep.gyro_noise_density_radps_rthz = _non_negative("gyro_noise_density_radps_rthz", gyro_noise_density_radps_rthz)
    ep.accel_noise_density_mps2_rthz = _non_negative("accel_noise_density_mps2_rthz", accel_noise_density_mps2_rthz)
    ep.gyro_bias_walk_radps_rts = _non_negative("gyro_bias_walk_radps_rts", gyro_bias_walk_radps_rts)
    ep.accel_bias_walk_mps2_rts = _non_negative("accel_bias_walk_mps2_rts", accel_bias_walk_mps2_rts)
    ep.position_std_m[:] = _per_axis("position_std_m", position_std_m)
    ep.velocity_std_mps[:] = _per_axis("velocity_std_mps", velocity_std_mps)
    ep.baro_std_m = _positive("baro_std_m", baro_std_m)
    ep.heading_std_rad = _positive("heading_std_rad", heading_std_rad)
    ep.gate_sigma = _positive("gate_sigma", gate_sigma, allow_inf=True)
    ep.align_s = _non_negative("align_s", align_s)
    delay = _non_negative("delay_s", delay_s)
    steps = math.ceil(delay * f_rate - 1e-6)  # 0.1 s at 500 Hz is 50 periods, not 51
    if steps > IMU_BUFFER_CAPACITY - 1:
        limit = (IMU_BUFFER_CAPACITY - 1) / f_rate
        periods = "IMU periods" if per == 1 else "filter periods"
        raise _issue("delay_s", f"must be <= {limit:g} s ({IMU_BUFFER_CAPACITY - 1} {periods} at {f_rate:g} Hz)", delay)
    ep.delay_steps = steps
    ep.delay_s = steps / f_rate
    return ep


# -- quaternion and delta kernels -------------------------------------------------------------------
@nb.njit(cache=True, inline="always")
def _rotate_by_into(q, x, y, z):
    """``q <- normalize(q ⊗ exp([x, y, z]))`` in place."""
    dw, dx, dy, dz = quat_exp_core(x, y, z)
    w, qx, qy, qz = quat_mul_core(q[0], q[1], q[2], q[3], dw, dx, dy, dz)
    n = 1.0 / math.sqrt(w * w + qx * qx + qy * qy + qz * qz)
    q[0], q[1], q[2], q[3] = w * n, qx * n, qy * n, qz * n


@nb.njit(cache=True, inline="always")
def _cross(ax, ay, az, bx, by, bz):
    return ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx


@nb.njit(cache=True, inline="always")
def _rodrigues(px, py, pz):
    """``(sin t / t, (1 - cos t) / t^2)`` of the rotation vector's angle ``t``; by their series to
    ``t^6`` below ``t^2 = 1e-3`` (the next terms are below 1e-19)."""
    t2 = px * px + py * py + pz * pz
    if t2 < 1e-3:
        a = 1.0 - t2 * (1.0 / 6.0 - t2 * (1.0 / 120.0 - t2 / 5040.0))
        b = 0.5 - t2 * (1.0 / 24.0 - t2 * (1.0 / 720.0 - t2 / 40320.0))
        return a, b
    t = math.sqrt(t2)
    h = math.sin(0.5 * t) / t
    return math.sin(t) / t, 2.0 * h * h


@nb.njit(cache=True, inline="always")
def _rotated(px, py, pz, x, y, z):
    """``R(exp([px, py, pz])) [x, y, z]`` (Rodrigues)."""
    a, b = _rodrigues(px, py, pz)
    return _rotated_ab(px, py, pz, a, b, x, y, z)


@nb.njit(cache=True, inline="always")
def _rotated_ab(px, py, pz, a, b, x, y, z):
    """``v + a (phi x v) + b (phi x (phi x v))`` with :func:`_rodrigues`' ``a``, ``b`` of ``phi``."""
    cx, cy, cz = _cross(px, py, pz, x, y, z)
    dx, dy, dz = _cross(px, py, pz, cx, cy, cz)
    return x + a * cx + b * dx, y + a * cy + b * dy, z + a * cz + b * dz


@nb.njit(cache=True)
def _interval_delta_into(gyro0, accel0, gyro1, accel1, dt, d):
    """The raw deltas ``d = [dt, phi, dv, dp]`` of the interval from sample 0 to sample 1 (see the
    module docstring): trapezoid plus coning for ``phi``, a linear specific force for ``dv`` and
    ``dp`` in the frame at the interval's start."""
    ax, ay, az = gyro0[0], gyro0[1], gyro0[2]
    bx, by, bz = gyro1[0], gyro1[1], gyro1[2]
    c = dt * dt / 12.0
    cx, cy, cz = _cross(ax, ay, az, bx, by, bz)
    phx, phy, phz = 0.5 * dt * (ax + bx) + c * cx, 0.5 * dt * (ay + by) + c * cy, 0.5 * dt * (az + bz) + c * cz
    f1x, f1y, f1z = _rotated(phx, phy, phz, accel1[0], accel1[1], accel1[2])
    k0, k1 = dt * dt / 3.0, dt * dt / 6.0
    d[0] = dt
    d[1], d[2], d[3] = phx, phy, phz
    d[4], d[5], d[6] = 0.5 * dt * (accel0[0] + f1x), 0.5 * dt * (accel0[1] + f1y), 0.5 * dt * (accel0[2] + f1z)
    d[7], d[8], d[9] = k0 * accel0[0] + k1 * f1x, k0 * accel0[1] + k1 * f1y, k0 * accel0[2] + k1 * f1z


@nb.njit(cache=True)
def _compose_into(es, d):
    """Append the interval ``d`` to the down-sampler's partial delta (module docstring)."""
    dt = d[0]
    if es.part_count == 0:
        es.part_dt_s = dt
        for i in range(3):
            es.part_phi[i] = d[1 + i]
            es.part_dv[i] = d[4 + i]
            es.part_dp[i] = d[7 + i]
        es.part_count = 1
        return
    P, v, p = es.part_phi, es.part_dv, es.part_dp
    a, b = _rodrigues(P[0], P[1], P[2])
    vx, vy, vz = _rotated_ab(P[0], P[1], P[2], a, b, d[4], d[5], d[6])
    px, py, pz = _rotated_ab(P[0], P[1], P[2], a, b, d[7], d[8], d[9])
    p[0] += v[0] * dt + px
    p[1] += v[1] * dt + py
    p[2] += v[2] * dt + pz
    v[0] += vx
    v[1] += vy
    v[2] += vz
    # log(exp(P) exp(phi)) to third order
    fx, fy, fz = d[1], d[2], d[3]
    c1x, c1y, c1z = _cross(P[0], P[1], P[2], fx, fy, fz)  # P x phi
    c2x, c2y, c2z = _cross(P[0], P[1], P[2], c1x, c1y, c1z)  # P x (P x phi)
    c3x, c3y, c3z = _cross(fx, fy, fz, -c1x, -c1y, -c1z)  # phi x (phi x P)
    P[0] += fx + 0.5 * c1x + (c2x + c3x) / 12.0
    P[1] += fy + 0.5 * c1y + (c2y + c3y) / 12.0
    P[2] += fz + 0.5 * c1z + (c2z + c3z) / 12.0
    es.part_dt_s += dt
    es.part_count += 1


@nb.njit(cache=True, inline="always")
def _corrected(T, phi, dv, dp, b_g, b_a):
    """The deltas of a step of ``T`` with the bias estimates applied (module docstring), 9 floats:
    ``phi_c``, ``dv_c``, ``dp_c``."""
    cx, cy, cz = phi[0] - b_g[0] * T, phi[1] - b_g[1] * T, phi[2] - b_g[2] * T
    ex, ey, ez = _cross(cx, cy, cz, b_a[0], b_a[1], b_a[2])  # phi_c x b_a
    gx, gy, gz = _cross(b_g[0], b_g[1], b_g[2], dv[0], dv[1], dv[2])  # b_g x dv
    h = 0.5 * T
    k = 0.5 * T * T
    return (
        cx, cy, cz,
        dv[0] - b_a[0] * T - h * (ex + gx), dv[1] - b_a[1] * T - h * (ey + gy), dv[2] - b_a[2] * T - h * (ez + gz),
        dp[0] - b_a[0] * k, dp[1] - b_a[1] * k, dp[2] - b_a[2] * k,
    )  # fmt: skip


@nb.njit(cache=True, inline="always")
def _move_into(p, v, q, T, c, gravity):
    """Move ``(p, v, q)`` by the corrected deltas ``c`` (:func:`_corrected`) of a step of ``T``, in
    place; the mean ``a_W`` of the step (3 floats)."""
    r = rotmat_core(q[0], q[1], q[2], q[3])
    dvx = r[0] * c[3] + r[1] * c[4] + r[2] * c[5]
    dvy = r[3] * c[3] + r[4] * c[4] + r[5] * c[5]
    dvz = r[6] * c[3] + r[7] * c[4] + r[8] * c[5] - gravity * T
    p[0] += v[0] * T + r[0] * c[6] + r[1] * c[7] + r[2] * c[8]
    p[1] += v[1] * T + r[3] * c[6] + r[4] * c[7] + r[5] * c[8]
    p[2] += v[2] * T + r[6] * c[6] + r[7] * c[7] + r[8] * c[8] - 0.5 * gravity * T * T
    v[0] += dvx
    v[1] += dvy
    v[2] += dvz
    _rotate_by_into(q, c[0], c[1], c[2])
    return dvx / T, dvy / T, dvz / T


# -- covariance ------------------------------------------------------------------------------------
@nb.njit(cache=True)
def _propagate_covariance(ep, P, q, T, c, work):
    """``P <- F P F^T + Q`` for a step of ``T`` with the corrected deltas ``c`` (:func:`_corrected`)
    from the attitude ``q`` (before the step), in place. ``F`` is applied as block row operations,
    then the same column operations; only the blocks of ``F`` that differ from the identity are
    touched; ``work`` is (3, 3, 3) scratch."""
    dt = T
    r = rotmat_core(q[0], q[1], q[2], q[3])
    fx, fy, fz = c[3] / T, c[4] / T, c[5] / T
    # A = Fvθ = -R [f]x dt, B = Fvba = -R dt, C = Fθθ = R(phi_c)^T
    A, B, C = work[0], work[1], work[2]
    for i in range(3):
        ri0, ri1, ri2 = r[3 * i], r[3 * i + 1], r[3 * i + 2]
        A[i, 0] = -dt * (ri1 * fz - ri2 * fy)
        A[i, 1] = -dt * (ri2 * fx - ri0 * fz)
        A[i, 2] = -dt * (ri0 * fy - ri1 * fx)
        B[i, 0], B[i, 1], B[i, 2] = -dt * ri0, -dt * ri1, -dt * ri2
    dw, dx, dy, dz = quat_exp_core(c[0], c[1], c[2])
    cr = rotmat_core(dw, dx, dy, dz)
    for i in range(3):
        for j in range(3):
            C[i, j] = cr[3 * j + i]
    n = ERR_SIZE
    # rows: M = F P (the p rows use the old v rows, the v and theta rows the old theta rows)
    for j in range(n):
        t0, t1, t2 = P[_DT, j], P[_DT + 1, j], P[_DT + 2, j]
        a0, a1, a2 = P[_DBA, j], P[_DBA + 1, j], P[_DBA + 2, j]
        for i in range(3):
            P[_DP + i, j] += dt * P[_DV + i, j]
            P[_DV + i, j] += A[i, 0] * t0 + A[i, 1] * t1 + A[i, 2] * t2 + B[i, 0] * a0 + B[i, 1] * a1 + B[i, 2] * a2
            P[_DT + i, j] = C[i, 0] * t0 + C[i, 1] * t1 + C[i, 2] * t2 - dt * P[_DBG + i, j]
    # columns: M F^T on the rows of p, v and theta; the bias rows' are the transpose of the bias
    # columns the row operations made (F leaves the biases' rows as they are, so M F^T there is (F P^T)^T)
    for j in range(_DBG):
        t0, t1, t2 = P[j, _DT], P[j, _DT + 1], P[j, _DT + 2]
        a0, a1, a2 = P[j, _DBA], P[j, _DBA + 1], P[j, _DBA + 2]
        for i in range(3):
            P[j, _DP + i] += dt * P[j, _DV + i]
            P[j, _DV + i] += A[i, 0] * t0 + A[i, 1] * t1 + A[i, 2] * t2 + B[i, 0] * a0 + B[i, 1] * a1 + B[i, 2] * a2
            P[j, _DT + i] = C[i, 0] * t0 + C[i, 1] * t1 + C[i, 2] * t2 - dt * P[j, _DBG + i]
    qv = ep.accel_noise_density_mps2_rthz**2 * dt
    qt = ep.gyro_noise_density_radps_rthz**2 * dt
    qbg = ep.gyro_bias_walk_radps_rts**2 * dt
    qba = ep.accel_bias_walk_mps2_rts**2 * dt
    for i in range(3):
        P[_DV + i, _DV + i] += qv
        P[_DT + i, _DT + i] += qt
        P[_DBG + i, _DBG + i] += qbg
        P[_DBA + i, _DBA + i] += qba
    for j in range(_DBG, n):
        for i in range(_DBG):
            P[j, i] = P[i, j]
    for i in range(_DBG):  # the p, v, theta block: both halves were computed, their rounding apart
        for j in range(i + 1, _DBG):
            v = 0.5 * (P[i, j] + P[j, i])
            P[i, j] = v
            P[j, i] = v


@nb.njit(cache=True, inline="always")
def _gain_into(P, dx, u, S, nu_dx, n_est):
    """The end of a scalar update with ``u = P h^T``, ``S = h P h^T + r`` and the innovation about
    the error already estimated ``nu_dx = nu - h dx``: ``dx += u nu_dx / S`` on the first ``n_est``
    states, ``P <- P - u u^T / S`` on the lower triangle (the considered states' own block left as
    it is); ``u`` is left scaled by ``1 / sqrt(S)``."""
    n = ERR_SIZE
    k = nu_dx / S
    for i in range(n_est):
        dx[i] += u[i] * k
    c = 1.0 / math.sqrt(S)
    for i in range(n):
        u[i] *= c
    for i in range(n):
        wi = u[i]
        for j in range(n_est if i >= n_est else i + 1):
            P[i, j] -= wi * u[j]


@nb.njit(cache=True, inline="always")
def _scalar_update(P, dx, h, nu, r, u, n_est, idx):
    """Fuse one scalar ``z = h x + n`` (``var n = r``) with innovation ``nu`` (about the nominal
    state, before ``dx``): ``dx += K (nu - h dx)``, ``P <- P - u u^T / S`` with ``u = P h^T``.

    Only the first ``n_est`` error states are estimated; the others are *considered* (Schmidt-Kalman:
    their gain rows are zero, and the Joseph form of that gain leaves their own block of ``P``
    unchanged while every other entry takes the usual ``- u_i u_j / S``). ``h`` is sparse (one or
    two entries): ``u`` is formed from its non-zero entries (their indices go to ``idx``). Only the
    lower triangle of ``P`` is read and updated (:func:`_inject` mirrors it); ``u`` is left scaled
    by ``1 / sqrt(S)``."""
    n = ERR_SIZE
    m = 0
    for j in range(n):
        if h[j] != 0.0:
            idx[m] = j
            m += 1
    for i in range(n):
        s = 0.0
        for k in range(m):
            j = idx[k]
            s += (P[i, j] if i >= j else P[j, i]) * h[j]
        u[i] = s
    S = r
    hdx = 0.0
    for k in range(m):
        S += h[idx[k]] * u[idx[k]]
        hdx += h[idx[k]] * dx[idx[k]]
    _gain_into(P, dx, u, S, nu - hdx, n_est)


@nb.njit(cache=True, inline="always")
def _unit_update(P, dx, j, nu, r, u, n_est):
    """:func:`_scalar_update` for ``h = e_j`` (an axis of the position, the velocity or the
    altitude): ``u`` is column ``j`` of ``P`` and ``S = P_jj + r``."""
    n = ERR_SIZE
    for i in range(n):
        u[i] = P[i, j] if i >= j else P[j, i]
    _gain_into(P, dx, u, r + u[j], nu - dx[j], n_est)


@nb.njit(cache=True, inline="always")
def _innovation_variance(P, h, r, idx):
    """``h P h^T + r`` from the lower triangle of ``P`` and the non-zero entries of ``h`` (their
    indices written to ``idx``)."""
    m = 0
    for j in range(ERR_SIZE):
        if h[j] != 0.0:
            idx[m] = j
            m += 1
    S = r
    for a in range(m):
        i = idx[a]
        for b in range(m):
            j = idx[b]
            S += h[i] * (P[i, j] if i >= j else P[j, i]) * h[j]
    return S


@nb.njit(cache=True)
def _inject(es, dx):
    """Move the error ``dx`` into the nominal state and reset it, with the reset Jacobian ``G``
    (after the updates' lower triangle of ``P`` is mirrored)."""
    P = es.P
    for i in range(ERR_SIZE):
        for j in range(i):
            P[j, i] = P[i, j]
    for i in range(3):
        es.p_W[i] += dx[_DP + i]
        es.v_W[i] += dx[_DV + i]
        es.b_g[i] += dx[_DBG + i]
        es.b_a[i] += dx[_DBA + i]
    hx, hy, hz = 0.5 * dx[_DT], 0.5 * dx[_DT + 1], 0.5 * dx[_DT + 2]
    _rotate_by_into(es.q_WB, dx[_DT], dx[_DT + 1], dx[_DT + 2])
    # P <- G P G^T with G_θθ = I - [dtheta / 2]x = [[1, hz, -hy], [-hz, 1, hx], [hy, -hx, 1]]: the theta
    # rows off the theta block are G P_θj (mirrored into the columns), the block G P_θθ G^T
    n = ERR_SIZE
    for j in range(n):
        if _DT <= j < _DT + 3:
            continue
        t0, t1, t2 = P[_DT, j], P[_DT + 1, j], P[_DT + 2, j]
        a0, a1, a2 = t0 + hz * t1 - hy * t2, -hz * t0 + t1 + hx * t2, hy * t0 - hx * t1 + t2
        P[_DT, j], P[_DT + 1, j], P[_DT + 2, j] = a0, a1, a2
        P[j, _DT], P[j, _DT + 1], P[j, _DT + 2] = a0, a1, a2
    B = es.work_F[0]
    for k in range(3):  # B = G P_θθ
        t0, t1, t2 = P[_DT, _DT + k], P[_DT + 1, _DT + k], P[_DT + 2, _DT + k]
        B[0, k], B[1, k], B[2, k] = t0 + hz * t1 - hy * t2, -hz * t0 + t1 + hx * t2, hy * t0 - hx * t1 + t2
    for i in range(3):  # B G^T, its lower triangle mirrored
        b0, b1, b2 = B[i, 0], B[i, 1], B[i, 2]
        c0, c1, c2 = b0 + hz * b1 - hy * b2, -hz * b0 + b1 + hx * b2, hy * b0 - hx * b1 + b2
        P[_DT + i, _DT] = c0
        if i >= 1:
            P[_DT + i, _DT + 1] = c1
        if i == 2:
            P[_DT + 2, _DT + 2] = c2
    for i in range(3):
        for k in range(i):
            P[_DT + k, _DT + i] = P[_DT + i, _DT + k]


@nb.njit(cache=True)
def _update(ep, es, sensor, values, t_samples_s, m):
    """Gate each of ``m`` samples of one sensor (``values[k]`` taken at ``t_samples_s[k]``), then
    fuse those accepted into ``P`` and the error ``es.work_dx`` (injected by the caller) at the
    filter's time; the number fused.

    The filter's state exists only on its own grid (the sensors run on their own clocks): a
    measurement is fused at the grid time ``t`` at or just before its sample time (or, late, after
    it), and the prediction is moved by ``dt = t - t_sample`` to the sample's time (position and
    altitude by ``-v dt + a dt^2 / 2``, velocity by ``-a dt``, the heading by ``-rate dt``), so
    that a vehicle moving at 3 m/s does not read a 100 Hz grid's 5 ms as 15 mm of error.

    Samples of one sensor fused together share their rows of ``H``, so fusing them one after
    another is fusing the mean of their innovations with each axis's noise variance divided by
    their number (the information form); headings are angles, so each is unwrapped to within
    ``pi`` of the first accepted before the mean. Each is gated on its own against the same ``S``
    (not the posterior of the samples before it). The innovations, and their gate, are taken
    about the error already estimated at this time (``H dx``), so that what several sensors fuse
    before one injection is their batch update."""
    size = SENSOR_SIZES[sensor]
    h, nu_sum, r, S = es.work_h, es.work_nu, es.work_r, es.work_s
    heading_h0 = heading_h1 = yaw = yaw_rate = 0.0
    heading_ok = True
    if sensor == POSITION:
        for a in range(3):
            r[a] = ep.position_std_m[a] ** 2
            S[a] = es.P[_DP + a, _DP + a] + r[a]
    elif sensor == VELOCITY:
        for a in range(3):
            r[a] = ep.velocity_std_mps[a] ** 2
            S[a] = es.P[_DV + a, _DV + a] + r[a]
    elif sensor == BARO:
        r[0] = ep.baro_std_m**2
        S[0] = es.P[_DP + 2, _DP + 2] + r[0]
    else:
        q = es.q_WB
        r00, r01, r02, r10, r11, r12, _, r21, r22 = rotmat_core(q[0], q[1], q[2], q[3])
        den = r00 * r00 + r10 * r10  # cos(pitch)^2
        # yaw = atan2(R10, R00) with R <- R (I + [dtheta]x): dR00 = R01 dθz - R02 dθy, dR10 = R11 dθz - R12 dθy
        heading_ok = den > _MIN_YAW_DEN
        if heading_ok:
            yaw = math.atan2(r10, r00)
            heading_h0 = (r10 * r02 - r00 * r12) / den
            heading_h1 = (r00 * r11 - r10 * r01) / den
            # Z-Y-X: yaw rate = (sin(roll) w_y + cos(roll) w_z) / cos(pitch), with
            # R21 = sin(roll) cos(pitch) and R22 = cos(roll) cos(pitch)
            w = es.w_B_last
            yaw_rate = (r21 * w[1] + r22 * w[2]) / den
        for i in range(ERR_SIZE):
            h[0, i] = 0.0
        h[0, _DT + 1], h[0, _DT + 2] = heading_h0, heading_h1
        r[0] = ep.heading_std_rad**2
        S[0] = _innovation_variance(es.P, h[0], r[0], es.work_idx)
    gate2 = ep.gate_sigma * ep.gate_sigma
    aligning = es.t_s < es.align_until_s - _EPS_S
    for a in range(_MAX_MEAS):
        nu_sum[a] = 0.0
        es.test_ratio[sensor, a] = 0.0
    nu = es.work_nu_k
    dx = es.work_dx
    first = _DV if sensor == VELOCITY else (_DP + 2 if sensor == BARO else _DP)  # unit rows of H from here
    n_fused = 0
    first_heading = 0.0
    for k in range(m):
        dt = es.t_s - t_samples_s[k]
        hdt2 = 0.5 * dt * dt
        v = values[k]
        if sensor == POSITION:
            for a in range(3):
                nu[a] = v[a] - (es.p_W[a] - es.v_W[a] * dt + es.acc_W_last[a] * hdt2)
        elif sensor == VELOCITY:
            for a in range(3):
                nu[a] = v[a] - (es.v_W[a] - es.acc_W_last[a] * dt)
        elif sensor == BARO:
            nu[0] = v[0] - (es.p_W[2] - es.v_W[2] * dt + es.acc_W_last[2] * hdt2)
        else:
            nu[0] = wrap_angle_core(v[0] - (yaw - yaw_rate * dt)) if heading_ok else math.nan
        accept = True
        for a in range(size):
            hdx = heading_h0 * dx[_DT + 1] + heading_h1 * dx[_DT + 2] if sensor == HEADING else dx[first + a]
            ratio = (nu[a] - hdx) ** 2 / (gate2 * S[a])
            if not (ratio <= 1.0 or (aligning and math.isfinite(nu[a]))):  # NaN fails too
                accept = False
            es.test_ratio[sensor, a] = max(es.test_ratio[sensor, a], ratio if not math.isnan(ratio) else math.inf)
        if accept:
            if sensor == HEADING:  # angles: each unwrapped to the first's side (samples astride +-pi)
                d = nu[0] - first_heading
                if n_fused == 0:
                    first_heading = nu[0]
                elif abs(d) > math.pi:
                    nu[0] -= math.copysign(2.0 * math.pi, d)
            for a in range(size):
                nu_sum[a] += nu[a]
            n_fused += 1
        else:
            es.rejected[sensor] += 1
    if n_fused == 0:
        return 0
    u = es.work_u
    n_est = _DBG if aligning else ERR_SIZE
    inv = 1.0 / n_fused
    if sensor == HEADING:
        _scalar_update(es.P, dx, h[0], nu_sum[0] * inv, r[0] * inv, u, n_est, es.work_idx)
    else:
        for a in range(size):
            _unit_update(es.P, dx, first + a, nu_sum[a] * inv, r[a] * inv, u, n_est)
    es.fused[sensor] += n_fused
    return n_fused


# -- the horizon -----------------------------------------------------------------------------------
@nb.njit(cache=True, inline="always")
def _output_move(ep, es, T, phi, dv, dp):
    """Step the output predictor by the raw deltas of ``T`` with the current bias estimates."""
    c = _corrected(T, phi, dv, dp, es.b_g, es.b_a)
    _move_into(es.out_p_W, es.out_v_W, es.out_q_WB, T, c, ep.gravity_mps2)


@nb.njit(cache=True)
def _output_recompute(ep, es):
    """The output predictor from the delayed filter's state through every buffered delta and the
    down-sampler's partial one."""
    for i in range(3):
        es.out_p_W[i] = es.p_W[i]
        es.out_v_W[i] = es.v_W[i]
    for i in range(4):
        es.out_q_WB[i] = es.q_WB[i]
    for k in range(es.buf_count):
        s = (es.buf_head + k) % IMU_BUFFER_CAPACITY
        _output_move(ep, es, es.buf_dt_s[s], es.buf_phi[s], es.buf_dv[s], es.buf_dp[s])
    if es.part_count > 0:
        _output_move(ep, es, es.part_dt_s, es.part_phi, es.part_dv, es.part_dp)


@nb.njit(cache=True)
def _delayed_step(ep, es, slot):
    """Propagate the delayed filter (nominal state and covariance) with the buffered delta ``slot``."""
    T = es.buf_dt_s[slot]
    c = _corrected(T, es.buf_phi[slot], es.buf_dv[slot], es.buf_dp[slot], es.b_g, es.b_a)
    _propagate_covariance(ep, es.P, es.q_WB, T, c, es.work_F)
    ax, ay, az = _move_into(es.p_W, es.v_W, es.q_WB, T, c, ep.gravity_mps2)
    es.acc_W_last[0], es.acc_W_last[1], es.acc_W_last[2] = ax, ay, az
    es.w_B_last[0], es.w_B_last[1], es.w_B_last[2] = c[0] / T, c[1] / T, c[2] / T
    es.t_s = es.buf_t_s[slot]


@nb.njit(cache=True)
def _push_part(es, t_s):
    """Move the down-sampler's partial delta, ending at ``t_s``, into the buffer."""
    slot = (es.buf_head + es.buf_count) % IMU_BUFFER_CAPACITY
    es.buf_t_s[slot] = t_s
    es.buf_dt_s[slot] = es.part_dt_s
    for i in range(3):
        es.buf_phi[slot, i] = es.part_phi[i]
        es.buf_dv[slot, i] = es.part_dv[i]
        es.buf_dp[slot, i] = es.part_dp[i]
    es.buf_count += 1
    es.part_count = 0


@nb.njit(cache=True)
def _fuse_queued(ep, es, t_next_s):
    """Fuse, at the filter's time, every queued measurement taken before ``t_next_s`` (the end of
    the filter's next step), one update per sensor and one injection in all; the number fused."""
    fused = 0
    for i in range(ERR_SIZE):
        es.work_dx[i] = 0.0
    for s in range(N_SENSORS):
        m = 0
        while m < es.queue_count[s]:
            slot = (es.queue_head[s] + m) % MEAS_QUEUE_CAPACITY
            if es.queue_t_s[s, slot] >= t_next_s - _EPS_S:
                break
            es.work_t_s[m] = es.queue_t_s[s, slot]
            for a in range(_MAX_MEAS):
                es.work_values[m, a] = es.queue_value[s, slot, a]
            m += 1
        if m > 0:
            es.queue_head[s] = (es.queue_head[s] + m) % MEAS_QUEUE_CAPACITY
            es.queue_count[s] -= m
            fused += _update(ep, es, s, es.work_values, es.work_t_s, m)
    if fused > 0:
        _inject(es, es.work_dx)
    return fused


# -- the public compiled interface -----------------------------------------------------------------
@nb.njit(cache=True)
def eskf_reset_into(ep, es, t_s, p_W, v_W, q_WB, b_g, b_a, P0_diag):
    """Start the filter at time ``t_s`` from an estimate and a diagonal covariance.

    Empties the IMU buffer and the measurement queues and zeroes the counters; the output predictor
    starts at the same estimate.

    Parameters
    ----------
    ep : numpy.record
        :data:`ESKF_PARAMS`.
    es : numpy.record
        :data:`ESKF_STATE` (overwritten).
    t_s : float
        Time of the estimate (s).
    p_W, v_W : numpy.ndarray, shape (3,)
        Position (m) and velocity (m/s) in W.
    q_WB : numpy.ndarray, shape (4,)
        Attitude ``[w, x, y, z]`` (normalised here).
    b_g, b_a : numpy.ndarray, shape (3,)
        Gyro (rad/s) and accelerometer (m/s^2) bias estimates.
    P0_diag : numpy.ndarray, shape (ERR_SIZE,)
        Variances of the error state ``[dp, dv, dtheta, dbg, dba]`` (SI squared).
    """
    es.t_s = t_s
    n = 1.0 / math.sqrt(q_WB[0] ** 2 + q_WB[1] ** 2 + q_WB[2] ** 2 + q_WB[3] ** 2)
    for i in range(4):
        es.q_WB[i] = q_WB[i] * n
    for i in range(3):
        es.p_W[i] = p_W[i]
        es.v_W[i] = v_W[i]
        es.b_g[i] = b_g[i]
        es.b_a[i] = b_a[i]
        es.last_gyro_radps[i] = 0.0
        es.last_accel_mps2[i] = 0.0
        es.gyro_latest_radps[i] = b_g[i]
        es.acc_W_last[i] = 0.0
        es.w_B_last[i] = 0.0
    for i in range(ERR_SIZE):
        for j in range(ERR_SIZE):
            es.P[i, j] = P0_diag[i] if i == j else 0.0
    es.has_last = 0
    es.part_count = 0
    es.buf_head = 0
    es.buf_count = 0
    es.out_t_s = t_s
    for s in range(N_SENSORS):
        es.queue_head[s] = 0
        es.queue_count[s] = 0
        es.fused[s] = 0
        es.rejected[s] = 0
        es.late[s] = 0
        es.dropped[s] = 0
        for a in range(_MAX_MEAS):
            es.test_ratio[s, a] = 0.0
    es.imu_skipped = 0
    es.align_until_s = t_s + ep.align_s
    _output_recompute(ep, es)


@nb.njit(cache=True)
def eskf_imu_into(ep, es, t_s, gyro_B, accel_B):
    """Hand over one IMU sample: add its interval to the down-sampler's delta (buffered when it
    spans a filter period), propagate the delayed filter with the delta leaving the horizon (then
    fuse the measurements it has reached), and update the output predictor.

    A sample stamped with the reset time (before any other) only starts the integration; a sample
    not newer than the latest one, or not finite, is skipped (counted in ``imu_skipped``).

    Parameters
    ----------
    ep : numpy.record
        :data:`ESKF_PARAMS`.
    es : numpy.record
        :data:`ESKF_STATE` (updated).
    t_s : float
        Sample time (s).
    gyro_B : numpy.ndarray, shape (3,)
        Gyro sample (rad/s, B).
    accel_B : numpy.ndarray, shape (3,)
        Accelerometer sample, the specific force (m/s^2, B).

    Returns
    -------
    int
        Measurement samples fused during this call.
    """
    for i in range(3):
        if not (math.isfinite(gyro_B[i]) and math.isfinite(accel_B[i])):
            es.imu_skipped += 1
            return 0
    if not math.isfinite(t_s):
        es.imu_skipped += 1
        return 0
    if es.has_last == 0 and es.buf_count == 0 and es.part_count == 0 and abs(t_s - es.t_s) <= _EPS_S:
        for i in range(3):
            es.last_gyro_radps[i] = gyro_B[i]
            es.last_accel_mps2[i] = accel_B[i]
            es.gyro_latest_radps[i] = gyro_B[i]
        es.has_last = 1
        return 0
    if t_s <= es.out_t_s + _EPS_S:
        es.imu_skipped += 1
        return 0
    d = es.work_delta
    g0, a0 = es.last_gyro_radps, es.last_accel_mps2
    if not es.has_last:  # the first interval: its end sample alone
        g0[:] = gyro_B
        a0[:] = accel_B
    _interval_delta_into(g0, a0, gyro_B, accel_B, t_s - es.out_t_s, d)
    for i in range(3):
        g0[i] = gyro_B[i]
        a0[i] = accel_B[i]
        es.gyro_latest_radps[i] = gyro_B[i]
    es.has_last = 1
    es.out_t_s = t_s
    _compose_into(es, d)
    if es.part_count >= ep.imu_per_filter:
        _push_part(es, t_s)
    fused = 0
    consumed = 0
    while es.buf_count > ep.delay_steps or es.buf_count == IMU_BUFFER_CAPACITY:
        oldest = es.buf_head
        fused += _fuse_queued(ep, es, es.buf_t_s[oldest])  # what was taken before the step's end
        es.buf_head = (oldest + 1) % IMU_BUFFER_CAPACITY
        es.buf_count -= 1
        _delayed_step(ep, es, oldest)
        consumed += 1
        fused += _fuse_queued(ep, es, es.t_s + ep.filter_period_s)  # what the new time can take
    if fused > 0 or (consumed > 0 and es.buf_count == 0 and es.part_count == 0):
        _output_recompute(ep, es)
    else:
        _output_move(ep, es, d[0], d[1:4], d[4:7], d[7:10])
    return fused


@nb.njit(cache=True)
def eskf_measure_into(ep, es, sensor, t_sample_s, value):
    """Hand over a measurement when it becomes available, stamped with the time it was *taken*.

    It is fused at once if ``t_sample_s`` is before the end of the delayed filter's next step
    (counted ``late`` if a full filter period or more behind its time), otherwise queued until the
    filter reaches the step that contains it. After a fusion the output predictor is recomputed.

    Parameters
    ----------
    ep : numpy.record
        :data:`ESKF_PARAMS`.
    es : numpy.record
        :data:`ESKF_STATE` (updated).
    sensor : int
        :data:`POSITION`, :data:`VELOCITY`, :data:`BARO` or :data:`HEADING`.
    t_sample_s : float
        When the measurement was taken (s).
    value : numpy.ndarray, shape (SENSOR_SIZES[sensor],) or longer
        ``p_W`` (m), ``v_W`` (m/s), the altitude ``z`` (m) or the heading (yaw, rad).
    """
    if sensor < 0 or sensor >= N_SENSORS:
        raise ValueError("eskf_measure_into: unknown sensor code")
    if t_sample_s < es.t_s + ep.filter_period_s - _EPS_S:  # before the filter's next step ends
        if t_sample_s <= es.t_s - ep.filter_period_s + _EPS_S:
            es.late[sensor] += 1
        es.work_t_s[0] = t_sample_s
        for a in range(SENSOR_SIZES[sensor]):
            es.work_values[0, a] = value[a]
        for i in range(ERR_SIZE):
            es.work_dx[i] = 0.0
        if _update(ep, es, sensor, es.work_values, es.work_t_s, 1):
            _inject(es, es.work_dx)
            _output_recompute(ep, es)
        return
    if es.queue_count[sensor] == MEAS_QUEUE_CAPACITY:
        es.queue_head[sensor] = (es.queue_head[sensor] + 1) % MEAS_QUEUE_CAPACITY
        es.queue_count[sensor] -= 1
        es.dropped[sensor] += 1
    slot = (es.queue_head[sensor] + es.queue_count[sensor]) % MEAS_QUEUE_CAPACITY
    es.queue_t_s[sensor, slot] = t_sample_s
    for a in range(_MAX_MEAS):
        es.queue_value[sensor, slot, a] = value[a] if a < SENSOR_SIZES[sensor] else 0.0
    es.queue_count[sensor] += 1


@nb.njit(cache=True)
def eskf_output_into(ep, es, y):
    """The current-time estimate in the MEAS layout of :mod:`tricopter.sensors.suite`.

    Parameters
    ----------
    ep : numpy.record
        :data:`ESKF_PARAMS`.
    es : numpy.record
        :data:`ESKF_STATE`.
    y : numpy.ndarray, shape (MEAS_SIZE,)
        Written: ``[roll, pitch, yaw (rad), w_B (rad/s: latest gyro - b_g), p_W (m), v_W (m/s)]``.
    """
    q = es.out_q_WB
    y[_EULER], y[_EULER + 1], y[_EULER + 2] = euler_from_quat_core(q[0], q[1], q[2], q[3])
    for i in range(3):
        y[_W_B + i] = es.gyro_latest_radps[i] - es.b_g[i]
        y[_P_W + i] = es.out_p_W[i]
        y[_V_W + i] = es.out_v_W[i]


@nb.njit(cache=True)
def eskf_log_into(es, out):
    """The logged values into ``out`` (:data:`ESKF_LOG_NAMES` order).

    Parameters
    ----------
    es : numpy.record
        :data:`ESKF_STATE`.
    out : numpy.ndarray, shape (ESKF_LOG_SIZE,)
    """
    q = es.out_q_WB
    for i in range(3):
        out[i] = es.out_p_W[i]
        out[3 + i] = es.out_v_W[i]
        out[9 + i] = es.b_g[i]
        out[12 + i] = es.b_a[i]
    out[6], out[7], out[8] = euler_from_quat_core(q[0], q[1], q[2], q[3])
    for i in range(ERR_SIZE):
        out[_LOG_SIGMA + i] = math.sqrt(max(es.P[i, i], 0.0))
    for s in range(N_SENSORS):
        out[_LOG_REJECTED + s] = es.rejected[s]
        worst = 0.0
        for a in range(SENSOR_SIZES[s]):
            worst = max(worst, es.test_ratio[s, a])
        out[_LOG_RATIO + s] = worst
