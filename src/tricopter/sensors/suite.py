"""The test-bed sensors: attitude (AHRS), gyro, altitude and vertical speed, horizontal position.

Every error is white noise plus an optional first-order Gauss-Markov drift, sampled at the control
rate. The defaults are those of the Jin & Xian test bed (spec §7): roll and pitch 0.15° white +
0.20° drift, yaw 0.3° + 0.9° (drift correlation time 2 s), gyro 0.3°/s, altitude 5 mm and vertical
speed 1 cm/s.

The per-sample math is compiled once (:func:`measure_into`, :func:`reset_sensors_into`) on a
:data:`SENSOR_PARAMS` and a :data:`SENSOR_STATE` record and three random streams (attitude drift,
gyro drift, white noise; :mod:`tricopter.streams`). :class:`SensorSuite` builds and holds them for
Python callers. The measurement vector (``MEAS_*`` slices):

``[roll, pitch, yaw (rad), w_B (rad/s, 3), p_W (m, 3; z is the altitude), v_W (m/s, 3)]``
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba as nb
import numpy as np

from ..params import new_record
from ..rotation import EULER_MEMO_SIZE, euler_of_state_core, wrap_angle_core
from ..state import P_W, Q_WB, STATE_SIZE, V_W, W_B
from ..streams import SharedStreams, standard_normal, standard_normals_into
from ..units import rad

__all__ = [
    "MEAS_EULER",
    "MEAS_NAMES",
    "MEAS_P_W",
    "MEAS_SIZE",
    "MEAS_V_W",
    "MEAS_W_B",
    "N_SENSOR_STREAMS",
    "SENSOR_PARAMS",
    "SENSOR_STATE",
    "GaussMarkov",
    "SensorConfig",
    "SensorSuite",
    "gauss_markov_step_into",
    "measure_into",
    "reset_sensors_into",
]

MEAS_EULER = slice(0, 3)
MEAS_W_B = slice(3, 6)
MEAS_P_W = slice(6, 9)
MEAS_V_W = slice(9, 12)
MEAS_SIZE = 12
I_MEAS_YAW = MEAS_EULER.start + 2
MEAS_NAMES: tuple[str, ...] = (
    "meas_roll_rad",
    "meas_pitch_rad",
    "meas_yaw_rad",
    "meas_w_B_x_radps",
    "meas_w_B_y_radps",
    "meas_w_B_z_radps",
    "meas_p_W_x_m",
    "meas_p_W_y_m",
    "meas_p_W_z_m",
    "meas_v_W_x_mps",
    "meas_v_W_y_mps",
    "meas_v_W_z_mps",
)

N_SENSOR_STREAMS = 3
"""Streams of a sensor suite: attitude drift, gyro drift, white noise (in this order)."""

SENSOR_PARAMS = np.dtype(
    [
        ("attitude_sigma_rad", "f8", (3,)),  # stationary std of the roll, pitch, yaw drifts
        ("attitude_a", "f8"),  # exp(-dt/tau): the drift's factor per sample
        ("attitude_drive_rad", "f8", (3,)),  # sigma sqrt(1 - a^2)
        ("gyro_sigma_radps", "f8", (3,)),
        ("gyro_a", "f8"),
        ("gyro_drive_radps", "f8", (3,)),
        ("white", "f8", (MEAS_SIZE,)),  # white-noise std of every measurement (MEAS layout)
    ],
    align=True,
)
SENSOR_STATE = np.dtype(
    [
        ("attitude_drift_rad", "f8", (3,)),
        ("gyro_drift_radps", "f8", (3,)),
        ("draws", "f8", (MEAS_SIZE,)),  # scratch: a sample's normal draws
    ],
    align=True,
)
_Q, _W, _P, _V = Q_WB.start, W_B.start, P_W.start, V_W.start
_YAW = I_MEAS_YAW


@nb.njit(cache=True, inline="always")
def gauss_markov_step_into(value, a, drive, stream, draws):
    """Advance a first-order Gauss-Markov process one sample, in place:
    ``b[k+1] = a b[k] + drive n[k]``, one normal per channel from ``stream`` (drawn into the
    scratch ``draws`` first, as a block)."""
    n = value.shape[0]
    standard_normals_into(stream, draws[:n])
    for i in range(n):
        value[i] = a * value[i] + drive[i] * draws[i]


@nb.njit(cache=True)
def reset_sensors_into(sp, ss, streams):
    """Draw the initial drifts from their stationary laws (3 normals from the attitude stream,
    3 from the gyro stream)."""
    for i in range(3):
        ss.attitude_drift_rad[i] = sp.attitude_sigma_rad[i] * standard_normal(streams[0])
    for i in range(3):
        ss.gyro_drift_radps[i] = sp.gyro_sigma_radps[i] * standard_normal(streams[1])


@nb.njit(cache=True, error_model="numpy")
def measure_into(x, sp, ss, streams, y, euler_memo):
    """Sample every sensor at the true state ``x`` into ``y`` (MEAS layout); advances the drifts
    by one period.

    Draws, in this order, 3 normals from ``streams[0]`` (attitude drift), 3 from ``streams[1]``
    (gyro drift) and 12 from ``streams[2]`` (white noise, MEAS order). The measured yaw is kept in
    ``(-pi, pi]`` like the true one.

    Parameters
    ----------
    x : numpy.ndarray, shape (STATE_SIZE,)
    sp, ss : numpy.record
        :data:`SENSOR_PARAMS` and :data:`SENSOR_STATE` (updated).
    streams : numpy.ndarray, shape (N_SENSOR_STREAMS, STREAM_SIZE)
    y : numpy.ndarray, shape (MEAS_SIZE,)
    euler_memo : numpy.ndarray, shape (EULER_MEMO_SIZE,)
        The true attitude's Euler angles, shared with the period's metrics
        (:func:`~tricopter.rotation.euler_of_state_core`).
    """
    roll, pitch, yaw = euler_of_state_core(euler_memo, x[_Q], x[_Q + 1], x[_Q + 2], x[_Q + 3])
    att, draws = ss.attitude_drift_rad, ss.draws
    gauss_markov_step_into(att, sp.attitude_a, sp.attitude_drive_rad, streams[0], draws)
    y[0] = roll + att[0]
    y[1] = pitch + att[1]
    y[2] = yaw + att[2]
    gyro = ss.gyro_drift_radps
    gauss_markov_step_into(gyro, sp.gyro_a, sp.gyro_drive_radps, streams[1], draws)
    for i in range(3):
        y[3 + i] = x[_W + i] + gyro[i]
        y[6 + i] = x[_P + i]
        y[9 + i] = x[_V + i]
    white = sp.white
    standard_normals_into(streams[2], draws)
    for i in range(MEAS_SIZE):
        y[i] += white[i] * draws[i]
    y[_YAW] = wrap_angle_core(y[_YAW])


@dataclass(frozen=True)
class SensorConfig:
    """Noise levels (one standard deviation) of every sensor. Zero switches a term off.

    Attributes
    ----------
    roll_pitch_white_rad, roll_pitch_drift_rad : float
    yaw_white_rad, yaw_drift_rad : float
    attitude_drift_tau_s : float
    gyro_white_radps, gyro_drift_radps, gyro_drift_tau_s : float
    altitude_white_m, vertical_speed_white_mps : float
    horizontal_position_white_m, horizontal_velocity_white_mps : float
    """

    roll_pitch_white_rad: float = float(rad(0.15))
    roll_pitch_drift_rad: float = float(rad(0.20))
    yaw_white_rad: float = float(rad(0.3))
    yaw_drift_rad: float = float(rad(0.9))
    attitude_drift_tau_s: float = 2.0
    gyro_white_radps: float = float(rad(0.3))
    gyro_drift_radps: float = 0.0
    gyro_drift_tau_s: float = 100.0
    altitude_white_m: float = 0.005
    vertical_speed_white_mps: float = 0.01
    horizontal_position_white_m: float = 0.02
    horizontal_velocity_white_mps: float = 0.05

    @classmethod
    def noiseless(cls) -> SensorConfig:
        """Perfect sensors (every level zero)."""
        return cls(**{name: 0.0 for name in cls.__dataclass_fields__ if not name.endswith("tau_s")})


def sensor_params(config: SensorConfig, dt_s: float) -> np.record:
    """The :data:`SENSOR_PARAMS` record of ``config`` sampled every ``dt_s`` (the control period):
    exact discretisation of the drifts, ``a = exp(-dt/tau)`` and ``drive = sigma sqrt(1 - a^2)``."""
    c = config
    sp = new_record(SENSOR_PARAMS)
    sp.attitude_sigma_rad[:] = (c.roll_pitch_drift_rad, c.roll_pitch_drift_rad, c.yaw_drift_rad)
    sp.attitude_a = math.exp(-dt_s / c.attitude_drift_tau_s)
    sp.attitude_drive_rad[:] = sp.attitude_sigma_rad * math.sqrt(1.0 - sp.attitude_a * sp.attitude_a)
    sp.gyro_sigma_radps[:] = c.gyro_drift_radps
    sp.gyro_a = math.exp(-dt_s / c.gyro_drift_tau_s)
    sp.gyro_drive_radps[:] = sp.gyro_sigma_radps * math.sqrt(1.0 - sp.gyro_a * sp.gyro_a)
    sp.white[:] = (
        c.roll_pitch_white_rad,
        c.roll_pitch_white_rad,
        c.yaw_white_rad,
        *(c.gyro_white_radps,) * 3,
        c.horizontal_position_white_m,
        c.horizontal_position_white_m,
        c.altitude_white_m,
        c.horizontal_velocity_white_mps,
        c.horizontal_velocity_white_mps,
        c.vertical_speed_white_mps,
    )
    return sp


__all__.append("sensor_params")


class SensorSuite:
    """All sensors of the vehicle, sampled together once per control period (for Python callers;
    simulations run :func:`measure_into` directly).

    Parameters
    ----------
    config : SensorConfig
    dt_s : float
        Sample interval (the control period), s.
    """

    def __init__(self, config: SensorConfig, dt_s: float):
        self.config = config
        self.dt_s = float(dt_s)
        self.params = sensor_params(config, dt_s)
        self.state = new_record(SENSOR_STATE)
        self._rngs: tuple[np.random.Generator, ...] | None = None

    def reset(self, rng: np.random.Generator) -> None:
        """Give the sensors three streams spawned from ``rng`` (attitude drift, gyro drift, white
        noise) and draw the initial drifts."""
        self._rngs = tuple(rng.spawn(N_SENSOR_STREAMS))
        with SharedStreams(self._rngs) as streams:
            reset_sensors_into(self.params, self.state, streams)

    def measure(self, x: np.ndarray) -> np.ndarray:
        """Sample every sensor at the true state ``x``; advances the drifts by one period.

        Returns
        -------
        numpy.ndarray, shape (MEAS_SIZE,)
        """
        if self._rngs is None:
            raise RuntimeError("reset the SensorSuite with a Generator before measuring")
        y = np.empty(MEAS_SIZE)
        with SharedStreams(self._rngs) as streams:
            x = np.ascontiguousarray(x, dtype=float).reshape(STATE_SIZE)
            measure_into(x, self.params, self.state, streams, y, np.zeros(EULER_MEMO_SIZE))
        return y


class GaussMarkov:
    """First-order Gauss-Markov process, exactly discretised, started from its stationary law
    (:func:`gauss_markov_step_into`, as the sensors' drifts run it).

    ``b[k+1] = a b[k] + sigma sqrt(1 - a^2) n[k]`` with ``a = exp(-dt/tau)``, so that the
    standard deviation is ``sigma`` at every sample and the correlation time is ``tau``.

    Parameters
    ----------
    sigma : numpy.ndarray, shape (n,)
        Stationary standard deviation of each channel.
    tau_s : float
        Correlation time (s), > 0.
    dt_s : float
        Sample interval (s), > 0.
    """

    def __init__(self, sigma: np.ndarray, tau_s: float, dt_s: float):
        self.sigma = np.asarray(sigma, dtype=float)
        self.a = math.exp(-dt_s / tau_s)
        self.drive = self.sigma * math.sqrt(1.0 - self.a * self.a)
        self.value = np.zeros_like(self.sigma)
        self._rng: np.random.Generator | None = None

    def reset(self, rng: np.random.Generator) -> None:
        """Draw the initial value from the stationary law; later draws use ``rng`` too."""
        self._rng = rng
        self.value = self.sigma * rng.standard_normal(self.sigma.shape)

    def step(self) -> np.ndarray:
        """Advance one sample and return the new value."""
        with SharedStreams((self._rng,)) as streams:
            value = self.value.copy()
            _gm_step(value, self.a, self.drive, streams[0])
        self.value = value
        return self.value


@nb.njit(cache=True)
def _gm_step(value, a, drive, stream):
    gauss_markov_step_into(value, a, drive, stream, np.empty(value.shape[0]))
