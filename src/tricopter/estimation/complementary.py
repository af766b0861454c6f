"""A complementary filter: Mahony's attitude observer and a second-order position filter.

The simple baseline beside the ESKF (:mod:`tricopter.estimation.eskf`), as small flight
controllers run it:

attitude (Mahony, Hamel & Pflimlin 2008, "Nonlinear complementary filters on the special
orthogonal group")
    ``q <- q (x) exp((w_m - b + k_P e) dt)``, ``b <- b - k_I e dt``, with the correction
    ``e = a_m x R^T (a_W + g e_z)/|.|`` between the accelerometer's direction (normalised, used
    only while its magnitude is within ``accel_trust`` of ``g``) and the direction it should have
    given the acceleration ``a_W`` the position filter sees (a multirotor's accelerometer reads its
    thrust, not gravity, when it accelerates: the GPS-acceleration correction of ArduPilot's DCM),
    plus, at each magnetometer sample, the heading error
    ``wrap(psi_m - psi)`` about the world vertical expressed in the body, times ``k_heading``.
position and velocity
    propagated with the accelerometer rotated into W (``a_W = R (f - 0) + g_W``) and pulled
    towards each position sample with the gains of a critically damped second-order loop of
    natural frequency ``w_n`` (``p += 2 w_n dt_s e``, ``v += w_n^2 dt_s e``, ``dt_s`` the
    sample interval), towards each velocity sample (GNSS, RTK) with ``k_vel``, and the altitude
    towards the barometer with the slower ``w_baro``. Latencies are ignored: it fuses each sample
    as if it were current (that is the baseline's simplification; the ESKF fuses on a delayed
    horizon).

It has no covariance: its ``est_sigma_*`` columns are NaN.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba as nb
import numpy as np

from ..errors import ParameterError, ValidationIssue
from ..params import new_record
from ..rotation import euler_from_quat_core, quat_exp_core, quat_mul_core, rotmat_core, wrap_angle_core
from .eskf import BARO, ESKF_LOG_SIZE, HEADING, POSITION, VELOCITY

__all__ = [
    "COMPLEMENTARY_PARAMS",
    "COMPLEMENTARY_STATE",
    "POSITION_BANDWIDTH_HZ",
    "ComplementaryConfig",
    "complementary_imu_into",
    "complementary_log_into",
    "complementary_measure_into",
    "complementary_output_into",
    "complementary_params",
    "complementary_reset_into",
]

COMPLEMENTARY_PARAMS = np.dtype(
    [
        ("gravity_mps2", "f8"),
        ("k_p", "f8"),  # 1/s
        ("k_i", "f8"),  # 1/s^2
        ("k_heading", "f8"),  # per heading sample
        ("accel_trust", "f8"),  # relative band around g
        ("w_n", "f8"),  # rad/s
        ("k_vel", "f8"),  # per velocity sample
        ("w_baro", "f8"),  # rad/s
        ("pos_period_s", "f8"),  # the sources' nominal sample periods (the first sample's interval)
        ("baro_period_s", "f8"),
    ],
    align=True,
)
COMPLEMENTARY_STATE = np.dtype(
    [
        ("t_s", "f8"),
        ("q_WB", "f8", (4,)),
        ("b_g", "f8", (3,)),
        ("p_W", "f8", (3,)),
        ("v_W", "f8", (3,)),
        ("gyro_radps", "f8", (3,)),
        ("heading_error_rad", "f8"),  # the last magnetometer sample's, applied until the next
        ("t_pos_s", "f8"),
        ("t_baro_s", "f8"),
        ("a_W", "f8", (3,)),  # the acceleration the position filter sees (for the gravity reference)
        ("v_at_pos", "f8", (3,)),  # the velocity estimate at the last position sample
    ],
    align=True,
)


@dataclass(frozen=True)
class ComplementaryConfig:
    """Gains of the complementary filter (see the module docstring)."""

    k_p: float = 1.0
    k_i: float = 0.05
    k_heading: float = 0.5
    accel_trust: float = 0.15
    position_bandwidth_hz: float | None = None  # None: by source (POSITION_BANDWIDTH_HZ), <= rate / (4 pi)
    k_vel: float = 0.2
    baro_bandwidth_hz: float = 0.1


POSITION_BANDWIDTH_HZ = {"mocap": 1.0, "rtk": 0.5, "gnss": 0.1}
"""The position loop's default bandwidth by source (a noisy source is followed slowly), at most
``rate / (4 pi)``."""


def complementary_params(
    config: ComplementaryConfig, gravity_mps2: float, pos_period_s: float, baro_period_s: float, source: str = "mocap"
) -> np.record:
    """The :data:`COMPLEMENTARY_PARAMS` record of ``config`` for a position ``source`` and a
    barometer sampled every ``pos_period_s`` and ``baro_period_s``."""
    for name in ("k_p", "k_i", "k_heading", "accel_trust", "position_bandwidth_hz", "k_vel", "baro_bandwidth_hz"):
        v = getattr(config, name)
        if v is None and name == "position_bandwidth_hz":
            continue
        if not (math.isfinite(v) and v >= 0.0):
            raise ParameterError(ValidationIssue(f"estimator.{name}", f"must be a finite number >= 0, got {v!r}"))
    cp = new_record(COMPLEMENTARY_PARAMS)
    cp.gravity_mps2 = gravity_mps2
    cp.k_p, cp.k_i, cp.k_heading, cp.accel_trust = config.k_p, config.k_i, config.k_heading, config.accel_trust
    bandwidth = config.position_bandwidth_hz
    if bandwidth is None:
        bandwidth = min(POSITION_BANDWIDTH_HZ.get(source, 1.0), 1.0 / (4.0 * math.pi * pos_period_s))
    cp.w_n = 2.0 * math.pi * bandwidth
    cp.k_vel = config.k_vel
    cp.w_baro = 2.0 * math.pi * config.baro_bandwidth_hz
    cp.pos_period_s, cp.baro_period_s = pos_period_s, baro_period_s
    return cp


@nb.njit(cache=True)
def complementary_reset_into(cp, cs, t_s, p_W, v_W, q_WB, b_g):
    """Start from the given estimate."""
    cs.t_s = t_s
    for i in range(3):
        cs.p_W[i], cs.v_W[i], cs.b_g[i], cs.gyro_radps[i] = p_W[i], v_W[i], b_g[i], 0.0
    for i in range(4):
        cs.q_WB[i] = q_WB[i]
    cs.heading_error_rad = 0.0
    for i in range(3):
        cs.a_W[i] = 0.0
        cs.v_at_pos[i] = v_W[i]
    cs.t_pos_s = -math.inf
    cs.t_baro_s = -math.inf


@nb.njit(cache=True)
def complementary_imu_into(cp, cs, t_s, gyro_B, accel_B):
    """One IMU sample: the attitude observer's step and the position filter's prediction."""
    dt = t_s - cs.t_s
    cs.t_s = t_s
    q = cs.q_WB
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = rotmat_core(q[0], q[1], q[2], q[3])
    for i in range(3):
        cs.gyro_radps[i] = gyro_B[i]
    if dt <= 0.0:
        return
    # the gravity reference in B: R^T (a_W + g e_z) normalised, with a_W the acceleration the
    # position filter sees (a multirotor's accelerometer reads its thrust, not gravity, when it
    # accelerates; this is the GPS-acceleration correction of ArduPilot's DCM)
    gx, gy, gz = cs.a_W[0], cs.a_W[1], cs.a_W[2] + cp.gravity_mps2
    gn = math.sqrt(gx * gx + gy * gy + gz * gz)
    gx, gy, gz = gx / gn, gy / gn, gz / gn
    vx, vy, vz = r00 * gx + r10 * gy + r20 * gz, r01 * gx + r11 * gy + r21 * gz, r02 * gx + r12 * gy + r22 * gz
    ux, uy, uz = r20, r21, r22  # the world vertical in B
    ex = ey = ez = 0.0
    ax, ay, az = accel_B[0], accel_B[1], accel_B[2]
    norm = math.sqrt(ax * ax + ay * ay + az * az)
    if abs(norm - cp.gravity_mps2) < cp.accel_trust * cp.gravity_mps2:
        ax, ay, az = ax / norm, ay / norm, az / norm
        ex, ey, ez = ay * vz - az * vy, az * vx - ax * vz, ax * vy - ay * vx
    # the heading error about the world vertical, in B
    h = cp.k_heading * cs.heading_error_rad
    ex, ey, ez = ex + h * ux, ey + h * uy, ez + h * uz
    for i, e in enumerate((ex, ey, ez)):
        cs.b_g[i] -= cp.k_i * e * dt
    wx = gyro_B[0] - cs.b_g[0] + cp.k_p * ex
    wy = gyro_B[1] - cs.b_g[1] + cp.k_p * ey
    wz = gyro_B[2] - cs.b_g[2] + cp.k_p * ez
    # q <- q (x) exp(w dt)
    dw, dx, dy, dz = quat_exp_core(wx * dt, wy * dt, wz * dt)
    q[0], q[1], q[2], q[3] = quat_mul_core(q[0], q[1], q[2], q[3], dw, dx, dy, dz)
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    for i in range(4):
        q[i] /= n
    # position filter prediction with the specific force rotated into W, gravity added back
    fx, fy, fz = accel_B[0], accel_B[1], accel_B[2]
    a = (
        r00 * fx + r01 * fy + r02 * fz,
        r10 * fx + r11 * fy + r12 * fz,
        r20 * fx + r21 * fy + r22 * fz - cp.gravity_mps2,
    )
    for i in range(3):
        cs.p_W[i] += cs.v_W[i] * dt + 0.5 * a[i] * dt * dt
        cs.v_W[i] += a[i] * dt


@nb.njit(cache=True, inline="always")
def _interval(t, t_prev, period):
    """The interval a sample's correction covers: since the previous sample, the nominal period for
    the first one (no kick from a start that knows no previous sample), at most 5 periods (a gap,
    such as an outage, is not integrated as one long step)."""
    if not math.isfinite(t_prev):
        return period
    return min(max(t - t_prev, 0.0), 5.0 * period)


@nb.njit(cache=True)
def complementary_measure_into(cp, cs, sensor, t_sample_s, value):
    """Pull the estimate towards a sample (fused as if current; see the module docstring)."""
    if sensor == POSITION:
        dt = _interval(t_sample_s, cs.t_pos_s, cp.pos_period_s)
        cs.t_pos_s = t_sample_s
        k_p, k_v = min(2.0 * cp.w_n * dt, 1.0), cp.w_n * cp.w_n * dt
        for i in range(3):
            e = value[i] - cs.p_W[i]
            cs.p_W[i] += k_p * e
            cs.v_W[i] += k_v * e
        if dt > 0.0:  # the acceleration over the sample interval, smoothed over about 0.2 s
            beta = min(dt / 0.2, 1.0)
            for i in range(3):
                cs.a_W[i] += beta * ((cs.v_W[i] - cs.v_at_pos[i]) / dt - cs.a_W[i])
        for i in range(3):
            cs.v_at_pos[i] = cs.v_W[i]
    elif sensor == VELOCITY:
        for i in range(3):
            cs.v_W[i] += cp.k_vel * (value[i] - cs.v_W[i])
    elif sensor == BARO:
        dt = _interval(t_sample_s, cs.t_baro_s, cp.baro_period_s)
        cs.t_baro_s = t_sample_s
        e = value[0] - cs.p_W[2]
        cs.p_W[2] += min(2.0 * cp.w_baro * dt, 1.0) * e
        cs.v_W[2] += cp.w_baro * cp.w_baro * dt * e
    elif sensor == HEADING:
        q = cs.q_WB
        _, _, yaw = euler_from_quat_core(q[0], q[1], q[2], q[3])
        cs.heading_error_rad = wrap_angle_core(value[0] - yaw)


@nb.njit(cache=True)
def complementary_output_into(cp, cs, y):
    """The estimate in the measurement layout every controller reads."""
    q = cs.q_WB
    roll, pitch, yaw = euler_from_quat_core(q[0], q[1], q[2], q[3])
    y[0], y[1], y[2] = roll, pitch, yaw
    for i in range(3):
        y[3 + i] = cs.gyro_radps[i] - cs.b_g[i]
        y[6 + i] = cs.p_W[i]
        y[9 + i] = cs.v_W[i]


@nb.njit(cache=True)
def complementary_log_into(cs, out):
    """The estimate into the ``est_*`` columns of :data:`~tricopter.estimation.eskf.ESKF_LOG_NAMES`
    (no accelerometer bias: 0; no covariance, counters or test ratios: NaN)."""
    for i in range(ESKF_LOG_SIZE):
        out[i] = math.nan
    q = cs.q_WB
    roll, pitch, yaw = euler_from_quat_core(q[0], q[1], q[2], q[3])
    for i in range(3):
        out[i] = cs.p_W[i]
        out[3 + i] = cs.v_W[i]
        out[9 + i] = cs.b_g[i]
        out[12 + i] = 0.0
    out[6], out[7], out[8] = roll, pitch, yaw
