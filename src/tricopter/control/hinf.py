"""H∞ baseline controller of Jin & Xian (spec §7), ``kind = "hinf"``: one mixed-sensitivity design
per channel, run as one compiled discrete state space per channel.

The parts, by file:

* :mod:`tricopter.control.hinf_config`: the weights (:class:`HinfWeights`), the settings
  (:class:`HinfConfig`) and the reader of ``[controller.hinf]``;
* :mod:`tricopter.control.hinf_design`: the generalized plant, the synthesis, the reduction, the
  Tustin discretization and the margins (:func:`design_hinf`);
* :mod:`tricopter.control.hinf_report`: the report of a design (:func:`format_design`,
  :func:`design_to_dict`);
* this file: the controller that flies a design, its records and compiled :func:`update` and
  :func:`reset`, :class:`HinfController` and :data:`HINF_KIND`. The names above are re-exported
  here.

Controller (:class:`HinfController`)
------------------------------------
At each sample (:mod:`tricopter.control.channels`, shared with the ``pid`` and ``lqg`` kinds):
errors ``e = eta_d - eta_meas`` (yaw wrapped to ±pi), rates from ``Psi^-1(eta_meas) w_gyro``
(attitude) and the measured vertical speed (altitude); each channel's Tustin-discretized
controller gives a torque or a collective correction; the torques go to the mixer with the
gyroscopic term ``w x J w`` of the nominal inertia always added (the design treats the channels
as decoupled double integrators; this removes the largest coupling); the collective is
``F = (m g + dF) / max(cos(roll) cos(pitch), 0.5)`` (gravity feed-forward; the tilt compensation
also divides ``dF`` so that the altitude channel is the designed ``m h'' = dF``).
:func:`~tricopter.allocation.allocate` with the fixed ``b`` and ``r`` of the configuration gives
the actuator command. There is no reference-acceleration feed-forward: the baseline is the pure
error-feedback design of spec §7.

Anti-windup: back-calculation on each controller's slow (near-integral) mode. The discrete
controller is put in coordinates where its slowest real mode ``x_s`` (eigenvalue ``lambda_s``
near 1, from ``W1``) is decoupled from the others; while the mixer saturates, the difference
``delta`` between the torque (or thrust) the mixer realised and the demand is fed back,
``x_s <- lambda_s x_s + b_s e + l delta``, with ``l = (lambda_s - exp(-dt/T_t)) / c_s``: in deep
saturation the slow mode no longer integrates but relaxes, with time constant ``T_t``, to the
value consistent with the realised command. The other modes are stable and fast, so they are
bounded by the bounded errors and are left alone. Without saturation ``delta = 0`` and the
controller is exactly the linear design. The mixer only ever reduces torques, but it may raise
the collective above the demand (up to twice) to keep them; that is not a limit of the altitude
channel, so only a cut collective (``delta < 0``) is fed back there.

The records
-----------
:data:`HINF_PARAMS` holds the channel mixer and, per channel, a :data:`HINF_CHANNEL` record: the
discrete controller ``x+ = A x + B [e, e_rate]``, ``effort = C x + D [e, e_rate]`` in the
slow-mode coordinates (the slow mode first) and the back-calculation gains ``L`` (nonzero on the
slow mode only). The matrices have room for :data:`HINF_MAX_ORDER` states; the first
``n_states`` are used. :data:`HINF_STATE` holds the controller states per channel.
"""

from __future__ import annotations

import math
import warnings
from typing import TYPE_CHECKING

import numba as nb
import numpy as np
import scipy.linalg

from ..allocation import MixerModel
from ..params import VehicleParams, new_record
from .base import CompiledController, KindKernels
from .channels import (
    CHANNEL_MIXER,
    I_ALT,
    channel_command_into,
    channel_errors_into,
    channel_mixer_record,
    reference_model_into,
)
from .hinf_config import (
    CHANNELS,
    DEFAULT_ALTITUDE,
    DEFAULT_PITCH,
    DEFAULT_ROLL,
    DEFAULT_YAW,
    FREE_FLIGHT,
    HinfConfig,
    HinfWeights,
    read_config,
)
from .hinf_design import ChannelDesign, HinfDesign, design_fits, design_hinf, generalized_plant
from .hinf_report import design_to_dict, format_design
from .kinds import ControllerKind, Tunable
from .margins import LoopMargins, loop_margins

if TYPE_CHECKING:
    import control

__all__ = [
    "CHANNELS",
    "DEFAULT_ALTITUDE",
    "DEFAULT_PITCH",
    "DEFAULT_ROLL",
    "DEFAULT_YAW",
    "HINF_CHANNEL",
    "HINF_KIND",
    "HINF_MAX_ORDER",
    "HINF_PARAMS",
    "HINF_STATE",
    "ChannelDesign",
    "HinfConfig",
    "HinfController",
    "HinfDesign",
    "HinfWeights",
    "LoopMargins",
    "design_hinf",
    "design_to_dict",
    "format_design",
    "generalized_plant",
    "loop_margins",
    "reset",
    "update",
]

N_CHANNELS = len(CHANNELS)
HINF_MAX_ORDER = 8
"""States per channel the records hold. A design of :func:`design_hinf` has at most 5 (the order
of the generalized plant; 4 after the residualization on the shipped vehicles); the rest is room
for a controller of one's own (:class:`HinfController` refuses a larger one)."""
_MIXER_B_WARN_RATIO = 3.0

HINF_CHANNEL = np.dtype(
    [
        ("n_states", "i8"),  # states used: the leading n_states of every matrix below
        ("A", "f8", (HINF_MAX_ORDER, HINF_MAX_ORDER)),
        ("B", "f8", (HINF_MAX_ORDER, 2)),  # columns: the error (rad or m), its rate (rad/s or m/s)
        ("C", "f8", (HINF_MAX_ORDER,)),  # effort (N m or N) per state
        ("D", "f8", (2,)),  # effort per error and per error rate
        ("L", "f8", (HINF_MAX_ORDER,)),  # back-calculation gain per N m (or N) the mixer could not realise
    ],
    align=True,
)
HINF_PARAMS = np.dtype(
    [
        ("mix", CHANNEL_MIXER),  # the nominal vehicle and the mixer with the fixed b and r
        ("channel", HINF_CHANNEL, (N_CHANNELS,)),  # roll, pitch, yaw, altitude
        ("dt_s", "f8"),
        ("reference_model_radps", "f8", (N_CHANNELS,)),  # 0: the set point as it is
        ("inertia", "f8", (N_CHANNELS,)),  # J_ii and m (nominal): the model's acceleration fed forward
    ],
    align=True,
)
HINF_STATE = np.dtype(
    [
        ("x", "f8", (N_CHANNELS, HINF_MAX_ORDER)),  # each channel's controller state
        ("model_r", "f8", (N_CHANNELS,)),  # the reference model's set point and rate
        ("model_v", "f8", (N_CHANNELS,)),
        ("model_started", "?"),
        ("model_ref", "f8", (3 * N_CHANNELS,)),  # scratch: the model's reference (REF layout)
        # scratch of an update (not state): the next state of a channel, errors, their rates,
        # efforts, applied efforts
        ("x_next", "f8", (HINF_MAX_ORDER,)),
        ("error", "f8", (N_CHANNELS,)),
        ("error_rate", "f8", (N_CHANNELS,)),
        ("effort", "f8", (N_CHANNELS,)),
        ("applied", "f8", (N_CHANNELS,)),
    ],
    align=True,
)


@nb.njit(cache=True, error_model="numpy")
def update(t_s, y, ref, cp, cs, u, sig):
    """One update: the command into ``u`` (4), the signals ``[tau_x, tau_y, tau_z (N m), dthrust
    (N), saturated]`` into ``sig``; advances ``cs``.

    Per channel ``effort = C x + D [e, e_rate]``; the efforts go through the mixer; then
    ``x <- A x + B [e, e_rate]``, plus ``L delta`` while the mixer saturates (``delta`` the
    realised minus the demanded effort; for the altitude channel only a cut, ``delta <= 0``).
    Products are sequential sums over the channel's states.

    Parameters
    ----------
    t_s : float
        Time (s); unused.
    y, ref : numpy.ndarray, shape (12,)
        Measurement (MEAS layout) and reference (REF layout).
    cp, cs : numpy.record
        :data:`HINF_PARAMS` and :data:`HINF_STATE`.
    u, sig : numpy.ndarray
    """
    err, rate, effort, applied = cs.error, cs.error_rate, cs.effort, cs.applied
    mref = cs.model_ref  # the reference model's (the reference itself where it is off)
    reference_model_into(cp.reference_model_radps, cs.model_r, cs.model_v, not cs.model_started, ref, cp.dt_s, mref)
    cs.model_started = True
    channel_errors_into(y, mref, err, rate)
    for ch in range(N_CHANNELS):
        k = cp.channel[ch]
        x = cs.x[ch]
        cx = 0.0
        for j in range(k.n_states):
            cx += k.C[j] * x[j]
        effort[ch] = cx + (k.D[0] * err[ch] + k.D[1] * rate[ch])
        if cp.reference_model_radps[ch] > 0.0:  # its acceleration, through the nominal inertia
            effort[ch] += cp.inertia[ch] * mref[2 * N_CHANNELS + ch]
    b, r = cp.mix.mixer.thrust_coeff_Ns2prad2, cp.mix.mixer.reaction_ratio_Nms2prad2
    saturated = channel_command_into(effort, y, cp.mix, b, r, u, applied)
    x_next = cs.x_next
    for ch in range(N_CHANNELS):
        k = cp.channel[ch]
        x = cs.x[ch]
        n = k.n_states
        delta = applied[ch] - effort[ch]
        if ch == I_ALT:
            # a collective raised above the demand (to keep the torques) is not a limit of the
            # altitude channel: tracking it would wind the slow mode up
            delta = min(delta, 0.0)
        for i in range(n):
            ax = 0.0
            for j in range(n):
                ax += k.A[i, j] * x[j]
            x_next[i] = ax + (k.B[i, 0] * err[ch] + k.B[i, 1] * rate[ch])
            if saturated:
                x_next[i] += k.L[i] * delta
        for i in range(n):
            x[i] = x_next[i]
    for ch in range(N_CHANNELS):
        sig[ch] = effort[ch]
    sig[N_CHANNELS] = 1.0 if saturated else 0.0


@nb.njit(cache=True)
def reset(cp, cs):
    """Every controller state zeroed; the reference model starts at the next set point."""
    cs.x[:, :] = 0.0
    cs.model_started = False


def _slow_mode_form(Kd: control.StateSpace) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, int | None]:
    """A realization of ``Kd`` whose first state is its slowest real mode, decoupled.

    Returns ``(A, B, C, D, i)`` with ``i = 0`` (the slow state's index), or ``i = None`` (and the
    original matrices) when ``Kd`` has no real eigenvalue in (0, 1].
    """
    A, B, C, D = (np.asarray(m, dtype=float) for m in (Kd.A, Kd.B, Kd.C, Kd.D))
    eig = np.linalg.eigvals(A)
    real = [z.real for z in eig if abs(z.imag) <= 1e-12 * max(1.0, abs(z)) and 0.0 < z.real <= 1.0]
    if not real:
        return A, B, C, D, None
    lam = max(real)
    # ordered Schur form with the slow eigenvalue first, then decouple it (Sylvester)
    T, Z, _ = scipy.linalg.schur(
        A, output="real", sort=lambda re, im: abs(complex(re, im) - lam) < 1e-9 * max(1.0, lam)
    )
    n = A.shape[0]
    X = T[0:1, 1:] @ np.linalg.inv(T[1:, 1:] - lam * np.eye(n - 1)) if n > 1 else np.zeros((1, 0))
    S = np.eye(n)
    S[0:1, 1:] = X  # x_schur = S x_new
    S_inv = np.eye(n)
    S_inv[0:1, 1:] = -X
    M = Z @ S
    M_inv = S_inv @ Z.T
    return M_inv @ A @ M, M_inv @ B, C @ M, D, 0


def _fill_channel(rec: np.record, name: str, Kd, antiwindup: bool, rho: float) -> None:
    """Write the discrete controller ``Kd`` of channel ``name`` into its :data:`HINF_CHANNEL` record
    ``rec``, in the slow-mode form, with its back-calculation gain (``rho = exp(-dt / T_t)``)."""
    if Kd.ninputs != 2 or Kd.noutputs != 1:
        raise ValueError(
            f"the {name} channel's H-infinity controller must map [error, error rate] to one effort, "
            f"got {Kd.ninputs} inputs and {Kd.noutputs} outputs"
        )
    if Kd.nstates > HINF_MAX_ORDER:
        raise ValueError(
            f"the {name} channel's discrete H-infinity controller has {Kd.nstates} states; the compiled "
            f"controller holds at most HINF_MAX_ORDER = {HINF_MAX_ORDER} per channel"
        )
    A, B, C, D, slow = _slow_mode_form(Kd)
    n = A.shape[0]
    rec.n_states = n
    rec.A[:n, :n] = A
    rec.B[:n, :] = B
    rec.C[:n] = C[0]
    rec.D[:] = D[0]
    if antiwindup and slow is not None and abs(C[0, slow]) > 0.0:
        lam = A[slow, slow]
        rec.L[slow] = (lam - rho) / C[0, slow] if lam > rho else 0.0


class HinfController(CompiledController):
    """The H∞ baseline through the fixed-prior mixer (see the module docs).

    Parameters
    ----------
    model : VehicleParams
        The controller's nominal vehicle (inertia, mass, geometry, limits, lags).
    config : HinfConfig
    rate_hz : float
        Control rate.
    design : HinfDesign, optional
        A design made with the same ``model``, ``config`` and ``rate_hz`` (saves the synthesis);
        by default :func:`design_hinf` is called.

    Raises
    ------
    ValueError
        If ``design`` was made for another model, configuration or rate, or a channel's discrete
        controller is not ``[e, e_rate] -> effort`` with at most :data:`HINF_MAX_ORDER` states.
    """

    kernels = KindKernels(update, reset)
    signal_names: tuple[str, ...] = ("tau_x_Nm", "tau_y_Nm", "tau_z_Nm", "dthrust_N", "saturated")

    def __init__(self, model: VehicleParams, config: HinfConfig, rate_hz: float, design: HinfDesign | None = None):
        self.model = model
        self.config = config
        self.rate_hz = float(rate_hz)
        if design is None:
            design = design_hinf(model, config, self.rate_hz)
        elif not design_fits(design, model, config, self.rate_hz):
            raise ValueError(
                f"the design ({design.vehicle!r}, {design.rate_hz:g} Hz) was not made for this model, "
                f"configuration and rate ({model.name!r}, {self.rate_hz:g} Hz)"
            )
        self.design = design
        b = design.mixer_thrust_coeff_Ns2prad2
        b_model = model.rotor.thrust_coeff_Ns2prad2
        if not 1.0 / _MIXER_B_WARN_RATIO <= b / b_model <= _MIXER_B_WARN_RATIO:
            warnings.warn(
                f"the H-infinity mixer's b = {b:g} N s^2/rad^2 is {b_model / b:.3g} times the nominal model's "
                f'{b_model:g}; set mixer_thrust_coeff_Ns2prad2 (or "model") for this vehicle',
                stacklevel=2,
            )
        self.mixer = MixerModel.from_vehicle(
            model, thrust_coeff_Ns2prad2=b, reaction_ratio_Nms2prad2=design.mixer_reaction_ratio_Nms2prad2
        )
        p = new_record(HINF_PARAMS)
        p.mix = channel_mixer_record(model, self.mixer)
        dt = 1.0 / self.rate_hz
        rho = math.exp(-dt / config.antiwindup_tracking_s)
        for i, ch in enumerate(design.channels):
            _fill_channel(p.channel[i], ch.name, ch.controller_discrete, config.antiwindup, rho)
        p.dt_s = dt
        p.reference_model_radps[:] = config.reference_model_radps
        p.inertia[:] = [*np.diag(model.J), model.mass_kg]
        self.params = p
        self.state = new_record(HINF_STATE)
        self._init_buffers()
        self.reset()


# -- scenario configuration --------------------------------------------------------------------


def _build(config: HinfConfig, model: VehicleParams, rate_hz: float) -> HinfController:
    return HinfController(model, config, rate_hz)


# the spec's design (error feedback, a slow integral mode) lags the roll set point by 25 deg at
# 1 rad/s and 80 deg at 2 rad/s: a position loop of 0.1 Hz (crossover 1.7 rad/s) keeps 17 deg of
# phase margin, one of 0.15 Hz none
_TUNABLES = (
    Tunable("roll_effort_corner", ("hinf", "roll", "effort_corner_radps"), (), 0.5, 1.6),
    Tunable("pitch_effort_corner", ("hinf", "pitch", "effort_corner_radps"), (), 0.5, 1.6),
    Tunable("yaw_effort_corner", ("hinf", "yaw", "effort_corner_radps"), (), 0.5, 1.6),
    Tunable("altitude_effort_corner", ("hinf", "altitude", "effort_corner_radps"), (), 0.5, 2.0),
)

HINF_KIND = ControllerKind(
    name="hinf",
    read=read_config,
    build=_build,
    position_bandwidth_hz=0.1,
    free_flight=FREE_FLIGHT,
    free_flight_position_bandwidth_hz=0.5,
    tunables={
        "paper": _TUNABLES,
        "free_flight": (
            *_TUNABLES,
            Tunable("roll_pitch_reference_model", ("hinf", "reference_model_radps"), (0, 1), 0.4, 2.0),
            Tunable("yaw_reference_model", ("hinf", "reference_model_radps"), (2,), 0.4, 2.0),
        ),
    },
)
