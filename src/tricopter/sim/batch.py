"""Batched Monte Carlo: :func:`simulate_batch` flies many sampled vehicles of one scenario.

Run ``i`` of a batch is the scenario flown by a vehicle whose uncertain quantities are multiplied
by sampled factors (:data:`UNCERTAIN`), with its own simulation seed. The factors and the seed of
run ``i`` come only from ``(sweep seed, i)`` (:func:`sample_runs`), so any subset of runs — a
resumed sweep, a chunk on a Dask worker — gives the same rows as the whole batch in one go.

The scenario is packed once into a template :data:`~tricopter.sim.loop.RUN` record; everything per
run happens inside one compiled call per block of runs
(:func:`~tricopter.sim.batch_loop.batch_body`): the factors applied
to the true vehicle, sensors and disturbances, the derived quantities (inverse inertia,
reciprocals), the rigid-body check, the hover trim (compiled Newton), the run's random streams
seeded from its seed exactly as ``numpy.random.default_rng(seed)`` would spawn them, the initial
sensor drifts and disturbance states, the controller's reset, the flight and its online metrics.
Blocks go to threads (the kernels release the GIL), one per core. The controller is built once
from the scenario's NOMINAL model (it never sees the factors); each run starts from its reset
state. A vehicle the factors make unphysical, or unable to hover, gives an ``invalid_parameters``
row with the reason.

:func:`apply_factors` scales a :class:`~tricopter.sim.scenario.Scenario` the same way with
validated parameter objects (the reference the batch is tested against, and how an invalid row
gets its message).
"""

from __future__ import annotations

import dataclasses
import math
import threading
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from .._threads import one_blas_thread, usable_cores
from ..errors import ParameterError
from ..params import new_record, new_records
from ..sensors.flight import FlightSensorConfig
from ..sensors.suite import SensorConfig
from ..streams import entropy_words
from .batch_loop import DIST_CODE, FACTOR_CODE, SETUP_OK, UNCERTAIN, sample_runs_into
from .loop import GOING_ON, LOG_ROW, REASONS, RUN, rows_for
from .online_metrics import METRICS, MetricSpec, finalize_columns
from .results import SimResult
from .scenario import Scenario
from .simulator import extra_columns_of, pack_run

__all__ = [
    "BLOCKS_PER_WORKER",
    "BLOCK_PERIODS",
    "BLOCK_RUNS",
    "DISTRIBUTIONS",
    "UNCERTAIN",
    "BatchResult",
    "Uncertain",
    "apply_factors",
    "block_size",
    "sample_runs",
    "simulate_batch",
    "template_run",
]

DISTRIBUTIONS = ("uniform", "loguniform", "normal")


BLOCK_RUNS = (16, 1024)
"""Fewest and most runs of one compiled call of :func:`simulate_batch` (the block)."""
BLOCK_PERIODS = 16_384
"""Control periods a block should hold at least (about 25 ms of a core): short runs go in larger
blocks, so that the Python around each call (its records, its rows) is a small part."""
BLOCKS_PER_WORKER = 8
"""Blocks each worker gets at least: the last block to finish keeps the others idle at most for
about 1/8 of a worker's share."""


def block_size(n: int, workers: int, n_ctrl: int) -> int:
    """Runs per block for ``n`` runs of ``n_ctrl`` control periods on ``workers`` threads.

    1. ``ceil(BLOCK_PERIODS / n_ctrl)`` clamped to :data:`BLOCK_RUNS`;
    2. at most ``ceil(n / (BLOCKS_PER_WORKER workers))``, so that the workers finish together.
    """
    size = min(max(math.ceil(BLOCK_PERIODS / max(n_ctrl, 1)), BLOCK_RUNS[0]), BLOCK_RUNS[1])
    return max(1, min(size, math.ceil(n / (BLOCKS_PER_WORKER * workers))))


@dataclass(frozen=True)
class Uncertain:
    """One uncertain factor: ``uniform(low, high)``, ``loguniform(low, high)`` or ``normal(mean, std)``
    truncated to positive values."""

    name: str
    dist: str
    low: float = math.nan
    high: float = math.nan
    mean: float = math.nan
    std: float = math.nan

    def __post_init__(self) -> None:
        if self.name not in UNCERTAIN:
            raise ValueError(f"unknown uncertain quantity {self.name!r}; known: {sorted(UNCERTAIN)}")
        if self.dist not in DISTRIBUTIONS:
            raise ValueError(f"{self.name}: dist must be one of {DISTRIBUTIONS}, got {self.dist!r}")
        if self.dist == "normal":
            if not (self.std > 0.0 and self.mean - 5.0 * self.std > 0.0):
                raise ValueError(
                    f"{self.name}: normal factors need std > 0 and mean - 5 std > 0 (a factor must stay positive), "
                    f"got mean {self.mean:g}, std {self.std:g}"
                )
        elif not (0.0 < self.low <= self.high and math.isfinite(self.high)):
            raise ValueError(f"{self.name}: need 0 < low <= high, got low {self.low:g}, high {self.high:g}")

    def draw(self, rng: np.random.Generator) -> float:
        """One factor from ``rng``."""
        if self.dist == "uniform":
            return float(rng.uniform(self.low, self.high))
        if self.dist == "loguniform":
            return float(math.exp(rng.uniform(math.log(self.low), math.log(self.high))))
        while True:  # truncated at 0 (a factor must stay positive; mean - 5 std > 0 makes a redraw rare)
            f = float(rng.normal(self.mean, self.std))
            if f > 0.0:
                return f


def sample_runs(uncertain: tuple[Uncertain, ...], seed: int, indices) -> pd.DataFrame:
    """Factors and simulation seed of runs ``indices`` (columns ``run``, ``seed``, ``f_<name>``).

    Run ``i`` draws from ``SeedSequence(seed, spawn_key=(i,))`` only: first the factors in the
    order given (as :meth:`Uncertain.draw`), then its simulation seed
    (``Generator.integers(0, 2**63 - 1)``). Compiled (:func:`~tricopter.sim.batch_loop.sample_runs_into`:
    NumPy's generators value for value, ``tests/test_batch_sweep.py``), about a microsecond a run.
    """
    idx = np.asarray(indices, dtype=np.int64).reshape(-1)
    if idx.size and (idx.min() < 0 or idx.max() >= 2**32):
        raise ValueError(f"run indices must be in [0, 2**32), got {idx.min()}..{idx.max()}")
    dists = np.array([DIST_CODE[u.dist] for u in uncertain], dtype=np.int64)
    a = np.array([_first(u) for u in uncertain], dtype=float)
    b = np.array([_second(u) for u in uncertain], dtype=float)
    factors = np.zeros((idx.size, len(uncertain)))
    seeds = np.zeros(idx.size, dtype=np.int64)
    sample_runs_into(entropy_words(seed), dists, a, b, idx, factors, seeds)
    cols: dict[str, Any] = {"run": idx}
    for j, u in enumerate(uncertain):
        cols[f"f_{u.name}"] = factors[:, j]
    cols["seed"] = seeds
    return pd.DataFrame(cols, columns=["run", *(f"f_{u.name}" for u in uncertain), "seed"])


def _first(u: Uncertain) -> float:
    return {"uniform": u.low, "loguniform": math.log(u.low), "normal": u.mean}[u.dist]


def _second(u: Uncertain) -> float:
    return {"uniform": u.high, "loguniform": math.log(u.high), "normal": u.std}[u.dist]


# -- the factors, on validated objects (the reference) --------------------------------------------------------------
def _scale_vec(values, f: float) -> list[float]:
    return [float(v) * f for v in values]


def apply_factors(scenario: Scenario, factors: dict[str, float]) -> Scenario:
    """The scenario with its TRUE vehicle, sensors and disturbances scaled by ``factors``.

    Raises
    ------
    ParameterError
        If a scaled vehicle is not physical (e.g. inertia violating the triangle inequality).
    """
    v = scenario.vehicle
    changes: dict[str, Any] = {}
    J = np.array(v.inertia_kgm2, dtype=float)
    g, r, s = v.geometry, v.rotor, v.servo
    arm = {"l1_tail_m": g.l1_tail_m, "l2_lateral_m": g.l2_lateral_m, "l3_front_m": g.l3_front_m}
    sensor_f, torque_f, wind_f = 1.0, 1.0, 1.0
    for name, f in factors.items():
        if name not in UNCERTAIN:
            raise ValueError(f"unknown uncertain quantity {name!r}; known: {sorted(UNCERTAIN)}")
        f = float(f)
        if name == "thrust_coeff":
            changes["rotor.thrust_coeff_Ns2prad2"] = r.thrust_coeff_Ns2prad2 * f
        elif name == "reaction_coeff":
            changes["rotor.reaction_coeff_m"] = r.reaction_coeff_m * f
        elif name == "mass":
            changes["mass_kg"] = v.mass_kg * f
        elif name == "inertia":
            J = J * f
        elif name.startswith("inertia_"):
            sc = np.ones(3)
            sc["xyz".index(name[-1])] = math.sqrt(f)
            J = J * np.outer(sc, sc)
        elif name == "arms":
            arm = {k: val * f for k, val in arm.items()}
        elif name == "arm_tail":
            arm["l1_tail_m"] *= f
        elif name == "arm_lateral":
            arm["l2_lateral_m"] *= f
        elif name == "arm_front":
            arm["l3_front_m"] *= f
        elif name == "motor_tau":
            changes["rotor.time_constant_s"] = r.time_constant_s * f
        elif name == "servo_tau":
            changes["servo.time_constant_s"] = s.time_constant_s * f
        elif name == "sensor_noise":
            sensor_f = f
        elif name == "torque_disturbance":
            torque_f = f
        else:
            wind_f = f
    if not np.array_equal(J, np.array(v.inertia_kgm2, dtype=float)):
        changes["inertia_kgm2"] = J.tolist()
    for k, val in arm.items():
        if val != getattr(g, k):
            changes[f"geometry.{k}"] = val
    vehicle = v.replace(**changes) if changes else v
    sensors = scenario.sensors
    if sensor_f != 1.0 and isinstance(sensors, FlightSensorConfig):
        sensors = sensors.scaled(sensor_f)
    elif sensor_f != 1.0:
        sensors = SensorConfig(
            **{
                k: (val if k.endswith("tau_s") else val * sensor_f)
                for k, val in dataclasses.asdict(scenario.sensors).items()
            }
        )
    specs = []
    for spec in scenario.disturbance_specs:
        spec = dict(spec)
        for key in ("torque_B_Nm", "force_B_N"):
            if key in spec:
                spec[key] = _scale_vec(spec[key], torque_f)
        for key in ("velocity_W_mps", "mean_W_mps", "sigma_mps"):
            if key in spec:
                spec[key] = _scale_vec(spec[key], wind_f)
        specs.append(spec)
    return dataclasses.replace(scenario, vehicle=vehicle, sensors=sensors, disturbance_specs=tuple(specs))


@dataclass
class BatchResult:
    """Rows of a batch and, if asked, decimated trajectories.

    Attributes
    ----------
    rows : pandas.DataFrame
        One row per run: ``run``, ``seed``, the factors ``f_<name>``, ``termination``, ``t_end_s``,
        ``error`` and the metric columns of the :class:`MetricSpec`.
    trajectories : dict of int to SimResult, optional
        Run -> its decimated trajectory.
    """

    rows: pd.DataFrame
    trajectories: dict[int, SimResult] | None = None


def template_run(scenario: Scenario, *, metric_spec: MetricSpec | None = None, signal_names=()) -> np.record:
    """The scenario packed once as a RUN record: the nominal truth, its streams zero (each run seeds
    its own, :func:`~tricopter.sim.batch_loop.setup_run`); what a batch and the RL environments
    copy for every run or episode."""
    from .run import initial_state
    from .scenario import build_disturbances

    return pack_run(
        scenario.vehicle,
        scenario.sensors,
        build_disturbances(scenario.disturbance_specs),
        scenario.reference,
        _initial_pose(scenario, initial_state),
        scenario.sim,
        np.zeros_like(new_record(RUN).streams),
        mount=scenario.mount,
        limits=scenario.limits,
        metric_spec=metric_spec,
        signal_names=tuple(signal_names),
        strict_signals=False,
        estimator=scenario.estimator,
        trajectory=scenario.trajectory,
        position_gains=scenario.position_gains,
        nominal_model=scenario.controller_model,
    )


def _initial_pose(scenario: Scenario, initial_state) -> np.ndarray:
    """The initial state; with trimmed actuators the nominal trim is replaced per run, so a nominal
    vehicle that cannot hover does not stop the batch here."""
    if scenario.initial.actuators != "trim":
        return initial_state(scenario)
    try:
        return initial_state(scenario)
    except ParameterError:
        from ..state import make_state

        ic = scenario.initial
        return make_state(ic.position_m, ic.velocity_mps, ic.euler_rad, ic.body_rate_radps)


def simulate_batch(
    scenario: Scenario,
    runs: pd.DataFrame,
    *,
    metric_spec: MetricSpec | None = None,
    workers: int | None = None,
    stride: int = 0,
    progress: Callable[[int], None] | None = None,
) -> BatchResult:
    """Fly every run of ``runs`` (from :func:`sample_runs`).

    Parameters
    ----------
    scenario : Scenario
        The base scenario (its truth is scaled per run; its controller is built once).
    runs : pandas.DataFrame
        Columns ``run``, ``seed`` and ``f_<name>`` factors.
    metric_spec : MetricSpec, optional
        Default: every channel over ``[metrics.from_s, end]``.
    workers : int, optional
        Threads, one core each (default: the cores this process may use); BLAS runs on one
        thread meanwhile, so ``workers`` is the number of cores the batch takes.
    stride : int
        0: no trajectories; k: keep every k-th control period of every run.
    progress : callable, optional
        Called with the number of runs finished so far.

    Returns
    -------
    BatchResult
    """
    from .kernels import batch_for
    from .run import build_controller

    if workers is not None and not (isinstance(workers, int) and workers >= 1):
        raise ValueError(f"workers must be an integer >= 1 (or None for every core), got {workers!r}")
    if not (isinstance(stride, int) and stride >= 0):
        raise ValueError(f"stride must be an integer >= 0 (0: no trajectories), got {stride!r}")
    spec = metric_spec or MetricSpec(
        windows={"all": (scenario.metrics_from_s, math.inf)}, position=scenario.trajectory is not None
    )
    workers = workers or usable_cores()
    controller = build_controller(scenario)
    kernel = batch_for(controller)
    if kernel is None:
        raise TypeError(f"a batch needs a compiled controller kind; {type(controller).__name__} is not one")
    factor_cols = [c for c in runs.columns if c.startswith("f_")]
    codes = np.array([FACTOR_CODE[c[2:]] for c in factor_cols], dtype=np.int64)
    factors = np.ascontiguousarray(runs[factor_cols].to_numpy(dtype=float)).reshape(len(runs), len(codes))
    seeds = np.ascontiguousarray(runs["seed"].to_numpy(dtype=np.int64))
    n = len(runs)
    with one_blas_thread():
        template = template_run(scenario, metric_spec=spec, signal_names=controller.signal_names)
        n_rows = rows_for(int(template.n_ctrl), stride) if stride > 0 else 0
        n_sig = len(controller.signal_names)
        logs = new_records(LOG_ROW, n * n_rows).reshape(n, n_rows)
        sig_logs = np.zeros((n, n_rows, n_sig))
        status = np.zeros(n, dtype=np.int64)
        reasons = np.full(n, GOING_ON, dtype=np.int64)
        t_end = np.zeros(n)
        rows_written = np.zeros(n, dtype=np.int64)
        # the metrics are finalised block by block: a run's record (METRICS, 8.5 kB) lives only as
        # long as its block, so memory stays flat in n beyond the blocks in flight
        metric_cols = {k: np.full(n, math.nan) for k in finalize_columns(spec, new_records(METRICS, 1))}
        trim_actuators = scenario.initial.actuators == "trim"
        altitude = 1.0  # of the trim state; the dynamics do not depend on it
        done = [0]
        lock = threading.Lock()

        def block(i0: int, i1: int) -> None:
            scratch = new_records(RUN, 1)
            cs_copy = new_records(controller.state.dtype, 1)
            cs_copy[0] = controller.state
            cs = cs_copy[0]
            sig = np.zeros(n_sig)
            metrics = new_records(METRICS, i1 - i0)
            b = slice(i0, i1)  # the kernel sees the block's views, runs 0 .. i1 - i0
            kernel(
                template, scratch, controller.params, cs, sig, codes, factors[b], seeds[b], 0, i1 - i0,
                trim_actuators, altitude, stride, logs[b], sig_logs[b], status[b], reasons[b], t_end[b],
                rows_written[b], metrics,
            )  # fmt: skip
            for name, values in finalize_columns(spec, metrics).items():
                metric_cols[name][b] = values
            with lock:
                done[0] += i1 - i0
                if progress is not None:
                    progress(done[0])

        size = block_size(n, workers, int(template.n_ctrl))
        blocks = [(i, min(n, i + size)) for i in range(0, n, size)]
        if workers == 1 or len(blocks) <= 1:
            for b in blocks:
                block(*b)
        else:
            pool = ThreadPoolExecutor(max_workers=workers)
            try:
                list(pool.map(lambda b: block(*b), blocks))
            except BaseException:
                # Ctrl-C (or a failing block): drop the queued blocks; at most `workers` finish
                pool.shutdown(wait=False, cancel_futures=True)
                raise
            pool.shutdown()
    outcome = (status, reasons, t_end, rows_written, metric_cols, logs, sig_logs)
    return _collect(scenario, runs, spec, controller, outcome, stride, extra_columns_of(template))


def _collect(scenario, runs, spec, controller, outcome, stride, extra_columns):
    """The rows of a batch, built column by column: the runs' own columns, how each ended and its
    metrics (finalised per block, :func:`~tricopter.sim.online_metrics.finalize_columns`); only
    the rare invalid runs and the trajectories asked for are worked through one by one."""
    status, reasons, t_end, rows_written, metric_cols, logs, sig_logs = outcome
    if not len(runs):
        return BatchResult(rows=pd.DataFrame([]), trajectories={} if stride > 0 else None)
    ok = status == SETUP_OK
    columns = {c: runs[c].to_numpy() for c in runs.columns}
    termination = np.asarray(REASONS, dtype=object)[reasons]
    termination[~ok] = "invalid_parameters"
    error = np.full(len(runs), "", dtype=object)
    factor_cols = [c for c in runs.columns if c.startswith("f_")]
    for j in np.flatnonzero(~ok):
        error[j] = _why_invalid(scenario, {c: columns[c][j] for c in runs.columns}, factor_cols)
    columns.update(termination=termination, t_end_s=np.where(ok, t_end, 0.0), error=error)
    for name, values in metric_cols.items():
        columns[name] = np.where(ok, values, math.nan)
    trajectories: dict[int, SimResult] = {}
    if stride > 0:
        for j in np.flatnonzero(ok):
            trajectories[int(columns["run"][j])] = _trajectory(
                logs[j], sig_logs[j], int(rows_written[j]), controller, reasons[j], t_end[j], extra_columns
            )
    return BatchResult(rows=pd.DataFrame(columns), trajectories=trajectories if stride > 0 else None)


def _trajectory(log, sig_log, n_rows, controller, reason, t_end, extra_columns) -> SimResult:
    log, sig_log = log[:n_rows], sig_log[:n_rows]
    extra_names, extra_index = extra_columns
    return SimResult(
        t_s=np.ascontiguousarray(log["t_s"]),
        state=np.ascontiguousarray(log["state"]),
        measurement=np.ascontiguousarray(log["measurement"]),
        reference=np.ascontiguousarray(log["reference"]),
        command=np.ascontiguousarray(log["command"]),
        applied=np.ascontiguousarray(log["applied"]),
        external=np.ascontiguousarray(log["external"]),
        signals=np.ascontiguousarray(sig_log),
        signal_names=tuple(controller.signal_names),
        termination=REASONS[reason],
        t_end_s=float(t_end),
        extra=np.ascontiguousarray(log["extra"][:, extra_index]),
        extra_names=extra_names,
    )


def _why_invalid(scenario: Scenario, rec: dict, factor_cols: list[str]) -> str:
    """The message of a run whose vehicle is not physical or cannot hover (rare: worked out again
    with the validated objects)."""
    from ..dynamics.trim import trim

    try:
        variant = apply_factors(scenario, {c[2:]: rec[c] for c in factor_cols})
        trim(variant.vehicle, variant.mount)
    except ParameterError as exc:
        return str(exc)
    return "the hover trim did not converge for this vehicle"
