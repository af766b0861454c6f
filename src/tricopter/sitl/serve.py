"""``tricopter sitl SCENARIO``: serve a scenario's TRUE vehicle to ArduPilot and save the flight.

The scenario gives the vehicle, its initial state (on the ground at the home point, rotors idle,
unless it says otherwise), the disturbances and wind, the termination limits and the ``[sitl]``
table; its ``[controller]`` table is not used (ArduPilot is the controller) and may be left out,
and its sensors neither (ArduPilot simulates its own from the state the bridge sends). The
disturbances act over the scenario's ``duration_s``; the physics goes on as long as ArduPilot
sends frames.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from ..params import read_toml
from ..references.setpoint import SetpointSchedule
from ..sensors.suite import SensorConfig
from ..sim.run import initial_state
from ..sim.scenario import Scenario, build_disturbances, scenario_from_table
from ..sim.simulator import SimConfig, pack_run, run_streams
from ..sim.sitl_table import SitlConfig
from .bridge import Bridge
from .pwm import pwm_record

__all__ = ["bridge_for", "load_sitl_scenario", "save_flight", "sitl_scenario_from_table"]

_HORIZON_S = 1e7  # the physics runs as long as the peer sends frames


def sitl_scenario_from_table(table: dict[str, Any], *, base_dir: str | Path = ".", source: str = "") -> Scenario:
    """A scenario for the bridge (:func:`~tricopter.sim.scenario.scenario_from_table`: with a
    ``[sitl]`` table the ``[controller]`` may be left out, as it is not used)."""
    return scenario_from_table(table, base_dir=base_dir, source=source)


def load_sitl_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario file for ``tricopter sitl``."""
    p = Path(path)
    return sitl_scenario_from_table(read_toml(p), base_dir=p.parent, source=str(path))


def bridge_for(scenario: Scenario, address: str = "127.0.0.1", instance: int = 0) -> Bridge:
    """A :class:`~tricopter.sitl.bridge.Bridge` serving ``scenario``'s TRUE vehicle: every
    segment starts from its initial state with the same random streams (its seed)."""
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
    bridge.warm_up()
    return bridge


def save_flight(bridge: Bridge, scenario: Scenario, out: Path) -> list[Path]:
    """Each segment's ``timeseries.parquet``, ``summary.json`` and figures (the first in ``out``,
    a later one, after a restart of the peer, in ``out/segment_N``) and ``sitl.json`` (the
    bridge's counts)."""
    import json

    from ..analysis.plots import save_figures
    from ..outputs import jsonable

    out.mkdir(parents=True, exist_ok=True)
    paths = []
    results = bridge.results()
    for i, result in enumerate(results):
        where = out if i == 0 else out / f"segment_{i + 1}"
        r = result.with_metadata(seed=scenario.seed, scenario=scenario.table)
        r.save(where)
        paths += [where / "timeseries.parquet", where / "summary.json"]
        if r.t_s.size >= 2:
            paths += save_figures(r, where)
    info = {
        "termination_reason": bridge.termination,
        "segments": [
            {"termination_reason": r.termination, "t_end_s": r.t_end_s, "rows": int(r.t_s.size)} for r in results
        ],
        **bridge.stats.as_dict(),
        "address": bridge.address,
        "port": bridge.port,
    }
    (out / "sitl.json").write_text(json.dumps(jsonable(info), indent=2) + "\n")
    paths.append(out / "sitl.json")
    return paths
