"""Time each part of the compiled control step on the jin2017 experiment (ns per call).

Run: ``.venv/bin/python benchmarks/bench_parts.py [--calls 200000] [--figure parts.png [--before old.json]]``.
Prints JSON; nothing is asserted. Each part is called in a compiled loop on a packed run record, so the numbers
exclude Python overhead; ``tricopter bench`` times whole runs. ``--figure`` draws a control step's time by part (the
test bed with the fan's gusts active, and the flight sensors through the ESKF), beside an earlier run's printed JSON
with ``--before``.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numba as nb
import numpy as np

from tricopter.allocation import allocate_core
from tricopter.bench import _experiment_scenario, _packed
from tricopter.control.channels import COLLECTIVE_BOOST
from tricopter.disturbances.models import sample_disturbances_into
from tricopter.dynamics.integrate import plant_step_into
from tricopter.estimation.estimator import estimate_output_into, estimator_step_into
from tricopter.references.setpoint import reference_into
from tricopter.sensors.flight import direct_measurement_into, sample_flight_into
from tricopter.sensors.suite import N_SENSOR_STREAMS, measure_into
from tricopter.sim.online_metrics import fold_sample_into
from tricopter.sim.run import build_controller
from tricopter.state import Q_WB


@nb.njit
def _measure(n, run):
    for _ in range(n):
        run.euler_memo[0] = np.nan  # the first reader of a period's state computes its angles
        measure_into(run.x, run.sensors, run.sensor_state, run.streams[:N_SENSOR_STREAMS], run.y, run.euler_memo)


@nb.njit
def _disturbances(n, run, t0):
    for k in range(n):
        t = t0 + 1e-3 * (k % 1000)
        members, states, streams = run.disturbances, run.disturbance_state, run.streams[N_SENSOR_STREAMS:]
        sample_disturbances_into(t, run.n_disturbances, members, states, streams, run.ext)


@nb.njit
def _reference(n, run):
    for k in range(n):
        reference_into(1e-3 * k, run.reference, run.ref)


@nb.njit
def _plant(n, run):
    x0 = run.x.copy()
    for _ in range(n):
        plant_step_into(run.x, run.u, run.vehicle, run.ext, run.dt_s, run.mount, run.ground_z_m, run.x_new, run.rk4)
        run.x[:] = x0


@nb.njit
def _metrics(n, run, sig):
    for k in range(n):
        fold_sample_into(
            run.metrics, 10.0 + 1e-3 * k, run.x, run.y, run.ref, sig, run.position_state.traj, run.euler_memo
        )


@nb.njit
def _flight_sensors(n, run, through_estimator):
    """``n`` control steps of the flight sensors (two plant steps each) at the run's frozen initial
    state, unaccelerated: their direct readings, or through the run's estimator and its output."""
    t = 0.0
    streams = run.streams[:N_SENSOR_STREAMS]
    for _ in range(n):
        for _ in range(2):
            t += run.dt_s
            new = sample_flight_into(run.flight, run.flight_state, streams, t, run.x, run.a_W, run.q_mid)
            if through_estimator:
                estimator_step_into(run.estimator, run.flight_state, new)
        if through_estimator:
            estimate_output_into(run.estimator, run.y)
        else:
            direct_measurement_into(run.flight, run.flight_state, run.y)


@nb.njit
def _allocate(n, mixer, demand, b, r):
    for _ in range(n):
        allocate_core(demand[0], demand[1], demand[2], demand[3], b, r, mixer, True, COLLECTIVE_BOOST)


def _controller_loop(update):
    @nb.njit
    def loop(n, run, cp, cs, sig):
        for _ in range(n):
            update(0.0, run.y, run.ref, cp, cs, run.u, sig)

    return loop


CALLS = 200_000

# a control step's parts: (label, key of the JSON, calls per control step); the ESKF is what the flight
# sensors through it add to their direct readings
_FLIGHT = "flight sensors per control step, direct readings"
_THROUGH = "flight sensors per control step, through the ESKF (100 Hz)"
STEPS = {
    "test bed, the fan's gusts on": [
        ("sensors", "sensors (18 normal draws)", 1),
        ("disturbances", "disturbances at the fan (gusts, 9 draws)", 2),
        ("plant (2 RK4 steps)", "plant step (RK4, normalise, ground)", 2),
        ("controller (adaptive_st)", "controller update (adaptive_st)", 1),
        ("metrics and reference", ("online metrics", "reference"), 1),
    ],
    "flight sensors + ESKF": [
        ("sensors", _FLIGHT, 1),
        ("ESKF", (_THROUGH, "-" + _FLIGHT), 1),
        ("plant (2 RK4 steps)", "plant step (RK4, normalise, ground)", 2),
        ("controller (adaptive_st)", "controller update (adaptive_st)", 1),
        ("metrics and reference", ("online metrics", "reference"), 1),
    ],
}


def _part_ns(result: dict, key, calls: int) -> float:
    keys = (key,) if isinstance(key, str) else key
    return calls * sum(-result[k[1:]] if k.startswith("-") else result[k] for k in keys)


def draw(path, now: dict, before: dict | None = None) -> None:
    """Stacked bars of a control step's parts (ns), for this run and an earlier one."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs = [("before", before), ("now", now)] if before else [("now", now)]
    labels = list(dict.fromkeys(label for parts in STEPS.values() for label, _, _ in parts))
    colors = dict(zip(labels, plt.get_cmap("tab10").colors, strict=False))
    fig, ax = plt.subplots(figsize=(8.0, 1.8 + 0.6 * len(STEPS) * len(runs)))
    rows, y = [], 0
    for parts in STEPS.values():
        for _, result in runs:
            left = 0.0
            for label, key, calls in parts:
                w = _part_ns(result, key, calls)
                ax.barh(y, w, left=left, color=colors[label], label=label if label not in rows else None)
                if label not in rows:
                    rows.append(label)
                left += w
            ax.text(left + 10, y, f"{left:.0f} ns", va="center", fontsize=8)
            y += 1
        y += 0.5
    ticks = [i + k * (len(runs) + 0.5) for k in range(len(STEPS)) for i in range(len(runs))]
    ax.set_yticks(ticks, [f"{step}: {name}" for step in STEPS for name, _ in runs], fontsize=8)
    ax.invert_yaxis()
    ax.set_xlabel("ns per 2 ms control step (compiled parts, no Python between calls)")
    ax.set_title("Where a control step's time goes (benchmarks/bench_parts.py)", fontsize=10)
    ax.legend(fontsize=7, ncols=3, loc="upper center", bbox_to_anchor=(0.4, -0.2), frameon=False)
    ax.set_xlim(0, 1.12 * ax.get_xlim()[1])
    ax.grid(axis="x", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def _ns(fn, *args, n=None) -> float:
    n = n or CALLS
    fn(10, *args)
    t0 = time.perf_counter()
    fn(n, *args)
    return (time.perf_counter() - t0) / n * 1e9


def main() -> None:
    global CALLS
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--calls", type=int, default=CALLS, help="calls of each part timed")
    ap.add_argument("--figure", type=Path, help="draw a control step's time by part into this PNG")
    ap.add_argument("--before", type=Path, help="an earlier run's printed JSON, drawn beside this one")
    args = ap.parse_args()
    if args.before is not None and args.figure is None:
        ap.error("--before needs --figure")
    before = json.loads(args.before.read_text()) if args.before is not None else None
    CALLS = args.calls
    out = {}
    s = _experiment_scenario("adaptive_st", 200.0)
    run = _packed(s, build_controller(s))
    run.u[:] = run.x[13:17]
    out["sensors (18 normal draws)"] = _ns(_measure, run)
    out["disturbances at the fan (gusts, 9 draws)"] = _ns(_disturbances, run, 80.0)
    out["reference"] = _ns(_reference, run)
    out["plant step (RK4, normalise, ground)"] = _ns(_plant, run)
    out["online metrics"] = _ns(_metrics, run, np.zeros(8))
    # the flight sensors (mocap 200 Hz, baro and magnetometer 50 Hz, IMU 500 Hz) per control step, and
    # the ESKF at its default 100 Hz: its share is what the second adds to the first
    for name, through in (("direct readings", False), ("through the ESKF (100 Hz)", True)):
        fl = _packed(_experiment_scenario("adaptive_st", 200.0, estimator="eskf"), build_controller(s))
        fl.a_W[:] = 0.0
        fl.q_mid[:] = fl.x[Q_WB]
        out[f"flight sensors per control step, {name}"] = _ns(_flight_sensors, fl, through)
    # the controllers at rest: the reference is what the sensors read (a static input with an error
    # winds the integrators up into a saturated mixer, whose path is slower and not a flight's)
    run.ref[:] = 0.0
    run.ref[0], run.ref[1], run.ref[2], run.ref[3] = run.y[0], run.y[1], run.y[2], run.y[8]
    run.y[3:6] = 0.0  # body rates
    run.y[9:12] = 0.0  # velocities
    for kind in ("adaptive_st", "hinf", "pid", "lqg", "cascaded_pid"):
        ctrl = build_controller(_experiment_scenario(kind, 200.0))
        sig = np.zeros(len(ctrl.signal_names))
        loop = _controller_loop(ctrl.kernels.update)
        out[f"controller update ({kind})"] = _ns(loop, run, ctrl.params, ctrl.state, sig)
    # the mixer alone: a hover's demand, and one beyond what the rotors can give (a saturated
    # mixer searches for the torques it can keep)
    mix = build_controller(_experiment_scenario("pid", 200.0)).params.mix
    b, r = mix.mixer.thrust_coeff_Ns2prad2, mix.mixer.reaction_ratio_Nms2prad2
    weight = mix.mass_kg * mix.gravity_mps2
    out["mixer, hover demand"] = _ns(_allocate, mix.mixer, np.array([0.0, 0.0, 0.0, weight]), b, r)
    out["mixer, saturated demand"] = _ns(_allocate, mix.mixer, np.array([2.0, -1.0, 0.5, 0.2 * weight]), b, r)
    result = {k: round(v, 1) for k, v in out.items()}
    if args.figure is not None:
        draw(args.figure, result, before)
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
