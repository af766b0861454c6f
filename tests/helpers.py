"""Scenarios the tests share: the Jin & Xian experiment compressed into a few seconds."""

from __future__ import annotations

import copy

from tricopter.experiments.jin2017 import _default_scenario_path, experiment_table, prune_after

KINDS = ("adaptive_st", "hinf", "pid", "lqg", "cascaded_pid")
ARRAYS = ("t_s", "state", "measurement", "reference", "command", "applied", "external", "signals")
BASE = _default_scenario_path().parent


def short_table(kind: str, duration_s: float = 4.0) -> dict:
    """The jin2017 experiment compressed into a few seconds: fan gusts at 1-2 s, a push at 2.5 s."""
    t = copy.deepcopy(experiment_table(kind))
    t["duration_s"] = duration_s
    t["metrics"] = {"from_s": 0.5}
    t["initial"]["position_m"] = [0.0, 0.0, 0.9]
    fan, push1, push2 = t["disturbances"]
    fan.update(start_s=1.0, end_s=2.0, ramp_s=0.2)
    push1.update(start_s=2.5, end_s=2.6)
    push2.update(start_s=3.0, end_s=3.1)
    prune_after(t, duration_s)  # what would start after a shorter run's end
    return t


def free_flight_table(kind: str) -> dict:
    """Free flight with every wind model, a yaw step with smoothing and altitude climb."""
    t = short_table(kind, 3.0)
    t["mount"] = "free"
    t["reference"]["steps"] = [{"time_s": 0.5, "yaw_deg": 20.0, "altitude_m": 1.3}]
    t["reference"]["smoothing_s"] = 0.2
    t["disturbances"] += [
        {"type": "wind_steady", "start_s": 0.2, "end_s": 2.8, "ramp_s": 0.3, "velocity_W_mps": [1.0, -0.5, 0.0]},
        {"type": "wind_gust", "start_s": 1.0, "end_s": 1.6, "velocity_W_mps": [0.0, 2.0, 0.3]},
        {
            "type": "wind_dryden",
            "start_s": 0.0,
            "end_s": 3.0,
            "mean_W_mps": [0.5, 0.0, 0.0],
            "sigma_mps": [0.4, 0.4, 0.2],
            "length_scale_m": [30.0, 30.0, 10.0],
            "airspeed_mps": 5.0,
        },
    ]
    return t


def signals_as_from_a_terminal() -> None:
    """``preexec_fn`` for a child that is sent SIGINT: the default handling a terminal gives it.

    A program started in the background by a script inherits SIGINT ignored and keeps it ignored,
    as tricopter does; CI may run the tests that way.
    """
    import signal

    signal.signal(signal.SIGINT, signal.SIG_DFL)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


def with_changes(table: dict, **changes) -> dict:
    """A deep copy of a scenario table with ``dotted.key = value`` changes (sub-tables created)."""
    t = copy.deepcopy(table)
    for dotted, value in changes.items():
        node = t
        parts = dotted.split(".")
        for part in parts[:-1]:
            node = node.setdefault(part, {})
        node[parts[-1]] = value
    return t


OPTIONAL_MODULES = {"tricopter.rl.sb3": "stable_baselines3"}
"""Modules of an optional extra that `make test` does not install, with the package they need."""


def optional_missing(module: str) -> bool:
    """Whether ``module`` needs an optional package that is not installed here."""
    import importlib.util

    need = OPTIONAL_MODULES.get(module)
    return need is not None and importlib.util.find_spec(need) is None
