"""An ArduPilot DataFlash log (``.BIN``, read with pymavlink's DFReader) as a :class:`FlightLog`.

What is read (ArduPilot's frames converted once, :mod:`tricopter.rotation`):

- ``IMU`` (instance 0): ``GyrX..Z`` (rad/s) and ``AccX..Z`` (m/s²), body FRD to FLU, through the
  ``INS_GYRO_FILTER`` and ``INS_ACCEL_FILTER`` low-passes; its times are the log's time grid.
  A log where SystemID (mode 25) ran is read from SystemID's own ``SIDD`` instead, which ArduCopter
  writes while SystemID runs, every loop when ``LOG_BITMASK`` has bits 0 and 1 (ATTITUDE_FAST and
  ATTITUDE_MED; every fourth loop with MED alone, ArduCopter's default): ``Gx..z`` (deg/s) and
  ``Ax..z`` (m/s²), the primary IMU's delta angle and delta velocity over the loop divided by its
  length, before any low-pass: the replay's IMU model with the rates' mean over each loop
  (``imu_delta_angles``; read as the rate at the loop's end instead, the motor and servo lags
  came out 1.2-1.8 % long on SITL flights). ``IMU`` has been through low-passes run at the
  sensor's rate (``GHz``, 1 kHz), which the model follows only at the loop rate: on the SITL
  flight the committed test log was cut from, the held-out roll-rate VAF is 99.9 % from ``SIDD``
  and 95 % from ``IMU``. Only the SystemID stretches are fitted then; ``imu="IMU"`` reads ``IMU``
  (it must be at the loop rate: ``LOG_BITMASK`` IMU_FAST);
- ``RCOU``: the PWM of every output, held from each record to the next, turned into the plant's
  command by ArduPilot's own output model and the log's parameters (the motors on the
  ``SERVOn_FUNCTION`` 33, 34, 36 channels through ``MOT_PWM_MIN/MAX``, ``MOT_SPIN_MIN/MAX`` and
  ``MOT_THST_EXPO``; the tail servo on function 39 through ``SERVOn_MIN/TRIM/MAX/REVERSED`` and
  ``MOT_YAW_SV_ANGLE``: :func:`~tricopter.sitl.pwm.command_from_pwm_into`, the bridge's model);
- ``ATT`` (roll, pitch, yaw in degrees, NED/FRD) and ``XKF1`` core 0 (``VN, VE, VD``) for the
  segments' restarts, interpolated to the IMU's times;
- ``MODE`` and ``SIDS``: when SystemID (mode 25) ran, on which axis, how hard and over which band;
- ``PARM``: every parameter.

While SystemID runs, ArduCopter logs ``RATE`` and ``ATT`` with ``SIDD``, so a SystemID flight
with ``LOG_BITMASK`` bits 0 and 1 (ATTITUDE_FAST, ATTITUDE_MED) and 17 (MOTBATT, for ``MOTB``)
holds all the reader needs, at the loop rate; ``SIDD`` and ``RATE`` below the loop rate
(``SCHED_LOOP_RATE``) are refused.

The vehicle is airborne from ArduPilot's NOT_LANDED event to its LAND_COMPLETE (or, in a log
without them, while armed), 0.3 m above its lowest height then, with the vertical specific force
above half of gravity.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..params import VehicleParams
from ..rotation import frd_to_flu, ned_to_enu, quat_frd_ned_to_flu_enu, quat_from_euler
from ..sim.sitl_table import SitlConfig
from ..sitl.pwm import command_from_pwm_into, pwm_record
from ..state import INPUT_SIZE
from .ardupilot_mixer import compensation_gain_from_outputs, pwm_from_mixer_inputs
from .errors import LogError
from .flight_log import FlightLog

__all__ = ["DATAFLASH_MAGIC", "IMU_SOURCES", "MODEL_ERROR_REL", "SYSTEMID_MODE", "is_dataflash", "read_dataflash"]

DATAFLASH_MAGIC = b"\xa3\x95"
"""The first two bytes of every DataFlash message."""
SYSTEMID_MODE = 25
_MOTOR_FUNCTIONS = (33, 34, 36)
_TILT_FUNCTION = 39
_NEEDED = ("IMU", "RCOU", "XKF1", "PARM")
_HINTS = {
    "IMU": "LOG_BITMASK bit 7, IMU, with bit 18, IMU_FAST, for every loop; or SystemID's SIDD",
    "RCOU": "LOG_BITMASK bit 10, RCOUT",
    "ATT": "or ANG: LOG_BITMASK bit 0 or 1",
    "XKF1": "EKF3",
    "PARM": "a log from boot",
}
_SID_AXES = {
    1: "input roll", 2: "input pitch", 3: "input yaw", 4: "recovery roll", 5: "recovery pitch", 6: "recovery yaw",
    7: "rate roll", 8: "rate pitch", 9: "rate yaw", 10: "mixer roll", 11: "mixer pitch", 12: "mixer yaw",
    13: "mixer thrust",
}  # fmt: skip


def is_dataflash(path: Path) -> bool:
    """Whether ``path`` is a file that starts like a DataFlash log."""
    try:
        with open(path, "rb") as f:
            return f.read(2) == DATAFLASH_MAGIC
    except OSError:
        return False


def _collect(path: Path) -> tuple[dict[str, dict[str, np.ndarray]], dict[str, float]]:
    from pymavlink import DFReader

    fields = {
        "IMU": ("TimeUS", "I", "GyrX", "GyrY", "GyrZ", "AccX", "AccY", "AccZ"),
        "ATT": ("TimeUS", "Roll", "Pitch", "Yaw"),
        "ANG": ("TimeUS", "Roll", "Pitch", "Yaw"),
        "RATE": ("TimeUS", "ROut", "POut", "YOut", "AOut"),
        "MOTB": ("TimeUS", "LiftMax", "BatVolt", "ThrAvMx"),
        "XKF1": ("TimeUS", "C", "VN", "VE", "VD", "PD"),
        "MODE": ("TimeUS", "ModeNum"),
        "SIDS": ("TimeUS", "Ax", "Mag", "FSt", "FSp", "TR"),
        "SIDD": ("TimeUS", "Gx", "Gy", "Gz", "Ax", "Ay", "Az"),
        "EV": ("TimeUS", "Id"),
    }
    rows: dict[str, list] = {k: [] for k in (*fields, "RCOU")}
    rcou_names: list[str] | None = None
    try:
        reader = DFReader.DFReader_binary(str(path), zero_time_base=False)
    except Exception as exc:
        raise LogError(str(path), f"cannot be read as a DataFlash log ({type(exc).__name__}: {exc})") from None
    try:
        while True:
            try:
                m = reader.recv_match(type=[*fields, "RCOU"])
            except Exception as exc:
                raise LogError(str(path), f"is damaged: DFReader stopped with {type(exc).__name__}: {exc}") from None
            if m is None:
                break
            kind = m.get_type()
            if kind == "RCOU":
                if rcou_names is None:
                    rcou_names = [c for c in m.get_fieldnames() if c.startswith("C") and c[1:].isdigit()]
                rows["RCOU"].append([m.TimeUS, *(getattr(m, c) for c in rcou_names)])
            else:
                rows[kind].append([getattr(m, f, math.nan) for f in fields[kind]])
        params = {str(k): float(v) for k, v in reader.params.items()}
    finally:
        reader.close()
    out: dict[str, dict[str, np.ndarray]] = {}
    for kind, data in rows.items():
        names = fields.get(kind) or ("TimeUS", *(rcou_names or ()))
        a = np.array(data, dtype=float).reshape(-1, len(names))
        out[kind] = {n: a[:, i] for i, n in enumerate(names)}
    if rcou_names:
        out["RCOU"]["channels"] = np.array([int(c[1:]) for c in rcou_names])
    return out, params


def _param(params: dict[str, float], name: str, source: str, lo: float, hi: float) -> float:
    if name not in params:
        raise LogError(source, f"lacks the parameter {name} (the log's PARM messages)")
    v = params[name]
    if not (math.isfinite(v) and lo <= v <= hi):
        raise LogError(source, f"has {name} = {v:g}, outside [{lo:g}, {hi:g}]")
    return v


def _channel_of(params: dict[str, float], function: int) -> int | None:
    for name, value in params.items():
        if name.startswith("SERVO") and name.endswith("_FUNCTION") and int(value) == function:
            middle = name[5:-9]
            if middle.isdigit():
                return int(middle)
    return None


def output_model(params: dict[str, float], source: str) -> SitlConfig:
    """The ``[sitl]`` output model of the log's parameters (motor and servo channels, PWM ranges,
    thrust curve); the message names the parameter that is missing or out of range."""
    motors = []
    for f in _MOTOR_FUNCTIONS:
        ch = _channel_of(params, f)
        if ch is None:
            raise LogError(source, f"has no output with SERVOn_FUNCTION = {f} (a tricopter's motors are 33, 34 and 36)")
        motors.append(ch)
    servo = _channel_of(params, _TILT_FUNCTION)
    if servo is None:
        raise LogError(source, f"has no output with SERVOn_FUNCTION = {_TILT_FUNCTION} (the tail's tilt servo)")
    pwm_min = _param(params, "MOT_PWM_MIN", source, 0.0, 2200.0)
    pwm_max = _param(params, "MOT_PWM_MAX", source, 0.0, 2200.0)
    if pwm_min == 0.0 or pwm_max <= pwm_min:
        raise LogError(
            source,
            f"has MOT_PWM_MIN = {pwm_min:g}, MOT_PWM_MAX = {pwm_max:g}: give the ESCs' range "
            "(MOT_PWM_MIN < MOT_PWM_MAX, both set)",
        )
    spin_min = _param(params, "MOT_SPIN_MIN", source, 0.0, 0.5)
    spin_max = _param(params, "MOT_SPIN_MAX", source, 0.6, 1.0)
    s_min = _param(params, f"SERVO{servo}_MIN", source, 500.0, 2200.0)
    s_trim = _param(params, f"SERVO{servo}_TRIM", source, 500.0, 2200.0)
    s_max = _param(params, f"SERVO{servo}_MAX", source, 500.0, 2200.0)
    if not s_min < s_trim < s_max:
        raise LogError(
            source, f"has SERVO{servo}_MIN/TRIM/MAX = {s_min:g}/{s_trim:g}/{s_max:g}: needs MIN < TRIM < MAX"
        )
    return SitlConfig(
        motor_channels=(motors[0], motors[1], motors[2]),
        servo_channel=servo,
        pwm_min_us=pwm_min,
        pwm_max_us=pwm_max,
        thrust_expo=_param(params, "MOT_THST_EXPO", source, -1.0, 1.0),
        spin_min=spin_min,
        spin_max=spin_max,
        servo_min_us=s_min,
        servo_trim_us=s_trim,
        servo_max_us=s_max,
        servo_reversed=bool(_param(params, f"SERVO{servo}_REVERSED", source, 0.0, 1.0)),
    )


def _held(t_from: np.ndarray, values: np.ndarray, t_to: np.ndarray) -> np.ndarray:
    """``values`` of the latest record at or before each ``t_to`` (the first before any)."""
    i = np.clip(np.searchsorted(t_from, t_to, side="right") - 1, 0, t_from.size - 1)
    return values[i]


def _interp(t_from: np.ndarray, values: np.ndarray, t_to: np.ndarray) -> np.ndarray:
    return np.column_stack([np.interp(t_to, t_from, values[:, j]) for j in range(values.shape[1])])


def _unwrap_deg(a: np.ndarray) -> np.ndarray:
    return np.degrees(np.unwrap(np.radians(a)))


def read_dataflash(path: str | Path, vehicle: VehicleParams, imu: str = "auto") -> FlightLog:
    """The :class:`FlightLog` of a DataFlash log of ``vehicle`` (its rotor speed limit scales the
    motors' command; see the module docstring for what is read), its body rates and specific force
    from ``imu`` (:data:`IMU_SOURCES`).

    Raises
    ------
    LogError
        Unreadable, a message or a parameter missing, the outputs not those of a tricopter, or no
        flight in the log.
    """
    p = Path(path)
    source = str(p)
    if imu not in IMU_SOURCES:
        raise ValueError(f"imu must be one of {', '.join(IMU_SOURCES)}, got {imu!r}")
    if not p.is_file():
        raise LogError(source, "does not exist or is not a file")
    if not is_dataflash(p):
        raise LogError(source, "is not a DataFlash log (a .BIN file starts with the bytes A3 95)")
    data, params = _collect(p)
    has_sidd = data["SIDD"]["TimeUS"].size > 0
    missing = [k for k in _NEEDED if k != "PARM" and data[k]["TimeUS"].size == 0 and not (k == "IMU" and has_sidd)]
    if data["ATT"]["TimeUS"].size == 0 and data["ANG"]["TimeUS"].size == 0:
        missing.append("ATT")
    if not params:
        missing.append("PARM")
    if missing:
        raise LogError(source, "lacks the messages " + ", ".join(f"{m} ({_HINTS[m]})" for m in missing))
    t, gyro, accel, filtered, imu_how = _imu(data, params, source, imu)

    model = output_model(params, source)
    tilt_max = math.radians(_param(params, "MOT_YAW_SV_ANGLE", source, 5.0, 80.0))
    sp = pwm_record(model, vehicle.rotor.speed_max_radps, tilt_max)
    pwm, t_pwm, how = _outputs(data, params, model, t, source)
    u_pwm = np.empty((t_pwm.size, INPUT_SIZE))
    for k in range(t_pwm.size):
        command_from_pwm_into(sp, pwm[k], u_pwm[k])
    command = _held(t_pwm, u_pwm, t)

    att = data["ANG"] if _rate_hz(data["ANG"]["TimeUS"]) >= _FAST_HZ or data["ATT"]["TimeUS"].size == 0 else data["ATT"]
    t_att = att["TimeUS"] * 1e-6
    euler_ned = np.radians(np.column_stack([att["Roll"], att["Pitch"], _unwrap_deg(att["Yaw"])]))
    q_ned = quat_from_euler(euler_ned)
    q = _interp(t_att, q_ned, t)  # neighbouring records: a normalised blend is the slerp to first order
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    q = quat_frd_ned_to_flu_enu(q)

    ekf = data["XKF1"]
    core0 = ekf["C"] == 0
    t_ekf = ekf["TimeUS"][core0] * 1e-6
    v = ned_to_enu(_interp(t_ekf, np.column_stack([ekf["VN"][core0], ekf["VE"][core0], ekf["VD"][core0]]), t))
    height = -np.interp(t, t_ekf, ekf["PD"][core0])

    airborne = _in_the_air(data, t, height, t_ekf, -ekf["PD"][core0]) & (accel[:, 2] > 0.5 * 9.80665)
    if not airborne.any():
        raise LogError(source, "holds no flight: never in the air (ArduPilot's NOT_LANDED event) with thrust")
    cut = params.get("INS_GYRO_FILTER", 0.0)
    return FlightLog(
        source=source,
        t_s=t,
        gyro_B_radps=gyro,
        accel_B_mps2=accel,
        q_WB=q,
        v_W_mps=v,
        command=command,
        airborne=airborne,
        plant_step_s=min(_PLANT_STEP_S, float(np.median(np.diff(t)))),
        imu_window_s=0.0 if filtered else float(np.median(np.diff(t))),  # SIDD: a loop's delta angle
        imu_delta_angles=not filtered,
        gyro_filter_hz=float(cut) if filtered else 0.0,
        accel_filter_hz=float(params.get("INS_ACCEL_FILTER", 0.0)) if filtered else 0.0,
        params=params,
        excitation=(*_excitation(data), imu_how, how),
        model_error_rel=dict(MODEL_ERROR_REL["IMU" if filtered else "SIDD"]),
    )


_PLANT_STEP_S = 2.5e-3
"""The replay's longest step for a DataFlash log: its loop period at 400 Hz (RK4 at a twelfth of
the fastest lag, 30 ms)."""
_FAST_HZ = 100.0
"""Below this rate a message cannot carry a chirp of a few hertz and a motor lag of tens of ms."""


def _rate_hz(t_us: np.ndarray) -> float:
    return 1e6 / float(np.median(np.diff(t_us))) if t_us.size > 2 else 0.0


def _increasing(t: np.ndarray) -> np.ndarray:
    """The indices that put the times ``t`` in order, each time once (the first of equals)."""
    order = np.argsort(t, kind="stable")
    if order.size == 0:
        return order
    return order[np.concatenate([[True], np.diff(t[order]) > 0.0])]


IMU_SOURCES = ("auto", "IMU", "SIDD")
"""Where the body rates and specific force are read from: ``SIDD`` when SystemID ran, else ``IMU``
(``auto``), or the one named (module docstring)."""

MODEL_ERROR_REL: dict[str, dict[str, float]] = {
    "SIDD": {"b": 5e-4, "c": 2e-4, "J_xx": 1e-3, "J_yy": 1e-3, "J_zz": 1e-3, "tau_motor": 2e-3,
             "tau_servo": 2e-3, "drag_xy": 0.05, "drag_z": 0.5},
    "IMU": {"b": 1e-3, "c": 2e-4, "J_xx": 5e-3, "J_yy": 2e-3, "J_zz": 2e-3, "tau_motor": 5e-3,
            "tau_servo": 5e-3, "drag_xy": 0.05, "drag_z": 0.1},
}  # fmt: skip
"""The model error of a log read from ``SIDD`` or from ``IMU`` (relative, 1σ, per unknown:
:attr:`FlightLog.model_error_rel`): the spread of the errors against the served truth beyond
their statistical intervals, over ArduCopter SITL SystemID flights of differently mis-labelled
vehicles (17 read from ``SIDD``, 12 from ``IMU``): the upper one-sided 95 % profile-likelihood
bound of ``k`` in ``error ~ N(0, s^2 + k^2)``, rounded up to 1, 2 or 5 in its decade
(docs/identify.md, "How far the intervals can be trusted"). It is what reading
ArduPilot's log leaves out (its loop's timing, the low-pass of ``IMU``, interpolated compensation
gains); a real vehicle's physics the plant leaves out comes on top, and no log says how much."""


def _loop_hz(params: dict[str, float]) -> float:
    """The rate a message must have to be every loop's: nine tenths of ``SCHED_LOOP_RATE`` (Hz),
    or :data:`_FAST_HZ` when the log does not say."""
    loop = params.get("SCHED_LOOP_RATE", 0.0)
    return 0.9 * loop if math.isfinite(loop) and loop > 0.0 else _FAST_HZ


def _imu(data, params, source: str, which: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, bool, str]:
    """The time grid (s), body rates (rad/s, FLU) and specific force (m/s², FLU), whether they
    went through the ``INS_*_FILTER`` low-passes, and a line saying where they came from: ``IMU``
    instance 0 at the loop rate, or SystemID's ``SIDD`` (module docstring; ``which``, one of
    :data:`IMU_SOURCES`)."""
    imu = data["IMU"]
    keep = np.flatnonzero(imu["I"] == 0 if np.any(np.isfinite(imu["I"])) else np.ones(imu["TimeUS"].size, bool))
    idx = keep[_increasing(imu["TimeUS"][keep])]
    imu_hz = _rate_hz(imu["TimeUS"][idx])
    sidd = data["SIDD"]
    if which == "SIDD" and sidd["TimeUS"].size == 0:
        raise LogError(source, "has no SystemID data (SIDD): it flew no SystemID (mode 25)")
    if which == "IMU" or (which == "auto" and sidd["TimeUS"].size == 0):
        if idx.size < 100:
            raise LogError(source, f"has {idx.size} IMU samples; needs at least 100")
        if imu_hz < _FAST_HZ:
            raise LogError(
                source,
                f"logs IMU at {imu_hz:.0f} Hz"
                + (" and has no SystemID data (SIDD)" if sidd["TimeUS"].size == 0 else "")
                + ": identification needs the IMU at the loop rate (LOG_BITMASK bit 18, IMU_FAST), or a flight in "
                "SystemID mode (25), which logs SIDD every loop",
            )
        gyro = frd_to_flu(np.column_stack([imu[c][idx] for c in ("GyrX", "GyrY", "GyrZ")]))
        accel = frd_to_flu(np.column_stack([imu[c][idx] for c in ("AccX", "AccY", "AccZ")]))
        return imu["TimeUS"][idx] * 1e-6, gyro, accel, True, f"IMU at {imu_hz:.0f} Hz through INS_*_FILTER"
    idx = _increasing(sidd["TimeUS"])
    sidd_hz = _rate_hz(sidd["TimeUS"][idx])
    if idx.size < 100 or sidd_hz < _loop_hz(params):
        raise LogError(
            source,
            f"logs IMU at {imu_hz:.0f} Hz and SystemID's SIDD at {sidd_hz:.0f} Hz ({idx.size} records): "
            "identification needs SIDD every loop with at least 100 samples (LOG_BITMASK bits 0 and 1, "
            "ATTITUDE_FAST and ATTITUDE_MED), or the IMU at the loop rate (bit 18, IMU_FAST) read with imu='IMU'",
        )
    gyro = frd_to_flu(np.radians(np.column_stack([sidd[c][idx] for c in ("Gx", "Gy", "Gz")])))
    accel = frd_to_flu(np.column_stack([sidd[c][idx] for c in ("Ax", "Ay", "Az")]))
    how = f"SystemID's SIDD at {sidd_hz:.0f} Hz, unfiltered: the SystemID stretches only"
    return sidd["TimeUS"][idx] * 1e-6, gyro, accel, False, how


def _outputs(data, params, model: SitlConfig, t: np.ndarray, source: str) -> tuple[np.ndarray, np.ndarray, str]:
    """The PWM of every output channel the vehicle uses ``(m, max channel)``, its times, and how
    it was found: from ``RATE``'s mixer inputs through ArduPilot's mixer when ``RATE`` is at the
    loop rate (:mod:`tricopter.identify.ardupilot_mixer`, its compensation gain from ``RCOU``,
    checked against every ``RCOU`` record in flight), else ``RCOU`` itself when it is fast."""
    rc, rate, motb = data["RCOU"], data["RATE"], data["MOTB"]
    channels = rc.get("channels", np.zeros(0, int))
    needed = [*model.motor_channels, model.servo_channel]
    absent = [c for c in needed if c not in channels]
    if absent:
        shown = f"{channels.min()}-{channels.max()}" if channels.size else "none"
        raise LogError(
            source,
            f"logs the outputs {shown} in RCOU; the vehicle's are {needed} (channels {absent} missing)",
        )
    width = int(max(needed))
    t_rc = rc["TimeUS"] * 1e-6
    logged = np.zeros((t_rc.size, width))
    for c in needed:
        logged[:, c - 1] = rc[f"C{c}"]
    if _rate_hz(rc["TimeUS"]) >= _FAST_HZ:
        return logged, t_rc, f"outputs from RCOU at {_rate_hz(rc['TimeUS']):.0f} Hz"
    if _rate_hz(rate["TimeUS"]) < _loop_hz(params) or motb["TimeUS"].size == 0:
        raise LogError(
            source,
            f"logs RCOU at {_rate_hz(rc['TimeUS']):.0f} Hz and RATE at {_rate_hz(rate['TimeUS']):.0f} Hz"
            f"{'' if motb['TimeUS'].size else ', no MOTB'}: the motors' commands need one of them at the loop rate "
            "(LOG_BITMASK bit 0, ATTITUDE_FAST, logs RATE every loop)",
        )
    t_rate = rate["TimeUS"] * 1e-6
    t_motb = motb["TimeUS"] * 1e-6
    lift = np.interp(t_rate, t_motb, motb["LiftMax"])
    battery = np.interp(t_rate, t_motb, motb["BatVolt"])
    avg_max = np.interp(t_rate, t_motb, motb["ThrAvMx"])
    inputs = (rate["ROut"], rate["POut"], rate["YOut"], rate["AOut"])
    # the compensation gain at the RCOU records in flight (module docstring of ardupilot_mixer)
    motors_rc = logged[:, [c - 1 for c in model.motor_channels]]
    flying = np.all(motors_rc > model.pwm_min_us + (model.pwm_max_us - model.pwm_min_us) * model.spin_min, axis=1)
    k = np.searchsorted(t_rate, t_rc, side="right") - 1
    use = flying & (k >= 0)
    if use.sum() < 2:
        raise LogError(
            source, "has fewer than two RCOU records with the motors spinning: ArduPilot's output gain is unknown"
        )
    k = k[use]
    args = (avg_max[k], lift[k], battery[k], params, model.servo_channel)
    gain_rc = compensation_gain_from_outputs(tuple(x[k] for x in inputs), *args, motors_rc[use])
    gain = np.interp(t_rate, t_rc[use], gain_rc)
    motors, _ = pwm_from_mixer_inputs(*inputs, avg_max, gain, lift, battery, params, model.servo_channel)
    prev = np.maximum(np.arange(t_rate.size) - 1, 0)  # the tail servo follows the loop before (measured on RCOU)
    _, servo = pwm_from_mixer_inputs(
        *(x[prev] for x in inputs), avg_max, gain, lift, battery, params, model.servo_channel
    )
    error_motor = np.abs(motors[k] - motors_rc[use])
    error_servo = np.abs(servo[k] - logged[use, model.servo_channel - 1])
    if np.percentile(error_motor, 95) > 2.0 or np.percentile(error_servo, 95) > 3.0:
        raise LogError(
            source,
            "RATE's mixer inputs through ArduPilot's tricopter mixer do not give the logged RCOU (95th percentile "
            f"{np.percentile(error_motor, 95):.1f} us on the motors, {np.percentile(error_servo, 95):.1f} us on the "
            "servo): this log's outputs cannot be read at the loop rate",
        )
    pwm = np.zeros((t_rate.size, width))
    for i, c in enumerate(model.motor_channels):
        pwm[:, c - 1] = motors[:, i]
    pwm[:, model.servo_channel - 1] = servo
    how = (
        f"outputs from RATE at {_rate_hz(rate['TimeUS']):.0f} Hz through ArduPilot's mixer (compensation gain "
        f"{gain_rc.min():.4f}-{gain_rc.max():.4f}; {use.sum()} RCOU records reproduced, 95 % within "
        f"{np.percentile(error_motor, 95):.0f} us on the motors, {np.percentile(error_servo, 95):.0f} us on the servo)"
    )
    return pwm, t_rate, how


_EV_ARMED, _EV_DISARMED, _EV_LANDED, _EV_NOT_LANDED = 10, 11, 18, 28


def _in_the_air(data, t: np.ndarray, height_m: np.ndarray, t_ekf: np.ndarray, height_ekf_m: np.ndarray) -> np.ndarray:
    """In the air at each time ``t`` (heights ``height_m``): from ArduPilot's events, NOT_LANDED
    (28) until LAND_COMPLETE (18) or DISARMED (11) (without them, armed: 10, 11; throughout when
    none), and 0.3 m above the lowest height the EKF logged in that time (``XKF1``: ``t_ekf``,
    ``height_ekf_m``; a log cut to a few windows at altitude keeps its ``XKF1`` records between
    them to say where the ground was)."""
    ev = data["EV"]
    te, ids = ev["TimeUS"] * 1e-6, ev["Id"].astype(int)
    if np.any(ids == _EV_NOT_LANDED):
        marks = [
            (ti, i == _EV_NOT_LANDED)
            for ti, i in zip(te, ids, strict=True)
            if i in (_EV_NOT_LANDED, _EV_LANDED, _EV_DISARMED)
        ]
    else:
        marks = [(ti, i == _EV_ARMED) for ti, i in zip(te, ids, strict=True) if i in (_EV_ARMED, _EV_DISARMED)]
    if marks:
        tm = np.array([m[0] for m in marks])
        on = np.array([m[1] for m in marks])

        def events(times: np.ndarray) -> np.ndarray:
            i = np.searchsorted(tm, times, side="right") - 1
            return np.where(i >= 0, on[np.maximum(i, 0)], ~on[0])

        state, state_ekf = events(t), events(t_ekf)
    else:
        state, state_ekf = np.ones(t.size, bool), np.ones(t_ekf.size, bool)
    if state_ekf.any():  # ArduPilot says landed only a while after touching down
        state &= height_m > height_ekf_m[state_ekf].min() + 0.3
    return state


def _excitation(data) -> tuple[str, ...]:
    """What SystemID flew: one line per SIDS record (axis, magnitude, band, time)."""
    s = data["SIDS"]
    out = []
    for k in range(s["TimeUS"].size):
        axis = _SID_AXES.get(int(s["Ax"][k]), f"axis {int(s['Ax'][k])}")
        out.append(f"SystemID {axis}, magnitude {s['Mag'][k]:g}, {s['FSt'][k]:g}-{s['FSp'][k]:g} Hz, {s['TR'][k]:g} s")
    return tuple(out)
