"""Time each part of the compiled control step on the jin2017 experiment (ns per call).

Run: ``.venv/bin/python benchmarks/bench_fast_parts.py``. Prints JSON; nothing is asserted.
Each part is called in a compiled loop, so the numbers exclude Python overhead; ``tricopter bench``
times whole runs.
"""

from __future__ import annotations

import json
import time

import numba as nb
import numpy as np

from tricopter.bench import _experiment_scenario, _packed
from tricopter.fast.controllers import update_controller
from tricopter.fast.environment import measure_fast, reference_fast, sample_disturbances_fast
from tricopter.fast.plant import rk4_step_fast
from tricopter.sim.scenario import build_controller


@nb.njit
def _measure(n, x, sp, ss, a, b, c, y):
    for _ in range(n):
        measure_fast(x, sp, ss, a, b, c, y)


@nb.njit
def _disturbances(n, t0, nd, dp, ds, g, ext):
    for i in range(n):
        sample_disturbances_fast(t0 + i * 1e-5, nd, dp, ds, g, ext)


@nb.njit
def _reference(n, rp, ref):
    for i in range(n):
        reference_fast(i * 1e-3, rp, ref)


@nb.njit
def _controller(n, kind, y, ref, cp, cs, u, sig):
    for i in range(n):
        update_controller(kind, i * 2e-3, y, ref, cp, cs, u, sig)


@nb.njit
def _rk4(n, x, u, pv, ext, mount, out, work):
    for _ in range(n):
        rk4_step_fast(x, u, pv, ext, 1e-3, mount, out, work)
        for j in range(x.shape[0]):
            x[j] = out[j]


def _best_ns(fn, n: int, *args) -> float:
    fn(10, *args)
    best = np.inf
    for _ in range(5):
        t0 = time.perf_counter()
        fn(n, *args)
        best = min(best, time.perf_counter() - t0)
    return best / n * 1e9


def main() -> None:
    n = 200_000
    out = {}
    s = _experiment_scenario("adaptive_st")
    run = _packed(s, build_controller(s))
    y, ref, ext = np.zeros(12), np.zeros(12), np.zeros(9)
    out["measure_ns"] = _best_ns(_measure, n, run.x.copy(), run.sp, run.ss.copy(), *run.sgens, y)
    out["disturbances_inactive_ns"] = _best_ns(_disturbances, n, 0.0, run.n_dist, run.dp, run.ds.copy(), run.dgens, ext)
    out["disturbances_fan_active_ns"] = _best_ns(
        _disturbances, n, 75.0, run.n_dist, run.dp, run.ds.copy(), run.dgens, ext
    )
    out["reference_ns"] = _best_ns(_reference, n, run.rp, ref)
    y[8], ref[3] = 1.0, 1.0
    for kind in ("adaptive_st", "hinf", "pid", "lqg", "cascaded_pid"):
        sk = _experiment_scenario(kind)
        r = _packed(sk, build_controller(sk))
        out[f"controller_{kind}_fixed_y_ns"] = _best_ns(_controller, n, r.kind, y, ref, r.cp, r.cs.copy(), r.u, r.sig)
    u = run.u.copy()
    u[:] = [848.0, 848.0, 2132.0, -0.06]
    out["rk4_step_ns"] = _best_ns(_rk4, n, run.x.copy(), u, run.pv, np.zeros(9), 1, np.empty(17), np.empty((5, 17)))
    out["note"] = (
        "a control step is 2 RK4 steps + 1 measure + 2 disturbance samples + 1 controller update; "
        "controllers see one fixed measurement, so those with integrators wind up into mixer saturation "
        "(the allocation's bisection: their worst case)"
    )
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
