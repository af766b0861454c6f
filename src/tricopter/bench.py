"""``tricopter bench``: measured speed of what exists (issue 5 is in progress).

Everything is timed here, never asserted in a test. Keys follow the issue's ``--json`` schema;
a figure that the package cannot produce yet is ``null`` and listed under ``"missing"``.
"""

from __future__ import annotations

import resource
import subprocess
import sys
import time
from typing import Any

import numpy as np

__all__ = ["run_bench"]

_CONTROLLERS = ("adaptive_st", "hinf", "pid", "lqg", "cascaded_pid")


def _single_readable(controller: str, duration_s: float) -> float:
    """Control steps per second of the readable backend on the jin2017 experiment (the controller's
    design, e.g. the H∞ synthesis, is done before the clock starts)."""
    from .experiments.jin2017 import _default_scenario_path, experiment_table, shorten
    from .sim.scenario import build_controller, run_scenario, scenario_from_table

    table = experiment_table("adaptive_st")
    if controller != "adaptive_st":
        table["controller"] = {"kind": controller, "model": table["controller"]["model"]}
    shorten(table, duration_s)
    s = scenario_from_table(table, base_dir=_default_scenario_path().parent)
    ctrl = build_controller(s)
    t0 = time.perf_counter()
    run_scenario(s, controller=ctrl)
    return duration_s * s.sim.control_rate_hz / (time.perf_counter() - t0)


def _compiled_plant_steps(n: int) -> tuple[float, float]:
    """(control periods per second of the compiled plant alone: 2 RK4 substeps, first-call seconds)."""
    t0 = time.perf_counter()
    import numba as nb

    from .dynamics import trim
    from .fast import pack_vehicle, rk4_step_fast
    from .params import load_vehicle

    p = load_vehicle("jin2017")
    op = trim(p)
    x, u, pv = op.state.copy(), op.command.copy(), pack_vehicle(p)
    ext, out, work = np.zeros(9), np.empty(x.size), np.empty((5, x.size))
    rk4_step_fast(x, u, pv, ext, 1e-3, 0, out, work)
    first = time.perf_counter() - t0

    @nb.njit
    def loop(x, u, pv, ext, n, out, work):
        for _ in range(n):
            for _ in range(2):
                rk4_step_fast(x, u, pv, ext, 1e-3, 0, out, work)
                x[:] = out

    loop(x, u, pv, ext, 1, out, work)
    t0 = time.perf_counter()
    loop(x, u, pv, ext, n, out, work)
    return n / (time.perf_counter() - t0), first


def _cached_start_s() -> float:
    """Seconds for a fresh process to import the compiled plant and take one step (cache warm)."""
    code = (
        "import numpy as np;from tricopter.fast import rk4_step_fast, pack_vehicle;"
        "from tricopter.params import load_vehicle;p=load_vehicle('jin2017');x=np.zeros(17);x[6]=1;"
        "rk4_step_fast(x,np.zeros(4),pack_vehicle(p),np.zeros(9),1e-3,0,np.empty(17),np.empty((5,17)))"
    )
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-c", code], check=True)
    return time.perf_counter() - t0


def run_bench(quick: bool = False) -> dict[str, Any]:
    """Measure and return the benchmark figures (see the module docstring)."""
    duration = 2.0 if quick else 10.0
    single = {c: _single_readable(c, duration) for c in _CONTROLLERS}
    plant_rate, compile_s = _compiled_plant_steps(100_000 if quick else 1_000_000)
    cached = _cached_start_s()
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    return {
        "backend": "readable (numba closed loop not yet built)",
        "single_steps_per_s": single,
        "compiled_plant_only_steps_per_s": plant_rate,
        "batched_vehicle_steps_per_s": {"1": None, "100": None, "1000": None, "10000": None},
        "monte_carlo_1000x200s_wall_s": None,
        "peak_memory_mb_n10000": None,
        "peak_memory_mb_this_process": peak_mb,
        "compile_s": compile_s,
        "cached_start_s": cached,
        "missing": [
            "compiled controllers, sensors and disturbances (single_steps_per_s is the readable backend)",
            "batched engine (batched_vehicle_steps_per_s, monte_carlo_1000x200s_wall_s, peak_memory_mb_n10000)",
        ],
    }
