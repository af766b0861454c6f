"""Sensor models: attitude (AHRS), gyro, altitude and vertical speed, horizontal position.

Every error is white noise plus an optional first-order Gauss-Markov drift, sampled at the control
rate. The defaults are those of the Jin & Xian test bed (spec §7): roll and pitch 0.15° white +
0.20° drift, yaw 0.3° + 0.9° (drift correlation time 2 s), gyro 0.3°/s, altitude 5 mm and vertical
speed 1 cm/s. Each sensor draws only from the Generator it is handed at :meth:`SensorSuite.reset`.

The measurement vector (``MEAS_*`` slices):

``[roll, pitch, yaw (rad), w_B (rad/s, 3), p_W (m, 3; z is the altitude), v_W (m/s, 3)]``
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..rotation import euler_from_quat, wrap_angle
from ..state import P_W, Q_WB, V_W, W_B
from ..units import rad

__all__ = [
    "MEAS_EULER",
    "MEAS_NAMES",
    "MEAS_P_W",
    "MEAS_SIZE",
    "MEAS_V_W",
    "MEAS_W_B",
    "GaussMarkov",
    "SensorConfig",
    "SensorSuite",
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


class GaussMarkov:
    """First-order Gauss-Markov process, exactly discretised, started from its stationary law.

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
        self.value = self.a * self.value + self.drive * self._rng.standard_normal(self.sigma.shape)
        return self.value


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


class SensorSuite:
    """All sensors of the vehicle, sampled together once per control period.

    Parameters
    ----------
    config : SensorConfig
    dt_s : float
        Sample interval (the control period), s.
    """

    def __init__(self, config: SensorConfig, dt_s: float):
        c = config
        self.config = c
        self.attitude_drift = GaussMarkov(
            np.array([c.roll_pitch_drift_rad, c.roll_pitch_drift_rad, c.yaw_drift_rad]), c.attitude_drift_tau_s, dt_s
        )
        self.gyro_drift = GaussMarkov(np.full(3, c.gyro_drift_radps), c.gyro_drift_tau_s, dt_s)
        self.white = np.array(
            [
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
            ]
        )
        self._rng_att: np.random.Generator | None = None
        self._rng_white: np.random.Generator | None = None

    def reset(self, rng: np.random.Generator) -> None:
        """Give every sensor its own stream spawned from ``rng`` and draw the initial drifts."""
        att, gyro, white = rng.spawn(3)
        self.attitude_drift.reset(att)
        self.gyro_drift.reset(gyro)
        self._rng_white = white

    def measure(self, x: np.ndarray) -> np.ndarray:
        """Sample every sensor at the true state ``x``; advances the drifts by one period.

        Returns
        -------
        numpy.ndarray, shape (MEAS_SIZE,)
        """
        y = np.empty(MEAS_SIZE)
        y[MEAS_EULER] = euler_from_quat(x[Q_WB]) + self.attitude_drift.step()
        y[MEAS_W_B] = x[W_B] + self.gyro_drift.step()
        y[MEAS_P_W] = x[P_W]
        y[MEAS_V_W] = x[V_W]
        y += self.white * self._rng_white.standard_normal(MEAS_SIZE)
        # keep the measured yaw in (-pi, pi] like the true one
        y[I_MEAS_YAW] = wrap_angle(y[I_MEAS_YAW])
        return y
