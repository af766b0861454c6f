"""Scenario files (TOML): what to fly, with what, against what, and for how long.

See ``docs/scenarios.md`` for every key. :func:`load_scenario` validates the whole file and
raises one :class:`~tricopter.errors.ScenarioError` listing every problem with its key path, the
value and the allowed range. Reading a scenario is not running it: :mod:`tricopter.sim.run` builds
the parts and flies them.
"""

from __future__ import annotations

import copy
import math
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .._schema import TableReader, merge_tables
from ..control.kinds import DESIGNS
from ..control.position import PositionGains
from ..control.registry import CONTROLLER_KINDS
from ..disturbances.models import MAX_DISTURBANCES, DisturbanceSet, DrydenWind, GustWind, Push, SteadyWind, WrenchWindow
from ..dynamics.plant import Mount
from ..dynamics.trim import trim
from ..errors import ParameterError, ScenarioError, ValidationIssue
from ..estimation.estimator import EstimatorConfig
from ..params import PRESETS, VehicleParams, preset_table, read_toml, vehicle_from_table
from ..references.setpoint import MAX_STEPS, ReferenceStep, SetpointSchedule
from ..references.trajectory import Trajectory
from ..sensors.flight import FlightSensorConfig
from ..sensors.suite import SensorConfig
from ..units import rad
from .sensor_tables import read_estimator, read_sensors
from .simulator import SimConfig, TerminationLimits, substeps_for
from .sitl_table import SitlConfig, read_sitl
from .trajectory_checks import check_trajectory_in_scenario
from .trajectory_table import read_position_gains, read_trajectory

__all__ = [
    "MAX_CONTROL_RATE_HZ",
    "Scenario",
    "build_disturbances",
    "is_sitl_only",
    "load_scenario",
    "read_controller_file",
    "scenario_from_table",
    "with_controller",
    "with_controller_file",
]

_MOUNTS = {"free": Mount.FREE, "testbed": Mount.TESTBED}
MIN_CONTROL_RATE_HZ = 1.0
"""Slowest control rate a scenario (or ``tricopter design --rate-hz``) may ask for."""
MAX_CONTROL_RATE_HZ = 1e5
"""Fastest control rate a scenario (or ``tricopter design --rate-hz``) may ask for."""
MIN_DT_S = 1e-6
"""Smallest plant step (s)."""
MAX_SUBSTEPS = 100_000
"""Most plant steps in one control period: the loop hears Ctrl-C and reports progress between
periods, so a period must not last minutes of computing."""
DRYDEN_SIGMA_MAX_MPS = 50.0
DRYDEN_LENGTH_M = (1.0, 1e4)
DRYDEN_AIRSPEED_MPS = (0.1, 300.0)
"""Dryden turbulence within the physics of its model: intensities to 50 m/s, length scales of
1 m to 10 km (MIL-F-8785C uses 1.75 m to 533 m near the ground), airspeeds of 0.1 to 300 m/s;
beyond them the filters' time scales L / V leave what a discretized filter can represent."""
_DISTURBANCE_TYPES = ("wrench_window", "push", "wind_steady", "wind_gust", "wind_dryden")


@dataclass(frozen=True)
class InitialCondition:
    """Initial state: pose, rates, and the actuators at the true trim or given explicitly."""

    position_m: tuple[float, float, float]
    velocity_mps: tuple[float, float, float]
    euler_rad: tuple[float, float, float]
    body_rate_radps: tuple[float, float, float]
    actuators: str  # "trim" or "explicit"
    omega_radps: tuple[float, float, float] | None = None
    tilt_rad: float | None = None


@dataclass(frozen=True)
class Scenario:
    """A validated scenario. Build it with :func:`load_scenario` or :func:`scenario_from_table`.

    Attributes
    ----------
    vehicle : VehicleParams
        The TRUE vehicle of the truth plant.
    controller_model : VehicleParams
        The controller's nominal vehicle.
    controller_kind : str
    controller_config : Any
        The kind's validated configuration (gains).
    mount : Mount
    sim : SimConfig
    seed : int
    reference : SetpointSchedule
    initial : InitialCondition
    sensors : SensorConfig or FlightSensorConfig
        The test bed's sensors or the flight sensors.
    disturbance_specs : tuple of dict
        The validated ``[[disturbances]]`` tables (built afresh for every run).
    limits : TerminationLimits
    metrics_from_s : float
    table : dict
        The file as parsed (recorded in ``summary.json``).
    source : str
    estimator : EstimatorConfig
        What the controller sees of the flight sensors (``kind = "none"``: their direct readings).
    trajectory : Trajectory or None
        A position trajectory flown by the position loop in front of the controller.
    position_gains : PositionGains
    sitl : SitlConfig or None
        The ``[sitl]`` table: the actuator side ArduPilot assumes, for ``tricopter sitl``.
    controller_design : str
        ``[controller] design``: ``"paper"`` (the published design) or ``"free_flight"``
        (:data:`~tricopter.control.kinds.DESIGNS`).
    """

    vehicle: VehicleParams
    controller_model: VehicleParams
    controller_kind: str
    controller_config: Any
    mount: Mount
    sim: SimConfig
    seed: int
    reference: SetpointSchedule
    initial: InitialCondition
    sensors: SensorConfig | FlightSensorConfig
    disturbance_specs: tuple[dict[str, Any], ...]
    limits: TerminationLimits
    metrics_from_s: float
    table: dict[str, Any] = field(default_factory=dict)
    source: str = ""
    estimator: EstimatorConfig = field(default_factory=EstimatorConfig)
    trajectory: Trajectory | None = None
    position_gains: PositionGains = field(default_factory=PositionGains)
    sitl: SitlConfig | None = None
    controller_design: str = "paper"


# -- reading -------------------------------------------------------------------------------------


def _locate_override(path: str, overrides: dict[str, Any]) -> bool:
    node: Any = overrides
    for part in path.split("."):
        part = part.split("[")[0]
        if not isinstance(node, dict) or part not in node:
            return False
        node = node[part]
    return True


def _read_vehicle_ref(r: TableReader, base_dir: Path, label: str) -> VehicleParams | None:
    """``preset = "..."`` or ``file = "..."``, plus ``overrides``; issues carry ``r.path``."""
    preset = r.string("preset", None, choices=PRESETS)
    file = r.string("file", None)
    ov = r.table("overrides")
    overrides = ov.data
    r.finish()
    if preset is None and file is None:
        if not r.has("preset") and not r.has("file"):
            r.add_issue(None, f"needs one of 'preset' ({', '.join(map(repr, PRESETS))}) or 'file' (a vehicle TOML)")
        return None
    if preset is not None and file is not None:
        r.add_issue("file", f"cannot be given together with preset = {preset!r}")
        return None
    try:
        if preset is not None:
            table, origin = preset_table(preset), f"preset {preset!r}"
        else:
            table, origin = read_toml(base_dir / file), f"file {file!r}"
    except ScenarioError as exc:
        r.add_issue("file", f"{file!r}: " + "; ".join(str(i) for i in exc.issues))
        return None
    try:
        return vehicle_from_table(merge_tables(table, overrides), source=label)
    except ParameterError as exc:
        for issue in exc.issues:
            if _locate_override(issue.path, overrides):
                r.issues.append(ValidationIssue(f"{ov.path}.{issue.path}", issue.message))
            else:
                r.issues.append(ValidationIssue(f"{r.path} ({origin}) {issue.path}", issue.message))
        return None


def _ends_before(s: TableReader, key: str, value: float | None, end: tuple[float | None, str], what: str) -> None:
    """An issue when ``value`` (a start time) is at or after the end of the run ``end = (duration,
    its key)``: the input would be accepted and never act."""
    duration, duration_key = end
    if value is not None and duration is not None and value >= duration:
        s.add_issue(
            key, f"must be < {duration_key} = {duration:g} ({what} at or after the end never acts), got {value:g}"
        )


def _read_reference(r: TableReader, end: tuple[float | None, str]) -> SetpointSchedule | None:
    initial = (
        r.number("roll_deg", 0.0, gt=-90.0, lt=90.0),
        r.number("pitch_deg", 0.0, gt=-90.0, lt=90.0),
        r.number("yaw_deg", 0.0, ge=-180.0, le=180.0),
        r.number("altitude_m"),
    )
    smoothing = r.number("smoothing_s", 0.0, ge=0.0)
    steps = []
    step_tables = r.tables("steps")
    if len(step_tables) > MAX_STEPS:
        r.add_issue("steps", f"at most {MAX_STEPS} steps, got {len(step_tables)}")
    times: dict[float, int] = {}
    for index, s in enumerate(step_tables):
        time_s = s.number("time_s", ge=0.0)
        _ends_before(s, "time_s", time_s, end, "a step")
        if time_s is not None and time_s in times:
            s.add_issue(
                "time_s",
                f"is also the time of steps[{times[time_s]}] ({time_s:g} s): only one of them would act; "
                "give one step with every channel that changes then",
            )
        elif time_s is not None:
            times[time_s] = index
        eta = (
            s.number("roll_deg", math.nan, gt=-90.0, lt=90.0),
            s.number("pitch_deg", math.nan, gt=-90.0, lt=90.0),
            s.number("yaw_deg", math.nan, ge=-180.0, le=180.0),
            s.number("altitude_m", math.nan),
        )
        if all(isinstance(v, float) and math.isnan(v) for v in eta):
            s.add_issue(None, "needs at least one of roll_deg, pitch_deg, yaw_deg, altitude_m")
        s.finish()
        if time_s is not None and None not in eta:
            steps.append(ReferenceStep(time_s, (rad(eta[0]), rad(eta[1]), rad(eta[2]), eta[3])))
    r.finish()
    if None in initial or smoothing is None:
        return None
    return SetpointSchedule((rad(initial[0]), rad(initial[1]), rad(initial[2]), initial[3]), steps, smoothing)


def _read_initial(r: TableReader) -> InitialCondition | None:
    pos = r.vector("position_m", 3, (0.0, 0.0, 0.0))
    vel = r.vector("velocity_mps", 3, (0.0, 0.0, 0.0))
    euler = (
        r.number("roll_deg", 0.0, gt=-180.0, le=180.0),
        r.number("pitch_deg", 0.0, gt=-90.0, lt=90.0),
        r.number("yaw_deg", 0.0, gt=-180.0, le=180.0),
    )
    rates = r.vector("body_rate_degps", 3, (0.0, 0.0, 0.0))
    actuators = r.string("actuators", "trim", choices=("trim", "explicit"))
    omega = tilt = None
    if actuators == "explicit":
        omega = r.vector("omega_radps", 3, ge=0.0)
        tilt_deg = r.number("tilt_deg", gt=-90.0, lt=90.0)
        tilt = None if tilt_deg is None else float(rad(tilt_deg))
    r.finish()
    if None in (pos, vel, rates, actuators) or None in euler or (actuators == "explicit" and None in (omega, tilt)):
        return None
    return InitialCondition(
        position_m=pos,
        velocity_mps=vel,
        euler_rad=tuple(float(rad(e)) for e in euler),
        body_rate_radps=tuple(float(rad(w)) for w in rates),
        actuators=actuators,
        omega_radps=omega,
        tilt_rad=tilt,
    )


def _read_disturbance(r: TableReader, end: tuple[float | None, str], dt: float | None) -> dict[str, Any] | None:
    kind = r.string("type", choices=_DISTURBANCE_TYPES)
    start = r.number("start_s", ge=0.0)
    _ends_before(r, "start_s", start, end, "a disturbance starting")
    end = r.number("end_s", gt=0.0)
    spec: dict[str, Any] = {"type": kind, "start_s": start, "end_s": end}
    if start is not None and end is not None and not end > start:
        r.add_issue("end_s", f"must be > start_s = {start:g}, got {end:g}")
    elif start is not None and end is not None and dt is not None and end - start < dt:
        r.add_issue(
            "end_s",
            f"must be >= start_s + dt_s = {start + dt:g} (a window shorter than a plant step may act on none), "
            f"got {end:g}",
        )
    if kind == "wrench_window":
        spec["torque_B_Nm"] = r.vector("torque_B_Nm", 3, (0.0, 0.0, 0.0))
        spec["force_B_N"] = r.vector("force_B_N", 3, (0.0, 0.0, 0.0))
        spec["ramp_s"] = r.number("ramp_s", 0.0, ge=0.0)
        spec["gust_fraction"] = r.number("gust_fraction", 0.0, ge=0.0, le=10.0)
        spec["gust_bandwidth_hz"] = r.number("gust_bandwidth_hz", 1.0, gt=0.0)
    elif kind == "push":
        spec["torque_B_Nm"] = r.vector("torque_B_Nm", 3)
    elif kind == "wind_steady":
        spec["velocity_W_mps"] = r.vector("velocity_W_mps", 3)
        spec["ramp_s"] = r.number("ramp_s", 0.0, ge=0.0)
    elif kind == "wind_gust":
        spec["velocity_W_mps"] = r.vector("velocity_W_mps", 3)
    elif kind == "wind_dryden":
        spec["mean_W_mps"] = r.vector("mean_W_mps", 3, (0.0, 0.0, 0.0))
        spec["sigma_mps"] = r.vector("sigma_mps", 3, ge=0.0, le=DRYDEN_SIGMA_MAX_MPS)
        spec["length_scale_m"] = r.vector("length_scale_m", 3, ge=DRYDEN_LENGTH_M[0], le=DRYDEN_LENGTH_M[1])
        spec["airspeed_mps"] = r.number("airspeed_mps", ge=DRYDEN_AIRSPEED_MPS[0], le=DRYDEN_AIRSPEED_MPS[1])
        spec["ramp_s"] = r.number("ramp_s", 0.0, ge=0.0)
    amplitude = _AMPLITUDE_KEYS.get(kind, ())
    if amplitude and all(spec.get(k) is not None for k in amplitude):
        if not any(any(v != 0.0 for v in spec[k]) for k in amplitude):
            also = f" (as is {amplitude[1]})" if len(amplitude) > 1 else ""
            r.add_issue(amplitude[0], f"is zero{also}: the {kind} would never act")
    r.finish()
    if kind is None or any(v is None for v in spec.values()):
        return None
    return spec


_AMPLITUDE_KEYS = {
    "wrench_window": ("torque_B_Nm", "force_B_N"),
    "push": ("torque_B_Nm",),
    "wind_steady": ("velocity_W_mps",),
    "wind_gust": ("velocity_W_mps",),
    "wind_dryden": ("mean_W_mps", "sigma_mps"),
}
"""The keys of each disturbance of which at least one item must be nonzero for it to act."""


def build_disturbances(specs: tuple[dict[str, Any], ...]) -> DisturbanceSet:
    """Fresh disturbance objects from validated specs."""
    members = []
    for s in specs:
        kind = s["type"]
        if kind == "wrench_window":
            members.append(
                WrenchWindow(
                    s["torque_B_Nm"],
                    s["force_B_N"],
                    s["start_s"],
                    s["end_s"],
                    s["ramp_s"],
                    s["gust_fraction"],
                    s["gust_bandwidth_hz"],
                )
            )
        elif kind == "push":
            members.append(Push(s["torque_B_Nm"], s["start_s"], s["end_s"]))
        elif kind == "wind_steady":
            members.append(SteadyWind(s["velocity_W_mps"], s["start_s"], s["end_s"], s["ramp_s"]))
        elif kind == "wind_gust":
            members.append(GustWind(s["velocity_W_mps"], s["start_s"], s["end_s"]))
        else:
            members.append(
                DrydenWind(
                    s["mean_W_mps"],
                    s["sigma_mps"],
                    s["length_scale_m"],
                    s["airspeed_mps"],
                    s["start_s"],
                    s["end_s"],
                    s["ramp_s"],
                )
            )
    return DisturbanceSet(members)


def _sitl_defaults(table: dict[str, Any]) -> dict[str, Any]:
    """An ArduPilot SITL scenario (``[sitl]``, no ``[controller]``: ArduPilot is the controller)
    read with a placeholder controller and set point, which nothing uses (``is_sitl_only``)."""
    t = copy.deepcopy(table)
    t["controller"] = {"kind": "cascaded_pid"}
    if "reference" not in t and "trajectory" not in t:
        t["reference"] = {"altitude_m": 0.0}
    return t


def is_sitl_only(scenario: Scenario) -> bool:
    """Whether the scenario is for ArduPilot SITL only (a ``[sitl]`` table and no
    ``[controller]``): ``tricopter sitl`` serves it, ``tricopter run`` refuses it."""
    return scenario.sitl is not None and "controller" not in scenario.table


_ARDUPILOT_CONTROLS = "ArduPilot is the controller (fly it with its modes, missions or GUIDED commands over MAVLink)"


def _sitl_cross_check(r: TableReader, table: dict[str, Any], mount_name: str | None) -> None:
    """What a scenario with ``[sitl]`` (``table`` as written) asks for that ArduPilot SITL never does.

    A test-bed mount is refused (ArduPilot flies the vehicle free). In an ArduPilot-only scenario
    (no ``[controller]``) flight sensors, an ``[estimator]``, a ``[trajectory]``, ``[position_control]``
    and ``[reference]`` steps are refused (nothing would use them); a plain ``[reference]``, test-bed
    ``[sensors]`` and ``[metrics]`` are warned of. A scenario with a ``[controller]`` is flown by
    ``tricopter run`` too, which uses them (``tricopter sitl`` warns of what it leaves out)."""
    if mount_name == "testbed":
        r.add_issue(
            "mount",
            "must be 'free' in a scenario with [sitl] (ArduPilot flies the vehicle free; the test bed's mount would "
            "hold it), got 'testbed'",
        )
    if "controller" in table:
        return
    where = "in an ArduPilot SITL scenario"
    sensors = table.get("sensors")
    if isinstance(sensors, dict) and sensors.get("kind") == "flight":
        r.add_issue(
            "sensors.kind",
            f"'flight' is not used {where}: ArduPilot simulates its own sensors from the state the bridge sends "
            "(their noise is its SIM_* parameters); remove [sensors]",
        )
    elif "sensors" in table:
        r.warn("sensors", f"is not used {where}: ArduPilot simulates its own sensors from the state the bridge sends")
    if "estimator" in table:
        r.add_issue("estimator", f"is not used {where}: ArduPilot runs its own estimator (EKF3); remove [estimator]")
    if "trajectory" in table:
        r.add_issue("trajectory", f"is not flown {where}: {_ARDUPILOT_CONTROLS}; remove [trajectory]")
    if "position_control" in table:
        r.add_issue("position_control", f"is not used {where}: {_ARDUPILOT_CONTROLS} with its own gains; remove it")
    reference = table.get("reference")
    if isinstance(reference, dict) and "steps" in reference:
        r.add_issue("reference.steps", f"are not flown {where}: {_ARDUPILOT_CONTROLS}; remove them")
    elif "reference" in table:
        r.warn("reference", f"is not used {where}: {_ARDUPILOT_CONTROLS}")
    if "metrics" in table:
        r.warn("metrics", f"is not used {where}: the bridge's flight keeps the default metrics")


def scenario_from_table(
    table: dict[str, Any],
    *,
    base_dir: str | Path = ".",
    source: str = "",
    overrides: dict[str, tuple[str, Any]] | None = None,
) -> Scenario:
    """Validate a parsed scenario table.

    Parameters
    ----------
    table : dict
        The parsed TOML document.
    base_dir : path
        Directory that relative vehicle ``file`` paths are resolved against.
    source : str
        Name of the file, for messages.
    overrides : dict of str to (str, value), optional
        Top-level keys replaced from elsewhere, ``key -> (option, value)``, e.g.
        ``{"duration_s": ("--duration", 1.0)}``: the file's own value is checked as written, then
        the override with the same range, its problems naming the option.

    Raises
    ------
    ScenarioError
        Listing every problem, each with its key path, value and allowed range.
    """
    issues: list[ValidationIssue] = []
    base = Path(base_dir)
    as_written = table
    if isinstance(table.get("sitl"), dict) and "controller" not in table:
        table = _sitl_defaults(table)
    r = TableReader(table, "", issues, overrides)
    r.string("description", "")
    duration = r.number("duration_s", gt=0.0, le=1e6)
    dt = r.number("dt_s", 1e-3, ge=MIN_DT_S, le=0.1)
    rate = r.number("control_rate_hz", 500.0, ge=MIN_CONTROL_RATE_HZ, le=MAX_CONTROL_RATE_HZ)
    seed = r.integer("seed", 0, ge=0)
    mount_name = r.string("mount", "free", choices=tuple(_MOUNTS))
    if r.has("backend"):
        r.raw("backend")
        r.add_issue(
            "backend",
            "is no longer a key: the readable (python) and compiled (numba) backends were replaced by one "
            f"compiled implementation that every run uses; remove it (got {table.get('backend')!r})",
        )
    if dt is not None and rate is not None:
        try:
            n_sub = substeps_for(dt, rate)
        except ValueError:
            r.add_issue(
                "dt_s",
                f"must divide the control period 1/control_rate_hz = {1.0 / rate:g} s "
                f"(control_rate_hz = {rate:g}), got {dt:g}",
            )
        else:
            if n_sub > MAX_SUBSTEPS:
                r.add_issue(
                    "control_rate_hz",
                    f"must be >= {1.0 / (MAX_SUBSTEPS * dt):g} Hz for dt_s = {dt:g}: a control period holds at "
                    f"most {MAX_SUBSTEPS:,} plant steps (Ctrl-C and progress act between periods), got "
                    f"{rate:g} Hz ({n_sub:,} steps)",
                )
    if duration is not None and rate is not None:
        periods = duration * rate
        if round(periods) < 1 or abs(periods - round(periods)) > 1e-9 * max(1.0, periods):
            r.add_issue(
                "duration_s",
                f"must be a whole number (>= 1) of control periods 1/control_rate_hz = {1.0 / rate:g} s, "
                f"got {duration:g} ({periods:g} periods)",
            )

    vehicle = _read_vehicle_ref(r.table("vehicle", required=True), base, "vehicle")

    c = r.table("controller", required=True)
    kind = c.string("kind", choices=tuple(sorted(CONTROLLER_KINDS)))
    if c.has("model"):
        model = _read_vehicle_ref(c.table("model"), base, "controller.model")
    elif vehicle is None:
        model = None  # the vehicle's own problems are already reported
    else:
        # documented default: the vehicle's preset or file WITHOUT the vehicle's overrides
        v_tab = table.get("vehicle") if isinstance(table.get("vehicle"), dict) else {}
        base_ref = {k: v for k, v in v_tab.items() if k in ("preset", "file")}
        model = _read_vehicle_ref(TableReader(base_ref, "controller.model", issues), base, "controller.model")
    # documented default: the published design on the test bed, the free-flight one in free flight
    design = c.string("design", "paper" if mount_name == "testbed" else "free_flight", choices=DESIGNS)
    config = None
    if kind is not None and design is not None:
        config = CONTROLLER_KINDS[kind].read_config(c, design)
    c.finish()

    end = (duration, r.where("duration_s"))
    initial = _read_initial(r.table("initial"))
    trajectory = position_gains = None
    if r.has("trajectory"):
        start = initial.position_m if initial is not None else None
        trajectory_table = r.table("trajectory")
        trajectory = read_trajectory(trajectory_table, duration, start)
        known = kind is not None and design is not None
        bandwidth = CONTROLLER_KINDS[kind].position_bandwidth(design) if known else PositionGains.bandwidth_hz
        position_gains = read_position_gains(r.table("position_control"), bandwidth)
        if r.has("reference"):
            r.add_issue(
                "reference", "cannot be given together with [trajectory] (the position loop makes the set points)"
            )
            r.skip("reference")
        if mount_name is not None and mount_name != "free":
            r.add_issue("trajectory", f"needs mount = 'free' (the vehicle must be able to move), got {mount_name!r}")
        reference = None
        if trajectory is not None:
            p0 = trajectory.at(0.0)
            reference = SetpointSchedule([0.0, 0.0, p0[12], p0[2]])
    else:
        if r.has("position_control"):
            r.add_issue("position_control", "is used only with a [trajectory]")
            r.skip("position_control")
        reference = _read_reference(r.table("reference", required=True), end)
    sensors = read_sensors(r.table("sensors"), rate, dt, duration)
    estimator = read_estimator(r.table("estimator"), sensors, duration)
    disturbances = [_read_disturbance(d, end, dt) for d in r.tables("disturbances")]

    sitl = read_sitl(r.table("sitl")) if r.has("sitl") else None
    t = r.table("termination")
    max_tilt = t.number("max_tilt_deg", 80.0, gt=0.0, le=180.0)
    impact = t.number("ground_impact_speed_mps", 1.0, gt=0.0)
    ground = t.number("ground_z_m", 0.0)
    t.finish()
    m = r.table("metrics")
    # documented default: 5 s, or 0 for runs of 5 s or less
    default_from = 5.0 if duration is None or duration > 5.0 else 0.0
    from_s = m.number("from_s", default_from, ge=0.0)
    if from_s is not None and duration is not None and rate is not None and not from_s <= duration - 1.0 / rate:
        m.add_issue(
            "from_s",
            f"must be <= duration_s - 1/control_rate_hz = {duration - 1.0 / rate:g} (at least one control period "
            f"to measure), got {from_s:g}",
        )
    m.finish()
    r.finish()
    if initial is not None and ground is not None and initial.position_m[2] < ground:
        issues.append(
            ValidationIssue(
                "initial.position_m",
                f"height must be >= termination.ground_z_m = {ground:g}, got {initial.position_m[2]:g}",
            )
        )
    if initial is not None and vehicle is not None and mount_name is not None and initial.actuators == "trim":
        try:
            trim(vehicle, _MOUNTS[mount_name])
        except ParameterError as exc:
            issues.extend(
                ValidationIssue(f"vehicle ({i.path})" if i.path else "vehicle", i.message) for i in exc.issues
            )
    if initial is not None and vehicle is not None and initial.actuators == "explicit":
        lo, hi = vehicle.rotor.speed_min_radps, vehicle.rotor.speed_max_radps
        if not all(lo <= w <= hi for w in initial.omega_radps):
            message = f"must be in [{lo:g}, {hi:g}], got {list(initial.omega_radps)}"
            issues.append(ValidationIssue("initial.omega_radps", message))
        tmax = math.degrees(vehicle.servo.tilt_max_rad)
        if abs(math.degrees(initial.tilt_rad)) > tmax:
            message = f"must be in [-{tmax:g}, {tmax:g}], got {math.degrees(initial.tilt_rad):g}"
            issues.append(ValidationIssue("initial.tilt_deg", message))

    if trajectory is not None and initial is not None and None not in (ground, impact, max_tilt, from_s):
        limits = (ground, impact, max_tilt)
        check_trajectory_in_scenario(
            trajectory_table, trajectory, initial.position_m, position_gains, vehicle, limits, from_s
        )

    if isinstance(as_written.get("sitl"), dict):
        _sitl_cross_check(r, as_written, mount_name)

    if len(disturbances) > MAX_DISTURBANCES:
        issues.append(ValidationIssue("disturbances", f"at most {MAX_DISTURBANCES} entries, got {len(disturbances)}"))
    if issues:
        raise ScenarioError(issues, source=source)
    for warning in r.warnings:  # a valid file's: what can be meant but will not do what it seems to
        warnings.warn(f"{source}: {warning}" if source else str(warning), stacklevel=2)
    return Scenario(
        vehicle=vehicle,
        controller_model=model,
        controller_kind=kind,
        controller_config=config,
        controller_design=design,
        mount=_MOUNTS[mount_name],
        sim=SimConfig(duration_s=duration, dt_s=dt, control_rate_hz=rate),
        seed=seed,
        reference=reference,
        initial=initial,
        sensors=sensors,
        disturbance_specs=tuple(disturbances),
        limits=TerminationLimits(max_tilt_rad=float(rad(max_tilt)), ground_impact_speed_mps=impact, ground_z_m=ground),
        metrics_from_s=from_s,
        table=copy.deepcopy(as_written),
        source=source,
        estimator=estimator,
        trajectory=trajectory,
        sitl=sitl,
        position_gains=position_gains if position_gains is not None else PositionGains(),
    )


def with_controller(table: dict[str, Any], kind: str) -> dict[str, Any]:
    """A scenario table flown by controller ``kind`` with its default gains and the same nominal
    ``[controller.model]`` (the table itself if it already uses ``kind``)."""
    ctrl = table.get("controller", {})
    if isinstance(ctrl, dict) and ctrl.get("kind") == kind:
        return table
    out = copy.deepcopy(table)
    out["controller"] = {"kind": kind}
    if isinstance(ctrl, dict) and "model" in ctrl:
        out["controller"]["model"] = copy.deepcopy(ctrl["model"])
    return out


CONTROLLER_FILE_TABLES = ("controller", "position_control")
"""What a controller file (``tricopter tune``'s ``tuned.toml``) may hold."""


def read_controller_file(path: str | Path, option: str = "--controller") -> dict[str, Any]:
    """A controller file's tables: ``[controller]`` (with its ``kind``) and optionally
    ``[position_control]``, as ``tricopter tune`` writes them.

    Raises
    ------
    ScenarioError
        The file cannot be read, holds another table, or has no ``[controller] kind`` (the
        problems name ``option`` and the key).
    """
    table = read_toml(Path(path))
    issues = []
    for key in table:
        if key not in CONTROLLER_FILE_TABLES:
            allowed = ", ".join(CONTROLLER_FILE_TABLES)
            issues.append(ValidationIssue(key, f"is not a table of a controller file (allowed: {allowed})"))
    ctrl = table.get("controller")
    if not isinstance(ctrl, dict):
        issues.append(ValidationIssue("controller", f"must be a table with a kind, got {ctrl!r}"))
    elif ctrl.get("kind") not in CONTROLLER_KINDS:
        issues.append(
            ValidationIssue("controller.kind", f"must be one of {sorted(CONTROLLER_KINDS)}, got {ctrl.get('kind')!r}")
        )
    if "position_control" in table and not isinstance(table["position_control"], dict):
        issues.append(ValidationIssue("position_control", f"must be a table, got {table['position_control']!r}"))
    if issues:
        raise ScenarioError(issues, source=f"{option} {path}")
    return table


def with_controller_file(table: dict[str, Any], tables: dict[str, Any]) -> dict[str, Any]:
    """A scenario table flown with a controller file's tables (:func:`read_controller_file`): its
    ``[controller]`` replaces the scenario's (the scenario's ``[controller.model]`` kept unless the
    file has its own), its ``[position_control]`` the scenario's."""
    out = copy.deepcopy(table)
    ctrl = copy.deepcopy(tables["controller"])
    own = table.get("controller")
    if "model" not in ctrl and isinstance(own, dict) and "model" in own:
        ctrl["model"] = copy.deepcopy(own["model"])
    out["controller"] = ctrl
    if "position_control" in tables:
        out["position_control"] = copy.deepcopy(tables["position_control"])
    return out


def load_scenario(
    path: str | Path,
    overrides: dict[str, tuple[str, Any]] | None = None,
    controller_file: str | Path | None = None,
) -> Scenario:
    """Read and validate a scenario file (relative vehicle files resolve from its directory).

    ``overrides`` replace top-level keys after the file itself is checked (see
    :func:`scenario_from_table`); ``controller_file`` replaces its controller
    (:func:`with_controller_file`)."""
    p = Path(path)
    table = read_toml(p)
    if controller_file is not None:
        table = with_controller_file(table, read_controller_file(controller_file))
    return scenario_from_table(table, base_dir=p.parent, source=str(path), overrides=overrides)
