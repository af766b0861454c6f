"""Minimum-snap polynomials through waypoints, timed to speed and acceleration limits.

A path through ``n + 1`` points is ``n`` segments of degree 7 per axis (Mellinger & Kumar, 2011).
Among all such piecewise polynomials that pass through the points, start from the given
velocity with zero acceleration and jerk, and end with the given velocity, zero acceleration
and jerk, the one of least integrated squared snap ``integral |p''''|^2 dt`` has an eighth
derivative of zero on every segment and, at the interior points, continuous derivatives up to
the sixth (the optimality conditions of the variational problem). Those conditions are exactly
``8 n`` linear equations for the ``8 n`` coefficients, so the minimiser is one linear solve per
axis (:func:`min_snap_coefficients`); the tests check it against a direct numerical minimisation
of the snap integral.

Each segment is written in its own normalised time ``u = tau / T`` in ``[0, 1]`` (well
conditioned for long and short segments alike): ``p(tau) = sum_k c_k u^k``, so that the ``d``-th
time derivative is the ``d``-th derivative in ``u`` divided by ``T^d``.

Timing (:func:`timed_min_snap`): the segments' durations start proportional to their lengths
(at least ``2 sqrt(length / a_max)`` each) and are then scaled together until the largest speed
and acceleration, sampled densely over every segment, meet ``max_speed`` and ``max_accel`` (one
of them exactly). Scaling all durations by ``k`` scales speeds by ``1/k`` and accelerations by
``1/k^2`` when both ends are at rest, so that case takes one step; with a moving end it is
iterated.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["DEGREE", "N_COEF", "evaluate", "lowest", "min_snap_coefficients", "peak_speed_accel", "timed_min_snap"]

DEGREE = 7
N_COEF = DEGREE + 1
_CONTINUOUS = 6  # derivatives continuous at an interior point
_SAMPLES = 64  # per segment, for the peak speed and acceleration


def _basis_row(u: float, d: int) -> np.ndarray:
    """The ``d``-th derivative in ``u`` of ``[1, u, ..., u^7]`` at ``u``."""
    row = np.zeros(N_COEF)
    for k in range(d, N_COEF):
        row[k] = math.perm(k, d) * u ** (k - d)
    return row


def min_snap_coefficients(
    points: np.ndarray, durations_s: np.ndarray, v_start: np.ndarray | None = None, v_end: np.ndarray | None = None
) -> np.ndarray:
    """The minimum-snap coefficients, shape ``(n, 3, 8)`` (segment, axis, power of ``u``).

    Parameters
    ----------
    points : array_like, shape (n + 1, 3)
        The points (m), passed in order.
    durations_s : array_like, shape (n,)
        Each segment's duration, > 0.
    v_start, v_end : array_like, shape (3,), optional
        The velocity (m/s) at the first and last point (default rest); the acceleration and jerk
        there are zero.
    """
    pts = np.asarray(points, dtype=float)
    T = np.asarray(durations_s, dtype=float)
    n = T.size
    if pts.shape != (n + 1, 3) or n < 1 or not np.all(T > 0.0):
        raise ValueError(f"need n + 1 points of 3 and n > 0 positive durations, got {pts.shape} and {T}")
    v0 = np.zeros(3) if v_start is None else np.asarray(v_start, dtype=float)
    v1 = np.zeros(3) if v_end is None else np.asarray(v_end, dtype=float)
    m = N_COEF * n
    A = np.zeros((m, m))
    B = np.zeros((m, 3))
    r = 0
    for i in range(n):  # each segment passes through its two points
        A[r, N_COEF * i : N_COEF * (i + 1)] = _basis_row(0.0, 0)
        B[r] = pts[i]
        A[r + 1, N_COEF * i : N_COEF * (i + 1)] = _basis_row(1.0, 0)
        B[r + 1] = pts[i + 1]
        r += 2
    for d in (1, 2, 3):  # the ends: velocity given, acceleration and jerk zero
        A[r, :N_COEF] = _basis_row(0.0, d) / T[0] ** d
        B[r] = v0 if d == 1 else 0.0
        A[r + 1, m - N_COEF :] = _basis_row(1.0, d) / T[-1] ** d
        B[r + 1] = v1 if d == 1 else 0.0
        r += 2
    for i in range(n - 1):  # continuity at the interior points (time derivatives, not in u)
        for d in range(1, _CONTINUOUS + 1):
            A[r, N_COEF * i : N_COEF * (i + 1)] = _basis_row(1.0, d) / T[i] ** d
            A[r, N_COEF * (i + 1) : N_COEF * (i + 2)] = -_basis_row(0.0, d) / T[i + 1] ** d
            r += 1
    coef = np.linalg.solve(A, B)  # (8 n, 3)
    return coef.reshape(n, N_COEF, 3).transpose(0, 2, 1).copy()


def evaluate(coef: np.ndarray, durations_s: np.ndarray, t_s: np.ndarray, d: int = 0) -> np.ndarray:
    """The ``d``-th time derivative at times ``t_s`` from the first point (clamped to the path's
    span), shape ``(len(t_s), 3)``; for tests and plots (the loop's is compiled in
    :mod:`tricopter.references.trajectory`)."""
    T = np.asarray(durations_s, dtype=float)
    knots = np.concatenate([[0.0], np.cumsum(T)])
    t = np.clip(np.atleast_1d(np.asarray(t_s, dtype=float)), 0.0, knots[-1])
    i = np.clip(np.searchsorted(knots, t, side="right") - 1, 0, T.size - 1)
    u = (t - knots[i]) / T[i]
    out = np.zeros((t.size, 3))
    for k in range(d, N_COEF):
        out += (math.perm(k, d) * u ** (k - d) / T[i] ** d)[:, None] * coef[i, :, k]
    return out


def peak_speed_accel(coef: np.ndarray, durations_s: np.ndarray) -> tuple[float, float]:
    """The largest speed (m/s) and acceleration (m/s^2), sampled densely over every segment."""
    T = np.asarray(durations_s, dtype=float)
    u = np.linspace(0.0, 1.0, _SAMPLES + 1)
    v_max = a_max = 0.0
    for i in range(T.size):
        t = np.sum(T[:i]) + u * T[i]
        v = evaluate(coef[i : i + 1], T[i : i + 1], t - np.sum(T[:i]), 1)
        a = evaluate(coef[i : i + 1], T[i : i + 1], t - np.sum(T[:i]), 2)
        v_max = max(v_max, float(np.max(np.linalg.norm(v, axis=1))))
        a_max = max(a_max, float(np.max(np.linalg.norm(a, axis=1))))
    return v_max, a_max


def lowest(coef: np.ndarray, durations_s: np.ndarray, axis: int = 2) -> tuple[float, float]:
    """The least value of coordinate ``axis`` over the whole path and the time (s, from its first
    point) where it is reached: exactly, from the real roots in ``[0, 1]`` of each segment's
    derivative (a minimum-snap path between two points can dip below both)."""
    T = np.asarray(durations_s, dtype=float)
    t0 = np.concatenate([[0.0], np.cumsum(T)])
    best, when = math.inf, 0.0
    for i in range(T.size):
        c = coef[i, axis]
        candidates = [0.0, 1.0]
        d = np.polynomial.polynomial.polyder(c)
        if np.any(np.abs(d) > 1e-12 * max(1.0, float(np.max(np.abs(c))))):
            roots = np.polynomial.polynomial.polyroots(np.trim_zeros(d, "b"))
            candidates += [float(r.real) for r in roots if abs(r.imag) < 1e-9 and 0.0 < r.real < 1.0]
        for u in candidates:
            value = float(np.polynomial.polynomial.polyval(u, c))
            if value < best:
                best, when = value, float(t0[i] + u * T[i])
    return best, when


def timed_min_snap(
    points: np.ndarray,
    max_speed_mps: float,
    max_accel_mps2: float,
    v_end: np.ndarray | None = None,
    iterations: int = 30,
) -> tuple[np.ndarray, np.ndarray]:
    """A minimum-snap path from rest through ``points`` whose peak speed and acceleration meet
    the limits (see the module docstring).

    Returns
    -------
    coef : numpy.ndarray, shape (n, 3, 8)
    durations_s : numpy.ndarray, shape (n,)

    Raises
    ------
    ValueError
        Two consecutive points that coincide, or an end speed at or above ``max_speed_mps``.
    """
    pts = np.asarray(points, dtype=float)
    lengths = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    if np.any(lengths <= 1e-9):
        i = int(np.argmin(lengths))
        raise ValueError(f"points {i} and {i + 1} coincide ({pts[i].tolist()})")
    if v_end is not None and np.linalg.norm(v_end) >= max_speed_mps:
        raise ValueError(f"the end speed {np.linalg.norm(v_end):g} m/s must be below max_speed {max_speed_mps:g}")
    T = np.maximum(lengths / max_speed_mps, 2.0 * np.sqrt(lengths / max_accel_mps2))
    for _ in range(iterations):
        coef = min_snap_coefficients(pts, T, None, v_end)
        v, a = peak_speed_accel(coef, T)
        k = max(v / max_speed_mps, math.sqrt(a / max_accel_mps2))
        if abs(k - 1.0) < 1e-4 and k <= 1.0 + 1e-9:
            break
        T = T * (k if k > 1.0 else 0.5 * (1.0 + k)) * (1.0 + 1e-6)
    else:
        coef = min_snap_coefficients(pts, T, None, v_end)
    return coef, T
