"""Hover equilibrium of the truth plant.

:func:`trim` solves the full hover: rotor speeds, tail tilt and, in free flight, the small roll
angle that tilts the total thrust against the tail's side force ``f3 sin(tilt)``. On the test bed
the rig takes the side force, so the trim there is level. :func:`spec_trim` is the closed form of
spec §2.8, which ignores both the side force and the pitch part of the tail's reaction torque; the
two are reported side by side by ``tricopter trim``.

The equations are the plant's own derivative (:func:`~tricopter.dynamics.plant.derivatives_into`)
at the equilibrium, solved by a compiled Newton method from the spec's closed form
(:func:`trim_core`, which a batch runs for every sampled vehicle inside one compiled call); should
it not converge, SciPy's ``root`` solves the same residual.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba as nb
import numpy as np

from .._schema import shown_beyond
from ..errors import ParameterError, ValidationIssue
from ..params import VehicleParams
from ..state import I_P_Z, I_TILT, I_V_Z, INPUT_SIZE, OMEGA, Q_WB, STATE_SIZE, U_OMEGA, U_TILT, W_B, make_state
from .plant import Mount, derivatives_into

__all__ = ["SpecTrim", "TrimResult", "spec_trim", "spec_trim_core", "trim", "trim_core"]

_Q, _W, _OM, _TL, _PZ, _VZ = Q_WB.start, W_B.start, OMEGA.start, I_TILT, I_P_Z, I_V_Z
_MAX_ITER = 60


@dataclass(frozen=True)
class SpecTrim:
    """The closed-form hover of spec §2.8 (no side force, no pitch reaction torque, level)."""

    omega_radps: np.ndarray
    tilt_rad: float


@dataclass(frozen=True)
class TrimResult:
    """A hover equilibrium of the truth plant.

    Attributes
    ----------
    omega_radps : numpy.ndarray, shape (3,)
        Rotor speeds (rad/s).
    tilt_rad : float
        Tail tilt (rad).
    roll_rad : float
        Roll angle of the equilibrium (rad); 0 on the test bed.
    state : numpy.ndarray, shape (STATE_SIZE,)
        The equilibrium state (at the origin, yaw 0, actuators settled).
    command : numpy.ndarray, shape (INPUT_SIZE,)
        The actuator command that holds it.
    residual_norm : float
        2-norm of the state derivative at the equilibrium.
    mount : Mount
    spec : SpecTrim
        The spec's simplified trim, for comparison.
    """

    omega_radps: np.ndarray
    tilt_rad: float
    roll_rad: float
    state: np.ndarray
    command: np.ndarray
    residual_norm: float
    mount: Mount
    spec: SpecTrim


@nb.njit(cache=True)
def spec_trim_core(p):
    """Spec §2.8 for the VEHICLE record ``p``: ``f1 = f2 = l1 m g / (2 (l1 + l3))``,
    ``f3 cos a = l3 m g / (l1 + l3)``, ``tan a = -c/l1``; returns ``(w1, w2, w3, tilt)``."""
    k = p.thrust_coeff_Ns2prad2
    weight = p.mass_kg * p.gravity_mps2
    f12 = p.l1_tail_m * weight / (2.0 * (p.l1_tail_m + p.l3_front_m))
    tilt = -math.atan(p.reaction_coeff_m / p.l1_tail_m)
    f3 = p.l3_front_m * weight / (p.l1_tail_m + p.l3_front_m) / math.cos(tilt)
    return math.sqrt(f12 / k), math.sqrt(f12 / k), math.sqrt(f3 / k), tilt


def spec_trim(params: VehicleParams) -> SpecTrim:
    """Spec §2.8's closed-form hover (:func:`spec_trim_core`)."""
    w1, w2, w3, tilt = spec_trim_core(params.record)
    return SpecTrim(omega_radps=np.array([w1, w2, w3]), tilt_rad=float(tilt))


@nb.njit(cache=True, inline="always")
def _fill(z, scale, free, altitude, x, u):
    """The equilibrium candidate ``z = [w / scale (3), tilt, (roll)]`` as a state and command."""
    for i in range(STATE_SIZE):
        x[i] = 0.0
    roll = z[4] if free else 0.0
    x[_PZ] = altitude
    x[_Q] = math.cos(0.5 * roll)
    x[_Q + 1] = math.sin(0.5 * roll)
    for i in range(3):
        x[_OM + i] = z[i] * scale
        u[i] = z[i] * scale
    x[_TL] = z[3]
    u[3] = z[3]


@nb.njit(cache=True)
def _residual(z, scale, free, altitude, p, mount, x, u, ext, xdot, out):
    """The equations: the horizontal (free flight) and vertical accelerations and the angular
    accelerations scaled to forces (``xdot_w J_ii / (m g)``); the x balance holds at zero pitch."""
    _fill(z, scale, free, altitude, x, u)
    derivatives_into(x, u, p, ext, mount, xdot)
    weight = p.mass_kg * p.gravity_mps2
    k = 0
    if free:
        out[k] = xdot[_VZ - 1]
        k += 1
    out[k] = xdot[_VZ]
    k += 1
    for i in range(3):
        out[k + i] = xdot[_W + i] * p.J_kgm2[i, i] / weight


@nb.njit(cache=True)
def _jacobian_inverse(z, scale, free, altitude, p, mount, x, u, ext, xdot, rp, rm, zt, jac):
    """The inverse of the residual's central-difference Jacobian at ``z``."""
    n = z.shape[0]
    for j in range(n):
        h = 1e-6 * max(1.0, abs(z[j]))
        for i in range(n):
            zt[i] = z[i]
        zt[j] = z[j] + h
        _residual(zt, scale, free, altitude, p, mount, x, u, ext, xdot, rp)
        zt[j] = z[j] - h
        _residual(zt, scale, free, altitude, p, mount, x, u, ext, xdot, rm)
        for i in range(n):
            jac[i, j] = (rp[i] - rm[i]) / (2.0 * h)
    return np.linalg.inv(jac)


@nb.njit(cache=True)
def _newton(z, scale, free, altitude, p, mount):
    """Newton's method with a central-difference Jacobian, in place on ``z``; returns the 2-norm
    of the whole state derivative at the result.

    The Jacobian is kept while each step shrinks the largest residual at least tenfold (the
    chord method: from the spec's trim one Jacobian serves to rounding, about 17 evaluations of
    the residual instead of Newton's 44) and evaluated again otherwise. It stops when the largest
    residual is below 1e-15, when the step is, or when the residual (below 1e-12) no longer
    decreases: converged to rounding (without that test it went on to the 60th iteration, bouncing
    between neighbours a few ulp apart)."""
    n = z.shape[0]
    x = np.zeros(STATE_SIZE)
    u = np.zeros(INPUT_SIZE)
    ext = np.zeros(9)
    xdot = np.zeros(STATE_SIZE)
    r = np.zeros(n)
    rp = np.zeros(n)
    rm = np.zeros(n)
    jac = np.zeros((n, n))
    zt = np.zeros(n)
    inv = np.zeros((n, n))
    previous = math.nan  # no Jacobian yet: the first comparison below fails
    fresh = False
    for _ in range(_MAX_ITER):
        _residual(z, scale, free, altitude, p, mount, x, u, ext, xdot, r)
        worst = np.max(np.abs(r))
        if worst < 1e-15 or (worst < 1e-12 and worst >= previous):
            break
        if not (worst <= 0.1 * previous) and not fresh:  # the first step, or too slow: a new Jacobian
            inv = _jacobian_inverse(z, scale, free, altitude, p, mount, x, u, ext, xdot, rp, rm, zt, jac)
            fresh = True
        else:
            fresh = False
        previous = worst
        biggest = 0.0
        for i in range(n):
            step = 0.0
            for j in range(n):
                step += inv[i, j] * r[j]
            z[i] -= step
            biggest = max(biggest, abs(step))
        if biggest < 1e-15:
            break
    _fill(z, scale, free, altitude, x, u)
    derivatives_into(x, u, p, ext, mount, xdot)
    return math.sqrt(np.sum(xdot * xdot))


@nb.njit(cache=True)
def trim_core(p, mount, altitude_m):
    """The hover of the VEHICLE record ``p`` by Newton from the spec's trim.

    Returns
    -------
    tuple
        ``(ok, w1, w2, w3, tilt, roll, residual_norm)``: ``ok`` when it converged (residual
        <= 1e-9) inside every actuator limit.
    """
    free = mount == 0
    w1, w2, w3, tilt0 = spec_trim_core(p)
    scale = 1e-3 * max(w1, max(w2, w3))
    z = np.zeros(5 if free else 4)
    z[0], z[1], z[2], z[3] = w1 / scale, w2 / scale, w3 / scale, tilt0
    residual = _newton(z, scale, free, altitude_m, p, mount)
    omega_ok = True
    for i in range(3):
        w = z[i] * scale
        if not (p.speed_min_radps <= w <= p.speed_max_radps):
            omega_ok = False
    ok = residual <= 1e-9 and omega_ok and abs(z[3]) <= p.tilt_max_rad
    roll = z[4] if free else 0.0
    return ok, z[0] * scale, z[1] * scale, z[2] * scale, z[3], roll, residual


def _state(omega: np.ndarray, tilt: float, roll: float, altitude_m: float) -> np.ndarray:
    return make_state(p_W_m=(0.0, 0.0, altitude_m), euler_rad=(roll, 0.0, 0.0), omega_radps=omega, tilt_rad=tilt)


def _command(omega: np.ndarray, tilt: float) -> np.ndarray:
    u = np.empty(INPUT_SIZE)
    u[U_OMEGA] = omega
    u[U_TILT] = tilt
    return u


def _check_trim(params: VehicleParams, omega: np.ndarray, tilt: float, residual: float) -> None:
    """Raise ParameterError when the vehicle cannot hover within its actuator limits."""
    r, sv = params.rotor, params.servo
    problems = []
    for i, w in enumerate(omega):
        if not r.speed_min_radps <= w <= r.speed_max_radps:
            bound = r.speed_max_radps if w > r.speed_max_radps else r.speed_min_radps
            problems.append(
                ValidationIssue(
                    "rotor.speed_max_radps" if w > r.speed_max_radps else "rotor.speed_min_radps",
                    f"cannot hover: rotor {i + 1} needs {shown_beyond(w, bound)} rad/s, outside "
                    f"[{r.speed_min_radps:g}, {r.speed_max_radps:g}]",
                )
            )
    if abs(tilt) > sv.tilt_max_rad:
        limit_deg = float(np.degrees(sv.tilt_max_rad))
        problems.append(
            ValidationIssue(
                "servo.tilt_max_deg",
                f"cannot hover: the tail needs {shown_beyond(float(np.degrees(tilt)), math.copysign(limit_deg, tilt))}"
                f" deg of tilt, beyond the limit of ±{limit_deg:g} deg",
            )
        )
    if not problems and residual > 1e-6:
        problems.append(ValidationIssue("", f"hover trim did not converge (residual {residual:.3g})"))
    if problems:
        raise ParameterError(problems, source=f"vehicle {params.name!r}")


def _scipy_trim(params: VehicleParams, mount: Mount, altitude_m: float) -> tuple[np.ndarray, float, float]:
    """SciPy's ``root`` on the same residual, for the rare vehicle Newton does not converge on."""
    from scipy.optimize import root

    p = params.record
    w1, w2, w3, tilt0 = spec_trim_core(p)
    scale = 1e-3 * max(w1, w2, w3)
    free = mount == Mount.FREE
    x, u, ext, xdot = np.zeros(STATE_SIZE), np.zeros(INPUT_SIZE), np.zeros(9), np.zeros(STATE_SIZE)

    def residual(z: np.ndarray) -> np.ndarray:
        out = np.zeros(z.size)
        _residual(np.asarray(z, dtype=float), scale, free, float(altitude_m), p, int(mount), x, u, ext, xdot, out)
        return out

    z0 = np.array([w1 / scale, w2 / scale, w3 / scale, tilt0, *([0.0] if free else [])])
    z = root(residual, z0, method="hybr", options={"xtol": 1e-15}).x
    return z[:3] * scale, float(z[3]), float(z[4]) if free else 0.0


def trim(params: VehicleParams, mount: Mount = Mount.FREE, altitude_m: float = 1.0) -> TrimResult:
    """Solve the hover equilibrium of the full truth plant.

    Parameters
    ----------
    params : VehicleParams
    mount : Mount
        ``FREE``: unknowns are the three rotor speeds, the tilt and the roll angle; equations are
        the three body torques and the horizontal and vertical world force. ``TESTBED``: the roll
        is zero and the horizontal force is taken by the rig.
    altitude_m : float
        Height of the returned state (the dynamics do not depend on it).

    Returns
    -------
    TrimResult

    Raises
    ------
    ParameterError
        When the vehicle cannot hover within its actuator limits.
    """
    ok, w1, w2, w3, tilt, roll, _ = trim_core(params.record, int(mount), float(altitude_m))
    omega = np.array([w1, w2, w3])
    if not ok:
        omega, tilt, roll = _scipy_trim(params, mount, altitude_m)
    state = _state(omega, float(tilt), float(roll), altitude_m)
    command = _command(omega, float(tilt))
    xdot = np.empty(STATE_SIZE)
    derivatives_into(state, command, params.record, np.zeros(9), int(mount), xdot)
    res = float(np.linalg.norm(xdot))
    _check_trim(params, omega, float(tilt), res)
    return TrimResult(
        omega_radps=omega,
        tilt_rad=float(tilt),
        roll_rad=float(roll),
        state=state,
        command=command,
        residual_norm=res,
        mount=mount,
        spec=spec_trim(params),
    )
