"""Flight sensors: an IMU, a barometer, a magnetometer, a position source and a rangefinder.

A vehicle in free flight measures none of its state directly. Its sensors here, each on its own
clock (sampled after the first plant step at or past each of its sample times, so a rate need not
divide the plant's) and each aiding sensor with its own latency (a sample taken at ``t`` becomes
available at ``t + latency_s``, held until the next one):

IMU (every ``imu.rate_hz``, no latency)
    gyro ``w_B + b_g + n_g`` (rad/s, body) and accelerometer ``R_WB^T (a_W - g_W) + b_a + n_a``
    (m/s^2, body), each the mean over the plant steps since its last sample (as a delta-angle and
    delta-velocity IMU reports them, so nothing between two samples is lost): the specific force,
    so that at rest it reads the negated gravity vector ``-g_W = [0, 0, +g]`` expressed in the
    body (+9.81 m/s^2 on a level body's z axis). ``a_W`` is the truth plant's own acceleration
    over each plant step, ``(v_W(t) - v_W(t - dt)) / dt``, so it holds drag, wind, disturbances
    and the ground contact (a vehicle resting on the ground reads ``+g``; a vehicle in free fall
    reads zero; a touchdown shows as the step that stops it). White noise from noise densities
    (``sigma = density sqrt(rate)`` per sample); each bias an initial draw per run, then a random
    walk or a first-order Gauss-Markov process.
barometer
    altitude ``z + d + n`` with ``d`` a slow random-walk drift.
magnetometer
    heading ``yaw + e_hard + n`` (a constant hard-iron heading error), kept in ``(-pi, pi]``.
position source (``mocap``, ``gnss`` or ``rtk`` presets)
    position ``p_W + b + n`` (``b`` a random-walk bias, zero for mocap) and, for GNSS and RTK,
    velocity ``v_W + n``; an optional outage window (no samples) and glitch window (an offset
    added).
rangefinder (optional)
    distance along the body's -z axis to the ground plane ``(z - z_ground) / cos(tilt)``, NaN
    outside its range.

Randomness: three streams (:mod:`tricopter.streams`): the IMU's (initial biases, then per sample
6 bias normals and 6 noise normals), the position source's (initial bias, then per sample 3 bias
and 6 noise normals), and the other aiding sensors' (the baro's initial drift; per sample the
baro's 2 normals, the magnetometer's 1, the rangefinder's 1). Every draw is taken whether or not
a term is zero, so switching one noise off leaves every other sequence unchanged.

What a controller sees without an estimator (``[estimator] kind = "none"``,
:func:`direct_measurement_into`): roll and pitch from the accelerometer's direction of gravity,
the magnetometer's heading, the gyro, the position source's latest position and velocity (a mocap
velocity is the difference of its last two positions). This is what a user would get by wiring the
sensors straight to a controller; accelerations tilt the accelerometer's "gravity", which is what
an estimator is for.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

import numba as nb
import numpy as np

from ..params import new_record
from ..rotation import euler_from_quat_core, specific_force_body_core, wrap_angle_core
from ..state import P_W, Q_WB, V_W, W_B
from ..streams import standard_normal, standard_normals_into

__all__ = [
    "AIDING",
    "BARO",
    "FIFO_CAPACITY",
    "FLIGHT_LOG_NAMES",
    "FLIGHT_LOG_SIZE",
    "FLIGHT_SENSORS",
    "FLIGHT_STATE",
    "MAG",
    "NEW_IMU",
    "POS",
    "POSITION_SOURCES",
    "RANGE",
    "STREAM_AIDING",
    "AidingConfig",
    "FlightSensorConfig",
    "ImuConfig",
    "PositionConfig",
    "RangefinderConfig",
    "direct_measurement_into",
    "flight_log_into",
    "flight_params",
    "reset_flight_into",
    "sample_flight_into",
    "scale_flight_noise_into",
]

BARO, MAG, POS, RANGE = 0, 1, 2, 3
AIDING = 4
"""Aiding sensors (indices into the per-sensor arrays): barometer, magnetometer, position, range."""
AIDING_NAMES = ("baro", "mag", "position", "rangefinder")
FIFO_CAPACITY = 16
"""Samples an aiding sensor can hold in flight (taken, not yet available): its latency must be
shorter than ``FIFO_CAPACITY - 1`` sample periods."""
VALUE_SIZE = 6  # the widest sample: position and velocity
NEW_IMU = 1
"""Bit of :func:`sample_flight_into`'s result: an IMU sample was taken; bit ``1 << (s + 1)``: aiding
sensor ``s``'s sample became available."""
STREAM_IMU, STREAM_POS, STREAM_AIDING = 0, 1, 2
NEVER = math.inf

FLIGHT_SENSORS = np.dtype(
    [
        ("imu_period_s", "f8"),
        ("gyro_white_radps", "f8"),  # per-sample std: density sqrt(rate)
        ("gyro_bias_initial_radps", "f8"),
        ("gyro_bias_a", "f8"),  # b <- a b + drive n per IMU sample (a = 1: a random walk)
        ("gyro_bias_drive_radps", "f8"),
        ("accel_white_mps2", "f8"),
        ("accel_bias_initial_mps2", "f8"),
        ("accel_bias_a", "f8"),
        ("accel_bias_drive_mps2", "f8"),
        ("period_s", "f8", (AIDING,)),  # inf: the sensor is absent
        ("latency_s", "f8", (AIDING,)),
        ("baro_white_m", "f8"),
        ("baro_drift_initial_m", "f8"),
        ("baro_drift_drive_m", "f8"),  # random walk per sample
        ("mag_white_rad", "f8"),
        ("mag_hard_iron_rad", "f8"),
        ("pos_white_m", "f8", (3,)),
        ("pos_bias_initial_m", "f8", (3,)),
        ("pos_bias_drive_m", "f8", (3,)),
        ("vel_white_mps", "f8", (3,)),
        ("has_velocity", "i8"),
        ("outage_from_s", "f8"),  # no position samples inside [from, to)
        ("outage_to_s", "f8"),
        ("glitch_from_s", "f8"),  # the offset added to position samples inside [from, to)
        ("glitch_to_s", "f8"),
        ("glitch_m", "f8", (3,)),
        ("range_white_m", "f8"),
        ("range_min_m", "f8"),
        ("range_max_m", "f8"),
        ("gravity_mps2", "f8"),
        ("ground_z_m", "f8"),
    ],
    align=True,
)
"""The flight sensors' parameters (SI, per sample where a rate is involved)."""

FLIGHT_STATE = np.dtype(
    [
        ("gyro_bias_radps", "f8", (3,)),
        ("accel_bias_mps2", "f8", (3,)),
        ("baro_drift_m", "f8"),
        ("pos_bias_m", "f8", (3,)),
        ("next_imu_s", "f8"),
        ("next_s", "f8", (AIDING,)),
        # the IMU's sums over its sample interval (it reports their means, as a delta-angle and
        # delta-velocity IMU does) and its latest sample
        ("imu_sum_gyro_radps", "f8", (3,)),
        ("imu_sum_accel_mps2", "f8", (3,)),
        ("imu_steps", "f8"),
        ("imu_t_s", "f8"),
        ("gyro_radps", "f8", (3,)),
        ("accel_mps2", "f8", (3,)),
        # samples taken, waiting for their latency: a ring per aiding sensor
        ("fifo_t_s", "f8", (AIDING, FIFO_CAPACITY)),
        ("fifo", "f8", (AIDING, FIFO_CAPACITY, VALUE_SIZE)),
        ("fifo_head", "i8", (AIDING,)),
        ("fifo_count", "i8", (AIDING,)),
        # the latest available sample of each (its time of sampling), and the one before it
        ("avail_t_s", "f8", (AIDING,)),
        ("avail", "f8", (AIDING, VALUE_SIZE)),
        ("prev_t_s", "f8", (AIDING,)),
        ("prev", "f8", (AIDING, VALUE_SIZE)),
        ("sample", "f8", (VALUE_SIZE,)),  # scratch: the sample being taken
        ("draws", "f8", (12,)),  # scratch: a sample's normal draws
    ],
    align=True,
)
"""What the flight sensors carry from sample to sample."""

FLIGHT_LOG_NAMES: tuple[str, ...] = (
    "imu_gyro_B_x_radps",
    "imu_gyro_B_y_radps",
    "imu_gyro_B_z_radps",
    "imu_accel_B_x_mps2",
    "imu_accel_B_y_mps2",
    "imu_accel_B_z_mps2",
    "baro_alt_m",
    "mag_yaw_rad",
    "pos_p_W_x_m",
    "pos_p_W_y_m",
    "pos_p_W_z_m",
    "pos_v_W_x_mps",
    "pos_v_W_y_mps",
    "pos_v_W_z_mps",
    "range_m",
    "imu_gyro_bias_B_x_radps",
    "imu_gyro_bias_B_y_radps",
    "imu_gyro_bias_B_z_radps",
    "imu_accel_bias_B_x_mps2",
    "imu_accel_bias_B_y_mps2",
    "imu_accel_bias_B_z_mps2",
)
"""Logged columns of a run with flight sensors: the latest sample of each (held), then the IMU's
TRUE biases (what an estimator's ``est_b_*`` should find)."""
FLIGHT_LOG_SIZE = len(FLIGHT_LOG_NAMES)

_P, _V, _Q, _W = P_W.start, V_W.start, Q_WB.start, W_B.start
_EPS_S = 1e-9  # a sample time reached within rounding


# -- configuration --------------------------------------------------------------------------------
@dataclass(frozen=True)
class ImuConfig:
    """The IMU (defaults: an InvenSense ICM-42688-P class consumer MEMS part; ``docs/sensors.md``).

    Attributes
    ----------
    rate_hz : float
        At least the control rate, at most the plant rate.
    gyro_noise_density_radps_rthz, accel_noise_density_mps2_rthz : float
        White-noise densities (rad/s/sqrt(Hz), m/s^2/sqrt(Hz)).
    gyro_bias_initial_radps, accel_bias_initial_mps2 : float
        Standard deviation of each axis's bias at the start of a run.
    bias_model : str
        ``"random_walk"`` or ``"gauss_markov"``.
    gyro_bias_walk_radps_rts, accel_bias_walk_mps2_rts : float
        Random-walk intensities (rad/s/sqrt(s), m/s^2/sqrt(s)).
    bias_tau_s : float
        Correlation time of the Gauss-Markov biases (their stationary std is the initial one).
    """

    rate_hz: float = 500.0
    gyro_noise_density_radps_rthz: float = math.radians(0.0028)
    accel_noise_density_mps2_rthz: float = 70e-6 * 9.80665
    gyro_bias_initial_radps: float = math.radians(0.5) / 3.0
    accel_bias_initial_mps2: float = 0.020 * 9.80665 / 3.0
    bias_model: str = "random_walk"
    gyro_bias_walk_radps_rts: float = 3e-5
    accel_bias_walk_mps2_rts: float = 3e-4
    bias_tau_s: float = 300.0


@dataclass(frozen=True)
class AidingConfig:
    """A barometer or magnetometer: rate, latency and noise (``noise`` in m or rad).

    Attributes
    ----------
    rate_hz, latency_s, noise : float
    drift_walk_rts : float
        Barometer: random-walk drift (m/sqrt(s)).
    drift_initial : float
        Barometer: std of the drift at the start of a run (m).
    hard_iron_rad : float
        Magnetometer: constant heading error.
    """

    rate_hz: float
    latency_s: float
    noise: float
    drift_walk_rts: float = 0.0
    drift_initial: float = 0.0
    hard_iron_rad: float = 0.0


def _baro() -> AidingConfig:
    return AidingConfig(rate_hz=50.0, latency_s=0.01, noise=0.1, drift_walk_rts=0.01, drift_initial=0.0)


def _mag() -> AidingConfig:
    return AidingConfig(rate_hz=50.0, latency_s=0.0, noise=math.radians(0.5))


@dataclass(frozen=True)
class PositionConfig:
    """A position source.

    Attributes
    ----------
    source : str
        ``"mocap"``, ``"gnss"`` or ``"rtk"`` (:data:`POSITION_SOURCES` holds each one's defaults).
    rate_hz, latency_s : float
    noise_m : tuple of 3 float
        White noise of each axis (W).
    bias_initial_m, bias_walk_m_rts : tuple of 3 float
        Initial std and random-walk intensity of the bias of each axis.
    velocity : bool
        Whether it measures velocity too.
    velocity_noise_mps : tuple of 3 float
    outage_s, glitch_s : tuple of 2 float or None
        A window ``[start, end)`` without samples, and one with ``glitch_m`` added.
    glitch_m : tuple of 3 float
    """

    source: str = "mocap"
    rate_hz: float = 200.0
    latency_s: float = 0.005
    noise_m: tuple[float, float, float] = (0.001, 0.001, 0.001)
    bias_initial_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    bias_walk_m_rts: tuple[float, float, float] = (0.0, 0.0, 0.0)
    velocity: bool = False
    velocity_noise_mps: tuple[float, float, float] = (0.0, 0.0, 0.0)
    outage_s: tuple[float, float] | None = None
    glitch_s: tuple[float, float] | None = None
    glitch_m: tuple[float, float, float] = (0.0, 0.0, 0.0)


POSITION_SOURCES: dict[str, dict] = {
    "mocap": {},
    "gnss": {
        "rate_hz": 10.0,
        "latency_s": 0.1,
        "noise_m": (0.5, 0.5, 0.8),
        "bias_initial_m": (1.0, 1.0, 1.5),
        "bias_walk_m_rts": (0.02, 0.02, 0.03),
        "velocity": True,
        "velocity_noise_mps": (0.1, 0.1, 0.15),
    },
    "rtk": {
        "rate_hz": 10.0,
        "latency_s": 0.1,
        "noise_m": (0.01, 0.01, 0.02),
        "velocity": True,
        "velocity_noise_mps": (0.05, 0.05, 0.08),
    },
}
"""Each position source's defaults (beside :class:`PositionConfig`'s, which are mocap's)."""


@dataclass(frozen=True)
class RangefinderConfig:
    """A downward rangefinder (a LIDAR such as the Benewake TFmini Plus)."""

    rate_hz: float = 50.0
    latency_s: float = 0.01
    noise_m: float = 0.02
    min_m: float = 0.1
    max_m: float = 12.0


@dataclass(frozen=True)
class FlightSensorConfig:
    """Every flight sensor; the rangefinder is optional (``None``: absent)."""

    imu: ImuConfig = field(default_factory=ImuConfig)
    baro: AidingConfig = field(default_factory=_baro)
    mag: AidingConfig = field(default_factory=_mag)
    position: PositionConfig = field(default_factory=PositionConfig)
    rangefinder: RangefinderConfig | None = None

    def scaled(self, f: float) -> FlightSensorConfig:
        """Every noise, bias and drift level times ``f`` (rates, latencies and windows kept)."""
        imu = self.imu
        imu = ImuConfig(
            **{
                k.name: (
                    getattr(imu, k.name) * f
                    if k.name not in ("rate_hz", "bias_model", "bias_tau_s")
                    else getattr(imu, k.name)
                )
                for k in fields(imu)
            }
        )

        def aid(a: AidingConfig) -> AidingConfig:
            return AidingConfig(
                a.rate_hz, a.latency_s, a.noise * f, a.drift_walk_rts * f, a.drift_initial * f, a.hard_iron_rad
            )

        p = self.position
        scale = lambda v: tuple(x * f for x in v)  # noqa: E731
        position = PositionConfig(
            p.source, p.rate_hz, p.latency_s, scale(p.noise_m), scale(p.bias_initial_m), scale(p.bias_walk_m_rts),
            p.velocity, scale(p.velocity_noise_mps), p.outage_s, p.glitch_s, p.glitch_m,
        )  # fmt: skip
        r = self.rangefinder
        rangefinder = None if r is None else RangefinderConfig(r.rate_hz, r.latency_s, r.noise_m * f, r.min_m, r.max_m)
        return FlightSensorConfig(imu, aid(self.baro), aid(self.mag), position, rangefinder)


def flight_params(config: FlightSensorConfig, gravity_mps2: float, ground_z_m: float) -> np.record:
    """The :data:`FLIGHT_SENSORS` record of ``config``: per-sample noise levels and bias factors."""
    fp = new_record(FLIGHT_SENSORS)
    imu = config.imu
    dt = 1.0 / imu.rate_hz
    fp.imu_period_s = dt
    fp.gyro_white_radps = imu.gyro_noise_density_radps_rthz * math.sqrt(imu.rate_hz)
    fp.accel_white_mps2 = imu.accel_noise_density_mps2_rthz * math.sqrt(imu.rate_hz)
    fp.gyro_bias_initial_radps = imu.gyro_bias_initial_radps
    fp.accel_bias_initial_mps2 = imu.accel_bias_initial_mps2
    if imu.bias_model == "gauss_markov":
        a = math.exp(-dt / imu.bias_tau_s)
        fp.gyro_bias_a = fp.accel_bias_a = a
        fp.gyro_bias_drive_radps = imu.gyro_bias_initial_radps * math.sqrt(1.0 - a * a)
        fp.accel_bias_drive_mps2 = imu.accel_bias_initial_mps2 * math.sqrt(1.0 - a * a)
    else:
        fp.gyro_bias_a = fp.accel_bias_a = 1.0
        fp.gyro_bias_drive_radps = imu.gyro_bias_walk_radps_rts * math.sqrt(dt)
        fp.accel_bias_drive_mps2 = imu.accel_bias_walk_mps2_rts * math.sqrt(dt)
    for s, aid in ((BARO, config.baro), (MAG, config.mag)):
        fp.period_s[s] = 1.0 / aid.rate_hz
        fp.latency_s[s] = aid.latency_s
    fp.baro_white_m = config.baro.noise
    fp.baro_drift_initial_m = config.baro.drift_initial
    fp.baro_drift_drive_m = config.baro.drift_walk_rts * math.sqrt(fp.period_s[BARO])
    fp.mag_white_rad = config.mag.noise
    fp.mag_hard_iron_rad = config.mag.hard_iron_rad
    p = config.position
    fp.period_s[POS] = 1.0 / p.rate_hz
    fp.latency_s[POS] = p.latency_s
    fp.pos_white_m[:] = p.noise_m
    fp.pos_bias_initial_m[:] = p.bias_initial_m
    fp.pos_bias_drive_m[:] = np.asarray(p.bias_walk_m_rts) * math.sqrt(fp.period_s[POS])
    fp.has_velocity = int(p.velocity)
    fp.vel_white_mps[:] = p.velocity_noise_mps if p.velocity else (0.0, 0.0, 0.0)
    fp.outage_from_s, fp.outage_to_s = p.outage_s if p.outage_s is not None else (NEVER, NEVER)
    fp.glitch_from_s, fp.glitch_to_s = p.glitch_s if p.glitch_s is not None else (NEVER, NEVER)
    fp.glitch_m[:] = p.glitch_m
    r = config.rangefinder
    if r is None:
        fp.period_s[RANGE], fp.latency_s[RANGE] = NEVER, 0.0
    else:
        fp.period_s[RANGE], fp.latency_s[RANGE] = 1.0 / r.rate_hz, r.latency_s
        fp.range_white_m, fp.range_min_m, fp.range_max_m = r.noise_m, r.min_m, r.max_m
    fp.gravity_mps2 = gravity_mps2
    fp.ground_z_m = ground_z_m
    return fp


# -- the compiled sensors ---------------------------------------------------------------------------
@nb.njit(cache=True, inline="always")
def _sum_imu(fp, fs, x, a_W, q_mid):
    """Add the plant step just taken to the IMU's sums: the body rate at its end and the specific
    force ``a_W - g_W`` (``g_W = [0, 0, -g]``) in the body axes of the attitude ``q_mid`` at its
    middle (the body turns within the step; its axes at mid-step make the reading exact to second
    order)."""
    fx, fy, fz = specific_force_body_core(q_mid[0], q_mid[1], q_mid[2], q_mid[3], a_W[0], a_W[1], a_W[2],
                                          fp.gravity_mps2)  # fmt: skip
    fs.imu_sum_accel_mps2[0] += fx
    fs.imu_sum_accel_mps2[1] += fy
    fs.imu_sum_accel_mps2[2] += fz
    for i in range(3):
        fs.imu_sum_gyro_radps[i] += x[_W + i]
    fs.imu_steps += 1.0


@nb.njit(cache=True, inline="always")
def _take_imu(fp, fs, streams, t):
    """One IMU sample at ``t``: the means of its sums over the plant steps since the last one (so
    that a short event, such as the ground stopping the vehicle within one plant step, shows in
    the mean as it does in a real IMU's delta velocity), with biases and noise."""
    n = fs.draws  # in stream order: the gyro's and accelerometer's bias walks, then their noise
    standard_normals_into(streams[STREAM_IMU], n[:12])
    for i in range(3):
        fs.gyro_bias_radps[i] = fp.gyro_bias_a * fs.gyro_bias_radps[i] + fp.gyro_bias_drive_radps * n[i]
    for i in range(3):
        fs.accel_bias_mps2[i] = fp.accel_bias_a * fs.accel_bias_mps2[i] + fp.accel_bias_drive_mps2 * n[3 + i]
    inv = 1.0 / fs.imu_steps
    for i in range(3):
        w = fs.imu_sum_gyro_radps[i] * inv
        fs.gyro_radps[i] = w + fs.gyro_bias_radps[i] + fp.gyro_white_radps * n[6 + i]
    for i in range(3):
        f = fs.imu_sum_accel_mps2[i] * inv
        fs.accel_mps2[i] = f + fs.accel_bias_mps2[i] + fp.accel_white_mps2 * n[9 + i]
    for i in range(3):
        fs.imu_sum_gyro_radps[i] = 0.0
        fs.imu_sum_accel_mps2[i] = 0.0
    fs.imu_steps = 0.0
    fs.imu_t_s = t


@nb.njit(cache=True, inline="always")
def _push(fs, sensor, t, value, n):
    """Queue a sample taken at ``t`` (``n`` values); a full ring drops its oldest (cannot happen
    within the validated latencies)."""
    if fs.fifo_count[sensor] == FIFO_CAPACITY:
        fs.fifo_head[sensor] = (fs.fifo_head[sensor] + 1) % FIFO_CAPACITY
        fs.fifo_count[sensor] -= 1
    slot = (fs.fifo_head[sensor] + fs.fifo_count[sensor]) % FIFO_CAPACITY
    fs.fifo_t_s[sensor, slot] = t
    for i in range(VALUE_SIZE):
        fs.fifo[sensor, slot, i] = value[i] if i < n else 0.0
    fs.fifo_count[sensor] += 1


@nb.njit(cache=True, inline="always")
def _take_aiding(fp, fs, streams, sensor, t, x, value):
    """Sample aiding sensor ``sensor`` at ``t``; returns the values written into ``value`` (0: no
    sample, e.g. in a position outage)."""
    if sensor == BARO:
        s = streams[STREAM_AIDING]
        fs.baro_drift_m += fp.baro_drift_drive_m * standard_normal(s)
        value[0] = x[_P + 2] + fs.baro_drift_m + fp.baro_white_m * standard_normal(s)
        return 1
    if sensor == MAG:
        _, _, yaw = euler_from_quat_core(x[_Q], x[_Q + 1], x[_Q + 2], x[_Q + 3])
        value[0] = wrap_angle_core(
            yaw + fp.mag_hard_iron_rad + fp.mag_white_rad * standard_normal(streams[STREAM_AIDING])
        )
        return 1
    if sensor == POS:
        n = fs.draws  # in stream order: the bias walk, the position's noise, the velocity's
        standard_normals_into(streams[STREAM_POS], n[:9])
        for i in range(3):
            fs.pos_bias_m[i] += fp.pos_bias_drive_m[i] * n[i]
        glitch = fp.glitch_from_s <= t < fp.glitch_to_s
        for i in range(3):
            value[i] = x[_P + i] + fs.pos_bias_m[i] + fp.pos_white_m[i] * n[3 + i]
            if glitch:
                value[i] += fp.glitch_m[i]
        for i in range(3):
            n_v = fp.vel_white_mps[i] * n[6 + i]
            value[3 + i] = x[_V + i] + n_v if fp.has_velocity else math.nan
        if fp.outage_from_s <= t < fp.outage_to_s and t > 0.0:  # the fix from before the run stands
            return 0
        return 6
    # rangefinder: along the body's -z axis to the plane z = ground
    qx, qy = x[_Q + 1], x[_Q + 2]
    cos_tilt = 1.0 - 2.0 * (qx * qx + qy * qy)
    noise = fp.range_white_m * standard_normal(streams[STREAM_AIDING])
    d = (x[_P + 2] - fp.ground_z_m) / cos_tilt if cos_tilt > 1e-6 else math.inf
    value[0] = d + noise if fp.range_min_m <= d <= fp.range_max_m else math.nan
    return 1


@nb.njit(cache=True)
def reset_flight_into(fp, fs, streams, x):
    """Draw the initial biases and drift; set the clocks; and take one sample of every sensor at
    the initial state, as if the sensors had run before ``t = 0`` with the vehicle there,
    unaccelerated (each aiding sample available at ``t = 0``)."""
    s = streams[STREAM_IMU]
    for i in range(3):
        fs.gyro_bias_radps[i] = fp.gyro_bias_initial_radps * standard_normal(s)
    for i in range(3):
        fs.accel_bias_mps2[i] = fp.accel_bias_initial_mps2 * standard_normal(s)
    for i in range(3):
        fs.pos_bias_m[i] = fp.pos_bias_initial_m[i] * standard_normal(streams[STREAM_POS])
    fs.baro_drift_m = fp.baro_drift_initial_m * standard_normal(streams[STREAM_AIDING])
    for i in range(3):
        fs.imu_sum_gyro_radps[i] = fs.imu_sum_accel_mps2[i] = 0.0
    fs.imu_steps = 0.0
    _sum_imu(fp, fs, x, np.zeros(3), x[_Q : _Q + 4])
    _take_imu(fp, fs, streams, 0.0)
    fs.next_imu_s = fp.imu_period_s
    value = fs.sample
    for sensor in range(AIDING):
        fs.fifo_head[sensor] = 0
        fs.fifo_count[sensor] = 0
        fs.avail_t_s[sensor] = -math.inf
        fs.prev_t_s[sensor] = -math.inf
        for i in range(VALUE_SIZE):
            fs.avail[sensor, i] = math.nan
            fs.prev[sensor, i] = math.nan
        if math.isfinite(fp.period_s[sensor]):
            n = _take_aiding(fp, fs, streams, sensor, 0.0, x, value)
            if n:
                fs.avail_t_s[sensor] = -fp.latency_s[sensor]
                for i in range(VALUE_SIZE):
                    fs.avail[sensor, i] = value[i] if i < n else 0.0
                    fs.prev[sensor, i] = fs.avail[sensor, i]
                fs.prev_t_s[sensor] = fs.avail_t_s[sensor] - fp.period_s[sensor]
            fs.next_s[sensor] = fp.period_s[sensor]
        else:
            fs.next_s[sensor] = NEVER


@nb.njit(cache=True)
def sample_flight_into(fp, fs, streams, t, x, a_W, q_mid):
    """Every sensor due at ``t`` (just after a plant step to the state ``x``, which accelerated at
    ``a_W`` over it with the attitude ``q_mid`` at its middle) takes its sample; every queued
    sample whose latency has passed becomes the sensor's available one.

    Returns
    -------
    int
        :data:`NEW_IMU` if the IMU sampled, plus bit ``1 << (s + 1)`` for each aiding sensor ``s``
        whose sample became available.
    """
    new = 0
    _sum_imu(fp, fs, x, a_W, q_mid)
    if t >= fs.next_imu_s - _EPS_S:
        _take_imu(fp, fs, streams, t)
        fs.next_imu_s += fp.imu_period_s
        new |= NEW_IMU
    value = fs.sample
    for sensor in range(AIDING):
        if t >= fs.next_s[sensor] - _EPS_S:
            n = _take_aiding(fp, fs, streams, sensor, t, x, value)
            if n:
                _push(fs, sensor, t, value, n)
            fs.next_s[sensor] += fp.period_s[sensor]
        while fs.fifo_count[sensor] > 0:
            head = fs.fifo_head[sensor]
            if fs.fifo_t_s[sensor, head] + fp.latency_s[sensor] > t + _EPS_S:
                break
            fs.prev_t_s[sensor] = fs.avail_t_s[sensor]
            fs.avail_t_s[sensor] = fs.fifo_t_s[sensor, head]
            for i in range(VALUE_SIZE):
                fs.prev[sensor, i] = fs.avail[sensor, i]
                fs.avail[sensor, i] = fs.fifo[sensor, head, i]
            fs.fifo_head[sensor] = (head + 1) % FIFO_CAPACITY
            fs.fifo_count[sensor] -= 1
            new |= 1 << (sensor + 1)
    return new


@nb.njit(cache=True, inline="always")
def direct_measurement_into(fp, fs, y):
    """What a controller sees of the flight sensors without an estimator, in the MEAS layout of
    :mod:`tricopter.sensors.suite` (see the module docstring)."""
    ax, ay, az = fs.accel_mps2[0], fs.accel_mps2[1], fs.accel_mps2[2]
    y[0] = math.atan2(ay, az)
    y[1] = math.atan2(-ax, math.sqrt(ay * ay + az * az))
    y[2] = fs.avail[MAG, 0]
    for i in range(3):
        y[3 + i] = fs.gyro_radps[i]
        y[6 + i] = fs.avail[POS, i]
    if fp.has_velocity:
        for i in range(3):
            y[9 + i] = fs.avail[POS, 3 + i]
    else:
        span = fs.avail_t_s[POS] - fs.prev_t_s[POS]
        for i in range(3):
            y[9 + i] = (fs.avail[POS, i] - fs.prev[POS, i]) / span if span > 0.0 else 0.0


@nb.njit(cache=True, inline="always")
def flight_log_into(fs, out):
    """The latest sample of every sensor into ``out`` (:data:`FLIGHT_LOG_NAMES` order)."""
    for i in range(3):
        out[i] = fs.gyro_radps[i]
        out[3 + i] = fs.accel_mps2[i]
    out[6] = fs.avail[BARO, 0]
    out[7] = fs.avail[MAG, 0]
    for i in range(6):
        out[8 + i] = fs.avail[POS, i]
    out[14] = fs.avail[RANGE, 0]
    for i in range(3):
        out[15 + i] = fs.gyro_bias_radps[i]
        out[18 + i] = fs.accel_bias_mps2[i]


@nb.njit(cache=True)
def scale_flight_noise_into(fp, f):
    """Every noise, bias and drift level of a :data:`FLIGHT_SENSORS` record times ``f`` (as
    :meth:`FlightSensorConfig.scaled`; rates, latencies, windows and the hard-iron error kept)."""
    fp.gyro_white_radps *= f
    fp.gyro_bias_initial_radps *= f
    fp.gyro_bias_drive_radps *= f
    fp.accel_white_mps2 *= f
    fp.accel_bias_initial_mps2 *= f
    fp.accel_bias_drive_mps2 *= f
    fp.baro_white_m *= f
    fp.baro_drift_initial_m *= f
    fp.baro_drift_drive_m *= f
    fp.mag_white_rad *= f
    fp.range_white_m *= f
    for i in range(3):
        fp.pos_white_m[i] *= f
        fp.pos_bias_initial_m[i] *= f
        fp.pos_bias_drive_m[i] *= f
        fp.vel_white_mps[i] *= f
