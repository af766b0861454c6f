"""Classical margins of a SISO loop, continuous or discrete (:func:`loop_margins`), for every kind's
design report: the loop is ``L`` with negative feedback ``u = -L u``, broken at the plant input."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.optimize

from .._lazy import lazy_import

control = lazy_import("control")  # python-control: loaded when first used

__all__ = ["LoopMargins", "loop_margins"]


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
