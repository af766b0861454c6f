"""Batched Monte Carlo on the compiled path: :func:`simulate_batch`.

Run ``i`` of a batch is one scenario flown by a vehicle whose uncertain quantities are multiplied
by sampled factors (:data:`UNCERTAIN`), with its own simulation seed. The factors and the seed of
run ``i`` come only from ``(sweep seed, i)`` (:func:`sample_runs`), so any subset of runs — a
resumed sweep, a chunk on a Dask worker — gives the same rows as the whole batch in one go.

The controller is built once from the scenario's NOMINAL model (it never sees the factors) and
shared; every run gets a copy of its state. Runs go through :func:`tricopter.fast.sim.advance`
in threads (it releases the GIL), keep only their online metrics (O(1) memory each) and,
optionally, a trajectory decimated to every ``stride``-th control period.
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
from ..sensors.suite import SensorConfig
from ..sim.scenario import Scenario, build_controller
from .controllers import pack_controller
from .online_metrics import MetricSpec, finalize, metric_columns
from .run import pack_scenario
from .sim import REASONS, log_width, rows_for

__all__ = [
    "DISTRIBUTIONS",
    "UNCERTAIN",
    "BatchResult",
    "Uncertain",
    "apply_factors",
    "sample_runs",
    "simulate_batch",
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

DISTRIBUTIONS = ("uniform", "loguniform", "normal")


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
    order given, then its simulation seed.
    """
    rows = []
    for i in np.asarray(indices, dtype=np.int64):
        rng = np.random.default_rng(np.random.SeedSequence(int(seed), spawn_key=(int(i),)))
        row: dict[str, Any] = {"run": int(i)}
        for u in uncertain:
            row[f"f_{u.name}"] = u.draw(rng)
        row["seed"] = int(rng.integers(0, 2**63 - 1))
        rows.append(row)
    cols = ["run", *(f"f_{u.name}" for u in uncertain), "seed"]
    return pd.DataFrame(rows, columns=cols)


def _scale_vec(values, f: float) -> list[float]:
    return [float(v) * f for v in values]


def apply_factors(scenario: Scenario, factors: dict[str, float]) -> Scenario:
    """The scenario with its TRUE vehicle, sensors and disturbances scaled by ``factors``.

    Raises
    ------
    ParameterError
        If a scaled vehicle is not physical (e.g. inertia violating the triangle inequality) or
        cannot hover within its limits.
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
    if sensor_f != 1.0:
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
        One row per run: ``run``, ``seed``, the factors ``f_<name>``, ``termination``, ``t_end_s``
        and the metric columns of the :class:`MetricSpec`.
    trajectories : dict of int to numpy.ndarray, optional
        Run -> log rows (columns of :data:`tricopter.fast.sim.LOG_COLUMNS`).
    """

    rows: pd.DataFrame
    trajectories: dict[int, np.ndarray] | None = None


def _prepare_controller(scenario: Scenario):
    controller = build_controller(scenario)
    controller.reset(np.random.default_rng(0))  # deterministic for every shipped kind
    return controller, pack_controller(controller)


def _one_run(scenario, controller, packed, spec, factors, seed, stride):
    row: dict[str, Any] = {}
    try:
        variant = apply_factors(scenario, factors)
        run = pack_scenario(
            variant,
            controller,
            np.random.default_rng(seed),
            metric_spec=spec,
            controller_packed=packed,
            strict_signals=False,
        )
    except ParameterError as exc:
        row = {"termination": "invalid_parameters", "t_end_s": 0.0, "error": str(exc)}
        row.update(dict.fromkeys(metric_columns(spec), math.nan))
        return row, None
    log = np.empty((rows_for(run.n_ctrl, stride), log_width(run.sig.size)))
    with np.errstate(all="ignore"):
        reason, t_end, n_rows = run.advance(0, run.n_ctrl, stride, log, 0)
    m = run.metrics
    row["termination"] = REASONS[reason]
    row["t_end_s"] = t_end
    row["error"] = ""
    row.update(finalize(spec, m.acc, m.eacc, m.samp))
    return row, (log[:n_rows] if stride > 0 else None)


def simulate_batch(
    scenario: Scenario,
    runs: pd.DataFrame,
    *,
    metric_spec: MetricSpec | None = None,
    workers: int | None = None,
    stride: int = 0,
    progress: Callable[[int], None] | None = None,
) -> BatchResult:
    """Fly every run of ``runs`` (from :func:`sample_runs`) on the compiled path.

    Parameters
    ----------
    scenario : Scenario
        The base scenario (its truth is scaled per run; its controller is shared).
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
    if workers is not None and not (isinstance(workers, int) and workers >= 1):
        raise ValueError(f"workers must be an integer >= 1 (or None for every core), got {workers!r}")
    if not (isinstance(stride, int) and stride >= 0):
        raise ValueError(f"stride must be an integer >= 0 (0: no trajectories), got {stride!r}")
    spec = metric_spec or MetricSpec(windows={"all": (scenario.metrics_from_s, math.inf)})
    workers = workers or usable_cores()
    with one_blas_thread():
        return _fly(scenario, runs, spec, workers, stride, progress)


def _fly(scenario, runs, spec, workers, stride, progress) -> BatchResult:
    controller, packed = _prepare_controller(scenario)
    factor_cols = [c for c in runs.columns if c.startswith("f_")]
    records = runs.to_dict("records")
    out: list[dict[str, Any] | None] = [None] * len(records)
    trajectories: dict[int, np.ndarray] = {}
    done = [0]
    lock = threading.Lock()

    def work(j: int) -> None:
        rec = records[j]
        factors = {c[2:]: rec[c] for c in factor_cols}
        row, traj = _one_run(scenario, controller, packed, spec, factors, int(rec["seed"]), stride)
        out[j] = {**rec, **row}
        with lock:
            if traj is not None:
                trajectories[int(rec["run"])] = traj
            done[0] += 1
            if progress is not None:
                progress(done[0])

    if workers == 1 or len(records) <= 1:
        for j in range(len(records)):
            work(j)
    else:
        pool = ThreadPoolExecutor(max_workers=workers)
        try:
            list(pool.map(work, range(len(records))))
        except BaseException:
            # Ctrl-C (or a failing run): drop the queued runs; at most `workers` runs finish
            pool.shutdown(wait=False, cancel_futures=True)
            raise
        pool.shutdown()
    rows = pd.DataFrame(out)
    return BatchResult(rows=rows, trajectories=trajectories if stride > 0 else None)
