"""ArduCopter's rate-loop gains designed on a vehicle's model: ``tricopter sitl params --gains-for``.

ArduCopter's rate controller (``AC_PID``, one per axis, body FRD) turns the rate error into the
mixer's normalised input, and its tricopter mixer (``AP_MotorsTri``) into thrust fractions of the
rotors' most thrust ``T_max = b omega_max^2`` (through the thrust linearisation, which the bridge's
ESC model inverts exactly) and the tail's pivot angle. Linearised at hover, for a mixer input
``u`` of each axis:

1. roll: ``tau_x = l2 T_max u`` (the front rotors at ``-/+ u / 2``);
2. pitch: ``tau_y = (l3 + l1 / 2) T_max u`` (front ``+u / 2`` each, tail ``-u / 2``);
3. yaw: pivot ``alpha = asin(u sin(alpha_max))``, ``tau_z = l1 f3 sin(alpha) ~ l1 f3 sin(alpha_max) u``
   (``f3`` the tail's hover thrust, ``alpha_max`` = ``MOT_YAW_SV_ANGLE``);
4. the axis ``G(s) = k / (J s (tau s + 1))`` rad/s per unit input, ``tau`` the motor time constant
   (roll, pitch) or the servo's (yaw);
5. the loop ``L(s) = C(s) G(s) H(s) e^{-s T_d}``: ``H`` the gyro's second-order Butterworth at
   ``INS_GYRO_FILTER``, ``T_d = 1.5 / loop rate`` (a sample and the hold), and
   ``C(s) = E(s) (P + I / s + D s / (1 + s / w_D))``, ``E`` the error filter ``FLTE`` (first order;
   none when 0), ``w_D`` the derivative filter ``FLTD``.

The design keeps ArduPilot's filters and its ratios ``I = P`` (roll, pitch) and ``I = P / 10``
(yaw), and for each axis picks the ``D / P`` (of :data:`D_OVER_P_S`) and the largest ``P`` with
phase margin >= 45° and gain margin >= 6 dB (:data:`PHASE_MARGIN_DEG`, :data:`GAIN_MARGIN_DB`),
crossover at most a twentieth of the loop rate: the highest crossover that keeps both margins.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .._lazy import lazy_import
from ..control.margins import LoopMargins
from ..dynamics.plant import Mount
from ..dynamics.trim import trim
from ..params import VehicleParams

control = lazy_import("control")

__all__ = [
    "ARDUPILOT_DEFAULTS",
    "D_OVER_P_S",
    "GAIN_MARGIN_DB",
    "PHASE_MARGIN_DEG",
    "AxisDesign",
    "axis_plant_gain",
    "default_margins",
    "describe",
    "design_rate_gains",
    "loop_response",
    "loop_transfer",
    "rate_gain_params",
]

PHASE_MARGIN_DEG = 45.0
GAIN_MARGIN_DB = 6.0
D_OVER_P_S = (0.0, 0.005, 0.01, 0.015, 0.02, 0.03, 0.04, 0.05)
AXES = ("RLL", "PIT", "YAW")
ARDUPILOT_DEFAULTS: dict[str, float] = {
    "ATC_RAT_RLL_P": 0.135,
    "ATC_RAT_RLL_I": 0.135,
    "ATC_RAT_RLL_D": 0.0036,
    "ATC_RAT_RLL_FLTE": 0.0,
    "ATC_RAT_RLL_FLTD": 20.0,
    "ATC_RAT_PIT_P": 0.135,
    "ATC_RAT_PIT_I": 0.135,
    "ATC_RAT_PIT_D": 0.0036,
    "ATC_RAT_PIT_FLTE": 0.0,
    "ATC_RAT_PIT_FLTD": 20.0,
    "ATC_RAT_YAW_P": 0.3,  # copter.parm's (the firmware's own default is 0.18)
    "ATC_RAT_YAW_I": 0.02,
    "ATC_RAT_YAW_D": 0.0,
    "ATC_RAT_YAW_FLTE": 2.5,
    "ATC_RAT_YAW_FLTD": 20.0,
    "INS_GYRO_FILTER": 20.0,
    "SCHED_LOOP_RATE": 400.0,
}
"""ArduCopter's rate-loop gains and filters as the SITL flies them (the firmware's defaults, with
``copter.parm``'s yaw gains)."""
_I_OVER_P = {"RLL": 1.0, "PIT": 1.0, "YAW": 0.1}


@dataclass(frozen=True)
class AxisDesign:
    """One axis: the gains and the loop's margins on the model."""

    axis: str
    gain_per_s: float  # k / J of the plant: (rad/s^2) per unit mixer input
    lag_s: float
    P: float
    I: float
    D: float
    flte_hz: float
    fltd_hz: float
    margins: LoopMargins


def axis_plant_gain(vehicle: VehicleParams, axis: str, yaw_servo_angle_deg: float) -> tuple[float, float]:
    """``(k / J, tau)`` of the axis (module docstring, 1-4): (rad/s²) per unit mixer input, s."""
    g, r = vehicle.geometry, vehicle.rotor
    t_max = r.thrust_coeff_Ns2prad2 * r.speed_max_radps**2
    J = vehicle.J
    if axis == "RLL":
        return g.l2_lateral_m * t_max / J[0, 0], r.time_constant_s
    if axis == "PIT":
        return (g.l3_front_m + 0.5 * g.l1_tail_m) * t_max / J[1, 1], r.time_constant_s
    op = trim(vehicle, Mount.FREE)
    f3 = r.thrust_coeff_Ns2prad2 * op.omega_radps[2] ** 2
    return g.l1_tail_m * f3 * math.sin(math.radians(yaw_servo_angle_deg)) / J[2, 2], vehicle.servo.time_constant_s


def loop_transfer(k, tau, P, I, D, flte_hz, fltd_hz, gyro_hz, loop_hz):
    """The loop of the module docstring (5) as a python-control transfer function, the delay as
    a third-order Padé approximant (for checks; the design evaluates :func:`loop_response`)."""
    s = control.tf("s")
    plant = k / (s * (tau * s + 1.0))
    wg = 2.0 * math.pi * gyro_hz
    gyro = wg**2 / (s**2 + math.sqrt(2.0) * wg * s + wg**2)
    num, den = control.pade(1.5 / loop_hz, 3)
    wd = 2.0 * math.pi * fltd_hz
    pid = P + I / s + D * s / (1.0 + s / wd)
    if flte_hz > 0.0:
        pid = pid * (2.0 * math.pi * flte_hz) / (s + 2.0 * math.pi * flte_hz)
    return pid * plant * gyro * control.tf(num, den)


def loop_response(w_radps: np.ndarray, k, tau, P, I, D, flte_hz, fltd_hz, gyro_hz, loop_hz) -> np.ndarray:
    """``L(j w)`` of the module docstring (5), the delay exact."""
    s = 1j * np.asarray(w_radps, dtype=float)
    wg, wd = 2.0 * math.pi * gyro_hz, 2.0 * math.pi * fltd_hz
    pid = P + I / s + D * s / (1.0 + s / wd)
    if flte_hz > 0.0:
        pid = pid * (2.0 * math.pi * flte_hz) / (s + 2.0 * math.pi * flte_hz)
    return (
        pid * k / (s * (tau * s + 1.0)) * wg**2 / (s**2 + math.sqrt(2.0) * wg * s + wg**2) * np.exp(-s * 1.5 / loop_hz)
    )


_W = np.logspace(-2, 4, 3000)


def _margins(*args) -> LoopMargins:
    """Margins of :func:`loop_response` on a dense grid, crossings interpolated in log frequency
    (the conventions of :func:`~tricopter.control.margins.loop_margins`)."""
    L = loop_response(_W, *args)
    mag = np.log(np.abs(L))
    phase = np.unwrap(np.angle(L))
    lw = np.log(_W)

    def crossings(y):
        i = np.flatnonzero(np.sign(y[:-1]) != np.sign(y[1:]))
        f = y[i] / (y[i] - y[i + 1])
        return i, f

    i, f = crossings(mag)
    if i.size == 0:
        return LoopMargins(math.nan, math.nan, math.inf, math.nan, -math.inf, math.nan)
    ph = phase[i] + f * (phase[i + 1] - phase[i])
    pm = np.degrees((ph + math.pi) % (2 * math.pi))
    pm = np.where(pm > 180.0, pm - 360.0, pm)
    wc = float(np.exp(lw[i[0]] + f[0] * (lw[i[0] + 1] - lw[i[0]])))
    j, g = crossings((phase + math.pi) % (2 * math.pi) - math.pi)  # phase through -180 deg (mod 360)
    gm, wp, lgm, lwp = math.inf, math.nan, -math.inf, math.nan
    for jj, gg in zip(j, g, strict=True):
        if abs(phase[jj] - phase[jj + 1]) > math.pi:  # the wrap, not a crossing
            continue
        m = mag[jj] + gg * (mag[jj + 1] - mag[jj])
        w = float(np.exp(lw[jj] + gg * (lw[jj + 1] - lw[jj])))
        db = -20.0 * m / math.log(10.0)
        if db > 0.0 and db < gm:
            gm, wp = db, w
        elif db <= 0.0 and db > lgm:
            lgm, lwp = db, w
    return LoopMargins(wc, float(pm.min()), gm, wp, lgm, lwp)


def _acceptable(m: LoopMargins, w_max: float) -> bool:
    return (
        math.isfinite(m.crossover_radps)
        and m.phase_margin_deg >= PHASE_MARGIN_DEG
        and m.gain_margin_db >= GAIN_MARGIN_DB
        and m.crossover_radps <= w_max
    )


def design_rate_gains(vehicle: VehicleParams, settings: dict[str, float] | None = None) -> list[AxisDesign]:
    """The designed gains of each axis (module docstring), with ``settings`` (ArduPilot's
    parameters: filters, loop rate, ``MOT_YAW_SV_ANGLE``) over :data:`ARDUPILOT_DEFAULTS`."""
    p = {**ARDUPILOT_DEFAULTS, "MOT_YAW_SV_ANGLE": math.degrees(vehicle.servo.tilt_max_rad), **(settings or {})}
    gyro_hz, loop_hz = p["INS_GYRO_FILTER"], p["SCHED_LOOP_RATE"]
    w_max = 2.0 * math.pi * loop_hz / 20.0
    out = []
    for axis in AXES:
        k, tau = axis_plant_gain(vehicle, axis, p["MOT_YAW_SV_ANGLE"])
        flte, fltd = p[f"ATC_RAT_{axis}_FLTE"], p[f"ATC_RAT_{axis}_FLTD"]
        best = None
        ratios = D_OVER_P_S if axis != "YAW" else (0.0,)
        grid = np.logspace(-3, 1, 41)
        for ratio in ratios:

            def margins(P, ratio=ratio, k=k, tau=tau, i_over_p=_I_OVER_P[axis], flte=flte, fltd=fltd):
                return _margins(k, tau, P, P * i_over_p, P * ratio, flte, fltd, gyro_hz, loop_hz)

            ok = [_acceptable(margins(P), w_max) for P in grid]
            if not any(ok):
                continue
            top = max(i for i, good in enumerate(ok) if good)
            lo, hi = math.log(grid[top]), math.log(grid[min(top + 1, grid.size - 1)])
            for _ in range(30):  # the largest P of the acceptable range, to 1e-4 relative
                mid = 0.5 * (lo + hi)
                lo, hi = (mid, hi) if _acceptable(margins(math.exp(mid)), w_max) else (lo, mid)
            P = math.exp(lo)
            m = margins(P)
            if best is None or m.crossover_radps > best.margins.crossover_radps:
                best = AxisDesign(axis, k, tau, P, P * _I_OVER_P[axis], P * ratio, flte, fltd, m)
        if best is None:
            raise ValueError(
                f"{axis}: no rate gains keep {PHASE_MARGIN_DEG:g} deg and {GAIN_MARGIN_DB:g} dB on this vehicle"
            )
        out.append(best)
    return out


def default_margins(vehicle: VehicleParams, settings: dict[str, float] | None = None) -> list[AxisDesign]:
    """ArduPilot's own gains (:data:`ARDUPILOT_DEFAULTS` with ``settings``) on the vehicle's model."""
    p = {**ARDUPILOT_DEFAULTS, "MOT_YAW_SV_ANGLE": math.degrees(vehicle.servo.tilt_max_rad), **(settings or {})}
    out = []
    for axis in AXES:
        k, tau = axis_plant_gain(vehicle, axis, p["MOT_YAW_SV_ANGLE"])
        g = [p[f"ATC_RAT_{axis}_{n}"] for n in ("P", "I", "D", "FLTE", "FLTD")]
        m = _margins(k, tau, *g, p["INS_GYRO_FILTER"], p["SCHED_LOOP_RATE"])
        out.append(AxisDesign(axis, k, tau, g[0], g[1], g[2], g[3], g[4], m))
    return out


def rate_gain_params(designs: list[AxisDesign]) -> dict[str, float]:
    """The ``ATC_RAT_*`` parameters of a design (rounded as a parameter file writes them)."""
    out: dict[str, float] = {}
    for d in designs:
        out[f"ATC_RAT_{d.axis}_P"] = round(d.P, 4)
        out[f"ATC_RAT_{d.axis}_I"] = round(d.I, 4)
        out[f"ATC_RAT_{d.axis}_D"] = round(d.D, 5)
    return out


def describe(designs: list[AxisDesign]) -> list[str]:
    """One line per axis: gains, crossover and margins."""
    lines = []
    for d in designs:
        m = d.margins
        lines.append(
            f"{d.axis}: P {d.P:.4g}, I {d.I:.4g}, D {d.D:.4g}; crossover {m.crossover_radps / (2 * math.pi):.2f} Hz, "
            f"phase margin {m.phase_margin_deg:.1f} deg, gain margin {m.gain_margin_db:.1f} dB"
        )
    return lines
