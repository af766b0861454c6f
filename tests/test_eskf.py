"""The error-state Kalman filter (:mod:`tricopter.estimation.eskf`) on synthetic data.

Every test builds its own truth: a smooth trajectory with analytic position, velocity and
acceleration and an analytic Z-Y-X attitude (its body rate ``w_B = Psi(euler) euler_dot``
analytic too), the ideal IMU of it (``f_B = R^T (a_W - g_W)``, ``gyro = w_B``) with seeded noise
and biases where a test wants them, and measurement events. A compiled driver hands the IMU
samples and the measurements to the filter as the flight sensors' loop does (what arrives with an
IMU sample before it) and logs the outputs; the simulator loop plays no part.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba as nb
import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.stats import chi2

from tricopter.errors import ParameterError
from tricopter.estimation import (
    BARO,
    ERR_BA,
    ERR_BG,
    ERR_P,
    ERR_SIZE,
    ERR_THETA,
    ERR_V,
    ESKF_LOG_NAMES,
    ESKF_LOG_SIZE,
    ESKF_STATE,
    HEADING,
    IMU_BUFFER_CAPACITY,
    MEAS_QUEUE_CAPACITY,
    POSITION,
    VELOCITY,
    eskf_imu_into,
    eskf_log_into,
    eskf_measure_into,
    eskf_output_into,
    eskf_params,
    eskf_reset_into,
)
from tricopter.params import new_record
from tricopter.rotation import (
    euler_from_quat,
    euler_rate_matrix,
    quat_conjugate,
    quat_from_euler,
    quat_multiply,
    quat_to_rotmat,
    wrap_angle,
)
from tricopter.sensors.suite import MEAS_EULER, MEAS_P_W, MEAS_SIZE, MEAS_V_W, MEAS_W_B

GRAVITY = 9.80665
RATE_HZ = 500.0
G_W = np.array([0.0, 0.0, -GRAVITY])
COL = {name: i for i, name in enumerate(ESKF_LOG_NAMES)}
SNAP_SIZE = 17  # t, p (3), v (3), q (4), b_g (3), b_a (3) of the delayed filter

# A consumer MEMS IMU (the flight sensors' defaults) and a worse one that makes the process noise
# matter in the consistency test.
ICM = {
    "gyro_noise_density_radps_rthz": math.radians(0.0028),
    "accel_noise_density_mps2_rthz": 70e-6 * GRAVITY,
    "gyro_bias_walk_radps_rts": 3e-5,
    "accel_bias_walk_mps2_rts": 3e-4,
}
NOISY_IMU = {
    "gyro_noise_density_radps_rthz": 5e-4,
    "accel_noise_density_mps2_rthz": 5e-3,
    "gyro_bias_walk_radps_rts": 2e-4,
    "accel_bias_walk_mps2_rts": 2e-3,
}


# -- the truth ------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Truth:
    """Samples of a trajectory at the IMU rate, ``t[0] = 0``; arrays ``(n, k)``."""

    t: np.ndarray
    p: np.ndarray
    v: np.ndarray
    q: np.ndarray
    w_B: np.ndarray
    f_B: np.ndarray


def trajectory(duration_s: float, speed: float = 1.0, rate_hz: float = RATE_HZ) -> Truth:
    """Sinusoids in position (``speed`` scales the horizontal ones' amplitudes) and in roll, pitch
    and yaw (plus a steady yaw rate), all analytic to the acceleration and the body rate."""
    t = np.arange(round(duration_s * rate_hz) + 1) / rate_hz
    amp = np.array([2.0 * speed, 1.5 * speed, 0.5])
    om = np.array([0.7, 0.9, 1.3])
    ph = np.array([0.0, 0.5, 1.0])
    arg = np.outer(t, om) + ph
    p = amp * np.sin(arg)
    v = amp * om * np.cos(arg)
    a = -amp * om**2 * np.sin(arg)
    e_amp = np.array([0.30, 0.25, 0.40])
    e_om = np.array([1.1, 0.8, 0.5])
    e_ph = np.array([0.0, 0.3, 0.0])
    yaw_rate = 0.2
    e_arg = np.outer(t, e_om) + e_ph
    euler = e_amp * np.sin(e_arg)
    euler[:, 2] += yaw_rate * t
    euler_dot = e_amp * e_om * np.cos(e_arg)
    euler_dot[:, 2] += yaw_rate
    q = quat_from_euler(euler)
    w_B = np.einsum("nij,nj->ni", euler_rate_matrix(euler), euler_dot)
    R = quat_to_rotmat(q)
    f_B = np.einsum("nji,nj->ni", R, a - G_W)
    return Truth(t, p, v, q, w_B, f_B)


@dataclass(frozen=True)
class Imu:
    """IMU samples and the true biases at each."""

    gyro: np.ndarray
    accel: np.ndarray
    b_g: np.ndarray
    b_a: np.ndarray


def imu(truth: Truth, rng=None, model=None, b_g0=(0.0, 0.0, 0.0), b_a0=(0.0, 0.0, 0.0)) -> Imu:
    """The IMU of ``truth``: white noise of the densities of ``model`` and biases that start at
    ``b_g0``, ``b_a0`` and walk with its intensities (``rng`` None: no noise, constant biases)."""
    n = truth.t.size
    dt = 1.0 / RATE_HZ
    b_g = np.tile(np.asarray(b_g0, float), (n, 1))
    b_a = np.tile(np.asarray(b_a0, float), (n, 1))
    gyro = truth.w_B + b_g
    accel = truth.f_B + b_a
    if rng is not None:
        walk_g = model["gyro_bias_walk_radps_rts"] * math.sqrt(dt) * rng.standard_normal((n, 3))
        walk_a = model["accel_bias_walk_mps2_rts"] * math.sqrt(dt) * rng.standard_normal((n, 3))
        walk_g[0] = walk_a[0] = 0.0
        b_g = b_g + np.cumsum(walk_g, axis=0)
        b_a = b_a + np.cumsum(walk_a, axis=0)
        gyro = truth.w_B + b_g + model["gyro_noise_density_radps_rthz"] / math.sqrt(dt) * rng.standard_normal((n, 3))
        accel = truth.f_B + b_a + model["accel_noise_density_mps2_rthz"] / math.sqrt(dt) * rng.standard_normal((n, 3))
    return Imu(gyro, accel, b_g, b_a)


@dataclass(frozen=True)
class Events:
    """Measurements handed to the filter after IMU step ``step`` (sorted by it)."""

    step: np.ndarray
    sensor: np.ndarray
    t_sample: np.ndarray
    value: np.ndarray

    @staticmethod
    def merge(*parts: Events) -> Events:
        step = np.concatenate([e.step for e in parts])
        order = np.argsort(step, kind="stable")
        return Events(
            step[order],
            np.concatenate([e.sensor for e in parts])[order],
            np.concatenate([e.t_sample for e in parts])[order],
            np.concatenate([e.value for e in parts])[order],
        )


def sensor(
    truth: Truth,
    code: int,
    rate_hz: float,
    std,
    rng,
    latency_s: float = 0.0,
    stamp_on_arrival: bool = False,
    outage=None,
    glitch=None,
    glitch_value=(0.0, 0.0, 0.0),
) -> Events:
    """Samples of one sensor every ``1 / rate_hz`` (from ``t = 0``) with white noise ``std``,
    handed over ``latency_s`` later, stamped with their sample time (or, ``stamp_on_arrival``,
    with their arrival time: a filter that ignores the latency). ``outage``: a window ``[a, b)``
    without samples; ``glitch``: one with ``glitch_value`` added."""
    every = round(RATE_HZ / rate_hz)
    lat = round(latency_s * RATE_HZ)
    idx = np.arange(0, truth.t.size, every)  # the draws do not depend on the latency
    t = truth.t[idx]
    if code == POSITION:
        clean = truth.p[idx]
    elif code == VELOCITY:
        clean = truth.v[idx]
    elif code == BARO:
        clean = np.column_stack([truth.p[idx, 2], np.zeros((idx.size, 2))])
    else:
        clean = np.column_stack([euler_from_quat(truth.q[idx])[:, 2], np.zeros((idx.size, 2))])
    value = clean + np.asarray(std, float) * rng.standard_normal((idx.size, 3))
    if code in (BARO, HEADING):
        value[:, 1:] = 0.0
    if code == HEADING:
        value[:, 0] = wrap_angle(value[:, 0])
    if glitch is not None:
        value[(t >= glitch[0]) & (t < glitch[1])] += glitch_value
    step = idx + lat
    keep = step < truth.t.size
    if outage is not None:
        keep &= ~((t >= outage[0]) & (t < outage[1]))
    step = np.minimum(step, truth.t.size - 1)
    stamp = truth.t[step] if stamp_on_arrival else t
    return Events(step[keep], np.full(keep.sum(), code), stamp[keep], value[keep])


NO_EVENTS = Events(np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0), np.zeros((0, 3)))


# -- running the filter -----------------------------------------------------------------------------
@nb.njit(cache=True)
def _drive(ep, es, t, gyro, accel, ev_step, ev_sensor, ev_t, ev_value, snap_every, log, meas, snaps, snap_P):
    e = 0
    ns = 0
    for k in range(t.size):
        while e < ev_step.size and ev_step[e] == k:  # what arrived with this IMU sample, before it
            eskf_measure_into(ep, es, ev_sensor[e], ev_t[e], ev_value[e])
            e += 1
        eskf_imu_into(ep, es, t[k], gyro[k], accel[k])
        eskf_log_into(es, log[k])
        eskf_output_into(ep, es, meas[k])
        if k % snap_every == 0:
            snaps[ns, 0] = es.t_s
            for i in range(3):
                snaps[ns, 1 + i] = es.p_W[i]
                snaps[ns, 4 + i] = es.v_W[i]
                snaps[ns, 11 + i] = es.b_g[i]
                snaps[ns, 14 + i] = es.b_a[i]
            for i in range(4):
                snaps[ns, 7 + i] = es.q_WB[i]
            snap_P[ns] = es.P
            ns += 1


@dataclass(frozen=True)
class Run:
    """What a run logged: every step's log row and MEAS output, and snapshots of the delayed filter."""

    log: np.ndarray
    meas: np.ndarray
    snaps: np.ndarray
    P: np.ndarray
    es: np.record


def params(delay_s: float = 0.0, model=ICM, **kw) -> np.record:
    base = {
        "imu_rate_hz": RATE_HZ,
        "position_std_m": 0.001,
        "velocity_std_mps": 0.05,
        "baro_std_m": 0.1,
        "heading_std_rad": math.radians(0.5),
        "delay_s": delay_s,
    }
    return eskf_params(**{**base, **model, **kw})


def run_filter(ep, truth, meas_imu, x0, P0_diag, events=NO_EVENTS, snap_every=25) -> Run:
    """Reset at ``t = 0`` to ``x0 = (p, v, q, b_g, b_a)``, then feed every IMU sample (the first, at
    ``t = 0``, starts the integration) and every event."""
    es = new_record(ESKF_STATE)
    p, v, q, b_g, b_a = (np.asarray(x, float) for x in x0)
    eskf_reset_into(ep, es, 0.0, p, v, q, b_g, b_a, np.asarray(P0_diag, float))
    n = truth.t.size
    log = np.zeros((n, ESKF_LOG_SIZE))
    meas = np.zeros((n, MEAS_SIZE))
    n_snap = (n - 1) // snap_every + 1
    snaps = np.zeros((n_snap, SNAP_SIZE))
    snap_P = np.zeros((n_snap, ERR_SIZE, ERR_SIZE))
    _drive(
        ep, es, truth.t, meas_imu.gyro, meas_imu.accel,
        events.step.astype(np.int64), events.sensor.astype(np.int64), events.t_sample,
        np.ascontiguousarray(events.value), snap_every, log, meas, snaps, snap_P,
    )  # fmt: skip
    return Run(log, meas, snaps, snap_P, es)


def quat_log(q: np.ndarray) -> np.ndarray:
    """Rotation vectors of unit quaternions ``(..., 4)`` (the shorter rotation)."""
    q = np.where(q[..., :1] < 0.0, -q, q)
    s = np.linalg.norm(q[..., 1:], axis=-1, keepdims=True)
    angle = 2.0 * np.arctan2(s, q[..., :1])
    return np.where(s > 1e-12, angle / np.maximum(s, 1e-300), 2.0) * q[..., 1:]


def quat_exp(r: np.ndarray) -> np.ndarray:
    a = np.linalg.norm(r)
    if a == 0.0:
        return np.array([1.0, 0.0, 0.0, 0.0])
    return np.concatenate([[math.cos(a / 2)], math.sin(a / 2) * r / a])


def errors(run: Run, truth: Truth, meas_imu: Imu) -> np.ndarray:
    """Error states ``x_true - x_hat`` (``(n_snap, 15)``, attitude local) of the delayed filter's
    snapshots."""
    s = run.snaps
    k = np.rint(s[:, 0] * RATE_HZ).astype(int)
    e = np.zeros((s.shape[0], ERR_SIZE))
    e[:, ERR_P] = truth.p[k] - s[:, 1:4]
    e[:, ERR_V] = truth.v[k] - s[:, 4:7]
    e[:, ERR_THETA] = quat_log(quat_multiply(quat_conjugate(s[:, 7:11]), truth.q[k]))
    e[:, ERR_BG] = meas_imu.b_g[k] - s[:, 11:14]
    e[:, ERR_BA] = meas_imu.b_a[k] - s[:, 14:17]
    return e


def nees(e: np.ndarray, P: np.ndarray, block: slice = slice(0, ERR_SIZE)) -> np.ndarray:
    eb = e[:, block]
    Pb = P[:, block, block]
    return np.einsum("ni,ni->n", eb, np.linalg.solve(Pb, eb[..., None])[..., 0])


def output_errors(run: Run, truth: Truth) -> dict[str, np.ndarray]:
    """Errors of the current-time output (MEAS layout) per step: position (m), velocity (m/s) and
    attitude (rad, the angle of the rotation between estimate and truth)."""
    q_hat = quat_from_euler(run.meas[:, MEAS_EULER])
    att = np.linalg.norm(quat_log(quat_multiply(quat_conjugate(q_hat), truth.q)), axis=1)
    return {
        "p": np.linalg.norm(run.meas[:, MEAS_P_W] - truth.p, axis=1),
        "v": np.linalg.norm(run.meas[:, MEAS_V_W] - truth.v, axis=1),
        "att": att,
    }


def truth_x0(truth: Truth, meas_imu: Imu | None = None, k: int = 0):
    b_g = np.zeros(3) if meas_imu is None else meas_imu.b_g[k]
    b_a = np.zeros(3) if meas_imu is None else meas_imu.b_a[k]
    return truth.p[k], truth.v[k], truth.q[k], b_g, b_a


def p0_diag(p_m, v_mps, theta_rad, b_g_radps, b_a_mps2) -> np.ndarray:
    return np.repeat(np.array([p_m, v_mps, theta_rad, b_g_radps, b_a_mps2], float) ** 2, 3)


# -- 1. dead reckoning ------------------------------------------------------------------------------
def test_noise_free_dead_reckoning_follows_the_truth():
    """Perfect IMU, perfect start, no aiding: 10 s at 500 Hz of the strapdown alone. The
    second-order integration (trapezoid + coning, exact for linear rates and accelerations) stays
    within 1e-6 rad, 1e-5 m/s and 5e-5 m of the analytic truth (measured: 1.7e-7 rad, 4.3e-6 m/s,
    2.3e-5 m; a first-order Euler step of the same trajectory ends 0.21 m off, see the last
    assertion)."""
    truth = trajectory(10.0)
    ideal = imu(truth)
    run = run_filter(params(), truth, ideal, truth_x0(truth), np.full(ERR_SIZE, 1e-6), snap_every=1)
    err = output_errors(run, truth)
    assert err["att"].max() < 1e-6
    assert err["v"].max() < 1e-5
    assert err["p"].max() < 5e-5
    # the MEAS output: the Euler angles and the body rate are the truth's
    np.testing.assert_allclose(run.meas[:, MEAS_W_B], truth.w_B, atol=1e-12)
    np.testing.assert_allclose(wrap_angle(run.meas[:, MEAS_EULER] - euler_from_quat(truth.q)), 0.0, atol=5e-6)
    # the tolerance is tight enough to catch a first-order integrator
    dt = 1.0 / RATE_HZ
    p = truth.p[0].copy()
    v = truth.v[0].copy()
    q = truth.q[0].copy()
    for k in range(1, truth.t.size):
        a = quat_to_rotmat(q) @ ideal.accel[k] + G_W
        p += v * dt
        v += a * dt
        q = quat_multiply(q, quat_exp(ideal.gyro[k] * dt))
    assert np.linalg.norm(p - truth.p[-1]) > 100 * 5e-5


# -- covariance propagation against a numerical linearization -----------------------------------
def _one_step(ep, x, prev, sample, dt, P=None):
    es = new_record(ESKF_STATE)
    eskf_reset_into(ep, es, 0.0, *x, np.ones(ERR_SIZE))
    if P is not None:
        es.P[:] = P
    eskf_imu_into(ep, es, 0.0, *prev)
    eskf_imu_into(ep, es, dt, *sample)
    return es


def _boxplus(x, d):
    p, v, q, b_g, b_a = x
    return (p + d[ERR_P], v + d[ERR_V], quat_multiply(q, quat_exp(d[ERR_THETA])), b_g + d[ERR_BG], b_a + d[ERR_BA])


def _boxminus(es_b, es_a):
    d = np.zeros(ERR_SIZE)
    d[ERR_P] = es_b.p_W - es_a.p_W
    d[ERR_V] = es_b.v_W - es_a.v_W
    d[ERR_THETA] = quat_log(quat_multiply(quat_conjugate(es_a.q_WB), es_b.q_WB))
    d[ERR_BG] = es_b.b_g - es_a.b_g
    d[ERR_BA] = es_b.b_a - es_a.b_a
    return d


@pytest.mark.parametrize("dt", [0.002, 0.0005])
def test_covariance_propagation_matches_numerical_jacobian(dt):
    """``P <- F P F^T`` (no process noise) equals ``Phi P Phi^T`` with ``Phi`` the central-difference
    Jacobian of the filter's own nominal step with respect to the error state, up to the second-
    order terms Solà's first-order ``F`` leaves out (``O(|f| dt^2)``: 4e-4 at 2 ms). A sign or frame
    error in any block of ``F`` is ~``|f| dt`` = 2e-2 (2 ms) or 5e-3 (0.5 ms)."""
    ep = params(**dict.fromkeys(ICM, 0.0))
    rng = np.random.default_rng(7)
    x = (rng.standard_normal(3), rng.standard_normal(3), quat_exp(rng.standard_normal(3)), 0.1 * rng.standard_normal(3),
         0.3 * rng.standard_normal(3))  # fmt: skip
    prev = (np.array([0.8, -0.5, 1.2]), np.array([2.0, -1.0, 9.5]))
    sample = (np.array([0.9, -0.4, 1.1]), np.array([2.2, -0.8, 9.7]))
    eps = 1e-6
    a = _one_step(ep, x, prev, sample, dt)
    Phi = np.zeros((ERR_SIZE, ERR_SIZE))
    for j in range(ERR_SIZE):
        d = np.zeros(ERR_SIZE)
        d[j] = eps
        plus = _one_step(ep, _boxplus(x, d), prev, sample, dt)
        minus = _one_step(ep, _boxplus(x, -d), prev, sample, dt)
        Phi[:, j] = (_boxminus(plus, a) - _boxminus(minus, a)) / (2 * eps)
    M = rng.standard_normal((ERR_SIZE, ERR_SIZE))
    P0 = M @ M.T / ERR_SIZE + np.eye(ERR_SIZE)
    es = _one_step(ep, x, prev, sample, dt, P0)
    expected = Phi @ P0 @ Phi.T
    scale = 10.0 * dt * dt * 20.0  # |f| dt^2 times the size of P0's entries
    np.testing.assert_allclose(es.P, expected, atol=scale)
    assert np.array_equal(es.P, es.P.T)
    # the first-order terms the check resolves are much larger than its tolerance
    assert np.abs(Phi - np.eye(ERR_SIZE)).max() > 50 * scale / 20.0


def test_strapdown_attitude_is_fourth_order_for_a_linear_rate():
    """For a body rate linear in time the trapezoid plus coning increment is exact to third order
    per step, so the attitude after 1 s converges at fourth order in the step (measured 4.0, and
    8e-12 rad at 250 Hz) against an independent high-order integration of ``q' = q ⊗ w / 2``
    (without the coning term: second order, 3.6e-6 rad)."""
    a = np.array([0.5, -0.3, 1.0])
    b = np.array([2.0, 1.0, -1.5])
    ref = solve_ivp(
        lambda t, q: 0.5 * quat_multiply(q, np.concatenate([[0.0], a + b * t])),
        (0.0, 1.0), [1.0, 0.0, 0.0, 0.0], method="DOP853", rtol=1e-13, atol=1e-13,
    ).y[:, -1]  # fmt: skip
    ref /= np.linalg.norm(ref)
    errs = []
    for rate in (125.0, 250.0):
        ep = params(imu_rate_hz=rate)
        es = new_record(ESKF_STATE)
        eskf_reset_into(ep, es, 0.0, np.zeros(3), np.zeros(3), np.array([1.0, 0, 0, 0]), np.zeros(3), np.zeros(3),
                        np.full(ERR_SIZE, 1e-6))  # fmt: skip
        for k in range(round(rate) + 1):
            eskf_imu_into(ep, es, k / rate, a + b * (k / rate), -G_W)
        errs.append(np.linalg.norm(quat_log(quat_multiply(quat_conjugate(es.out_q_WB), ref))))
    assert errs[1] < 1e-9
    assert math.log2(errs[0] / errs[1]) > 3.5


def _yaw(q: np.ndarray) -> float:
    return float(euler_from_quat(q)[2])


def _batch_update(P, x, H, R, nu):
    """The textbook batch update of ``x``, ``P`` by innovations ``nu`` (rows ``H``, noise ``R``),
    the error injected and the covariance reset ``P <- G P G^T``."""
    S = H @ P @ H.T + R
    K = P @ H.T @ np.linalg.inv(S)
    d = K @ nu
    P1 = P - K @ S @ K.T
    G = np.eye(ERR_SIZE)
    h = 0.5 * d[ERR_THETA]
    G[ERR_THETA, ERR_THETA] -= np.array([[0, -h[2], h[1]], [h[2], 0, -h[0]], [-h[1], h[0], 0]])
    return _boxplus(x, d), G @ P1 @ G.T


def test_updates_match_an_independent_batch_update():
    """One heading and one position vector fused into a random correlated covariance at a strongly
    tilted attitude (roll 40°, pitch 30°) equal the textbook batch update computed here, with the
    heading's row of ``H`` taken by central differences of the Z-Y-X yaw under ``q ⊗ exp(dθ)``, the
    error injected and the covariance reset ``P <- G P G^T``, ``G_θθ = I - [dθ/2]x``, applied."""
    rng = np.random.default_rng(5)
    ep = params(position_std_m=(0.02, 0.03, 0.05), heading_std_rad=0.02)
    M = rng.standard_normal((ERR_SIZE, ERR_SIZE))
    P = 0.05 * (M @ M.T / ERR_SIZE + np.eye(ERR_SIZE))
    x = (rng.standard_normal(3), rng.standard_normal(3), quat_from_euler(np.radians([40.0, 30.0, 100.0])),
         0.01 * rng.standard_normal(3), 0.1 * rng.standard_normal(3))  # fmt: skip

    expected = _batch_update

    def fused(sensor_code, value):
        es = new_record(ESKF_STATE)
        eskf_reset_into(ep, es, 0.0, *x, np.ones(ERR_SIZE))
        es.P[:] = P
        eskf_measure_into(ep, es, sensor_code, 0.0, value)
        assert es.fused[sensor_code] == 1
        return es

    eps = 1e-6
    H = np.zeros((1, ERR_SIZE))
    for j in range(3):
        d = np.zeros(3)
        d[j] = eps
        up, down = _yaw(quat_multiply(x[2], quat_exp(d))), _yaw(quat_multiply(x[2], quat_exp(-d)))
        H[0, ERR_THETA.start + j] = (up - down) / (2 * eps)
    assert abs(H[0, ERR_THETA.start + 1]) > 0.3  # tilted: the yaw depends on the body y error too
    nu = np.array([0.05])
    x1, P1 = expected(P, x, H, np.array([[0.02**2]]), nu)
    es = fused(HEADING, np.array([_yaw(x[2]) + nu[0]]))
    np.testing.assert_allclose(es.P, P1, rtol=1e-7, atol=1e-12)
    for got, want in zip((es.p_W, es.v_W, es.q_WB, es.b_g, es.b_a), x1, strict=True):
        np.testing.assert_allclose(got, want, rtol=1e-7, atol=1e-12)

    H = np.zeros((3, ERR_SIZE))
    H[:, ERR_P] = np.eye(3)
    nu = np.array([0.1, -0.2, 0.05])
    x1, P1 = expected(P, x, H, np.diag(np.array([0.02, 0.03, 0.05]) ** 2), nu)
    es = fused(POSITION, x[0] + nu)
    np.testing.assert_allclose(es.P, P1, rtol=1e-9, atol=1e-14)
    for got, want in zip((es.p_W, es.v_W, es.q_WB, es.b_g, es.b_a), x1, strict=True):
        np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-14)


def test_samples_fused_at_one_grid_time_equal_their_stacked_batch_update():
    """Two position samples and two altitudes, taken 2 and 6 ms after a grid time of the 100 Hz
    filter, wait in the queues and are fused when the filter reaches that time, one update per
    sensor and one injection: the result equals the textbook batch update of the four stacked
    samples computed here (``H`` 8 x 15, each sample's prediction moved to its own time), from a
    random correlated covariance, tilted, turning and moving; the counters count samples."""
    rng = np.random.default_rng(8)
    ep = params(filter_rate_hz=FILTER_HZ, position_std_m=(0.02, 0.03, 0.05), baro_std_m=0.04)
    M = rng.standard_normal((ERR_SIZE, ERR_SIZE))
    P0 = 0.05 * (M @ M.T / ERR_SIZE + np.eye(ERR_SIZE))
    q0 = quat_from_euler(np.radians([20.0, -10.0, 40.0]))
    v0 = np.array([1.0, -0.5, 0.3])
    gyro = np.array([0.1, -0.2, 0.3])
    accel = quat_to_rotmat(q0).T @ np.array([0.5, 0.2, GRAVITY + 0.3])

    def start_and_step(events=()):
        es = new_record(ESKF_STATE)
        eskf_reset_into(ep, es, 0.0, np.zeros(3), v0, q0, np.zeros(3), np.zeros(3), np.ones(ERR_SIZE))
        es.P[:] = P0
        for sensor_code, t_s, value in events:
            eskf_measure_into(ep, es, sensor_code, t_s, value)
        assert es.queue_count.sum() == len(events) and es.fused.sum() == 0
        for k in range(6):  # 0, 2, ..., 10 ms: one filter step, to 10 ms
            eskf_imu_into(ep, es, k / RATE_HZ, gyro, accel)
        return es

    prior = start_and_step()  # what the filter fuses into
    assert prior.t_s == pytest.approx(0.01)
    t_k = np.array([0.012, 0.016])
    dt_k = prior.t_s - t_k
    dt = dt_k[:, None]
    predicted = prior.p_W[None, :] - prior.v_W[None, :] * dt + 0.5 * prior.acc_W_last[None, :] * dt**2
    nu = np.array([[0.10, -0.20, 0.05], [0.06, -0.12, 0.11]])
    nu_z = np.array([-0.03, 0.02])
    z_p, z_b = predicted + nu, predicted[:, 2] + nu_z
    es = start_and_step([(POSITION, t_k[0], z_p[0]), (POSITION, t_k[1], z_p[1]),
                         (BARO, t_k[0], z_b[:1]), (BARO, t_k[1], z_b[1:])])  # fmt: skip
    assert es.fused[POSITION] == 2 and es.fused[BARO] == 2 and es.queue_count.sum() == 0

    x = (prior.p_W.copy(), prior.v_W.copy(), prior.q_WB.copy(), prior.b_g.copy(), prior.b_a.copy())
    H = np.zeros((8, ERR_SIZE))
    H[0:3, ERR_P] = H[3:6, ERR_P] = np.eye(3)
    H[6:8, ERR_P.start + 2] = 1.0
    R = np.diag(np.r_[np.tile(np.array([0.02, 0.03, 0.05]) ** 2, 2), 0.04**2, 0.04**2])
    x1, P1 = _batch_update(prior.P.copy(), x, H, R, np.r_[nu.ravel(), nu_z])
    np.testing.assert_allclose(es.P, P1, rtol=1e-9, atol=1e-14)
    for got, want in zip((es.p_W, es.v_W, es.q_WB, es.b_g, es.b_a), x1, strict=True):
        np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-14)
    assert np.abs(x1[0] - prior.p_W).max() > 0.01  # the updates moved the state


def test_headings_astride_pi_at_one_grid_time_are_averaged_as_angles():
    """A level filter at yaw 0 with a prior yaw std of 1 rad (so that the 5-sigma gate passes them) is
    sent two headings at +-(pi - 0.01) for one grid time: the vehicle points backwards, its two
    readings 0.02 rad apart on either side of the seam. Their innovations wrap to +3.13 and -3.13; averaged as numbers
    they would fuse as no error at all. Averaged as angles they are the textbook batch update of
    the innovations (pi - 0.01, pi + 0.01), computed here; the yaw moves by more than a radian."""
    ep = params(filter_rate_hz=FILTER_HZ, heading_std_rad=0.05, align_s=0.0)
    level = np.array([1.0, 0.0, 0.0, 0.0])
    P0 = np.diag(np.r_[np.full(6, 0.01), 0.01, 0.01, 1.0, np.full(6, 1e-4)])

    def start_and_step(events=()):
        es = new_record(ESKF_STATE)
        eskf_reset_into(ep, es, 0.0, np.zeros(3), np.zeros(3), level, np.zeros(3), np.zeros(3), np.ones(ERR_SIZE))
        es.P[:] = P0
        for sensor_code, t_s, value in events:
            eskf_measure_into(ep, es, sensor_code, t_s, value)
        for k in range(6):  # one filter step, to 10 ms, at rest
            eskf_imu_into(ep, es, k / RATE_HZ, np.zeros(3), np.array([0.0, 0.0, GRAVITY]))
        return es

    prior = start_and_step()
    seam = math.pi - 0.01
    es = start_and_step([(HEADING, 0.012, np.array([seam])), (HEADING, 0.016, np.array([-seam]))])
    assert es.fused[HEADING] == 2
    H = np.zeros((2, ERR_SIZE))
    H[:, ERR_THETA.start + 2] = 1.0  # level: the yaw is the body z error
    x = (prior.p_W.copy(), prior.v_W.copy(), prior.q_WB.copy(), prior.b_g.copy(), prior.b_a.copy())
    x1, P1 = _batch_update(prior.P.copy(), x, H, np.eye(2) * 0.05**2, np.array([seam, 2 * math.pi - seam]))
    np.testing.assert_allclose(es.P, P1, rtol=1e-9, atol=1e-14)
    for got, want in zip((es.p_W, es.v_W, es.q_WB, es.b_g, es.b_a), x1, strict=True):
        np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-14)
    assert abs(_yaw(es.q_WB)) > 1.0


# -- 2. consistency -----------------------------------------------------------------------------------
N_MC = 30


def _mc_run(seed: int, model: dict, filter_model: dict, filter_rate_hz: float | None = None):
    rng = np.random.default_rng(seed)
    truth = trajectory(10.0)
    sig = {"p": 0.3, "v": 0.1, "theta": math.radians(2.0), "b_g": math.radians(0.5), "b_a": 0.1}
    P0 = p0_diag(sig["p"], sig["v"], sig["theta"], sig["b_g"], sig["b_a"])
    meas_imu = imu(truth, rng, model, sig["b_g"] * rng.standard_normal(3), sig["b_a"] * rng.standard_normal(3))
    d0 = np.sqrt(P0) * rng.standard_normal(ERR_SIZE)
    x_true = truth_x0(truth, meas_imu)
    q0 = quat_multiply(x_true[2], quat_conjugate(quat_exp(d0[ERR_THETA])))
    x0 = (x_true[0] - d0[ERR_P], x_true[1] - d0[ERR_V], q0, x_true[3] - d0[ERR_BG], x_true[4] - d0[ERR_BA])
    std = {"position_std_m": 0.1, "velocity_std_mps": 0.05, "baro_std_m": 0.2, "heading_std_rad": 0.02}
    events = Events.merge(
        sensor(truth, POSITION, 10.0, std["position_std_m"], rng),
        sensor(truth, VELOCITY, 10.0, std["velocity_std_mps"], rng),
        sensor(truth, BARO, 25.0, std["baro_std_m"], rng),
        sensor(truth, HEADING, 10.0, std["heading_std_rad"], rng),
    )
    ep = params(model=filter_model, gate_sigma=math.inf, filter_rate_hz=filter_rate_hz, **std)
    run = run_filter(ep, truth, meas_imu, x0, P0, events)
    return errors(run, truth, meas_imu), run.P


def _average_nees(model: dict, filter_model: dict, filter_rate_hz: float | None = None):
    runs = [_mc_run(seed, model, filter_model, filter_rate_hz) for seed in range(N_MC)]
    blocks = {"all": slice(0, ERR_SIZE), "p": ERR_P, "v": ERR_V, "theta": ERR_THETA}
    return {name: np.mean([nees(e, P, b) for e, P in runs], axis=0) for name, b in blocks.items()}


def _inside(avg: np.ndarray, dim: int) -> float:
    lo, hi = chi2.ppf([0.025, 0.975], N_MC * dim) / N_MC
    return float(np.mean((avg >= lo) & (avg <= hi)))


def test_monte_carlo_nees_is_consistent():
    """30 runs of 10 s, noise drawn from the filter's own model (a noisy IMU, 10 Hz position,
    velocity and heading, 25 Hz baro), initial errors drawn from ``P0``: the NEES averaged over the
    runs, at 201 times (every 50 ms), lies inside the two-sided 95% chi-square bounds of the
    average at >= 80% of the times for the 15-dim error and for each of the position, velocity and
    attitude blocks (measured: 89%, 99%, 95%, 99%; the ideal is 95%, and the bounds are crossed in
    runs of neighbouring times because the errors are correlated in time), and its mean over the
    times is within 15% of the dimension (measured 0.92). A filter that believes its IMU 4x less
    noisy fails both (its 15-dim NEES is ~2.4x too large)."""
    avg = _average_nees(NOISY_IMU, NOISY_IMU)
    fractions = {name: _inside(a, ERR_SIZE if name == "all" else 3) for name, a in avg.items()}
    assert min(fractions.values()) >= 0.8, fractions
    assert 0.85 <= avg["all"].mean() / ERR_SIZE <= 1.15
    overconfident = {k: v / 4.0 for k, v in NOISY_IMU.items()}
    bad = _average_nees(NOISY_IMU, overconfident)
    assert _inside(bad["all"], ERR_SIZE) < 0.5
    assert bad["all"].mean() / ERR_SIZE > 1.5


# -- 3. convergence from a large initial error ---------------------------------------------------
TRUE_B_G = np.array([0.01, -0.015, 0.02])  # rad/s (0.6 to 1.1 deg/s)
TRUE_B_A = np.array([0.15, -0.1, 0.2])  # m/s^2
INITIAL_DP = np.array([3.0, -3.0, math.sqrt(7.0)])  # 5 m


def _convergence_run(
    euler_error_deg, align_s: float, seed: int = 3, duration_s: float = 20.0, filter_rate_hz: float | None = None
):
    rng = np.random.default_rng(seed)
    truth = trajectory(duration_s)
    meas_imu = imu(truth, rng, ICM, TRUE_B_G, TRUE_B_A)
    q0 = quat_from_euler(euler_from_quat(truth.q[0]) + np.radians(euler_error_deg))
    x0 = (truth.p[0] + INITIAL_DP, truth.v[0], q0, np.zeros(3), np.zeros(3))
    P0 = p0_diag(5.0, 1.0, math.radians(30.0), 0.03, 0.3)
    events = Events.merge(
        sensor(truth, POSITION, 200.0, 0.001, rng), sensor(truth, HEADING, 50.0, math.radians(0.5), rng)
    )
    run = run_filter(params(align_s=align_s, filter_rate_hz=filter_rate_hz), truth, meas_imu, x0, P0, events)
    return truth, meas_imu, run, x0


def _assert_converged(truth, meas_imu, run):
    """Within 1° and 0.1 m of the truth from 6 s on, nothing rejected, and the IMU biases learned
    to 5e-4 rad/s and 0.01 m/s^2 at the end."""
    err = output_errors(run, truth)
    after = truth.t >= 6.0
    assert np.degrees(err["att"][after]).max() < 1.0
    assert err["p"][after].max() < 0.1
    assert run.es.rejected.sum() == 0
    b_g = run.log[-1, [COL[f"est_b_g_{a}_radps"] for a in "xyz"]]
    b_a = run.log[-1, [COL[f"est_b_a_{a}_mps2"] for a in "xyz"]]
    assert np.abs(b_g - meas_imu.b_g[-1]).max() < 5e-4
    assert np.abs(b_a - meas_imu.b_a[-1]).max() < 0.01


@pytest.mark.parametrize("euler_error_deg", [(30, -30, 30), (30, 0, 0), (0, 30, 0), (0, 0, 30)])
def test_convergence_from_30_degrees_and_5_m(euler_error_deg):
    """Mocap (200 Hz, 1 mm) and heading (50 Hz, 0.5°), IMU biases 0.6-1.1°/s and 0.1-0.2 m/s^2 not
    known at the start, roll/pitch/yaw each 30° off (a 55° rotation when all three are) and the
    position 5 m off, with a 3 s alignment phase: the current-time estimate is within 1° and 0.1 m
    of the truth from 6 s on (measured: from 3.8-5.0 s; over 9 seeds and 8 error directions from
    at most 5.0 s), no measurement is rejected, and at 20 s the bias errors are below 5e-4 rad/s
    (0.03°/s, <5% of the biases) and 0.01 m/s^2 (<10%; measured at most 1.2e-4 rad/s and 2.1e-3
    m/s^2)."""
    truth, meas_imu, run, x0 = _convergence_run(euler_error_deg, align_s=3.0)
    assert np.degrees(np.linalg.norm(quat_log(quat_multiply(quat_conjugate(x0[2]), truth.q[0])))) > 29.0
    assert np.linalg.norm(x0[0] - truth.p[0]) == pytest.approx(5.0)
    _assert_converged(truth, meas_imu, run)


def test_without_alignment_a_55_degree_start_is_lost():
    """Why the alignment phase: the same start with biases learned and the gate on from the first
    sample absorbs the linearization error of the 55° start into the biases (measured: accelerometer
    bias off by 0.9 m/s^2), the covariance turns overconfident and the gate then locks the position
    out (4166 rejections; 190 m off after 20 s)."""
    truth, _, run, _ = _convergence_run((30, -30, 30), align_s=0.0)
    err = output_errors(run, truth)
    assert err["p"][-1] > 1.0
    assert run.es.rejected[POSITION] > 1000


# -- 4. the delayed fusion horizon -------------------------------------------------------------------
def _latency_runs(seed: int = 0, gate_sigma: float = math.inf, filter_rate_hz: float | None = None):
    """Three filters on one truth and the same noise draws, 10 Hz RTK-like position (2 cm) and
    velocity (5 cm/s) with 100 ms latency, 50 Hz heading without: ``reference`` gets the
    measurements without latency, ``delayed`` runs a 100 ms horizon, ``naive`` fuses them on
    arrival as if current."""
    rng = np.random.default_rng(seed)
    truth = trajectory(30.0, speed=2.5)
    meas_imu = imu(truth, rng, ICM, TRUE_B_G / 5, TRUE_B_A / 3)
    P0 = p0_diag(0.5, 0.3, math.radians(5.0), 0.005, 0.1)
    draws = rng.integers(1 << 30, size=3)
    std = {"position_std_m": 0.02, "velocity_std_mps": 0.05}
    out = {}
    for name, latency, delay, on_arrival in (
        ("reference", 0.0, 0.0, False),
        ("delayed", 0.1, 0.1, False),
        ("naive", 0.1, 0.0, True),
    ):
        r = np.random.default_rng(draws)
        events = Events.merge(
            sensor(truth, POSITION, 10.0, std["position_std_m"], r, latency, on_arrival),
            sensor(truth, VELOCITY, 10.0, std["velocity_std_mps"], r, latency, on_arrival),
            sensor(truth, HEADING, 50.0, math.radians(0.5), r),
        )
        ep = params(delay_s=delay, gate_sigma=gate_sigma, filter_rate_hz=filter_rate_hz, **std)
        out[name] = run_filter(ep, truth, meas_imu, truth_x0(truth), P0, events)
    return truth, out


def _rms_after(err: np.ndarray, truth: Truth, t0_s: float = 5.0) -> float:
    return float(np.sqrt(np.mean(err[truth.t >= t0_s] ** 2)))


def test_delayed_horizon_is_as_good_as_no_latency_and_better_than_naive():
    """RMS errors of the current-time estimate over 5-30 s (up to 3.5 m/s): the 100 ms horizon is
    within 25% of the filter without latency (measured: 1.29 vs 1.20 cm, 1.12 vs 1.04 cm/s, 0.063 vs
    0.062°), the naive filter is 10x worse or more (measured 49 cm, 40 cm/s, 1.9°). No measurement
    arrives late."""
    truth, runs = _latency_runs()
    rms = {name: {k: _rms_after(e, truth) for k, e in output_errors(r, truth).items()} for name, r in runs.items()}
    for k in ("p", "v", "att"):
        assert rms["delayed"][k] <= 1.25 * rms["reference"][k], (k, rms)
        assert rms["naive"][k] >= 10.0 * rms["delayed"][k], (k, rms)
    assert rms["delayed"]["p"] < 0.02
    assert runs["delayed"].es.late.sum() == 0
    assert runs["delayed"].es.dropped.sum() == 0


def test_gate_rejects_the_naive_filters_misdated_measurements():
    """With the default 5-sigma gate the naive filter's innovations (the vehicle moved 35 cm in
    the 100 ms) fail most of the time (measured: 228 of 300 position vectors), while the horizon's
    pass."""
    _, runs = _latency_runs(gate_sigma=5.0)
    n_pos = runs["delayed"].es.fused[POSITION]
    assert runs["delayed"].es.rejected[POSITION] == 0
    assert runs["naive"].es.rejected[POSITION] > 0.5 * n_pos


def _horizon_runs():
    """A filter without latency (``a``) and one on a 100 ms horizon (``b``) fed the same samples:
    position at 100 ms latency (fused on arrival, at the horizon), velocity at 50 ms and heading at
    0 (both queued)."""
    rng = np.random.default_rng(11)
    truth = trajectory(4.0)
    meas_imu = imu(truth, rng, ICM, TRUE_B_G / 5, TRUE_B_A / 3)
    P0 = p0_diag(0.1, 0.1, math.radians(3.0), 0.005, 0.1)
    draws = rng.integers(1 << 30, size=3)
    std = {"position_std_m": 0.02, "velocity_std_mps": 0.05, "heading_std_rad": 0.01}

    def events(lat_pos, lat_vel, r):
        return Events.merge(
            sensor(truth, VELOCITY, 20.0, std["velocity_std_mps"], r, lat_vel),
            sensor(truth, HEADING, 50.0, std["heading_std_rad"], r),
            sensor(truth, POSITION, 25.0, std["position_std_m"], r, lat_pos),
        )

    ev_a = events(0.0, 0.0, np.random.default_rng(draws))
    ev_b = events(0.1, 0.05, np.random.default_rng(draws))
    a = run_filter(params(**std), truth, meas_imu, truth_x0(truth), P0, ev_a, 1)
    b = run_filter(params(delay_s=0.1, **std), truth, meas_imu, truth_x0(truth), P0, ev_b, 1)
    return truth, meas_imu, P0, ev_a, a, b


def test_delayed_filter_equals_the_no_latency_filter_one_horizon_later():
    """The horizon only shifts time: the 100 ms filter's delayed state and covariance at step k are
    those of the filter without latency at step k - 50, bit for bit; without measurements the
    current-time output predictor equals the undelayed filter's estimate bit for bit."""
    truth, meas_imu, P0, ev_a, a, b = _horizon_runs()
    lag = 50
    assert np.array_equal(b.snaps[lag:], a.snaps[:-lag])
    assert np.array_equal(b.P[lag:], a.P[:-lag])
    assert np.all(b.snaps[:lag, 0] == 0.0)  # the horizon fills first
    reached = ev_a.t_sample <= truth.t[-1 - lag] + 1e-9  # the rest waits in the horizon
    assert a.es.fused.sum() == ev_a.step.size > b.es.fused.sum() == reached.sum() > 0
    assert a.es.rejected.sum() == b.es.rejected.sum() == 0
    a0 = run_filter(params(), truth, meas_imu, truth_x0(truth), P0)
    b0 = run_filter(params(delay_s=0.1), truth, meas_imu, truth_x0(truth), P0)
    assert np.array_equal(a0.meas, b0.meas)
    assert np.array_equal(b0.snaps[lag // 25 :, 0], a0.snaps[: -lag // 25, 0])


def test_output_predictor_is_the_delayed_state_propagated_through_the_buffer():
    """At every step, after corrections fused from the queue, on arrival or none, the current-time
    output equals the delayed state (snapshot) propagated by a fresh filter through the 50 buffered
    samples (to rounding: the fresh filter re-normalizes the quaternion)."""
    truth, meas_imu, _, _, _, b = _horizon_runs()
    n_checked = 0
    for k in range(60, truth.t.size, 7):
        snap = b.snaps[k]
        j0 = round(snap[0] * RATE_HZ)
        assert k - j0 == 50
        ep = params()
        es = new_record(ESKF_STATE)
        eskf_reset_into(ep, es, snap[0], snap[1:4], snap[4:7], snap[7:11], snap[11:14], snap[14:17], np.ones(ERR_SIZE))
        for j in range(j0, k + 1):
            eskf_imu_into(ep, es, truth.t[j], meas_imu.gyro[j], meas_imu.accel[j])
        y = np.zeros(MEAS_SIZE)
        eskf_output_into(ep, es, y)
        np.testing.assert_allclose(b.meas[k], y, rtol=0.0, atol=1e-11)
        n_checked += 1
    assert n_checked > 250


# -- 5. glitch and outage -------------------------------------------------------------------------
GLITCH = (10.0, 12.0)
OUTAGE = (20.0, 30.0)


def _glitch_outage_run(seed: int = 0, filter_rate_hz: float | None = None) -> tuple[Truth, Run]:
    """40 s with mocap (100 Hz, 1 mm; +20 m in x over ``GLITCH``, none over ``OUTAGE``), baro
    (25 Hz, 0.1 m) and heading (50 Hz, 0.5°)."""
    rng = np.random.default_rng(seed)
    truth = trajectory(40.0)
    meas_imu = imu(truth, rng, ICM, TRUE_B_G / 5, TRUE_B_A / 3)
    P0 = p0_diag(0.01, 0.05, math.radians(2.0), 0.005, 0.1)
    events = Events.merge(
        sensor(truth, POSITION, 100.0, 0.001, rng, glitch=GLITCH, glitch_value=(20.0, 0.0, 0.0), outage=OUTAGE),
        sensor(truth, BARO, 25.0, 0.1, rng),
        sensor(truth, HEADING, 50.0, math.radians(0.5), rng),
    )
    return truth, run_filter(
        params(filter_rate_hz=filter_rate_hz), truth, meas_imu, truth_x0(truth, meas_imu), P0, events
    )


def _k(t_s: float) -> int:
    return round(t_s * RATE_HZ)


def test_glitch_is_rejected_and_outage_is_bridged():
    """A 2 s, 20 m glitch: all 200 glitched samples are rejected, none other, and the estimate
    stays within 1 cm (measured 5 mm: 2 s of dead reckoning). A 10 s outage: the horizontal
    position sigma grows from 0.2 mm to more than 5 cm (measured 14 cm) while the baro holds the
    vertical one under a fifth of it; the estimate drifts (measured 33 cm), and 0.1 s after the
    first sample back it is within 2 mm again (measured 0.8 mm), every sample accepted."""
    truth, run = _glitch_outage_run()
    err = output_errors(run, truth)
    rejected = run.log[:, COL["est_rejected_position"]]
    assert rejected[_k(GLITCH[0]) - 1] == 0
    assert rejected[_k(GLITCH[1]) + 1] == rejected[-1] == 200
    assert err["p"][_k(GLITCH[0]) : _k(GLITCH[1] + 0.5)].max() < 0.01
    assert run.log[_k(GLITCH[1]) - 1, COL["est_test_ratio_position"]] > 1e5  # (20 m / 5 sigma)^2 / S
    sx = run.log[:, COL["est_sigma_p_W_x_m"]]
    sz = run.log[:, COL["est_sigma_p_W_z_m"]]
    end = _k(OUTAGE[1]) - 1
    assert sx[_k(OUTAGE[0]) - 1] < 1e-3
    assert sx[end] > 0.05
    assert sz[end] < sx[end] / 5
    assert err["p"][end] > 0.05
    assert err["p"][_k(OUTAGE[1] + 0.1) :].max() < 2e-3
    assert np.all(np.isfinite(run.log))


# -- 6. determinism and bookkeeping -----------------------------------------------------------------
def test_same_inputs_give_identical_outputs():
    """Two runs of the glitch-and-outage scenario (a fresh state each) agree bit for bit; another
    seed differs."""
    _, one = _glitch_outage_run()
    _, two = _glitch_outage_run()
    assert np.array_equal(one.log, two.log)
    assert np.array_equal(one.meas, two.meas)
    assert np.array_equal(one.P, two.P)
    _, other = _glitch_outage_run(seed=1)
    assert not np.array_equal(one.log, other.log)


def _fresh(delay_s: float = 0.0):
    ep = params(delay_s=delay_s)
    es = new_record(ESKF_STATE)
    q = np.array([1.0, 0.0, 0.0, 0.0])
    eskf_reset_into(ep, es, 0.0, np.zeros(3), np.zeros(3), q, np.zeros(3), np.zeros(3), np.full(ERR_SIZE, 1e-2))
    return ep, es


def _hover(ep, es, k0: int, k1: int) -> None:
    for k in range(k0, k1):
        eskf_imu_into(ep, es, k / RATE_HZ, np.zeros(3), np.array([0.0, 0.0, GRAVITY]))


def test_late_dropped_and_invalid_inputs_are_counted_not_fused_blindly():
    """A measurement older than the horizon is fused at the filter's time and counted ``late``; a
    queue that overflows drops its oldest (counted); a NaN measurement is rejected; a NaN or
    repeated IMU sample is skipped; the estimate stays finite and at rest."""
    ep, es = _fresh(delay_s=0.01)  # 5 periods
    _hover(ep, es, 0, 100)
    eskf_measure_into(ep, es, POSITION, 99 / RATE_HZ - 0.1, np.zeros(3))
    assert es.late[POSITION] == 1 and es.fused[POSITION] == 1
    eskf_measure_into(ep, es, BARO, 99 / RATE_HZ - 0.004, np.zeros(1))  # inside the horizon: queued
    assert es.queue_count[BARO] == 1 and es.late[BARO] == 0
    _hover(ep, es, 100, 104)
    assert es.fused[BARO] == 1 and es.queue_count[BARO] == 0
    for i in range(MEAS_QUEUE_CAPACITY + 3):  # from the future: waits, and overflows
        eskf_measure_into(ep, es, HEADING, 1.0 + i * 0.01, np.zeros(1))
    assert es.dropped[HEADING] == 3 and es.queue_count[HEADING] == MEAS_QUEUE_CAPACITY
    eskf_measure_into(ep, es, VELOCITY, es.t_s, np.array([np.nan, 0.0, 0.0]))
    assert es.rejected[VELOCITY] == 1 and es.fused[VELOCITY] == 0
    eskf_imu_into(ep, es, 104 / RATE_HZ, np.array([np.nan, 0.0, 0.0]), np.zeros(3))
    eskf_imu_into(ep, es, 103 / RATE_HZ, np.zeros(3), np.zeros(3))
    assert es.imu_skipped == 2
    y = np.zeros(MEAS_SIZE)
    eskf_output_into(ep, es, y)
    assert np.all(np.isfinite(y)) and np.abs(y).max() < 1e-6
    with pytest.raises(ValueError, match="sensor"):
        eskf_measure_into(ep, es, 7, 0.0, np.zeros(3))


def test_log_names_follow_the_layout():
    assert len(ESKF_LOG_NAMES) == len(set(ESKF_LOG_NAMES)) == ESKF_LOG_SIZE
    assert ESKF_LOG_NAMES[:3] == ("est_p_W_x_m", "est_p_W_y_m", "est_p_W_z_m")
    for name in ("est_roll_rad", "est_yaw_rad", "est_b_a_z_mps2", "est_sigma_theta_x_rad", "est_sigma_b_g_z_radps",
                 "est_rejected_heading"):  # fmt: skip
        assert name in COL
    _, es = _fresh()
    out = np.full(ESKF_LOG_SIZE, np.nan)
    eskf_log_into(es, out)
    np.testing.assert_allclose(out[COL["est_sigma_p_W_x_m"] : COL["est_sigma_p_W_x_m"] + ERR_SIZE], 0.1)


# -- parameters --------------------------------------------------------------------------------------
def test_delay_is_rounded_up_to_whole_imu_periods():
    assert params(delay_s=0.1).delay_steps == 50  # not 51 from 0.1 * 500 = 50.000000000000007
    ep = params(delay_s=0.0051)
    assert ep.delay_steps == 3 and ep.delay_s == pytest.approx(0.006)
    assert params().delay_steps == 0
    assert params(delay_s=(IMU_BUFFER_CAPACITY - 1) / RATE_HZ).delay_steps == IMU_BUFFER_CAPACITY - 1


@pytest.mark.parametrize(
    ("key", "value", "message"),
    [
        ("imu_rate_hz", 0.0, "must be > 0"),
        ("imu_rate_hz", math.inf, "must be > 0 and finite"),
        ("gyro_noise_density_radps_rthz", -1.0, "must be >= 0"),
        ("accel_bias_walk_mps2_rts", math.nan, "must be >= 0"),
        ("position_std_m", (0.1, 0.0, 0.1), "position_std_m[1] must be > 0"),
        ("velocity_std_mps", (0.1, 0.1), "3 numbers"),
        ("baro_std_m", 0.0, "must be > 0"),
        ("heading_std_rad", -0.1, "must be > 0"),
        ("gate_sigma", 0.0, "must be > 0"),
        ("align_s", -1.0, "must be >= 0"),
        ("delay_s", 0.3, "must be <= 0.254 s (127 IMU periods at 500 Hz)"),
        ("gravity_mps2", -9.8, "must be > 0"),
        ("baro_std_m", "0.1 m", "must be a number"),
        ("position_std_m", ("a", 1, 2), "must be a number or 3 numbers"),
    ],
)
def test_params_validation_names_the_key(key, value, message):
    with pytest.raises(ParameterError, match=r"eskf\." + key.split("[")[0]) as info:
        params(**{key: value})
    assert message in str(info.value)
    assert isinstance(info.value, ValueError)


# -- 7. the filter rate: down-sampled deltas, the output predictor at the IMU rate ------------------
FILTER_HZ = 100.0  # the scenarios' default from a 500 Hz IMU


def test_down_sampled_deltas_are_the_imu_rate_strapdown():
    """Perfect IMU, 10 s at 500 Hz: the filter stepping with 100 Hz deltas (five intervals composed
    by the down-sampler) has the IMU-rate filter's delayed state at every 100 Hz time to 1e-10
    (measured: 9.7e-11 m, 2.3e-11 m/s, 1.7e-13 in the quaternion), and its IMU-rate output the
    same; so the dead-reckoning bounds of the IMU-rate test hold. With biases the two differ by
    the first-order bias application over 10 ms instead of 2 ms (measured 3.2e-5 m, 4.3e-6 m/s,
    7.3e-8 in the quaternion after 10 s with 0.2 m/s^2 and 1.1 deg/s biases) and their covariances'
    diagonals by the first-order transition over the longer step (measured 1.8 %)."""
    truth = trajectory(10.0)
    ideal = imu(truth)
    P0 = np.full(ERR_SIZE, 1e-6)
    a = run_filter(params(), truth, ideal, truth_x0(truth), P0, snap_every=5)
    b = run_filter(params(filter_rate_hz=FILTER_HZ), truth, ideal, truth_x0(truth), P0, snap_every=5)
    assert np.array_equal(a.snaps[:, 0], b.snaps[:, 0])  # every fifth IMU time: the filter's grid
    np.testing.assert_allclose(b.snaps[:, 1:], a.snaps[:, 1:], rtol=0.0, atol=1e-9)
    np.testing.assert_allclose(b.meas, a.meas, rtol=0.0, atol=1e-9)
    err = output_errors(b, truth)
    assert err["att"].max() < 1e-6 and err["v"].max() < 1e-5 and err["p"].max() < 5e-5

    meas_imu = imu(truth, np.random.default_rng(1), ICM, TRUE_B_G, TRUE_B_A)
    x0 = truth_x0(truth, meas_imu)
    P0 = p0_diag(0.01, 0.01, 0.01, 0.001, 0.01)
    a = run_filter(params(), truth, meas_imu, x0, P0, snap_every=5)
    b = run_filter(params(filter_rate_hz=FILTER_HZ), truth, meas_imu, x0, P0, snap_every=5)
    d = np.abs(a.snaps[:, 1:] - b.snaps[:, 1:]).max(axis=0)
    assert d[0:3].max() < 1e-4 and d[3:6].max() < 2e-5 and d[6:10].max() < 5e-7
    diag_a = np.diagonal(a.P, axis1=1, axis2=2)
    diag_b = np.diagonal(b.P, axis1=1, axis2=2)
    np.testing.assert_allclose(diag_b, diag_a, rtol=0.05)


def test_monte_carlo_nees_is_consistent_at_the_filter_rate():
    """The consistency test of section 2 with the filter at 100 Hz: the same bounds hold (measured:
    89%, 99%, 95%, 99% inside; mean 0.92 of the dimension, as at the IMU rate)."""
    avg = _average_nees(NOISY_IMU, NOISY_IMU, FILTER_HZ)
    fractions = {name: _inside(a, ERR_SIZE if name == "all" else 3) for name, a in avg.items()}
    assert min(fractions.values()) >= 0.8, fractions
    assert 0.85 <= avg["all"].mean() / ERR_SIZE <= 1.15


@pytest.mark.parametrize("euler_error_deg", [(30, -30, 30), (0, 0, 30)])
def test_convergence_at_the_filter_rate(euler_error_deg):
    """Section 3 at 100 Hz: within 1° and 0.1 m from 6 s on (measured from 4.8 and 3.9 s; 0.30° and
    0.6 mm at most after 6 s), nothing rejected, the biases learned as closely (1.1e-4 rad/s,
    1.3e-3 m/s^2). The heading's prediction is taken back by its rate over the up to 10 ms between
    its sample and the filter's step."""
    truth, meas_imu, run, _ = _convergence_run(euler_error_deg, align_s=3.0, filter_rate_hz=FILTER_HZ)
    _assert_converged(truth, meas_imu, run)


def test_delayed_horizon_at_the_filter_rate():
    """Section 4 at 100 Hz (a 100 ms horizon is 10 filter periods): within 25 % of the filter
    without latency (measured 1.29 vs 1.20 cm, 1.12 vs 1.05 cm/s, 0.062 vs 0.061°), the naive
    filter 10x worse, nothing late or dropped."""
    truth, runs = _latency_runs(filter_rate_hz=FILTER_HZ)
    rms = {name: {k: _rms_after(e, truth) for k, e in output_errors(r, truth).items()} for name, r in runs.items()}
    for k in ("p", "v", "att"):
        assert rms["delayed"][k] <= 1.25 * rms["reference"][k], (k, rms)
        assert rms["naive"][k] >= 10.0 * rms["delayed"][k], (k, rms)
    assert runs["delayed"].es.late.sum() == 0
    assert runs["delayed"].es.dropped.sum() == 0


def test_glitch_and_outage_at_the_filter_rate():
    """Section 5 at 100 Hz: the 200 glitched samples rejected and no other, the estimate within
    1 cm through the glitch (measured 5.0 mm), the outage's sigma grows past 5 cm (measured 14 cm)
    and 0.1 s after the return the estimate is within 2 mm again (measured 0.8 mm)."""
    truth, run = _glitch_outage_run(filter_rate_hz=FILTER_HZ)
    err = output_errors(run, truth)
    rejected = run.log[:, COL["est_rejected_position"]]
    assert rejected[_k(GLITCH[0]) - 1] == 0
    assert rejected[_k(GLITCH[1]) + 1] == rejected[-1] == 200
    assert err["p"][_k(GLITCH[0]) : _k(GLITCH[1] + 0.5)].max() < 0.01
    sx = run.log[:, COL["est_sigma_p_W_x_m"]]
    end = _k(OUTAGE[1]) - 1
    assert sx[_k(OUTAGE[0]) - 1] < 1e-3 < 0.05 < sx[end]
    assert err["p"][_k(OUTAGE[1] + 0.1) :].max() < 2e-3


def test_filter_rate_is_a_whole_fraction_of_the_imu_rate_and_sets_the_delay_grid():
    assert params(filter_rate_hz=FILTER_HZ).imu_per_filter == 5
    assert params().imu_per_filter == 1
    assert params(delay_s=0.1, filter_rate_hz=FILTER_HZ).delay_steps == 10
    ep = params(delay_s=0.0051, filter_rate_hz=FILTER_HZ)
    assert ep.delay_steps == 1 and ep.delay_s == pytest.approx(0.01)
    for bad, message in (
        (150.0, "must be the IMU rate 500 Hz divided by a whole number (500, 250, 166.667, 125, 100, ...), got 150"),
        (1000.0, "must be the IMU rate 500 Hz divided by a whole number"),
        (0.0, "must be > 0"),
        (math.nan, "must be > 0"),
    ):
        with pytest.raises(ParameterError, match=r"eskf\.filter_rate_hz") as info:
            params(filter_rate_hz=bad)
        assert message in str(info.value)
    with pytest.raises(ParameterError, match=r"must be <= 1.27 s \(127 filter periods at 100 Hz\)"):
        params(delay_s=1.3, filter_rate_hz=FILTER_HZ)


def test_measurements_are_fused_at_the_grid_time_before_them():
    """The filter's state exists every 10 ms at 100 Hz: a measurement is fused at the grid time at
    or just before its sample time (its prediction moved forward to it) as soon as it and that
    state are at hand; one taken after the filter's next step is queued until the filter reaches
    the step before it; one a filter period or more behind the filter's time is fused late."""
    ep = params(filter_rate_hz=FILTER_HZ)
    es = new_record(ESKF_STATE)
    eskf_reset_into(ep, es, 0.0, np.zeros(3), np.zeros(3), np.array([1.0, 0, 0, 0]), np.zeros(3), np.zeros(3),
                    np.full(ERR_SIZE, 1e-4))  # fmt: skip
    still = (np.zeros(3), -G_W)
    for k in range(3):  # 0, 2, 4 ms: the filter is still at 0
        eskf_imu_into(ep, es, k / RATE_HZ, *still)
    eskf_measure_into(ep, es, POSITION, 0.003, np.zeros(3))
    assert es.t_s == 0.0 and es.fused[POSITION] == 1 and es.late.sum() == 0
    eskf_measure_into(ep, es, POSITION, 0.012, np.zeros(3))  # after the next step's end: waits
    assert es.queue_count[POSITION] == 1 and es.fused[POSITION] == 1
    for k in range(3, 6):  # the fifth interval ends at 10 ms: one filter step, then the fusion
        eskf_imu_into(ep, es, k / RATE_HZ, *still)
    assert es.t_s == pytest.approx(0.01) and es.fused[POSITION] == 2 and es.queue_count[POSITION] == 0
    for k in range(6, 11):
        eskf_imu_into(ep, es, k / RATE_HZ, *still)
    eskf_measure_into(ep, es, POSITION, 0.009, np.zeros(3))  # the filter is at 20 ms
    assert es.late[POSITION] == 1 and es.fused[POSITION] == 3
