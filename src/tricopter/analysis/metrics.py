"""Tracking metrics of simulation results.

Channels are ``roll_deg``, ``pitch_deg``, ``yaw_deg`` (errors in degrees) and ``alt_m`` (metres).
Errors are taken against the reference either of the TRUE state (``source="true"``) or of the
measured state (``source="meas"``, what an experimenter's plots show).
"""

from __future__ import annotations

import math

import numpy as np

from ..references.setpoint import REF_POS
from ..rotation import wrap_angle
from ..sensors.suite import MEAS_EULER, MEAS_P_W
from ..state import I_P_Z

__all__ = ["CHANNELS", "error_stats", "recovery_time", "tracking_errors", "tracking_metrics"]

CHANNELS: tuple[str, ...] = ("roll_deg", "pitch_deg", "yaw_deg", "alt_m")


def tracking_errors(result, source: str = "true") -> np.ndarray:
    """Errors ``eta - eta_d`` per channel, shape ``(n, 4)``: degrees for angles, metres for altitude.

    Parameters
    ----------
    result : SimResult
    source : {"true", "meas"}
    """
    if source == "true":
        euler = result.euler_rad
        alt = result.state[:, I_P_Z]
    elif source == "meas":
        euler = result.measurement[:, MEAS_EULER]
        alt = result.measurement[:, MEAS_P_W][:, 2]
    else:
        raise ValueError(f"source must be 'true' or 'meas', got {source!r}")
    ref = result.reference[:, REF_POS]
    err = np.empty((result.t_s.size, len(CHANNELS)))
    err[:, :3] = np.degrees(wrap_angle(euler - ref[:, :3]))
    err[:, 3] = alt - ref[:, 3]
    return err


def error_stats(t_s: np.ndarray, err: np.ndarray, t0_s: float, t1_s: float) -> dict[str, float | None]:
    """``max_abs``, ``rms`` and ``mean`` of ``err`` over ``t0 <= t < t1`` (None when no samples)."""
    mask = (t_s >= t0_s) & (t_s < t1_s)
    if not mask.any():
        return {"max_abs": None, "rms": None, "mean": None}
    e = err[mask]
    return {
        "max_abs": float(np.max(np.abs(e))),
        "rms": float(np.sqrt(np.mean(e * e))),
        "mean": float(np.mean(e)),
    }


def recovery_time(t_s: np.ndarray, err: np.ndarray, t_event_s: float, band: float, hold_s: float) -> float | None:
    """Seconds from ``t_event_s`` until ``|err|`` enters ``band`` and stays there ``hold_s``.

    Returns None if that never happens within the data (the hold must fit in the record).
    """
    after = t_s >= t_event_s
    t, e = t_s[after], np.abs(err[after])
    if t.size == 0:
        return None
    outside = e > band
    # index of the last sample outside the band before each point: recovery at the first
    # sample i inside the band such that no sample in [t_i, t_i + hold] is outside
    idx_out = np.flatnonzero(outside)
    for i in range(t.size):
        if outside[i]:
            continue
        if t[-1] - t[i] < hold_s:
            return None
        window_end = t[i] + hold_s
        nxt = idx_out[np.searchsorted(idx_out, i) :]
        if nxt.size == 0 or t[nxt[0]] > window_end:
            return float(t[i] - t_event_s)
    return None


def tracking_metrics(result, from_s: float = 5.0) -> dict[str, dict[str, float | None]]:
    """Per-channel error statistics after ``from_s`` for the true and the measured state.

    Returns
    -------
    dict
        ``{channel: {"max_abs", "rms", "mean", "max_abs_meas", "rms_meas", "mean_meas"}}``.
    """
    out: dict[str, dict[str, float | None]] = {}
    true_err = tracking_errors(result, "true")
    meas_err = tracking_errors(result, "meas")
    t_stop = float(result.t_s[-1]) + 1e-9
    for i, ch in enumerate(CHANNELS):
        stats = error_stats(result.t_s, true_err[:, i], from_s, t_stop)
        meas = error_stats(result.t_s, meas_err[:, i], from_s, t_stop)
        stats.update({f"{k}_meas": v for k, v in meas.items()})
        out[ch] = stats
    return out


def step_metrics(result, schedule, band: float = 0.02, hold_s: float = 1.0) -> list[dict]:
    """Settling time, overshoot and steady offset of every set-point step, per channel.

    Each step is judged against its FINAL set point (the level after the jump, also when the
    schedule smooths the reference), over the window until the next step of the same channel (or
    the end of the run).

    Parameters
    ----------
    result : SimResult
    schedule : SetpointSchedule
        The run's set points (``initial`` and ``jumps``).
    band : float
        Settling band as a fraction of the step size (2 %).
    hold_s : float
        The output must stay in the band this long (within the window) to count as settled, and
        the steady offset is the mean error over the last ``hold_s`` of the window.

    Returns
    -------
    list of dict
        One per (step, channel that moved): ``channel``, ``time_s``, ``size``, ``settling_s``
        (None if it does not settle within the window), ``overshoot_pct``, ``steady_offset``
        (set point minus output, in deg or m; None if the window is shorter than ``hold_s``).
    """
    output = tracking_errors(result, "true") + _reference_units(result)  # output in deg / m
    t = result.t_s
    jumps = schedule.jumps
    level = np.asarray(schedule.initial, dtype=float).copy()
    out = []
    for k, (t0, jump) in enumerate(jumps):
        level = level + np.where(np.isfinite(jump), jump, 0.0)
        for i, ch in enumerate(CHANNELS):
            size = float(jump[i])
            if size == 0.0 or not np.isfinite(size):
                continue
            t1 = next((tn for tn, jn in jumps[k + 1 :] if jn[i] != 0.0), float(t[-1]) + 1e-9)
            window = (t >= t0) & (t < t1)
            if not window.any():
                continue
            scale = math.degrees(1.0) if i < 3 else 1.0
            target, size_u = level[i] * scale, size * scale
            e = target - output[window, i]
            tw = t[window]
            inside = np.abs(e) <= band * abs(size_u)
            outside = np.flatnonzero(~inside)
            first_in = 0 if outside.size == 0 else outside[-1] + 1
            settled = first_in < tw.size and tw[-1] - tw[first_in] >= hold_s
            tail = tw >= tw[-1] - hold_s
            out.append(
                {
                    "channel": ch,
                    "time_s": float(t0),
                    "size": size_u,
                    "settling_s": float(tw[first_in] - t0) if settled else None,
                    "overshoot_pct": float(max(0.0, np.max(-e * np.sign(size_u))) / abs(size_u) * 100.0),
                    "steady_offset": float(np.mean(e[tail])) if tw[-1] - tw[0] >= hold_s else None,
                }
            )
    return out


def _reference_units(result) -> np.ndarray:
    """The position reference in the units of :func:`tracking_errors` (deg, deg, deg, m)."""
    ref = result.reference[:, REF_POS].copy()
    ref[:, :3] = np.degrees(ref[:, :3])
    return ref
