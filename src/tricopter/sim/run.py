"""Running a scenario: its controller built from the nominal model, its parts flown by
:func:`~tricopter.sim.simulator.simulate`, its metrics attached.
"""

from __future__ import annotations

import numpy as np

from .._threads import one_blas_thread
from .._version import __version__
from ..analysis.estimation import estimation_metrics, has_estimate
from ..analysis.metrics import step_metrics, tracking_metrics
from ..control.registry import CONTROLLER_KINDS
from ..dynamics.plant import Mount
from ..dynamics.trim import trim
from ..errors import ParameterError, ValidationIssue
from ..state import make_state
from .results import SimResult
from .scenario import Scenario, build_disturbances
from .simulator import simulate

__all__ = ["build_controller", "check_flyable", "initial_state", "run_scenario"]


def build_controller(scenario: Scenario):
    """The scenario's controller, built from its nominal model only.

    Raises
    ------
    ParameterError
        When the design fails for the nominal model (it cannot hover, or the design is ill posed);
        its key paths are those of the scenario file (``controller.model.rotor.speed_max_radps``).
    """
    kind = CONTROLLER_KINDS[scenario.controller_kind]
    try:
        return kind.build(scenario.controller_config, scenario.controller_model, scenario.sim.control_rate_hz)
    except ParameterError as exc:
        raise _in_the_file(exc, "controller.model", scenario.source) from None


def check_flyable(scenario: Scenario) -> None:
    """Design the controller and trim the true vehicle as a run would, so that a file that cannot
    fly is refused before anything is written (``validate`` does this too)."""
    build_controller(scenario)
    initial_state(scenario)


def _in_the_file(exc: ParameterError, table: str, source: str) -> ParameterError:
    """``exc`` with each vehicle key path placed under ``table`` of the scenario file."""
    issues = []
    for i in exc.issues:
        if not i.path or i.path.startswith(("controller.", "vehicle.")):
            path = i.path
        else:
            path = f"{table}.{i.path}"
        issues.append(ValidationIssue(path, i.message))
    return ParameterError(issues, source=source)


def initial_state(scenario: Scenario) -> np.ndarray:
    """The initial true state: the scenario's pose and rates, the actuators at the TRUE plant's
    hover trim unless given explicitly."""
    ic = scenario.initial
    if ic.actuators == "trim":
        try:
            op = trim(scenario.vehicle, scenario.mount)
        except ParameterError as exc:
            raise _in_the_file(exc, "vehicle", scenario.source) from None
        omega, tilt = op.omega_radps, op.tilt_rad
    else:
        omega, tilt = np.asarray(ic.omega_radps), ic.tilt_rad
    vel = np.array(ic.velocity_mps)
    if scenario.mount == Mount.TESTBED:
        vel[:2] = 0.0
    return make_state(ic.position_m, vel, ic.euler_rad, ic.body_rate_radps, omega, tilt)


def run_scenario(
    scenario: Scenario,
    *,
    seed: int | None = None,
    progress=None,
    controller=None,
    stop=None,
    metric_spec=None,
    stride: int = 1,
) -> SimResult:
    """Run a scenario; ``seed`` overrides the file's seed.

    ``controller`` replaces the scenario's own (any object of the Controller protocol, e.g. one
    built beforehand so that its design time is not counted, or a user's Python controller); by
    default it is built from the scenario's nominal model. ``progress`` is called with the fraction
    done; ``stop`` is polled during the run and ends it early (``termination = "interrupted"``)
    when true (see :func:`~tricopter.sim.interrupt.stop_requests`). ``metric_spec`` and ``stride``
    are those of :func:`~tricopter.sim.simulator.simulate`.

    Returns
    -------
    SimResult
        With ``seed``, ``scenario`` (the parsed file), ``metrics`` and ``version`` filled in.
    """
    seed = scenario.seed if seed is None else int(seed)
    controller = build_controller(scenario) if controller is None else controller
    with one_blas_thread():  # the loop's 3x3 algebra gains nothing from BLAS threads, which only spin
        result = simulate(
            scenario.vehicle,
            controller,
            scenario.sensors,
            build_disturbances(scenario.disturbance_specs),
            scenario.reference,
            initial_state(scenario),
            scenario.sim,
            np.random.default_rng(seed),
            mount=scenario.mount,
            limits=scenario.limits,
            progress=progress,
            stop=stop,
            metric_spec=metric_spec,
            stride=stride,
            estimator=scenario.estimator,
            trajectory=scenario.trajectory,
            position_gains=scenario.position_gains,
            nominal_model=scenario.controller_model,
        )
    metrics = dict(result.metrics)
    metrics["from_s"] = scenario.metrics_from_s
    metrics["tracking"] = tracking_metrics(result, scenario.metrics_from_s)
    if scenario.reference.jumps:
        metrics["steps"] = step_metrics(result, scenario.reference)
    if has_estimate(result):
        metrics["estimation"] = estimation_metrics(result, scenario.metrics_from_s)
        _warn_if_gated_out(result, scenario)
    return result.with_metadata(seed=seed, scenario=scenario.table, metrics=metrics, version=__version__)


def _warn_if_gated_out(result: SimResult, scenario: Scenario) -> None:
    """A warning when the ESKF rejected most samples of a sensor: its estimate has likely left the
    measurements behind (the run still completes; ``est_test_ratio_*`` shows by how much)."""
    import warnings

    sensors = scenario.sensors
    rates = {"position": sensors.position.rate_hz, "baro": sensors.baro.rate_hz, "heading": sensors.mag.rate_hz}
    for name, rate in rates.items():
        column = f"est_rejected_{name}"
        if column not in result.extra_names or not result.t_s.size:
            continue
        rejected = result.extra[-1, result.extra_names.index(column)]
        expected = rate * result.t_end_s
        if np.isfinite(rejected) and rejected > 10 and rejected > 0.5 * expected:
            warnings.warn(
                f"the ESKF rejected {rejected:.0f} of about {expected:.0f} {name} samples (innovation gate "
                f"estimator.gate_sigma = {scenario.estimator.gate_sigma:g}): its estimate has likely diverged "
                f"from the measurements; see est_test_ratio_{name} in timeseries.parquet",
                stacklevel=3,
            )
