"""``tricopter sitl fly-sysid``: a real ArduCopter flies SystemID chirps against the bridge and
keeps its DataFlash log, for ``tricopter identify``.

The bridge serves the scenario's TRUE vehicle; ArduPilot gets the parameters of ``params_from``'s
vehicle (:mod:`tricopter.sitl.params`; default the served scenario's), so a vehicle can be served
mis-labelled, as a real one is flown with the parameters of the vehicle it is believed to be.
Added to them (``sysid.parm``): the log ArduPilot must write for identification (``LOG_BITMASK``
394399: ATTITUDE_FAST, ATTITUDE_MED, GPS, PM, CTUN, IMU, RCOUT, MOTBATT (``MOTB``: PM alone does not
log it) and IMU_FAST; ``LOG_DISARMED`` 1, so the log holds the arming event, ``LOG_FILE_DSRMROT``
1), rate-loop gains that hover a generic_y3 quietly (ArduPilot's defaults put it into 3-5 Hz roll
and pitch and 1 Hz yaw limit cycles: ``ATC_RAT_RLL/PIT`` P, I, D 0.07, 0.07, 0.0018;
``ATC_RAT_YAW`` P 0.5, I 0.05, ``FLTE`` 0), the chirp (``SID_F_START_HZ``, ``SID_F_STOP_HZ``,
``SID_T_REC``, fade-in and fade-out 1 s) and the accelerometers' scale calibration
``INS_ACC*SCAL_*`` 1, as the bridge's sensors are (the SITL's ``copter.parm`` sets 1.001, which
scales every logged specific force by +0.1 %; a thrust coefficient identified from such a log is
0.1 % high, as a real vehicle's inherits its accelerometer's calibration error).

The processes and the waits are fly-check's (:mod:`tricopter.sitl.ardupilot_process`): ArduPilot
(``arducopter --model JSON:127.0.0.1 --speedup X -I N``) and the bridge start as child processes
on loopback, MAVLink (TCP ``5760 + 10 N``) is connected only once the bridge serves (so ArduPilot
starts its physics with the bridge ready: a queue of resent frames at the bridge put every flight
that had one into a limit cycle), and every wait watches both children. Over MAVLink: arm in
GUIDED once the EKF has aligned, take off to 5 m; then for each axis (the mixer's roll, pitch, yaw
and thrust: ``SID_AXIS`` 10-13, ``SID_MAGNITUDE`` 0.1, 0.1, 0.2, 0.1): back to the hold point in
GUIDED, ``SID_AXIS`` and ``SID_MAGNITUDE`` set (PARAM_SET, checked on the echo), the sticks centred
by RC override, STABILIZE and then SYSTEMID (mode 25: ArduCopter enters it only from a
manual-throttle mode while flying), and a slow PI "pilot" on the throttle stick holds the height
until ArduPilot says ``SystemID Finished``; back to GUIDED. Finally LAND and the disarm. ArduPilot's
log (the largest ``.BIN`` of its run directory: the flight from boot to disarm) is copied to
``out/sysid.BIN``; the bridge saves the flight, the served truth, to ``out/flight``. Run it in a
private network namespace when the machine must not be reached (``unshare -rn``; the tests do).
"""

from __future__ import annotations

import json
import math
import shutil
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path

from ..errors import TricopterError
from .ardupilot_process import (
    MAVLINK_PORT,
    SAVE_S,
    StepFailed,
    TimedOut,
    check_alive,
    connect_mavlink,
    find_arducopter,
    finish_bridge,
    start_children,
    stop_child,
    wait_serving,
)

__all__ = ["FLY_SYSID_RANGES", "SYSID_AXES", "SYSID_PARAMS", "checked_axes", "fly_sysid"]

SYSID_AXES: dict[str, tuple[int, float]] = {
    "roll": (10, 0.1),
    "pitch": (11, 0.1),
    "yaw": (12, 0.2),
    "thrust": (13, 0.1),
}
"""Each axis flown: ArduCopter's ``SID_AXIS`` (the mixer's input) and ``SID_MAGNITUDE`` (of the
mixer's range; yaw's tail servo needs more to be seen)."""

SYSID_PARAMS: dict[str, float] = {
    "LOG_BITMASK": 394399,
    "LOG_DISARMED": 1,
    "LOG_FILE_DSRMROT": 1,
    "ATC_RAT_RLL_P": 0.07,
    "ATC_RAT_RLL_I": 0.07,
    "ATC_RAT_RLL_D": 0.0018,
    "ATC_RAT_PIT_P": 0.07,
    "ATC_RAT_PIT_I": 0.07,
    "ATC_RAT_PIT_D": 0.0018,
    "ATC_RAT_YAW_P": 0.5,
    "ATC_RAT_YAW_I": 0.05,
    "ATC_RAT_YAW_FLTE": 0.0,
    "SID_T_FADE_IN": 1.0,
    "SID_T_FADE_OUT": 1.0,
    # the accelerometers' calibration as the bridge's sensors are: no scale error (copter.parm's
    # 1.001 scales every logged specific force, and so the thrust coefficient found, by +0.1 %);
    # the offsets stay non-zero, which ArduPilot needs to see an accelerometer as calibrated
    **{f"INS_ACC{i}SCAL_{a}": 1.0 for i in ("", "2") for a in "XYZ"},
}
"""ArduPilot's parameters added for the flight (see the module docstring); the chirp's band and
length, and the first axis, come from :func:`fly_sysid`'s arguments."""

_SPEEDUP = 3.0
_TAKEOFF_M = 5.0
_CONNECT_S = 400.0
"""The wait for the bridge to serve and then for ArduPilot's first heartbeat: the bridge's start
took over 60 s on a loaded two-core machine."""
_SYSTEMID_DELAY_S = 1.0
"""ArduCopter's SystemID waits this long after the mode is entered before the fade-in."""
_SETTLE_S = 2.0
"""Simulated seconds held at the hold point before each chirp."""
_GUIDED, _STABILIZE, _LAND, _SYSTEMID = 4, 0, 9, 25
_RC_PERIOD_S = 0.05
"""RC override sent this often (wall): ArduPilot drops an override not renewed within 1 s."""
_RC_IGNORE = 65535

FLY_SYSID_RANGES = {
    "chirp_s": (2.0, 120.0),
    "f_start_hz": (0.05, 50.0),
    "f_stop_hz": (0.1, 100.0),
    "speedup": (0.2, 10.0),
    "timeout_s": (60.0, 86_400.0),
    "instance": (0, 100),
}
"""The allowed ranges of :func:`fly_sysid`'s numbers (closed intervals)."""


def _checked_number(key: str, value, integer: bool = False) -> float:
    lo, hi = FLY_SYSID_RANGES[key]
    kind = "an integer" if integer else "a finite number"
    ok = isinstance(value, int) if integer else isinstance(value, (int, float))
    if not ok or isinstance(value, bool) or not math.isfinite(value) or not lo <= value <= hi:
        raise TricopterError(f"{key} must be {kind} in [{lo:g}, {hi:g}], got {value!r}")
    return value


def checked_axes(axes: Sequence[str], label: str = "axes") -> tuple[str, ...]:
    """``axes`` (a sequence, or a comma-separated string) checked: some of :data:`SYSID_AXES`, each
    once; else a TricopterError starting with ``label``."""
    names = ",".join(SYSID_AXES)
    if isinstance(axes, str):
        axes = [a.strip() for a in axes.split(",")] if axes.strip() else []
    axes = tuple(axes)
    if not axes:
        raise TricopterError(f"{label} must name at least one of {names}, got none")
    for a in axes:
        if a not in SYSID_AXES:
            raise TricopterError(f"{label} must be some of {names} (each once), got {a!r}")
    if len(set(axes)) != len(axes):
        twice = sorted({a for a in axes if axes.count(a) > 1})
        raise TricopterError(f"{label} must be some of {names} (each once), got {', '.join(twice)} more than once")
    return axes


def _served(vehicle) -> dict[str, float]:
    """The served vehicle's values under ``tricopter identify``'s names of the unknowns."""
    j = vehicle.inertia_kgm2
    q = vehicle.drag.quadratic_Ns2pm2
    return {
        "mass_kg": vehicle.mass_kg,
        "b": vehicle.rotor.thrust_coeff_Ns2prad2,
        "c": vehicle.rotor.reaction_coeff_m,
        "J_xx": j[0][0],
        "J_yy": j[1][1],
        "J_zz": j[2][2],
        "tau_motor": vehicle.rotor.time_constant_s,
        "tau_servo": vehicle.servo.time_constant_s,
        "drag_xy": q[0],
        "drag_z": q[2],
    }


class _Pilot:
    """ArduPilot over MAVLink while SystemID flies: every wait reads its messages, watches the
    children, renews the RC override and, while ``hold_m`` is set, flies the throttle stick."""

    def __init__(self, m, children, deadline: float) -> None:
        from pymavlink import mavutil

        self.m, self.children, self.deadline = m, children, deadline
        self.mav = mavutil.mavlink
        self.texts: list[str] = []
        self.alt_m, self.vz_mps, self.boot_s = math.nan, 0.0, 0.0
        self.ne_m = (math.nan, math.nan)
        self.mode: int | None = None
        self.armed = False
        self.params: dict[str, float] = {}
        self.throttle_us = 1000  # at the bottom until airborne
        self.hold_m: float | None = None  # the height the throttle pilot holds, when it flies
        self._i_us = 0.0  # its integrator, kept from one chirp to the next
        self._t_s: float | None = None
        self._sent = 0.0

    def pump(self, timeout_s: float = 0.1):
        """Read one message (or time out), keep what it says, renew the override."""
        check_alive(self.children)
        if time.monotonic() > self.deadline:
            raise StepFailed("the flight's wall-time limit (timeout_s) passed")
        msg = self.m.recv_match(blocking=True, timeout=timeout_s)
        kind = msg.get_type() if msg is not None else None
        if kind == "STATUSTEXT":
            self.texts.append(msg.text)
        elif kind == "GLOBAL_POSITION_INT":
            self.alt_m, self.vz_mps, self.boot_s = msg.relative_alt / 1000.0, -msg.vz / 100.0, msg.time_boot_ms / 1e3
            self._fly_throttle()
        elif kind == "LOCAL_POSITION_NED":
            self.ne_m = (msg.x, msg.y)
        elif kind == "HEARTBEAT" and msg.get_srcSystem() == self.m.target_system and msg.type != self.mav.MAV_TYPE_GCS:
            self.mode = msg.custom_mode
            self.armed = bool(msg.base_mode & self.mav.MAV_MODE_FLAG_SAFETY_ARMED)
        elif kind == "PARAM_VALUE":
            self.params[msg.param_id] = msg.param_value
        self.override()
        return msg

    def _fly_throttle(self) -> None:
        """A slow PI pilot on the throttle stick (about the hover's mid stick), on ArduPilot's clock."""
        if self.hold_m is None:
            return
        err = self.hold_m - self.alt_m
        dt = min(max(self.boot_s - self._t_s, 0.0), 0.2) if self._t_s is not None else 0.0
        self._t_s = self.boot_s
        self._i_us = min(max(self._i_us + 8.0 * err * dt, -150.0), 150.0)
        self.throttle_us = round(min(max(1500.0 + self._i_us + 25.0 * err - 40.0 * self.vz_mps, 1250.0), 1750.0))

    def start_holding(self, height_m: float) -> None:
        """The throttle pilot takes over at ``height_m``, from where it left off."""
        self.throttle_us = round(1500.0 + self._i_us)
        self._t_s, self.hold_m = None, height_m

    def stop_holding(self) -> None:
        """Mid stick, the pilot's hands off."""
        self.hold_m, self.throttle_us = None, 1500

    def override(self, force: bool = False) -> None:
        """Roll, pitch and yaw centred, the throttle stick at ``throttle_us``; channels 5-8 left alone."""
        now = time.monotonic()
        if force or now - self._sent >= _RC_PERIOD_S:
            self._sent = now
            self.m.mav.rc_channels_override_send(self.m.target_system, self.m.target_component, 1500, 1500,
                                                 self.throttle_us, 1500, *(4 * [_RC_IGNORE]))  # fmt: skip

    def until(self, what: str, test: Callable[[], bool], timeout_s: float) -> None:
        """Read messages until ``test()``; :class:`TimedOut` after ``timeout_s`` (wall) (a child's
        death or the flight's limit is a :class:`StepFailed`, never retried)."""
        end = time.monotonic() + timeout_s
        while not test():
            if time.monotonic() > end:
                raise TimedOut(f"{what}: not within {timeout_s:g} s (wall)")
            self.pump()

    def sleep(self, seconds: float) -> None:
        """Read messages for ``seconds`` (wall)."""
        end = time.monotonic() + seconds
        while (left := end - time.monotonic()) > 0:
            self.pump(min(0.05, left))

    def set_mode(self, mode: int, timeout_s: float = 15.0) -> None:
        """Ask for ``mode`` until the heartbeat says it (five tries)."""
        for _ in range(5):
            self.m.mav.command_long_send(self.m.target_system, self.m.target_component,
                                         self.mav.MAV_CMD_DO_SET_MODE, 0, self.mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                                         mode, 0, 0, 0, 0, 0)  # fmt: skip
            try:
                self.until(f"mode {mode}", lambda: self.mode == mode, timeout_s / 5)
                return
            except TimedOut:
                pass
        said = " | ".join(self.texts[-3:])
        raise StepFailed(f"mode {mode}: not accepted within {timeout_s:g} s; ArduPilot said: {said}")

    def set_param(self, name: str, value: float, timeout_s: float = 10.0) -> None:
        """PARAM_SET ``name`` until ArduPilot echoes ``value`` (five tries)."""
        for _ in range(5):
            self.params.pop(name, None)
            self.m.mav.param_set_send(self.m.target_system, self.m.target_component, name.encode(), float(value),
                                      self.mav.MAV_PARAM_TYPE_REAL32)  # fmt: skip
            end = time.monotonic() + timeout_s / 5
            while time.monotonic() < end:
                self.pump()
                if name in self.params and abs(self.params[name] - value) <= 1e-4 * max(1.0, abs(value)):
                    return
        raise StepFailed(f"PARAM_SET {name} = {value:g}: not echoed within {timeout_s:g} s")

    def goto(self, north_m: float, east_m: float, height_m: float, timeout_s: float = 120.0) -> None:
        """Fly in GUIDED to the point and wait there until within 0.5 m and still (|vz| < 0.2 m/s)."""
        mask = 0b0000111111111000  # the position only

        def send() -> None:
            self.m.mav.set_position_target_local_ned_send(0, self.m.target_system, self.m.target_component,
                                                          self.mav.MAV_FRAME_LOCAL_NED, mask, north_m, east_m,
                                                          -height_m, 0, 0, 0, 0, 0, 0, 0, 0)  # fmt: skip

        def there() -> bool:
            if time.monotonic() - sent[0] > 1.0:
                send()
                sent[0] = time.monotonic()
            near = math.hypot(self.ne_m[0] - north_m, self.ne_m[1] - east_m) < 0.5
            return near and abs(self.alt_m - height_m) < 0.5 and abs(self.vz_mps) < 0.2

        send()
        sent = [time.monotonic()]
        self.until(f"back to the hold point ({north_m:g}, {east_m:g}, {height_m:g} m)", there, timeout_s)


def fly_sysid(
    scenario_file: str,
    params_from: str | None = None,
    arducopter: str | None = None,
    out: Path | None = None,
    axes: Sequence[str] = ("roll", "pitch", "yaw", "thrust"),
    chirp_s: float = 12.0,
    f_start_hz: float = 1.0,
    f_stop_hz: float = 12.0,
    speedup: float = _SPEEDUP,
    notify: Callable[[str], None] | None = None,
    timeout_s: float = 900.0,
    instance: int = 0,
) -> dict:
    """Fly the SystemID chirps (see the module docstring) within ``timeout_s`` of wall time.

    Parameters
    ----------
    scenario_file : str
        The served scenario, with a ``[sitl]`` table: the TRUE vehicle.
    params_from : str, optional
        The scenario whose vehicle gives ArduPilot its parameters (default: ``scenario_file``).
    arducopter : str, optional
        The ArduCopter SITL program (:func:`~tricopter.sitl.ardupilot_process.find_arducopter`).
    out : Path, optional
        The output directory: ``sysid.BIN`` (ArduPilot's log), ``report.json``, ``flight/`` (the
        bridge's flight), ``sysid.parm`` (the parameters added) and both children's logs (default:
        a temporary directory).
    axes : sequence of str
        The axes flown, in order: some of ``roll``, ``pitch``, ``yaw``, ``thrust``
        (:data:`SYSID_AXES`), each once; a comma-separated string is taken too.
    chirp_s : float
        ``SID_T_REC``: each chirp's sweep (s, 2-120), after 1 s of fade-in; 1 s of fade-out follows.
    f_start_hz, f_stop_hz : float
        ``SID_F_START_HZ`` and ``SID_F_STOP_HZ``: the sweep's band (Hz; 0.05-50 and 0.1-100, start below
        stop).
    speedup : float
        ArduPilot's ``--speedup`` (0.2-10): simulated seconds per second of wall time, if the
        machine keeps up.
    notify : callable, optional
        Called with a line of progress.
    timeout_s : float
        The whole flight's wall-time limit (s, 60-86400), the waits for the bridge and ArduPilot's
        first heartbeat included.
    instance : int
        ArduPilot's ``-I`` (0-100): the bridge on UDP ``9002 + 10 N``, MAVLink on TCP ``5760 + 10 N``.

    Returns
    -------
    dict
        The report: ``passed``; ``steps`` (the wall time, s from the start, at which each step was
        reached: ``mavlink``, ``armed``, ``took_off``, ``chirps``, ``landed``); ``chirps`` (per axis:
        ``SID_AXIS``, magnitude, ``started_boot_s`` and ``finished_boot_s`` on ArduPilot's clock,
        ``started_wall_s`` and ``finished_wall_s``, what ArduPilot said, the height at the end);
        ``wall_s``; ``bin`` (the log's path) and ``bin_bytes``; ``served`` (the TRUE vehicle's values
        under ``tricopter identify``'s names); ``bridge`` (the bridge's ``sitl.json`` without its
        segments); ``failed_at`` (why) when it did not pass.

    Raises
    ------
    TricopterError
        An argument out of its range (naming it, its value and the range); no usable ArduCopter
        program, or one that cannot be started; ``ScenarioError`` for a bad scenario. Nothing is
        started or written then.
    """
    from .params import ardupilot_params, format_params
    from .serve import load_sitl_scenario

    axes = checked_axes(axes)
    chirp_s = float(_checked_number("chirp_s", chirp_s))
    f_start_hz = float(_checked_number("f_start_hz", f_start_hz))
    f_stop_hz = float(_checked_number("f_stop_hz", f_stop_hz))
    if not f_start_hz < f_stop_hz:
        raise TricopterError(f"f_start_hz must be below f_stop_hz, got {f_start_hz:g} and {f_stop_hz:g}")
    speedup = float(_checked_number("speedup", speedup))
    timeout_s = float(_checked_number("timeout_s", timeout_s))
    instance = int(_checked_number("instance", instance, integer=True))
    say = notify or (lambda text: None)
    scenario = load_sitl_scenario(scenario_file)
    labelled = scenario if params_from is None else load_sitl_scenario(params_from)
    binary = str(find_arducopter(arducopter))

    work = Path(tempfile.mkdtemp(prefix="tricopter-sysid-"))
    out = Path(out) if out is not None else Path(tempfile.mkdtemp(prefix="tricopter-sysid-out-"))
    out.mkdir(parents=True, exist_ok=True)
    vehicle_parm, sysid_parm = work / "vehicle.parm", work / "sysid.parm"
    vehicle_parm.write_text(
        format_params(ardupilot_params(labelled.vehicle, labelled.sitl), f"{params_from or scenario_file}")
    )
    first_axis, first_magnitude = SYSID_AXES[axes[0]]
    added = {
        **SYSID_PARAMS,
        "SID_AXIS": first_axis,  # not 0 at boot: ArduPilot makes the other SID_* only then
        "SID_MAGNITUDE": first_magnitude,
        "SID_F_START_HZ": f_start_hz,
        "SID_F_STOP_HZ": f_stop_hz,
        "SID_T_REC": chirp_s,
    }
    sysid_parm.write_text(format_params(added, "tricopter sitl fly-sysid: the log, the rate gains, the chirp"))
    defaults = [str(vehicle_parm), str(sysid_parm)]
    base = Path(binary).parent / "copter.parm"
    if base.is_file():
        defaults.insert(0, str(base))
    report: dict = {
        "scenario": scenario_file,
        "params_from": params_from or scenario_file,
        "arducopter": binary,
        "out": str(out),
        "speedup": speedup,
        "axes": list(axes),
        "chirp": {"f_start_hz": f_start_hz, "f_stop_hz": f_stop_hz, "chirp_s": chirp_s},
        "served": _served(scenario.vehicle),
        "steps": {},
        "chirps": [],
        "passed": False,
    }
    try:
        ap, bridge, children, logs = start_children(
            binary, defaults, speedup, instance, scenario_file, out / "flight", work, wipe=True
        )
    except TricopterError:
        shutil.rmtree(work, ignore_errors=True)
        raise
    run_dir = work / "ardupilot"
    t0 = time.monotonic()
    steps = report["steps"]

    def now() -> float:
        return round(time.monotonic() - t0, 1)

    m = None
    try:
        # the waits to connect end at the flight's own limit too, whichever comes first
        wait_serving(work / "bridge.log", min(_CONNECT_S, t0 + timeout_s - time.monotonic()), children)
        connect_s = min(_CONNECT_S, t0 + timeout_s - time.monotonic())
        m = connect_mavlink(MAVLINK_PORT + 10 * instance, connect_s, children, max(1, int(connect_s)))
        steps["mavlink"] = now()
        say("fly-sysid: MAVLink connected; waiting for the EKF to align")
        p = _Pilot(m, children, t0 + timeout_s)
        _fly(p, axes, chirp_s, speedup, report, say, now)
        report["passed"] = True
    except StepFailed as exc:
        report["failed_at"] = str(exc)
        say(f"fly-sysid failed: {exc}")
    except OSError as exc:  # ArduPilot's MAVLink connection broken (it died between two checks)
        report["failed_at"] = f"the MAVLink connection to ArduPilot broke: {type(exc).__name__}: {exc}"
        say(f"fly-sysid failed: {report['failed_at']}")
    finally:
        if m is not None:
            m.close()
        stop_child(ap)
        finish_bridge(bridge, had_peer=m is not None, timeout_s=scenario.sitl.timeout_s + SAVE_S)
        for f in logs.values():
            f.close()
        report["wall_s"] = now()
        for name in ("ardupilot", "bridge"):
            shutil.copy2(work / f"{name}.log", out / f"{name}.log")
        shutil.copy2(sysid_parm, out / "sysid.parm")
        report["ardupilot_tail"] = (work / "ardupilot.log").read_text(errors="replace").splitlines()[-8:]
        report["bridge_tail"] = (work / "bridge.log").read_text(errors="replace").splitlines()[-4:]
        # kept and cleaned up however the flight ended (an interrupt too): the log, the report
        _keep_log(run_dir, out, report)
        try:
            info = json.loads((out / "flight" / "sitl.json").read_text())
            info.pop("segments", None)
            report["bridge"] = info
        except (OSError, ValueError) as exc:
            report["bridge"] = f"no flight saved: {exc}"
        (out / "report.json").write_text(json.dumps(report, indent=2))
        shutil.rmtree(work, ignore_errors=True)
    if report["passed"]:
        say(f"fly-sysid passed in {report['wall_s']} s (wall); the log is {report.get('bin')}")
    return report


def _fly(p: _Pilot, axes, chirp_s: float, speedup: float, report: dict, say, now) -> None:
    """Arm, take off, the chirps, land (the steps of the module docstring)."""
    mav, m, steps = p.mav, p.m, report["steps"]
    m.mav.request_data_stream_send(m.target_system, m.target_component, mav.MAV_DATA_STREAM_ALL, 4, 1)
    m.mav.request_data_stream_send(m.target_system, m.target_component, mav.MAV_DATA_STREAM_POSITION, 20, 1)
    p.override(force=True)
    p.set_mode(_GUIDED, timeout_s=30.0)
    end = time.monotonic() + 240.0
    while not p.armed:  # refused until the EKF has aligned (30-40 s of simulated time)
        if time.monotonic() > end:
            raise StepFailed(f"arming in GUIDED: not accepted within 240 s; ArduPilot said: {' | '.join(p.texts[-3:])}")
        if p.mode != _GUIDED:
            p.set_mode(_GUIDED)
        m.mav.command_long_send(m.target_system, m.target_component, mav.MAV_CMD_COMPONENT_ARM_DISARM, 0,
                                1, 0, 0, 0, 0, 0, 0)  # fmt: skip
        try:
            p.until("armed", lambda: p.armed, 3.0)
        except TimedOut:
            pass
    steps["armed"] = now()
    say("fly-sysid: armed; taking off")
    m.mav.command_long_send(m.target_system, m.target_component, mav.MAV_CMD_NAV_TAKEOFF, 0,
                            0, 0, 0, 0, 0, 0, _TAKEOFF_M)  # fmt: skip
    p.until(f"take-off to {_TAKEOFF_M:g} m", lambda: p.alt_m > _TAKEOFF_M - 0.2, 120.0)
    steps["took_off"] = now()
    p.stop_holding()  # mid stick from now on: the hover in STABILIZE and SYSTEMID
    sim_s = _SYSTEMID_DELAY_S + SYSID_PARAMS["SID_T_FADE_IN"] + chirp_s + SYSID_PARAMS["SID_T_FADE_OUT"]
    for name in axes:
        axis, magnitude = SYSID_AXES[name]
        p.goto(0.0, 0.0, _TAKEOFF_M)
        p.sleep(_SETTLE_S / speedup)
        p.set_param("SID_AXIS", axis)
        p.set_param("SID_MAGNITUDE", magnitude)
        seen = len(p.texts)
        p.start_holding(_TAKEOFF_M)
        p.set_mode(_STABILIZE)
        p.set_mode(_SYSTEMID)
        chirp = {"axis": name, "SID_AXIS": axis, "magnitude": magnitude, "started_boot_s": p.boot_s,
                 "started_wall_s": now()}  # fmt: skip
        report["chirps"].append(chirp)
        say(f"fly-sysid: SystemID {name} (SID_AXIS {axis}, magnitude {magnitude:g}) at {p.boot_s:.1f} s (boot)")

        def ended(seen=seen) -> bool:
            said = " | ".join(p.texts[seen:])
            return "SystemID Finished" in said or "SystemID Stopped" in said or p.mode != _SYSTEMID

        p.until(f"SystemID {name}", ended, 3.0 * sim_s + 60.0)  # ArduPilot may run at a third of real time
        said = [t for t in p.texts[seen:] if t.startswith("SystemID")]
        chirp.update(finished_boot_s=p.boot_s, finished_wall_s=now(), said=said, height_end_m=p.alt_m)
        p.set_mode(_GUIDED)
        p.stop_holding()
        if not any(t.startswith("SystemID Finished") for t in said):
            mode = "" if p.mode in (_SYSTEMID, _GUIDED) else f"; the mode became {p.mode}"
            raise StepFailed(f"SystemID {name} did not finish: ArduPilot said {' | '.join(said) or 'nothing'}{mode}")
    steps["chirps"] = now()
    p.goto(0.0, 0.0, _TAKEOFF_M)
    say("fly-sysid: chirps flown; landing")
    p.set_mode(_LAND)
    p.until("landed and disarmed", lambda: not p.armed, 180.0)
    steps["landed"] = now()
    p.sleep(2.0)  # the logger closes the file at the disarm


def _keep_log(run_dir: Path, out: Path, report: dict) -> None:
    """Copy ArduPilot's log of the flight (the largest ``.BIN``: the one from boot to disarm; a log
    rotated at the disarm holds only the seconds after it) to ``out/sysid.BIN``."""
    bins = sorted((run_dir / "logs").glob("*.BIN"))
    report["logs_written"] = {b.name: b.stat().st_size for b in bins}
    if bins:
        best = max(bins, key=lambda b: b.stat().st_size)
        shutil.copy2(best, out / "sysid.BIN")
        report["bin"] = str(out / "sysid.BIN")
        report["bin_bytes"] = best.stat().st_size
    elif report["passed"]:
        report["passed"] = False
        report["failed_at"] = f"ArduPilot wrote no log under {run_dir / 'logs'}"
