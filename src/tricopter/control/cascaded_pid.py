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

from ..allocation import MixerModel, allocate
from ..params import VehicleParams
from ..references.setpoint import REF_ACC, REF_POS, REF_RATE
from ..rotation import euler_rate_matrix
from ..sensors.suite import MEAS_EULER, MEAS_P_W, MEAS_V_W, MEAS_W_B
from ..state import INPUT_SIZE, U_OMEGA, U_TILT
from .channels import altitude_limit_only
from .pid_element import PIDElement

__all__ = ["CascadedPID", "CascadedPIDGains"]

_MIN_TILT_COMPENSATION = 0.5  # cos(roll) cos(pitch) floor: at most a 2x collective boost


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
        self.mixer = MixerModel.from_vehicle(model)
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
        euler = y[MEAS_EULER]
        w = y[MEAS_W_B]
        eta_d, eta_d_dot, eta_d_ddot = ref[REF_POS], ref[REF_RATE], ref[REF_ACC]

        err = eta_d[:3] - euler
        err[2] = math.remainder(err[2], 2.0 * math.pi)
        w_des = euler_rate_matrix(euler) @ (np.asarray(g.attitude_kp_per_s) * err + eta_d_dot[:3])
        acc = np.array([pid.update(w_des[i] - w[i]) for i, pid in enumerate(self.rate_pids)])
        J = self.model.J
        gyro = np.cross(w, J @ w)
        tau = J @ acc + gyro

        h, vz = y[MEAS_P_W][2], y[MEAS_V_W][2]
        a_z = self.altitude_pid.update(eta_d[3] - h, measured_rate=vz - eta_d_dot[3]) + eta_d_ddot[3]
        tilt_comp = max(math.cos(euler[0]) * math.cos(euler[1]), _MIN_TILT_COMPENSATION)
        m, grav = self.model.mass_kg, self.model.gravity_mps2
        thrust = m * (grav + a_z) / tilt_comp

        alloc = allocate(np.array([tau[0], tau[1], tau[2], thrust]), self.mixer)
        # back-calculation: the accelerations the mixer could realise
        acc_applied = self.model.J_inv @ (alloc.wrench_applied[:3] - gyro)
        for i, pid in enumerate(self.rate_pids):
            pid.commit(acc_applied[i] if alloc.saturated else None)
        a_z_applied = alloc.wrench_applied[3] * tilt_comp / m - grav - eta_d_ddot[3]
        a_z_demand = a_z - eta_d_ddot[3]
        self.altitude_pid.commit(altitude_limit_only(a_z_applied, a_z_demand) if alloc.saturated else None)

        self._signals[:] = [*tau, thrust, *w_des, float(alloc.saturated)]
        u = np.empty(INPUT_SIZE)
        u[U_OMEGA] = alloc.omega_radps
        u[U_TILT] = alloc.tilt_rad
        return u

    def signals(self) -> np.ndarray:
        return self._signals.copy()
