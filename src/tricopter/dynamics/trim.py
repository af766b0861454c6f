"""Hover equilibrium of the truth plant.

:func:`trim` solves the full hover: rotor speeds, tail tilt and, in free flight, the small roll
angle that tilts the total thrust against the tail's side force ``f3 sin(tilt)``. On the test bed
the rig takes the side force, so the trim there is level. :func:`spec_trim` is the closed form of
spec §2.8, which ignores both the side force and the pitch part of the tail's reaction torque; the
two are reported side by side by ``tricopter trim``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import root

from .._schema import shown_beyond
from ..errors import ParameterError, ValidationIssue
from ..params import VehicleParams
from ..state import I_V_Z, INPUT_SIZE, N_ROTORS, U_OMEGA, U_TILT, W_B, make_state
from .plant import Mount, derivatives

__all__ = ["SpecTrim", "TrimResult", "spec_trim", "trim"]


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


def spec_trim(params: VehicleParams) -> SpecTrim:
    """Spec §2.8: ``f1 = f2 = l1 m g / (2 (l1 + l3))``, ``f3 cos a = l3 m g / (l1 + l3)``, ``tan a = -c/l1``."""
    g = params.geometry
    k = params.rotor.thrust_coeff_Ns2prad2
    weight = params.mass_kg * params.gravity_mps2
    f12 = g.l1_tail_m * weight / (2.0 * (g.l1_tail_m + g.l3_front_m))
    tilt = -np.arctan(params.rotor.reaction_coeff_m / g.l1_tail_m)
    f3 = g.l3_front_m * weight / (g.l1_tail_m + g.l3_front_m) / np.cos(tilt)
    return SpecTrim(omega_radps=np.sqrt(np.array([f12, f12, f3]) / k), tilt_rad=float(tilt))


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
    # the residual is the test (the solver's own flag also fails when xtol is merely unreachable)
    if not problems and residual > 1e-6:
        problems.append(ValidationIssue("", f"hover trim did not converge (residual {residual:.3g})"))
    if problems:
        raise ParameterError(problems, source=f"vehicle {params.name!r}")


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
    """
    spec = spec_trim(params)
    scale = 1e-3 * spec.omega_radps.max()  # solve with speeds of order one
    free = mount == Mount.FREE

    def unpack(z: np.ndarray) -> tuple[np.ndarray, float, float]:
        return z[:N_ROTORS] * scale, float(z[N_ROTORS]), float(z[N_ROTORS + 1]) if free else 0.0

    # horizontal x balance holds identically at zero pitch; the rest are the equations
    lin_rows = [I_V_Z - 1, I_V_Z] if free else [I_V_Z]
    torque_scale = params.J.diagonal() / (params.mass_kg * params.gravity_mps2)

    def residual(z: np.ndarray) -> np.ndarray:
        omega, tilt, roll = unpack(z)
        xdot = derivatives(_state(omega, tilt, roll, altitude_m), _command(omega, tilt), params, mount=mount)
        return np.concatenate([xdot[lin_rows], xdot[W_B] * torque_scale])

    z0 = np.concatenate([spec.omega_radps / scale, [spec.tilt_rad], [0.0] if free else []])
    sol = root(residual, z0, method="hybr", options={"xtol": 1e-15})
    omega, tilt, roll = unpack(sol.x)
    state = _state(omega, tilt, roll, altitude_m)
    command = _command(omega, tilt)
    res = float(np.linalg.norm(derivatives(state, command, params, mount=mount)))
    _check_trim(params, omega, tilt, res)
    return TrimResult(
        omega_radps=omega,
        tilt_rad=tilt,
        roll_rad=roll,
        state=state,
        command=command,
        residual_norm=res,
        mount=mount,
        spec=spec,
    )
