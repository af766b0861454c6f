"""Compiled environment: sensors, disturbances and the set-point schedule.

Exact ports of :meth:`tricopter.sensors.suite.SensorSuite.measure`,
:meth:`tricopter.disturbances.models.DisturbanceSet.sample` and
:meth:`tricopter.references.setpoint.SetpointSchedule.__call__` on flat float64 vectors.

Randomness: the readable objects' ``reset`` is called in Python (it spawns the streams and draws
the initial values exactly as the readable path does); ``pack_*`` then copies their state and hands
back their random streams, from which the kernels continue drawing in the readable order (one
scalar normal per element of the readable array draws, which is the same stream). The streams are
handed back as the Generators' *bit generators* (``Generator.bit_generator``, see
:func:`streams`): the same state, drawn with the same ziggurat as ``Generator.standard_normal``,
but without the reference counting numba attaches to a Generator, which would cost about 10 ns
per Generator and call (some 200 ns for the 16 of a disturbance set). The kernels accept either
kind. The packed state and the readable object share these streams: drive one or the other, not
both.

Layouts (module-level offsets, numba freezes them as constants):

Sensors, ``sp`` (``SP_SIZE``) and ``ss`` (``SS_SIZE``)
    ``sp = [att a, att drive (3), gyro a, gyro drive (3), white (12, MEAS layout)]``,
    ``ss = [attitude drift (3), gyro drift (3)]``.

Disturbances, ``dp`` ``(MAX_DISTURBANCES, DP_WIDTH)`` and ``ds`` ``(MAX_DISTURBANCES, DS_WIDTH)``
    Every row: ``DP_TYPE`` (a ``TYPE_*`` code, ``TYPE_NONE`` for unused rows), ``DP_START``,
    ``DP_END``, ``DP_RAMP`` (0 for the types without ramps), ``DP_VEC``: an ``EXT_SIZE`` vector in
    the ``EXT_*`` layout -- the mean wrench (``wrench_window``), the peak torque (``push``), the
    air velocity (``wind_steady``), the peak air velocity (``wind_gust``) or the mean air velocity
    (``wind_dryden``, wind slots) -- and ``DP_NDRAW``, the normals drawn per active sample (9 for a
    gusty ``wrench_window``, the filter orders' sum 1 + 2 + 2 for ``wind_dryden``, else 0).
    ``wrench_window`` adds ``DP_GUST_FRAC``, ``DP_GUST_A``, ``DP_GUST_B`` (gust fraction and the
    filter's ``a``, ``sqrt(1 - a^2)``). ``wind_dryden`` adds, from ``DP_DRYDEN``, one block of
    ``DRYDEN_BLOCK`` per W axis: ``[n, Ad00, Ad01, Ad10, Ad11, Ld00, Ld01, Ld10, Ld11, C0, C1]``
    (``n`` = 1 or 2 filter states, unused entries 0). ``ds[m, DS_STATE:DS_STATE + EXT_SIZE]`` is
    the gust state (``wrench_window``) or the filter states, two slots per axis
    (``ds[m, 2 axis + j]``, ``wind_dryden``); ``ds[m, DS_DRAW:]`` is scratch for the draws of the
    current sample.

Reference, ``rp``
    ``[smoothing_s, n_jumps, initial (4), then per jump: time_s, change of eta (4)]``.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np
from numba.core import types as nb_types
from numba.extending import overload
from numba.np.random.distributions import random_standard_normal

from ..disturbances.models import DisturbanceSet, DrydenWind, GustWind, Push, SteadyWind, WrenchWindow
from ..references.setpoint import N_ETA, REF_SIZE, SetpointSchedule
from ..sensors.suite import MEAS_SIZE, SensorSuite
from ..state import EXT_FORCE_B, EXT_SIZE, EXT_TORQUE_B, EXT_WIND_W, P_W, Q_WB, V_W, W_B
from .mixer import wrap_angle_fast

__all__ = [
    "DP_WIDTH",
    "DS_WIDTH",
    "MAX_DISTURBANCES",
    "MAX_RANDOM_DISTURBANCES",
    "RP_SIZE_BASE",
    "SP_SIZE",
    "SS_SIZE",
    "TYPE_DRYDEN",
    "TYPE_GUST_WIND",
    "TYPE_NONE",
    "TYPE_PUSH",
    "TYPE_STEADY_WIND",
    "TYPE_WRENCH",
    "euler_from_quat_fast",
    "measure_fast",
    "pack_disturbances",
    "pack_reference",
    "pack_sensors",
    "reference_fast",
    "sample_disturbances_fast",
    "scale_disturbances",
    "streams",
    "wrap_angle_fast",
]

# --- sensors ---------------------------------------------------------------------------------
SP_ATT_A = 0
SP_ATT_DRIVE = 1
SP_GYRO_A = 4
SP_GYRO_DRIVE = 5
SP_WHITE = 8
SP_SIZE = SP_WHITE + MEAS_SIZE
SS_ATT = 0
SS_GYRO = 3
SS_SIZE = 6

_Q, _W, _P, _V = Q_WB.start, W_B.start, P_W.start, V_W.start
_Y_EULER, _Y_W, _Y_P, _Y_V, _Y_YAW = 0, 3, 6, 9, 2

# --- disturbances ----------------------------------------------------------------------------
MAX_DISTURBANCES = 16
MAX_RANDOM_DISTURBANCES = 4
"""Members that draw random numbers (gusty ``wrench_window``, ``wind_dryden``): each gets one of
this many stream slots (every stream passed to a kernel costs about 12 us per call to unbox)."""
TYPE_NONE = 0
TYPE_WRENCH = 1
TYPE_PUSH = 2
TYPE_STEADY_WIND = 3
TYPE_GUST_WIND = 4
TYPE_DRYDEN = 5
DP_TYPE = 0
DP_START = 1
DP_END = 2
DP_RAMP = 3
DP_VEC = 4
DP_GUST_FRAC = DP_VEC + EXT_SIZE
DP_GUST_A = DP_GUST_FRAC + 1
DP_GUST_B = DP_GUST_FRAC + 2
DP_NDRAW = DP_GUST_FRAC + 3
DP_GEN = DP_NDRAW + 1
DP_DRYDEN = DP_GEN + 1
DRYDEN_BLOCK = 11
DRY_N, DRY_AD, DRY_LD, DRY_C = 0, 1, 5, 9
DP_WIDTH = DP_DRYDEN + 3 * DRYDEN_BLOCK
DS_STATE = 0
DS_DRAW = EXT_SIZE
DS_WIDTH = DS_DRAW + EXT_SIZE
_EF, _ET, _EW = EXT_FORCE_B.start, EXT_TORQUE_B.start, EXT_WIND_W.start

# --- reference -------------------------------------------------------------------------------
RP_T = 0
RP_N = 1
RP_INITIAL = 2
RP_JUMPS = RP_INITIAL + N_ETA
RP_JUMP_WIDTH = 1 + N_ETA
RP_SIZE_BASE = RP_JUMPS
_RATE, _ACC = N_ETA, 2 * N_ETA


# =============================================================================================
# random streams


def _normal(g):
    """One ``standard_normal()`` draw from a Generator or from its bit generator (same stream)."""
    if isinstance(g, np.random.Generator):
        return g.standard_normal()
    return random_standard_normal(g)


@overload(_normal, jit_options={"cache": True})
def _normal_overload(g):
    if isinstance(g, nb_types.NumPyRandomGeneratorType):
        return lambda g: random_standard_normal(g.bit_generator)
    if isinstance(g, nb_types.NumPyRandomBitGeneratorType):
        return lambda g: random_standard_normal(g)
    return None


def streams(gens) -> tuple:
    """The bit generators of ``gens`` (Generators; bit generators pass through).

    Drawing from a Generator's bit generator advances the Generator, and the kernels draw normals
    from it exactly as ``Generator.standard_normal`` does.
    """
    return tuple(g.bit_generator if isinstance(g, np.random.Generator) else g for g in gens)


# =============================================================================================
# sensors


@nb.njit(cache=True, error_model="numpy", inline="always")
def euler_from_quat_fast(w, x, y, z):
    """Scalar :func:`tricopter.rotation.euler_from_quat`: ``(roll, pitch, yaw)`` of ``[w, x, y, z]``."""
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = math.asin(min(max(2.0 * (w * y - z * x), -1.0), 1.0))
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return roll, pitch, yaw


def pack_sensors(suite: SensorSuite) -> tuple[np.ndarray, np.ndarray, tuple]:
    """Parameters, state and Generators of a sensor suite, right after ``suite.reset(rng)``.

    Parameters
    ----------
    suite : SensorSuite
        Already reset (its drifts hold their initial draws).

    Returns
    -------
    sp : numpy.ndarray, shape (SP_SIZE,)
    ss : numpy.ndarray, shape (SS_SIZE,)
        A copy of the drift values.
    gens : tuple of numpy.random.BitGenerator
        ``(attitude, gyro, white)``: the bit generators of the suite's own Generators (shared,
        not copied; see :func:`streams`).
    """
    att, gyro = suite.attitude_drift, suite.gyro_drift
    if att._rng is None or gyro._rng is None or suite._rng_white is None:
        raise ValueError("pack_sensors needs a SensorSuite that has been reset")
    sp = np.zeros(SP_SIZE)
    sp[SP_ATT_A] = att.a
    sp[SP_ATT_DRIVE : SP_ATT_DRIVE + 3] = att.drive
    sp[SP_GYRO_A] = gyro.a
    sp[SP_GYRO_DRIVE : SP_GYRO_DRIVE + 3] = gyro.drive
    sp[SP_WHITE : SP_WHITE + MEAS_SIZE] = suite.white
    ss = np.zeros(SS_SIZE)
    ss[SS_ATT : SS_ATT + 3] = att.value
    ss[SS_GYRO : SS_GYRO + 3] = gyro.value
    return sp, ss, streams((att._rng, gyro._rng, suite._rng_white))


@nb.njit(cache=True, error_model="numpy")
def measure_fast(x, sp, ss, g_att, g_gyro, g_white, y_out):
    """:meth:`SensorSuite.measure` of the true state ``x`` into ``y_out`` (MEAS layout).

    Advances the drifts in ``ss`` by one period and draws, in the readable order, 3 normals from
    ``g_att``, 3 from ``g_gyro`` and 12 from ``g_white``.

    Parameters
    ----------
    x : numpy.ndarray, shape (STATE_SIZE,)
    sp, ss : numpy.ndarray
        From :func:`pack_sensors`; ``ss`` is updated.
    g_att, g_gyro, g_white : numpy.random.BitGenerator or numpy.random.Generator
    y_out : numpy.ndarray, shape (MEAS_SIZE,)
    """
    roll, pitch, yaw = euler_from_quat_fast(x[_Q], x[_Q + 1], x[_Q + 2], x[_Q + 3])
    a = sp[SP_ATT_A]
    for i in range(3):
        ss[SS_ATT + i] = a * ss[SS_ATT + i] + sp[SP_ATT_DRIVE + i] * _normal(g_att)
    y_out[_Y_EULER] = roll + ss[SS_ATT]
    y_out[_Y_EULER + 1] = pitch + ss[SS_ATT + 1]
    y_out[_Y_EULER + 2] = yaw + ss[SS_ATT + 2]
    a = sp[SP_GYRO_A]
    for i in range(3):
        ss[SS_GYRO + i] = a * ss[SS_GYRO + i] + sp[SP_GYRO_DRIVE + i] * _normal(g_gyro)
        y_out[_Y_W + i] = x[_W + i] + ss[SS_GYRO + i]
        y_out[_Y_P + i] = x[_P + i]
        y_out[_Y_V + i] = x[_V + i]
    for i in range(MEAS_SIZE):
        y_out[i] += sp[SP_WHITE + i] * _normal(g_white)
    y_out[_Y_YAW] = wrap_angle_fast(y_out[_Y_YAW])


# =============================================================================================
# disturbances


def _vec(values, slot: slice) -> np.ndarray:
    v = np.zeros(EXT_SIZE)
    v[slot] = values
    return v


def pack_disturbances(dset: DisturbanceSet) -> tuple[np.ndarray, np.ndarray, tuple, int]:
    """Parameters, state and Generators of a disturbance set, right after ``dset.reset(rng, dt_s)``.

    Parameters
    ----------
    dset : DisturbanceSet
        Already reset, with at most :data:`MAX_DISTURBANCES` members.

    Returns
    -------
    dp : numpy.ndarray, shape (MAX_DISTURBANCES, DP_WIDTH)
    ds : numpy.ndarray, shape (MAX_DISTURBANCES, DS_WIDTH)
        A copy of the gust and turbulence states.
    gens : tuple of numpy.random.BitGenerator
        Exactly ``MAX_RANDOM_DISTURBANCES``: the bit generators of the random members' own
        Generators (shared, not copied; see :func:`streams`) in member order (row ``DP_GEN`` of a
        member is its slot), then placeholders that are never drawn from.
    n_members : int

    Raises
    ------
    ValueError
        More than ``MAX_DISTURBANCES`` members or ``MAX_RANDOM_DISTURBANCES`` random ones, or a
        member that was not reset.
    TypeError
        A member of an unknown type.
    """
    members = dset.members
    if len(members) > MAX_DISTURBANCES:
        raise ValueError(
            f"the compiled path takes at most {MAX_DISTURBANCES} disturbances, this set has {len(members)}"
        )
    dp = np.zeros((MAX_DISTURBANCES, DP_WIDTH))
    ds = np.zeros((MAX_DISTURBANCES, DS_WIDTH))
    filler = np.random.PCG64(0)
    gens = [filler] * MAX_RANDOM_DISTURBANCES
    slot = 0

    def take(m: int, bit_generator) -> int:
        nonlocal slot
        if slot >= MAX_RANDOM_DISTURBANCES:
            raise ValueError(
                f"the compiled path takes at most {MAX_RANDOM_DISTURBANCES} random disturbances "
                f"(gusty wrench_window, wind_dryden); member {m} is one more"
            )
        gens[slot] = bit_generator
        slot += 1
        return slot - 1

    for m, d in enumerate(members):
        row = dp[m]
        row[DP_START], row[DP_END] = d.start_s, d.end_s
        if isinstance(d, WrenchWindow):
            if not hasattr(d, "_rng"):
                raise ValueError(f"disturbance {m} (wrench_window) has not been reset")
            row[DP_TYPE], row[DP_RAMP] = TYPE_WRENCH, d.ramp_s
            row[DP_VEC : DP_VEC + EXT_SIZE] = d.mean
            row[DP_GUST_FRAC], row[DP_GUST_A], row[DP_GUST_B] = d.gust_fraction, d._a, d._b
            row[DP_NDRAW] = EXT_SIZE if d.gust_fraction > 0.0 else 0
            ds[m, :EXT_SIZE] = d._gust
            if d.gust_fraction > 0.0:
                row[DP_GEN] = take(m, d._rng.bit_generator)
        elif isinstance(d, Push):
            row[DP_TYPE] = TYPE_PUSH
            row[DP_VEC : DP_VEC + EXT_SIZE] = d.peak
        elif isinstance(d, SteadyWind):
            row[DP_TYPE], row[DP_RAMP] = TYPE_STEADY_WIND, d.ramp_s
            row[DP_VEC : DP_VEC + EXT_SIZE] = d.velocity
        elif isinstance(d, GustWind):
            row[DP_TYPE] = TYPE_GUST_WIND
            row[DP_VEC : DP_VEC + EXT_SIZE] = d.peak
        elif isinstance(d, DrydenWind):
            if not hasattr(d, "_filters"):
                raise ValueError(f"disturbance {m} (wind_dryden) has not been reset")
            row[DP_TYPE], row[DP_RAMP] = TYPE_DRYDEN, d.ramp_s
            row[DP_VEC : DP_VEC + EXT_SIZE] = _vec(d.mean, EXT_WIND_W)
            for axis, (Ad, Ld, C, x) in enumerate(d._filters):
                n = Ad.shape[0]
                if n > 2:
                    raise ValueError(f"Dryden filter of order {n} > 2 is not supported")
                b = DP_DRYDEN + axis * DRYDEN_BLOCK
                row[b + DRY_N] = n
                row[DP_NDRAW] += n
                for i in range(n):
                    for j in range(n):
                        row[b + DRY_AD + 2 * i + j] = Ad[i, j]
                        row[b + DRY_LD + 2 * i + j] = Ld[i, j]
                    row[b + DRY_C + i] = C[0, i]
                    ds[m, 2 * axis + i] = x[i]
            row[DP_GEN] = take(m, d._rng.bit_generator)
        else:
            raise TypeError(f"disturbance {m} has an unknown type {type(d).__name__}")
    return dp, ds, tuple(gens), len(members)


@nb.njit(cache=True, error_model="numpy", inline="always")
def _envelope(t_s, start_s, end_s, ramp_s):
    """:func:`tricopter.disturbances.models.window_envelope`."""
    if t_s <= start_s or t_s >= end_s:
        return 0.0
    if ramp_s <= 0.0:
        return 1.0
    return min(1.0, (t_s - start_s) / ramp_s, (end_s - t_s) / ramp_s)


@nb.njit(cache=True, error_model="numpy", inline="always")
def _factor(t_s, kind, dp, m):
    """The member's time factor: its envelope, half-sine or 1 - cos shape (0 when inactive)."""
    start, end = dp[m, DP_START], dp[m, DP_END]
    if kind == TYPE_PUSH or kind == TYPE_GUST_WIND:
        if t_s <= start or t_s >= end:
            return 0.0
        if kind == TYPE_PUSH:
            return math.sin(math.pi * (t_s - start) / (end - start))
        phase = 2.0 * math.pi * (t_s - start) / (end - start)
        return 0.5 * (1.0 - math.cos(phase))
    return _envelope(t_s, start, end, dp[m, DP_RAMP])


@nb.njit(cache=True, error_model="numpy", inline="always")
def _dryden_step(dp, ds, m, env, ext_out):
    """Advance the three filters with the draws in ``ds[m, DS_DRAW:]`` and add the wind."""
    c = DS_DRAW
    for axis in range(3):
        b = DP_DRYDEN + axis * DRYDEN_BLOCK
        k = 2 * axis
        if dp[m, b + DRY_N] == 1.0:
            ds[m, k] = dp[m, b + DRY_AD] * ds[m, k] + dp[m, b + DRY_LD] * ds[m, c]
            c += 1
        else:
            x0, x1 = ds[m, k], ds[m, k + 1]
            n0, n1 = ds[m, c], ds[m, c + 1]
            ax0 = dp[m, b + DRY_AD] * x0 + dp[m, b + DRY_AD + 1] * x1
            ax1 = dp[m, b + DRY_AD + 2] * x0 + dp[m, b + DRY_AD + 3] * x1
            ds[m, k] = ax0 + (dp[m, b + DRY_LD] * n0 + dp[m, b + DRY_LD + 1] * n1)
            ds[m, k + 1] = ax1 + (dp[m, b + DRY_LD + 2] * n0 + dp[m, b + DRY_LD + 3] * n1)
            c += 2
    for axis in range(3):
        b = DP_DRYDEN + axis * DRYDEN_BLOCK
        k = 2 * axis
        if dp[m, b + DRY_N] == 1.0:
            turb = dp[m, b + DRY_C] * ds[m, k]
        else:
            turb = dp[m, b + DRY_C] * ds[m, k] + dp[m, b + DRY_C + 1] * ds[m, k + 1]
        ext_out[_EW + axis] += env * (dp[m, DP_VEC + _EW + axis] + turb)


@nb.njit(cache=True, error_model="numpy")
def sample_disturbances_fast(t_s, n_members, dp, ds, gens, ext_out):
    """:meth:`DisturbanceSet.sample` at ``t_s`` into ``ext_out`` (EXT layout).

    The members are summed in order onto zeros; each advances its own state row of ``ds`` and
    draws from its own Generator ``gens[dp[m, DP_GEN]]`` exactly as the readable member does (an active
    gusty ``wrench_window`` 9 normals, an active ``wind_dryden`` 1 + 2 + 2 in axis order, the
    others none). An inactive member (time factor 0) is skipped: the readable one adds an exact
    zero (``0 * value``), which leaves the sum unchanged for finite parameters.

    All random draws go through one call site and rows are indexed in place (no views).

    Parameters
    ----------
    t_s : float
    n_members : int
    dp, ds : numpy.ndarray
        From :func:`pack_disturbances` (or :func:`scale_disturbances`); ``ds`` is updated.
    gens : tuple of numpy.random.BitGenerator (or of Generators, slower)
        ``MAX_RANDOM_DISTURBANCES`` of them (slot of member ``m`` in ``dp[m, DP_GEN]``).
    ext_out : numpy.ndarray, shape (EXT_SIZE,)
    """
    for i in range(EXT_SIZE):
        ext_out[i] = 0.0
    for m in range(n_members):
        kind = dp[m, DP_TYPE]
        f = _factor(t_s, kind, dp, m)
        if f == 0.0:
            continue
        for j in range(int(dp[m, DP_NDRAW])):
            ds[m, DS_DRAW + j] = _normal(gens[int(dp[m, DP_GEN])])
        if kind == TYPE_WRENCH:
            frac = dp[m, DP_GUST_FRAC]
            if frac > 0.0:
                a, b = dp[m, DP_GUST_A], dp[m, DP_GUST_B]
                for i in range(EXT_SIZE):
                    ds[m, i] = a * ds[m, i] + b * ds[m, DS_DRAW + i]
                    ext_out[i] += f * dp[m, DP_VEC + i] * (1.0 + frac * ds[m, i])
            else:
                for i in range(EXT_SIZE):
                    ext_out[i] += f * dp[m, DP_VEC + i]
        elif kind == TYPE_DRYDEN:
            _dryden_step(dp, ds, m, f, ext_out)
        elif kind == TYPE_PUSH:
            for i in range(EXT_SIZE):
                ext_out[i] += dp[m, DP_VEC + i] * f
        else:  # wind_steady, wind_gust
            for i in range(EXT_SIZE):
                ext_out[i] += f * dp[m, DP_VEC + i]


@nb.njit(cache=True, error_model="numpy")
def scale_disturbances(dp, n_members, torque_force_scale, wind_scale):
    """A copy of a packed set with its magnitudes scaled, without rebuilding the readable objects
    (the batch scales the scenario specs instead, :func:`tricopter.fast.batch.apply_factors`; this
    gives the same numbers, see the tests).

    * ``wrench_window``: mean torque and force times ``torque_force_scale`` (the gust fraction is
      relative, so the gusts scale with them);
    * ``push``: peak torque times ``torque_force_scale``;
    * ``wind_steady``, ``wind_gust``: air velocity times ``wind_scale``;
    * ``wind_dryden``: mean air velocity and the output rows ``C`` times ``wind_scale`` --
      the same as ``mean_W_mps`` and ``sigma_mps`` times ``wind_scale`` (``C`` is linear in
      ``sigma``; the filter states and draws do not depend on it), to rounding.

    Times, ramps, gust and filter dynamics are unchanged, and so are the random streams.

    Parameters
    ----------
    dp : numpy.ndarray, shape (MAX_DISTURBANCES, DP_WIDTH)
    n_members : int
    torque_force_scale, wind_scale : float

    Returns
    -------
    numpy.ndarray
        The scaled copy of ``dp``.
    """
    out = dp.copy()
    for m in range(n_members):
        kind = out[m, DP_TYPE]
        if kind == TYPE_WRENCH or kind == TYPE_PUSH:
            for i in range(3):
                out[m, DP_VEC + _EF + i] *= torque_force_scale
                out[m, DP_VEC + _ET + i] *= torque_force_scale
        elif kind == TYPE_STEADY_WIND or kind == TYPE_GUST_WIND or kind == TYPE_DRYDEN:
            for i in range(3):
                out[m, DP_VEC + _EW + i] *= wind_scale
            if kind == TYPE_DRYDEN:
                for axis in range(3):
                    b = DP_DRYDEN + axis * DRYDEN_BLOCK
                    out[m, b + DRY_C] *= wind_scale
                    out[m, b + DRY_C + 1] *= wind_scale
    return out


# =============================================================================================
# reference


def pack_reference(schedule: SetpointSchedule) -> np.ndarray:
    """A set-point schedule as ``[smoothing_s, n_jumps, initial (4), (time_s, jump (4)) ...]``.

    Parameters
    ----------
    schedule : SetpointSchedule

    Returns
    -------
    numpy.ndarray, shape (RP_JUMPS + RP_JUMP_WIDTH * n_jumps,)
    """
    jumps = schedule.jumps
    rp = np.zeros(RP_JUMPS + RP_JUMP_WIDTH * len(jumps))
    rp[RP_T] = schedule.smoothing_s
    rp[RP_N] = len(jumps)
    rp[RP_INITIAL : RP_INITIAL + N_ETA] = schedule.initial
    for k, (t0, jump) in enumerate(jumps):
        b = RP_JUMPS + RP_JUMP_WIDTH * k
        rp[b] = t0
        rp[b + 1 : b + 1 + N_ETA] = jump
    return rp


@nb.njit(cache=True, error_model="numpy")
def reference_fast(t_s, rp, out):
    """:meth:`SetpointSchedule.__call__` at ``t_s`` into ``out`` (REF layout, ``REF_SIZE``).

    Parameters
    ----------
    t_s : float
    rp : numpy.ndarray
        From :func:`pack_reference`.
    out : numpy.ndarray, shape (REF_SIZE,)
    """
    for i in range(REF_SIZE):
        out[i] = 0.0
    for i in range(N_ETA):
        out[i] = rp[RP_INITIAL + i]
    T = rp[RP_T]
    for k in range(int(rp[RP_N])):
        b = RP_JUMPS + RP_JUMP_WIDTH * k
        t0 = rp[b]
        if t_s < t0:
            break
        if T <= 0.0:
            for i in range(N_ETA):
                out[i] += rp[b + 1 + i]
            continue
        tau = (t_s - t0) / T
        e = math.exp(-tau)
        c_pos = 1.0 - (1.0 + tau) * e
        c_rate = tau * e / T
        c_acc = (1.0 - tau) * e / (T * T)
        for i in range(N_ETA):
            jump = rp[b + 1 + i]
            out[i] += jump * c_pos
            out[_RATE + i] += jump * c_rate
            out[_ACC + i] += jump * c_acc
