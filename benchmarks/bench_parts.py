"""Time each part of the compiled control step on the jin2017 experiment (ns per call).

Run: ``.venv/bin/python benchmarks/bench_parts.py [--calls 200000]``. Prints JSON; nothing is asserted. Each part
is called in a compiled loop on a packed run record, so the numbers exclude Python overhead;
``tricopter bench`` times whole runs.
"""

from __future__ import annotations

import argparse
import json
import time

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
    CALLS = ap.parse_args().calls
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
    print(json.dumps({k: round(v, 1) for k, v in out.items()}, indent=2))


if __name__ == "__main__":
    main()
