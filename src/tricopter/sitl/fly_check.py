"""``tricopter sitl fly-check``: a real ArduCopter flies the bridge: arm, take off, yaw, land.

It writes the vehicle's parameters (:mod:`tricopter.sitl.params`), starts ArduPilot
(``arducopter --model JSON:127.0.0.1 -I N``, the program from ``--arducopter``, else
``$ARDUPILOT_SITL``, else ``arducopter`` on ``PATH``, checked first: :func:`find_arducopter`) and
the bridge (``tricopter sitl SCENARIO --instance N``) as child processes on loopback, and over
MAVLink (``pymavlink``, TCP ``5760 + 10 N``): waits until ArduPilot can arm in GUIDED (its EKF
aligns about 30–40 s of simulated time after the physics starts answering), arms, takes off to
5 m, turns 90° clockwise, lands and waits for the disarm. Each step has a deadline, and every wait
watches both children: one that dies ends the check at once, the report saying which, its exit
status or signal and its last lines. The report says which steps were reached, with ArduPilot's own
altitude and heading and the bridge's TRUE state from its log. Afterwards the bridge ends by
itself once ArduPilot is silent (``peer_timeout``) and saves the flight; if ArduPilot never
started its physics (it died first, or no MAVLink came up), the bridge is stopped at once (it saves
what it has). Run it in a private network namespace when the machine must not be reached
(``unshare -rn``; the tests do).

``--gains-for VEHICLE`` (:func:`fly_compare`) flies the same check twice, with ArduPilot's own
rate gains and with the ``ATC_RAT_*`` gains designed on VEHICLE (:mod:`tricopter.sitl.rate_gains`),
and compares the flights' metrics (:func:`flight_metrics`): they come from ArduPilot's own MAVLink
stream (``ATTITUDE_TARGET`` against ``ATTITUDE``, its EKF's estimate, not the TRUE state; the
altitude and heading of ``GLOBAL_POSITION_INT`` and ``ATTITUDE``), with the bridge's TRUE rates and
motor commands while holding beside them (:func:`truth_hold`).
"""

from __future__ import annotations

import math
import shutil
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

from ..errors import TricopterError
from ..rotation import euler_from_quat
from .ardupilot_process import (  # the machinery fly-sysid shares
    MAVLINK_PORT,
    SAVE_S,
    StepFailed,
    TimedOut,
    connect_mavlink,
    find_arducopter,
    finish_bridge,
    pause,
    start_children,
    stop_child,
    wait_for,
    wait_serving,
)

__all__ = ["flight_metrics", "fly_check", "fly_compare", "truth_hold"]

_SPEEDUP = 5
_TAKEOFF_M = 5.0
_YAW_DEG = 90.0


_YAW_BAND_DEG = 2.0
"""The heading has settled once it stays within this of the turn's target until the hold ends."""
_ATTITUDE_HZ = 50.0
"""``ATTITUDE`` and ``ATTITUDE_TARGET`` asked for at this rate (ArduPilot's clock) when the metrics
are recorded: enough for the 3–5 Hz of a rate-loop limit cycle."""
_MSG_ATTITUDE, _MSG_ATTITUDE_TARGET = 30, 83
ATTITUDE_SOURCE = (
    "ArduPilot's ATTITUDE_TARGET (its attitude controller's target) minus its ATTITUDE (its EKF's estimate, not "
    "the TRUE state) over MAVLink; altitude from GLOBAL_POSITION_INT, heading from ATTITUDE"
)


def fly_check(
    scenario_file: str,
    arducopter: str | None = None,
    out: Path | None = None,
    notify: Callable[[str], None] | None = None,
    timeout_s: float = 400.0,
    instance: int = 0,
    rate_gains: dict[str, float] | None = None,
    gains_note: list[str] | tuple[str, ...] = (),
    metrics: bool = False,
    connect_s: float = 240.0,
) -> dict:
    """Fly the check (see the module docstring) within ``timeout_s`` of wall time.

    Parameters
    ----------
    scenario_file : str
        A scenario with a ``[sitl]`` table.
    arducopter : str, optional
        The ArduCopter SITL program (:func:`find_arducopter`).
    out : Path, optional
        Where the bridge saves the flight (default: a temporary directory).
    notify : callable, optional
        Called with a line of progress.
    timeout_s : float
        The whole check's wall-time limit.
    instance : int
        ArduPilot's ``-I``: the bridge on UDP ``9002 + 10 N``, MAVLink on TCP ``5760 + 10 N``.
    rate_gains : dict, optional
        ``ATC_RAT_*`` parameters added to the vehicle's parameter file (default: ArduPilot's own).
    gains_note : sequence of str
        Lines saying where ``rate_gains`` came from, for the parameter file's header.
    metrics : bool
        Record ArduPilot's attitude, target, altitude and heading over MAVLink and add
        ``metrics`` (:func:`flight_metrics`) and ``truth_hold`` (:func:`truth_hold`) to the report;
        it then reads MAVLink during the check's pauses too.
    connect_s : float
        The check first waits (up to ``connect_s``, wall) for the bridge to serve, and only then
        connects (one connection, waiting up to ``connect_s`` for a heartbeat), so that ArduPilot
        starts its physics with the bridge ready: frames it resends while the bridge starts would
        otherwise queue up at the bridge (``duplicates``), and every flight here with such a queue
        went into a limit cycle. The bridge's start took over 60 s on a loaded two-core machine.

    Returns
    -------
    dict
        The report: ``passed``, the steps reached, ArduPilot's and the bridge's numbers, and
        ``failed_at`` (why) when it did not pass; ``rate_gains``, ``metrics`` and ``truth_hold`` when
        asked for.

    Raises
    ------
    TricopterError
        No usable ArduCopter program (:func:`find_arducopter`), or one that cannot be started;
        ``ScenarioError`` for a bad scenario. Nothing is started or written then.
    """
    from pymavlink import mavutil

    from .params import ardupilot_params, format_params
    from .serve import load_sitl_scenario

    say = notify or (lambda text: None)
    binary = str(find_arducopter(arducopter))
    scenario = load_sitl_scenario(scenario_file)
    sitl = scenario.sitl
    work = Path(tempfile.mkdtemp(prefix="tricopter-sitl-"))
    out = Path(out) if out is not None else work / "flight"
    parm = work / "vehicle.parm"
    params = ardupilot_params(scenario.vehicle, sitl)
    if rate_gains:
        params.update(rate_gains)
    parm.write_text(format_params(params, "\n".join([scenario_file, *gains_note])))
    defaults = [str(parm)]
    base = Path(binary).parent / "copter.parm"
    if base.is_file():
        defaults.insert(0, str(base))
    report: dict = {"scenario": scenario_file, "arducopter": binary, "out": str(out), "steps": {}, "passed": False}
    if rate_gains:
        report["rate_gains"] = dict(rate_gains)
    rec = _Recorder() if metrics else None
    try:
        ap, bridge, children, logs = start_children(binary, defaults, _SPEEDUP, instance, scenario_file, out, work)
    except TricopterError:
        shutil.rmtree(work, ignore_errors=True)
        raise
    run_dir = work / "ardupilot"
    t0 = time.monotonic()
    deadline = t0 + timeout_s
    steps = report["steps"]
    m = None
    try:
        port = MAVLINK_PORT + 10 * instance
        # ArduPilot's physics only once the bridge serves: no resent frames queued for it
        wait_serving(work / "bridge.log", connect_s, children)
        m = connect_mavlink(port, connect_s, children, int(connect_s))
        say("fly-check: MAVLink connected; waiting for the EKF to align")
        m.mav.request_data_stream_send(m.target_system, m.target_component, mavutil.mavlink.MAV_DATA_STREAM_ALL, 10, 1)
        if rec is not None:
            m.message_hooks.append(rec)
            for msg_id in (_MSG_ATTITUDE, _MSG_ATTITUDE_TARGET):
                m.mav.command_long_send(m.target_system, m.target_component,
                                        mavutil.mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0, msg_id,
                                        1e6 / _ATTITUDE_HZ, 0, 0, 0, 0, 0)  # fmt: skip
        pm = m if rec is not None else None  # the pauses read MAVLink only when recording
        m.set_mode("GUIDED")
        while not m.motors_armed():
            if time.monotonic() > min(deadline, t0 + 180.0):
                raise StepFailed("arming in GUIDED: not accepted within 180 s")
            m.arducopter_arm()
            try:
                wait_for(m, "armed", lambda msg: m.motors_armed(), 3.0, children, types="HEARTBEAT")
            except TimedOut:
                m.set_mode("GUIDED")
        steps["armed"] = round(time.monotonic() - t0, 1)
        if rec is not None:
            rec.mark("armed")
        say("fly-check: armed; taking off")
        m.mav.command_long_send(m.target_system, m.target_component, mavutil.mavlink.MAV_CMD_NAV_TAKEOFF,
                                0, 0, 0, 0, 0, 0, 0, _TAKEOFF_M)  # fmt: skip
        up = wait_for(m, f"take-off to {_TAKEOFF_M:g} m", lambda g: g.relative_alt / 1000.0 > _TAKEOFF_M - 0.2, 120.0,
                       children, types="GLOBAL_POSITION_INT", deadline=deadline)  # fmt: skip
        steps["took_off"] = round(time.monotonic() - t0, 1)
        if rec is not None:
            rec.mark("hold_start", up.time_boot_ms / 1000.0)
        pause(2.0, children, pm)
        start = wait_for(m, "heading", lambda g: True, 10.0, children, types="GLOBAL_POSITION_INT", deadline=deadline)
        start_heading = start.hdg / 100.0
        report["start_heading_deg"] = start_heading
        m.mav.command_long_send(m.target_system, m.target_component, mavutil.mavlink.MAV_CMD_CONDITION_YAW,
                                0, _YAW_DEG, 30.0, 1, 1, 0, 0, 0)  # fmt: skip
        if rec is not None:
            rec.mark("yaw_command")
        target = (start_heading + _YAW_DEG) % 360.0

        def turned(g):
            return abs(math.remainder(g.hdg / 100.0 - target, 360.0)) < 5.0

        msg = wait_for(m, f"yaw {_YAW_DEG:g} deg", turned, 60.0, children, types="GLOBAL_POSITION_INT",
                       deadline=deadline)  # fmt: skip
        steps["yawed"] = round(time.monotonic() - t0, 1)
        report["heading_after_yaw_deg"] = msg.hdg / 100.0
        report["altitude_after_yaw_m"] = msg.relative_alt / 1000.0
        pause(2.0, children, pm)
        if rec is not None:
            rec.mark("hold_end")
        m.set_mode("LAND")
        wait_for(m, "landed and disarmed", lambda h: not m.motors_armed(), 180.0, children, types="HEARTBEAT",
                 deadline=deadline)  # fmt: skip
        steps["landed"] = round(time.monotonic() - t0, 1)
        report["passed"] = True
    except StepFailed as exc:
        report["failed_at"] = str(exc)
        say(f"fly-check failed: {exc}")
    finally:
        if rec is not None:
            rec.mark("end")
        if m is not None:
            m.close()
        stop_child(ap)
        # ArduPilot started its physics only once MAVLink was up: only then has the bridge a flight to end
        finish_bridge(bridge, had_peer=m is not None, timeout_s=sitl.timeout_s + SAVE_S)
        for f in logs.values():
            f.close()
        report["wall_s"] = round(time.monotonic() - t0, 1)
        report["ardupilot_tail"] = (work / "ardupilot.log").read_text(errors="replace").splitlines()[-8:]
        report["bridge_tail"] = (work / "bridge.log").read_text(errors="replace").splitlines()[-4:]
    report.update(_truth(out))
    if rec is not None:
        report["metrics"] = flight_metrics(rec.attitude, rec.target, rec.position, rec.marks,
                                           report.get("start_heading_deg"))  # fmt: skip
        report["truth_hold"] = truth_hold(out, scenario.vehicle.rotor.speed_max_radps)
    if report["passed"]:
        say(f"fly-check passed in {report['wall_s']} s (wall); the flight is in {out}")
    shutil.rmtree(run_dir, ignore_errors=True)
    if work not in out.parents:
        shutil.rmtree(work, ignore_errors=True)
    return report


def _truth(out: Path) -> dict:
    """The bridge's TRUE state: largest height, heading change, landing speed, termination."""
    import json

    import numpy as np

    try:
        from ..sim.results import SimResult

        r = SimResult.load(out)
        info = json.loads((out / "sitl.json").read_text())
    except Exception as exc:
        return {"truth": f"no flight log: {exc}"}
    z = r.state[:, 2]
    yaw = np.unwrap(r.euler_rad[:, 2])
    return {
        "truth": {
            "termination_reason": r.termination,
            "max_height_m": float(z.max()),
            "final_height_m": float(z[-1]),
            "yaw_span_deg": float(math.degrees(yaw.max() - yaw.min())),
            "touchdown_speed_mps": r.metrics.get("contact", {}).get("max_touchdown_speed_mps"),
            "frames": info.get("frames"),
            "real_time_factor": info.get("real_time_factor"),
        }
    }


class _Recorder:
    """ArduPilot's samples of a flight, kept as ``pymavlink`` reads them (a ``message_hooks``
    entry), on ArduPilot's boot clock (``time_boot_ms``, s): ``attitude`` and ``target``
    ``(t, roll, pitch, yaw)`` rad, ``position`` ``(t, altitude above home m, heading deg)``, and
    ``marks`` (when each part of the check began, on that clock)."""

    def __init__(self) -> None:
        self.attitude: list[tuple[float, float, float, float]] = []
        self.target: list[tuple[float, float, float, float]] = []
        self.position: list[tuple[float, float, float]] = []
        self.marks: dict[str, float] = {}
        self.now_s = math.nan

    def __call__(self, _mav, msg) -> None:
        ms = getattr(msg, "time_boot_ms", None)
        if ms is None:
            return
        t = ms / 1000.0
        self.now_s = t if not self.now_s >= t else self.now_s
        kind = msg.get_type()
        if kind == "ATTITUDE":
            self.attitude.append((t, msg.roll, msg.pitch, msg.yaw))
        elif kind == "ATTITUDE_TARGET":
            self.target.append((t, *(float(a) for a in euler_from_quat(list(msg.q)))))
        elif kind == "GLOBAL_POSITION_INT":
            self.position.append((t, msg.relative_alt / 1000.0, msg.hdg / 100.0))

    def mark(self, name: str, t: float | None = None) -> None:
        """Note that ``name`` began at ``t`` (default: the latest time read)."""
        self.marks[name] = self.now_s if t is None else t


def _num(x) -> float | None:
    """A finite float for the JSON report, else None."""
    return float(x) if x is not None and math.isfinite(x) else None


def flight_metrics(
    attitude,
    target,
    position,
    marks: dict[str, float],
    start_heading_deg: float | None,
    takeoff_m: float = _TAKEOFF_M,
    yaw_deg: float = _YAW_DEG,
    band_deg: float = _YAW_BAND_DEG,
) -> dict:
    """The flight's tracking metrics from ArduPilot's samples (:data:`ATTITUDE_SOURCE`).

    The window is the hold: from reaching the take-off height (``marks["hold_start"]``) to the
    LAND command (``marks["hold_end"]``); in a check that failed before the LAND command, from
    there (or, below the take-off height, from arming) to the failure (``window``: ``hold``,
    ``hold_to_failure``, ``armed_to_failure``).

    1. roll and pitch error ``e = wrap(target - attitude)``, each attitude sample against the latest
       target at or before it; ``roll_error_rms_deg = sqrt(mean(e_roll^2))``, likewise pitch, and
       ``tilt_error_max_deg = max sqrt(e_roll^2 + e_pitch^2)``;
    2. ``height_error_rms_m = sqrt(mean((h - takeoff_m)^2))``, ``h`` the altitude above home;
    3. heading error after the yaw command ``e_psi = wrap(psi - (psi_0 + yaw_deg))`` (a clockwise
       turn: positive is past the target); ``yaw_overshoot_deg = max(0, max e_psi)``;
    4. ``yaw_settling_s``: from the yaw command to the first sample after which ``|e_psi|`` stays
       within ``band_deg`` to the window's end (None, ``yaw_settled`` false, when the last sample is
       outside it; both None when no turn was commanded).

    Parameters
    ----------
    attitude, target : sequence of (t, roll, pitch, yaw)
        s on ArduPilot's clock, rad.
    position : sequence of (t, altitude m, heading deg)
    marks : dict
        ``armed``, ``hold_start``, ``yaw_command``, ``hold_end``, ``end`` (s, the same clock; the
        ones reached).
    start_heading_deg : float or None
        The heading the turn started from.

    Returns
    -------
    dict
        The metrics (None where there were no samples), the window and the sample counts.
    """
    import numpy as np

    att = np.asarray(attitude, dtype=float).reshape(-1, 4)
    tgt = np.asarray(target, dtype=float).reshape(-1, 4)
    pos = np.asarray(position, dtype=float).reshape(-1, 3)
    held = "hold_start" in marks and "hold_end" in marks
    window = "hold" if held else "hold_to_failure" if "hold_start" in marks else "armed_to_failure"
    start = marks.get("hold_start", marks.get("armed", math.nan))
    end = marks.get("hold_end", marks.get("end", math.nan))
    out: dict = {"window": window, "window_s": [_num(start), _num(end)]}
    a = att[(att[:, 0] >= start) & (att[:, 0] <= end)] if math.isfinite(start) else att[:0]
    j = np.searchsorted(tgt[:, 0], a[:, 0], side="right") - 1
    a, j = a[j >= 0], j[j >= 0]
    e = np.degrees(np.angle(np.exp(1j * (tgt[j, 1:3] - a[:, 1:3]))))
    out["attitude_samples"] = len(a)
    out["roll_error_rms_deg"] = _num(np.sqrt(np.mean(e[:, 0] ** 2))) if len(a) else None
    out["pitch_error_rms_deg"] = _num(np.sqrt(np.mean(e[:, 1] ** 2))) if len(a) else None
    out["tilt_error_max_deg"] = _num(np.max(np.hypot(e[:, 0], e[:, 1]))) if len(a) else None
    h = pos[(pos[:, 0] >= start) & (pos[:, 0] <= end), 1] if math.isfinite(start) else pos[:0, 1]
    out["height_samples"] = len(h)
    out["height_error_rms_m"] = _num(np.sqrt(np.mean((h - takeoff_m) ** 2))) if len(h) else None
    out.update(yaw_overshoot_deg=None, yaw_settling_s=None, yaw_settled=None)
    t_cmd = marks.get("yaw_command")
    if t_cmd is not None and start_heading_deg is not None and held:
        y = att[(att[:, 0] >= t_cmd) & (att[:, 0] <= end)]
        if len(y):
            err = (np.degrees(y[:, 3]) - (start_heading_deg + yaw_deg) + 180.0) % 360.0 - 180.0
            out["yaw_overshoot_deg"] = float(max(0.0, err.max()))
            outside = np.flatnonzero(np.abs(err) > band_deg)
            settled = outside.size == 0 or outside[-1] < len(err) - 1
            out["yaw_settled"] = bool(settled)
            if settled:
                first_in = outside[-1] + 1 if outside.size else 0
                out["yaw_settling_s"] = float(y[first_in, 0] - t_cmd)
    return out


def truth_hold(out: Path, speed_max_radps: float, takeoff_m: float = _TAKEOFF_M) -> dict:
    """The bridge's TRUE state while holding: from the first sample at ``takeoff_m - 0.2`` m or
    higher to the last (when it never got there, while airborne above 0.1 m).

    1. ``height_rms_m``: RMS of the TRUE height minus ``takeoff_m``;
    2. ``roll_std_deg``, ``pitch_std_deg``; ``rate_rms_dps``: RMS of the body roll and pitch rates;
    3. ``rate_peak_hz``: the frequency (above 0.5 Hz) of the largest peak of the roll and pitch
       rates' summed power spectra, the limit cycle's when there is one;
    4. ``motors_at_limit_fraction``: the fraction of samples with a rotor commanded to at least
       99 % of ``speed_max_radps`` or at most 1 % of it;
    5. ``frames_repeated``: the frames ArduPilot sent again for want of a timely reply
       (``sitl.json``'s ``duplicates``, the whole flight's; a loaded machine makes them).
    """
    import numpy as np

    try:
        from ..sim.results import SimResult

        out = Path(out)
        r = SimResult.load(out)
    except Exception as exc:
        return {"error": f"no flight log: {exc}"}
    z = r.state[:, 2]
    up = np.flatnonzero(z >= takeoff_m - 0.2)
    window = "hold"
    if up.size < 2:
        up, window = np.flatnonzero(z > 0.1), "airborne"
    if up.size < 2:
        return {"window": "none", "error": "never airborne"}
    s = slice(up[0], up[-1] + 1)
    t, e, w = r.t_s[s], np.degrees(r.euler_rad[s]), np.degrees(r.state[s, 10:12])
    cmd = r.command[s, :3]
    out_: dict = {"window": window, "duration_s": float(t[-1] - t[0])}
    out_["height_rms_m"] = float(np.sqrt(np.mean((z[s] - takeoff_m) ** 2))) if window == "hold" else None
    out_["roll_std_deg"], out_["pitch_std_deg"] = (float(v) for v in e[:, :2].std(axis=0))
    out_["rate_rms_dps"] = float(np.sqrt(np.mean(w**2)))
    out_["rate_peak_hz"] = None
    if len(t) >= 16:
        dt = float(np.median(np.diff(t)))
        f = np.fft.rfftfreq(len(t), dt)
        power = (np.abs(np.fft.rfft(w - w.mean(axis=0), axis=0)) ** 2).sum(axis=1)
        ok = f > 0.5
        if ok.any():
            out_["rate_peak_hz"] = float(f[ok][np.argmax(power[ok])])
    pinned = (cmd >= 0.99 * speed_max_radps) | (cmd <= 0.01 * speed_max_radps)
    out_["motors_at_limit_fraction"] = float(pinned.any(axis=1).mean())
    try:
        import json

        out_["frames_repeated"] = json.loads((out / "sitl.json").read_text()).get("duplicates")
    except (OSError, ValueError):
        out_["frames_repeated"] = None
    return out_


_COMPARED = (
    ("roll_error_rms_deg", "roll error RMS", "deg"),
    ("pitch_error_rms_deg", "pitch error RMS", "deg"),
    ("height_error_rms_m", "height error RMS", "m"),
    ("yaw_overshoot_deg", "yaw overshoot", "deg"),
    ("yaw_settling_s", "yaw settling", "s"),
)
_STEPS = ("armed", "took_off", "yawed", "landed")


def compare_flights(defaults: dict, designed: dict) -> dict:
    """Per metric (:func:`flight_metrics`), both flights' values and whether the designed gains did
    at least as well: lower or equal; a turn that did not settle is worse than any settling time; a
    metric only one flight measured (the other never got that far) counts for that flight; None when
    neither measured it. And the steps each reached (at least as well: every step the defaults
    reached)."""
    out: dict = {}
    for key, _, _ in _COMPARED:
        a, b = defaults.get("metrics", {}), designed.get("metrics", {})

        def rank(m, key=key):
            if key == "yaw_settling_s" and m.get("yaw_settled") is False:
                return math.inf
            return m.get(key)

        ra, rb = rank(a), rank(b)
        if ra is None and rb is None:
            better = None
        elif rb is None:
            better = False
        elif ra is None:
            better = True
        else:
            better = bool(rb <= ra)
        out[key] = {"defaults": a.get(key), "designed": b.get(key), "designed_at_least_as_good": better}
    sa = [s for s in _STEPS if s in defaults.get("steps", {})]
    sb = [s for s in _STEPS if s in designed.get("steps", {})]
    out["steps_reached"] = {"defaults": sa, "designed": sb, "designed_at_least_as_good": set(sa) <= set(sb)}
    return out


def fly_compare(
    scenario_file: str,
    gains: dict[str, float],
    gains_for: str,
    design: list[str] | tuple[str, ...] = (),
    arducopter: str | None = None,
    out: Path | None = None,
    notify: Callable[[str], None] | None = None,
    timeout_s: float = 400.0,
    instance: int = 0,
) -> dict:
    """Fly the check twice, with ArduPilot's own rate gains and then with ``gains`` (designed on
    ``gains_for``), recording the metrics (:func:`fly_check` with ``metrics``), and compare them
    (:func:`compare_flights`).

    Parameters
    ----------
    scenario_file, arducopter, notify, timeout_s, instance
        As :func:`fly_check` (``timeout_s`` for each flight).
    gains : dict
        The designed ``ATC_RAT_*`` parameters.
    gains_for : str
        The vehicle they were designed on (the ``--gains-for`` value).
    design : sequence of str
        The design's lines (crossover and margins of each axis).
    out : Path, optional
        The flights go to ``out/defaults`` and ``out/designed`` (default: temporary directories).

    Returns
    -------
    dict
        ``flights`` (``defaults``, ``designed``: each flight's report), ``comparison``, ``design``,
        ``designed_gains``, ``attitude_source``, ``wall_s`` (both flights), ``passed`` (the flight
        with the designed gains reached every step).
    """
    say = notify or (lambda text: None)
    t0 = time.monotonic()
    flights = {}
    for i, (name, g) in enumerate((("defaults", None), ("designed", gains)), start=1):
        say(f"fly-check {i}/2: " + ("ArduPilot's own rate gains" if g is None else f"gains designed on {gains_for}"))
        note = [] if g is None else [f"rate-loop gains designed on {gains_for}", *design]
        flights[name] = fly_check(scenario_file, arducopter, None if out is None else Path(out) / name, notify,
                                  timeout_s, instance, rate_gains=g, gains_note=note, metrics=True)  # fmt: skip
    return {
        "scenario": scenario_file,
        "gains_for": gains_for,
        "design": list(design),
        "designed_gains": dict(gains),
        "attitude_source": ATTITUDE_SOURCE,
        "passed": bool(flights["designed"]["passed"]),
        "wall_s": round(time.monotonic() - t0, 1),
        "comparison": compare_flights(flights["defaults"], flights["designed"]),
        "flights": flights,
    }


def comparison_lines(report: dict) -> list[str]:
    """A side-by-side table of :func:`fly_compare`'s report, one line a metric."""

    def text(v, unit):
        if v is None:
            return "-"
        if isinstance(v, list):
            return ",".join(v) or "none"
        return f"{v:.3g} {unit}"

    c = report["comparison"]
    lines = [f"{'':22s} {'ArduPilot defaults':>22s} {'designed (' + report['gains_for'] + ')':>26s}  at least as good"]
    rows = [*_COMPARED, ("steps_reached", "steps reached", "")]
    for key, label, unit in rows:
        r = c[key]
        verdict = {True: "yes", False: "NO", None: "-"}[r["designed_at_least_as_good"]]
        lines.append(f"{label:22s} {text(r['defaults'], unit):>22s} {text(r['designed'], unit):>26s}  {verdict}")
    for name in ("defaults", "designed"):
        f = report["flights"][name]
        th = f.get("truth_hold", {})
        lines.append(
            f"{name}: {'passed' if f['passed'] else 'failed: ' + str(f.get('failed_at'))}; TRUE ({th.get('window')}): "
            f"rate RMS {text(th.get('rate_rms_dps'), 'deg/s')}, peak {text(th.get('rate_peak_hz'), 'Hz')}, motors at "
            f"a limit {text(th.get('motors_at_limit_fraction'), '')}, {th.get('frames_repeated')} frames repeated; "
            f"metrics window {f['metrics']['window']}"
        )
    return lines
