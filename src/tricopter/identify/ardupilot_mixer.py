"""ArduCopter's tricopter output stage, from its logged mixer inputs to the PWM it sends.

A DataFlash log keeps the rate controller's outputs at the loop rate (``RATE``: ``ROut``, ``POut``,
``YOut`` and the throttle ``AOut``, with ``LOG_BITMASK`` bit 0) but the PWM itself only at 10 Hz
(``RCOU``). The PWM of every loop is what ArduPilot's ``AP_MotorsTri`` makes of those inputs, with
the battery's lift and voltage scaling of ``MOTB`` (10 Hz, slow) and the log's parameters; the
reader checks the result against every ``RCOU`` record (:func:`pwm_from_mixer_inputs`).

For inputs ``r, p, y, a`` (roll, pitch, yaw in [-1, 1], throttle in [0, 1]), the compensation gain
``g`` and ``alpha_max`` = ``MOT_YAW_SV_ANGLE``:

1. ``r, p, a <- g r, g p, g a``; ``y <- g y sin(alpha_max)``; the tail's pivot
   ``alpha = asin(y)`` clamped to ``+-alpha_max``;
2. roll and pitch to thrusts: right ``-r / 2 + p / 2``, left ``r / 2 + p / 2``, rear ``-p / 2``;
3. the throttle that leaves the most room (``throttle_avg_max`` from ``MOTB.ThrAvMx``), the roll and
   pitch scaled down when they do not fit, the rear thrust divided by ``cos(alpha)``, each thrust
   clamped to [0, 1];
4. each thrust ``f`` to an actuator ``spin_min + (spin_max - spin_min) c``, ``c`` the inverse of
   the thrust curve ``(1 - e) c + e c^2 = lift_max f`` times ``1 / battery ratio``, clamped;
5. PWM ``MOT_PWM_MIN + (MOT_PWM_MAX - MOT_PWM_MIN) actuator`` (whole microseconds, truncated), the
   servo ``trim + alpha / alpha_max (max - trim)`` (or ``trim - min`` below the trim; reversed when
   ``SERVOn_REVERSED``), with ``alpha`` and ``alpha_max`` in whole centidegrees and the offset
   from the trim truncated towards the trim, as ArduPilot quantises it.

The gain is ArduPilot's ``1 / lift_max`` times its air-density compensation
``1 / (rho / rho_0)``, which it computes from its barometer and does not log: it is found at every
``RCOU`` record as the gain whose PWM is the logged one (:func:`compensation_gain_from_outputs`,
a bisection on the motors' mean), and is slow (the battery, the altitude), so it is interpolated
between them.
"""

from __future__ import annotations

import numpy as np

__all__ = ["compensation_gain_from_outputs", "pwm_from_mixer_inputs"]


def _thrust_to_actuator(
    f: np.ndarray, expo: float, lift_max: np.ndarray, battery: np.ndarray, spin_min: float, spin_max: float
):
    f = np.clip(f, 0.0, 1.0)
    scale = np.where(battery > 0.0, 1.0 / np.where(battery > 0.0, battery, 1.0), 1.0)
    if expo == 0.0:
        c = lift_max * f * scale
    else:
        c = (
            ((expo - 1.0) + np.sqrt(np.maximum((1.0 - expo) ** 2 + 4.0 * expo * lift_max * f, 0.0)))
            / (2.0 * expo)
            * scale
        )
    return spin_min + (spin_max - spin_min) * np.clip(c, 0.0, 1.0)


def pwm_from_mixer_inputs(
    roll: np.ndarray,
    pitch: np.ndarray,
    yaw: np.ndarray,
    throttle: np.ndarray,
    throttle_avg_max: np.ndarray,
    gain: np.ndarray,
    lift_max: np.ndarray,
    battery_ratio: np.ndarray,
    params: dict[str, float],
    servo_channel: int,
    whole_us: bool = True,
) -> tuple[np.ndarray, np.ndarray]:
    """PWM (µs) of the motors ``(n, 3)`` (right, left, rear: ``MOT_1``, ``MOT_2``, ``MOT_4``) and
    of the tail servo ``(n,)`` (module docstring, 1-5); ``whole_us=False`` leaves out the
    truncation to whole microseconds."""
    alpha_max = np.radians(np.clip(params["MOT_YAW_SV_ANGLE"], 5.0, 80.0))
    g = gain
    r, p, a = roll * g, pitch * g, throttle * g
    y = yaw * g * np.sin(alpha_max)
    pivot = np.clip(np.arcsin(np.clip(y, -1.0, 1.0)), -alpha_max, alpha_max)
    pivot_thrust_max = np.cos(pivot)
    a = np.clip(a, 0.0, 1.0)
    avg_max = np.clip(throttle_avg_max * g, a, 1.0)
    right, left, rear = -0.5 * r + 0.5 * p, 0.5 * r + 0.5 * p, -0.5 * p
    low = np.minimum(np.minimum(right, left), rear)
    high = np.maximum(right, left)
    rear_first = (1.0 - high) > (pivot_thrust_max - rear)
    thrust_max = np.where(rear_first, pivot_thrust_max, 1.0)
    high = np.where(rear_first, rear, high)
    best = np.minimum(0.5 * thrust_max - 0.5 * (low + high), avg_max)
    scale = np.where(low == 0.0, 1.0, np.clip(-best / np.where(low == 0.0, -1.0, low), 0.0, 1.0))
    adj = a - best
    adj = np.where(scale < 1.0, 0.0, np.clip(adj, -(best + low), thrust_max - (best + high)))
    base = best + adj
    thrusts = np.stack([base + scale * right, base + scale * left, (base + scale * rear) / np.cos(pivot)], axis=1)
    thrusts = np.clip(thrusts, 0.0, 1.0)
    actuator = _thrust_to_actuator(
        thrusts,
        params["MOT_THST_EXPO"],
        lift_max[:, None],
        battery_ratio[:, None],
        params["MOT_SPIN_MIN"],
        params["MOT_SPIN_MAX"],
    )
    lo, hi = params["MOT_PWM_MIN"], params["MOT_PWM_MAX"]
    motors = lo + (hi - lo) * actuator
    s = servo_channel
    trim, s_min, s_max = params[f"SERVO{s}_TRIM"], params[f"SERVO{s}_MIN"], params[f"SERVO{s}_MAX"]
    high_cd = np.trunc(np.round(np.clip(params["MOT_YAW_SV_ANGLE"], 5.0, 80.0) * 100.0, 6))  # SRV_Channel high_out
    x_cd = np.round(np.degrees(pivot) * 100.0, 6)  # 30 deg through radians is 2999.9999999999995 cdeg
    if whole_us:
        x_cd = np.trunc(x_cd)  # AP_Motors::rc_write_angle takes whole centidegrees
    if params.get(f"SERVO{s}_REVERSED", 0.0):
        x_cd = -x_cd
    offset = np.abs(x_cd) / high_cd * np.where(x_cd > 0.0, s_max - trim, trim - s_min)
    if whole_us:  # SRV_Channel::pwm_from_angle: the offset from the trim in whole µs, towards the trim
        return np.floor(motors), trim + np.sign(x_cd) * np.floor(offset)
    return motors, trim + np.sign(x_cd) * offset


def compensation_gain_from_outputs(
    inputs: tuple[np.ndarray, ...],
    throttle_avg_max: np.ndarray,
    lift_max: np.ndarray,
    battery_ratio: np.ndarray,
    params: dict[str, float],
    servo_channel: int,
    motors_us: np.ndarray,
) -> np.ndarray:
    """The compensation gain at each logged output (module docstring): the gain in [0.5, 2]
    whose motors' mean PWM is the logged ``motors_us`` mean (``(n, 3)``), by bisection."""
    lo = np.full(motors_us.shape[0], 0.5)
    hi = np.full(motors_us.shape[0], 2.0)
    target = motors_us.mean(axis=1)
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        m, _ = pwm_from_mixer_inputs(
            *inputs, throttle_avg_max, mid, lift_max, battery_ratio, params, servo_channel, False
        )
        above = m.mean(axis=1) > target + 0.5  # a logged PWM is truncated: half a µs below on average
        hi = np.where(above, mid, hi)
        lo = np.where(above, lo, mid)
    return 0.5 * (lo + hi)
