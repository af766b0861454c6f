"""``tricopter sitl fly-check``: a real ArduCopter flies the bridge: arm, take off, yaw, land.

It writes the vehicle's parameters (:mod:`tricopter.sitl.params`), starts the bridge
(``tricopter sitl SCENARIO``) and ArduPilot (``arducopter --model JSON:127.0.0.1``, the binary
from ``--arducopter`` or ``$ARDUPILOT_SITL``) as child processes on loopback, and over MAVLink
(``pymavlink``, TCP 5760): waits until ArduPilot can arm in GUIDED (its EKF aligns about 30–40 s of
simulated time after the physics starts answering), arms, takes off to 5 m, turns 90° clockwise,
lands and waits for the disarm. Each step has a deadline; the report says which were reached,
with ArduPilot's own altitude and heading and the bridge's TRUE state from its log. Run it in a
private network namespace when the machine must not be reached (``unshare -rn``; the tests do).
"""

from __future__ import annotations

import contextlib
import math
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

__all__ = ["fly_check"]

_SPEEDUP = 5
_TAKEOFF_M = 5.0
_YAW_DEG = 90.0


class _Step(Exception):
    pass


def _alive(children) -> None:
    for name, proc in children:
        if proc.poll() is not None:
            raise _Step(f"{name} exited (status {proc.returncode})")


def _mavlink(port: int, deadline_s: float, children):
    from pymavlink import mavutil

    end = time.monotonic() + deadline_s
    while True:
        _alive(children)
        m = None
        try:
            m = mavutil.mavlink_connection(f"tcp:127.0.0.1:{port}", source_system=255, autoreconnect=False)
            if m.wait_heartbeat(timeout=5) is not None:
                return m
        except OSError:
            pass
        if m is not None:
            m.close()  # ArduPilot's port serves one client
        if time.monotonic() > end:
            raise _Step(f"no MAVLink heartbeat on tcp:127.0.0.1:{port} within {deadline_s:g} s")
        time.sleep(0.5)


def _wait(m, what: str, test, timeout_s: float, children, types=None, deadline: float = math.inf):
    end = min(time.monotonic() + timeout_s, deadline)
    while time.monotonic() < end:
        _alive(children)
        msg = m.recv_match(type=types, blocking=True, timeout=0.5)
        if msg is not None and test(msg):
            return msg
    raise _Step(f"{what}: not within {timeout_s:g} s (wall) or the check's overall limit")


def _stop(proc) -> None:
    """End a child and everything it started (its own session)."""
    if proc.poll() is None:
        try:
            os.killpg(proc.pid, signal.SIGTERM)
            proc.wait(timeout=10)
        except (ProcessLookupError, subprocess.TimeoutExpired):
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()


def fly_check(
    scenario_file: str,
    arducopter: str | None = None,
    out: Path | None = None,
    notify: Callable[[str], None] | None = None,
    timeout_s: float = 400.0,
) -> dict:
    """Fly the check (see the module docstring) within ``timeout_s`` of wall time; the report as
    a dict (``passed``, the steps reached, ArduPilot's and the bridge's numbers). Raises
    ``FileNotFoundError`` without an ArduPilot binary."""
    from pymavlink import mavutil

    from ..sim.sitl_table import SitlConfig
    from .params import ardupilot_params, format_params
    from .serve import load_sitl_scenario

    say = notify or (lambda text: None)
    binary = arducopter or os.environ.get("ARDUPILOT_SITL")
    if not binary or not Path(binary).is_file():
        raise FileNotFoundError(f"no arducopter binary: give --arducopter or set ARDUPILOT_SITL (got {binary!r})")
    binary = str(Path(binary).resolve())
    scenario = load_sitl_scenario(scenario_file)
    work = Path(tempfile.mkdtemp(prefix="tricopter-sitl-"))
    out = Path(out) if out is not None else work / "flight"
    parm = work / "vehicle.parm"
    parm.write_text(format_params(ardupilot_params(scenario.vehicle, scenario.sitl or SitlConfig()), scenario_file))
    defaults = [str(parm)]
    base = Path(binary).parent / "copter.parm"
    if base.is_file():
        defaults.insert(0, str(base))
    report: dict = {"scenario": scenario_file, "arducopter": binary, "out": str(out), "steps": {}, "passed": False}
    logs = {name: open(work / f"{name}.log", "w") for name in ("bridge", "ardupilot")}
    bridge = subprocess.Popen(
        [sys.executable, "-m", "tricopter", "sitl", scenario_file, "--out", str(out), "--quiet"],
        stdout=logs["bridge"], stderr=subprocess.STDOUT, start_new_session=True,
    )  # fmt: skip
    run_dir = work / "ardupilot"
    run_dir.mkdir()
    ap = subprocess.Popen(
        [binary, "--model", "JSON:127.0.0.1", "--speedup", str(_SPEEDUP), "-I0", "--defaults", ",".join(defaults)],
        cwd=run_dir, stdout=logs["ardupilot"], stderr=subprocess.STDOUT, start_new_session=True,
    )  # fmt: skip
    children = [("the bridge", bridge), ("arducopter", ap)]
    t0 = time.monotonic()
    deadline = t0 + timeout_s
    steps = report["steps"]
    m = None
    try:
        m = _mavlink(5760, 60.0, children)
        say("fly-check: MAVLink connected; waiting for the EKF to align")
        m.mav.request_data_stream_send(m.target_system, m.target_component, mavutil.mavlink.MAV_DATA_STREAM_ALL, 10, 1)
        m.set_mode("GUIDED")
        while not m.motors_armed():
            if time.monotonic() > min(deadline, t0 + 180.0):
                raise _Step("arming in GUIDED: not accepted within 180 s")
            m.arducopter_arm()
            try:
                _wait(m, "armed", lambda msg: m.motors_armed(), 3.0, children, types="HEARTBEAT")
            except _Step:
                m.set_mode("GUIDED")
        steps["armed"] = round(time.monotonic() - t0, 1)
        say("fly-check: armed; taking off")
        m.mav.command_long_send(m.target_system, m.target_component, mavutil.mavlink.MAV_CMD_NAV_TAKEOFF,
                                0, 0, 0, 0, 0, 0, 0, _TAKEOFF_M)  # fmt: skip
        _wait(m, f"take-off to {_TAKEOFF_M:g} m", lambda g: g.relative_alt / 1000.0 > _TAKEOFF_M - 0.2, 120.0,
              children, types="GLOBAL_POSITION_INT", deadline=deadline)  # fmt: skip
        steps["took_off"] = round(time.monotonic() - t0, 1)
        time.sleep(2.0)
        start = _wait(m, "heading", lambda g: True, 10.0, children, types="GLOBAL_POSITION_INT", deadline=deadline)
        start_heading = start.hdg / 100.0
        report["start_heading_deg"] = start_heading
        m.mav.command_long_send(m.target_system, m.target_component, mavutil.mavlink.MAV_CMD_CONDITION_YAW,
                                0, _YAW_DEG, 30.0, 1, 1, 0, 0, 0)  # fmt: skip
        target = (start_heading + _YAW_DEG) % 360.0

        def turned(g):
            return abs(math.remainder(g.hdg / 100.0 - target, 360.0)) < 5.0

        msg = _wait(m, f"yaw {_YAW_DEG:g} deg", turned, 60.0, children, types="GLOBAL_POSITION_INT", deadline=deadline)
        steps["yawed"] = round(time.monotonic() - t0, 1)
        report["heading_after_yaw_deg"] = msg.hdg / 100.0
        report["altitude_after_yaw_m"] = msg.relative_alt / 1000.0
        time.sleep(2.0)
        m.set_mode("LAND")
        _wait(m, "landed and disarmed", lambda h: not m.motors_armed(), 180.0, children, types="HEARTBEAT",
              deadline=deadline)  # fmt: skip
        steps["landed"] = round(time.monotonic() - t0, 1)
        report["passed"] = True
    except _Step as exc:
        report["failed_at"] = str(exc)
    finally:
        if m is not None:
            m.close()
        _stop(ap)
        try:  # the bridge ends by itself once ArduPilot is silent (peer_timeout) and saves the flight
            bridge.wait(timeout=60)
        except subprocess.TimeoutExpired:
            _stop(bridge)
        for f in logs.values():
            f.close()
        report["wall_s"] = round(time.monotonic() - t0, 1)
        report["ardupilot_tail"] = (work / "ardupilot.log").read_text(errors="replace").splitlines()[-8:]
        report["bridge_tail"] = (work / "bridge.log").read_text(errors="replace").splitlines()[-4:]
    report.update(_truth(out))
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
