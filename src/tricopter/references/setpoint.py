"""Set points with timed steps, optionally smoothed by a critically damped prefilter.

The reference vector has the layout ``[eta_d (4), eta_d_dot (4), eta_d_ddot (4)]`` with
``eta = [roll (rad), pitch (rad), yaw (rad), altitude (m)]`` (the paper's ``eta_2``).

With ``smoothing_s = T > 0`` each step of size ``A`` at ``t0`` becomes the response of
``1/(T s + 1)^2``: ``A (1 - (1 + tau) e^{-tau})`` with ``tau = (t - t0)/T``, whose first and second
derivatives are given in closed form, so controllers that use ``eta_d_dot`` and ``eta_d_ddot``
(Jin & Xian eq. 16) see consistent values. With ``T = 0`` steps are instantaneous and the
derivatives are zero. Yaw set points are not wrapped: a step from 170° to −170° turns the long
way round (320°); give the turn as steps that go the short way.

The per-sample math is compiled once (:func:`reference_into`, on a :data:`REFERENCE` record);
:class:`SetpointSchedule` builds the record and evaluates it for Python callers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba as nb
import numpy as np

from ..params import new_record

__all__ = [
    "MAX_STEPS",
    "N_ETA",
    "REFERENCE",
    "REF_ACC",
    "REF_NAMES",
    "REF_POS",
    "REF_RATE",
    "REF_SIZE",
    "ReferenceStep",
    "SetpointSchedule",
    "reference_into",
]

N_ETA = 4
REF_POS = slice(0, N_ETA)
REF_RATE = slice(N_ETA, 2 * N_ETA)
REF_ACC = slice(2 * N_ETA, 3 * N_ETA)
REF_SIZE = 3 * N_ETA
MAX_STEPS = 64
"""Steps a schedule may hold."""
REFERENCE = np.dtype(
    [
        ("smoothing_s", "f8"),  # prefilter time constant T (0: raw steps)
        ("initial", "f8", (N_ETA,)),  # set point from t = 0
        ("n_steps", "i8"),
        ("step_time_s", "f8", (MAX_STEPS,)),  # in time order
        ("step_change", "f8", (MAX_STEPS, N_ETA)),  # the jump of eta at each step
    ],
    align=True,
)
REF_NAMES: tuple[str, ...] = (
    "ref_roll_rad",
    "ref_pitch_rad",
    "ref_yaw_rad",
    "ref_alt_m",
    "ref_roll_rate_radps",
    "ref_pitch_rate_radps",
    "ref_yaw_rate_radps",
    "ref_alt_rate_mps",
    "ref_roll_acc_radps2",
    "ref_pitch_acc_radps2",
    "ref_yaw_acc_radps2",
    "ref_alt_acc_mps2",
)


@dataclass(frozen=True)
class ReferenceStep:
    """At ``time_s`` the set point of the channels that are not NaN in ``eta`` jumps to them."""

    time_s: float
    eta: tuple[float, float, float, float]


class SetpointSchedule:
    """Piecewise-constant set point ``eta = [roll, pitch, yaw, altitude]`` with steps.

    Parameters
    ----------
    initial : array_like, shape (4,)
        Set point from t = 0.
    steps : list of ReferenceStep
        Changes, in any order; NaN entries keep the channel's previous value.
    smoothing_s : float
        Time constant of the critically damped prefilter (0: raw steps).
    """

    def __init__(self, initial, steps: list[ReferenceStep] = (), smoothing_s: float = 0.0):
        self.initial = np.asarray(initial, dtype=float)
        if self.initial.shape != (N_ETA,):
            raise ValueError(
                f"initial set point must have {N_ETA} entries [roll, pitch, yaw, altitude], got {initial!r}"
            )
        if not smoothing_s >= 0.0:
            raise ValueError(f"smoothing_s must be >= 0, got {smoothing_s!r}")
        self.smoothing_s = float(smoothing_s)
        level = self.initial.copy()
        self._jumps: list[tuple[float, np.ndarray]] = []
        for step in sorted(steps, key=lambda s: s.time_s):
            if len(step.eta) != N_ETA:
                raise ValueError(f"a reference step needs {N_ETA} entries (NaN to keep a channel), got {step.eta!r}")
            new = np.where(np.isnan(step.eta), level, step.eta)
            self._jumps.append((float(step.time_s), new - level))
            level = new

    @property
    def jumps(self) -> list[tuple[float, np.ndarray]]:
        """The steps as ``(time_s, change of eta)``, in time order."""
        return [(t, j.copy()) for t, j in self._jumps]

    @property
    def record(self) -> np.record:
        """The schedule as compiled code reads it (:data:`REFERENCE`)."""
        if len(self._jumps) > MAX_STEPS:
            raise ValueError(f"a schedule holds at most {MAX_STEPS} steps, got {len(self._jumps)}")
        rec = new_record(REFERENCE)
        rec.smoothing_s = self.smoothing_s
        rec.initial[:] = self.initial
        rec.n_steps = len(self._jumps)
        for k, (t0, jump) in enumerate(self._jumps):
            rec.step_time_s[k] = t0
            rec.step_change[k] = jump
        return rec

    def __call__(self, t_s: float) -> np.ndarray:
        """Reference vector ``[eta_d, eta_d_dot, eta_d_ddot]`` at ``t_s``, shape ``(REF_SIZE,)``."""
        out = np.zeros(REF_SIZE)
        reference_into(float(t_s), self.record, out)
        return out


@nb.njit(cache=True, error_model="numpy")
def reference_into(t_s, rp, out):
    """The reference vector ``[eta_d, eta_d_dot, eta_d_ddot]`` at ``t_s`` into ``out`` (REF layout).

    Each step of size ``A`` at ``t0`` adds ``A (1 - (1 + tau) e^-tau)``, ``tau = (t - t0)/T``, and
    its first and second derivatives (or the raw jump when ``T = 0``).

    Parameters
    ----------
    t_s : float
    rp : numpy.record
        :data:`REFERENCE`.
    out : numpy.ndarray, shape (REF_SIZE,)
    """
    for i in range(REF_SIZE):
        out[i] = 0.0
    for i in range(N_ETA):
        out[i] = rp.initial[i]
    T = rp.smoothing_s
    for k in range(rp.n_steps):
        t0 = rp.step_time_s[k]
        if t_s < t0:
            break
        jump = rp.step_change[k]
        if T <= 0.0:
            for i in range(N_ETA):
                out[i] += jump[i]
            continue
        tau = (t_s - t0) / T
        e = math.exp(-tau)
        c_pos = 1.0 - (1.0 + tau) * e
        c_rate = tau * e / T
        c_acc = (1.0 - tau) * e / (T * T)
        for i in range(N_ETA):
            out[i] += jump[i] * c_pos
            out[N_ETA + i] += jump[i] * c_rate
            out[2 * N_ETA + i] += jump[i] * c_acc
