"""Speed of the readable (pure Python/numpy) path: plant derivative, RK4 step, closed-loop run.

Run: ``.venv/bin/python benchmarks/bench_readable.py``. Prints JSON; nothing is asserted.
"""

from __future__ import annotations

import json
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from tricopter.dynamics import Mount, derivatives, rk4_step, trim
from tricopter.params import load_vehicle
from tricopter.sim import load_scenario, run_scenario

ROOT = Path(__file__).resolve().parents[1]


def rate(fn, n: int) -> float:
    t0 = time.perf_counter()
    for _ in range(n):
        fn()
    return n / (time.perf_counter() - t0)


def main() -> None:
    params = load_vehicle("jin2017")
    op = trim(params, Mount.FREE)
    x, u, ext = op.state, op.command, np.zeros(9)
    out = {
        "derivatives_per_s": rate(lambda: derivatives(x, u, params, ext), 20000),
        "rk4_steps_per_s": rate(lambda: rk4_step(x, u, params, 1e-3, ext), 5000),
    }
    s = load_scenario(ROOT / "scenarios" / "hover_pid.toml")
    s = replace(s, sim=replace(s.sim, duration_s=10.0))
    t0 = time.perf_counter()
    run_scenario(s)
    wall = time.perf_counter() - t0
    out["closed_loop_control_steps_per_s"] = 10.0 * s.sim.control_rate_hz / wall
    out["closed_loop_realtime_factor"] = 10.0 / wall
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
