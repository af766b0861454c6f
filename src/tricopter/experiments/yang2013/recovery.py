"""Recovery of the LQG weights behind the printed compensators (notes §4, the *inverted-gain hypothesis*).

The authors' ``B`` matrix had ``m`` and ``I`` in the numerator. :func:`recover_lqg` inverts the
printed compensators into LQR and Kalman gains and then into weights
(:func:`gains_from_compensator`, :func:`weights_from_gains`), re-derives the compensators with
``control.lqr`` / ``control.lqe`` and shows (:func:`physical_inverse`) that on the physical gains
``l/I`` and ``1/m`` the attitude compensators need a negative weight. :func:`best_psd_fit` is the
closest positive-semidefinite design.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cache

import numpy as np
from numpy.polynomial import Polynomial
from scipy.optimize import least_squares, minimize

from ...errors import TricopterError
from .compensators import PRINTED_COMPENSATORS, ZpkForm, _pair, compensator_errors
from .lqg import LqgDesign, lqg_design

__all__ = [
    "GainSolution",
    "Recovery",
    "best_psd_fit",
    "gains_from_compensator",
    "physical_inverse",
    "recover_lqg",
    "weights_from_gains",
]


@dataclass(frozen=True)
class GainSolution:
    """One real solution ``(k, L)`` of ``K(s) = printed`` and the diagonal weights it implies.

    Attributes
    ----------
    k : tuple of float
        LQR gain.
    L : tuple of float
        Kalman gain.
    q : tuple of float
        Implied ``diag(Q/R)``.
    w : tuple of float
        Implied ``diag(W/V)`` (``G = I``).
    """

    k: tuple[float, ...]
    L: tuple[float, ...]
    q: tuple[float, ...]
    w: tuple[float, ...]

    @property
    def stabilizing(self) -> bool:
        """Regulator and estimator both stable (all gains positive on an integrator chain)."""
        return bool(min(self.k) > 0.0 and min(self.L) > 0.0)

    @property
    def admissible(self) -> bool:
        """A genuine LQG design: stabilizing with positive-semidefinite weights."""
        scale = max(map(abs, (*self.q, *self.w)))
        return bool(self.stabilizing and min(*self.q, *self.w) >= -1e-9 * scale)

    @property
    def min_weight(self) -> float:
        """The smallest implied weight (negative: not an LQG design)."""
        return min(*self.q, *self.w)

    def regulator_faster(self, b: float) -> bool:
        """The regulator poles are faster (larger natural frequency) than the estimator's."""
        if len(self.k) == 1:
            return bool(b * self.k[0] > self.L[0])
        return bool(b * self.k[0] > self.L[1])


def weights_from_gains(k: Sequence[float], L: Sequence[float], b: float) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """Diagonal weights (``R = V = 1``, ``G = I``) whose LQR/Kalman gains are ``k`` and ``L``.

    The Riccati equations of an integrator chain have closed-form solutions. On ``b/s²`` with
    ``Q = diag(q1, q2)``: ``k1 = √q1``, ``k2 = √(q2 + 2 k1/b)``; the dual for the filter with
    ``W = diag(w1, w2)``: ``l2 = √w2``, ``l1 = √(w1 + 2 l2)``. Hence
    ``q = (k1², k2² − 2 k1/b)`` and ``w = (l1² − 2 l2, l2²)``. On ``b/s``: ``k = √q``, ``L = √w``.
    A negative entry means no positive-semidefinite diagonal weight gives these gains.

    Parameters
    ----------
    k : sequence of float
        LQR gain.
    L : sequence of float
        Kalman gain.
    b : float
        Plant gain.

    Returns
    -------
    tuple
        ``(q, w)``.
    """
    if len(k) == 1:
        return (k[0] ** 2,), (L[0] ** 2,)
    k1, k2 = k
    l1, l2 = L
    return (k1**2, k2**2 - 2.0 * k1 / b), (l1**2 - 2.0 * l2, l2**2)


def _zpk_coefficients(zpk: ZpkForm) -> tuple[float, float, np.ndarray]:
    """``(gain, gain·Π(−z), monic denominator)`` of a printed compensator."""
    num0 = zpk.gain * float(np.real(np.prod([-z for z in zpk.zeros]))) if zpk.zeros else zpk.gain
    return zpk.gain, num0, np.real(np.poly(zpk.poles))


def gains_from_compensator(zpk: ZpkForm, b: float) -> list[GainSolution]:
    """Every real ``(k, L)`` whose LQG regulator on the integrator chain ``b/s^n`` equals ``zpk``.

    On ``b/s`` (``zpk = g/(s + d)``): ``k L = g`` and ``b k + L = d``, so ``b k² − d k + g = 0``.
    On ``b/s²`` (``zpk = (g s + g z)/(s² + d1 s + d0)``) the coefficients of :func:`lqg_compensator`
    give ``k1 l1 + k2 l2 = g``, ``k1 l2 = g z``, ``l1 + b k2 = d1``, ``b k1 + l2 + b k2 l1 = d0``.
    Eliminating ``l2 = g z/k1``, ``l1 = d1 − b k2`` and ``k2 = k1 (g − k1 d1)/(g z − b k1²)``
    leaves one polynomial of degree 6 in ``k1``; its real roots are the solutions.

    Parameters
    ----------
    zpk : ZpkForm
        A first-order compensator without zeros, or a second-order one with one zero.
    b : float
        Plant gain.

    Returns
    -------
    list of GainSolution
        With the weights of :func:`weights_from_gains`.
    """
    g, gz, den = _zpk_coefficients(zpk)
    sols: list[tuple[tuple[float, ...], tuple[float, ...]]] = []
    if len(zpk.poles) == 1 and not zpk.zeros:
        d = den[1]
        for r in np.roots([b, -d, g]):
            if abs(r.imag) <= 1e-9 * abs(r):
                kk = float(r.real)
                sols.append(((kk,), (d - b * kk,)))
    elif len(zpk.poles) == 2 and len(zpk.zeros) == 1:
        d1, d0 = den[1], den[2]
        k1 = Polynomial([0.0, 1.0])
        N = k1 * (g - k1 * d1)
        M = gz - b * k1**2
        poly = b * k1**2 * M**2 + gz * M**2 + b * k1 * N * (d1 * M - b * N) - d0 * k1 * M**2
        for r in poly.roots():
            if abs(r.imag) > 1e-7 * max(abs(r), 1.0) or abs(r) < 1e-12:
                continue
            a = float(r.real)
            k2 = a * (g - a * d1) / (gz - b * a**2)
            sols.append(((a, k2), (d1 - b * k2, gz / a)))
    else:
        raise ValueError(f"not an LQG regulator of an integrator chain: {zpk}")
    out = []
    for k, L in sols:
        q, w = weights_from_gains(k, L, b)
        out.append(GainSolution(k, L, q, w))
    return sorted(out, key=lambda s: s.k[0])


@dataclass(frozen=True)
class Recovery:
    """The printed compensator of one channel, inverted on the inverted-gain plant and re-derived.

    Attributes
    ----------
    channel : str
    b : float
        Design gain (the inverted one: ``m``, ``I/l``).
    solutions : tuple of GainSolution
        All real inverse solutions.
    chosen : GainSolution
        The authors' design (see :func:`recover_lqg`).
    design : LqgDesign
        ``control.lqr``/``control.lqe`` re-run with the chosen weights.
    errors : dict
        :func:`compensator_errors` of the re-derived compensator against the printed one.
    """

    channel: str
    b: float
    solutions: tuple[GainSolution, ...]
    chosen: GainSolution
    design: LqgDesign
    errors: dict[str, float]


@cache
def recover_lqg(channel: str, b: float) -> Recovery:
    """Recover the weights behind the printed compensator of ``channel`` for the design gain ``b``.

    The printed coefficients are solved for ``(k, L)`` (:func:`gains_from_compensator`), the
    weights back-solved (:func:`weights_from_gains`), and ``control.lqr``/``control.lqe`` re-run
    with them to re-derive the compensator. On the inverted gains each channel has two admissible
    solutions, which differ by swapping the regulator and the estimator poles (the closed-loop
    poles are the same). The one chosen has the regulator faster than the estimator, the same
    convention in all channels; it is the one in which φ and ψ share one Kalman filter and every
    channel has ``Q/R ≈ 1000`` (1053, 1059, 1002), which is how a designer would have set them.

    Parameters
    ----------
    channel : str
        ``zdot``, ``phi``, ``theta`` or ``psi`` (``z`` is the ``zdot`` design).
    b : float
        Design gain.

    Returns
    -------
    Recovery

    Raises
    ------
    TricopterError
        If no admissible solution has the regulator faster than the estimator.
    """
    printed = PRINTED_COMPENSATORS[channel]
    order = 1 if len(printed.poles) == 1 else 2
    sols = gains_from_compensator(printed, b)
    picks = [s for s in sols if s.admissible and s.regulator_faster(b)]
    if not picks:
        raise TricopterError(f"no admissible LQG design reproduces the {channel} compensator with b = {b:g}")
    chosen = picks[0]
    design = lqg_design(b, order, chosen.q, chosen.w)
    return Recovery(channel, b, tuple(sols), chosen, design, compensator_errors(design.zpk, printed))


def physical_inverse(channel: str, b: float) -> list[GainSolution]:
    """All ``(k, L)`` that reproduce the printed ``channel`` compensator on the physical gain ``b``.

    For φ, θ and ψ on ``l/I`` every solution has a negative weight (``admissible`` is False for
    all), so no positive-semidefinite diagonal LQG made them; the Z compensator on ``1/m`` does
    have admissible solutions, but each puts a closed-loop pole at ``−0.071`` (55 s settling).

    Parameters
    ----------
    channel : str
        A key of :data:`PRINTED_COMPENSATORS`.
    b : float
        Physical plant gain.

    Returns
    -------
    list of GainSolution
    """
    return gains_from_compensator(PRINTED_COMPENSATORS[channel], b)


def _closed_form_gains(q: Sequence[float], w: Sequence[float], b: float) -> tuple[np.ndarray, np.ndarray]:
    if len(q) == 1:
        return np.array([[math.sqrt(q[0])]]), np.array([[math.sqrt(w[0])]])
    k1 = math.sqrt(q[0])
    k2 = math.sqrt(q[1] + 2.0 * k1 / b)
    l2 = math.sqrt(w[1])
    l1 = math.sqrt(w[0] + 2.0 * l2)
    return np.array([[k1, k2]]), np.array([[l1], [l2]])


def _analytic_zpk(k: np.ndarray, L: np.ndarray, b: float) -> ZpkForm:
    """Zpk of :func:`lqg_compensator` from its closed-form coefficients (fast path of the fit)."""
    if k.size == 1:
        return ZpkForm(float(k[0] * L[0]), (), (complex(-(b * k[0] + L[0])),))
    (k1, k2), (l1, l2) = k, L
    gain = float(k1 * l1 + k2 * l2)
    d1, d0 = l1 + b * k2, b * k1 + l2 + b * k2 * l1
    disc = d1 * d1 / 4.0 - d0
    if disc < 0.0:
        poles = _pair(-d1 / 2.0, math.sqrt(-disc))
    else:
        poles = tuple(
            sorted((complex(-d1 / 2.0 - math.sqrt(disc)), complex(-d1 / 2.0 + math.sqrt(disc))), key=lambda z: z.real)
        )
    return ZpkForm(gain, (complex(-k1 * l2 / gain),), poles)


@cache
def best_psd_fit(channel: str, b: float) -> tuple[LqgDesign, dict[str, float]]:
    """The positive-semidefinite diagonal LQG on ``b`` closest to the printed compensator.

    Minimizes the largest relative error of gain, zero and pole parts (:func:`compensator_errors`)
    over weights ``p²`` (so they stay ≥ 0): least squares started from each exact inverse solution
    with its negative weight clipped, then a Nelder-Mead polish of the maximum.

    Parameters
    ----------
    channel : str
        A key of :data:`PRINTED_COMPENSATORS`.
    b : float
        Plant gain.

    Returns
    -------
    tuple
        The fitted :class:`LqgDesign` (re-run through ``control.lqr``/``control.lqe``) and its
        :func:`compensator_errors`.
    """
    printed = PRINTED_COMPENSATORS[channel]
    order = 1 if len(printed.poles) == 1 else 2

    def split(p):
        sq = np.square(p)
        return sq[:order], sq[order:]

    def residual(p):
        q, w = split(p)
        k, L = _closed_form_gains(q, w, b)
        z = _analytic_zpk(k.ravel(), L.ravel(), b)
        if len(z.poles) != len(printed.poles) or len(z.zeros) != len(printed.zeros):
            return np.full(4, 1e3)
        err = compensator_errors(z, printed)
        return np.array([err["gain_pct"], err["zeros_pct"], err["poles_re_pct"], err["poles_im_pct"]])

    def worst(p):
        return float(np.max(np.abs(residual(p))))

    best: np.ndarray | None = None
    for s in gains_from_compensator(printed, b):
        if not s.stabilizing:
            continue
        p0 = np.sqrt(np.clip([*s.q, *s.w], 1e-6, None))
        p1 = least_squares(residual, p0, x_scale="jac").x
        p2 = minimize(worst, p1, method="Nelder-Mead", options={"xatol": 1e-10, "fatol": 1e-10, "maxiter": 4000}).x
        p_best = p2 if worst(p2) < worst(p1) else p1
        if best is None or worst(p_best) < worst(best):
            best = p_best
    if best is None:
        raise TricopterError(f"no stabilizing inverse solution to start the {channel} fit from")
    q, w = split(best)
    design = lqg_design(b, order, q, w)
    return design, compensator_errors(design.zpk, printed)
