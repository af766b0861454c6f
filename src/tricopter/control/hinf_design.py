"""Design of the H∞ baseline (``kind = "hinf"``): generalized plant, synthesis, reduction,
discretization, and the margins of the loops (:func:`design_hinf`).

The weights and settings are :mod:`tricopter.control.hinf_config`; the report of a design is
:mod:`tricopter.control.hinf_report`; the controller that runs it is :mod:`tricopter.control.hinf`.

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

The weights are described in :mod:`tricopter.control.hinf_config`.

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
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg
import slycot
import slycot.exceptions

from .._lazy import lazy_import
from ..errors import ParameterError, ValidationIssue
from ..params import VehicleParams
from .hinf_config import CHANNELS, HinfConfig, HinfWeights
from .margins import LoopMargins, loop_margins

control = lazy_import("control")  # python-control: loaded when first used

__all__ = [
    "ChannelDesign",
    "HinfDesign",
    "design_actuator_lag",
    "design_fits",
    "design_hinf",
    "generalized_plant",
    "mixer_thrust_coeff",
]

_N_MEAS_PER_CH = 2  # error and error rate
_FAST_MODE_NYQUIST_FACTOR = 10.0  # residualize controller modes beyond 10x the Nyquist frequency
_GAMMA_CHECK_RTOL = 0.02
_GAMMA_BISECTION_RTOL = 1e-9
_MAX_GAMMA_DOUBLINGS = 60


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


def design_actuator_lag(model: VehicleParams, config: HinfConfig, rate_hz: float) -> float:
    """The design plant's actuator lag (s): the configured one, or the nominal model's slower
    actuator plus half a control period."""
    if config.actuator_lag_s is not None:
        return float(config.actuator_lag_s)
    return max(model.rotor.time_constant_s, model.servo.time_constant_s) + 0.5 / rate_hz


def mixer_thrust_coeff(model: VehicleParams, config: HinfConfig) -> float:
    """The mixer's fixed ``b`` (N s²/rad²): the configured one, or the nominal model's."""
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
    lag = design_actuator_lag(model, config, rate_hz)
    b_mixer = mixer_thrust_coeff(model, config)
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


def design_fits(design: HinfDesign, model: VehicleParams, config: HinfConfig, rate_hz: float) -> bool:
    """Whether ``design`` was made for ``model``, ``config`` (the settings the design depends on)
    and ``rate_hz``: what :func:`design_hinf` would have been called with."""
    rate_hz = float(rate_hz)
    return (
        abs(design.rate_hz - rate_hz) <= 1e-9 * rate_hz
        and design.config.design_inputs() == config.design_inputs()
        and [ch.inertia for ch in design.channels] == [*map(float, np.diag(model.J)), float(model.mass_kg)]
        and design.actuator_lag_s == design_actuator_lag(model, config, rate_hz)
    )
