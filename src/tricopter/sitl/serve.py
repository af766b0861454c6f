"""``tricopter sitl SCENARIO``: serve a scenario's TRUE vehicle to ArduPilot and save the flight.

The scenario gives the vehicle, its initial state (on the ground at the home point, rotors idle,
unless it says otherwise), the disturbances and wind, the termination limits and the ``[sitl]``
table, which it must have (an empty one takes the defaults): a scenario without one was written
for ``tricopter run`` and is refused rather than served with a guessed mapping. Its
``[controller]`` table is not used (ArduPilot is the controller) and may be left out, and its
sensors neither (ArduPilot simulates its own from the state the bridge sends); a scenario that has
them for ``tricopter run`` too is served with a warning naming what the bridge leaves out (an
ArduPilot-only scenario that asks for them is refused by the scenario reader). The disturbances
act over the scenario's ``duration_s``; the physics goes on as long as ArduPilot sends frames.

:func:`save_flight` writes the segment that ended the flight at the top of the output directory
(its ``summary.json`` says how the whole flight ended and how many segments there were), earlier
kept ones in ``segment_N/``, figures for at most three of them (the first, the longest and the
last) and ``sitl.json``.
"""

from __future__ import annotations

import math
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ScenarioError, ValidationIssue
from ..params import read_toml
from ..references.setpoint import SetpointSchedule
from ..sensors.suite import SensorConfig
from ..sim.run import initial_state
from ..sim.scenario import Scenario, build_disturbances, scenario_from_table
from ..sim.simulator import SimConfig, pack_run, run_streams
from ..sim.sitl_table import SitlConfig
from .bridge import MAX_SEGMENTS, Bridge
from .pwm import pwm_record

__all__ = ["bridge_for", "load_sitl_scenario", "save_flight", "sitl_scenario_from_table"]

_HORIZON_S = 1e7  # the physics runs as long as the peer sends frames
_FIGURES = 3
"""Segments saved with figures: the first, the longest and the last (figures take seconds each;
the data of every kept segment is saved)."""
_LEFT_OUT = ("controller", "reference", "trajectory", "position_control", "sensors", "estimator", "metrics")
"""Tables of a scenario flown by ``tricopter run`` that the bridge does not use."""


def sitl_scenario_from_table(table: dict[str, Any], *, base_dir: str | Path = ".", source: str = "") -> Scenario:
    """A scenario for the bridge (:func:`~tricopter.sim.scenario.scenario_from_table`: with a
    ``[sitl]`` table the ``[controller]`` may be left out, as it is not used).

    Parameters
    ----------
    table : dict
        The parsed scenario file.
    base_dir : path
        Where relative vehicle files are found.
    source : str
        The file's name, for messages.

    Raises
    ------
    ScenarioError
        A scenario without a ``[sitl]`` table (written for ``tricopter run``: the bridge does not
        guess an actuator mapping), or any problem of the scenario itself.
    """
    if "sitl" not in table:
        issues = [
            ValidationIssue(
                "",
                "has no [sitl] table: tricopter sitl serves a scenario written for ArduPilot; add one (an empty "
                "[sitl] takes the defaults: motors on channels 1, 2, 4, the tail servo on 7; docs/sitl.md)",
            )
        ]
        if table.get("mount") == "testbed":
            issues.append(
                ValidationIssue("mount", "= 'testbed' cannot be flown by ArduPilot (it flies the vehicle free)")
            )
        raise ScenarioError(issues, source=source)
    scenario = scenario_from_table(table, base_dir=base_dir, source=source)
    left_out = [f"[{key}]" for key in _LEFT_OUT if key in table]
    if "controller" in table and left_out:
        warnings.warn(
            f"{source or 'the scenario'}: {', '.join(left_out)} are not used by tricopter sitl (ArduPilot is the "
            "controller and simulates its own sensors); they are for tricopter run",
            stacklevel=2,
        )
    return scenario


def load_sitl_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario file for ``tricopter sitl``."""
    p = Path(path)
    return sitl_scenario_from_table(read_toml(p), base_dir=p.parent, source=str(path))


def bridge_for(scenario: Scenario, address: str = "127.0.0.1", instance: int = 0, warm_up: bool = True) -> Bridge:
    """A :class:`~tricopter.sitl.bridge.Bridge` serving ``scenario``'s TRUE vehicle: every
    segment starts from its initial state with the same random streams (its seed).

    Parameters
    ----------
    scenario : Scenario
    address : str
        The address to listen on.
    instance : int
        ArduPilot's ``-I``: UDP ``9002 + 10 instance``.
    warm_up : bool
        Compile (or load) the frame step now; ``False`` leaves it to
        :meth:`~tricopter.sitl.bridge.Bridge.warm_up` (e.g. after the port is had).
    """
    sitl = scenario.sitl or SitlConfig()
    vehicle = scenario.vehicle
    x0 = initial_state(scenario)
    disturbances = build_disturbances(scenario.disturbance_specs)
    streams, _ = run_streams(np.random.default_rng(scenario.seed), len(disturbances.members))

    def make_run(rate_hz: int):
        frame_s = 1.0 / rate_hz
        n_sub = max(1, math.ceil(frame_s / scenario.sim.dt_s - 1e-9))
        config = SimConfig(duration_s=_HORIZON_S, dt_s=frame_s / n_sub, control_rate_hz=float(rate_hz))
        return pack_run(
            vehicle, SensorConfig.noiseless(), disturbances, SetpointSchedule([0.0, 0.0, 0.0, 0.0]), x0, config,
            streams.copy(), mount=scenario.mount, limits=scenario.limits,
        )  # fmt: skip

    record = pwm_record(sitl, vehicle.rotor.speed_max_radps, vehicle.servo.tilt_max_rad)
    bridge = Bridge(make_run, sitl, record, x0[:3], address=address, instance=instance)
    if warm_up:
        bridge.warm_up()
    return bridge


def save_flight(bridge: Bridge, scenario: Scenario, out: Path) -> list[Path]:
    """Save the flight (see the module docstring): the last segment's ``timeseries.parquet`` and
    ``summary.json`` in ``out``, each earlier kept one's in ``out/segment_N`` (``N`` its number
    among all the segments started), figures for the first, the longest and the last, and
    ``sitl.json`` (the bridge's counts and every kept segment).

    Every ``summary.json`` has a ``sitl`` entry: its segment's number, how many segments the flight
    had, how many were saved and how the whole flight ended.
    """
    import json

    from ..analysis.plots import save_figures
    from ..outputs import jsonable, write_text_atomic
    from ..sim.results import SUMMARY_FILE

    out.mkdir(parents=True, exist_ok=True)
    paths = []
    results = bridge.results()
    n = len(results)
    figures = set()
    if n:
        longest = max(range(n), key=lambda i: (results[i].t_s.size, -i))
        figures = {0, longest, n - 1}
    kept = []
    for i, (seg, result) in enumerate(zip(bridge.segments, results, strict=True)):
        directory = "." if i == n - 1 else f"segment_{seg.number}"
        where = out / directory if directory != "." else out
        r = result.with_metadata(seed=scenario.seed, scenario=scenario.table)
        r.save(where)
        summary = r.summary()
        summary["sitl"] = {
            "segment": seg.number,
            "segments": bridge.stats.segments_started,
            "segments_saved": n,
            "flight_termination_reason": bridge.termination,
        }
        write_text_atomic(where / SUMMARY_FILE, json.dumps(jsonable(summary), indent=2, allow_nan=False) + "\n")
        paths += [where / "timeseries.parquet", where / SUMMARY_FILE]
        drawn = i in figures and r.t_s.size >= 2
        if drawn:
            paths += save_figures(r, where)
        kept.append({
            "segment": seg.number, "directory": directory, "termination_reason": r.termination,
            "t_end_s": r.t_end_s, "rows": int(r.t_s.size), "frames": seg.k, "frame_rate_hz": seg.rate_hz,
            "figures": drawn,
        })  # fmt: skip
    info = {
        "termination_reason": bridge.termination,
        "segments": kept,
        "max_segments_kept": MAX_SEGMENTS,
        "figures": f"for at most {_FIGURES} segments: the first, the longest and the last kept",
        **bridge.stats.as_dict(),
        "address": bridge.address,
        "port": bridge.port,
    }
    (out / "sitl.json").write_text(json.dumps(jsonable(info), indent=2) + "\n")
    paths.append(out / "sitl.json")
    return paths
