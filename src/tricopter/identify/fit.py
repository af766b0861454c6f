"""Output-error identification of the truth plant's parameters from a flight log.

The unknowns (:data:`UNKNOWNS`) are fitted in logarithmic ratios to the starting vehicle,
``theta_i = ln(value_i / start_i)``, so every one is positive and its standard deviation reads as
a relative one. With the log cut into segments (:func:`segments`; every fourth one held out), the
fit minimises over ``theta``, the gyro and accelerometer biases ``b_g, b_a``, the delay ``d``
between the logged commands and the plant, the servo's own delay ``d_s`` beyond it, and each
fitted segment's start rates and velocity ``dw_s, dv_s``:

1. ``J(theta) = sum_k sum_c ((y_c(t_k; theta) + b_c - m_c(t_k)) / sigma_c)^2`` over the fitted
   samples, ``y`` the plant's body rates and specific force
   (:func:`~tricopter.identify.replay.replay_outputs_into`), through the log's own IMU filter,
   ``m`` the logged ones;
2. segment ``s`` restarts from the logged attitude, the velocity ``v(t_s) + dv_s`` and the rates
   ``m_w(t_s) - b_g + dw_s`` (the log's estimates and filtered gyro are not the state; a held-out
   segment restarts with no offsets); each ``dv_s`` has the prior ``N(0, (5 cm/s)^2)``
   (:data:`_VELOCITY_PRIOR_MPS`), an estimator's velocity error, as residual rows of its own; the
   commands are flown delayed by ``d`` in [0, 0.1] s (ESC and servo latency, a log's timing):
   ``u_d(t_k) = (1 - a) u(t_{k-n}) + a u(t_{k-n-1})``, ``d = (n + a) T`` with ``T`` the median
   sample period; the servo's command by ``d + d_s``, ``d_s`` in [0, 0.05] s (a servo's own
   dead time; on ArduPilot's SITL logs the servo's output reaches the physics about 1 ms after the
   motors');
3. ``sigma_c`` is each channel's residual RMS of a first pass (weighted by the channel's spread);
4. the covariance of the estimate is the larger of ``M^-1`` and the segment-clustered sandwich
   ``M^-1 (sum_s g_s g_s^T) M^-1 S / (S - 1)``, ``M = J^T J`` with the weighted Jacobian and
   ``g_s = J_s^T r_s`` the score of segment ``s`` (residuals correlated within a segment are not
   counted as independent samples);
5. an unknown's standard deviation is ``sigma_i = value_i sqrt(s_i^2 + k_i^2)``, ``s_i`` the
   statistical one of 4 (relative) and ``k_i`` the log's model error
   (:attr:`~tricopter.identify.flight_log.FlightLog.model_error_rel`: what reading that kind of
   log leaves out, the same however long the log; 0 for this project's runs);
6. an unknown whose 2-sigma interval is wider than :data:`UNDETERMINED_2SIGMA` of its value is
   not determined by the log: it is held at the starting vehicle's value and the rest fitted again
   (from the start, one whose model error alone is that wide).

The fit is judged on the held-out segments, flown from their logged start with no fitted offset:
``VAF_c = 1 - var(m_c - y_c - b_c) / var(m_c)``.
"""

from __future__ import annotations

import dataclasses
import math
import os
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np
import scipy.optimize
import scipy.signal
import scipy.sparse

from ..params import VehicleParams, vehicle_record
from ..state import U_TILT
from .errors import LogError
from .flight_log import FlightLog
from .replay import BODY_SIZE, replay_outputs_into

__all__ = [
    "CHANNELS",
    "FIT",
    "HELD_OUT",
    "LEAD_IN",
    "UNDETERMINED_2SIGMA",
    "UNKNOWNS",
    "Estimate",
    "Identification",
    "Unknown",
    "check_excitation",
    "identify",
    "segments",
]


@dataclass(frozen=True)
class Unknown:
    """A fitted parameter: its name in reports, its key in a vehicle file, its unit."""

    name: str
    key: str
    unit: str
    get: Callable[[VehicleParams], float]
    put: Callable[[VehicleParams, float], VehicleParams]


def _rotor(field: str):
    return Unknown(
        {"thrust_coeff_Ns2prad2": "b", "reaction_coeff_m": "c", "time_constant_s": "tau_motor"}[field],
        f"rotor.{field}",
        {"thrust_coeff_Ns2prad2": "N s²/rad²", "reaction_coeff_m": "m", "time_constant_s": "s"}[field],
        lambda v: getattr(v.rotor, field),
        lambda v, x: dataclasses.replace(v, rotor=dataclasses.replace(v.rotor, **{field: x})),
    )


def _inertia(i: int):
    def put(v: VehicleParams, x: float) -> VehicleParams:
        j = [list(r) for r in v.inertia_kgm2]
        j[i][i] = x
        return dataclasses.replace(v, inertia_kgm2=tuple(tuple(r) for r in j))

    axis = "xyz"[i]
    return Unknown(f"J_{axis}{axis}", f"inertia_kgm2[{i}][{i}]", "kg m²", lambda v: v.inertia_kgm2[i][i], put)


def _drag(axes: tuple[int, ...], name: str):
    def put(v: VehicleParams, x: float) -> VehicleParams:
        q = list(v.drag.quadratic_Ns2pm2)
        for a in axes:
            q[a] = x
        return dataclasses.replace(v, drag=dataclasses.replace(v.drag, quadratic_Ns2pm2=tuple(q)))

    return Unknown(
        name,
        "drag.quadratic_Ns2pm2" + "".join(f"[{a}]" for a in axes[:1]),
        "N s²/m²",
        lambda v: v.drag.quadratic_Ns2pm2[axes[0]],
        put,
    )


UNKNOWNS: tuple[Unknown, ...] = (
    _rotor("thrust_coeff_Ns2prad2"),
    _rotor("reaction_coeff_m"),
    _inertia(0),
    _inertia(1),
    _inertia(2),
    _rotor("time_constant_s"),
    Unknown(
        "tau_servo",
        "servo.time_constant_s",
        "s",
        lambda v: v.servo.time_constant_s,
        lambda v, x: dataclasses.replace(v, servo=dataclasses.replace(v.servo, time_constant_s=x)),
    ),
    _drag((0, 1), "drag_xy"),
    _drag((2,), "drag_z"),
)
"""What is fitted: thrust coefficient, reaction ratio, the principal inertias, motor and servo
time constants, and the quadratic drag (horizontal, vertical). A drag coefficient of zero in the
starting vehicle is fitted from a small positive start."""

CHANNELS = ("gyro_x", "gyro_y", "gyro_z", "accel_x", "accel_y", "accel_z")
UNDETERMINED_2SIGMA = 0.3
"""An unknown whose 2-sigma interval is wider than this fraction of its value is not determined."""
_BOUND = math.log(10.0)  # each unknown within a factor of 10 of its start
_HELD_OUT_EVERY = 4
_ZERO_DRAG_START = 1e-3
_DIFF_STEP = 1e-6
_PER_SEGMENT = 6  # a fitted segment's start rates (3) and velocity (3) offsets
_GLOBAL = 8  # the gyro and accelerometer biases (3 each), the input delay, the servo's own delay
_MAX_DELAY_S = 0.1
_MAX_SERVO_DELAY_S = 0.05
_VELOCITY_PRIOR_MPS = 0.05
"""The spread of a velocity estimate's error: the prior of the segments' velocity offsets."""


@dataclass(frozen=True)
class Estimate:
    """One unknown's estimate; ``sigma`` is its standard deviation (same unit), of which
    ``sigma_model`` is the log's model error (module docstring, 5)."""

    name: str
    key: str
    unit: str
    value: float
    sigma: float
    start: float
    determined: bool
    sigma_model: float = 0.0

    @property
    def sigma_statistical(self) -> float:
        """The statistical part of ``sigma`` (same unit; ``sigma`` when that is not finite)."""
        return math.sqrt(max(self.sigma**2 - self.sigma_model**2, 0.0)) if math.isfinite(self.sigma) else self.sigma

    @property
    def relative_2sigma(self) -> float:
        return 2.0 * self.sigma / abs(self.value) if self.value else math.inf


@dataclass(frozen=True)
class Identification:
    """What :func:`identify` found.

    Attributes
    ----------
    vehicle : VehicleParams
        The identified vehicle (undetermined unknowns at the starting vehicle's value).
    start : VehicleParams
    estimates : tuple of Estimate
    correlation : numpy.ndarray
        Correlations between the determined unknowns' estimates, in the order of ``estimates``'
        determined entries.
    gyro_bias_B_radps, accel_bias_B_mps2 : numpy.ndarray, shape (3,)
    input_delay_s, input_delay_sigma_s : float
        The delay between the logged commands and the plant (ESC and servo latency, the log's
        timing) and its standard deviation.
    servo_delay_s, servo_delay_sigma_s : float
        The servo's own delay beyond ``input_delay_s`` and its standard deviation.
    channel_sigma : numpy.ndarray, shape (6,)
        Residual RMS per channel of :data:`CHANNELS` on the fitted segments, at the estimate.
    vaf_fit_pct, vaf_heldout_pct : dict
        VAF per channel on the fitted and the held-out segments.
    vaf_heldout_start_pct : dict
        The start vehicle's VAF on the held-out segments (with the biases found).
    segment_s : float
    n_fit_segments, n_heldout_segments : int
    evaluations : int
        Flights of the whole log during the fit.
    elapsed_s : float
    heldout : dict
        ``t_s``, ``measured``, ``simulated`` and ``start`` (the start vehicle's model) (n, 6) on
        the held-out segments, for figures, and ``segment`` (n,) the segment of each sample.
    """

    vehicle: VehicleParams
    start: VehicleParams
    estimates: tuple[Estimate, ...]
    correlation: np.ndarray
    gyro_bias_B_radps: np.ndarray
    accel_bias_B_mps2: np.ndarray
    input_delay_s: float
    input_delay_sigma_s: float
    servo_delay_s: float
    servo_delay_sigma_s: float
    channel_sigma: np.ndarray
    vaf_fit_pct: dict[str, float]
    vaf_heldout_pct: dict[str, float]
    vaf_heldout_start_pct: dict[str, float]
    segment_s: float
    n_fit_segments: int
    n_heldout_segments: int
    evaluations: int
    elapsed_s: float
    heldout: dict[str, np.ndarray]

    def estimate(self, name: str) -> Estimate:
        return next(e for e in self.estimates if e.name == name)


LEAD_IN, FIT, HELD_OUT = 0, 1, 2
"""What a segment is for: the first ``lead_in_s`` of an airborne stretch settles the model's
actuators and the log's estimator and is not compared; of the rest, every fourth is held out."""


def segments(log: FlightLog, segment_s: float, lead_in_s: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """The segments of a log: ``(S, 2)`` sample ranges ``[start, end)`` and what each is for
    (:data:`LEAD_IN`, :data:`FIT`, :data:`HELD_OUT`).

    Each airborne stretch (a gap in the log's samples ends one) starts with a lead-in of
    ``lead_in_s``, then consecutive windows of
    ``segment_s`` (a remainder shorter than a window is left out); of the windows, every fourth
    (over the whole log) is held out.
    """
    t, air = log.t_s, log.airborne
    gap_s = 10.0 * float(np.median(np.diff(t)))  # a longer gap between samples ends a stretch
    out, use = [], []
    k, n, count = 0, t.shape[0], 0
    while k < n:
        if not air[k]:
            k += 1
            continue
        end = k + 1
        while end < n and air[end] and t[end] - t[end - 1] <= gap_s:
            end += 1
        s = int(np.searchsorted(t, t[k] + lead_in_s, side="left"))
        if s > k and s < end:
            out.append((k, s))
            use.append(LEAD_IN)
        while s < end:
            e = int(np.searchsorted(t, t[s] + segment_s - 1e-9, side="left"))
            if e >= end or e <= s + 1:  # a window ends on a sample of its stretch
                break
            out.append((s, e))
            use.append(HELD_OUT if count % _HELD_OUT_EVERY == _HELD_OUT_EVERY - 1 else FIT)
            count += 1
            s = e
        k = end
    return np.array(out, dtype=np.int64).reshape(-1, 2), np.array(use, dtype=np.int64)


_AXES = (("roll", 0, "gyro"), ("pitch", 1, "gyro"), ("yaw", 2, "gyro"), ("thrust", 2, "accel"))
_MIN_RATE_RMS = math.radians(3.0)
_MIN_ACCEL_RMS = 0.3
_SNR = 5.0


def check_excitation(log: FlightLog) -> dict[str, float]:
    """The RMS variation of each axis in the air (roll, pitch, yaw rate in rad/s; thrust as the
    vertical specific force in m/s²).

    Raises
    ------
    LogError
        For every axis whose variation is below both its floor (3 °/s, 0.3 m/s²) and five times
        the log's sample-to-sample noise on it: the model cannot be fitted on that axis.
    """
    air = log.airborne
    out: dict[str, float] = {}
    problems = []
    for axis, i, kind in _AXES:
        y = (log.gyro_B_radps if kind == "gyro" else log.accel_B_mps2)[air, i]
        rms = float(np.std(y)) if y.size > 2 else 0.0
        noise = float(np.std(np.diff(y)) / math.sqrt(2.0)) if y.size > 2 else 0.0
        floor = max(_MIN_RATE_RMS if kind == "gyro" else _MIN_ACCEL_RMS, _SNR * noise)
        out[axis] = rms
        if rms < floor:
            shown = f"{math.degrees(rms):.2g} °/s" if kind == "gyro" else f"{rms:.2g} m/s²"
            need = f"{math.degrees(floor):.2g} °/s" if kind == "gyro" else f"{floor:.2g} m/s²"
            problems.append(
                f"{axis} ({'body rate' if kind == 'gyro' else 'vertical specific force'} {shown} RMS in the air, "
                f"needs > {need})"
            )
    if problems:
        raise LogError(
            log.source,
            "has no excitation on " + ", ".join(problems) + ": fly chirps or doublets on that axis "
            "(ArduCopter's SystemID mode 25 with SID_AXIS for it)",
        )
    return out


class _Problem:
    """The residuals of one log for the unknowns in ``free`` (the rest held), and their Jacobian.

    The parameter vector is ``[theta (free), b_g (3), b_a (3), delay, (dw, dv) (6 per fitted segment)]``.
    """

    def __init__(self, log: FlightLog, start: VehicleParams, free: list[Unknown], segs: np.ndarray, use: np.ndarray):
        fit_mask = use == FIT
        self.log, self.start, self.free = log, start, free
        self.seg_start = np.ascontiguousarray(segs[:, 0])
        self.segs, self.fit_mask = segs, fit_mask
        self.fit_segs = segs[fit_mask]
        self.n_fit = int(fit_mask.sum())
        self.base = {u.name: u.get(start) for u in UNKNOWNS}
        for name in ("drag_xy", "drag_z"):
            if self.base[name] <= 0.0:
                self.base[name] = _ZERO_DRAG_START
        self.seg_end = np.ascontiguousarray(segs[:, 1])
        self.seg_jump = np.ascontiguousarray(use == LEAD_IN)
        body = np.empty((segs.shape[0], BODY_SIZE))
        body[:, 0:3] = log.v_W_mps[self.seg_start]
        body[:, 3:7] = log.q_WB[self.seg_start]
        body[:, 7:10] = log.gyro_B_radps[self.seg_start]
        self.body_measured = body
        self.rows = np.concatenate([np.arange(s, e) for s, e in self.fit_segs])
        self.row_segment = np.concatenate([np.full(e - s, j) for j, (s, e) in enumerate(self.fit_segs)])
        self.measured = np.concatenate([log.gyro_B_radps, log.accel_B_mps2], axis=1)
        self.sos = [self._sos(log.gyro_filter_hz), self._sos(log.accel_filter_hz)]
        self.sigma = np.ones(6)
        self.evaluations = 0
        self.nf = len(free)
        self.n_params = self.nf + _GLOBAL + _PER_SEGMENT * self.n_fit
        self.period_s = float(np.median(np.diff(log.t_s)))
        self._cache: tuple[bytes, np.ndarray] | None = None
        self._pool = ThreadPoolExecutor(max_workers=max(1, min(os.cpu_count() or 1, 4)))

    def _sos(self, cutoff_hz: float):
        if cutoff_hz <= 0.0:
            return None
        fs = 1.0 / float(np.median(np.diff(self.log.t_s)))
        if cutoff_hz >= 0.45 * fs:
            return None
        return scipy.signal.butter(2, cutoff_hz, fs=fs, output="sos")

    def vehicle(self, theta_free: np.ndarray) -> VehicleParams:
        v = self.start
        for u, th in zip(self.free, theta_free, strict=True):
            v = u.put(v, self.base[u.name] * math.exp(th))
        return v

    def simulate(self, theta: np.ndarray) -> np.ndarray:
        """Model outputs (n, 6) with biases added, through the IMU filter, at every segment sample
        (NaN from a sample where the flight stopped being finite)."""
        nf = self.nf
        v = self.vehicle(theta[:nf])
        b_g, b_a = theta[nf : nf + 3], theta[nf + 3 : nf + 6]
        body = self.body_measured.copy()
        body[:, 7:10] -= b_g
        offsets = theta[nf + _GLOBAL :].reshape(-1, _PER_SEGMENT)
        body[self.fit_mask, 7:10] += offsets[:, 0:3]
        body[self.fit_mask, 0:3] += offsets[:, 3:6]
        n = self.log.t_s.shape[0]
        w, f = np.zeros((n, 3)), np.zeros((n, 3))
        log = self.log
        args = (self.seg_start, self.seg_end, self.seg_jump, body, w, f)
        u = self.delayed(theta[nf + 6], theta[nf + 7])
        k_bad = replay_outputs_into(vehicle_record(v), log.t_s, u, log.plant_step_s, log.imu_window_s,
                                     log.imu_delta_angles, *args)  # fmt: skip
        self.evaluations += 1
        y = np.concatenate([w + b_g, f + b_a], axis=1)
        y[k_bad:] = np.nan
        for s, e in self.segs:
            for sos, cols in ((self.sos[0], slice(0, 3)), (self.sos[1], slice(3, 6))):
                if sos is not None:
                    seg = y[s:e, cols]
                    zi = scipy.signal.sosfilt_zi(sos)[:, :, None] * seg[0][None, None, :]
                    y[s:e, cols] = scipy.signal.sosfilt(sos, seg, axis=0, zi=zi)[0]
        return y

    def delayed(self, delay_s: float, servo_delay_s: float) -> np.ndarray:
        """The commands delayed by ``delay_s``, the servo's by ``delay_s + servo_delay_s``: a whole
        number of sample periods and a blend of the two commands around the fraction (module
        docstring, 2)."""
        u = self.log.command
        out = np.empty_like(u)
        idx = np.arange(u.shape[0])
        for cols, d in ((slice(0, U_TILT), delay_s), (slice(U_TILT, U_TILT + 1), delay_s + servo_delay_s)):
            n = int(max(d, 0.0) // self.period_s)
            a = max(d, 0.0) / self.period_s - n
            out[:, cols] = (1.0 - a) * u[np.maximum(idx - n, 0), cols] + a * u[np.maximum(idx - n - 1, 0), cols]
        return out

    def _fitted(self, theta: np.ndarray) -> np.ndarray:
        """The weighted model outputs on the fitted rows, (rows, 6); the last one is kept."""
        key = theta.tobytes()
        if self._cache is None or self._cache[0] != key:
            self._cache = (key, self.simulate(theta)[self.rows] / self.sigma)
        return self._cache[1]

    def residual(self, theta: np.ndarray) -> np.ndarray:
        """The weighted output errors, then the velocity offsets over their prior (module
        docstring, 2)."""
        r = (self._fitted(theta) - self.measured[self.rows] / self.sigma).ravel()
        prior = theta[self.nf + _GLOBAL :].reshape(-1, _PER_SEGMENT)[:, 3:6].ravel() / _VELOCITY_PRIOR_MPS
        return np.concatenate([np.where(np.isfinite(r), r, 1e6), prior])

    def jacobian(self, theta: np.ndarray) -> scipy.sparse.csr_matrix:
        """Forward differences of the flights: one per free unknown and gyro bias, six for all the
        segments' start rates and velocities at once (each segment's rows see only its own); the
        accelerometer bias adds to its channel (exact). The flights run on a thread each
        (the compiled replay releases the GIL)."""
        y0 = self._fitted(theta)
        nf, n_rows = self.nf, self.rows.size
        h = _DIFF_STEP
        steps = []
        columns = [*range(nf + 3), nf + 6, nf + 7]  # the unknowns, the gyro bias, the delays
        for j in columns:
            t = theta.copy()
            t[j] += h
            steps.append(t)
        for j in range(_PER_SEGMENT):
            t = theta.copy()
            t[nf + _GLOBAL + j :: _PER_SEGMENT] += h
            steps.append(t)
        outs = list(self._pool.map(lambda t: self.simulate(t)[self.rows] / self.sigma, steps))
        dense = np.zeros((n_rows * 6, nf + _GLOBAL))
        for i, j in enumerate(columns):
            dense[:, j] = ((outs[i] - y0) / h).ravel()
        for j in range(3):
            dense[3 + j :: 6, nf + 3 + j] = 1.0 / self.sigma[3 + j]
        n_global = len(columns)
        block = np.stack([((outs[n_global + j] - y0) / h).ravel() for j in range(_PER_SEGMENT)], axis=1)
        # each row belongs to one segment, whose columns only it sees
        row_ids = np.repeat(np.arange(n_rows * 6), _PER_SEGMENT)
        seg = np.repeat(self.row_segment, 6)
        col_ids = (nf + _GLOBAL + _PER_SEGMENT * seg[:, None] + np.arange(_PER_SEGMENT)[None, :]).ravel()
        seg_part = scipy.sparse.csr_matrix(
            (np.nan_to_num(block.ravel()), (row_ids, col_ids)), shape=(n_rows * 6, self.n_params)
        )
        dense_full = scipy.sparse.hstack(
            [scipy.sparse.csr_matrix(dense), scipy.sparse.csr_matrix((n_rows * 6, _PER_SEGMENT * self.n_fit))],
            format="csr",
        )
        n_prior = 3 * self.n_fit
        cols = (nf + _GLOBAL + _PER_SEGMENT * np.arange(self.n_fit)[:, None] + 3 + np.arange(3)[None, :]).ravel()
        prior = scipy.sparse.csr_matrix(
            (np.full(n_prior, 1.0 / _VELOCITY_PRIOR_MPS), (np.arange(n_prior), cols)), shape=(n_prior, self.n_params)
        )
        return scipy.sparse.vstack([dense_full + seg_part, prior], format="csr")

    def close(self) -> None:
        self._pool.shutdown()


def _vaf(measured: np.ndarray, simulated: np.ndarray) -> dict[str, float]:
    out = {}
    for c, name in enumerate(CHANNELS):
        m, y = measured[:, c], simulated[:, c]
        ok = np.isfinite(y)
        var = float(np.var(m[ok])) if ok.any() else 0.0
        out[name] = float(100.0 * (1.0 - np.var(m[ok] - y[ok]) / var)) if var > 0.0 and ok.all() else float("nan")
    return out


def _solve(
    problem: _Problem, theta0: np.ndarray, progress, tolerance: float = 1e-6, max_steps: int = 40, x_scale="jac"
) -> scipy.optimize.OptimizeResult:
    """Trust-region least squares from ``theta0``, the variables scaled by ``x_scale``."""
    nf = len(problem.free)
    lo = np.full(problem.n_params, -np.inf)
    hi = np.full(problem.n_params, np.inf)
    lo[:nf], hi[:nf] = -_BOUND, _BOUND
    lo[nf + 6], hi[nf + 6] = 0.0, _MAX_DELAY_S
    lo[nf + 7], hi[nf + 7] = 0.0, _MAX_SERVO_DELAY_S
    theta0 = np.clip(theta0, lo + 1e-9, hi - 1e-9)

    def fun(theta):
        r = problem.residual(theta)
        if progress is not None:
            progress(problem.evaluations, float(r @ r))
        return r

    return scipy.optimize.least_squares(
        fun,
        theta0,
        jac=lambda theta: problem.jacobian(theta),
        bounds=(lo, hi),
        method="trf",
        x_scale=x_scale,
        xtol=tolerance,
        ftol=tolerance,
        max_nfev=max_steps,
    )


def _covariance(problem: _Problem, sol) -> np.ndarray:
    """The larger of the classical and the segment-clustered covariance (module docstring, 4)."""
    J = scipy.sparse.csr_matrix(sol.jac)
    r = sol.fun
    M = (J.T @ J).toarray()
    M_inv = np.linalg.pinv(M, rcond=1e-12, hermitian=True)
    scores: dict[int, np.ndarray] = {}
    row = 0
    clusters = np.cumsum(~problem.fit_mask)[problem.fit_mask]  # the fitted segments between two others
    for c, (s, e) in zip(clusters, problem.fit_segs, strict=True):
        n = 6 * (e - s)
        g = np.asarray(J[row : row + n].T @ r[row : row + n]).ravel()
        scores[int(c)] = scores[int(c)] + g if int(c) in scores else g
        row += n
    G = np.array(list(scores.values()))
    S = G.shape[0]
    sandwich = M_inv @ (G.T @ G) @ M_inv * (S / max(S - 1, 1))
    dof = max(r.size - problem.n_params, 1)
    classical = M_inv * float(r @ r) / dof
    cov = sandwich.copy()
    d = np.sqrt(np.maximum(np.diag(sandwich), np.diag(classical)) / np.maximum(np.diag(sandwich), 1e-300))
    return cov * np.outer(d, d)


def identify(
    log: FlightLog,
    start: VehicleParams,
    segment_s: float = 1.0,
    progress: Callable[[str], None] | None = None,
) -> Identification:
    """Fit :data:`UNKNOWNS` of ``start`` (its mass, geometry and limits held) to ``log``.

    Parameters
    ----------
    log : FlightLog
    start : VehicleParams
        The vehicle the fit starts from and whose other parameters it keeps.
    segment_s : float
        Length of a segment (s, 0.2-10).
    progress : callable, optional
        Called with a line of text as the fit goes on.

    Raises
    ------
    LogError
        When the log is too short for four segments after its lead-ins, or an axis was never
        excited.
    """
    t0 = time.perf_counter()
    if not 0.2 <= segment_s <= 10.0:
        raise ValueError(f"segment_s must be in [0.2, 10] s, got {segment_s!r}")
    check_excitation(log)
    segs, use = segments(log, segment_s)
    if int(np.sum(use != LEAD_IN)) < _HELD_OUT_EVERY:
        raise LogError(
            log.source,
            f"has {log.airborne_s:.1f} s in the air, {int(np.sum(use != LEAD_IN))} segments of {segment_s:g} s after "
            f"each take-off's first second; needs at least {_HELD_OUT_EVERY} "
            f"({_HELD_OUT_EVERY * segment_s + 1:g} s in the air)",
        )
    fit_mask = use == FIT
    say = progress or (lambda _text: None)
    # held (relative sigma) from the start: what the log's kind cannot determine by its model error alone
    held: dict[str, float] = {
        u.name: k for u in UNKNOWNS if 2.0 * (k := log.model_error_rel.get(u.name, 0.0)) > UNDETERMINED_2SIGMA
    }
    if held:
        say(f"not determined by this kind of log (its model error): {', '.join(held)}; held at the start's value")
    free = [u for u in UNKNOWNS if u.name not in held]
    evaluations = 0
    theta_by_name = {u.name: 0.0 for u in UNKNOWNS}
    sigma = None
    rest = None  # the biases, delay and segment offsets of the attempt before
    problem = None
    for attempt in range(3):
        if problem is not None:
            problem.close()
        problem = _Problem(log, start, free, segs, use)
        nf = len(free)
        theta = np.zeros(problem.n_params)
        theta[:nf] = [theta_by_name[u.name] for u in free]
        theta[nf + 6] = theta[nf + 7] = 0.002
        if rest is not None:
            theta[nf:] = rest

        def tick(n, cost, attempt=attempt):
            if n % 25 == 0:
                say(f"fit {attempt + 1}: {n} flights of the log, cost {cost:.6g}")

        if sigma is None:  # a first, rough pass weighted by the channels' spread gives the weights
            problem.sigma = np.std(problem.measured[problem.rows], axis=0) + 1e-12
            rough = _solve(problem, theta, tick, tolerance=1e-3, max_steps=15)
            resid = (rough.fun[: 6 * problem.rows.size] * np.tile(problem.sigma, problem.rows.size)).reshape(-1, 6)
            sigma = np.sqrt(np.mean(resid**2, axis=0)) + 1e-12
            theta = rough.x
        problem.sigma = sigma
        sol = _solve(problem, theta, tick)
        if sol.status == 3 and sol.nfev <= 3:
            # SciPy's "trf" also ends on its step test when a first step is rejected and the
            # shrunk one is small in the Jacobian's scaling, far from the minimum (6 of 11 SITL
            # logs): on from there with the variables unscaled (31 steps to the minimum on one)
            say(f"fit {attempt + 1}: stopped after {sol.nfev} steps by a rejected one; on from there")
            sol = _solve(problem, sol.x, tick, x_scale=1.0)
        rest = sol.x[nf:].copy()
        final_rms = np.sqrt(
            np.mean(
                (sol.fun[: 6 * problem.rows.size] * np.tile(problem.sigma, problem.rows.size)).reshape(-1, 6) ** 2,
                axis=0,
            )
        )
        say(
            f"fit {attempt + 1}: {sol.nfev} steps, {problem.evaluations} flights of the log; residual RMS "
            + np.array2string(final_rms, precision=3)
        )
        evaluations += problem.evaluations
        cov = _covariance(problem, sol)
        sig = np.sqrt(np.diag(cov)[:nf])
        total = [math.hypot(float(s), log.model_error_rel.get(u.name, 0.0)) for u, s in zip(free, sig, strict=True)]
        wide = [u for u, s in zip(free, total, strict=True) if 2.0 * s > UNDETERMINED_2SIGMA]
        for u, th in zip(free, sol.x[:nf], strict=True):
            theta_by_name[u.name] = float(th)
        if not wide or attempt == 2:
            break
        say(f"not determined by the log: {', '.join(u.name for u in wide)}; held at the start's value, fitted again")
        for u in wide:
            held[u.name] = total[free.index(u)]
            theta_by_name[u.name] = 0.0
        free = [u for u in free if u not in wide]

    vehicle = problem.vehicle(sol.x[:nf])
    estimates = []
    for u in UNKNOWNS:
        if u in free:
            i = free.index(u)
            value = u.get(vehicle)
            k = log.model_error_rel.get(u.name, 0.0)  # module docstring, 5: in total[i] with the statistical one
            estimates.append(Estimate(u.name, u.key, u.unit, value, value * total[i], u.get(start), True, value * k))
        else:
            value = u.get(start)
            base = abs(problem.base[u.name])
            model = base * log.model_error_rel.get(u.name, 0.0)
            sigma = base * held.get(u.name, math.inf)
            estimates.append(Estimate(u.name, u.key, u.unit, value, sigma, value, False, model))
    sd = np.sqrt(np.diag(cov)[:nf])
    corr = cov[:nf, :nf] / np.outer(sd, sd)
    b_g, b_a = sol.x[nf : nf + 3].copy(), sol.x[nf + 3 : nf + 6].copy()
    delay, delay_sigma = float(sol.x[nf + 6]), float(np.sqrt(cov[nf + 6, nf + 6]))
    servo_delay, servo_delay_sigma = float(sol.x[nf + 7]), float(np.sqrt(cov[nf + 7, nf + 7]))

    y_fit = problem.simulate(sol.x)
    theta_out = sol.x.copy()
    theta_out[nf + _GLOBAL :] = 0.0
    y_out = problem.simulate(theta_out)
    theta_start = np.zeros_like(sol.x)
    theta_start[nf : nf + _GLOBAL] = sol.x[nf : nf + _GLOBAL]  # the start vehicle, the biases and delay found
    y_start = problem.simulate(theta_start)
    held_rows = np.concatenate([np.arange(s, e) for s, e in segs[use == HELD_OUT]])
    held_seg = np.concatenate([np.full(e - s, j) for j, (s, e) in enumerate(segs[use == HELD_OUT])])
    m = problem.measured
    problem.close()
    return Identification(
        vehicle=_validated(vehicle, start),
        start=start,
        estimates=tuple(estimates),
        correlation=corr,
        gyro_bias_B_radps=b_g,
        accel_bias_B_mps2=b_a,
        input_delay_s=delay,
        input_delay_sigma_s=delay_sigma,
        servo_delay_s=servo_delay,
        servo_delay_sigma_s=servo_delay_sigma,
        channel_sigma=final_rms,
        vaf_fit_pct=_vaf(m[problem.rows], y_fit[problem.rows]),
        vaf_heldout_pct=_vaf(m[held_rows], y_out[held_rows]),
        vaf_heldout_start_pct=_vaf(m[held_rows], y_start[held_rows]),
        segment_s=segment_s,
        n_fit_segments=int(fit_mask.sum()),
        n_heldout_segments=int((use == HELD_OUT).sum()),
        evaluations=evaluations,
        elapsed_s=time.perf_counter() - t0,
        heldout={
            "t_s": log.t_s[held_rows],
            "measured": m[held_rows],
            "simulated": y_out[held_rows],
            "start": y_start[held_rows],
            "segment": held_seg,
        },
    )


def _validated(vehicle: VehicleParams, start: VehicleParams) -> VehicleParams:
    """The identified vehicle through the vehicle file's own validation."""
    table = vehicle.to_table()
    changes = {
        "rotor.thrust_coeff_Ns2prad2": vehicle.rotor.thrust_coeff_Ns2prad2,
        "rotor.reaction_coeff_m": vehicle.rotor.reaction_coeff_m,
        "rotor.time_constant_s": vehicle.rotor.time_constant_s,
        "servo.time_constant_s": vehicle.servo.time_constant_s,
        "inertia_kgm2": table["inertia_kgm2"],
        "drag.quadratic_Ns2pm2": list(vehicle.drag.quadratic_Ns2pm2),
    }
    return start.replace(**changes)
