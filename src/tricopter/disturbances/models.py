"""Disturbance models. Each produces an external input ``ext`` (layout ``EXT_*`` of
:mod:`tricopter.state`: force in B, torque in B, wind velocity in W) held over one plant step.

Types (``type`` in a scenario's ``[[disturbances]]``):

* ``wrench_window``: constant body torque and force between ``start_s`` and ``end_s`` with linear
  ramps of ``ramp_s``, optionally with multiplicative first-order gusts (``gust_fraction`` of the
  mean, bandwidth ``gust_bandwidth_hz``) — the fan of the Jin & Xian experiment (spec §7);
* ``push``: a half-sine torque pulse of peak ``torque_B_Nm`` from ``start_s`` to ``end_s``;
* ``wind_steady``: a constant air velocity in W with ramps, acting through the body drag;
* ``wind_gust``: a 1 − cos discrete gust of peak air velocity ``velocity_W_mps`` over the window;
* ``wind_dryden``: a mean air velocity plus Dryden turbulence (MIL-F-8785C forms, axes along W).

The per-sample math is compiled once: every member is a :data:`DISTURBANCE` record (its type,
window, magnitudes, gust and turbulence filter coefficients) with a :data:`DISTURBANCE_STATE`
record (gust or filter states), and :func:`sample_disturbances_into` sums a set of them, each
drawing from its own random stream. The classes here build the records (the Dryden filters are
discretised exactly, Van Loan, at the plant step) and sample them for Python callers; a member
must be sampled at increasing times spaced by the ``dt_s`` given to ``reset``.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np
from scipy.linalg import expm, solve_discrete_lyapunov

from ..params import new_record, new_records
from ..state import EXT_FORCE_B, EXT_SIZE, EXT_TORQUE_B, EXT_WIND_W
from ..streams import SharedStreams, standard_normal, standard_normals_into

__all__ = [
    "DISTURBANCE",
    "DISTURBANCE_STATE",
    "MAX_DISTURBANCES",
    "DisturbanceSet",
    "DrydenWind",
    "GustWind",
    "Push",
    "SteadyWind",
    "WrenchWindow",
    "reset_disturbances_into",
    "sample_disturbances_into",
    "window_envelope",
]

MAX_DISTURBANCES = 16
"""Members a simulation run holds (a scenario may name at most this many)."""
NONE, WRENCH, PUSH, STEADY_WIND, GUST_WIND, DRYDEN = 0, 1, 2, 3, 4, 5

DISTURBANCE = np.dtype(
    [
        ("kind", "i8"),  # NONE, WRENCH, PUSH, STEADY_WIND, GUST_WIND or DRYDEN
        ("start_s", "f8"),
        ("end_s", "f8"),
        ("ramp_s", "f8"),  # 0 for the types without ramps
        # EXT layout: the mean wrench (wrench_window), the peak torque (push), the air velocity
        # (wind_steady), the peak air velocity (wind_gust) or the mean air velocity (wind_dryden)
        ("ext", "f8", (EXT_SIZE,)),
        ("gust_fraction", "f8"),  # wrench_window: gust std as a fraction of the mean
        ("gust_a", "f8"),  # the gust filter's exp(-2 pi f dt)
        ("gust_b", "f8"),  # sqrt(1 - a^2)
        ("n_draws", "i8"),  # normals drawn per active sample
        # wind_dryden, per W axis: filter order (1 or 2), discrete A and noise Cholesky factor,
        # output row C, and the stationary covariance's Cholesky factor (initial state)
        ("dryden_order", "i8", (3,)),
        ("dryden_A", "f8", (3, 2, 2)),
        ("dryden_L", "f8", (3, 2, 2)),
        ("dryden_C", "f8", (3, 2)),
        ("dryden_L0", "f8", (3, 2, 2)),
    ],
    align=True,
)
DISTURBANCE_STATE = np.dtype(
    [
        ("x", "f8", (EXT_SIZE,)),  # the gust state (EXT layout) or the filter states, 2 per axis
        ("draws", "f8", (EXT_SIZE,)),  # scratch: the draws of the current sample
    ],
    align=True,
)
_EW = EXT_WIND_W.start


@nb.njit(cache=True, error_model="numpy", inline="always")
def window_envelope_core(t_s, start_s, end_s, ramp_s):
    """Trapezoid: 0 outside ``[start, end]``, 1 inside, linear ramps of ``ramp_s`` at both ends."""
    if t_s <= start_s or t_s >= end_s:
        return 0.0
    if ramp_s <= 0.0:
        return 1.0
    return min(1.0, (t_s - start_s) / ramp_s, (end_s - t_s) / ramp_s)


@nb.njit(cache=True, error_model="numpy", inline="always")
def _factor(t_s, d):
    """The member's time factor: its envelope, half-sine or 1 - cos shape (0 when inactive)."""
    if d.kind == PUSH or d.kind == GUST_WIND:
        if t_s <= d.start_s or t_s >= d.end_s:
            return 0.0
        if d.kind == PUSH:
            return math.sin(math.pi * (t_s - d.start_s) / (d.end_s - d.start_s))
        return 0.5 * (1.0 - math.cos(2.0 * math.pi * (t_s - d.start_s) / (d.end_s - d.start_s)))
    return window_envelope_core(t_s, d.start_s, d.end_s, d.ramp_s)


@nb.njit(cache=True, error_model="numpy", inline="always")
def _dryden_step(d, st, env, ext):
    """Advance the three filters with the draws in ``st.draws`` and add the wind."""
    c = 0
    for axis in range(3):
        A, L = d.dryden_A[axis], d.dryden_L[axis]
        k = 2 * axis
        if d.dryden_order[axis] == 1:
            st.x[k] = A[0, 0] * st.x[k] + L[0, 0] * st.draws[c]
            c += 1
        else:
            x0, x1 = st.x[k], st.x[k + 1]
            n0, n1 = st.draws[c], st.draws[c + 1]
            ax0 = A[0, 0] * x0 + A[0, 1] * x1
            ax1 = A[1, 0] * x0 + A[1, 1] * x1
            st.x[k] = ax0 + (L[0, 0] * n0 + L[0, 1] * n1)
            st.x[k + 1] = ax1 + (L[1, 0] * n0 + L[1, 1] * n1)
            c += 2
    for axis in range(3):
        C = d.dryden_C[axis]
        k = 2 * axis
        if d.dryden_order[axis] == 1:
            turbulence = C[0] * st.x[k]
        else:
            turbulence = C[0] * st.x[k] + C[1] * st.x[k + 1]
        ext[_EW + axis] += env * (d.ext[_EW + axis] + turbulence)


@nb.njit(cache=True, error_model="numpy", inline="always")
def _sample_member(t_s, d, st, stream, ext):
    """Add member ``d``'s input at ``t_s`` to ``ext``; an inactive member adds nothing and draws
    nothing."""
    f = _factor(t_s, d)
    if f == 0.0:
        return
    standard_normals_into(stream, st.draws[: d.n_draws])
    if d.kind == WRENCH:
        if d.gust_fraction > 0.0:
            for i in range(EXT_SIZE):
                st.x[i] = d.gust_a * st.x[i] + d.gust_b * st.draws[i]
                ext[i] += f * d.ext[i] * (1.0 + d.gust_fraction * st.x[i])
        else:
            for i in range(EXT_SIZE):
                ext[i] += f * d.ext[i]
    elif d.kind == DRYDEN:
        _dryden_step(d, st, f, ext)
    elif d.kind == PUSH:
        for i in range(EXT_SIZE):
            ext[i] += d.ext[i] * f
    else:  # wind_steady, wind_gust
        for i in range(EXT_SIZE):
            ext[i] += f * d.ext[i]


@nb.njit(cache=True, error_model="numpy")
def sample_disturbances_into(t_s, n, members, states, streams, ext):
    """The sum of members ``0 .. n-1`` at ``t_s`` into ``ext`` (EXT layout).

    Member ``m`` advances ``states[m]`` and draws from ``streams[m]`` (an active gusty
    ``wrench_window`` 9 normals, an active ``wind_dryden`` one per filter state in axis order, the
    others none).

    Parameters
    ----------
    t_s : float
    n : int
    members, states : numpy.ndarray
        Arrays of :data:`DISTURBANCE` and :data:`DISTURBANCE_STATE` records.
    streams : numpy.ndarray, shape (>= n, STREAM_SIZE)
    ext : numpy.ndarray, shape (EXT_SIZE,)
    """
    for i in range(EXT_SIZE):
        ext[i] = 0.0
    for m in range(n):
        _sample_member(t_s, members[m], states[m], streams[m], ext)


@nb.njit(cache=True, error_model="numpy")
def reset_disturbances_into(n, members, states, streams):
    """Draw the initial state of members ``0 .. n-1``: a gusty ``wrench_window`` starts its gust
    from its stationary law (9 normals), a ``wind_dryden`` its filters (one normal per state, axis
    by axis, times the stationary covariance's Cholesky factor)."""
    for m in range(n):
        d, st = members[m], states[m]
        for i in range(EXT_SIZE):
            st.x[i] = 0.0
            st.draws[i] = 0.0
        if d.kind == WRENCH and d.gust_fraction > 0.0:
            for i in range(EXT_SIZE):
                st.x[i] = standard_normal(streams[m])
        elif d.kind == DRYDEN:
            for axis in range(3):
                L0 = d.dryden_L0[axis]
                k = 2 * axis
                if d.dryden_order[axis] == 1:
                    st.x[k] = L0[0, 0] * standard_normal(streams[m])
                else:
                    z0 = standard_normal(streams[m])
                    z1 = standard_normal(streams[m])
                    st.x[k] = L0[0, 0] * z0 + L0[0, 1] * z1
                    st.x[k + 1] = L0[1, 0] * z0 + L0[1, 1] * z1


@nb.njit(cache=True, error_model="numpy")
def active_window(n, members):
    """``(first start, last end)`` of members ``0 .. n-1``: outside it every member gives zero
    without drawing, so a loop may skip sampling there."""
    lo, hi = math.inf, -math.inf
    for m in range(n):
        lo = min(lo, members[m].start_s)
        hi = max(hi, members[m].end_s)
    return lo, hi


__all__ += ["active_window"]


def window_envelope(t_s: float, start_s: float, end_s: float, ramp_s: float) -> float:
    """Trapezoid: 0 outside ``[start, end]``, 1 inside, linear ramps of ``ramp_s`` at both ends."""
    return float(window_envelope_core(float(t_s), float(start_s), float(end_s), float(ramp_s)))


# -- the members, for Python: each builds its record and samples it ---------------------------------------
class _Member:
    """A disturbance: its :data:`DISTURBANCE` record (:meth:`record`), reset and sampled alone."""

    start_s: float
    end_s: float

    def record(self, dt_s: float) -> np.record:
        """The member's :data:`DISTURBANCE` record for samples every ``dt_s``."""
        raise NotImplementedError

    def reset(self, rng: np.random.Generator, dt_s: float) -> None:
        """Start over with randomness from ``rng``, to be sampled every ``dt_s``."""
        self._rng = rng
        self._record = self.record(dt_s)
        self._members = new_records(DISTURBANCE, 1)
        self._members[0] = self._record
        self._states = new_records(DISTURBANCE_STATE, 1)
        with SharedStreams((rng,)) as streams:
            reset_disturbances_into(1, self._members, self._states, streams)

    def sample(self, t_s: float) -> np.ndarray:
        """External input at time ``t_s``, shape ``(EXT_SIZE,)``."""
        ext = np.zeros(EXT_SIZE)
        with SharedStreams((self._rng,)) as streams:
            sample_disturbances_into(float(t_s), 1, self._members, self._states, streams, ext)
        return ext


def _base(kind: int, start_s: float, end_s: float, ramp_s: float = 0.0) -> np.record:
    rec = new_record(DISTURBANCE)
    rec.kind, rec.start_s, rec.end_s, rec.ramp_s = kind, start_s, end_s, ramp_s
    return rec


class WrenchWindow(_Member):
    """Body torque and force over a window with ramps, optionally with first-order gusts.

    Parameters
    ----------
    torque_B_Nm, force_B_N : array_like, shape (3,)
        Mean torque and force, in B.
    start_s, end_s : float
    ramp_s : float
        Duration of the linear ramps in and out.
    gust_fraction : float
        Standard deviation of the multiplicative gust, as a fraction of the mean (per component).
    gust_bandwidth_hz : float
        Corner frequency of the first-order gust filter.
    """

    def __init__(self, torque_B_Nm, force_B_N, start_s, end_s, ramp_s=0.0, gust_fraction=0.0, gust_bandwidth_hz=1.0):
        self.mean = np.zeros(EXT_SIZE)
        self.mean[EXT_TORQUE_B] = torque_B_Nm
        self.mean[EXT_FORCE_B] = force_B_N
        self.start_s, self.end_s, self.ramp_s = float(start_s), float(end_s), float(ramp_s)
        self.gust_fraction = float(gust_fraction)
        self.gust_bandwidth_hz = float(gust_bandwidth_hz)

    def record(self, dt_s: float) -> np.record:
        rec = _base(WRENCH, self.start_s, self.end_s, self.ramp_s)
        rec.ext[:] = self.mean
        rec.gust_fraction = self.gust_fraction
        rec.gust_a = math.exp(-2.0 * math.pi * self.gust_bandwidth_hz * dt_s)
        rec.gust_b = math.sqrt(1.0 - rec.gust_a * rec.gust_a)
        rec.n_draws = EXT_SIZE if self.gust_fraction > 0.0 else 0
        return rec


class Push(_Member):
    """Half-sine body torque pulse: ``torque_B_Nm * sin(pi (t - start) / (end - start))``."""

    def __init__(self, torque_B_Nm, start_s, end_s):
        self.peak = np.zeros(EXT_SIZE)
        self.peak[EXT_TORQUE_B] = torque_B_Nm
        self.start_s, self.end_s = float(start_s), float(end_s)

    def record(self, dt_s: float) -> np.record:
        rec = _base(PUSH, self.start_s, self.end_s)
        rec.ext[:] = self.peak
        return rec


class SteadyWind(_Member):
    """Constant air velocity in W over a window with linear ramps."""

    def __init__(self, velocity_W_mps, start_s, end_s, ramp_s=0.0):
        self.velocity = np.zeros(EXT_SIZE)
        self.velocity[EXT_WIND_W] = velocity_W_mps
        self.start_s, self.end_s, self.ramp_s = float(start_s), float(end_s), float(ramp_s)

    def record(self, dt_s: float) -> np.record:
        rec = _base(STEADY_WIND, self.start_s, self.end_s, self.ramp_s)
        rec.ext[:] = self.velocity
        return rec


class GustWind(_Member):
    """Discrete 1 − cos gust: ``v = V/2 (1 - cos(2 pi (t - start) / (end - start)))`` on the window."""

    def __init__(self, velocity_W_mps, start_s, end_s):
        self.peak = np.zeros(EXT_SIZE)
        self.peak[EXT_WIND_W] = velocity_W_mps
        self.start_s, self.end_s = float(start_s), float(end_s)

    def record(self, dt_s: float) -> np.record:
        rec = _base(GUST_WIND, self.start_s, self.end_s)
        rec.ext[:] = self.peak
        return rec


def _dryden_filters(sigma, length, airspeed):
    """Continuous state-space ``(A, B, C)`` of the MIL-F-8785C Dryden forms for u, v, w."""
    blocks = []
    for axis in range(3):
        s, L = sigma[axis], length[axis]
        T = L / airspeed
        if axis == 0:
            # H_u = s sqrt(2L/(pi V)) / (1 + T s)
            A = np.array([[-1.0 / T]])
            B = np.array([[1.0]])
            C = np.array([[s * math.sqrt(2.0 * L / (math.pi * airspeed)) / T]])
        else:
            # H_v = s sqrt(L/(pi V)) (1 + sqrt(3) T s) / (1 + T s)^2, in controllable form
            k = s * math.sqrt(L / (math.pi * airspeed)) / (T * T)
            A = np.array([[0.0, 1.0], [-1.0 / (T * T), -2.0 / T]])
            B = np.array([[0.0], [1.0]])
            C = np.array([[k, k * math.sqrt(3.0) * T]])
        blocks.append((A, B, C))
    return blocks


class DrydenWind(_Member):
    """Mean air velocity plus Dryden turbulence along the W axes.

    The turbulence filters are driven by white noise of two-sided intensity ``pi`` (so that the
    MIL-F-8785C one-sided spectra ``Phi(omega)`` integrate to ``sigma^2``) and discretised exactly
    (Van Loan) at the plant step.

    Parameters
    ----------
    mean_W_mps : array_like, shape (3,)
    sigma_mps : array_like, shape (3,)
        Turbulence intensities along W x, y, z.
    length_scale_m : array_like, shape (3,)
    airspeed_mps : float
        Speed that sets the turbulence time scales ``L / V`` (> 0).
    start_s, end_s, ramp_s : float
    """

    def __init__(self, mean_W_mps, sigma_mps, length_scale_m, airspeed_mps, start_s, end_s, ramp_s=0.0):
        self.mean = np.asarray(mean_W_mps, dtype=float)
        self.sigma = np.asarray(sigma_mps, dtype=float)
        self.length = np.asarray(length_scale_m, dtype=float)
        self.airspeed = float(airspeed_mps)
        self.start_s, self.end_s, self.ramp_s = float(start_s), float(end_s), float(ramp_s)

    def record(self, dt_s: float) -> np.record:
        rec = _base(DRYDEN, self.start_s, self.end_s, self.ramp_s)
        rec.ext[EXT_WIND_W] = self.mean
        for axis, (A, B, C) in enumerate(_dryden_filters(self.sigma, self.length, self.airspeed)):
            n = A.shape[0]
            # Van Loan: exact discretisation of dx = A x dt + B dW with intensity pi
            M = np.zeros((2 * n, 2 * n))
            M[:n, :n] = -A
            M[:n, n:] = math.pi * (B @ B.T)
            M[n:, n:] = A.T
            E = expm(M * dt_s)
            Ad = E[n:, n:].T
            Qd = Ad @ E[:n, n:]
            Qd = 0.5 * (Qd + Qd.T)
            # stationary covariance for the initial state: P = Ad P Ad^T + Qd
            P = solve_discrete_lyapunov(Ad, Qd)
            rec.dryden_order[axis] = n
            rec.dryden_A[axis, :n, :n] = Ad
            rec.dryden_L[axis, :n, :n] = np.linalg.cholesky(Qd + 1e-300 * np.eye(n))
            rec.dryden_C[axis, :n] = C[0]
            rec.dryden_L0[axis, :n, :n] = np.linalg.cholesky(P + 1e-300 * np.eye(n))
            rec.n_draws += n
        return rec

    def turbulence(self) -> np.ndarray:
        """Current turbulence velocity along W x, y, z (m/s), without advancing."""
        x, C, order = self._states[0].x, self._record.dryden_C, self._record.dryden_order
        return np.array([C[a, 0] * x[2 * a] + (C[a, 1] * x[2 * a + 1] if order[a] == 2 else 0.0) for a in range(3)])


class DisturbanceSet:
    """The sum of several disturbances, each with its own random stream.

    Parameters
    ----------
    members : list
        :class:`WrenchWindow`, :class:`Push`, :class:`SteadyWind`, :class:`GustWind` and
        :class:`DrydenWind` objects.
    """

    def __init__(self, members):
        self.members = list(members)

    def records(self, dt_s: float, size: int | None = None) -> np.ndarray:
        """The members' :data:`DISTURBANCE` records, padded with empty ones to ``size``."""
        size = len(self.members) if size is None else size
        if len(self.members) > size:
            raise ValueError(f"a run holds at most {size} disturbances, this set has {len(self.members)}")
        out = new_records(DISTURBANCE, size)
        for m, member in enumerate(self.members):
            out[m] = member.record(dt_s)
        return out

    def reset(self, rng: np.random.Generator, dt_s: float) -> None:
        """Spawn one independent stream per member from ``rng`` (member ``i`` gets child ``i``) and
        reset each member with it (a simulation run seeds the same streams inside its record)."""
        for member, child in zip(self.members, rng.spawn(len(self.members)), strict=True):
            member.reset(child, dt_s)

    def sample(self, t_s: float) -> np.ndarray:
        """Sum of the members' external inputs at ``t_s`` (in member order, as the run's loop adds them)."""
        ext = np.zeros(EXT_SIZE)
        for member in self.members:
            ext += member.sample(t_s)
        return ext
