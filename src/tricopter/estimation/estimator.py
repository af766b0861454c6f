"""The estimator of a run: which kind, how it starts, and what it is handed from the flight sensors.

``[estimator] kind`` is ``"none"`` (the controller sees the sensors' direct measurements,
:func:`tricopter.sensors.flight.direct_measurement_into`), ``"eskf"``
(:mod:`tricopter.estimation.eskf`) or ``"complementary"``
(:mod:`tricopter.estimation.complementary`). Either estimator's output replaces the measurement
for every controller kind, in the layout they all read.

Start: the estimate is the TRUE initial state minus an initial error: the stated offsets
(``initial_*_error``) plus, unless ``draw_initial_error = false``, a draw from the stated initial
standard deviations (from the estimator's own stream: choosing an estimator changes no sensor's
sequence). The bias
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
from ..rotation import quat_exp_core, quat_mul_core
from ..sensors.flight import BARO, MAG, NEW_IMU, POS, FlightSensorConfig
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
    "DEFAULT_FILTER_RATE_HZ",
    "ESKF",
    "ESTIMATOR",
    "ESTIMATOR_KINDS",
    "EST_LOG_NAMES",
    "EST_LOG_SIZE",
    "NONE",
    "EstimatorConfig",
    "default_filter_rate_hz",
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
    filter_rate_hz : float or None
        The ESKF's rate (Hz), a whole fraction of the IMU rate (None: :func:`default_filter_rate_hz`).
    fuse_baro : bool
    position_std_m, velocity_std_mps : tuple of 3 float or None
    baro_std_m, heading_std_rad : float or None
        The ESKF's measurement noise (None: from the sensors).
    complementary : ComplementaryConfig
    model : dict or None
        What the filter assumes of the sensors (:func:`filter_model`), the ESKF's measurement
        noise keys above taking precedence; resolved when the scenario is read.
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
    filter_rate_hz: float | None = None
    fuse_baro: bool = True
    position_std_m: tuple[float, float, float] | None = None
    velocity_std_mps: tuple[float, float, float] | None = None
    baro_std_m: float | None = None
    heading_std_rad: float | None = None
    complementary: ComplementaryConfig = field(default_factory=ComplementaryConfig)
    model: dict | None = None


FLOORS = {
    "position_std_m": 1e-4,
    "velocity_std_mps": 1e-3,
    "baro_std_m": 1e-2,
    "heading_std_rad": 1e-3,
    "gyro_noise_density_radps_rthz": 1e-5,
    "accel_noise_density_mps2_rthz": 1e-4,
    "gyro_bias_walk_radps_rts": 1e-7,
    "accel_bias_walk_mps2_rts": 1e-6,
    "gyro_bias_std_radps": 1e-5,
    "accel_bias_std_mps2": 1e-4,
}
"""The least noise the filter assumes of each sensor (noiseless sensors still leave the truth's
discretisation, which a filter too sure of itself would gate out)."""


DEFAULT_FILTER_RATE_HZ = 100.0
"""The ESKF's rate at most, by default (PX4 EKF2 and ArduPilot EKF3 predict at about 100 Hz)."""


def default_filter_rate_hz(imu_rate_hz: float) -> float:
    """The ESKF's default rate: the IMU rate divided by the smallest whole number that brings it to
    :data:`DEFAULT_FILTER_RATE_HZ` or below (100 Hz from 500 Hz or 1 kHz, 83.3 Hz from 250 Hz)."""
    return imu_rate_hz / math.ceil(imu_rate_hz / DEFAULT_FILTER_RATE_HZ - 1e-9)


def _floored(key: str, value: float) -> float:
    return max(float(value), FLOORS[key])


def filter_model(sensors: FlightSensorConfig) -> dict[str, object]:
    """What the filter assumes of the sensors, from their own figures (``docs/sensors.md``): the
    IMU's noise densities and bias walks (a Gauss-Markov bias as the walk of the same short-term
    spread, ``sigma sqrt(2 / tau)``), the biases' initial spread, and each aiding sensor's white
    noise with the bias or drift the filter does not model added in quadrature (the barometer's
    drift over 10 s). Resolved once, when the scenario is read, so that a sweep's ``sensor_noise``
    factor changes the sensors and not the filter."""
    imu, p, b, m = sensors.imu, sensors.position, sensors.baro, sensors.mag
    if imu.bias_model == "gauss_markov":
        gyro_walk = imu.gyro_bias_initial_radps * math.sqrt(2.0 / imu.bias_tau_s)
        accel_walk = imu.accel_bias_initial_mps2 * math.sqrt(2.0 / imu.bias_tau_s)
    else:
        gyro_walk, accel_walk = imu.gyro_bias_walk_radps_rts, imu.accel_bias_walk_mps2_rts
    model = {
        "position_std_m": tuple(math.hypot(n, s) for n, s in zip(p.noise_m, p.bias_initial_m, strict=True)),
        "velocity_std_mps": tuple(p.velocity_noise_mps) if p.velocity else (1.0, 1.0, 1.0),
        "baro_std_m": math.hypot(b.noise, b.drift_initial, b.drift_walk_rts * math.sqrt(10.0)),
        "heading_std_rad": math.hypot(m.noise, m.hard_iron_rad),
        "gyro_noise_density_radps_rthz": imu.gyro_noise_density_radps_rthz,
        "accel_noise_density_mps2_rthz": imu.accel_noise_density_mps2_rthz,
        "gyro_bias_walk_radps_rts": gyro_walk,
        "accel_bias_walk_mps2_rts": accel_walk,
        "gyro_bias_std_radps": imu.gyro_bias_initial_radps,
        "accel_bias_std_mps2": imu.accel_bias_initial_mps2,
    }
    return {k: tuple(_floored(k, x) for x in v) if isinstance(v, tuple) else _floored(k, v) for k, v in model.items()}


def estimator_record(config: EstimatorConfig, sensors: FlightSensorConfig | None, gravity_mps2: float) -> np.record:
    """The :data:`ESTIMATOR` record of ``config`` (its filter model resolved, :func:`filter_model`)
    for a vehicle with ``sensors`` (their rates and latencies).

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
    model = config.model if config.model is not None else filter_model(sensors)
    e.fuse_baro = int(config.fuse_baro)
    e.has_velocity = int(sensors.position.velocity)
    e.error_offset[:] = (
        *config.initial_position_error_m,
        *config.initial_velocity_error_mps,
        *np.radians(config.initial_attitude_error_deg),
    )
    pos_std = config.initial_position_std_m or model["position_std_m"]
    std = np.array([*pos_std, *config.initial_velocity_std_mps, *np.radians(config.initial_attitude_std_deg)])
    e.error_std[:] = std if config.draw_initial_error else 0.0
    P0 = np.empty(ERR_SIZE)
    # the filter's initial variance: the drawn spread plus the offsets it is told nothing of
    P0[:9] = np.maximum(std**2 + np.asarray(e.error_offset) ** 2, 1e-12)
    P0[9:12] = model["gyro_bias_std_radps"] ** 2
    P0[12:15] = model["accel_bias_std_mps2"] ** 2
    e.P0_diag[:] = P0
    if e.kind == ESKF:
        latencies = [sensors.position.latency_s, sensors.mag.latency_s] + (
            [sensors.baro.latency_s] if config.fuse_baro else []
        )
        keys = (
            "gyro_noise_density_radps_rthz", "accel_noise_density_mps2_rthz", "gyro_bias_walk_radps_rts",
            "accel_bias_walk_mps2_rts", "position_std_m", "velocity_std_mps", "baro_std_m", "heading_std_rad",
        )  # fmt: skip
        e.eskf_p = eskf_params(
            imu_rate_hz=sensors.imu.rate_hz,
            filter_rate_hz=config.filter_rate_hz or default_filter_rate_hz(sensors.imu.rate_hz),
            gate_sigma=config.gate_sigma,
            align_s=config.align_s,
            delay_s=max(latencies),
            gravity_mps2=gravity_mps2,
            **{k: model[k] for k in keys},
        )
    else:
        e.comp_p = complementary_params(
            config.complementary,
            gravity_mps2,
            1.0 / sensors.position.rate_hz,
            1.0 / sensors.baro.rate_hz,
            sensors.position.source,
        )
    return e


@nb.njit(cache=True)
def reset_estimator_into(e, stream, x, t_s):
    """Start the estimator at ``t_s`` from the true state ``x`` minus its initial error (9 normals
    from its own ``stream``, drawn whether or not their std is zero)."""
    if e.kind == NONE:
        return
    err = np.empty(9)
    for i in range(9):
        err[i] = e.error_offset[i] + e.error_std[i] * standard_normal(stream)
    p = np.empty(3)
    v = np.empty(3)
    for i in range(3):
        p[i] = x[i] - err[i]
        v[i] = x[3 + i] - err[3 + i]
    # q_hat = q_true (x) exp(-dtheta)
    dw, dx, dy, dz = quat_exp_core(-err[6], -err[7], -err[8])
    q = np.empty(4)
    q[0], q[1], q[2], q[3] = quat_mul_core(x[6], x[7], x[8], x[9], dw, dx, dy, dz)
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


@nb.njit(cache=True, inline="always")
def _hand_aiding(e, fs, new):
    if new & (1 << (POS + 1)):
        _measure(e, EST_POSITION, fs.avail_t_s[POS], fs.avail[POS, 0:3])
        if e.has_velocity:
            _measure(e, EST_VELOCITY, fs.avail_t_s[POS], fs.avail[POS, 3:6])
    if e.fuse_baro and new & (1 << (BARO + 1)):
        _measure(e, EST_BARO, fs.avail_t_s[BARO], fs.avail[BARO, 0:1])
    if new & (1 << (MAG + 1)):
        _measure(e, EST_HEADING, fs.avail_t_s[MAG], fs.avail[MAG, 0:1])


@nb.njit(cache=True)
def estimator_step_into(e, fs, new):
    """Hand the estimator what the flight sensors produced in this plant step (``new``, the bits
    of :func:`tricopter.sensors.flight.sample_flight_into`).

    The complementary filter takes the IMU sample first, then each aiding sample that became
    available. The ESKF takes the aiding samples first: what its horizon cannot fuse yet waits in
    its queues, so that the filter step the IMU sample then takes fuses everything it reaches
    together (one update per sensor, one injection and one output recomputation in all, not one
    each per sample); such a sample, taken after the filter's time before that step, is no longer
    counted ``late`` for being fused at a grid time after it."""
    if e.kind == NONE or new == 0:
        return
    if e.kind == ESKF:
        _hand_aiding(e, fs, new)
        if new & NEW_IMU:
            eskf_imu_into(e.eskf_p, e.eskf, fs.imu_t_s, fs.gyro_radps, fs.accel_mps2)
        return
    if new & NEW_IMU:
        complementary_imu_into(e.comp_p, e.comp, fs.imu_t_s, fs.gyro_radps, fs.accel_mps2)
    _hand_aiding(e, fs, new)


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
