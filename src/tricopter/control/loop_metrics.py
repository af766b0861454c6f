"""Metrics of linear closed loops (python-control): stability from the poles, unit step and impulse.

Used by controller design (:mod:`~tricopter.control.pid_design`) and the Yang reproduction.

:func:`loop_metrics` classifies a loop (:class:`LoopStatus`) and measures its step response with
``control.step_info`` (2 % settling); :func:`step_and_impulse` gives both responses from one
simulation.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field
from typing import Any

import control
import numpy as np

__all__ = ["LoopMetrics", "LoopStatus", "loop_metrics", "step_and_impulse"]


class LoopStatus(enum.StrEnum):
    """Stability of a closed loop from its poles."""

    STABLE = "stable"
    UNDAMPED = "undamped"  # poles on the imaginary axis, none to the right
    UNSTABLE = "unstable"


@dataclass(frozen=True)
class LoopMetrics:
    """Step and impulse metrics of a closed loop (``None`` where it is not asymptotically stable).

    Attributes
    ----------
    status : LoopStatus
    rise_s : float or None
        10-90 % rise time (s).
    overshoot_pct : float or None
        Percent overshoot of the step response.
    settling_s : float or None
        2 % settling time (s).
    peak : float or None
        Peak of the unit step response.
    impulse_peak_abs : float or None
        Largest absolute value of the impulse response.
    poles : tuple of complex
        Closed-loop poles.
    """

    status: LoopStatus
    rise_s: float | None
    overshoot_pct: float | None
    settling_s: float | None
    peak: float | None
    impulse_peak_abs: float | None
    poles: tuple[complex, ...] = field(repr=False)

    @property
    def stable(self) -> bool:
        """Asymptotically stable (all poles in the open left half plane)."""
        return self.status is LoopStatus.STABLE

    def to_dict(self) -> dict[str, Any]:
        """The ``metrics.json`` form: ``stable``, ``status`` and the four step metrics (and impulse)."""
        return {
            "stable": self.stable,
            "status": self.status.value,
            "rise_s": self.rise_s,
            "overshoot_pct": self.overshoot_pct,
            "settling_s": self.settling_s,
            "peak": self.peak,
            "impulse_peak_abs": self.impulse_peak_abs,
        }


def _status(poles: np.ndarray) -> LoopStatus:
    tol = 1e-8 * max(1.0, float(np.abs(poles).max()) if poles.size else 1.0)
    re = poles.real
    if np.any(re > tol):
        return LoopStatus.UNSTABLE
    if np.any(re >= -tol):
        return LoopStatus.UNDAMPED
    return LoopStatus.STABLE


def _time_grid(poles: np.ndarray, t_final_s: float | None = None) -> np.ndarray:
    """Grid for the metrics: ten slowest time constants long, 1 ms apart (at most 40001 points).

    ``control.forced_response`` steps in Python, so the grid is kept to what the metrics need.
    """
    if t_final_s is None:
        sigma = float(np.min(-poles.real)) if poles.size else 1.0
        t_final_s = float(np.clip(10.0 / sigma, 5.0, 2000.0))
    n = int(np.clip(round(t_final_s / 1e-3), 2001, 40001))
    return np.linspace(0.0, t_final_s, n)


def loop_metrics(sys: control.LTI, t_final_s: float | None = None) -> LoopMetrics:
    """Classify a closed loop by its poles and measure its unit step (2 % settling) and impulse.

    Parameters
    ----------
    sys : control.LTI
        SISO closed loop from the reference to the output.
    t_final_s : float, optional
        Simulation length; ten times the slowest time constant when omitted.

    Returns
    -------
    LoopMetrics
    """
    poles = np.asarray(control.poles(sys))
    status = _status(poles)
    if status is not LoopStatus.STABLE:
        return LoopMetrics(status, None, None, None, None, None, tuple(poles))
    t = _time_grid(poles, t_final_s)
    step, impulse = step_and_impulse(sys, t)
    info = control.step_info(step, timepts=t, final_output=float(control.dcgain(sys)), SettlingTimeThreshold=0.02)
    return LoopMetrics(
        status,
        float(info["RiseTime"]),
        float(info["Overshoot"]),
        float(info["SettlingTime"]),
        float(info["Peak"]),
        float(np.max(np.abs(impulse))),
        tuple(poles),
    )


def step_and_impulse(sys: control.LTI, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit step and impulse responses of a strictly proper SISO system from one simulation.

    With ``D = 0`` the impulse response ``C e^{At} B`` is the step response of the output
    ``C A x + C B u``, so both come from one ``control.step_response`` of the system with the
    outputs ``[C; C A]`` and feedthrough ``[0; C B]``.

    Parameters
    ----------
    sys : control.LTI
        SISO, strictly proper.
    t : numpy.ndarray, shape (n,)
        Time grid (s), starting at 0.

    Returns
    -------
    tuple of numpy.ndarray
        Step and impulse responses, each shape ``(n,)``.
    """
    ss = control.ss(sys)
    if np.any(ss.D):
        raise ValueError("step_and_impulse needs a strictly proper system (D = 0)")
    aug = control.StateSpace(ss.A, ss.B, np.vstack([ss.C, ss.C @ ss.A]), np.vstack([ss.D, ss.C @ ss.B]))
    y = control.step_response(aug, timepts=t).outputs
    return np.ravel(y[0]), np.ravel(y[1])
