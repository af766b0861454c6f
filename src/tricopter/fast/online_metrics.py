"""Per-run metrics computed while a run goes, in O(1) memory per run.

A :class:`MetricSpec` names time windows, events and signal sample times. For every logged sample
(each control period and the final row, exactly the rows a :class:`~tricopter.sim.SimResult`
holds) the kernel updates, per window and channel (roll, pitch, yaw in degrees, altitude in m):
the maximum absolute TRUE and MEASURED error against the reference, their sums of squares, the
sum and the count; per event and channel the recovery tracker of
:func:`tricopter.analysis.metrics.recovery_time`; and the value of named controller signals at
given times. :func:`finalize` turns the accumulators into the same numbers the offline functions
give on a whole trajectory (:func:`metrics_from_result`, used by the tests to check the online
code), so a batch of thousands of runs keeps only a row of numbers per run.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numba as nb
import numpy as np

from ..analysis.metrics import CHANNELS, error_stats, recovery_time, tracking_errors
from ..state import I_P_Z, Q_WB
from .environment import euler_from_quat_fast
from .mixer import wrap_angle_fast as _wrap

__all__ = ["MetricAccumulators", "MetricSpec", "finalize", "metric_columns", "metrics_from_result"]

# per window and channel: max|e| true, sum e^2 true, sum e true, count, max|e| meas, sum e^2 meas
A_MAX, A_SQ, A_SUM, A_N, A_MAX_MEAS, A_SQ_MEAS = 0, 1, 2, 3, 4, 5
A_WIDTH = 6
# per event and channel: start of the current in-band stretch, recovery found, last sample time
E_CAND, E_FOUND, E_LAST = 0, 1, 2
E_WIDTH = 3
_N_CH = 4
_DEG = 180.0 / math.pi
_Q, _PZ = Q_WB.start, I_P_Z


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
    """

    windows: dict[str, tuple[float, float]] = field(default_factory=lambda: {"all": (0.0, math.inf)})
    events: dict[str, float] = field(default_factory=dict)
    bands: tuple[float, float, float, float] = (1.0, 1.0, 3.0, 0.05)
    hold_s: float = 2.0
    signals: dict[str, tuple[str, float]] = field(default_factory=dict)

    def arrays(self, signal_names: tuple[str, ...], strict: bool = True) -> tuple[np.ndarray, ...]:
        """``(windows (n,2), events (m,), bands (4,), signal indices (k,), signal times (k,))``.

        A signal the controller does not have raises ValueError, or with ``strict=False`` gets
        index -1 and stays NaN (a sweep comparing controllers with different signals).
        """
        win = np.array([w for w in self.windows.values()], dtype=float).reshape(-1, 2)
        ev = np.array(list(self.events.values()), dtype=float)
        idx, times = [], []
        for out_name, (name, t_s) in self.signals.items():
            if name not in signal_names and not strict:
                idx.append(-1)
                times.append(float(t_s))
                continue
            if name not in signal_names:
                raise ValueError(
                    f"metric signal {out_name!r}: the controller has no signal {name!r} (it has {list(signal_names)})"
                )
            idx.append(signal_names.index(name))
            times.append(float(t_s))
        return win, ev, np.array(self.bands, dtype=float), np.array(idx, dtype=np.int64), np.array(times, dtype=float)


class MetricAccumulators:
    """The accumulator arrays of one run (or, with a leading axis, of a batch)."""

    def __init__(self, spec: MetricSpec, signal_names: tuple[str, ...], strict: bool = True):
        self.spec = spec
        self.signal_names = tuple(signal_names)
        self.win, self.ev, self.bands, self.sig_idx, self.sig_t = spec.arrays(self.signal_names, strict)
        self.acc = np.zeros((self.win.shape[0], _N_CH, A_WIDTH))
        self.acc[:, :, A_MAX] = -np.inf
        self.acc[:, :, A_MAX_MEAS] = -np.inf
        self.eacc = np.full((self.ev.size, _N_CH, E_WIDTH), np.nan)
        self.samp = np.full(self.sig_idx.size, np.nan)


@nb.njit(cache=True, inline="always")
def _fold(c, e, em, t, win, acc, ev, bands, hold, eacc):
    """One channel's error ``e`` (true) and ``em`` (measured) into every window and event."""
    ae, aem = abs(e), abs(em)
    for w in range(win.shape[0]):
        if t >= win[w, 0] and t < win[w, 1]:
            if ae > acc[w, c, A_MAX]:
                acc[w, c, A_MAX] = ae
            acc[w, c, A_SQ] += e * e
            acc[w, c, A_SUM] += e
            acc[w, c, A_N] += 1.0
            if aem > acc[w, c, A_MAX_MEAS]:
                acc[w, c, A_MAX_MEAS] = aem
            acc[w, c, A_SQ_MEAS] += em * em
    for k in range(ev.shape[0]):
        if t < ev[k]:
            continue
        eacc[k, c, E_LAST] = t
        if not math.isnan(eacc[k, c, E_FOUND]):
            continue
        if ae > bands[c]:
            # an exit: the stretch that began at E_CAND recovers if it held long enough
            cand = eacc[k, c, E_CAND]
            if not math.isnan(cand) and t > cand + hold:
                eacc[k, c, E_FOUND] = cand
            eacc[k, c, E_CAND] = math.nan
        elif math.isnan(eacc[k, c, E_CAND]):
            eacc[k, c, E_CAND] = t


@nb.njit(cache=True)
def metric_row(t, x, y, ref, sig, win, acc, ev, bands, hold, eacc, sig_idx, sig_t, samp):
    """Fold one logged sample into the accumulators (see the module docs)."""
    roll, pitch, yaw = euler_from_quat_fast(x[_Q], x[_Q + 1], x[_Q + 2], x[_Q + 3])
    _fold(0, _wrap(roll - ref[0]) * _DEG, _wrap(y[0] - ref[0]) * _DEG, t, win, acc, ev, bands, hold, eacc)
    _fold(1, _wrap(pitch - ref[1]) * _DEG, _wrap(y[1] - ref[1]) * _DEG, t, win, acc, ev, bands, hold, eacc)
    _fold(2, _wrap(yaw - ref[2]) * _DEG, _wrap(y[2] - ref[2]) * _DEG, t, win, acc, ev, bands, hold, eacc)
    _fold(3, x[_PZ] - ref[3], y[8] - ref[3], t, win, acc, ev, bands, hold, eacc)
    for k in range(sig_idx.shape[0]):
        if sig_idx[k] >= 0 and math.isnan(samp[k]) and t >= sig_t[k]:
            samp[k] = sig[sig_idx[k]]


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
    return cols


def finalize(spec: MetricSpec, acc: np.ndarray, eacc: np.ndarray, samp: np.ndarray) -> dict[str, float]:
    """Flat ``{column: value}`` (NaN where there were no samples or no recovery) of one run."""
    out: dict[str, float] = {}
    for wi, w in enumerate(spec.windows):
        for c, ch in enumerate(CHANNELS):
            a = acc[wi, c]
            n = a[A_N]
            has = n > 0
            out[f"{w}.{ch}.max_abs"] = float(a[A_MAX]) if has else math.nan
            out[f"{w}.{ch}.rms"] = math.sqrt(a[A_SQ] / n) if has else math.nan
            out[f"{w}.{ch}.mean"] = a[A_SUM] / n if has else math.nan
            out[f"{w}.{ch}.max_abs_meas"] = float(a[A_MAX_MEAS]) if has else math.nan
            out[f"{w}.{ch}.rms_meas"] = math.sqrt(a[A_SQ_MEAS] / n) if has else math.nan
    for k, ev in enumerate(spec.events):
        t_ev = spec.events[ev]
        for c, ch in enumerate(CHANNELS):
            cand, found, last = eacc[k, c]
            if math.isnan(found) and not math.isnan(cand) and last - cand >= spec.hold_s:
                found = cand
            out[f"recovery.{ev}.{ch}_s"] = float(found - t_ev) if not math.isnan(found) else math.nan
    for k, name in enumerate(spec.signals):
        out[name] = float(samp[k])
    return out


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
    return out
