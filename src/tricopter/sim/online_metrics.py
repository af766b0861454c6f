"""Per-run metrics computed while a run goes, in O(1) memory per run.

A :class:`MetricSpec` names time windows, events and signal sample times. For every logged sample
(each control period and the final row, exactly the rows a :class:`~tricopter.sim.SimResult`
holds) :func:`fold_sample_into` updates, per window and channel (roll, pitch, yaw in degrees,
altitude in m): the maximum absolute TRUE and MEASURED error against the reference, their sums
of squares, the sum and the count; per event and channel the recovery tracker of
:func:`tricopter.analysis.metrics.recovery_time`; and the value of named controller signals at
given times. With a position trajectory (``MetricSpec.position``) the same window statistics are
kept for the position error against the trajectory, per axis and as a distance (``pos_x_m``,
``pos_y_m``, ``pos_z_m``, ``pos_m``: TRUE position, and the estimate for the ``_meas``
statistics), with the vehicle's touchdowns (arrivals on the ground from the air, each plant
step: their number and the last and the largest speed). :func:`finalize` turns the
accumulators (a :data:`METRICS` record) into the same numbers the offline functions give on a
whole trajectory (:func:`metrics_from_result`, used by
the tests to check the online code), so a batch of thousands of runs keeps only a row of numbers
per run.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numba as nb
import numpy as np

from ..analysis.metrics import CHANNELS, error_stats, recovery_time, tracking_errors
from ..params import new_record
from ..rotation import euler_of_state_core, wrap_angle_core
from ..state import I_P_Z, P_W, Q_WB

__all__ = [
    "MAX_EVENTS",
    "MAX_SIGNALS",
    "MAX_WINDOWS",
    "METRICS",
    "MetricSpec",
    "finalize",
    "finalize_columns",
    "fold_sample_into",
    "metric_columns",
    "metrics_from_result",
    "metrics_record",
]

MAX_WINDOWS = 16
MAX_EVENTS = 16
MAX_SIGNALS = 16
_N_CH = len(CHANNELS)
POSITION_CHANNELS = ("pos_x_m", "pos_y_m", "pos_z_m", "pos_m")
"""The position channels: the error of each axis and the distance to the trajectory (m)."""
_N_POS = len(POSITION_CHANNELS)
_DEG = 180.0 / math.pi
_Q, _PZ = Q_WB.start, I_P_Z

WINDOW_STATS = np.dtype(
    [
        ("max_abs", "f8"),  # of the true error
        ("sum_sq", "f8"),
        ("sum_e", "f8"),  # of the true error
        ("n", "f8"),  # samples in the window
        ("max_abs_meas", "f8"),  # of the measured error
        ("sum_sq_meas", "f8"),
    ],
    align=True,
)
RECOVERY = np.dtype(
    [
        ("candidate_s", "f8"),  # start of the current in-band stretch (NaN: outside the band)
        ("found_s", "f8"),  # start of the stretch that held (NaN: not yet)
        ("last_s", "f8"),  # time of the last sample
    ],
    align=True,
)
METRICS = np.dtype(
    [
        ("n_windows", "i8"),
        ("window_s", "f8", (MAX_WINDOWS, 2)),  # [t0, t1): samples with t0 <= t < t1 count
        ("window", WINDOW_STATS, (MAX_WINDOWS, _N_CH)),
        ("n_events", "i8"),
        ("event_s", "f8", (MAX_EVENTS,)),
        ("recovery", RECOVERY, (MAX_EVENTS, _N_CH)),
        ("band", "f8", (_N_CH,)),  # recovery bands of roll, pitch, yaw (deg) and altitude (m)
        ("hold_s", "f8"),
        ("n_signals", "i8"),
        ("signal_index", "i8", (MAX_SIGNALS,)),  # -1: the controller has no such signal (stays NaN)
        ("signal_time_s", "f8", (MAX_SIGNALS,)),
        ("signal_value", "f8", (MAX_SIGNALS,)),
        ("position", "i8"),  # fold the position channels
        ("pos_window", WINDOW_STATS, (MAX_WINDOWS, _N_POS)),
        ("touchdowns", "f8"),
        ("touchdown_speed_mps", "f8"),  # the last arrival's (NaN: none)
        ("max_touchdown_speed_mps", "f8"),
    ],
    align=True,
)


@dataclass(frozen=True)
class MetricSpec:
    """What to measure online.

    Attributes
    ----------
    windows : dict of str to (float, float)
        Name -> ``(t0_s, t1_s)``; samples with ``t0 <= t < t1`` count.
    events : dict of str to float
        Name -> event time (s) after which the recovery of each channel is measured.
    bands : tuple of 4 float
        Recovery bands of roll, pitch, yaw (deg) and altitude (m).
    hold_s : float
        How long the error must stay in its band.
    signals : dict of str to (str, float)
        Output name -> ``(controller signal name, time_s)``: the signal at the first sample with
        ``t >= time_s``.
    position : bool
        Keep the position channels and touchdowns (runs with a trajectory).
    """

    windows: dict[str, tuple[float, float]] = field(default_factory=lambda: {"all": (0.0, math.inf)})
    events: dict[str, float] = field(default_factory=dict)
    bands: tuple[float, float, float, float] = (1.0, 1.0, 3.0, 0.05)
    hold_s: float = 2.0
    signals: dict[str, tuple[str, float]] = field(default_factory=dict)
    position: bool = False

    def __post_init__(self) -> None:
        for what, items, limit in (
            ("windows", self.windows, MAX_WINDOWS),
            ("events", self.events, MAX_EVENTS),
            ("signals", self.signals, MAX_SIGNALS),
        ):
            if len(items) > limit:
                raise ValueError(f"a metric spec takes at most {limit} {what}, got {len(items)}")


def metrics_record(spec: MetricSpec, signal_names: tuple[str, ...], strict: bool = True) -> np.record:
    """Fresh accumulators of ``spec`` for a controller with ``signal_names`` (:data:`METRICS`).

    A signal the controller does not have raises ValueError, or with ``strict=False`` gets index -1
    and stays NaN (a sweep comparing controllers with different signals).
    """
    rec = new_record(METRICS)
    rec.n_windows = len(spec.windows)
    for w, (t0, t1) in enumerate(spec.windows.values()):
        rec.window_s[w] = (t0, t1)
    rec.window["max_abs"] = -np.inf
    rec.window["max_abs_meas"] = -np.inf
    rec.n_events = len(spec.events)
    rec.event_s[: rec.n_events] = list(spec.events.values())
    rec.recovery["candidate_s"] = np.nan
    rec.recovery["found_s"] = np.nan
    rec.recovery["last_s"] = np.nan
    rec.band[:] = spec.bands
    rec.hold_s = spec.hold_s
    rec.position = int(spec.position)
    rec.pos_window["max_abs"] = -np.inf
    rec.pos_window["max_abs_meas"] = -np.inf
    rec.touchdown_speed_mps = np.nan
    rec.max_touchdown_speed_mps = np.nan
    rec.n_signals = len(spec.signals)
    rec.signal_value[:] = np.nan
    for k, (out_name, (name, t_s)) in enumerate(spec.signals.items()):
        if name not in signal_names and strict:
            raise ValueError(
                f"metric signal {out_name!r}: the controller has no signal {name!r} (it has {list(signal_names)})"
            )
        rec.signal_index[k] = signal_names.index(name) if name in signal_names else -1
        rec.signal_time_s[k] = t_s
    return rec


@nb.njit(cache=True, inline="always")
def _fold_window(s, e, em):
    """One error ``e`` (true) and ``em`` (measured) into a window's statistics ``s``."""
    ae, aem = abs(e), abs(em)
    if ae > s.max_abs:
        s.max_abs = ae
    s.sum_sq += e * e
    s.sum_e += e
    s.n += 1.0
    if aem > s.max_abs_meas:
        s.max_abs_meas = aem
    s.sum_sq_meas += em * em


@nb.njit(cache=True, inline="always")
def _fold(m, c, e, em, t):
    """One channel's error ``e`` (true) and ``em`` (measured) into every window and event."""
    ae = abs(e)
    for w in range(m.n_windows):
        if t >= m.window_s[w, 0] and t < m.window_s[w, 1]:
            _fold_window(m.window[w, c], e, em)
    for k in range(m.n_events):
        if t < m.event_s[k]:
            continue
        r = m.recovery[k, c]
        r.last_s = t
        if not math.isnan(r.found_s):
            continue
        if ae > m.band[c]:
            # an exit: the stretch that began at candidate_s recovers if it held long enough
            if not math.isnan(r.candidate_s) and t > r.candidate_s + m.hold_s:
                r.found_s = r.candidate_s
            r.candidate_s = math.nan
        elif math.isnan(r.candidate_s):
            r.candidate_s = t


@nb.njit(cache=True, inline="always")
def _fold_position(m, t, x, y, p_ref):
    for w in range(m.n_windows):
        if t >= m.window_s[w, 0] and t < m.window_s[w, 1]:
            d2 = d2m = 0.0
            for a in range(3):
                e, em = x[a] - p_ref[a], y[6 + a] - p_ref[a]
                _fold_window(m.pos_window[w, a], e, em)
                d2 += e * e
                d2m += em * em
            _fold_window(m.pos_window[w, 3], math.sqrt(d2), math.sqrt(d2m))


@nb.njit(cache=True, inline="always")
def fold_touchdown_into(m, impact_mps):
    """A plant step's ground contact (:func:`~tricopter.dynamics.integrate.ground_contact_into`'s
    result: > 0 an arrival from the air at that downward speed)."""
    if impact_mps > 0.0:
        m.touchdowns += 1.0
        m.touchdown_speed_mps = impact_mps
        if not impact_mps <= m.max_touchdown_speed_mps:  # NaN at first
            m.max_touchdown_speed_mps = impact_mps


@nb.njit(cache=True)
def fold_sample_into(m, t, x, y, ref, sig, p_ref, euler_memo):
    """Fold one logged sample (true state ``x``, measurement ``y``, reference ``ref``, controller
    signals ``sig`` at time ``t``; the trajectory's position ``p_ref``, used with
    ``m.position``) into the :data:`METRICS` record ``m``; ``euler_memo`` the true attitude's
    Euler angles, shared with the sensors (:func:`~tricopter.rotation.euler_of_state_core`). A
    record with nothing to measure (the RL environments') folds nothing."""
    if m.n_windows == 0 and m.n_events == 0 and m.n_signals == 0 and not m.position:
        return
    if m.position:
        _fold_position(m, t, x, y, p_ref)
    roll, pitch, yaw = euler_of_state_core(euler_memo, x[_Q], x[_Q + 1], x[_Q + 2], x[_Q + 3])
    _fold(m, 0, wrap_angle_core(roll - ref[0]) * _DEG, wrap_angle_core(y[0] - ref[0]) * _DEG, t)
    _fold(m, 1, wrap_angle_core(pitch - ref[1]) * _DEG, wrap_angle_core(y[1] - ref[1]) * _DEG, t)
    _fold(m, 2, wrap_angle_core(yaw - ref[2]) * _DEG, wrap_angle_core(y[2] - ref[2]) * _DEG, t)
    _fold(m, 3, x[_PZ] - ref[3], y[8] - ref[3], t)
    for k in range(m.n_signals):
        i = m.signal_index[k]
        if i >= 0 and math.isnan(m.signal_value[k]) and t >= m.signal_time_s[k]:
            m.signal_value[k] = sig[i]


def metric_columns(spec: MetricSpec) -> list[str]:
    """Flat column names of :func:`finalize`'s output, in order."""
    cols = []
    for w in spec.windows:
        for ch in CHANNELS:
            cols += [f"{w}.{ch}.max_abs", f"{w}.{ch}.rms", f"{w}.{ch}.mean", f"{w}.{ch}.max_abs_meas"]
            cols += [f"{w}.{ch}.rms_meas"]
    for ev in spec.events:
        cols += [f"recovery.{ev}.{ch}_s" for ch in CHANNELS]
    cols += list(spec.signals)
    if spec.position:
        for w in spec.windows:
            for ch in POSITION_CHANNELS:
                cols += [f"{w}.{ch}.{stat}" for stat in _STATS]
        cols += ["touchdowns", "touchdown_speed_mps", "max_touchdown_speed_mps"]
    return cols


_STATS = ("max_abs", "rms", "mean", "max_abs_meas", "rms_meas")


def _window_columns(prefix: str, s: np.ndarray, out: dict[str, np.ndarray]) -> None:
    """The five columns of a window statistic ``s`` (a record array, one per run) into ``out``."""
    n = s["n"].astype(float)
    has = n > 0
    safe = np.where(has, n, 1.0)
    nan = np.full(n.shape, math.nan)
    out[f"{prefix}.max_abs"] = np.where(has, s["max_abs"], nan)
    out[f"{prefix}.rms"] = np.where(has, np.sqrt(s["sum_sq"] / safe), nan)
    out[f"{prefix}.mean"] = np.where(has, s["sum_e"] / safe, nan)
    out[f"{prefix}.max_abs_meas"] = np.where(has, s["max_abs_meas"], nan)
    out[f"{prefix}.rms_meas"] = np.where(has, np.sqrt(s["sum_sq_meas"] / safe), nan)


def finalize_columns(spec: MetricSpec, m: np.ndarray) -> dict[str, np.ndarray]:
    """The metric columns (:func:`metric_columns`, in order) of many runs at once: ``m`` a
    :data:`METRICS` record array, one per run; NaN where there were no samples or no recovery.

    1. a window's ``rms = sqrt(sum e^2 / n)``, ``mean = sum e / n``, its largest ``|e|``;
    2. a recovery is the time from the event to the first entry into the band that was held
       ``hold_s`` (a candidate still held at the end counts if it was held long enough).
    """
    m = np.asarray(m).reshape(-1)
    out: dict[str, np.ndarray] = {}
    for wi, w in enumerate(spec.windows):
        for c, ch in enumerate(CHANNELS):
            _window_columns(f"{w}.{ch}", m["window"][:, wi, c], out)
    for k, ev in enumerate(spec.events):
        t_ev = spec.events[ev]
        for c, ch in enumerate(CHANNELS):
            r = m["recovery"][:, k, c]
            cand, found, last = r["candidate_s"], r["found_s"], r["last_s"]
            with np.errstate(invalid="ignore"):
                held = np.isnan(found) & ~np.isnan(cand) & (last - cand >= spec.hold_s)
            out[f"recovery.{ev}.{ch}_s"] = np.where(held, cand, found) - t_ev
    for k, name in enumerate(spec.signals):
        out[name] = m["signal_value"][:, k].astype(float)
    if spec.position:
        for wi, w in enumerate(spec.windows):
            for c, ch in enumerate(POSITION_CHANNELS):
                _window_columns(f"{w}.{ch}", m["pos_window"][:, wi, c], out)
        for name in ("touchdowns", "touchdown_speed_mps", "max_touchdown_speed_mps"):
            out[name] = m[name].astype(float)
    return out


def finalize(spec: MetricSpec, m: np.record) -> dict[str, float]:
    """Flat ``{column: value}`` (NaN where there were no samples or no recovery) of one run
    (:func:`finalize_columns` of a batch of one)."""
    one = np.array(m, dtype=m.dtype) if isinstance(m, np.record) else m
    return {k: float(v[0]) for k, v in finalize_columns(spec, one).items()}


def metrics_from_result(result, spec: MetricSpec) -> dict[str, float]:
    """The same columns as :func:`finalize`, computed offline from a whole trajectory with
    :mod:`tricopter.analysis.metrics` (the reference for the online code)."""
    true_err = tracking_errors(result, "true")
    meas_err = tracking_errors(result, "meas")
    t = result.t_s
    out: dict[str, float] = {}

    def num(v):
        return math.nan if v is None else float(v)

    for w, (t0, t1) in spec.windows.items():
        for c, ch in enumerate(CHANNELS):
            st = error_stats(t, true_err[:, c], t0, t1)
            me = error_stats(t, meas_err[:, c], t0, t1)
            out[f"{w}.{ch}.max_abs"] = num(st["max_abs"])
            out[f"{w}.{ch}.rms"] = num(st["rms"])
            out[f"{w}.{ch}.mean"] = num(st["mean"])
            out[f"{w}.{ch}.max_abs_meas"] = num(me["max_abs"])
            out[f"{w}.{ch}.rms_meas"] = num(me["rms"])
    for ev, t_ev in spec.events.items():
        for c, ch in enumerate(CHANNELS):
            out[f"recovery.{ev}.{ch}_s"] = num(recovery_time(t, true_err[:, c], t_ev, spec.bands[c], spec.hold_s))
    for name, (sig, t_s) in spec.signals.items():
        series = result.signals[:, result.signal_names.index(sig)]
        i = int(np.searchsorted(t, t_s))
        out[name] = float(series[i]) if i < t.size else math.nan
    if spec.position:
        p_ref = np.column_stack([result.extra[:, result.extra_names.index(f"traj_p_W_{a}_m")] for a in "xyz"])
        e_true = result.state[:, P_W] - p_ref
        e_meas = result.measurement[:, 6:9] - p_ref
        errors = [(e_true[:, a], e_meas[:, a]) for a in range(3)]
        errors.append((np.linalg.norm(e_true, axis=1), np.linalg.norm(e_meas, axis=1)))
        for w, (t0, t1) in spec.windows.items():
            for ch, (et, em) in zip(POSITION_CHANNELS, errors, strict=True):
                st, me = error_stats(t, et, t0, t1), error_stats(t, em, t0, t1)
                out[f"{w}.{ch}.max_abs"] = num(st["max_abs"])
                out[f"{w}.{ch}.rms"] = num(st["rms"])
                out[f"{w}.{ch}.mean"] = num(st["mean"])
                out[f"{w}.{ch}.max_abs_meas"] = num(me["max_abs"])
                out[f"{w}.{ch}.rms_meas"] = num(me["rms"])
    return out
