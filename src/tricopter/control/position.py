"""Position control on top of any attitude/altitude kind: the outer loop that makes set points.

Once per control period, from the estimate (what the controller sees: ``p_W``, ``v_W``, yaw) and
the trajectory (:mod:`tricopter.references.trajectory`: ``p_d, v_d, a_d, j_d``, yaw):

1. the desired acceleration ``a = a_d + K_v (v_d + c - v) + K_i integral(e_p)`` horizontally,
   with the position correction ``c = (K_p / K_v) e_p`` limited in length to
   ``max_correction_speed_mps`` (``e = desired - estimate``): the PID law ``a_d + K_p e_p + K_v e_v
   + K_i integral(e_p)`` while the error is small, and a bounded approach speed when it is large
   (a start metres away, as on GNSS, would otherwise saturate the tilt and overshoot in a limit
   cycle), the feedback's part of it limited to ``max_feedback_accel_mps2``; the integral
   clamped to ``integral_max_mps2`` and frozen while any of these limits or the tilt's acts;
   ``a_d`` vertically (the inner kind holds the altitude itself);
2. the desired specific force ``f = a - g_W`` (``g_W = [0, 0, -g]``), its horizontal part limited
   to the tilt limit ``max_tilt_deg``;
3. the attitude whose rotor force points along ``f`` at the vehicle's estimated heading (Z-Y-X):
   pitch ``atan2(b_x, b_z)`` and roll ``asin(-b_y)`` of ``b = R_z(-yaw) f / |f|``, **plus the lean the
   tail's side force needs**: with the tail tilted by ``alpha`` its thrust has a side component, so
   the rotors' net force in the body is ``[0, s, 1]`` (``s = w3^2 sin alpha / (w1^2 + w2^2 + w3^2
   cos alpha)`` from the last command, the allocation's own model), and the roll must be larger by
   ``atan(s)`` (about 2.65 deg at the jin2017 hover) for that force to point along ``f``: ``s`` is
   the trim's part low-passed over ``lean_tau_s`` from the first command (the tilt command moves with every yaw
   correction) plus a turn's part fed forward, ``-J_zz yaw'' / (l1 m |f|)`` of the nominal model
   (the side force a yaw acceleration of the trajectory needs from a tail at ``x = -l1``), with the
   trajectory's yaw followed at its own rate, and a heading the vehicle is away from (at the start,
   or behind) caught up at most ``max_yaw_rate_degps`` faster; the lean's rate is fed forward
   with the roll's (``k j / (1 + s^2)``, ``j`` the yaw's jerk from the same three yaw rates);
4. **the drag fed forward**: the nominal model's body drag against the air the trajectory moves
   through, per body axis as the model has it (at the estimated heading, the tilt neglected):
   ``a_drag,i = (lin_i + quad_i |u_i|) u_i / m`` with ``u = R_z(-yaw) (v_d - w_hat)``,
   added to ``a_d``; the wind ``w_hat`` is what the integral holds, explained as wind: each period
   a fraction ``beta = T / wind_tau_s`` of the integral's acceleration ``I`` moves into the wind,
   ``w_hat += beta J^-1 I`` with ``J = d a_drag / d w_hat = -R_z diag(c_i) R_z^T``, ``c_i =
   (lin_i + 2 quad_i max(|u_i|, 0.5 m/s)) / m``, and ``I -= beta I``, so that the command is
   unchanged then and the drag's variation along a path through the wind (a circle's, at its own
   frequency, which a loop of a few rad/s cannot reject) is fed forward instead of followed
   (``drag_feedforward``);
5. the set points of the inner kind: ``eta_d = [roll, pitch, yaw, z_d]``, their rates (the roll
   and pitch rates from the feedforward part, the trajectory's acceleration half a period ahead
   and behind: the jerk fed forward), ``eta_ddot_d`` the second difference of the same three roll
   and pitch angles (for the kinds that feed it forward: pid, lqg, adaptive_st), ``a_d,z``.

The inner kind (adaptive_st, hinf, pid, lqg, cascaded_pid) sees nothing different from a fixed
set point: ``[trajectory]`` in a scenario adds this loop in front of it.

A mission's landing is detected here, from the estimate alone: once its descent has begun, an
estimated height within :data:`LANDED_HEIGHT_M` of the landing point's and an estimated vertical
speed below :data:`LANDED_SPEED_MPS` for :data:`LANDED_HOLD_S` mean the vehicle is down
(``landed``); from then on the loop (:mod:`tricopter.sim.loop`) holds the motors at idle and the
tail level, as an autopilot disarms after its land detector fires.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba as nb
import numpy as np

from ..params import new_record
from ..references.trajectory import TRAJ_SIZE, trajectory_into
from ..rotation import wrap_angle_core

__all__ = [
    "LANDED_HEIGHT_M",
    "LANDED_HOLD_S",
    "LANDED_SPEED_MPS",
    "POSITION_CONTROL",
    "POSITION_LOG_NAMES",
    "POSITION_LOG_SIZE",
    "POSITION_STATE",
    "PositionGains",
    "position_control_into",
    "position_log_into",
    "position_params",
    "reset_position_into",
]

POSITION_CONTROL = np.dtype(
    [
        ("active", "i8"),
        ("k_p", "f8", (2,)),  # 1/s^2, x and y
        ("k_v", "f8", (2,)),  # 1/s
        ("k_i", "f8", (2,)),  # 1/s^3
        ("integral_max_mps2", "f8"),
        ("max_correction_mps", "f8"),
        ("max_feedback_mps2", "f8"),
        ("tan_max_tilt", "f8"),
        ("gravity_mps2", "f8"),
        ("side_force", "i8"),  # whether to lean for the tail's side force (the nominal model has one)
        ("lean_a", "f8"),  # the lean's low-pass factor per period (the tilt command chatters with yaw)
        ("yaw_lean_m", "f8"),  # J_zz / (l1 m) of the nominal model: a yaw acceleration's side force
        ("max_yaw_rate_radps", "f8"),  # catching up beyond the trajectory's own yaw rate
        ("period_s", "f8"),
        ("drag_ff", "i8"),  # feed the nominal model's drag forward, the wind from the integral
        ("drag_lin_m", "f8", (2,)),  # lin / m of the nominal model along body x and y, 1/s
        ("drag_quad_m", "f8", (2,)),  # quad / m, 1/m
        ("wind_beta", "f8"),  # the integral's fraction explained as wind per period
        ("max_wind_mps", "f8"),
    ],
    align=True,
)
POSITION_STATE = np.dtype(
    [
        ("integral_m_s", "f8", (2,)),
        ("traj", "f8", (TRAJ_SIZE,)),  # the trajectory now (logged)
        ("a_cmd_mps2", "f8", (2,)),
        ("lean_rad", "f8"),
        ("lean_trim", "f8"),  # the side force's ratio s of the trim (low-passed, the turns' part removed)
        ("lean_ff", "f8"),  # the turns' part of s fed forward with the last command
        ("lean_primed", "i8"),
        ("yaw_rad", "f8"),  # the last yaw set point, unwrapped (the inner kinds do not wrap)
        ("started", "i8"),
        ("landed", "i8"),  # a mission's landing detected: the motors idle
        ("land_timer_s", "f8"),  # how long the landing conditions have held
        ("wind_W_mps", "f8", (2,)),  # the wind the integral has been explained as
        ("drag_ff_mps2", "f8", (2,)),  # the drag's acceleration fed forward
        ("scratch", "f8", (TRAJ_SIZE,)),
    ],
    align=True,
)
POSITION_LOG_NAMES: tuple[str, ...] = (
    *(f"traj_p_W_{a}_m" for a in "xyz"),
    *(f"traj_v_W_{a}_mps" for a in "xyz"),
    *(f"traj_a_W_{a}_mps2" for a in "xyz"),
    "traj_yaw_rad",
    "pos_ctrl_a_x_mps2",
    "pos_ctrl_a_y_mps2",
    "pos_ctrl_lean_rad",
    "pos_ctrl_landed",
    "pos_ctrl_wind_W_x_mps",
    "pos_ctrl_wind_W_y_mps",
    "pos_ctrl_drag_ff_x_mps2",
    "pos_ctrl_drag_ff_y_mps2",
)
"""Logged columns of a run with a trajectory: the trajectory, the commanded horizontal
acceleration, the tail's lean, the wind the integral is explained as and the drag fed forward."""
POSITION_LOG_SIZE = len(POSITION_LOG_NAMES)
_TAN_MAX_LEAN = math.tan(math.radians(10.0))
LANDED_HEIGHT_M = 0.1
LANDED_SPEED_MPS = 0.05
LANDED_HOLD_S = 0.25
DRAG_MIN_AIRSPEED_MPS = 0.5
"""The airspeed along an axis below which the wind's update uses this one's slope (quadratic drag
has none at 0)."""


@dataclass(frozen=True)
class PositionGains:
    """Gains of the position loop (per horizontal axis, the same for x and y).

    Defaults: a closed loop of natural frequency ``bandwidth_hz`` with damping 0.9 and an
    integrator ``integral_ratio`` (a tenth) as fast (``k_p = w^2``, ``k_v = 1.8 w``, ``k_i =
    integral_ratio w^3``).
    """

    bandwidth_hz: float = 0.8
    k_p: float | None = None
    k_v: float | None = None
    k_i: float | None = None
    integral_ratio: float = 0.1
    integral_max_mps2: float = 2.0
    max_correction_speed_mps: float = 2.0
    max_feedback_accel_mps2: float = 3.0
    max_tilt_deg: float = 30.0
    lean_for_side_force: bool = True
    lean_tau_s: float = 1.0
    max_yaw_rate_degps: float = 90.0
    drag_feedforward: bool = True
    wind_tau_s: float = 2.0
    max_wind_mps: float = 15.0

    def resolved(self) -> tuple[float, float, float]:
        w = 2.0 * math.pi * self.bandwidth_hz
        k_p = self.k_p if self.k_p is not None else w * w
        k_v = self.k_v if self.k_v is not None else 1.8 * w
        k_i = self.k_i if self.k_i is not None else self.integral_ratio * w**3
        return k_p, k_v, k_i


def position_params(gains: PositionGains, model, rate_hz: float) -> np.record:
    """The :data:`POSITION_CONTROL` record (active) of ``gains`` for the controller's NOMINAL
    ``model`` (a :class:`~tricopter.params.VehicleParams`: its gravity, whether it has the tail's
    side force, and ``J_zz / (l1 m)`` for the yaw turns' lean)."""
    gravity_mps2 = model.gravity_mps2
    side_force = model.effects.tail_side_force
    pc = new_record(POSITION_CONTROL)
    pc.active = 1
    k_p, k_v, k_i = gains.resolved()
    pc.k_p[:], pc.k_v[:], pc.k_i[:] = k_p, k_v, k_i
    pc.integral_max_mps2 = gains.integral_max_mps2
    pc.max_correction_mps = gains.max_correction_speed_mps
    pc.max_feedback_mps2 = gains.max_feedback_accel_mps2
    pc.tan_max_tilt = math.tan(math.radians(gains.max_tilt_deg))
    pc.gravity_mps2 = gravity_mps2
    pc.side_force = int(side_force and gains.lean_for_side_force)
    pc.yaw_lean_m = model.J[2, 2] / (model.geometry.l1_tail_m * model.mass_kg)
    pc.lean_a = math.exp(-1.0 / (rate_hz * gains.lean_tau_s)) if gains.lean_tau_s > 0.0 else 0.0
    pc.max_yaw_rate_radps = math.radians(gains.max_yaw_rate_degps)
    pc.period_s = 1.0 / rate_hz
    lin, quad = model.drag.linear_Nspm, model.drag.quadratic_Ns2pm2
    for i in range(2):
        pc.drag_lin_m[i] = lin[i] / model.mass_kg
        pc.drag_quad_m[i] = quad[i] / model.mass_kg
    # the wind's update divides by each horizontal axis's drag slope: only with drag on both
    pc.drag_ff = int(gains.drag_feedforward and all(lin[i] > 0.0 or quad[i] > 0.0 for i in range(2)))
    pc.wind_beta = min(pc.period_s / gains.wind_tau_s, 1.0) if gains.wind_tau_s > 0.0 else 0.0
    pc.max_wind_mps = gains.max_wind_mps
    return pc


@nb.njit(cache=True)
def reset_position_into(ps):
    """Zero the integrators."""
    for i in range(2):
        ps.integral_m_s[i] = 0.0
        ps.a_cmd_mps2[i] = 0.0
    ps.lean_rad = 0.0
    ps.lean_trim = 0.0
    ps.lean_ff = 0.0
    ps.lean_primed = 0
    ps.started = 0
    ps.landed = 0
    ps.land_timer_s = 0.0
    for i in range(2):
        ps.wind_W_mps[i] = 0.0
        ps.drag_ff_mps2[i] = 0.0


@nb.njit(cache=True, inline="always")
def _angles(ax, ay, az_specific, yaw):
    """Roll and pitch (Z-Y-X, with ``yaw``) of a body whose z axis points along the specific
    force ``(ax, ay, az_specific)``."""
    c, s = math.cos(yaw), math.sin(yaw)
    bx, by, bz = c * ax + s * ay, -s * ax + c * ay, az_specific
    n = math.sqrt(bx * bx + by * by + bz * bz)
    bx, by, bz = bx / n, by / n, bz / n
    return math.atan2(-by, math.sqrt(bx * bx + bz * bz)), math.atan2(bx, bz)


@nb.njit(cache=True, inline="always")
def _limit(ax, ay, az_specific, tan_max):
    """The horizontal part scaled so that the tilt stays within its limit; and whether it was."""
    h = math.sqrt(ax * ax + ay * ay)
    h_max = tan_max * max(az_specific, 0.0)
    if h > h_max:
        f = h_max / h if h > 0.0 else 0.0
        return ax * f, ay * f, True
    return ax, ay, False


@nb.njit(cache=True, inline="always")
def _drag_accel(pc, u0, u1, yaw):
    """The acceleration the nominal model's drag takes from a body moving at ``u`` (world x, y)
    through the air at heading ``yaw``, reversed (what must be added to move so), in the world."""
    c, s = math.cos(yaw), math.sin(yaw)
    bx, by = c * u0 + s * u1, -s * u0 + c * u1
    fx = (pc.drag_lin_m[0] + pc.drag_quad_m[0] * abs(bx)) * bx
    fy = (pc.drag_lin_m[1] + pc.drag_quad_m[1] * abs(by)) * by
    return c * fx - s * fy, s * fx + c * fy


@nb.njit(cache=True)
def _explain_integral_as_wind(pc, ps, u0, u1, yaw):
    """Move the fraction ``wind_beta`` of the integral's acceleration into the wind estimate
    (``w_hat += beta J^-1 I``, ``I -= beta I``; see the module docstring)."""
    i0 = pc.k_i[0] * ps.integral_m_s[0] * pc.wind_beta
    i1 = pc.k_i[1] * ps.integral_m_s[1] * pc.wind_beta
    c, s = math.cos(yaw), math.sin(yaw)
    bx, by = c * u0 + s * u1, -s * u0 + c * u1
    ix, iy = c * i0 + s * i1, -s * i0 + c * i1  # the integral's acceleration in the body's axes
    dx = -ix / (pc.drag_lin_m[0] + 2.0 * pc.drag_quad_m[0] * max(abs(bx), DRAG_MIN_AIRSPEED_MPS))
    dy = -iy / (pc.drag_lin_m[1] + 2.0 * pc.drag_quad_m[1] * max(abs(by), DRAG_MIN_AIRSPEED_MPS))
    w0 = ps.wind_W_mps[0] + c * dx - s * dy
    w1 = ps.wind_W_mps[1] + s * dx + c * dy
    if math.sqrt(w0 * w0 + w1 * w1) > pc.max_wind_mps:  # bounded: the integral keeps what is left
        return
    ps.wind_W_mps[0], ps.wind_W_mps[1] = w0, w1
    for i in range(2):
        ps.integral_m_s[i] *= 1.0 - pc.wind_beta


@nb.njit(cache=True)
def position_control_into(pc, ps, tr, t, y, u_last, ref):
    """The inner kind's set points ``ref`` (the layout of :mod:`tricopter.references.setpoint`) from
    the trajectory ``tr`` at ``t``, the estimate ``y`` (measurement layout) and the last command
    ``u_last`` (for the tail's side force); advances the integrators by one period."""
    traj = ps.traj
    trajectory_into(t, tr, traj)
    g = pc.gravity_mps2
    if t >= tr.land_from_s and not ps.landed:
        down = y[8] < tr.land_z_m + LANDED_HEIGHT_M and abs(y[11]) < LANDED_SPEED_MPS
        ps.land_timer_s = ps.land_timer_s + pc.period_s if down else 0.0
        ps.landed = ps.land_timer_s >= LANDED_HOLD_S - 1e-9
    # the yaw set point: from the estimate's heading at the start, then towards the trajectory's
    # the short way (along a path, atan2 jumps at +-pi) at most max_yaw_rate (a heading that
    # appears only once the path moves must not be a step)
    last = ps.yaw_rad if ps.started else y[2]
    step = wrap_angle_core(traj[12] - last)
    # the trajectory's own rate is followed; catching up beyond it is limited
    max_step = (abs(traj[13]) + pc.max_yaw_rate_radps) * pc.period_s
    if abs(step) > max_step:  # catching up: the inner loop's own yaw feedback, no rate fed forward
        step = max_step if step > 0.0 else -max_step
    yaw_rate = traj[13]
    yaw_d = last + step
    # the tail's lean: the rotors' net force in the body is [0, s, 1]. Its trim part (what the
    # last command held beyond the turn's feed-forward it was given) low-passed from the first
    # command on (before it, no command has been given: no lean), and bounded
    if pc.side_force and ps.started:
        w1, w2, w3, tilt = u_last[0], u_last[1], u_last[2], u_last[3]
        axial = w1 * w1 + w2 * w2 + w3 * w3 * math.cos(tilt)
        if axial > 0.0:
            now = w3 * w3 * math.sin(tilt) / axial - ps.lean_ff
            now = min(max(now, -_TAN_MAX_LEAN), _TAN_MAX_LEAN)  # a yaw transient's tilt is no trim
            if ps.lean_primed:
                ps.lean_trim = pc.lean_a * ps.lean_trim + (1.0 - pc.lean_a) * now
            else:  # the filter starts at its first input
                ps.lean_trim, ps.lean_primed = now, 1
    ps.yaw_rad, ps.started = yaw_d, 1
    # the drag of the air the trajectory moves through, fed forward with the trajectory's acceleration
    ff0, ff1 = 0.0, 0.0
    if pc.drag_ff:
        ff0, ff1 = _drag_accel(pc, traj[3] - ps.wind_W_mps[0], traj[4] - ps.wind_W_mps[1], y[2])
    ps.drag_ff_mps2[0], ps.drag_ff_mps2[1] = ff0, ff1
    ad0, ad1 = traj[6] + ff0, traj[7] + ff1
    # the desired horizontal acceleration
    # the position correction as a velocity (K_p / K_v e_p), its length limited
    c0 = pc.k_p[0] / pc.k_v[0] * (traj[0] - y[6]) if pc.k_v[0] > 0.0 else 0.0
    c1 = pc.k_p[1] / pc.k_v[1] * (traj[1] - y[7]) if pc.k_v[1] > 0.0 else 0.0
    c = math.sqrt(c0 * c0 + c1 * c1)
    limited = c > pc.max_correction_mps
    if limited:
        c0, c1 = c0 * pc.max_correction_mps / c, c1 * pc.max_correction_mps / c
    if pc.k_v[0] > 0.0:
        a0 = ad0 + pc.k_v[0] * (traj[3] + c0 - y[9])
    else:
        a0 = ad0 + pc.k_p[0] * (traj[0] - y[6])
    if pc.k_v[1] > 0.0:
        a1 = ad1 + pc.k_v[1] * (traj[4] + c1 - y[10])
    else:
        a1 = ad1 + pc.k_p[1] * (traj[1] - y[7])
    a0 += pc.k_i[0] * ps.integral_m_s[0]
    a1 += pc.k_i[1] * ps.integral_m_s[1]
    # the feedback's part limited in length (the trajectory's own acceleration is not)
    f0, f1 = a0 - ad0, a1 - ad1
    f = math.sqrt(f0 * f0 + f1 * f1)
    if f > pc.max_feedback_mps2:
        limited = True
        a0 = ad0 + f0 * pc.max_feedback_mps2 / f
        a1 = ad1 + f1 * pc.max_feedback_mps2 / f
    az = g + traj[8]
    ax, ay, saturated = _limit(a0, a1, az, pc.tan_max_tilt)
    if not (saturated or limited):  # conditional integration: no windup while a limit acts
        for i in range(2):
            e_p = traj[i] - y[6 + i]
            ps.integral_m_s[i] += e_p * pc.period_s
            lim = pc.integral_max_mps2 / pc.k_i[i] if pc.k_i[i] > 0.0 else 0.0
            ps.integral_m_s[i] = min(max(ps.integral_m_s[i], -lim), lim)
        if pc.drag_ff and pc.wind_beta > 0.0:
            _explain_integral_as_wind(pc, ps, traj[3] - ps.wind_W_mps[0], traj[4] - ps.wind_W_mps[1], y[2])
    ps.a_cmd_mps2[0], ps.a_cmd_mps2[1] = ax, ay
    # roll and pitch for the heading the vehicle has (its estimate), not the one it is turning to:
    # the tilt must point the force the right way now
    yaw_now = y[2]
    roll, pitch = _angles(ax, ay, az, yaw_now)
    # roll and pitch rates and accelerations from the feedforward alone, half a period either side
    # and now (at the same heading: one that jumps as a path starts to move must not show as a
    # roll rate)
    h = 0.5 * pc.period_s
    s = ps.scratch
    trajectory_into(t + h, tr, s)
    fx, fy, _ = _limit(s[6], s[7], g + s[8], pc.tan_max_tilt)
    r1, p1 = _angles(fx, fy, g + s[8], yaw_now)
    yaw_rate_ahead = s[13]
    trajectory_into(t - h, tr, s)
    fx, fy, _ = _limit(s[6], s[7], g + s[8], pc.tan_max_tilt)
    r0, p0 = _angles(fx, fy, g + s[8], yaw_now)
    yaw_rate_behind = s[13]
    # a turn's yaw acceleration needs the tail's side force F_y = -J_zz yaw'' / l1 (the tail sits at
    # x = -l1): fed forward as its ratio to the rotors' force m |f|, leaned for with the trim's;
    # the lean's rate fed forward too, from the yaw's jerk (the second difference of the same three
    # yaw rates), so the roll follows it without lag; not its acceleration: a smoothstep turn's
    # jerk jumps where it starts and ends, and the lean's rate with it
    lean, lean_rate = 0.0, 0.0
    if pc.side_force:
        f_norm = math.sqrt(ax * ax + ay * ay + az * az)
        k = -pc.yaw_lean_m / f_norm if f_norm > 0.0 else 0.0
        ps.lean_ff = k * (yaw_rate_ahead - yaw_rate_behind) / pc.period_s
        x = ps.lean_trim + ps.lean_ff
        lean = math.atan(x)
        yaw_jerk = (yaw_rate_ahead - 2.0 * traj[13] + yaw_rate_behind) / (h * h)
        lean_rate = k * yaw_jerk / (1.0 + x * x)  # d atan(x) / dt with the trim held
    ps.lean_rad = lean
    fx, fy, _ = _limit(traj[6], traj[7], az, pc.tan_max_tilt)
    rm, pm = _angles(fx, fy, az, yaw_now)
    ref[0], ref[1], ref[2], ref[3] = roll + lean, pitch, yaw_d, traj[2]
    ref[4], ref[5], ref[6], ref[7] = (r1 - r0) / pc.period_s + lean_rate, (p1 - p0) / pc.period_s, yaw_rate, traj[5]
    ref[8], ref[9] = (r1 - 2.0 * rm + r0) / (h * h), (p1 - 2.0 * pm + p0) / (h * h)
    ref[10], ref[11] = 0.0, traj[8]


@nb.njit(cache=True, inline="always")
def position_log_into(ps, out):
    """The :data:`POSITION_LOG_NAMES` columns."""
    for i in range(9):
        out[i] = ps.traj[i]
    out[9] = ps.traj[12]
    out[10], out[11] = ps.a_cmd_mps2[0], ps.a_cmd_mps2[1]
    out[12] = ps.lean_rad
    out[13] = ps.landed
    out[14], out[15] = ps.wind_W_mps[0], ps.wind_W_mps[1]
    out[16], out[17] = ps.drag_ff_mps2[0], ps.drag_ff_mps2[1]
