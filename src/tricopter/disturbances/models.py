"""Disturbance models. Each produces an external input ``ext`` (layout ``EXT_*`` of
:mod:`tricopter.state`: force in B, torque in B, wind velocity in W) held over one plant step.

Objects here are the only stateful part of the disturbance path (gust and turbulence filters);
each takes its randomness from the Generator handed to :meth:`Disturbance.reset` and must be
sampled at increasing times spaced by the ``dt_s`` given there.

Types (``type`` in a scenario's ``[[disturbances]]``):

* ``wrench_window``: constant body torque and force between ``start_s`` and ``end_s`` with linear
  ramps of ``ramp_s``, optionally with multiplicative first-order gusts (``gust_fraction`` of the
  mean, bandwidth ``gust_bandwidth_hz``) — the fan of the Jin & Xian experiment (spec §7);
* ``push``: a half-sine torque pulse of peak ``torque_B_Nm`` from ``start_s`` to ``end_s``;
* ``wind_steady``: a constant air velocity in W with ramps, acting through the body drag;
* ``wind_gust``: a 1 − cos discrete gust of peak air velocity ``velocity_W_mps`` over the window;
* ``wind_dryden``: a mean air velocity plus Dryden turbulence (MIL-F-8785C forms, axes along W).
"""

from __future__ import annotations

import math
from typing import Protocol

import numpy as np
from scipy.linalg import expm, solve_discrete_lyapunov

from ..state import EXT_FORCE_B, EXT_SIZE, EXT_TORQUE_B, EXT_WIND_W

__all__ = [
    "Disturbance",
    "DisturbanceSet",
    "DrydenWind",
    "GustWind",
    "Push",
    "SteadyWind",
    "WrenchWindow",
    "window_envelope",
]


class Disturbance(Protocol):
    """What the simulator needs of a disturbance."""

    start_s: float
    end_s: float

    def reset(self, rng: np.random.Generator, dt_s: float) -> None:
        """Start over with randomness from ``rng``, to be sampled every ``dt_s``."""

    def sample(self, t_s: float) -> np.ndarray:
        """External input at time ``t_s``, shape ``(EXT_SIZE,)``."""


def window_envelope(t_s: float, start_s: float, end_s: float, ramp_s: float) -> float:
    """Trapezoid: 0 outside ``[start, end]``, 1 inside, linear ramps of ``ramp_s`` at both ends."""
    if t_s <= start_s or t_s >= end_s:
        return 0.0
    if ramp_s <= 0.0:
        return 1.0
    return min(1.0, (t_s - start_s) / ramp_s, (end_s - t_s) / ramp_s)


def _first_order_noise_coefficients(bandwidth_hz: float, dt_s: float) -> tuple[float, float]:
    a = math.exp(-2.0 * math.pi * bandwidth_hz * dt_s)
    return a, math.sqrt(1.0 - a * a)


class WrenchWindow:
    """Body torque and force over a window with ramps, optionally with first-order gusts.

    Parameters
    ----------
    torque_B_Nm, force_B_N : array_like, shape (3,)
        Mean torque and force, in B.
    start_s, end_s : float
    ramp_s : float
        Duration of the linear ramps in and out.
    gust_fraction : float
        Standard deviation of the multiplicative gust, as a fraction of the mean (per component).
    gust_bandwidth_hz : float
        Corner frequency of the first-order gust filter.
    """

    def __init__(self, torque_B_Nm, force_B_N, start_s, end_s, ramp_s=0.0, gust_fraction=0.0, gust_bandwidth_hz=1.0):
        self.mean = np.zeros(EXT_SIZE)
        self.mean[EXT_TORQUE_B] = torque_B_Nm
        self.mean[EXT_FORCE_B] = force_B_N
        self.start_s, self.end_s, self.ramp_s = float(start_s), float(end_s), float(ramp_s)
        self.gust_fraction = float(gust_fraction)
        self.gust_bandwidth_hz = float(gust_bandwidth_hz)
        self._gust = np.zeros(EXT_SIZE)

    def reset(self, rng: np.random.Generator, dt_s: float) -> None:
        self._rng = rng
        self._a, self._b = _first_order_noise_coefficients(self.gust_bandwidth_hz, dt_s)
        self._gust = rng.standard_normal(EXT_SIZE) if self.gust_fraction > 0.0 else np.zeros(EXT_SIZE)

    def sample(self, t_s: float) -> np.ndarray:
        env = window_envelope(t_s, self.start_s, self.end_s, self.ramp_s)
        if env == 0.0:
            return np.zeros(EXT_SIZE)
        if self.gust_fraction > 0.0:
            self._gust = self._a * self._gust + self._b * self._rng.standard_normal(EXT_SIZE)
            return env * self.mean * (1.0 + self.gust_fraction * self._gust)
        return env * self.mean


class Push:
    """Half-sine body torque pulse: ``torque_B_Nm * sin(pi (t - start) / (end - start))``."""

    def __init__(self, torque_B_Nm, start_s, end_s):
        self.peak = np.zeros(EXT_SIZE)
        self.peak[EXT_TORQUE_B] = torque_B_Nm
        self.start_s, self.end_s = float(start_s), float(end_s)

    def reset(self, rng: np.random.Generator, dt_s: float) -> None:
        """Deterministic: nothing to draw."""

    def sample(self, t_s: float) -> np.ndarray:
        if t_s <= self.start_s or t_s >= self.end_s:
            return np.zeros(EXT_SIZE)
        return self.peak * math.sin(math.pi * (t_s - self.start_s) / (self.end_s - self.start_s))


class SteadyWind:
    """Constant air velocity in W over a window with linear ramps."""

    def __init__(self, velocity_W_mps, start_s, end_s, ramp_s=0.0):
        self.velocity = np.zeros(EXT_SIZE)
        self.velocity[EXT_WIND_W] = velocity_W_mps
        self.start_s, self.end_s, self.ramp_s = float(start_s), float(end_s), float(ramp_s)

    def reset(self, rng: np.random.Generator, dt_s: float) -> None:
        """Deterministic: nothing to draw."""

    def sample(self, t_s: float) -> np.ndarray:
        return window_envelope(t_s, self.start_s, self.end_s, self.ramp_s) * self.velocity


class GustWind:
    """Discrete 1 − cos gust: ``v = V/2 (1 - cos(2 pi (t - start) / (end - start)))`` on the window."""

    def __init__(self, velocity_W_mps, start_s, end_s):
        self.peak = np.zeros(EXT_SIZE)
        self.peak[EXT_WIND_W] = velocity_W_mps
        self.start_s, self.end_s = float(start_s), float(end_s)

    def reset(self, rng: np.random.Generator, dt_s: float) -> None:
        """Deterministic: nothing to draw."""

    def sample(self, t_s: float) -> np.ndarray:
        if t_s <= self.start_s or t_s >= self.end_s:
            return np.zeros(EXT_SIZE)
        phase = 2.0 * math.pi * (t_s - self.start_s) / (self.end_s - self.start_s)
        return 0.5 * (1.0 - math.cos(phase)) * self.peak


def _dryden_filters(sigma, length, airspeed):
    """Continuous state-space ``(A, B, C)`` of the MIL-F-8785C Dryden forms for u, v, w."""
    blocks = []
    for axis in range(3):
        s, L = sigma[axis], length[axis]
        T = L / airspeed
        if axis == 0:
            # H_u = s sqrt(2L/(pi V)) / (1 + T s)
            A = np.array([[-1.0 / T]])
            B = np.array([[1.0]])
            C = np.array([[s * math.sqrt(2.0 * L / (math.pi * airspeed)) / T]])
        else:
            # H_v = s sqrt(L/(pi V)) (1 + sqrt(3) T s) / (1 + T s)^2, in controllable form
            k = s * math.sqrt(L / (math.pi * airspeed)) / (T * T)
            A = np.array([[0.0, 1.0], [-1.0 / (T * T), -2.0 / T]])
            B = np.array([[0.0], [1.0]])
            C = np.array([[k, k * math.sqrt(3.0) * T]])
        blocks.append((A, B, C))
    return blocks


class DrydenWind:
    """Mean air velocity plus Dryden turbulence along the W axes.

    The turbulence filters are driven by white noise of two-sided intensity ``pi`` (so that the
    MIL-F-8785C one-sided spectra ``Phi(omega)`` integrate to ``sigma^2``) and discretised exactly
    (Van Loan) at the plant step.

    Parameters
    ----------
    mean_W_mps : array_like, shape (3,)
    sigma_mps : array_like, shape (3,)
        Turbulence intensities along W x, y, z.
    length_scale_m : array_like, shape (3,)
    airspeed_mps : float
        Speed that sets the turbulence time scales ``L / V`` (> 0).
    start_s, end_s, ramp_s : float
    """

    def __init__(self, mean_W_mps, sigma_mps, length_scale_m, airspeed_mps, start_s, end_s, ramp_s=0.0):
        self.mean = np.asarray(mean_W_mps, dtype=float)
        self.sigma = np.asarray(sigma_mps, dtype=float)
        self.length = np.asarray(length_scale_m, dtype=float)
        self.airspeed = float(airspeed_mps)
        self.start_s, self.end_s, self.ramp_s = float(start_s), float(end_s), float(ramp_s)

    def reset(self, rng: np.random.Generator, dt_s: float) -> None:
        self._rng = rng
        self._filters = []
        for A, B, C in _dryden_filters(self.sigma, self.length, self.airspeed):
            n = A.shape[0]
            # Van Loan: exact discretisation of dx = A x dt + B dW with intensity pi
            M = np.zeros((2 * n, 2 * n))
            M[:n, :n] = -A
            M[:n, n:] = math.pi * (B @ B.T)
            M[n:, n:] = A.T
            E = expm(M * dt_s)
            Ad = E[n:, n:].T
            Qd = Ad @ E[:n, n:]
            Qd = 0.5 * (Qd + Qd.T)
            # stationary covariance for the initial state: P = Ad P Ad^T + Qd
            P = solve_discrete_lyapunov(Ad, Qd)
            Ld = np.linalg.cholesky(Qd + 1e-300 * np.eye(n))
            Lp = np.linalg.cholesky(P + 1e-300 * np.eye(n))
            self._filters.append([Ad, Ld, C, Lp @ rng.standard_normal(n)])

    def turbulence(self) -> np.ndarray:
        """Current turbulence velocity along W x, y, z (m/s), without advancing."""
        return np.array([(C @ x)[0] for _, _, C, x in self._filters])

    def sample(self, t_s: float) -> np.ndarray:
        env = window_envelope(t_s, self.start_s, self.end_s, self.ramp_s)
        out = np.zeros(EXT_SIZE)
        if env == 0.0:
            return out
        for f in self._filters:
            Ad, Ld, _, x = f
            f[3] = Ad @ x + Ld @ self._rng.standard_normal(x.size)
        out[EXT_WIND_W] = env * (self.mean + self.turbulence())
        return out


class DisturbanceSet:
    """The sum of several disturbances, each with its own random stream."""

    def __init__(self, members: list[Disturbance]):
        self.members = list(members)

    def reset(self, rng: np.random.Generator, dt_s: float) -> None:
        """Spawn one independent stream per member from ``rng``."""
        for member, child in zip(self.members, rng.spawn(len(self.members)), strict=True):
            member.reset(child, dt_s)

    def sample(self, t_s: float) -> np.ndarray:
        """Sum of the members' external inputs at ``t_s``."""
        out = np.zeros(EXT_SIZE)
        for member in self.members:
            out += member.sample(t_s)
        return out
