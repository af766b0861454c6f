"""The estimator of a run: which kind, how it starts, and what it is handed from the flight sensors.

``[estimator] kind`` is ``"none"`` (the controller sees the sensors' direct measurements,
:func:`tricopter.sensors.flight.direct_measurement_into`), ``"eskf"``
(:mod:`tricopter.estimation.eskf`) or ``"complementary"``
(:mod:`tricopter.estimation.complementary`). Either estimator's output replaces the measurement
for every controller kind, in the layout they all read.

Start: the estimate is the TRUE initial state minus an initial error: the stated offsets
(``initial_*_error``) plus, unless ``draw_initial_error = false``, a draw from the stated initial
standard deviations (from the run's sensor streams, after the sensors' own draws). The bias
estimates start at zero, their variances those of the sensors' per-run biases. This is the
standard start of a Monte Carlo consistency study: the filter's initial covariance is the law of
its initial error. (A real start-up aligns from the first samples instead; that is not modelled.)

Hand-over: every IMU sample goes to the estimator as it is taken; every aiding sample as it
becomes available (after its latency), with the time it was taken: position and, for GNSS and
RTK, velocity; the barometer's altitude (``fuse_baro``); the magnetometer's heading. The
rangefinder is logged, not fused.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numba as nb
import numpy as np

from ..params import new_record
from ..sensors.flight import BARO, MAG, NEW_IMU, POS, STREAM_AIDING, FlightSensorConfig
from ..streams import standard_normal
from .complementary import (
    COMPLEMENTARY_PARAMS,
    COMPLEMENTARY_STATE,
    ComplementaryConfig,
    complementary_imu_into,
    complementary_log_into,
    complementary_measure_into,
    complementary_output_into,
    complementary_params,
    complementary_reset_into,
)
from .eskf import BARO as EST_BARO
from .eskf import (
    ERR_SIZE,
    ESKF_LOG_NAMES,
    ESKF_LOG_SIZE,
    ESKF_PARAMS,
    ESKF_STATE,
    eskf_imu_into,
    eskf_log_into,
    eskf_measure_into,
    eskf_output_into,
    eskf_params,
    eskf_reset_into,
)
from .eskf import HEADING as EST_HEADING
from .eskf import POSITION as EST_POSITION
from .eskf import VELOCITY as EST_VELOCITY

__all__ = [
    "COMPLEMENTARY",
    "ESKF",
    "ESTIMATOR",
    "ESTIMATOR_KINDS",
    "EST_LOG_NAMES",
    "EST_LOG_SIZE",
    "NONE",
    "EstimatorConfig",
    "estimate_output_into",
    "estimator_log_into",
    "estimator_record",
    "estimator_step_into",
    "reset_estimator_into",
]

NONE, ESKF, COMPLEMENTARY = 0, 1, 2
ESTIMATOR_KINDS = {"none": NONE, "eskf": ESKF, "complementary": COMPLEMENTARY}
EST_LOG_NAMES = ESKF_LOG_NAMES
"""The estimate's logged columns (the complementary filter fills what it has, NaN the rest)."""
EST_LOG_SIZE = ESKF_LOG_SIZE

ESTIMATOR = np.dtype(
    [
        ("kind", "i8"),
        ("fuse_baro", "i8"),
        ("has_velocity", "i8"),
        ("error_offset", "f8", (9,)),  # [dp, dv, dtheta]: truth minus estimate at the start
        ("error_std", "f8", (9,)),  # drawn on top (0: none)
        ("P0_diag", "f8", (ERR_SIZE,)),
        ("eskf_p", ESKF_PARAMS),
        ("eskf", ESKF_STATE),
        ("comp_p", COMPLEMENTARY_PARAMS),
        ("comp", COMPLEMENTARY_STATE),
    ],
    align=True,
)
"""An estimator of any kind: its parameters and its state (the unused kind's part idle)."""


@dataclass(frozen=True)
class EstimatorConfig:
    """A validated ``[estimator]`` table (``docs/sensors.md``).

    Attributes
    ----------
    kind : str
        ``"none"``, ``"eskf"`` or ``"complementary"``.
    initial_position_error_m, initial_velocity_error_mps, initial_attitude_error_deg : tuple of 3 float
        Offsets of the initial estimate (truth minus estimate; the attitude as the body-frame
        rotation vector from the estimate to the truth).
    initial_position_std_m, initial_velocity_std_mps, initial_attitude_std_deg : tuple of 3 float or None
        Initial standard deviations (None: from the sensors, see :func:`estimator_record`).
    draw_initial_error : bool
    gate_sigma : float
        The ESKF's innovation gate.
    align_s : float
        The ESKF's alignment phase after the start: no gate, biases held.
    fuse_baro : bool
    position_std_m, velocity_std_mps : tuple of 3 float or None
    baro_std_m, heading_std_rad : float or None
        The ESKF's measurement noise (None: from the sensors).
    complementary : ComplementaryConfig
    """

    kind: str = "none"
    initial_position_error_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    initial_velocity_error_mps: tuple[float, float, float] = (0.0, 0.0, 0.0)
    initial_attitude_error_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)
    initial_position_std_m: tuple[float, float, float] | None = None
    initial_velocity_std_mps: tuple[float, float, float] = (0.1, 0.1, 0.1)
    initial_attitude_std_deg: tuple[float, float, float] = (2.0, 2.0, 5.0)
    draw_initial_error: bool = True
    gate_sigma: float = 5.0
    align_s: float = 0.0
    fuse_baro: bool = True
    position_std_m: tuple[float, float, float] | None = None
    velocity_std_mps: tuple[float, float, float] | None = None
    baro_std_m: float | None = None
    heading_std_rad: float | None = None
    complementary: ComplementaryConfig = field(default_factory=ComplementaryConfig)


_FLOOR = 1e-6  # a measurement std the filter may assume when the sensor is noiseless


def _floor(v: float, low: float = _FLOOR) -> float:
    return max(float(v), low)


def sensor_model_defaults(sensors: FlightSensorConfig) -> dict[str, object]:
    """The filter's measurement noise from the sensors' own figures: white noise and the bias or
    drift that the filter does not model, added in quadrature."""
    p, b, m = sensors.position, sensors.baro, sensors.mag
    pos = tuple(_floor(math.hypot(n, s)) for n, s in zip(p.noise_m, p.bias_initial_m, strict=True))
    vel = tuple(_floor(n) for n in p.velocity_noise_mps) if p.velocity else (1.0, 1.0, 1.0)
    baro = _floor(math.hypot(b.noise, b.drift_initial, b.drift_walk_rts * 10.0))  # ~10 s of drift
    heading = _floor(math.hypot(m.noise, m.hard_iron_rad))
    return {"position_std_m": pos, "velocity_std_mps": vel, "baro_std_m": baro, "heading_std_rad": heading}


def estimator_record(config: EstimatorConfig, sensors: FlightSensorConfig | None, gravity_mps2: float) -> np.record:
    """The :data:`ESTIMATOR` record of ``config`` for a vehicle with ``sensors``.

    Raises
    ------
    ValueError
        An estimator without flight sensors, or an ESKF whose delay does not fit its IMU buffer.
    """
    e = new_record(ESTIMATOR)
    e.kind = ESTIMATOR_KINDS[config.kind]
    if e.kind == NONE:
        return e
    if sensors is None:
        raise ValueError(f"estimator kind {config.kind!r} needs flight sensors ([sensors] kind = 'flight')")
    model = sensor_model_defaults(sensors)
    chosen = {k: getattr(config, k) if getattr(config, k) is not None else v for k, v in model.items()}
    e.fuse_baro = int(config.fuse_baro)
    e.has_velocity = int(sensors.position.velocity)
    e.error_offset[:] = (
        *config.initial_position_error_m,
        *config.initial_velocity_error_mps,
        *np.radians(config.initial_attitude_error_deg),
    )
    pos_std = config.initial_position_std_m or chosen["position_std_m"]
    std = np.array([*pos_std, *config.initial_velocity_std_mps, *np.radians(config.initial_attitude_std_deg)])
    e.error_std[:] = std if config.draw_initial_error else 0.0
    imu = sensors.imu
    P0 = np.empty(ERR_SIZE)
    # the filter's initial variance: the drawn spread plus the offsets it is told nothing of
    P0[:9] = np.maximum(std**2 + np.asarray(e.error_offset) ** 2, _FLOOR**2)
    P0[9:12] = _floor(imu.gyro_bias_initial_radps) ** 2
    P0[12:15] = _floor(imu.accel_bias_initial_mps2) ** 2
    e.P0_diag[:] = P0
    if e.kind == ESKF:
        latencies = [sensors.position.latency_s, sensors.mag.latency_s] + (
            [sensors.baro.latency_s] if config.fuse_baro else []
        )
        e.eskf_p = eskf_params(
            imu_rate_hz=imu.rate_hz,
            gyro_noise_density_radps_rthz=_floor(imu.gyro_noise_density_radps_rthz),
            accel_noise_density_mps2_rthz=_floor(imu.accel_noise_density_mps2_rthz),
            gyro_bias_walk_radps_rts=_floor(imu.gyro_bias_walk_radps_rts, 1e-9),
            accel_bias_walk_mps2_rts=_floor(imu.accel_bias_walk_mps2_rts, 1e-9),
            gate_sigma=config.gate_sigma,
            align_s=config.align_s,
            delay_s=max(latencies),
            gravity_mps2=gravity_mps2,
            **chosen,
        )
    else:
        e.comp_p = complementary_params(config.complementary, gravity_mps2)
    return e


@nb.njit(cache=True, inline="always")
def _quat_mul(a, b, out):
    out[0] = a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3]
    out[1] = a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2]
    out[2] = a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1]
    out[3] = a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0]


@nb.njit(cache=True)
def reset_estimator_into(e, fs, streams, x, t_s):
    """Start the estimator at ``t_s`` from the true state ``x`` minus its initial error (9 normals
    from the aiding sensors' stream, drawn whether or not their std is zero)."""
    if e.kind == NONE:
        return
    err = np.empty(9)
    for i in range(9):
        err[i] = e.error_offset[i] + e.error_std[i] * standard_normal(streams[STREAM_AIDING])
    p = np.empty(3)
    v = np.empty(3)
    for i in range(3):
        p[i] = x[i] - err[i]
        v[i] = x[3 + i] - err[3 + i]
    # q_hat = q_true (x) exp(-dtheta)
    th = -err[6:9]
    angle = math.sqrt(th[0] * th[0] + th[1] * th[1] + th[2] * th[2])
    dq = np.array([1.0, 0.0, 0.0, 0.0])
    if angle > 0.0:
        s = math.sin(0.5 * angle) / angle
        dq[0], dq[1], dq[2], dq[3] = math.cos(0.5 * angle), th[0] * s, th[1] * s, th[2] * s
    q = np.empty(4)
    _quat_mul(x[6:10], dq, q)
    zero = np.zeros(3)
    if e.kind == ESKF:
        eskf_reset_into(e.eskf_p, e.eskf, t_s, p, v, q, zero, zero, e.P0_diag)
    else:
        complementary_reset_into(e.comp_p, e.comp, t_s, p, v, q, zero)


@nb.njit(cache=True, inline="always")
def _measure(e, sensor, t_sample, value):
    if e.kind == ESKF:
        eskf_measure_into(e.eskf_p, e.eskf, sensor, t_sample, value)
    else:
        complementary_measure_into(e.comp_p, e.comp, sensor, t_sample, value)


@nb.njit(cache=True)
def estimator_step_into(e, fs, new):
    """Hand the estimator what the flight sensors produced in this plant step (``new``, the bits
    of :func:`tricopter.sensors.flight.sample_flight_into`): the IMU sample first, then each
    aiding sample that became available."""
    if e.kind == NONE or new == 0:
        return
    if new & NEW_IMU:
        if e.kind == ESKF:
            eskf_imu_into(e.eskf_p, e.eskf, fs.imu_t_s, fs.gyro_radps, fs.accel_mps2)
        else:
            complementary_imu_into(e.comp_p, e.comp, fs.imu_t_s, fs.gyro_radps, fs.accel_mps2)
    if new & (1 << (POS + 1)):
        _measure(e, EST_POSITION, fs.avail_t_s[POS], fs.avail[POS, 0:3])
        if e.has_velocity:
            _measure(e, EST_VELOCITY, fs.avail_t_s[POS], fs.avail[POS, 3:6])
    if e.fuse_baro and new & (1 << (BARO + 1)):
        _measure(e, EST_BARO, fs.avail_t_s[BARO], fs.avail[BARO, 0:1])
    if new & (1 << (MAG + 1)):
        _measure(e, EST_HEADING, fs.avail_t_s[MAG], fs.avail[MAG, 0:1])


@nb.njit(cache=True, inline="always")
def estimate_output_into(e, y):
    """The current estimate in the measurement layout (for kinds other than ``none``)."""
    if e.kind == ESKF:
        eskf_output_into(e.eskf_p, e.eskf, y)
    else:
        complementary_output_into(e.comp_p, e.comp, y)


@nb.njit(cache=True, inline="always")
def estimator_log_into(e, out):
    """The ``est_*`` columns (:data:`EST_LOG_NAMES`)."""
    if e.kind == ESKF:
        eskf_log_into(e.eskf, out)
    elif e.kind == COMPLEMENTARY:
        complementary_log_into(e.comp, out)
    else:
        for i in range(out.shape[0]):
            out[i] = math.nan
