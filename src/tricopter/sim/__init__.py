"""Scenarios, the simulation loop and results."""

from .results import SimResult
from .run import build_controller, initial_state, run_scenario
from .scenario import Scenario, load_scenario, scenario_from_table
from .simulator import SimConfig, Termination, TerminationLimits, simulate

__all__ = [
    "Scenario",
    "SimConfig",
    "SimResult",
    "Termination",
    "TerminationLimits",
    "build_controller",
    "initial_state",
    "load_scenario",
    "run_scenario",
    "scenario_from_table",
    "simulate",
]
