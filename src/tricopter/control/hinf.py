"""H∞ baseline controller of Jin & Xian (spec §7): one mixed-sensitivity design per channel.

Design (:func:`design_hinf`)
----------------------------
Each channel (roll, pitch, yaw, altitude) is the hover linearisation ``J_i y'' = act + d`` with a
first-order actuator lag ``act = u / (tau s + 1)`` (``J_i`` the nominal inertia, or the mass for
the altitude channel; ``u`` a torque in N m or a force in N). For the synthesis both integrators
are shifted, ``s -> s + eps``, because slycot's ``sb10ad`` fails on poles on the imaginary axis
(yang2013 notes §6). The generalized plant (:func:`generalized_plant`) has

* exogenous inputs ``w = [d, n_pos, n_rate]`` (each normalized): the input disturbance
  ``J_i W_d d`` at the plant input and the noises ``W_np n_pos``, ``W_nr n_rate`` on the two
  measurements (angle and rate; altitude and vertical speed);
* the control input ``u``;
* performance outputs ``z = [W1 e, W2 u]``, with ``e`` the MEASURED error (noise included);
* measured outputs ``[e, e_rate] = [r - y_meas, r_dot - y_dot_meas]`` (the regulator design
  takes ``r = 0``), so the controller acts on errors: ``u = K(s) [e; e_rate]``.

Weights (:class:`HinfWeights`, in acceleration units so one set suits vehicles of any size; the
design multiplies them by ``J_i``):

* ``W1(s) = w1 (s/M + w_b) / (s + A w_b)``: near-integral action (gain ``w1/A`` at DC, pole at
  ``A w_b``), sensitivity bandwidth ``w_b`` and high-frequency sensitivity bound ``M`` (spec §7:
  ``M = 2``, ``A = 1e-3``);
* ``W2(s) = (w2 / J_i) (w_hi / w_lo) (s + w_lo) / (s + w_hi)`` on the command: a proper
  high-pass (gain ``w2`` per unit of commanded acceleration below ``w_lo``, ``w2 w_hi / w_lo``
  above ``w_hi``). Its direct term makes ``D12`` full rank. Because the disturbance enters at the
  plant input, ``W2`` bounds the input complementary sensitivity (``W2 T_i J_i W_d``): the
  corner ``w_lo`` is the main knob of the crossover (raising it raises the crossover), and the
  rise above it is the roll-off of the loop and its robustness to unmodelled actuator dynamics;
* ``W_d``: input disturbance (rad/s² or m/s²; ``J_i W_d`` in N m or N). The ``W1 G S_i W_d``
  block keeps the design from cancelling the (shifted) plant integrators, which would make the
  rejection of a constant disturbance as slow as ``eps``;
* ``W_np``, ``W_nr``: measurement noise (rad and rad/s, m and m/s), by default the test bed's
  sensor noise; they make ``D21`` full row rank and set how the angle and the rate measurement
  are blended (a complementary filter near ``W_nr / W_np``).

The defaults (:class:`HinfConfig`) follow one rule for every channel: ``w_b`` = 3 x the target
crossover, ``w_hi`` = 20 x target, ``w1 = w2 = W_d = 1``, sensor-level noise weights, and ``w_lo``
tuned to put the crossover at spec §7's 9.0, 7.6, 7.7 and 3.0 rad/s on jin2017 (phase margins
59-63°). The controllers are error-feedback (one degree of freedom) with integral action, so a
reference step, or an initial offset, overshoots by about a third before the slow closed-loop
mode (1.4 rad/s attitude, 0.8 rad/s altitude) settles; a smoothed reference avoids it.

The synthesis is ``control.hinfsyn(P, nmeas=2, ncon=1)``, checked: the closed loop must be stable
with an H∞ norm within 2 % of the returned gamma. slycot's gamma iteration occasionally stops on
an ill-conditioned Riccati solution and returns a gamma its controller misses by a factor; then
gamma is bisected with slycot's ``sb10fd`` (the same check deciding feasibility) and
:attr:`ChannelDesign.synthesis` says so. The near-optimal central controller has a degenerate mode
far above any frequency of interest (1e8-1e10 rad/s here); modes faster than ten times the
Nyquist frequency are residualized (singular perturbation, exact DC gain), which changes nothing
below the Nyquist frequency and keeps the Tustin discretization well-conditioned.
Every margin and pole reported is that of the controller actually used (the reduced one), on the
TRUE double integrator (no shift) with the design lag; the closed-loop H∞ norm of the reduced
controller on the synthesis plant is reported next to the synthesis ``gamma``.

Margins (:class:`LoopMargins`) are taken with the loop broken at the plant input,
``L(s) = K(s) [G(s); s G(s)]`` with ``G = 1 / (J_i s² (tau s + 1))``: ``u = -L u`` is negative
feedback. The near-integrator makes the loop conditionally stable: the phase is below -180° at
low frequency, so besides the usual (upper) gain margin there is a lower one (how much the loop
gain may drop). The mixer's ``b`` is a fixed prior (spec §7: 0.6 N/(krad/s)², the true value is
0.82), so the real loop gain is ``b_model / b_mixer`` (1.37 on jin2017) times the design's:
the design reports margins and closed-loop stability at that gain too.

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

Scenario configuration (:data:`HINF_KIND`)
------------------------------------------
``[controller] kind = "hinf"``; every key optional, unknown keys rejected::

    [controller.hinf]
    actuator_lag_s = 0.031                  # default: slower actuator + half a sample
    integrator_shift_radps = 1e-4
    mixer_thrust_coeff_Ns2prad2 = 6e-7      # or "model" (the nominal model's b)
    mixer_reaction_ratio_Nms2prad2 = 0.0
    antiwindup = true
    antiwindup_tracking_s = 0.1
    [controller.hinf.roll]                  # likewise pitch, yaw, altitude
    bandwidth_radps = 27.0                  # any HinfWeights field; the others keep the
    effort_corner_radps = 8.66              # channel's own default
"""

from __future__ import annotations

import dataclasses
import math
import time
import warnings
from dataclasses import dataclass, field
from types import SimpleNamespace
from typing import Any

import numpy as np
import scipy.linalg
import scipy.optimize
import slycot
import slycot.exceptions

from .._lazy import lazy_import
from .._schema import TableReader
from ..allocation import MixerModel
from ..errors import ParameterError, ValidationIssue
from ..params import VehicleParams
from .channels import ChannelMixer, channel_errors
from .kinds import ControllerKind

control = lazy_import("control")  # python-control: loaded when first used

__all__ = [
    "CHANNELS",
    "HINF_KIND",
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
]

CHANNELS: tuple[str, ...] = ("roll", "pitch", "yaw", "altitude")
"""Channel names, in the order of ``eta = [roll, pitch, yaw, altitude]``."""

_N_CH = len(CHANNELS)
_I_ALT = CHANNELS.index("altitude")
_N_MEAS_PER_CH = 2  # error and error rate
_FAST_MODE_NYQUIST_FACTOR = 10.0  # residualize controller modes beyond 10x the Nyquist frequency
_MIXER_B_WARN_RATIO = 3.0
_GAMMA_CHECK_RTOL = 0.02
_GAMMA_BISECTION_RTOL = 1e-9
_MAX_GAMMA_DOUBLINGS = 60


@dataclass(frozen=True)
class HinfWeights:
    """Mixed-sensitivity weights of one channel, in acceleration units (see the module docs).

    "pos" is the channel's coordinate: an angle in rad (attitude) or the altitude in m.

    Attributes
    ----------
    w1 : float
        Gain of ``W1`` (1/rad or 1/m).
    bandwidth_radps : float
        ``w_b`` of ``W1``.
    peak_sensitivity : float
        ``M`` of ``W1`` (high-frequency sensitivity bound), > 1.
    integral_leak : float
        ``A`` of ``W1``: its pole sits at ``A w_b`` (near-integral action), in (0, 1).
    w2 : float
        Low-frequency gain of ``W2`` per unit of commanded acceleration (s²/rad or s²/m).
    effort_corner_radps : float
        ``w_lo``: where ``W2`` starts to rise (about the loop crossover).
    effort_rolloff_radps : float
        ``w_hi`` > ``w_lo``: where ``W2`` levels off at ``w2 w_hi / w_lo``.
    disturbance : float
        ``W_d``, input disturbance in rad/s² or m/s² (``J_i W_d`` N m or N at the plant input).
    noise_pos : float
        ``W_np``, noise on the measured angle (rad) or altitude (m).
    noise_rate : float
        ``W_nr``, noise on the measured rate (rad/s) or vertical speed (m/s).
    """

    w1: float = 1.0
    bandwidth_radps: float = 27.0
    peak_sensitivity: float = 2.0
    integral_leak: float = 1e-3
    w2: float = 1.0
    effort_corner_radps: float = 8.66
    effort_rolloff_radps: float = 180.0
    disturbance: float = 1.0
    noise_pos: float = 2.5e-3
    noise_rate: float = 5e-3

    def __post_init__(self) -> None:
        issues = _weights_issues(dataclasses.asdict(self))
        if issues:
            raise ParameterError(issues)

    def performance_weight(self) -> control.TransferFunction:
        """``W1(s) = w1 (s/M + w_b) / (s + A w_b)`` on the measured error."""
        wb, M, A = self.bandwidth_radps, self.peak_sensitivity, self.integral_leak
        return control.tf([self.w1 / M, self.w1 * wb], [1.0, A * wb])

    def effort_weight(self, inertia: float) -> control.TransferFunction:
        """``W2(s)`` on the command (per N m or N) for the channel inertia (kg m²) or mass (kg)."""
        lo, hi = self.effort_corner_radps, self.effort_rolloff_radps
        k = self.w2 * hi / (lo * inertia)
        return control.tf([k, k * lo], [1.0, hi])


def _weights_issues(values: dict[str, float]) -> list[ValidationIssue]:
    """Problems of a set of weight values (field name -> value), cross-field checks included."""
    issues = []
    for name, v in values.items():
        if isinstance(v, bool) or not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0.0):
            issues.append(ValidationIssue(name, f"must be a finite number > 0, got {v!r}"))
    if issues:
        return issues
    w = SimpleNamespace(**values)
    if not w.peak_sensitivity > 1.0:
        issues.append(ValidationIssue("peak_sensitivity", f"must be > 1, got {w.peak_sensitivity!r}"))
    if not w.integral_leak < 1.0:
        issues.append(ValidationIssue("integral_leak", f"must be in (0, 1), got {w.integral_leak!r}"))
    if not w.effort_rolloff_radps > w.effort_corner_radps:
        issues.append(
            ValidationIssue(
                "effort_rolloff_radps",
                f"must be > effort_corner_radps = {w.effort_corner_radps!r}, got {w.effort_rolloff_radps!r}",
            )
        )
    return issues


# Defaults: see the module docs for the rule they follow; `tricopter design hinf` prints the rest.
_ATTITUDE_NOISE = {"noise_pos": 2.5e-3, "noise_rate": 5e-3}  # 0.15 deg, 0.3 deg/s (spec §7)
DEFAULT_ROLL = HinfWeights(
    bandwidth_radps=27.0, effort_corner_radps=8.66, effort_rolloff_radps=180.0, **_ATTITUDE_NOISE
)
DEFAULT_PITCH = HinfWeights(
    bandwidth_radps=22.8, effort_corner_radps=6.37, effort_rolloff_radps=152.0, **_ATTITUDE_NOISE
)
DEFAULT_YAW = HinfWeights(bandwidth_radps=23.1, effort_corner_radps=6.53, effort_rolloff_radps=154.0, **_ATTITUDE_NOISE)
DEFAULT_ALTITUDE = HinfWeights(
    bandwidth_radps=9.0, effort_corner_radps=0.93, effort_rolloff_radps=60.0, noise_pos=5e-3, noise_rate=1e-2
)


@dataclass(frozen=True)
class HinfConfig:
    """Configuration of the H∞ baseline.

    Attributes
    ----------
    roll, pitch, yaw, altitude : HinfWeights
        Per-channel weights.
    actuator_lag_s : float or None
        First-order actuator lag of the design plant. ``None``: the nominal model's slower
        actuator (motor or servo) plus half a control period for the zero-order hold, which is
        the spec's 31 ms for jin2017 at 500 Hz (61 ms for yang2013).
    integrator_shift_radps : float
        ``eps`` of the shift ``s -> s + eps`` of the plant integrators for the synthesis.
    mixer_thrust_coeff_Ns2prad2 : float or None
        The mixer's fixed ``b`` (spec §7: 0.6 N/(krad/s)² = 6e-7 N s²/rad², the adaptive
        controller's prior); ``None`` (``"model"`` in a scenario): the nominal model's own ``b``.
    mixer_reaction_ratio_Nms2prad2 : float
        The mixer's fixed ``r = c b`` (spec §7: 0).
    antiwindup : bool
        Back-calculation on the slow mode of each channel while the mixer saturates.
    antiwindup_tracking_s : float
        Tracking time constant ``T_t`` of the back-calculation.
    """

    roll: HinfWeights = DEFAULT_ROLL
    pitch: HinfWeights = DEFAULT_PITCH
    yaw: HinfWeights = DEFAULT_YAW
    altitude: HinfWeights = DEFAULT_ALTITUDE
    actuator_lag_s: float | None = None
    integrator_shift_radps: float = 1e-4
    mixer_thrust_coeff_Ns2prad2: float | None = 6e-7
    mixer_reaction_ratio_Nms2prad2: float = 0.0
    antiwindup: bool = True
    antiwindup_tracking_s: float = 0.1

    def __post_init__(self) -> None:
        issues = []
        for name in (
            "actuator_lag_s",
            "integrator_shift_radps",
            "mixer_thrust_coeff_Ns2prad2",
            "antiwindup_tracking_s",
        ):
            v = getattr(self, name)
            optional = name in ("actuator_lag_s", "mixer_thrust_coeff_Ns2prad2")
            if (v is None and optional) or (isinstance(v, (int, float)) and math.isfinite(v) and v > 0.0):
                continue
            issues.append(
                ValidationIssue(name, f"must be a finite number > 0{' or None' if optional else ''}, got {v!r}")
            )
        if not math.isfinite(self.mixer_reaction_ratio_Nms2prad2):
            issues.append(ValidationIssue("mixer_reaction_ratio_Nms2prad2", "must be finite"))
        if issues:
            raise ParameterError(issues)

    @property
    def weights(self) -> tuple[HinfWeights, ...]:
        """The weights in :data:`CHANNELS` order."""
        return (self.roll, self.pitch, self.yaw, self.altitude)

    def design_inputs(self) -> HinfConfig:
        """This configuration with the settings that do not affect :func:`design_hinf` at their
        defaults (to check that a design fits a configuration)."""
        return dataclasses.replace(self, antiwindup=True, antiwindup_tracking_s=HinfConfig.antiwindup_tracking_s)


@dataclass(frozen=True)
class LoopMargins:
    """Classical margins of a loop transfer ``L`` (negative feedback ``u = -L u``).

    Attributes
    ----------
    crossover_radps : float
        Lowest gain crossover ``|L| = 1`` (NaN if none).
    phase_margin_deg : float
        Smallest ``180° + angle L`` over the gain crossovers, wrapped to (-180, 180].
    gain_margin_db : float
        Upper gain margin: by how much the gain may grow (> 0 dB; inf if no phase crossover with
        ``|L| < 1``).
    phase_crossover_radps : float
        Where the upper gain margin is taken (NaN if none).
    lower_gain_margin_db : float
        Lower gain margin: by how much the gain may shrink (< 0 dB; -inf if no phase crossover
        with ``|L| > 1``).
    lower_phase_crossover_radps : float
    """

    crossover_radps: float
    phase_margin_deg: float
    gain_margin_db: float
    phase_crossover_radps: float
    lower_gain_margin_db: float
    lower_phase_crossover_radps: float


@dataclass(frozen=True)
class ChannelDesign:
    """The H∞ design of one channel (see :func:`design_hinf`).

    Attributes
    ----------
    name : str
        One of :data:`CHANNELS`.
    inertia : float
        Nominal inertia (kg m²) or mass (kg, altitude).
    weights : HinfWeights
    gamma : float
        Closed-loop H∞ norm reached by the synthesis.
    gamma_reduced : float
        Closed-loop H∞ norm on the synthesis plant with the (residualized) controller used.
    synthesis : str
        ``"hinfsyn"``, or why the bisection fallback was used (see the module docs).
    residualized_poles : tuple of float
        Magnitudes (rad/s) of the controller modes removed by residualization.
    controller : control.StateSpace
        Continuous controller ``[e, e_rate] -> u`` (u in N m or N).
    controller_discrete : control.StateSpace
        Its Tustin discretization at the control rate.
    margins : LoopMargins
        Continuous loop, true double integrator with the design lag.
    margins_discrete : LoopMargins
        Discrete loop as implemented (Tustin controller, zero-order-hold plant), up to Nyquist.
    margins_mismatch : LoopMargins
        Continuous loop with the gain multiplied by :attr:`HinfDesign.gain_mismatch`.
    closed_loop_max_real : float
        Largest real part of the continuous closed-loop poles (1/s; < 0 is stable).
    closed_loop_max_real_mismatch : float
        The same at the mismatched gain.
    discrete_pole_radius : float
        Largest ``|z|`` of the discrete closed-loop poles (< 1 is stable).
    discrete_pole_radius_mismatch : float
        The same at the mismatched gain.
    """

    name: str
    inertia: float
    weights: HinfWeights
    gamma: float
    gamma_reduced: float
    synthesis: str
    residualized_poles: tuple[float, ...]
    controller: control.StateSpace = field(repr=False)
    controller_discrete: control.StateSpace = field(repr=False)
    margins: LoopMargins
    margins_discrete: LoopMargins
    margins_mismatch: LoopMargins
    closed_loop_max_real: float
    closed_loop_max_real_mismatch: float
    discrete_pole_radius: float
    discrete_pole_radius_mismatch: float


@dataclass(frozen=True)
class HinfDesign:
    """The four channel designs and the settings they were made with.

    Attributes
    ----------
    vehicle : str
        Name of the nominal model.
    rate_hz : float
        Control rate of the discretization.
    actuator_lag_s : float
        Lag of the design plant.
    integrator_shift_radps : float
    mixer_thrust_coeff_Ns2prad2 : float
        The mixer's fixed ``b``.
    mixer_reaction_ratio_Nms2prad2 : float
    gain_mismatch : float
        ``b_model / b_mixer``: the factor by which the real loop gain exceeds the design's.
    channels : tuple of ChannelDesign
        In :data:`CHANNELS` order.
    config : HinfConfig
    design_time_s : float
        Wall time of :func:`design_hinf`.
    """

    vehicle: str
    rate_hz: float
    actuator_lag_s: float
    integrator_shift_radps: float
    mixer_thrust_coeff_Ns2prad2: float
    mixer_reaction_ratio_Nms2prad2: float
    gain_mismatch: float
    channels: tuple[ChannelDesign, ...]
    config: HinfConfig = field(repr=False)
    design_time_s: float = field(compare=False)

    def channel(self, name: str) -> ChannelDesign:
        """The design of channel ``name`` (one of :data:`CHANNELS`)."""
        return self.channels[CHANNELS.index(name)]


# -- design ------------------------------------------------------------------------------------


def generalized_plant(inertia: float, lag_s: float, weights: HinfWeights, shift_radps: float) -> control.StateSpace:
    """The generalized plant of one channel for ``hinfsyn`` (see the module docs).

    States ``[y, y_dot, act, x_W1, x_W2]``; inputs ``[d, n_pos, n_rate, u]`` (the first three
    normalized); outputs ``[z1 = W1 e, z2 = W2 u, e, e_rate]`` with ``e = -(y + W_np n_pos)`` and
    ``e_rate = -(y_dot + W_nr n_rate)`` (regulation: the reference is zero).

    Parameters
    ----------
    inertia : float
        ``J_i`` (kg m²) or the mass (kg).
    lag_s : float
        Actuator lag ``tau`` (s).
    weights : HinfWeights
    shift_radps : float
        ``eps``: the integrators become ``1 / (s + eps)``.

    Returns
    -------
    control.StateSpace
        5 states, 4 inputs, 4 outputs.
    """
    w, J, eps, tau = weights, float(inertia), float(shift_radps), float(lag_s)
    a = w.integral_leak * w.bandwidth_radps  # pole of W1
    k1 = w.w1 / w.peak_sensitivity  # W1(s) = k1 (1 + (M w_b - a) / (s + a))
    lo, hi = w.effort_corner_radps, w.effort_rolloff_radps
    k2 = w.w2 * hi / (lo * J)  # W2(s) = k2 (1 + (lo - hi) / (s + hi))
    nx, y, v, act, x1, x2 = 5, 0, 1, 2, 3, 4
    A = np.zeros((nx, nx))
    B = np.zeros((nx, 4))
    C = np.zeros((4, nx))
    D = np.zeros((4, 4))
    d, n_pos, n_rate, u = 0, 1, 2, 3
    A[y, y], A[y, v] = -eps, 1.0
    A[v, v], A[v, act], B[v, d] = -eps, 1.0 / J, w.disturbance  # (J W_d d) / J
    A[act, act], B[act, u] = -1.0 / tau, 1.0 / tau
    # W1 driven by the measured error e = -y - W_np n_pos
    A[x1, x1], A[x1, y], B[x1, n_pos] = -a, -1.0, -w.noise_pos
    A[x2, x2], B[x2, u] = -hi, 1.0
    z1, z2, e, e_rate = 0, 1, 2, 3
    C[z1, x1], C[z1, y], D[z1, n_pos] = k1 * (w.peak_sensitivity * w.bandwidth_radps - a), -k1, -k1 * w.noise_pos
    C[z2, x2], D[z2, u] = k2 * (lo - hi), k2
    C[e, y], D[e, n_pos] = -1.0, -w.noise_pos
    C[e_rate, v], D[e_rate, n_rate] = -1.0, -w.noise_rate
    return control.ss(
        A,
        B,
        C,
        D,
        states=["y", "y_dot", "act", "x_W1", "x_W2"],
        inputs=["d", "n_pos", "n_rate", "u"],
        outputs=["z1", "z2", "e", "e_rate"],
    )


def _plant_measurements(inertia: float, lag_s: float) -> control.StateSpace:
    """True channel plant ``u -> [y, y_dot]``: ``1 / (J s² (tau s + 1))`` and its derivative."""
    J, tau = float(inertia), float(lag_s)
    return control.ss(
        [[0.0, 1.0, 0.0], [0.0, 0.0, 1.0 / J], [0.0, 0.0, -1.0 / tau]],
        [[0.0], [0.0], [1.0 / tau]],
        [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
        [[0.0], [0.0]],
    )


def _residualize(K: control.StateSpace, max_radps: float) -> tuple[control.StateSpace, tuple[float, ...]]:
    """Remove the modes of ``K`` faster than ``max_radps`` by singular perturbation.

    An ordered real Schur form puts the slow modes first, ``A = [[A11, A12], [0, A22]]``; the
    fast states obey ``x_f' = A22 x_f + B_f e`` and are replaced by their steady state
    ``-A22^-1 B_f e`` (which keeps the DC gain exact).
    """
    A, B, C, D = (np.asarray(m, dtype=float) for m in (K.A, K.B, K.C, K.D))
    T, Z, n_slow = scipy.linalg.schur(A, output="real", sort=lambda re, im: math.hypot(re, im) <= max_radps)
    if n_slow == A.shape[0]:
        return K, ()
    fast = tuple(sorted(float(abs(p)) for p in np.linalg.eigvals(T[n_slow:, n_slow:])))
    Bz, Cz = Z.T @ B, C @ Z
    X = np.linalg.solve(T[n_slow:, n_slow:], Bz[n_slow:])
    reduced = control.ss(
        T[:n_slow, :n_slow], Bz[:n_slow] - T[:n_slow, n_slow:] @ X, Cz[:, :n_slow], D - Cz[:, n_slow:] @ X
    )
    return reduced, fast


def _refine(f, lo: float, hi: float) -> float:
    return math.exp(scipy.optimize.brentq(lambda lw: f(math.exp(lw)), math.log(lo), math.log(hi), xtol=1e-10))


def loop_margins(
    loop: control.StateSpace, w_min_radps: float = 1e-4, w_max_radps: float = 1e5, n_points: int = 4000
) -> LoopMargins:
    """Gain and phase margins of a SISO loop ``L`` (continuous, or discrete up to Nyquist).

    A log-spaced sweep finds the crossings of ``|L| = 1`` and of the phase through
    ``-180° (mod 360°)`` (on the unwrapped phase); each is refined with Brent's method.

    Parameters
    ----------
    loop : control.StateSpace
        SISO loop transfer, negative-feedback convention.
    w_min_radps, w_max_radps : float
        Sweep range; for a discrete loop ``w_max_radps`` is capped at the Nyquist frequency.
    n_points : int
        Points of the sweep.

    Returns
    -------
    LoopMargins
    """
    dt = loop.dt if loop.isdtime(strict=True) else None
    if dt is not None:
        w_max_radps = min(w_max_radps, math.pi / dt * (1.0 - 1e-9))

    A, B, C, D = (np.asarray(m, dtype=float) for m in (loop.A, loop.B, loop.C, loop.D))
    eye = np.eye(A.shape[0])

    def response(w):
        w = np.asarray(w, dtype=float)
        s = np.exp(1j * w * dt) if dt is not None else 1j * w
        x = np.linalg.solve(s.reshape(-1, 1, 1) * eye - A, np.broadcast_to(B, (s.size, *B.shape)))
        return ((C @ x)[:, 0, 0] + D[0, 0]).reshape(w.shape)

    w = np.logspace(math.log10(w_min_radps), math.log10(w_max_radps), n_points)
    lj = response(w)
    log_mag = np.log(np.abs(lj))
    phase = np.unwrap(np.angle(lj))

    # phase as a continuous function of w, anchored on the sweep's unwrapped branch
    def phase_at(x: float) -> float:
        i = min(max(int(np.searchsorted(w, x)), 1), n_points - 1)
        ref = phase[i]
        p = float(np.angle(response(x)))
        return p + 2.0 * math.pi * round((ref - p) / (2.0 * math.pi))

    crossovers, pms = [], []
    for i in np.flatnonzero(np.diff(np.sign(log_mag)) != 0):
        wc = _refine(lambda x: float(np.log(np.abs(response(x)))), w[i], w[i + 1])
        crossovers.append(wc)
        pms.append((math.degrees(phase_at(wc)) + 360.0) % 360.0 - 180.0)
    # phase crossings of -180 (mod 360): (phase - pi) / (2 pi) passes an integer
    turns = (phase - math.pi) / (2.0 * math.pi)
    upper, lower = (math.inf, math.nan), (-math.inf, math.nan)
    for i in np.flatnonzero(np.diff(np.floor(turns)) != 0):
        k = max(math.floor(turns[i]), math.floor(turns[i + 1]))
        target = math.pi + 2.0 * math.pi * k
        wp = _refine(lambda x, t=target: phase_at(x) - t, w[i], w[i + 1])
        gm_db = -20.0 * math.log10(abs(complex(response(wp))))
        if gm_db > 0.0 and gm_db < upper[0]:
            upper = (gm_db, wp)
        elif gm_db <= 0.0 and gm_db > lower[0]:
            lower = (gm_db, wp)
    return LoopMargins(
        crossover_radps=min(crossovers) if crossovers else math.nan,
        phase_margin_deg=min(pms) if pms else math.nan,
        gain_margin_db=upper[0],
        phase_crossover_radps=upper[1],
        lower_gain_margin_db=lower[0],
        lower_phase_crossover_radps=lower[1],
    )


def _design_lag(model: VehicleParams, config: HinfConfig, rate_hz: float) -> float:
    if config.actuator_lag_s is not None:
        return float(config.actuator_lag_s)
    return max(model.rotor.time_constant_s, model.servo.time_constant_s) + 0.5 / rate_hz


def _mixer_b(model: VehicleParams, config: HinfConfig) -> float:
    b = config.mixer_thrust_coeff_Ns2prad2
    return model.rotor.thrust_coeff_Ns2prad2 if b is None else float(b)


def _stable_closed_loop(P: control.StateSpace, K: control.StateSpace) -> control.StateSpace | None:
    CL = P.lft(K)
    return CL if np.max(CL.poles().real) < 0.0 else None


def _suboptimal(P: control.StateSpace, gamma: float) -> control.StateSpace | None:
    """slycot's ``sb10fd`` central controller for ``gamma``; None unless it achieves ``gamma``."""
    try:
        Ak, Bk, Ck, Dk, _ = slycot.sb10fd(
            P.nstates, P.ninputs, P.noutputs, 1, _N_MEAS_PER_CH, gamma, P.A, P.B, P.C, P.D
        )
    except slycot.exceptions.SlycotError:
        return None
    K = control.ss(Ak, Bk, Ck, Dk)
    return K if _achieves(P, K, gamma) else None


def _achieves(P: control.StateSpace, K: control.StateSpace, gamma: float) -> bool:
    """Whether ``K`` stabilizes ``P`` with a closed-loop H∞ norm within 2 % of ``gamma``."""
    CL = _stable_closed_loop(P, K)
    return CL is not None and control.system_norm(CL, p="inf") <= gamma * (1.0 + _GAMMA_CHECK_RTOL)


def _synthesize(P: control.StateSpace, name: str) -> tuple[control.StateSpace, float, str]:
    """``control.hinfsyn``, checked; if its controller does not achieve its gamma, bisection.

    slycot's ``sb10ad`` (behind ``hinfsyn``) occasionally stops its gamma iteration on an
    ill-conditioned Riccati solution and returns a gamma that its controller misses by a factor
    (seen for a few weight sets). The result is therefore checked (stable closed loop, H∞ norm
    within 2 % of gamma); if the check fails, gamma is bisected to 1e-9 with ``sb10fd``, with the
    same check deciding feasibility (``sb10fd`` can also accept a gamma below the optimum).
    """
    reason = ""
    try:
        K, _, gamma, _ = control.hinfsyn(P, nmeas=_N_MEAS_PER_CH, ncon=1)
        if _achieves(P, K, gamma):
            return K, float(gamma), "hinfsyn"
        reason = f"hinfsyn's controller misses its gamma = {gamma:.4g}"
        start = max(float(gamma), 1e-6)
    except (slycot.exceptions.SlycotError, ValueError) as exc:
        reason = f"hinfsyn failed ({exc})"
        start = 1.0
    hi, K_hi = start, _suboptimal(P, start)
    for _ in range(_MAX_GAMMA_DOUBLINGS):
        if K_hi is not None:
            break
        hi *= 2.0
        K_hi = _suboptimal(P, hi)
    if K_hi is None:
        raise ParameterError(
            ValidationIssue(f"controller.hinf.{name}", f"H-infinity synthesis failed ({reason}); check the weights")
        )
    lo = hi / 2.0
    for _ in range(_MAX_GAMMA_DOUBLINGS):
        K_lo = _suboptimal(P, lo)
        if K_lo is None:
            break
        hi, K_hi, lo = lo, K_lo, lo / 2.0
    while hi / lo - 1.0 > _GAMMA_BISECTION_RTOL:
        mid = math.sqrt(lo * hi)
        K_mid = _suboptimal(P, mid)
        if K_mid is None:
            lo = mid
        else:
            hi, K_hi = mid, K_mid
    return K_hi, hi, f"sb10fd bisection ({reason})"


def _design_channel(
    name: str, inertia: float, weights: HinfWeights, lag_s: float, shift: float, rate_hz: float, gain: float
) -> ChannelDesign:
    P = generalized_plant(inertia, lag_s, weights, shift)
    K_full, gamma, synthesis = _synthesize(P, name)
    K, fast = _residualize(K_full, _FAST_MODE_NYQUIST_FACTOR * math.pi * rate_hz)
    K = control.ss(K.A, K.B, K.C, K.D, inputs=["e", "e_rate"], outputs=["u"])
    gamma_reduced = float(control.system_norm(P.lft(K), p="inf"))
    Kd = control.c2d(K, 1.0 / rate_hz, method="tustin")
    G = _plant_measurements(inertia, lag_s)
    Gd = control.c2d(G, 1.0 / rate_hz, method="zoh")
    L, Ld = K * G, Kd * Gd
    cl = [control.feedback(G, k * K).poles() for k in (1.0, gain)]
    cld = [control.feedback(Gd, k * Kd).poles() for k in (1.0, gain)]
    return ChannelDesign(
        name=name,
        inertia=float(inertia),
        weights=weights,
        gamma=float(gamma),
        gamma_reduced=gamma_reduced,
        synthesis=synthesis,
        residualized_poles=fast,
        controller=K,
        controller_discrete=Kd,
        margins=loop_margins(L),
        margins_discrete=loop_margins(Ld),
        margins_mismatch=loop_margins(gain * L),
        closed_loop_max_real=float(np.max(cl[0].real)),
        closed_loop_max_real_mismatch=float(np.max(cl[1].real)),
        discrete_pole_radius=float(np.max(np.abs(cld[0]))),
        discrete_pole_radius_mismatch=float(np.max(np.abs(cld[1]))),
    )


def design_hinf(model: VehicleParams, config: HinfConfig, rate_hz: float) -> HinfDesign:
    """Synthesize, reduce, discretize and analyse the four channel controllers.

    Parameters
    ----------
    model : VehicleParams
        The controller's nominal vehicle (inertia, mass, actuator lags, ``b``).
    config : HinfConfig
    rate_hz : float
        Control rate of the Tustin discretization.

    Returns
    -------
    HinfDesign

    Raises
    ------
    ParameterError
        If a synthesis fails (weights that admit no stabilizing controller).
    """
    t0 = time.perf_counter()
    rate_hz = float(rate_hz)
    lag = _design_lag(model, config, rate_hz)
    b_mixer = _mixer_b(model, config)
    gain = model.rotor.thrust_coeff_Ns2prad2 / b_mixer
    inertias = (*np.diag(model.J), model.mass_kg)
    channels = tuple(
        _design_channel(name, J_i, w, lag, config.integrator_shift_radps, rate_hz, gain)
        for name, J_i, w in zip(CHANNELS, inertias, config.weights, strict=True)
    )
    return HinfDesign(
        vehicle=model.name,
        rate_hz=rate_hz,
        actuator_lag_s=lag,
        integrator_shift_radps=float(config.integrator_shift_radps),
        mixer_thrust_coeff_Ns2prad2=b_mixer,
        mixer_reaction_ratio_Nms2prad2=float(config.mixer_reaction_ratio_Nms2prad2),
        gain_mismatch=float(gain),
        channels=channels,
        config=config,
        design_time_s=time.perf_counter() - t0,
    )


# -- reporting ---------------------------------------------------------------------------------


def _first_order_text(gain: float, zero: float, pole: float) -> str:
    return f"{gain:.4g} (s + {zero:.4g})/(s + {pole:.4g})"


def _weight_texts(ch: ChannelDesign) -> dict[str, str]:
    w = ch.weights
    pos, rate, act = ("m", "m/s", "N") if ch.name == "altitude" else ("rad", "rad/s", "N m")
    per_act = "1/N" if ch.name == "altitude" else "1/(N m)"
    wb, M, A = w.bandwidth_radps, w.peak_sensitivity, w.integral_leak
    lo, hi = w.effort_corner_radps, w.effort_rolloff_radps
    return {
        "W1": f"{_first_order_text(w.w1 / M, M * wb, A * wb)}  [1/{pos}; DC {w.w1 / A:.4g}, HF {w.w1 / M:.4g}]",
        "W2": f"{_first_order_text(w.w2 * hi / (lo * ch.inertia), lo, hi)}  [{per_act}; "
        f"DC {w.w2 / ch.inertia:.4g}, HF {w.w2 * hi / (lo * ch.inertia):.4g}]",
        "Wd": f"{w.disturbance * ch.inertia:.4g} {act}  [= {w.disturbance:.4g} {pos}/s^2 x {ch.inertia:.4g}]",
        "Wn": f"{w.noise_pos:.4g} {pos}, {w.noise_rate:.4g} {rate}",
    }


def _margin_text(m: LoopMargins) -> str:
    lower = f"{m.lower_gain_margin_db:.1f} dB" if math.isfinite(m.lower_gain_margin_db) else "none"
    upper = f"{m.gain_margin_db:.1f} dB" if math.isfinite(m.gain_margin_db) else "inf"
    return f"wc {m.crossover_radps:6.2f} rad/s  PM {m.phase_margin_deg:5.1f} deg  GM {upper} (lower {lower})"


def format_design(design: HinfDesign) -> str:
    """A readable report of a design: weights, gamma, crossovers, margins, stability.

    Parameters
    ----------
    design : HinfDesign

    Returns
    -------
    str
    """
    d = design
    lines = [
        f"H-infinity baseline for {d.vehicle!r} at {d.rate_hz:g} Hz (Tustin), design time {d.design_time_s:.2f} s",
        f"  plant per channel: J y'' = act + d, act = u/({d.actuator_lag_s * 1e3:.1f} ms s + 1); "
        f"integrators shifted by eps = {d.integrator_shift_radps:g} rad/s for the synthesis",
        f"  mixer: fixed b = {d.mixer_thrust_coeff_Ns2prad2:.4g} N s^2/rad^2, "
        f"r = {d.mixer_reaction_ratio_Nms2prad2:g}; "
        f"model b / mixer b = {d.gain_mismatch:.3f} (real loop gain vs design)",
        "  margins: loop broken at the plant input, L = K [G; sG], true double integrator with the design lag",
    ]
    for ch in d.channels:
        lines.append("")
        lines.append(f"{ch.name} (J = {ch.inertia:.4g} {'kg' if ch.name == 'altitude' else 'kg m^2'})")
        for key, text in _weight_texts(ch).items():
            lines.append(f"  {key:<3}= {text}")
        fast = ", ".join(f"{p:.3g}" for p in ch.residualized_poles) or "none"
        lines.append(
            f"  gamma {ch.gamma:.4g} by {ch.synthesis} (reduced controller {ch.gamma_reduced:.4g}); "
            f"order {ch.controller.nstates}, residualized modes at {fast} rad/s"
        )
        lines.append(f"  continuous          : {_margin_text(ch.margins)}")
        lines.append(f"  discrete (as run)   : {_margin_text(ch.margins_discrete)}")
        lines.append(f"  gain x {d.gain_mismatch:.3f}       : {_margin_text(ch.margins_mismatch)}")
        lines.append(
            f"  closed loop: max Re(s) {ch.closed_loop_max_real:.3g} (x{d.gain_mismatch:.2f}: "
            f"{ch.closed_loop_max_real_mismatch:.3g}); max |z| {ch.discrete_pole_radius:.6f} "
            f"(x{d.gain_mismatch:.2f}: {ch.discrete_pole_radius_mismatch:.6f})"
        )
    k = d.gain_mismatch
    k_db = 20.0 * math.log10(k)
    lines += [
        "",
        f"summary: continuous loop (discrete for the upper GM, finite only there); 'x{k:.2f}': loop gain",
        f"times model b / mixer b (a pure gain: both gain margins move by -{k_db:.1f} dB)",
        f"  {'channel':<9}{'gamma':>7}{'wc':>7}{'PM':>6}{'GM':>6}{'GMlow':>7}"
        f"{'wc x' + f'{k:.2f}':>10}{'PM x' + f'{k:.2f}':>9}{'GM x' + f'{k:.2f}':>9}   (rad/s, deg, dB)",
    ]
    for ch in d.channels:
        m, md, mm = ch.margins, ch.margins_discrete, ch.margins_mismatch
        lines.append(
            f"  {ch.name:<9}{ch.gamma:7.3f}{m.crossover_radps:7.2f}{m.phase_margin_deg:6.1f}"
            f"{md.gain_margin_db:6.1f}{m.lower_gain_margin_db:7.1f}"
            f"{mm.crossover_radps:10.2f}{mm.phase_margin_deg:9.1f}{md.gain_margin_db - k_db:9.1f}"
        )
    return "\n".join(lines)


def _json_float(x: float) -> float | str | None:
    if math.isnan(x):
        return None
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return float(x)


def _ss_dict(sys: control.StateSpace) -> dict[str, Any]:
    out = {k: np.asarray(getattr(sys, k), dtype=float).tolist() for k in ("A", "B", "C", "D")}
    out["dt"] = 0.0 if not sys.isdtime(strict=True) else float(sys.dt)
    return out


def design_to_dict(design: HinfDesign) -> dict[str, Any]:
    """A JSON-able summary of a design (infinite margins as ``"inf"``, missing ones as None).

    Parameters
    ----------
    design : HinfDesign

    Returns
    -------
    dict
    """
    d = design
    channels = {}
    for ch in d.channels:
        channels[ch.name] = {
            "inertia": ch.inertia,
            "weights": dataclasses.asdict(ch.weights),
            "weights_text": _weight_texts(ch),
            "gamma": ch.gamma,
            "gamma_reduced": ch.gamma_reduced,
            "synthesis": ch.synthesis,
            "residualized_poles_radps": list(ch.residualized_poles),
            **{
                key: {k: _json_float(v) for k, v in dataclasses.asdict(getattr(ch, key)).items()}
                for key in ("margins", "margins_discrete", "margins_mismatch")
            },
            "closed_loop_max_real": ch.closed_loop_max_real,
            "closed_loop_max_real_mismatch": ch.closed_loop_max_real_mismatch,
            "discrete_pole_radius": ch.discrete_pole_radius,
            "discrete_pole_radius_mismatch": ch.discrete_pole_radius_mismatch,
            "controller": _ss_dict(ch.controller),
            "controller_discrete": _ss_dict(ch.controller_discrete),
        }
    return {
        "vehicle": d.vehicle,
        "rate_hz": d.rate_hz,
        "actuator_lag_s": d.actuator_lag_s,
        "integrator_shift_radps": d.integrator_shift_radps,
        "mixer_thrust_coeff_Ns2prad2": d.mixer_thrust_coeff_Ns2prad2,
        "mixer_reaction_ratio_Nms2prad2": d.mixer_reaction_ratio_Nms2prad2,
        "gain_mismatch": d.gain_mismatch,
        "design_time_s": d.design_time_s,
        "channels": channels,
    }


# -- controller --------------------------------------------------------------------------------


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


class HinfController:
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
    """

    signal_names: tuple[str, ...] = ("tau_x_Nm", "tau_y_Nm", "tau_z_Nm", "dthrust_N", "saturated")

    def __init__(self, model: VehicleParams, config: HinfConfig, rate_hz: float, design: HinfDesign | None = None):
        self.model = model
        self.config = config
        self.rate_hz = float(rate_hz)
        if design is None:
            design = design_hinf(model, config, self.rate_hz)
        elif (
            abs(design.rate_hz - self.rate_hz) > 1e-9 * self.rate_hz
            or design.config.design_inputs() != config.design_inputs()
            or [ch.inertia for ch in design.channels] != [*map(float, np.diag(model.J)), float(model.mass_kg)]
            or design.actuator_lag_s != _design_lag(model, config, self.rate_hz)
        ):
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
        self._mix = ChannelMixer(model, self.mixer)
        self._build_state_space(1.0 / self.rate_hz)
        self._x = np.zeros(self._A.shape[0])
        self._e = np.zeros(_N_CH * _N_MEAS_PER_CH)
        self._signals = np.zeros(len(self.signal_names))

    def _build_state_space(self, dt: float) -> None:
        """Stack the channels into one block-diagonal system ``[e, e_rate] x 4 -> u (4)``."""
        blocks = [_slow_mode_form(ch.controller_discrete) for ch in self.design.channels]
        n = sum(b[0].shape[0] for b in blocks)
        self._A = np.zeros((n, n))
        self._B = np.zeros((n, _N_CH * _N_MEAS_PER_CH))
        self._C = np.zeros((_N_CH, n))
        self._D = np.zeros((_N_CH, _N_CH * _N_MEAS_PER_CH))
        self._L = np.zeros((n, _N_CH))  # back-calculation gains
        rho = math.exp(-dt / self.config.antiwindup_tracking_s)
        i = 0
        for ch, (A, B, C, D, slow) in enumerate(blocks):
            k = A.shape[0]
            cols = slice(_N_MEAS_PER_CH * ch, _N_MEAS_PER_CH * (ch + 1))
            self._A[i : i + k, i : i + k] = A
            self._B[i : i + k, cols] = B
            self._C[ch, i : i + k] = C[0]
            self._D[ch, cols] = D[0]
            if self.config.antiwindup and slow is not None and abs(C[0, slow]) > 0.0:
                lam = A[slow, slow]
                self._L[i + slow, ch] = (lam - rho) / C[0, slow] if lam > rho else 0.0
            i += k

    def reset(self, rng: np.random.Generator) -> None:
        """Zero every controller state (the controller is deterministic; ``rng`` is unused)."""
        self._x[:] = 0.0
        self._signals[:] = 0.0

    def update(self, t_s: float, y: np.ndarray, ref: np.ndarray) -> np.ndarray:
        """Actuator command ``[omega1, omega2, omega3 (rad/s), tilt (rad)]`` for ``y`` and ``ref``."""
        errors = channel_errors(y, ref)
        e = self._e
        e[0::_N_MEAS_PER_CH] = errors.error
        e[1::_N_MEAS_PER_CH] = errors.error_rate
        effort = self._C @ self._x + self._D @ e
        command, applied, saturated = self._mix.command(effort, errors)
        x_next = self._A @ self._x + self._B @ e
        if saturated:
            shortfall = applied - effort
            # a collective raised above the demand (to keep the torques) is not a limit of the
            # altitude channel: tracking it would wind the slow mode up
            shortfall[_I_ALT] = min(shortfall[_I_ALT], 0.0)
            x_next += self._L @ shortfall
        self._x = x_next
        self._signals[:_N_CH] = effort
        self._signals[_N_CH] = float(saturated)
        return command

    def signals(self) -> np.ndarray:
        """``[tau_x, tau_y, tau_z (N m, controller outputs), dthrust (N), saturated (0/1)]``."""
        return self._signals.copy()


# -- scenario configuration --------------------------------------------------------------------


def _read_weights(r: TableReader, default: HinfWeights) -> HinfWeights | None:
    n_issues = len(r.issues)
    values = {f.name: r.number(f.name, getattr(default, f.name), gt=0.0) for f in dataclasses.fields(HinfWeights)}
    r.finish()
    if len(r.issues) > n_issues:
        return None
    for issue in _weights_issues(values):
        r.add_issue(issue.path, issue.message)
    return HinfWeights(**values) if len(r.issues) == n_issues else None


def _read_config(reader: TableReader) -> HinfConfig | None:
    """``[controller.hinf]`` (settings) with ``[controller.hinf.<channel>]`` (weights); every key
    optional (the documented default), unknown keys rejected; None (and issues) when invalid."""
    r = reader.table("hinf")
    n_issues = len(r.issues)
    default = HinfConfig()
    values: dict[str, Any] = {name: _read_weights(r.table(name), getattr(default, name)) for name in CHANNELS}
    values["actuator_lag_s"] = r.number("actuator_lag_s", None, gt=0.0, le=1.0)
    values["integrator_shift_radps"] = r.number("integrator_shift_radps", default.integrator_shift_radps, gt=0.0)
    key = "mixer_thrust_coeff_Ns2prad2"
    if r.raw(key) == "model":
        values[key] = None
    elif isinstance(r.raw(key), str):
        r.add_issue(key, f'must be a number > 0 or "model", got {r.raw(key)!r}')
    else:
        values[key] = r.number(key, default.mixer_thrust_coeff_Ns2prad2, gt=0.0)
    values["mixer_reaction_ratio_Nms2prad2"] = r.number(
        "mixer_reaction_ratio_Nms2prad2", default.mixer_reaction_ratio_Nms2prad2
    )
    values["antiwindup"] = r.boolean("antiwindup", default.antiwindup)
    values["antiwindup_tracking_s"] = r.number("antiwindup_tracking_s", default.antiwindup_tracking_s, gt=0.0)
    r.finish()
    return HinfConfig(**values) if len(r.issues) == n_issues else None


def _build(config: HinfConfig, model: VehicleParams, rate_hz: float) -> HinfController:
    return HinfController(model, config, rate_hz)


HINF_KIND = ControllerKind(name="hinf", read=_read_config, build=_build)
