"""LQG on the integrator chains ``b/s`` and ``b/s²`` (notes §4), its closed loops and the redesign.

:func:`lqg_design` is ``control.lqr`` plus ``control.lqe`` on :func:`integrator_plant`, its
regulator :func:`lqg_compensator`; :func:`one_dof_loop` and :func:`state_reference_loop` close
the loop with the compensator in the error path or with a 2-DOF state reference.
:func:`redesign_lqg` is a correct 2 s design on the physical plants.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cache

import control
import numpy as np

from ...control.loop_metrics import loop_metrics
from .compensators import ZpkForm

__all__ = [
    "LqgDesign",
    "integrator_plant",
    "lqg_compensator",
    "lqg_design",
    "one_dof_loop",
    "redesign_lqg",
    "state_reference_loop",
]


def integrator_plant(b: float, order: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(A, B, C)`` of ``b/s`` (``x = [rate]``) or ``b/s²`` (``x = [angle, rate]``, ``B = [0, b]``).

    Parameters
    ----------
    b : float
        Plant gain.
    order : int
        1 or 2.

    Returns
    -------
    tuple of numpy.ndarray
        ``A`` (order, order), ``B`` (order, 1), ``C`` (1, order).
    """
    if order not in (1, 2):
        raise ValueError(f"order must be 1 or 2, got {order}")
    A = np.diag(np.ones(order - 1), 1)
    B = np.zeros((order, 1))
    B[-1, 0] = b
    C = np.zeros((1, order))
    C[0, 0] = 1.0
    return A, B, C


def lqg_compensator(A: np.ndarray, B: np.ndarray, C: np.ndarray, k: np.ndarray, L: np.ndarray) -> control.StateSpace:
    """Steady-state LQG regulator ``K(s) = k (sI − A + Bk + LC)⁻¹ L`` (``u = −K(s) y``).

    For ``b/s²`` this is ``[(k1 l1 + k2 l2) s + k1 l2] / [s² + (l1 + b k2) s + (b k1 + l2 + b k2 l1)]``;
    for ``b/s`` it is ``k L / (s + b k + L)`` (notes §4).

    Parameters
    ----------
    A, B, C : numpy.ndarray
        Plant.
    k : numpy.ndarray, shape (1, n)
        LQR gain.
    L : numpy.ndarray, shape (n, 1)
        Kalman gain.

    Returns
    -------
    control.StateSpace
    """
    k = np.atleast_2d(k)
    L = np.reshape(L, (-1, 1))
    return control.StateSpace(A - B @ k - L @ C, L, k, np.zeros((1, 1)))


@dataclass(frozen=True)
class LqgDesign:
    """An LQG design on ``b/s`` or ``b/s²`` (``R = V = 1``, so the weights are ``Q/R`` and ``W/V``).

    Attributes
    ----------
    b : float
        Plant gain the design was made for.
    order : int
        1 or 2.
    q : tuple of float
        Diagonal of ``Q/R``.
    w : tuple of float
        Diagonal of ``W/V`` (process noise intensity through ``G``).
    noise_input : bool
        ``G = B`` (noise at the plant input) instead of ``G = I``.
    k : numpy.ndarray, shape (1, order)
        LQR gain from ``control.lqr``.
    L : numpy.ndarray, shape (order, 1)
        Kalman gain from ``control.lqe``.
    """

    b: float
    order: int
    q: tuple[float, ...]
    w: tuple[float, ...]
    noise_input: bool
    k: np.ndarray = field(repr=False)
    L: np.ndarray = field(repr=False)

    @property
    def plant(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(A, B, C)`` of the design plant."""
        return integrator_plant(self.b, self.order)

    @property
    def compensator(self) -> control.StateSpace:
        """``K(s)`` of :func:`lqg_compensator`."""
        A, B, C = self.plant
        return lqg_compensator(A, B, C, self.k, self.L)

    @property
    def zpk(self) -> ZpkForm:
        """``K(s)`` in zpk form."""
        return ZpkForm.from_lti(self.compensator)


def lqg_design(b: float, order: int, q: Sequence[float], w: Sequence[float], noise_input: bool = False) -> LqgDesign:
    """LQR (``control.lqr``) plus Kalman filter (``control.lqe``) on ``b/s`` or ``b/s²``.

    Parameters
    ----------
    b : float
        Plant gain.
    order : int
        1 or 2.
    q : sequence of float
        Diagonal of ``Q`` (``R = 1``).
    w : sequence of float
        Diagonal of the process noise intensity ``W`` (``V = 1``); ``len(w) == order`` for
        ``G = I``, one value for ``G = B``.
    noise_input : bool
        Process noise at the plant input, ``G = B``.

    Returns
    -------
    LqgDesign
    """
    A, B, C = integrator_plant(b, order)
    k, _, _ = control.lqr(A, B, np.diag(np.asarray(q, dtype=float)), np.eye(1))
    G = B if noise_input else np.eye(order)
    L, _, _ = control.lqe(A, G, C, np.diag(np.asarray(w, dtype=float)), np.eye(1))
    return LqgDesign(
        float(b), order, tuple(map(float, q)), tuple(map(float, w)), noise_input, np.asarray(k), np.asarray(L)
    )


@cache
def _unit_redesign_settling_s(order: int, estimator_ratio: float) -> float:
    """2 % settling of the 2-DOF redesign at ``ωc = 1``, ``b = 1``; it scales as ``1/ωc``."""
    d = _redesign_at(1.0, order, 1.0, estimator_ratio)
    return loop_metrics(state_reference_loop(d), t_final_s=60.0).settling_s


def _redesign_at(b: float, order: int, wc: float, estimator_ratio: float) -> LqgDesign:
    we = estimator_ratio * wc
    if order == 1:  # regulator pole b k = wc; estimator pole L = b sqrt(w) = we
        return lqg_design(b, 1, [(wc / b) ** 2], [(we / b) ** 2], noise_input=True)
    # Q = diag(q, 0): k1 = sqrt(q), b k2 = sqrt(2 b k1) -> Butterworth at wc² = b k1;
    # G = B: l2 = b sqrt(w), l1 = sqrt(2 l2) -> Butterworth at we² = l2
    return lqg_design(b, 2, [(wc**2 / b) ** 2, 0.0], [(we**2 / b) ** 2], noise_input=True)


def redesign_lqg(b: float, order: int, settling_s: float = 2.0, estimator_ratio: float = 2.5) -> LqgDesign:
    """A correct LQG on the physical plant ``b/s^order`` for ``settling_s`` (2 %) settling.

    ``Q = diag(q, 0)`` (``q`` alone on ``b/s``) puts the regulator poles on a Butterworth pattern
    at ``ωc``; the Kalman filter takes its noise at the plant input (``G = B``), which puts the
    estimator poles on a Butterworth pattern at ``estimator_ratio·ωc``. The 2-DOF state reference
    loop (:func:`state_reference_loop`) is then ``ωc``-scaled, so ``ωc = ts(ωc = 1)/settling_s``.

    Parameters
    ----------
    b : float
        Physical plant gain.
    order : int
        1 or 2.
    settling_s : float
        Target 2 % settling time of the 2-DOF loop (s).
    estimator_ratio : float
        Estimator bandwidth over the regulator's.

    Returns
    -------
    LqgDesign
    """
    wc = _unit_redesign_settling_s(order, estimator_ratio) / settling_s
    return _redesign_at(b, order, wc, estimator_ratio)


def one_dof_loop(G: control.LTI, K: control.LTI) -> control.LTI:
    """Unity feedback ``T = G K / (1 + G K)`` (the compensator in the error path).

    Parameters
    ----------
    G : control.LTI
        Plant.
    K : control.LTI
        Compensator.

    Returns
    -------
    control.LTI
    """
    return control.feedback(control.series(K, G), 1)


def state_reference_loop(design: LqgDesign, b: float | None = None) -> control.StateSpace:
    """2-DOF loop ``u = −k (x̂ − [r, 0])`` with the observer fed the applied input.

    States ``[x, x̂]``; input ``r``; output ``y``. The estimation error is not excited by ``r``, so
    the step response is the regulator's alone.

    Parameters
    ----------
    design : LqgDesign
        Gains and the model of the observer.
    b : float, optional
        Gain of the true plant; the design's when omitted.

    Returns
    -------
    control.StateSpace
    """
    A, Bd, C = design.plant
    Bp = integrator_plant(design.b if b is None else b, design.order)[1]
    k, L = design.k, design.L
    n = A.shape[0]
    kr = k[:, :1]  # k · [r, 0]ᵀ
    Acl = np.block([[A, -Bp @ k], [L @ C, A - Bd @ k - L @ C]])
    Bcl = np.vstack([Bp @ kr, Bd @ kr])
    Ccl = np.hstack([C, np.zeros((1, n))])
    return control.StateSpace(Acl, Bcl, Ccl, np.zeros((1, 1)))
