"""What per-channel controllers share: the measured outputs ``eta = [roll, pitch, yaw, altitude]``
and their rates, the errors against the reference, and the map from per-channel efforts (torques
and a thrust correction) through the mixer and back.

Compiled once (:func:`channel_errors_into`, :func:`channel_command_into`) on a
:data:`CHANNEL_MIXER` record; :class:`ChannelMixer` and :func:`channel_errors` call them for
Python callers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba as nb
import numpy as np

from ..allocation import MIXER, MixerModel, allocate_core
from ..params import VehicleParams, new_record
from ..references.setpoint import N_ETA
from ..rotation import euler_rate_matrix_core, euler_rate_matrix_dot_core, euler_rates_core, wrap_angle_core
from ..state import INPUT_SIZE

__all__ = [
    "CHANNEL_MIXER",
    "I_ALT",
    "MIN_TILT_COMPENSATION",
    "ChannelErrors",
    "ChannelMixer",
    "altitude_limit_only",
    "channel_command_into",
    "channel_errors",
    "channel_errors_into",
    "channel_mixer_record",
    "euler_accelerations_of_torques",
    "reference_model_into",
    "setpoint_errors_into",
    "torques_of_euler_accelerations_into",
]

I_YAW = 2
I_ALT = 3
MIN_TILT_COMPENSATION = 0.5
"""Floor of ``cos(roll) cos(pitch)`` in the collective's tilt compensation (at most x2)."""
COLLECTIVE_BOOST = 2.0

CHANNEL_MIXER = np.dtype(
    [
        ("mixer", MIXER),
        ("mass_kg", "f8"),  # of the nominal vehicle
        ("gravity_mps2", "f8"),
        ("J_kgm2", "f8", (3, 3)),
        ("J_inv_per_kgm2", "f8", (3, 3)),
    ],
    align=True,
)


def channel_mixer_record(model: VehicleParams, mixer: MixerModel) -> np.record:
    """The :data:`CHANNEL_MIXER` record of a nominal vehicle and its mixer."""
    rec = new_record(CHANNEL_MIXER)
    rec.mixer = mixer.record
    rec.mass_kg, rec.gravity_mps2 = model.mass_kg, model.gravity_mps2
    rec.J_kgm2[:] = model.J
    rec.J_inv_per_kgm2[:] = np.linalg.inv(model.J)
    return rec


def altitude_limit_only(applied: float, demanded: float) -> float:
    """The collective effort to back-calculate an integrator with: the mixer's value where it CUT
    the demand, the demand itself where it RAISED it (by up to ``collective_boost``, to keep the
    torques) — a raise is not a limit of the altitude channel, so it must not wind its integrator."""
    return min(applied, demanded)


@nb.njit(cache=True, error_model="numpy", inline="always")
def channel_errors_into(y, ref, err, rate):
    """Errors ``eta_d - eta`` into ``err`` and their rates into ``rate`` (4 each; angles in rad,
    yaw wrapped to ±pi, altitude in m), from the measurement ``y`` (MEAS layout) and the reference
    ``ref`` (REF layout). Euler rates are ``Psi^{-1}`` of the measured body rate."""
    err[0] = ref[0] - y[0]
    err[1] = ref[1] - y[1]
    err[2] = wrap_angle_core(ref[2] - y[2])
    err[3] = ref[3] - y[8]
    r0, r1, r2 = euler_rates_core(y[0], y[1], y[3], y[4], y[5])
    rate[0] = ref[4] - r0
    rate[1] = ref[5] - r1
    rate[2] = ref[6] - r2
    rate[3] = ref[7] - y[11]


@nb.njit(cache=True, error_model="numpy", inline="always")
def setpoint_errors_into(weight, gain, lp, first, ref, dt, err, out):
    """The errors of the set points the proportional and integral terms see, into ``out`` (4).

    A set point the reference's feed-forward does not carry is weighted: with ``l`` following the
    feed-forward rate exactly and the rest through the pole ``c`` (``gain = 1 - exp(-c dt)``),

    1. ``r_f = r - (1 - weight) (r - l)`` (yaw differences wrapped), ``out = err - (r - r_f)``,
    2. ``l <- l + dt r'_ff + gain (r - l)``,

    which is the filter ``(weight s + c) / (s + c)`` on that part of the set point, and nothing
    on a set point the feed-forward carries. ``weight = 1`` passes every set point as it is.
    ``first``: ``l`` starts at the set point (the caller says when).
    """
    for i in range(N_ETA):
        if first:
            lp[i] = ref[i]
        d = ref[i] - lp[i]
        if i == I_YAW:
            d = wrap_angle_core(d)
        out[i] = err[i] - (1.0 - weight[i]) * d
        lp[i] += dt * ref[N_ETA + i] + gain[i] * d
        if i == I_YAW:
            lp[i] = wrap_angle_core(lp[i])


@nb.njit(cache=True, error_model="numpy", inline="always")
def reference_model_into(omega, rm, vm, first, ref, dt, out):
    """A critically damped reference model per channel, the reference's feed-forward passed
    through: ``out`` (REF layout) is the model's set point, rate and acceleration.

    With ``d = r - r_m`` (yaw wrapped) and ``w = omega``:

    1. ``a_m = r''_ff + w² d + 2 w (r'_ff - v_m)``: a set point the feed-forward carries is
       followed exactly (``d`` stays 0), the rest as ``w² / (s + w)²``;
    2. ``out = [r_m, v_m, a_m]``, then ``v_m <- v_m + dt a_m``, ``r_m <- r_m + dt v_m``.

    ``omega = 0`` passes the channel's reference as it is. ``first``: the model starts at the set
    point and its feed-forward rate.
    """
    for i in range(N_ETA):
        if omega[i] <= 0.0:
            out[i], out[N_ETA + i], out[2 * N_ETA + i] = ref[i], ref[N_ETA + i], ref[2 * N_ETA + i]
            continue
        if first:
            rm[i], vm[i] = ref[i], ref[N_ETA + i]
        d = ref[i] - rm[i]
        if i == I_YAW:
            d = wrap_angle_core(d)
        w = omega[i]
        a = ref[2 * N_ETA + i] + w * w * d + 2.0 * w * (ref[N_ETA + i] - vm[i])
        out[i], out[N_ETA + i], out[2 * N_ETA + i] = rm[i], vm[i], a
        vm[i] += dt * a
        rm[i] += dt * vm[i]
        if i == I_YAW:
            rm[i] = wrap_angle_core(rm[i])


@nb.njit(cache=True, error_model="numpy", inline="always")
def torques_of_euler_accelerations_into(cm, y, acc, effort):
    """The body torques ``effort[0:3]`` (N m, before the gyroscopic term) that give the Euler-angle
    accelerations ``acc[0:3]`` at the measured attitude and rates, with the nominal inertia.

    1. ``eta_dot = Psi^{-1} w_B`` (the measured Euler rates),
    2. ``w_dot_B = Psi acc + Psi_dot eta_dot`` (the derivative of ``w_B = Psi eta_dot``),
    3. ``tau = J w_dot_B``.
    """
    roll, pitch = y[0], y[1]
    d0, d1, d2 = euler_rates_core(roll, pitch, y[3], y[4], y[5])
    p0, p1, p2, p3, p4, p5, p6, p7, p8 = euler_rate_matrix_core(roll, pitch)
    q0, q1, q2, q3, q4, q5, q6, q7, q8 = euler_rate_matrix_dot_core(roll, pitch, d0, d1)
    w0 = p0 * acc[0] + p1 * acc[1] + p2 * acc[2] + (q0 * d0 + q1 * d1 + q2 * d2)
    w1 = p3 * acc[0] + p4 * acc[1] + p5 * acc[2] + (q3 * d0 + q4 * d1 + q5 * d2)
    w2 = p6 * acc[0] + p7 * acc[1] + p8 * acc[2] + (q6 * d0 + q7 * d1 + q8 * d2)
    J = cm.J_kgm2
    for k in range(3):
        effort[k] = J[k, 0] * w0 + J[k, 1] * w1 + J[k, 2] * w2


@nb.njit(cache=True, error_model="numpy", inline="always")
def euler_accelerations_of_torques(cm, y, t0, t1, t2):
    """The Euler-angle accelerations the body torques ``(t0, t1, t2)`` give at the measured attitude
    and rates (the inverse of :func:`torques_of_euler_accelerations_into`): ``Psi^{-1} (J^{-1} tau -
    Psi_dot eta_dot)``."""
    roll, pitch = y[0], y[1]
    d0, d1, d2 = euler_rates_core(roll, pitch, y[3], y[4], y[5])
    q0, q1, q2, q3, q4, q5, q6, q7, q8 = euler_rate_matrix_dot_core(roll, pitch, d0, d1)
    Ji = cm.J_inv_per_kgm2
    w0 = Ji[0, 0] * t0 + Ji[0, 1] * t1 + Ji[0, 2] * t2 - (q0 * d0 + q1 * d1 + q2 * d2)
    w1 = Ji[1, 0] * t0 + Ji[1, 1] * t1 + Ji[1, 2] * t2 - (q3 * d0 + q4 * d1 + q5 * d2)
    w2 = Ji[2, 0] * t0 + Ji[2, 1] * t1 + Ji[2, 2] * t2 - (q6 * d0 + q7 * d1 + q8 * d2)
    return euler_rates_core(roll, pitch, w0, w1, w2)


@nb.njit(cache=True, error_model="numpy", inline="always")
def channel_command_into(effort, y, cm, b, r, u_out, applied_out):
    """Per-channel efforts -> wrench -> mixer -> actuator command, and the efforts it could apply.

    The efforts are the body torques (N m, before the gyroscopic term ``w x J w``) and the
    collective-thrust correction ``dF`` (N) added to the gravity feed-forward ``m g``; the
    collective is ``(m g + dF) / (cos(roll) cos(pitch))``. The mixer gives the attitude torques
    priority and may raise the collective by up to x2.

    Parameters
    ----------
    effort : numpy.ndarray, shape (4,)
    y : numpy.ndarray, shape (MEAS_SIZE,)
        The measurement (attitude and body rate are used).
    cm : numpy.record
        :data:`CHANNEL_MIXER`.
    b, r : float
        The mixer's thrust and reaction coefficients (usually ``cm.mixer``'s).
    u_out : numpy.ndarray, shape (4,)
        Written with ``[omega1, omega2, omega3, tilt]``.
    applied_out : numpy.ndarray, shape (4,)
        Written with the efforts the mixer could realise.

    Returns
    -------
    bool
        Whether the mixer saturated.
    """
    J = cm.J_kgm2
    wx, wy, wz = y[3], y[4], y[5]
    hx = J[0, 0] * wx + J[0, 1] * wy + J[0, 2] * wz
    hy = J[1, 0] * wx + J[1, 1] * wy + J[1, 2] * wz
    hz = J[2, 0] * wx + J[2, 1] * wy + J[2, 2] * wz
    g0 = wy * hz - wz * hy
    g1 = wz * hx - wx * hz
    g2 = wx * hy - wy * hx
    tilt_comp = max(math.cos(y[0]) * math.cos(y[1]), MIN_TILT_COMPENSATION)
    weight = cm.mass_kg * cm.gravity_mps2
    wd3 = (weight + effort[3]) / tilt_comp
    res = allocate_core(effort[0] + g0, effort[1] + g1, effort[2] + g2, wd3, b, r, cm.mixer, True, COLLECTIVE_BOOST)
    applied_out[0] = res[8] - g0
    applied_out[1] = res[9] - g1
    applied_out[2] = res[10] - g2
    applied_out[3] = res[11] * tilt_comp - weight
    u_out[0] = res[0]
    u_out[1] = res[1]
    u_out[2] = res[2]
    u_out[3] = res[3]
    return res[12]


# -- Python --------------------------------------------------------------------------------------------------------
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


@nb.njit(cache=True)
def _errors(y, ref, err, rate):
    channel_errors_into(y, ref, err, rate)


def channel_errors(y: np.ndarray, ref: np.ndarray) -> ChannelErrors:
    """Per-channel errors from the measurement ``y`` (MEAS layout) and the reference (REF layout)."""
    y, ref = np.ascontiguousarray(y, dtype=float), np.ascontiguousarray(ref, dtype=float)
    err, rate = np.empty(N_ETA), np.empty(N_ETA)
    _errors(y, ref, err, rate)
    return ChannelErrors(err, rate, ref[2 * N_ETA :].copy(), y[0:3].copy(), y[3:6].copy())


@nb.njit(cache=True)
def _command(effort, y, cm, b, r, u, applied):
    return channel_command_into(effort, y, cm, b, r, u, applied)


class ChannelMixer:
    """Per-channel efforts -> wrench -> mixer -> actuator command (:func:`channel_command_into`).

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
        self.record = channel_mixer_record(model, mixer)

    def command(self, effort: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, bool]:
        """Actuator command, the efforts the mixer could realise, and whether it saturated, for the
        efforts ``effort`` at the measurement ``y``."""
        u, applied = np.empty(INPUT_SIZE), np.empty(N_ETA)
        b, r = self.mixer.thrust_coeff_Ns2prad2, self.mixer.reaction_ratio_Nms2prad2
        saturated = _command(np.asarray(effort, dtype=float), np.asarray(y, dtype=float), self.record, b, r, u, applied)
        return u, applied, bool(saturated)
