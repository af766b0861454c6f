"""One run: the parts packed into a :data:`~tricopter.sim.loop.RUN` record and flown.

A compiled controller kind flies with the whole loop compiled (its copy of
:func:`~tricopter.sim.loop.advance_body`, advanced in chunks of about 1 % of the run for progress
and Ctrl-C); any other object of the :class:`~tricopter.control.base.Controller` protocol is
called once per control period between two compiled calls
(:func:`~tricopter.sim.loop.measure_period`, :func:`~tricopter.sim.loop.fly_period`). Both go
through the same plant, sensors, disturbances, reference and metrics, and give the same result for
the same controller (``tests/test_protocol_loop.py``).

Randomness: the run's Generator is spawned into three children as before issue 10 (sensors,
disturbances, controller); the sensors' three streams and one stream per disturbance member are
their children (:mod:`tricopter.streams`), and a Python controller is reset with the third child.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..control.position import POSITION_LOG_NAMES, PositionGains, position_params
from ..disturbances.models import MAX_DISTURBANCES, DisturbanceSet, reset_disturbances_into
from ..dynamics.plant import Mount
from ..estimation.estimator import EST_LOG_NAMES, NONE, EstimatorConfig, estimator_record, reset_estimator_into
from ..params import VehicleParams, new_record, new_records
from ..references.setpoint import SetpointSchedule
from ..references.trajectory import Trajectory
from ..sensors.flight import FLIGHT_LOG_NAMES, FlightSensorConfig, flight_params, reset_flight_into
from ..sensors.suite import N_SENSOR_STREAMS, SensorConfig, SensorSuite, reset_sensors_into, sensor_params
from ..state import INPUT_SIZE, STATE_SIZE
from ..streams import STREAM_SIZE, keyed_streams
from .loop import (
    COMPLETED,
    ESTIMATOR_STREAM,
    EXTRA_POSITION,
    FLIGHT,
    GOING_ON,
    LOG_ROW,
    N_STREAMS,
    REASONS,
    RUN,
    derive_run,
    final_row,
    fly_period,
    measure_period,
    rows_for,
)
from .online_metrics import MetricSpec, finalize, metrics_record
from .results import SimResult

__all__ = [
    "SimConfig",
    "Termination",
    "TerminationLimits",
    "extra_columns_of",
    "pack_run",
    "result_from_log",
    "run_streams",
    "simulate",
    "substeps_for",
]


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


def run_streams(rng: np.random.Generator, n_disturbances: int) -> tuple[np.ndarray, np.random.Generator]:
    """A run's random streams from its Generator, and the controller's Generator.

    ``rng`` is spawned into three children (sensors, disturbances, controller): the sensors'
    streams are the sensor child's children 0, 1, 2 (the estimator's its child 3), member ``m``'s
    is the disturbance child's child ``m``.

    Returns
    -------
    streams : numpy.ndarray, shape (N_STREAMS, STREAM_SIZE)
    controller_rng : numpy.random.Generator
    """
    sensors, disturbances, controller = rng.spawn(3)
    out = np.zeros((N_STREAMS, STREAM_SIZE), dtype=np.uint64)
    out[:N_SENSOR_STREAMS] = keyed_streams(sensors.bit_generator.seed_seq, [(j,) for j in range(N_SENSOR_STREAMS)])
    out[ESTIMATOR_STREAM] = keyed_streams(sensors.bit_generator.seed_seq, [(N_SENSOR_STREAMS,)])[0]
    if n_disturbances:
        keys = [(m,) for m in range(n_disturbances)]
        out[N_SENSOR_STREAMS : N_SENSOR_STREAMS + n_disturbances] = keyed_streams(
            disturbances.bit_generator.seed_seq, keys
        )
    return out, controller


def pack_run(
    params: VehicleParams,
    sensors: SensorConfig | FlightSensorConfig,
    disturbances: DisturbanceSet,
    reference: SetpointSchedule,
    x0: np.ndarray,
    config: SimConfig,
    streams: np.ndarray,
    *,
    mount: Mount = Mount.FREE,
    limits: TerminationLimits = TerminationLimits(),
    metric_spec: MetricSpec | None = None,
    signal_names: tuple[str, ...] = (),
    strict_signals: bool = True,
    estimator: EstimatorConfig | None = None,
    trajectory: Trajectory | None = None,
    position_gains: PositionGains | None = None,
    nominal_model: VehicleParams | None = None,
) -> np.record:
    """A :data:`~tricopter.sim.loop.RUN` record of the parts, ready to fly: the sensors' drifts and
    the disturbances' gust and turbulence states drawn from ``streams``.

    Raises
    ------
    ValueError
        Timing that does not divide, a run shorter than one period, or more than
        ``MAX_DISTURBANCES`` disturbances.
    """
    n_sub = substeps_for(config.dt_s, config.control_rate_hz)
    n_ctrl = round(config.duration_s * config.control_rate_hz)
    if n_ctrl < 1:
        raise ValueError(f"duration_s = {config.duration_s:g} is shorter than one control period")
    run = new_record(RUN)
    run.n_ctrl, run.t_ctrl_s, run.dt_s, run.n_sub = n_ctrl, 1.0 / config.control_rate_hz, float(config.dt_s), n_sub
    run.mount = int(mount)
    run.max_tilt_rad = limits.max_tilt_rad
    run.ground_impact_speed_mps = limits.ground_impact_speed_mps
    run.ground_z_m = limits.ground_z_m
    run.vehicle = params.record
    if isinstance(sensors, FlightSensorConfig):
        imu_hz = sensors.imu.rate_hz
        if not config.control_rate_hz * (1 - 1e-9) <= imu_hz <= (1 + 1e-9) / config.dt_s:
            raise ValueError(
                f"the IMU's rate {imu_hz:g} Hz must be in [control_rate_hz, 1/dt_s] = "
                f"[{config.control_rate_hz:g}, {1.0 / config.dt_s:g}] Hz"
            )
        run.sensor_kind = FLIGHT
        run.flight = flight_params(sensors, params.gravity_mps2, limits.ground_z_m)
    if estimator is not None:
        run.estimator = estimator_record(
            estimator, sensors if isinstance(sensors, FlightSensorConfig) else None, params.gravity_mps2
        )
    if not isinstance(sensors, FlightSensorConfig):
        run.sensors = sensor_params(sensors, 1.0 / config.control_rate_hz)
    run.n_disturbances = len(disturbances.members)
    run.disturbances[:] = disturbances.records(config.dt_s, MAX_DISTURBANCES)
    run.reference = reference.record
    if trajectory is not None:
        run.trajectory = trajectory.record
        run.position = position_params(
            position_gains or PositionGains(), nominal_model or params, config.control_rate_hz
        )
    run.streams[:] = streams
    run.metrics = metrics_record(metric_spec or MetricSpec(), tuple(signal_names), strict_signals)
    run.x[:] = np.asarray(x0, dtype=float).reshape(STATE_SIZE)
    if run.sensor_kind == FLIGHT:
        reset_flight_into(run.flight, run.flight_state, run.streams[:N_SENSOR_STREAMS], run.x)
        reset_estimator_into(run.estimator, run.streams[ESTIMATOR_STREAM], run.x, 0.0)
    else:
        reset_sensors_into(run.sensors, run.sensor_state, run.streams[:N_SENSOR_STREAMS])
    reset_disturbances_into(run.n_disturbances, run.disturbances, run.disturbance_state, run.streams[N_SENSOR_STREAMS:])
    derive_run(run)
    return run


def simulate(
    params: VehicleParams,
    controller,
    sensors: SensorConfig | SensorSuite,
    disturbances: DisturbanceSet,
    reference: SetpointSchedule,
    x0: np.ndarray,
    config: SimConfig,
    rng: np.random.Generator,
    *,
    mount: Mount = Mount.FREE,
    limits: TerminationLimits = TerminationLimits(),
    progress: Callable[[float], None] | None = None,
    stop: Callable[[], bool] | None = None,
    metric_spec: MetricSpec | None = None,
    stride: int = 1,
    estimator: EstimatorConfig | None = None,
    trajectory: Trajectory | None = None,
    position_gains: PositionGains | None = None,
    nominal_model: VehicleParams | None = None,
) -> SimResult:
    """Run one closed-loop simulation.

    Parameters
    ----------
    params : VehicleParams
        The TRUE vehicle (the controller holds its own nominal model).
    controller
        A shipped controller kind (flown with the loop compiled) or any object of the
        :class:`~tricopter.control.base.Controller` protocol (called once per period).
    sensors : SensorConfig or SensorSuite
        The noise levels (a suite's ``config``).
    disturbances : DisturbanceSet
    reference : SetpointSchedule
    x0 : numpy.ndarray, shape (STATE_SIZE,)
    config : SimConfig
    rng : numpy.random.Generator
        The run's only source of randomness (see the module docstring).
    mount : Mount
    limits : TerminationLimits
    progress : callable, optional
        Called with the fraction done (0..1) about a hundred times per run.
    stop : callable, optional
        Polled between chunks (compiled kinds) or periods (Python controllers); when it returns true
        the run ends there with ``termination = "interrupted"``, its record kept.
    metric_spec : MetricSpec, optional
        Online metrics; their values are in ``result.metrics["online"]``.
    stride : int
        Log every ``stride``-th control period (the final row always).
    estimator : EstimatorConfig, optional
        With flight sensors: the estimator whose output the controller sees (default none).
    trajectory : Trajectory, optional
        A position trajectory: the position loop (:mod:`tricopter.control.position`, with
        ``position_gains``) makes the controller's set points from it and the estimate.
    position_gains : PositionGains, optional
    nominal_model : VehicleParams, optional
        The controller's nominal model, which the position loop uses too (whether to lean for the
        tail's side force, and how much a yaw turn needs); default ``params``.

    Returns
    -------
    SimResult
    """
    from .kernels import advance_for

    if not (isinstance(stride, int) and stride >= 1):
        raise ValueError(f"stride must be an integer >= 1, got {stride!r}")
    if abs(controller.rate_hz - config.control_rate_hz) > 1e-9 * config.control_rate_hz:
        raise ValueError(f"controller rate {controller.rate_hz:g} Hz != control_rate_hz {config.control_rate_hz:g} Hz")
    sensor_config = sensors.config if isinstance(sensors, SensorSuite) else sensors
    streams, controller_rng = run_streams(rng, len(disturbances.members))
    names = tuple(controller.signal_names)
    run = pack_run(
        params,
        sensor_config,
        disturbances,
        reference,
        x0,
        config,
        streams,
        mount=mount,
        limits=limits,
        metric_spec=metric_spec,
        signal_names=names,
        estimator=estimator,
        trajectory=trajectory,
        position_gains=position_gains,
        nominal_model=nominal_model,
    )
    controller.reset(controller_rng)
    n_ctrl = int(run.n_ctrl)
    n_rows = rows_for(n_ctrl, stride)
    log = new_records(LOG_ROW, n_rows)
    sig_log = np.zeros((n_rows, len(names)))
    sig = np.zeros(len(names))
    advance = advance_for(controller)
    fly = _fly_compiled if advance is not None else _fly_python
    reason, t_end, row, interrupted = fly(advance, controller, run, sig, n_ctrl, stride, log, sig_log, progress, stop)
    if progress is not None:
        progress(1.0)
    termination = Termination.INTERRUPTED.value if interrupted else REASONS[reason]
    result = result_from_log(run, log[:row], sig_log[:row], names, termination, t_end)
    if metric_spec is not None:
        result = result.with_metadata(metrics={**result.metrics, "online": finalize(metric_spec, run.metrics)})
    return result


def result_from_log(run, log, sig_log, signal_names, termination: str, t_end_s: float) -> SimResult:
    """A :class:`SimResult` of the rows ``log`` (:data:`~tricopter.sim.loop.LOG_ROW`) and
    ``sig_log`` of ``run``, with its ground contacts in ``metrics["contact"]``.

    Parameters
    ----------
    run : numpy.record
        The :data:`~tricopter.sim.loop.RUN` record that was flown.
    log, sig_log : numpy.ndarray
        Its rows, as many as were written.
    signal_names : tuple of str
    termination : str
    t_end_s : float
    """
    extra_names, extra_index = extra_columns_of(run)
    result = SimResult(
        t_s=np.ascontiguousarray(log["t_s"]),
        state=np.ascontiguousarray(log["state"]),
        measurement=np.ascontiguousarray(log["measurement"]),
        reference=np.ascontiguousarray(log["reference"]),
        command=np.ascontiguousarray(log["command"]),
        applied=np.ascontiguousarray(log["applied"]),
        external=np.ascontiguousarray(log["external"]),
        signals=np.ascontiguousarray(sig_log),
        signal_names=tuple(signal_names),
        termination=termination,
        t_end_s=float(t_end_s),
        extra=np.ascontiguousarray(log["extra"][:, extra_index]),
        extra_names=extra_names,
    )
    m = run.metrics

    def speed(v):
        return None if np.isnan(v) else float(v)

    contact = {
        "touchdowns": int(m.touchdowns),
        "touchdown_speed_mps": speed(m.touchdown_speed_mps),
        "max_touchdown_speed_mps": speed(m.max_touchdown_speed_mps),
    }
    return result.with_metadata(metrics={"contact": contact})


def _fly_compiled(advance, controller, run, sig, n_ctrl, stride, log, sig_log, progress, stop):
    cp, cs = controller.params, controller.state
    chunk = n_ctrl if progress is None and stop is None else max(1, n_ctrl // 100)
    row, reason, t_end, k = 0, GOING_ON, 0.0, 0
    while reason == GOING_ON:
        if k and stop is not None and stop():
            # the final row at the state reached: a run of k periods
            reason, t_end, row = advance(run, cp, cs, sig, k, k, k, stride, log, sig_log, row)
            return reason, t_end, row, True
        k1 = min(n_ctrl, k + chunk)
        reason, t_end, row = advance(run, cp, cs, sig, k, k1, n_ctrl, stride, log, sig_log, row)
        k = k1
        if progress is not None and reason == GOING_ON:
            progress(k / n_ctrl)
    return reason, t_end, row, False


def _fly_python(advance, controller, run, sig, n_ctrl, stride, log, sig_log, progress, stop):
    report_every = max(1, n_ctrl // 100)
    row, reason, t_end = 0, GOING_ON, n_ctrl * run.t_ctrl_s
    for k in range(n_ctrl):
        t = k * run.t_ctrl_s
        if k and stop is not None and stop():
            row = final_row(run, sig, COMPLETED, t, stride, log, sig_log, row)
            return COMPLETED, t, row, True
        measure_period(run, k)
        u = np.asarray(controller.update(t, run.y.copy(), run.ref.copy()), dtype=float)
        if u.shape != (INPUT_SIZE,):
            raise ValueError(f"the controller's command must have shape ({INPUT_SIZE},), got {u.shape}")
        run.u[:] = u
        sig[:] = controller.signals()
        reason, t_end, row = fly_period(run, sig, k, stride, log, sig_log, row)
        if reason != GOING_ON:
            break
        if progress is not None and (k + 1) % report_every == 0:
            progress((k + 1) / n_ctrl)
    if reason == GOING_ON:
        reason, t_end = COMPLETED, n_ctrl * run.t_ctrl_s
    row = final_row(run, sig, reason, t_end, stride, log, sig_log, row)
    return reason, t_end, row, False


def extra_columns_of(run) -> tuple[tuple[str, ...], list[int]]:
    """The logged columns beyond the measurement of a packed run and where they are in its log's
    ``extra``: the flight sensors', with an estimator its ``est_*`` columns, with a trajectory the
    position loop's."""
    names: list[str] = []
    index: list[int] = []
    if run.sensor_kind == FLIGHT:
        names += FLIGHT_LOG_NAMES
        index += range(len(FLIGHT_LOG_NAMES))
        if run.estimator.kind != NONE:
            names += EST_LOG_NAMES
            index += range(len(FLIGHT_LOG_NAMES), EXTRA_POSITION)
    if run.position.active:
        names += POSITION_LOG_NAMES
        index += range(EXTRA_POSITION, EXTRA_POSITION + len(POSITION_LOG_NAMES))
    return tuple(names), index
