"""Scenarios, the simulation loop and results."""

from .results import SimResult
from .scenario import Scenario, load_scenario, run_scenario, scenario_from_table
from .simulator import SimConfig, Termination, TerminationLimits, simulate

__all__ = [
    "Scenario",
    "SimConfig",
    "SimResult",
    "Termination",
    "TerminationLimits",
    "load_scenario",
    "run_scenario",
    "scenario_from_table",
    "simulate",
]
