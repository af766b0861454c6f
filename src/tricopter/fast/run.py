"""One run on the compiled path: :func:`simulate_fast`, the twin of :func:`tricopter.sim.simulate`.

It takes the same readable objects (vehicle, controller, sensors, disturbances, reference), resets
them exactly as the readable loop does — so the random streams and initial draws are the same —
packs them into flat arrays and runs :func:`tricopter.fast.sim.advance`. The result is the same
:class:`~tricopter.sim.SimResult` (to rounding), plus the online metrics of a
:class:`~tricopter.fast.online_metrics.MetricSpec` if one is given.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..dynamics.plant import Mount
from ..params import VehicleParams
from ..references.setpoint import REF_SIZE, SetpointSchedule
from ..sensors.suite import MEAS_SIZE, SensorSuite
from ..state import EXT_SIZE, INPUT_SIZE, STATE_SIZE
from .controllers import pack_controller
from .environment import pack_disturbances, pack_reference, pack_sensors
from .online_metrics import MetricAccumulators, MetricSpec, finalize
from .params import pack_vehicle
from .sim import C_EXT, C_REF, C_SIG, C_T, C_U, C_UA, C_X, C_Y, REASONS, advance, log_width, new_work, rows_for

__all__ = ["PackedRun", "pack_run", "pack_scenario", "simulate_fast"]


@dataclass
class PackedRun:
    """Everything :func:`~tricopter.fast.sim.advance` takes for one run (mutable state included)."""

    n_ctrl: int
    t_ctrl: float
    dt: float
    n_sub: int
    x: np.ndarray
    pv: np.ndarray
    mount: int
    limits: np.ndarray
    kind: int
    cp: np.ndarray
    cs: np.ndarray
    u: np.ndarray
    sig: np.ndarray
    sp: np.ndarray
    ss: np.ndarray
    sgens: tuple
    n_dist: int
    dp: np.ndarray
    ds: np.ndarray
    dgens: tuple
    rp: np.ndarray
    metrics: MetricAccumulators
    work: np.ndarray

    def advance(
        self, k0: int, k1: int, stride: int, log: np.ndarray, row: int, n_ctrl: int | None = None
    ) -> tuple[int, float, int]:
        """Run periods ``k0 .. k1``; returns ``(reason code or -1, t_end, rows written)``.

        ``n_ctrl`` (default the run's) ends the run after that many periods: ``advance(k, k, ...,
        n_ctrl=k)`` writes the final row of a run stopped at period ``k``."""
        m = self.metrics
        g_att, g_gyro, g_white = self.sgens
        reason, t_end, row = advance(
            k0,
            k1,
            self.n_ctrl if n_ctrl is None else n_ctrl,
            self.t_ctrl,
            self.dt,
            self.n_sub,
            self.x,
            self.pv,
            self.mount,
            self.limits,
            self.kind,
            self.cp,
            self.cs,
            self.u,
            self.sig,
            self.sp,
            self.ss,
            g_att,
            g_gyro,
            g_white,
            self.n_dist,
            self.dp,
            self.ds,
            self.dgens,
            self.rp,
            stride,
            log,
            row,
            m.win,
            m.acc,
            m.ev,
            m.bands,
            float(m.spec.hold_s),
            m.eacc,
            m.sig_idx,
            m.sig_t,
            m.samp,
            self.work,
        )
        return int(reason), float(t_end), int(row)


def pack_run(
    params: VehicleParams,
    controller,
    sensors: SensorSuite,
    disturbances,
    reference: SetpointSchedule,
    x0: np.ndarray,
    config,
    rng: np.random.Generator,
    *,
    mount: Mount = Mount.FREE,
    limits=None,
    metric_spec: MetricSpec | None = None,
    vehicle_vector: np.ndarray | None = None,
    controller_packed: tuple[int, np.ndarray, np.ndarray] | None = None,
    strict_signals: bool = True,
) -> PackedRun:
    """Reset the readable objects as :func:`~tricopter.sim.simulate` does and pack them.

    The arguments are those of :func:`simulate_fast` (``params``, ``controller``, ``sensors``,
    ``disturbances``, ``reference``, ``x0``, ``config``, ``rng``, ``mount``, ``limits``,
    ``metric_spec``).

    ``vehicle_vector`` replaces ``pack_vehicle(params)`` (a batch samples it directly);
    ``controller_packed`` a packed controller (a batch shares one design; its state is copied);
    ``strict_signals=False`` lets metric signals the controller lacks stay NaN.
    """
    from ..sim.simulator import TerminationLimits, substeps_for

    limits = TerminationLimits() if limits is None else limits
    n_sub = substeps_for(config.dt_s, config.control_rate_hz)
    if abs(controller.rate_hz - config.control_rate_hz) > 1e-9 * config.control_rate_hz:
        raise ValueError(f"controller rate {controller.rate_hz:g} Hz != control_rate_hz {config.control_rate_hz:g} Hz")
    n_ctrl = round(config.duration_s * config.control_rate_hz)
    if n_ctrl < 1:
        raise ValueError(f"duration_s = {config.duration_s:g} is shorter than one control period")
    rng_sensors, rng_dist, rng_ctrl = rng.spawn(3)
    sensors.reset(rng_sensors)
    disturbances.reset(rng_dist, config.dt_s)
    if controller_packed is None:
        controller.reset(rng_ctrl)
        kind, cp, cs = pack_controller(controller)
    else:
        kind, cp, cs = controller_packed
        cs = cs.copy()
    sp, ss, sgens = pack_sensors(sensors)
    dp, ds, dgens, n_dist = pack_disturbances(disturbances)
    n_sig = len(controller.signal_names)
    return PackedRun(
        n_ctrl=n_ctrl,
        t_ctrl=1.0 / config.control_rate_hz,
        dt=float(config.dt_s),
        n_sub=n_sub,
        x=np.array(x0, dtype=float),
        pv=pack_vehicle(params) if vehicle_vector is None else np.asarray(vehicle_vector, dtype=float),
        mount=1 if mount == Mount.TESTBED else 0,
        limits=np.array([limits.max_tilt_rad, limits.ground_impact_speed_mps, limits.ground_z_m]),
        kind=kind,
        cp=cp,
        cs=cs,
        u=np.zeros(INPUT_SIZE),
        sig=np.zeros(n_sig),
        sp=sp,
        ss=ss,
        sgens=tuple(sgens),
        n_dist=int(n_dist),
        dp=dp,
        ds=ds,
        dgens=tuple(dgens),
        rp=pack_reference(reference),
        metrics=MetricAccumulators(metric_spec or MetricSpec(), tuple(controller.signal_names), strict_signals),
        work=new_work(),
    )


def pack_scenario(
    scenario,
    controller,
    rng: np.random.Generator,
    *,
    metric_spec: MetricSpec | None = None,
    controller_packed: tuple[int, np.ndarray, np.ndarray] | None = None,
    strict_signals: bool = True,
) -> PackedRun:
    """:func:`pack_run` of a :class:`~tricopter.sim.scenario.Scenario`'s own parts (its TRUE
    vehicle, sensors, disturbances, reference, compiled-trim initial state, timing and limits)."""
    from ..sim.scenario import build_disturbances, initial_state

    return pack_run(
        scenario.vehicle,
        controller,
        SensorSuite(scenario.sensors, 1.0 / scenario.sim.control_rate_hz),
        build_disturbances(scenario.disturbance_specs),
        scenario.reference,
        initial_state(scenario, "numba"),
        scenario.sim,
        rng,
        mount=scenario.mount,
        limits=scenario.limits,
        metric_spec=metric_spec,
        controller_packed=controller_packed,
        strict_signals=strict_signals,
    )


def simulate_fast(
    params: VehicleParams,
    controller,
    sensors: SensorSuite,
    disturbances,
    reference: SetpointSchedule,
    x0: np.ndarray,
    config,
    rng: np.random.Generator,
    *,
    mount: Mount = Mount.FREE,
    limits=None,
    progress: Callable[[float], None] | None = None,
    metric_spec: MetricSpec | None = None,
    stride: int = 1,
    stop: Callable[[], bool] | None = None,
) -> Any:
    """:func:`tricopter.sim.simulate` on the compiled path (same arguments, same result).

    Parameters
    ----------
    params : VehicleParams
        The TRUE vehicle.
    controller
        A readable controller of a kind the compiled path knows (see
        :func:`~tricopter.fast.controllers.pack_controller`); it is reset here.
    sensors : SensorSuite
    disturbances : DisturbanceSet
    reference : SetpointSchedule
    x0 : numpy.ndarray, shape (STATE_SIZE,)
    config : SimConfig
    rng : numpy.random.Generator
        Spawned into sensors, disturbances and controller exactly as the readable loop does.
    mount : Mount
    limits : TerminationLimits, optional
    progress : callable, optional
        Called with the fraction done about a hundred times.
    stride : int
        Log every ``stride``-th control period (the final row always); 1 keeps every row.
    metric_spec : MetricSpec, optional
        Online metrics; their values are in ``result.metrics["online"]``.
    stop : callable, optional
        Polled between chunks of about 1 % of the run (as :func:`tricopter.sim.simulate`):
        when true the run ends there, ``termination = "interrupted"``.

    Returns
    -------
    SimResult
    """
    from ..sim.results import SimResult

    if not stride >= 1:
        raise ValueError(f"stride must be >= 1, got {stride!r}")
    run = pack_run(
        params,
        controller,
        sensors,
        disturbances,
        reference,
        x0,
        config,
        rng,
        mount=mount,
        limits=limits,
        metric_spec=metric_spec,
    )
    n_sig = run.sig.size
    log = np.empty((rows_for(run.n_ctrl, stride), log_width(n_sig)))
    chunk = run.n_ctrl if progress is None and stop is None else max(1, run.n_ctrl // 100)
    row, reason, t_end, k = 0, -1, 0.0, 0
    interrupted = False
    while reason < 0:
        if k and stop is not None and stop():
            # the final row at the state reached: a run of k periods
            reason, t_end, row = run.advance(k, k, stride, log, row, n_ctrl=k)
            interrupted = True
            break
        k1 = min(run.n_ctrl, k + chunk)
        reason, t_end, row = run.advance(k, k1, stride, log, row)
        k = k1
        if progress is not None:
            progress(k / run.n_ctrl if reason < 0 else 1.0)
    log = log[:row]
    m = run.metrics
    result = SimResult(
        t_s=log[:, C_T].copy(),
        state=log[:, C_X : C_X + STATE_SIZE].copy(),
        measurement=log[:, C_Y : C_Y + MEAS_SIZE].copy(),
        reference=log[:, C_REF : C_REF + REF_SIZE].copy(),
        command=log[:, C_U : C_U + INPUT_SIZE].copy(),
        applied=log[:, C_UA : C_UA + INPUT_SIZE].copy(),
        external=log[:, C_EXT : C_EXT + EXT_SIZE].copy(),
        signals=log[:, C_SIG : C_SIG + n_sig].copy(),
        signal_names=tuple(controller.signal_names),
        termination="interrupted" if interrupted else REASONS[reason],
        t_end_s=t_end,
    )
    if metric_spec is not None:
        result = result.with_metadata(metrics={"online": finalize(metric_spec, m.acc, m.eacc, m.samp)})
    return result
