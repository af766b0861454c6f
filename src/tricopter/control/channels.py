"""What per-channel controllers (``pid``, ``lqg``, ``hinf``) share: the measured outputs
``eta = [roll, pitch, yaw, altitude]`` and their rates, the errors against the reference, and the
map from per-channel efforts (torques and a thrust correction) through the mixer and back.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..allocation import MixerModel, allocate
from ..params import VehicleParams
from ..references.setpoint import N_ETA, REF_ACC, REF_POS, REF_RATE
from ..rotation import euler_rate_matrix_inv, wrap_angle
from ..sensors.suite import MEAS_EULER, MEAS_P_W, MEAS_V_W, MEAS_W_B
from ..state import INPUT_SIZE, U_OMEGA, U_TILT

__all__ = ["ChannelErrors", "ChannelMixer", "channel_errors"]

I_YAW = 2
I_ALT = 3
MIN_TILT_COMPENSATION = 0.5
"""Floor of ``cos(roll) cos(pitch)`` in the collective's tilt compensation (at most x2)."""


def altitude_limit_only(applied: float, demanded: float) -> float:
    """The collective effort to back-calculate an integrator with: the mixer's value where it CUT
    the demand, the demand itself where it RAISED it (by up to ``collective_boost``, to keep the
    torques) — a raise is not a limit of the altitude channel, so it must not wind its integrator."""
    return min(applied, demanded)


@dataclass(frozen=True)
class ChannelErrors:
    """Errors ``eta_d - eta`` and their rates per channel, plus the reference acceleration.

    Attributes
    ----------
    error, error_rate, ref_acc : numpy.ndarray, shape (4,)
        Angles in rad (yaw wrapped to ±pi), altitude in m; rates per second.
    euler_rad, w_B_radps : numpy.ndarray, shape (3,)
        The measured attitude and body rate.
    """

    error: np.ndarray
    error_rate: np.ndarray
    ref_acc: np.ndarray
    euler_rad: np.ndarray
    w_B_radps: np.ndarray


def channel_errors(y: np.ndarray, ref: np.ndarray) -> ChannelErrors:
    """Per-channel errors from the measurement ``y`` (MEAS layout) and the reference (REF layout)."""
    euler = y[MEAS_EULER]
    w_B = y[MEAS_W_B]
    err = np.empty(N_ETA)
    err[:3] = ref[REF_POS][:3] - euler
    err[I_YAW] = wrap_angle(err[I_YAW])
    err[I_ALT] = ref[REF_POS][I_ALT] - y[MEAS_P_W][2]
    rate = np.empty(N_ETA)
    rate[:3] = ref[REF_RATE][:3] - euler_rate_matrix_inv(euler) @ w_B
    rate[I_ALT] = ref[REF_RATE][I_ALT] - y[MEAS_V_W][2]
    return ChannelErrors(err, rate, ref[REF_ACC].copy(), euler.copy(), w_B.copy())


class ChannelMixer:
    """Per-channel efforts -> wrench -> mixer -> actuator command, and the efforts it could apply.

    The efforts are the body torques (N m, before the gyroscopic term) and the collective-thrust
    correction ``dF`` (N) added to the gravity feed-forward ``m g``; the collective is
    ``(m g + dF) / (cos(roll) cos(pitch))``.

    Parameters
    ----------
    model : VehicleParams
        The nominal vehicle.
    mixer : MixerModel
        The mixer (nominal or fixed b and r).
    """

    def __init__(self, model: VehicleParams, mixer: MixerModel):
        self.model = model
        self.mixer = mixer

    def command(self, effort: np.ndarray, errors: ChannelErrors) -> tuple[np.ndarray, np.ndarray, bool]:
        """Actuator command, the efforts the mixer could realise, and whether it saturated."""
        m, J = self.model, self.model.J
        w = errors.w_B_radps
        gyro = np.cross(w, J @ w)
        euler = errors.euler_rad
        tilt_comp = max(math.cos(euler[0]) * math.cos(euler[1]), MIN_TILT_COMPENSATION)
        weight = m.mass_kg * m.gravity_mps2
        wrench = np.array([*(effort[:3] + gyro), (weight + effort[I_ALT]) / tilt_comp])
        alloc = allocate(wrench, self.mixer)
        applied = np.empty(N_ETA)
        applied[:3] = alloc.wrench_applied[:3] - gyro
        applied[I_ALT] = alloc.wrench_applied[3] * tilt_comp - weight
        u = np.empty(INPUT_SIZE)
        u[U_OMEGA] = alloc.omega_radps
        u[U_TILT] = alloc.tilt_rad
        return u, applied, alloc.saturated
