"""The simulation loop: sensors -> controller (zero-order hold) -> RK4 plant, with termination.

One control period of ``1 / control_rate_hz`` holds the command while the plant takes
``substeps`` RK4 steps of ``dt_s`` each; the disturbances are sampled at the start of every plant
step and held over it. Everything is logged once per control period; the last row always holds the
final state (at the end, or at the moment a termination condition fired), so a diverging run keeps
everything up to that moment.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..control.base import Controller
from ..disturbances.models import DisturbanceSet
from ..dynamics.integrate import normalize_attitude, resolve_ground, rk4_step
from ..dynamics.plant import Mount, saturate_command
from ..params import VehicleParams
from ..references.setpoint import REF_SIZE
from ..sensors.suite import MEAS_SIZE, SensorSuite
from ..state import EXT_SIZE, INPUT_SIZE, Q_WB, STATE_SIZE
from .results import SimResult

__all__ = ["SimConfig", "Termination", "TerminationLimits", "simulate", "substeps_for"]


class Termination(enum.StrEnum):
    """Why a run ended."""

    COMPLETED = "completed"
    NONFINITE_STATE = "nonfinite_state"
    NONFINITE_COMMAND = "nonfinite_command"
    ATTITUDE_LIMIT = "attitude_limit"
    GROUND_IMPACT = "ground_impact"
    INTERRUPTED = "interrupted"


@dataclass(frozen=True)
class TerminationLimits:
    """Bounds that stop a run.

    Attributes
    ----------
    max_tilt_rad : float
        A run stops when ``|roll|`` or ``|pitch|`` exceeds this.
    ground_impact_speed_mps : float
        A run stops when the vehicle reaches the ground faster than this.
    ground_z_m : float
        Height of the ground plane.
    """

    max_tilt_rad: float = math.radians(80.0)
    ground_impact_speed_mps: float = 1.0
    ground_z_m: float = 0.0


@dataclass(frozen=True)
class SimConfig:
    """Timing of a run.

    Attributes
    ----------
    duration_s : float
    dt_s : float
        Plant RK4 step; must divide the control period.
    control_rate_hz : float
    """

    duration_s: float
    dt_s: float = 1e-3
    control_rate_hz: float = 500.0


def substeps_for(dt_s: float, control_rate_hz: float) -> int:
    """Number of plant steps per control period; raises ValueError if they do not divide."""
    ratio = 1.0 / (control_rate_hz * dt_s)
    n = round(ratio)
    if n < 1 or abs(ratio - n) > 1e-9 * max(1.0, ratio):
        raise ValueError(
            f"dt_s = {dt_s:g} must divide the control period 1/control_rate_hz = {1.0 / control_rate_hz:g} s"
        )
    return n


def _tilt_exceeded(q: np.ndarray, max_tilt_rad: float) -> bool:
    # scalar form of euler_from_quat: this runs after every plant step
    w, x, y, z = q
    sin_pitch = 2.0 * (w * y - z * x)
    pitch = math.asin(max(-1.0, min(1.0, sin_pitch)))
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    return abs(roll) > max_tilt_rad or abs(pitch) > max_tilt_rad


def simulate(
    params: VehicleParams,
    controller: Controller,
    sensors: SensorSuite,
    disturbances: DisturbanceSet,
    reference: Callable[[float], np.ndarray],
    x0: np.ndarray,
    config: SimConfig,
    rng: np.random.Generator,
    *,
    mount: Mount = Mount.FREE,
    limits: TerminationLimits = TerminationLimits(),
    progress: Callable[[float], None] | None = None,
    stop: Callable[[], bool] | None = None,
) -> SimResult:
    """Run one closed-loop simulation.

    Parameters
    ----------
    params : VehicleParams
        The TRUE vehicle (the controller holds its own nominal model).
    controller : Controller
    sensors : SensorSuite
    disturbances : DisturbanceSet
    reference : callable
        ``reference(t_s)`` returns the ``REF_*`` vector.
    x0 : numpy.ndarray, shape (STATE_SIZE,)
    config : SimConfig
    rng : numpy.random.Generator
        The run's only source of randomness; sensors, disturbances and controller each get a
        stream spawned from it.
    mount : Mount
    limits : TerminationLimits
    progress : callable, optional
        Called with the fraction done (0..1) about a hundred times per run.
    stop : callable, optional
        Polled before every control period after the first (see
        :func:`~tricopter.sim.interrupt.stop_requests`); when it returns true the run ends there
        with ``termination = "interrupted"``, its record kept up to that moment.

    Returns
    -------
    SimResult
    """
    n_sub = substeps_for(config.dt_s, config.control_rate_hz)
    if abs(controller.rate_hz - config.control_rate_hz) > 1e-9 * config.control_rate_hz:
        raise ValueError(f"controller rate {controller.rate_hz:g} Hz != control_rate_hz {config.control_rate_hz:g} Hz")
    t_ctrl = 1.0 / config.control_rate_hz
    n_ctrl = round(config.duration_s * config.control_rate_hz)
    if n_ctrl < 1:
        raise ValueError(f"duration_s = {config.duration_s:g} is shorter than one control period")
    n_rows = n_ctrl + 1
    n_sig = len(controller.signal_names)

    t_log = np.empty(n_rows)
    x_log = np.empty((n_rows, STATE_SIZE))
    y_log = np.empty((n_rows, MEAS_SIZE))
    r_log = np.empty((n_rows, REF_SIZE))
    u_log = np.empty((n_rows, INPUT_SIZE))
    ua_log = np.empty((n_rows, INPUT_SIZE))
    e_log = np.empty((n_rows, EXT_SIZE))
    s_log = np.empty((n_rows, n_sig))

    rng_sensors, rng_dist, rng_ctrl = rng.spawn(3)
    sensors.reset(rng_sensors)
    disturbances.reset(rng_dist, config.dt_s)
    controller.reset(rng_ctrl)

    x = np.array(x0, dtype=float)
    reason = Termination.COMPLETED
    t_end = n_ctrl * t_ctrl
    report_every = max(1, n_ctrl // 100)
    row = 0
    with np.errstate(over="ignore", invalid="ignore"):
        for k in range(n_ctrl):
            t = k * t_ctrl
            if k and stop is not None and stop():
                reason, t_end = Termination.INTERRUPTED, t
                break
            y = sensors.measure(x)
            ref = reference(t)
            u = np.asarray(controller.update(t, y, ref), dtype=float)
            u_applied = saturate_command(u, params)
            t_log[row], x_log[row], y_log[row], r_log[row] = t, x, y, ref
            u_log[row], ua_log[row], s_log[row] = u, u_applied, controller.signals()
            ext = disturbances.sample(t)
            e_log[row] = ext
            row += 1
            if not np.all(np.isfinite(u)):
                # the sample with the bad command is logged; the record ends at that instant
                reason, t_end = Termination.NONFINITE_COMMAND, t
                break
            for j in range(n_sub):
                if j:
                    ext = disturbances.sample(t + j * config.dt_s)
                x_new = rk4_step(x, u, params, config.dt_s, ext, mount)
                t_now = t + (j + 1) * config.dt_s
                if not np.all(np.isfinite(x_new)):
                    x, reason, t_end = x_new, Termination.NONFINITE_STATE, t_now
                    break
                normalize_attitude(x_new)
                x_new, contact = resolve_ground(x, x_new, limits.ground_z_m)
                x = x_new
                if contact.impact_speed_mps > limits.ground_impact_speed_mps:
                    reason, t_end = Termination.GROUND_IMPACT, t_now
                    break
                if _tilt_exceeded(x[Q_WB], limits.max_tilt_rad):
                    reason, t_end = Termination.ATTITUDE_LIMIT, t_now
                    break
            if reason is not Termination.COMPLETED:
                break
            if progress is not None and (k + 1) % report_every == 0:
                progress((k + 1) / n_ctrl)

    if reason is not Termination.NONFINITE_COMMAND:
        # final row: the state at the end (or at termination) with its measurement and
        # reference; the controller is not called again, so its command and signals are held
        t_log[row], x_log[row] = t_end, x
        y_log[row], r_log[row] = sensors.measure(x), reference(t_end)
        u_log[row], ua_log[row], s_log[row] = u_log[row - 1], ua_log[row - 1], s_log[row - 1]
        e_log[row] = disturbances.sample(t_end) if reason is Termination.COMPLETED else e_log[row - 1]
        row += 1
    if progress is not None:
        progress(1.0)
    return SimResult(
        t_s=t_log[:row],
        state=x_log[:row],
        measurement=y_log[:row],
        reference=r_log[:row],
        command=u_log[:row],
        applied=ua_log[:row],
        external=e_log[:row],
        signals=s_log[:row],
        signal_names=tuple(controller.signal_names),
        termination=reason.value,
        t_end_s=float(t_end),
    )
