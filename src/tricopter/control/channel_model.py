"""The per-channel design plant the linear kinds share, and their loops for margins.

Each channel ``i`` of ``eta = [roll, pitch, yaw, altitude]`` is, at hover, the double integrator
of its effort through a first-order actuator:

1. ``y_i'' = b_i a_i`` with ``b_i = 1 / J_ii`` (attitude, per N m) or ``1 / m`` (altitude, per N),
2. ``a_i' = (u_i - a_i) / tau_i`` with ``tau_i`` the motor lag (roll, pitch, altitude) or the servo
   lag (yaw),

both read off the linearization of the controller's NOMINAL vehicle (:func:`channel_plants`).
For margins the loop is broken at the plant input and closed through the sample-and-hold and
the sensing of one control period: the delay ``T = 1 / rate_hz`` (half a period of the hold, half
of the IMU's interval mean and the computation; :func:`channel_loop`), a second-order Padé
approximant. A PID-type law ``u = C(s) (r - y)`` on the channel makes the loop ``L = C G``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._lazy import lazy_import
from ..dynamics.linearize import EulerLayout, linearize
from ..dynamics.plant import Mount
from ..params import VehicleParams
from ..state import N_ROTORS

control = lazy_import("control")  # python-control: loaded when first used

__all__ = ["CHANNEL_NAMES", "ChannelPlants", "channel_loop", "channel_plant", "channel_plants"]

CHANNEL_NAMES: tuple[str, ...] = ("roll", "pitch", "yaw", "altitude")
_FORCE_Z, _TORQUE = 2, slice(3, 6)


@dataclass(frozen=True)
class ChannelPlants:
    """The design plant of every channel (roll, pitch, yaw, altitude).

    Attributes
    ----------
    b : tuple of 4 float
        Acceleration per unit of effort: 1/(kg m²) for the torques, 1/kg for the thrust.
    lag_s : tuple of 4 float
        The actuator's time constant (s): motors for roll, pitch and altitude, the servo for yaw.
    """

    b: tuple[float, float, float, float]
    lag_s: tuple[float, float, float, float]


def channel_plants(model: VehicleParams) -> ChannelPlants:
    """The channels' ``b`` and lags from the linearization of ``model`` at hover.

    Parameters
    ----------
    model : VehicleParams
        The controller's nominal vehicle.

    Returns
    -------
    ChannelPlants
    """
    lin = linearize(model, mount=Mount.TESTBED, disturbance_inputs=True)
    L = EulerLayout
    n_cmd = N_ROTORS + 1
    rate_rows = np.arange(L.SIZE)[L.EULER_RATE]
    b = [float(lin.B[rate_rows[i], n_cmd + np.arange(6)[_TORQUE][i]]) for i in range(3)]
    b.append(float(lin.B[L.V_W.start + 2, n_cmd + _FORCE_Z]))
    motor_lag = float(-1.0 / lin.A[L.OMEGA.start, L.OMEGA.start])
    servo_lag = float(-1.0 / lin.A[L.I_TILT, L.I_TILT])
    return ChannelPlants(tuple(b), (motor_lag, motor_lag, servo_lag, motor_lag))


def channel_plant(b: float, lag_s: float, rate_hz: float) -> control.TransferFunction:
    """``G(s) = b e^{-sT} / (s² (tau s + 1))`` with ``T = 1/rate_hz`` (second-order Padé).

    Parameters
    ----------
    b : float
        Acceleration per unit of effort.
    lag_s : float
        Actuator time constant (s).
    rate_hz : float
        Control rate (Hz).

    Returns
    -------
    control.TransferFunction
    """
    s = control.tf("s")
    delay = control.tf(*control.pade(1.0 / rate_hz, 2))
    return b / (s**2 * (lag_s * s + 1.0)) * delay


def channel_loop(controller: control.TransferFunction, b: float, lag_s: float, rate_hz: float) -> control.StateSpace:
    """The loop ``L = C G`` broken at the plant input (negative feedback), as a state-space model.

    Parameters
    ----------
    controller : control.TransferFunction
        ``C(s)`` from the output error to the effort (for a derivative on the measured rate, the
        same ``C``: the loop does not see where the reference enters).
    b, lag_s, rate_hz : float
        See :func:`channel_plant`.

    Returns
    -------
    control.StateSpace
    """
    return control.ss(controller * channel_plant(b, lag_s, rate_hz))
