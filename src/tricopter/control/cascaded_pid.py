"""Baseline controller: cascaded attitude (angle P -> body-rate PI) and altitude PID, through the mixer.

* Angle loop: Euler-rate set point ``kp_att (eta_d - eta) + eta_d_dot``, mapped to a body-rate set
  point with ``Psi`` of the measured attitude.
* Rate loop: PI (optional filtered D) on the body-rate error gives an angular acceleration,
  turned into torque with the *nominal* inertia, ``tau = J a + w x J w``.
* Altitude: PID on the height error with the derivative on the measured vertical speed, plus
  gravity feed-forward and tilt compensation: ``F = m (g + a_z) / (cos(roll) cos(pitch))``.
* Allocation with :func:`tricopter.allocation.allocate` (attitude torques before collective) on
  the nominal ``b`` and ``c``; the wrench the mixer could realise is fed back to every integrator
  (back-calculation anti-windup).

Gains are in acceleration units (1/s, 1/s², ...) so one set suits vehicles of any size whose
actuators are about as fast; the defaults are for 30-60 ms actuator lags.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..allocation import MixerModel
from ..params import VehicleParams
from ..references.setpoint import REF_RATE
from ..rotation import euler_rate_matrix
from .channels import I_ALT, MIN_TILT_COMPENSATION, ChannelMixer, altitude_limit_only, channel_errors
from .pid_element import PIDElement

__all__ = ["CascadedPID", "CascadedPIDGains"]


@dataclass(frozen=True)
class CascadedPIDGains:
    """Gains of :class:`CascadedPID` (per axis: roll, pitch, yaw).

    Attributes
    ----------
    attitude_kp_per_s : tuple of 3 float
        Angle-loop gain (1/s).
    rate_kp_per_s, rate_ki_per_s2, rate_kd : tuple of 3 float
        Rate-loop PID on the body-rate error, output in rad/s².
    rate_derivative_filter_s : float
    altitude_kp_per_s2, altitude_ki_per_s3, altitude_kd_per_s : float
        Altitude PID, output in m/s².
    """

    attitude_kp_per_s: tuple[float, float, float] = (6.0, 6.0, 4.0)
    rate_kp_per_s: tuple[float, float, float] = (18.0, 18.0, 12.0)
    rate_ki_per_s2: tuple[float, float, float] = (40.0, 40.0, 20.0)
    rate_kd: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rate_derivative_filter_s: float = 0.01
    altitude_kp_per_s2: float = 6.0
    altitude_ki_per_s3: float = 3.0
    altitude_kd_per_s: float = 5.0


class CascadedPID:
    """Cascaded attitude and altitude PID through the mixer (the package's baseline).

    Parameters
    ----------
    model : VehicleParams
        The controller's nominal vehicle (mass, inertia, geometry, b, c, limits).
    gains : CascadedPIDGains
    rate_hz : float
        Control rate.
    """

    signal_names: tuple[str, ...] = (
        "tau_des_x_Nm",
        "tau_des_y_Nm",
        "tau_des_z_Nm",
        "thrust_des_N",
        "w_des_x_radps",
        "w_des_y_radps",
        "w_des_z_radps",
        "saturated",
    )

    def __init__(self, model: VehicleParams, gains: CascadedPIDGains, rate_hz: float):
        self.model = model
        self.gains = gains
        self.rate_hz = float(rate_hz)
        dt = 1.0 / self.rate_hz
        self.mix = ChannelMixer(model, MixerModel.from_vehicle(model))
        self.rate_pids = [
            PIDElement(
                gains.rate_kp_per_s[i], gains.rate_ki_per_s2[i], gains.rate_kd[i], dt, gains.rate_derivative_filter_s
            )
            for i in range(3)
        ]
        self.altitude_pid = PIDElement(gains.altitude_kp_per_s2, gains.altitude_ki_per_s3, gains.altitude_kd_per_s, dt)
        self._signals = np.zeros(len(self.signal_names))

    def reset(self, rng: np.random.Generator) -> None:
        """Zero every integrator (the controller is deterministic; ``rng`` is unused)."""
        for pid in (*self.rate_pids, self.altitude_pid):
            pid.reset()
        self._signals[:] = 0.0

    def update(self, t_s: float, y: np.ndarray, ref: np.ndarray) -> np.ndarray:
        g = self.gains
        e = channel_errors(y, ref)
        euler, w = e.euler_rad, e.w_B_radps
        w_des = euler_rate_matrix(euler) @ (np.asarray(g.attitude_kp_per_s) * e.error[:3] + ref[REF_RATE][:3])
        acc = np.array([pid.update(w_des[i] - w[i]) for i, pid in enumerate(self.rate_pids)])
        # altitude: D on the measured vertical speed, reference acceleration fed forward
        a_z = self.altitude_pid.update(e.error[I_ALT], measured_rate=-e.error_rate[I_ALT]) + e.ref_acc[I_ALT]
        m = self.model.mass_kg
        effort = np.array([*(self.model.J @ acc), m * a_z])
        u, applied, saturated = self.mix.command(effort, e)
        # back-calculation with what the mixer could realise (a raised collective is no limit)
        acc_applied = self.model.J_inv @ applied[:3]
        for i, pid in enumerate(self.rate_pids):
            pid.commit(acc_applied[i] if saturated else None)
        a_z_applied = altitude_limit_only(applied[I_ALT], effort[I_ALT]) / m - e.ref_acc[I_ALT]
        self.altitude_pid.commit(a_z_applied if saturated else None)

        gyro = np.cross(w, self.model.J @ w)
        tilt_comp = max(math.cos(euler[0]) * math.cos(euler[1]), MIN_TILT_COMPENSATION)
        thrust = (m * self.model.gravity_mps2 + effort[I_ALT]) / tilt_comp
        self._signals[:] = [*(effort[:3] + gyro), thrust, *w_des, float(saturated)]
        return u

    def signals(self) -> np.ndarray:
        return self._signals.copy()
