"""PID design (Yang et al. notes §3): parallel PID with a filtered derivative, and its tuning.

:func:`pid_controller` is ``kp + ki/s + kd s/(Tf s + 1)``; :func:`tuned_pid_gains` is the
pole-placement PID for a 2 % settling time on ``b/s²`` (a P on ``b/s``), which the ``pid`` kind's
default gains use. The Yang reproduction's study over the channels is
:func:`~tricopter.experiments.yang2013.studies.pid_study`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cache

import control
import numpy as np

from ..errors import ParameterError
from .loop_metrics import loop_metrics

__all__ = ["PidGains", "actuator_pole_gains", "pid_controller", "tuned_pid_gains"]


@dataclass(frozen=True)
class PidGains:
    """Parallel PID gains; the derivative filter is ``Tf = kd / (N kp)``.

    Attributes
    ----------
    kp, ki, kd : float
        Proportional, integral and derivative gains.
    filter_ratio : float
        ``N`` of the derivative filter (10 as in notes §3).
    """

    kp: float
    ki: float = 0.0
    kd: float = 0.0
    filter_ratio: float = 10.0

    @property
    def tf_s(self) -> float:
        """Derivative filter time constant (s); zero without derivative action."""
        return self.kd / (self.filter_ratio * self.kp) if self.kd else 0.0


def pid_controller(gains: PidGains) -> control.TransferFunction:
    """``C(s) = kp + ki/s + kd s/(Tf s + 1)`` over the common denominator.

    Parameters
    ----------
    gains : PidGains

    Returns
    -------
    control.TransferFunction
    """
    kp, ki, kd, tf = gains.kp, gains.ki, gains.kd, gains.tf_s
    if kd:
        return control.tf([kp * tf + kd, kp + ki * tf, ki], [tf, 1.0, 0.0])
    if ki:
        return control.tf([kp, ki], [1.0, 0.0])
    return control.tf([kp], [1.0])


@cache
def _unit_pid_settling_s(filter_ratio: float) -> float:
    """2 % settling of the tuned PID loop on 1/s² with ``w = 1``; it scales as ``1/w`` for any ``b``."""
    g = PidGains(1.9, 0.5, 2.3, filter_ratio)
    loop = control.feedback(pid_controller(g) * control.tf([1.0], [1.0, 0.0, 0.0]), 1)
    return loop_metrics(loop, t_final_s=40.0).settling_s


def tuned_pid_gains(b: float, order: int, settling_s: float = 2.0, filter_ratio: float = 10.0) -> PidGains:
    """PID for ``settling_s`` (2 %) on ``b/s²``, or a P for it on ``b/s``.

    On ``b/s²`` the ideal PID places the closed-loop poles at ``(s + w/2)(s² + 1.8 w s + w²)``:
    ``kp = 1.9 w²/b``, ``ki = 0.5 w³/b``, ``kd = 2.3 w/b``. With the filter ``Tf = kd/(N kp)`` the
    loop is a function of ``s/w`` only, so its settling time is exactly ``ts(w=1)/w`` and ``w`` is
    solved in one step. On ``b/s`` the plant already integrates, so a P with the pole at
    ``ln(50)/settling_s`` is the whole design (no offset, no overshoot, 2 % at ``settling_s``).

    Parameters
    ----------
    b : float
        Plant gain.
    order : int
        1 for ``b/s``, 2 for ``b/s²``.
    settling_s : float
        Target 2 % settling time (s).
    filter_ratio : float
        ``N`` of the derivative filter.

    Returns
    -------
    PidGains
    """
    if order == 1:
        return PidGains(math.log(50.0) / (settling_s * b), 0.0, 0.0, filter_ratio)
    w = _unit_pid_settling_s(filter_ratio) / settling_s
    return PidGains(1.9 * w**2 / b, 0.5 * w**3 / b, 2.3 * w / b, filter_ratio)


def actuator_pole_gains(
    lag_s: float, integral_radps: float, pair_radps: float, pair_damping: float
) -> tuple[PidGains, float]:
    """The PID on ``1/(s² (tau s + 1))`` (derivative on the measured rate) with every closed-loop
    pole placed, and the set-point weight that cancels the slowest.

    1. The loop's characteristic polynomial is ``tau s⁴ + s³ + kd s² + kp s + ki``: its poles sum to
       ``-1/tau`` whatever the gains, so three are chosen and the lag places the fourth.
    2. Chosen: the integral's pole ``-z``, and a pair ``-w (zeta ± j sqrt(1 - zeta²))``; the fourth
       is ``-p4`` with ``p4 = 1/tau - z - 2 zeta w``. With ``(s + p4)(s² + 2 zeta w s + w²) = s³ + a2 s²
       + a1 s + a0``: ``kd = tau (a1 + z a2)``, ``kp = tau (a0 + z a1)``, ``ki = tau z a0``.
    3. A set point entering the proportional term weighted by ``beta = a0 / (a0 + z a1)`` makes the
       zero of ``beta kp s + ki`` fall on ``-z``: the response to a set point the reference's
       feed-forward does not carry is ``a0 / (s³ + a2 s² + a1 s + a0)``, with no slow tail.

    Parameters
    ----------
    lag_s : float
        The actuator's time constant ``tau`` (s).
    integral_radps : float
        ``z`` (rad/s).
    pair_radps : float
        ``w`` (rad/s).
    pair_damping : float
        ``zeta``.

    Returns
    -------
    gains : PidGains
        For an acceleration output (a plant gain of 1).
    beta : float
        The set-point weight of step 3.

    Raises
    ------
    ParameterError
        When the lag leaves no room for the chosen poles (``p4 <= z``).
    """
    z, w, zeta, tau = float(integral_radps), float(pair_radps), float(pair_damping), float(lag_s)
    p4 = 1.0 / tau - z - 2.0 * zeta * w
    if not p4 > z:
        raise ParameterError(
            f"the actuator lag {tau:.4g} s puts the fourth pole at {p4:.4g} rad/s: the poles of a PID on this "
            f"channel sum to -1/lag = {-1.0 / tau:.4g} rad/s, so integral_pole_radps + 2 pair_damping pair_radps "
            f"= {z + 2.0 * zeta * w:.4g} must stay below {1.0 / tau - z:.4g} (got integral_pole_radps = {z:g}, "
            f"pair_radps = {w:g}, pair_damping = {zeta:g})"
        )
    root = w * complex(-zeta, math.sqrt(max(1.0 - zeta**2, 0.0)))
    _, a2, a1, a0 = np.poly([-p4, root, root.conjugate()]).real
    kd, kp, ki = tau * (a1 + z * a2), tau * (a0 + z * a1), tau * z * a0
    return PidGains(float(kp), float(ki), float(kd)), float(a0 / (a0 + z * a1))
