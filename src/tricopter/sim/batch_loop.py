"""The per-run setup of a batch and its loop, compiled: :func:`batch_body`.

Everything a run of a batch needs beyond the scenario's template record happens here, inside one
compiled call per block of runs: the sampled factors applied to the true vehicle, sensors and
disturbances (:func:`apply_factors_into`), the check that the vehicle is still physical
(:func:`physical_vehicle`), the derived quantities, the hover
trim, the run's random streams seeded from its seed (:func:`seed_run_streams`), the initial
sensor drifts and disturbance states, the controller's reset, and the flight. The Python side is
:mod:`tricopter.sim.batch`.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from ..disturbances.models import DRYDEN, GUST_WIND, PUSH, STEADY_WIND, WRENCH, reset_disturbances_into
from ..dynamics.trim import trim_core
from ..estimation.estimator import reset_estimator_into
from ..params import ARM_RANGE_M, INERTIA_RANGE_KGM2, LAG_RANGE_S, MASS_RANGE_KG, THRUST_COEFF_MAX
from ..sensors.flight import reset_flight_into, scale_flight_noise_into
from ..sensors.suite import N_SENSOR_STREAMS, reset_sensors_into
from ..state import OMEGA, TILT
from ..streams import bounded_uint64, next_double, seed_stream, standard_normal
from .loop import ESTIMATOR_STREAM, FLIGHT, GOING_ON, advance_body

__all__ = [
    "DIST_CODE",
    "FACTOR_CODE",
    "SETUP_NOT_PHYSICAL",
    "SETUP_NO_HOVER",
    "SETUP_OK",
    "UNCERTAIN",
    "apply_factors_into",
    "batch_body",
    "physical_vehicle",
    "refresh_derived",
    "rigid_body_inertia",
    "sample_runs_into",
    "seed_run_streams",
    "setup_run",
]

UNCERTAIN: dict[str, str] = {
    "thrust_coeff": "rotor thrust coefficient b (rotor.thrust_coeff_Ns2prad2)",
    "reaction_coeff": "reaction-torque coefficient c, so r = c b (rotor.reaction_coeff_m)",
    "mass": "mass (mass_kg)",
    "inertia": "the whole inertia matrix",
    "inertia_x": "inertia about B x: J <- S J S with S = diag(sqrt(f), 1, 1)",
    "inertia_y": "inertia about B y (as inertia_x)",
    "inertia_z": "inertia about B z (as inertia_x)",
    "arms": "all three arm lengths l1, l2, l3",
    "arm_tail": "tail arm l1",
    "arm_lateral": "lateral arm l2",
    "arm_front": "front arm offset l3",
    "motor_tau": "motor time constant",
    "servo_tau": "tilt-servo time constant",
    "sensor_noise": "every sensor noise level (white and drift; not the correlation times)",
    "torque_disturbance": "torques and forces of wrench_window and push disturbances",
    "wind": "wind velocities of wind_steady, wind_gust and wind_dryden (mean and sigma)",
}
"""Quantities a batch can sample, each as a multiplicative factor on the scenario's TRUE value."""
FACTOR_CODE = {name: i for i, name in enumerate(UNCERTAIN)}
(
    F_THRUST,
    F_REACTION,
    F_MASS,
    F_INERTIA,
    F_INERTIA_X,
    F_INERTIA_Y,
    F_INERTIA_Z,
    F_ARMS,
    F_ARM_TAIL,
    F_ARM_LATERAL,
    F_ARM_FRONT,
    F_MOTOR_TAU,
    F_SERVO_TAU,
    F_SENSOR_NOISE,
    F_TORQUE,
    F_WIND,
) = range(len(UNCERTAIN))

DIST_CODE = {"uniform": 0, "loguniform": 1, "normal": 2}
"""Codes of the factors' distributions in :func:`sample_runs_into`."""
_UNIFORM, _LOGUNIFORM, _NORMAL = 0, 1, 2
_SEED_MAX = np.uint64(2**63 - 2)  # integers(0, 2**63 - 1): [0, 2**63 - 2]


@nb.njit(cache=True)
def sample_runs_into(entropy, dists, a, b, indices, factors, seeds):
    """Run ``indices[k]``'s factors and simulation seed into ``factors[k]`` and ``seeds[k]``:
    drawn from ``default_rng(SeedSequence(seed, spawn_key=(i,)))`` (``entropy`` the seed's words)
    as :meth:`tricopter.sim.batch.Uncertain.draw` and ``Generator.integers(0, 2**63 - 1)`` draw
    them, value for value: factor ``j`` is ``a + (b - a) u`` (uniform), ``exp`` of that with ``a``,
    ``b`` the logs of the bounds (loguniform), or ``a + b n`` redrawn until positive (normal)."""
    key = np.zeros(1, dtype=np.uint64)
    s = np.zeros(4, dtype=np.uint64)
    for k in range(indices.shape[0]):
        key[0] = np.uint64(indices[k])
        seed_stream(entropy, key, s)
        for j in range(dists.shape[0]):
            if dists[j] == _NORMAL:
                f = a[j] + b[j] * standard_normal(s)
                while not f > 0.0:
                    f = a[j] + b[j] * standard_normal(s)
            else:
                f = a[j] + (b[j] - a[j]) * next_double(s)
                if dists[j] == _LOGUNIFORM:
                    f = math.exp(f)
            factors[k, j] = f
        seeds[k] = np.int64(bounded_uint64(s, _SEED_MAX))


# what the per-run setup reports
SETUP_OK, SETUP_NOT_PHYSICAL, SETUP_NO_HOVER = 0, 1, 2


@nb.njit(cache=True, error_model="numpy")
def apply_factors_into(run, codes, values):
    """Scale the run's TRUE vehicle, sensors and disturbances by ``values[j]`` for factor ``codes[j]``
    (as :func:`apply_factors`); the vehicle's derived quantities are left to :func:`refresh_derived`."""
    p = run.vehicle
    for j in range(codes.shape[0]):
        c, f = codes[j], values[j]
        if c == F_THRUST:
            p.thrust_coeff_Ns2prad2 = p.thrust_coeff_Ns2prad2 * f
        elif c == F_REACTION:
            p.reaction_coeff_m = p.reaction_coeff_m * f
        elif c == F_MASS:
            p.mass_kg = p.mass_kg * f
        elif c == F_INERTIA:
            for a in range(3):
                for b in range(3):
                    p.J_kgm2[a, b] = p.J_kgm2[a, b] * f
        elif c == F_INERTIA_X or c == F_INERTIA_Y or c == F_INERTIA_Z:
            axis = c - F_INERTIA_X
            sq = math.sqrt(f)
            for a in range(3):
                for b in range(3):
                    s = (sq if a == axis else 1.0) * (sq if b == axis else 1.0)
                    p.J_kgm2[a, b] = p.J_kgm2[a, b] * s
        elif c == F_ARMS:
            p.l1_tail_m = p.l1_tail_m * f
            p.l2_lateral_m = p.l2_lateral_m * f
            p.l3_front_m = p.l3_front_m * f
        elif c == F_ARM_TAIL:
            p.l1_tail_m = p.l1_tail_m * f
        elif c == F_ARM_LATERAL:
            p.l2_lateral_m = p.l2_lateral_m * f
        elif c == F_ARM_FRONT:
            p.l3_front_m = p.l3_front_m * f
        elif c == F_MOTOR_TAU:
            p.motor_tau_s = p.motor_tau_s * f
        elif c == F_SERVO_TAU:
            p.servo_tau_s = p.servo_tau_s * f
        elif c == F_SENSOR_NOISE and run.sensor_kind == FLIGHT:
            scale_flight_noise_into(run.flight, f)
        elif c == F_SENSOR_NOISE:
            sp = run.sensors
            for i in range(3):
                sp.attitude_sigma_rad[i] = sp.attitude_sigma_rad[i] * f
                sp.attitude_drive_rad[i] = sp.attitude_drive_rad[i] * f
                sp.gyro_sigma_radps[i] = sp.gyro_sigma_radps[i] * f
                sp.gyro_drive_radps[i] = sp.gyro_drive_radps[i] * f
            for i in range(sp.white.shape[0]):
                sp.white[i] = sp.white[i] * f
        elif c == F_TORQUE or c == F_WIND:
            for m in range(run.n_disturbances):
                d = run.disturbances[m]
                if c == F_TORQUE and (d.kind == WRENCH or d.kind == PUSH):
                    for i in range(6):  # force and torque slots
                        d.ext[i] = d.ext[i] * f
                elif c == F_WIND and (d.kind == STEADY_WIND or d.kind == GUST_WIND or d.kind == DRYDEN):
                    for i in range(6, 9):  # wind slots
                        d.ext[i] = d.ext[i] * f
                    if d.kind == DRYDEN:  # C is proportional to sigma
                        for a in range(3):
                            for k in range(2):
                                d.dryden_C[a, k] = d.dryden_C[a, k] * f


@nb.njit(cache=True)
def refresh_derived(p):
    """The inverse inertia and the reciprocals of a vehicle record whose parameters changed."""
    p.J_inv_per_kgm2[:, :] = np.linalg.inv(p.J_kgm2)
    p.inv_mass_per_kg = 1.0 / p.mass_kg
    p.inv_motor_tau_per_s = 1.0 / p.motor_tau_s
    p.inv_servo_tau_per_s = 1.0 / p.servo_tau_s


@nb.njit(cache=True)
def _within(x, bounds):
    return bounds[0] <= x <= bounds[1]  # false for NaN


@nb.njit(cache=True)
def physical_vehicle(p):
    """Whether a (scaled) vehicle record is within the physical ranges of a vehicle file
    (:data:`tricopter.params.MASS_RANGE_KG` and the rest) and its inertia one a rigid body can have."""
    if not (
        _within(p.mass_kg, MASS_RANGE_KG)
        and _within(p.l1_tail_m, ARM_RANGE_M)
        and _within(p.l2_lateral_m, ARM_RANGE_M)
        and _within(p.l3_front_m, ARM_RANGE_M)
        and _within(p.motor_tau_s, LAG_RANGE_S)
        and _within(p.servo_tau_s, LAG_RANGE_S)
        and 0.0 < p.thrust_coeff_Ns2prad2 <= THRUST_COEFF_MAX
        and 0.0 <= p.reaction_coeff_m < 1.0
    ):
        return False
    for a in range(3):
        if not _within(p.J_kgm2[a, a], INERTIA_RANGE_KGM2):
            return False
    eig = np.linalg.eigvalsh(p.J_kgm2)
    if not _rigid_body_moments(eig):
        return False
    return _within(eig[0], INERTIA_RANGE_KGM2) and _within(eig[2], INERTIA_RANGE_KGM2)


@nb.njit(cache=True, inline="always")
def _rigid_body_moments(eig):
    """Principal moments (ascending) a rigid body can have: positive and obeying the triangle
    inequality (as :mod:`tricopter.params` checks a vehicle file)."""
    return eig[0] > 0.0 and eig[0] + eig[1] >= eig[2] * (1.0 - 1e-9)


@nb.njit(cache=True)
def rigid_body_inertia(J):
    """Whether ``J`` is an inertia a rigid body can have: positive definite and its principal
    moments obeying the triangle inequality (as :mod:`tricopter.params` checks a vehicle file)."""
    return _rigid_body_moments(np.linalg.eigvalsh(J))


@nb.njit(cache=True)
def seed_run_streams(run, seed):
    """The run's streams as ``default_rng(seed)`` spawns them: the sensors' are its child 0's
    children 0-2 (the estimator's its child 3), disturbance member ``m``'s its child 1's child ``m``."""
    entropy = np.zeros(2, dtype=np.uint64)
    entropy[0] = np.uint64(seed & 0xFFFFFFFF)
    entropy[1] = np.uint64(seed >> 32)
    words = entropy[:2] if seed >> 32 else entropy[:1]
    key = np.zeros(2, dtype=np.uint64)
    for j in range(N_SENSOR_STREAMS):
        key[1] = np.uint64(j)
        seed_stream(words, key, run.streams[j])
    key[1] = np.uint64(N_SENSOR_STREAMS)
    seed_stream(words, key, run.streams[ESTIMATOR_STREAM])
    key[0] = np.uint64(1)
    for m in range(run.n_disturbances):
        key[1] = np.uint64(m)
        seed_stream(words, key, run.streams[N_SENSOR_STREAMS + m])


@nb.njit(cache=True)
def setup_run(run, codes, values, seed, trim_actuators, altitude_m):
    """Everything per run before its flight (see the module docstring); returns a ``SETUP_*``."""
    apply_factors_into(run, codes, values)
    if not physical_vehicle(run.vehicle):
        return SETUP_NOT_PHYSICAL
    refresh_derived(run.vehicle)
    if trim_actuators:
        ok, w1, w2, w3, tilt, _, _ = trim_core(run.vehicle, run.mount, altitude_m)
        if not ok:
            return SETUP_NO_HOVER
        run.x[OMEGA.start] = w1
        run.x[OMEGA.start + 1] = w2
        run.x[OMEGA.start + 2] = w3
        run.x[TILT.start] = tilt
    seed_run_streams(run, seed)
    if run.sensor_kind == FLIGHT:
        reset_flight_into(run.flight, run.flight_state, run.streams[:N_SENSOR_STREAMS], run.x)
        reset_estimator_into(run.estimator, run.streams[ESTIMATOR_STREAM], run.x, 0.0)
    else:
        reset_sensors_into(run.sensors, run.sensor_state, run.streams[:N_SENSOR_STREAMS])
    reset_disturbances_into(run.n_disturbances, run.disturbances, run.disturbance_state, run.streams[N_SENSOR_STREAMS:])
    return SETUP_OK


@nb.njit(cache=True, inline="always")
def batch_body(
    update, reset, template, scratch, cp, cs, sig, codes, factors, seeds, i0, i1, trim_actuators, altitude_m,
    stride, logs, sig_logs, status, reasons, t_end, rows, metrics,
):  # fmt: skip
    """Runs ``i0 <= i < i1`` of a batch with the compiled controller ``update``/``reset``: each
    starts from ``template`` (a RUN record) in ``scratch`` (a one-element RUN array), is set up
    (:func:`setup_run`), flown and its metrics stored in ``metrics[i]``; ``status[i]``,
    ``reasons[i]``, ``t_end[i]`` and ``rows[i]`` say how it went (``reasons`` -1 when not flown),
    and with ``stride > 0`` its log goes to ``logs[i]`` and ``sig_logs[i]``."""
    for i in range(i0, i1):
        scratch[0] = template
        run = scratch[0]
        status[i] = setup_run(run, codes, factors[i], seeds[i], trim_actuators, altitude_m)
        reasons[i] = GOING_ON
        if status[i] != SETUP_OK:
            continue
        reset(cp, cs)
        for k in range(sig.shape[0]):
            sig[k] = 0.0
        n = run.n_ctrl
        reason, t, row = advance_body(update, run, cp, cs, sig, 0, n, n, stride, logs[i], sig_logs[i], 0)
        reasons[i], t_end[i], rows[i] = reason, t, row
        metrics[i] = run.metrics
