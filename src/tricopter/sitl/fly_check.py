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
"""

from __future__ import annotations

import contextlib
import math
import os
import shutil
import signal
import stat
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from ..errors import TricopterError

__all__ = ["find_arducopter", "fly_check"]

_SPEEDUP = 5
_TAKEOFF_M = 5.0
_YAW_DEG = 90.0


_SAVE_S = 120.0
"""How long the bridge may take to save the flight once ArduPilot is silent (a few seconds; its
saving is bounded), before it is stopped: a signal while it saves would lose the flight."""
_MAVLINK_PORT = 5760
"""ArduPilot's MAVLink (SERIAL0) on TCP ``5760 + 10 N`` for ``-I N``."""


class _Step(Exception):
    """A step of the check not reached (the message says why)."""


class _TimedOut(_Step):
    """A wait's deadline passed (a step may try again; a child's death is never retried)."""


@dataclass
class _Child:
    name: str
    proc: subprocess.Popen
    log: Path
    started_s: float


def _tail(path: Path, n: int) -> list[str]:
    try:
        return [line for line in path.read_text(errors="replace").splitlines() if line.strip()][-n:]
    except OSError:
        return []


def _alive(children: list[_Child]) -> None:
    """Raise :class:`_Step` naming the first child that has ended: its status or signal and its
    last lines."""
    for c in children:
        code = c.proc.poll()
        if code is None:
            continue
        if code < 0:
            try:
                how = f"was killed by signal {signal.Signals(-code).name}"
            except ValueError:
                how = f"was killed by signal {-code}"
        else:
            how = f"exited with status {code}"
        tail = _tail(c.log, 4)
        raise _Step(
            f"{c.name} {how} {time.monotonic() - c.started_s:.1f} s after it started; its last lines: "
            + (" | ".join(tail) if tail else "(it wrote none)")
        )


def _pause(seconds: float, children: list[_Child]) -> None:
    """Sleep, watching the children."""
    end = time.monotonic() + seconds
    while (left := end - time.monotonic()) > 0:
        _alive(children)
        time.sleep(min(0.1, left))


def _mavlink(port: int, deadline_s: float, children: list[_Child]):
    from pymavlink import mavutil

    end = time.monotonic() + deadline_s
    while True:
        _alive(children)
        m = None
        try:  # one attempt (pymavlink's own retries sleep for seconds, blind to the children)
            m = mavutil.mavlink_connection(f"tcp:127.0.0.1:{port}", source_system=255, autoreconnect=False,
                                           retries=0)  # fmt: skip
            for _ in range(5):
                if m.wait_heartbeat(timeout=1) is not None:
                    return m
                _alive(children)
        except OSError:
            pass
        if m is not None:
            m.close()  # ArduPilot's port serves one client
        if time.monotonic() > end:
            raise _Step(f"no MAVLink heartbeat on tcp:127.0.0.1:{port} within {deadline_s:g} s")
        _pause(0.5, children)


def _wait(m, what: str, test, timeout_s: float, children, types=None, deadline: float = math.inf):
    end = min(time.monotonic() + timeout_s, deadline)
    while time.monotonic() < end:
        _alive(children)
        msg = m.recv_match(type=types, blocking=True, timeout=0.5)
        if msg is not None and test(msg):
            return msg
    raise _TimedOut(f"{what}: not within {timeout_s:g} s (wall) or the check's overall limit")


def _stop(proc, grace_s: float = 10.0) -> None:
    """End a child and everything it started (its own session): SIGTERM, then SIGKILL after
    ``grace_s``."""
    if proc.poll() is None:
        try:
            os.killpg(proc.pid, signal.SIGTERM)
            proc.wait(timeout=grace_s)
        except (ProcessLookupError, subprocess.TimeoutExpired):
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()


def _finish_bridge(proc, had_peer: bool, timeout_s: float) -> None:
    """Let the bridge end by itself once ArduPilot is silent (``peer_timeout`` after ``timeout_s``)
    when ArduPilot had started its physics; otherwise, or when it does not end in time, stop it
    (SIGTERM: it saves what it has; its saving is bounded) and kill it if that does not end it."""
    if had_peer:
        with contextlib.suppress(subprocess.TimeoutExpired):
            proc.wait(timeout=timeout_s)
    _stop(proc, grace_s=_SAVE_S)


def find_arducopter(arducopter: str | None = None) -> Path:
    """The ArduCopter SITL program to start: ``arducopter`` (a path, or a name looked up on
    ``PATH``), else ``$ARDUPILOT_SITL``, else ``arducopter`` on ``PATH``.

    Raises
    ------
    TricopterError
        Naming where it looked (the option, the variable, ``PATH``) and why the program cannot be
        started: missing, a directory, not a regular file, not executable, neither an ELF
        executable nor a ``#!`` script.
    """
    if arducopter is not None:
        if not arducopter.strip():
            raise TricopterError(f"--arducopter must name a program, got {arducopter!r}")
        return _checked_program(arducopter, f"--arducopter {arducopter}")
    env = os.environ.get("ARDUPILOT_SITL")
    if env is not None:
        if not env.strip():
            raise TricopterError(
                "ARDUPILOT_SITL is set but empty: set it to the arducopter SITL program, or give --arducopter PATH"
            )
        return _checked_program(env, f"ARDUPILOT_SITL={env}")
    found = shutil.which("arducopter")
    if found is None:
        raise TricopterError(
            "no ArduCopter SITL program: --arducopter is not given, ARDUPILOT_SITL is not set and there is no "
            f"'arducopter' on PATH ({os.environ.get('PATH', '')}); build one (docs/sitl.md) and give "
            "--arducopter PATH"
        )
    return _checked_program(found, f"'arducopter' on PATH ({found})")


def _checked_program(text: str, label: str) -> Path:
    """``text`` as a program this system can start, or a TricopterError starting with ``label``."""
    if "\x00" in text:
        raise TricopterError(f"{label!r} is not a usable path: it holds a NUL character")
    p = Path(text)
    if os.sep not in text and not p.exists():  # a bare name: where a shell would look
        found = shutil.which(text)
        if found is None:
            raise TricopterError(
                f"{label}: no such file here, and not on PATH ({os.environ.get('PATH', '')}); give its path"
            )
        p = Path(found)
    try:
        st = p.stat()
    except FileNotFoundError:
        raise TricopterError(f"{label} does not exist") from None
    except OSError as exc:
        raise TricopterError(f"{label}: cannot use it: {exc.strerror or exc}") from None
    if stat.S_ISDIR(st.st_mode):
        raise TricopterError(f"{label} is a directory, not a program (the SITL build's is build/sitl/bin/arducopter)")
    if not stat.S_ISREG(st.st_mode):
        raise TricopterError(f"{label} is not a regular file ({stat.filemode(st.st_mode)}), not a program")
    if not os.access(p, os.X_OK):
        raise TricopterError(f"{label} is not executable (mode {stat.filemode(st.st_mode)}): chmod +x it")
    try:
        with open(p, "rb") as f:
            head = f.read(4)
    except OSError:
        head = None  # executable but unreadable: starting it will tell
    if head is not None and head != b"\x7fELF" and not head.startswith(b"#!"):
        raise TricopterError(
            f"{label} is not a program this system can start (neither an ELF executable nor a '#!' script)"
        )
    return p.resolve()


def fly_check(
    scenario_file: str,
    arducopter: str | None = None,
    out: Path | None = None,
    notify: Callable[[str], None] | None = None,
    timeout_s: float = 400.0,
    instance: int = 0,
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

    Returns
    -------
    dict
        The report: ``passed``, the steps reached, ArduPilot's and the bridge's numbers, and
        ``failed_at`` (why) when it did not pass.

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
    parm.write_text(format_params(ardupilot_params(scenario.vehicle, sitl), scenario_file))
    defaults = [str(parm)]
    base = Path(binary).parent / "copter.parm"
    if base.is_file():
        defaults.insert(0, str(base))
    report: dict = {"scenario": scenario_file, "arducopter": binary, "out": str(out), "steps": {}, "passed": False}
    logs = {name: open(work / f"{name}.log", "w") for name in ("bridge", "ardupilot")}
    run_dir = work / "ardupilot"
    run_dir.mkdir()
    try:  # ArduPilot first: it waits for MAVLink before its physics, and a program that fails to start starts nothing
        ap = subprocess.Popen(
            [binary, "--model", "JSON:127.0.0.1", "--speedup", str(_SPEEDUP), f"-I{instance}",
             "--defaults", ",".join(defaults)],
            cwd=run_dir, stdout=logs["ardupilot"], stderr=subprocess.STDOUT, start_new_session=True,
        )  # fmt: skip
    except OSError as exc:
        for f in logs.values():
            f.close()
        shutil.rmtree(work, ignore_errors=True)
        raise TricopterError(f"the ArduCopter program {binary}: cannot start it: {exc.strerror or exc}") from None
    started = time.monotonic()
    bridge = subprocess.Popen(
        [sys.executable, "-m", "tricopter", "sitl", scenario_file, "--out", str(out), "--quiet",
         "--instance", str(instance)],
        stdout=logs["bridge"], stderr=subprocess.STDOUT, start_new_session=True,
    )  # fmt: skip
    children = [
        _Child("arducopter", ap, work / "ardupilot.log", started),
        _Child("the bridge", bridge, work / "bridge.log", time.monotonic()),
    ]
    t0 = time.monotonic()
    deadline = t0 + timeout_s
    steps = report["steps"]
    m = None
    try:
        m = _mavlink(_MAVLINK_PORT + 10 * instance, 60.0, children)
        say("fly-check: MAVLink connected; waiting for the EKF to align")
        m.mav.request_data_stream_send(m.target_system, m.target_component, mavutil.mavlink.MAV_DATA_STREAM_ALL, 10, 1)
        m.set_mode("GUIDED")
        while not m.motors_armed():
            if time.monotonic() > min(deadline, t0 + 180.0):
                raise _Step("arming in GUIDED: not accepted within 180 s")
            m.arducopter_arm()
            try:
                _wait(m, "armed", lambda msg: m.motors_armed(), 3.0, children, types="HEARTBEAT")
            except _TimedOut:
                m.set_mode("GUIDED")
        steps["armed"] = round(time.monotonic() - t0, 1)
        say("fly-check: armed; taking off")
        m.mav.command_long_send(m.target_system, m.target_component, mavutil.mavlink.MAV_CMD_NAV_TAKEOFF,
                                0, 0, 0, 0, 0, 0, 0, _TAKEOFF_M)  # fmt: skip
        _wait(m, f"take-off to {_TAKEOFF_M:g} m", lambda g: g.relative_alt / 1000.0 > _TAKEOFF_M - 0.2, 120.0,
              children, types="GLOBAL_POSITION_INT", deadline=deadline)  # fmt: skip
        steps["took_off"] = round(time.monotonic() - t0, 1)
        _pause(2.0, children)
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
        _pause(2.0, children)
        m.set_mode("LAND")
        _wait(m, "landed and disarmed", lambda h: not m.motors_armed(), 180.0, children, types="HEARTBEAT",
              deadline=deadline)  # fmt: skip
        steps["landed"] = round(time.monotonic() - t0, 1)
        report["passed"] = True
    except _Step as exc:
        report["failed_at"] = str(exc)
        say(f"fly-check failed: {exc}")
    finally:
        if m is not None:
            m.close()
        _stop(ap)
        # ArduPilot started its physics only once MAVLink was up: only then has the bridge a flight to end
        _finish_bridge(bridge, had_peer=m is not None, timeout_s=sitl.timeout_s + _SAVE_S)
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
