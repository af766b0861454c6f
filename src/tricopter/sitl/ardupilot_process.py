"""ArduCopter and the bridge as child processes, and the MAVLink waits that watch them: the
machinery that ``tricopter sitl fly-check`` (:mod:`tricopter.sitl.fly_check`) and ``tricopter sitl
fly-sysid`` (:mod:`tricopter.sitl.fly_sysid`) share.

- :func:`find_arducopter`: the ArduCopter SITL program (``--arducopter``, ``$ARDUPILOT_SITL``,
  ``PATH``), checked before anything starts;
- :func:`start_children`: ArduPilot (``arducopter --model JSON:127.0.0.1 -I N``, in its own run
  directory) and the bridge (``tricopter sitl SCENARIO --instance N``), each in its own session with
  its output in a log file;
- every wait (``connect_mavlink``, ``wait_serving``, ``wait_for``, ``pause``) checks both children
  (``check_alive``): one that dies ends the flight at once with its exit status or signal and its last
  lines (``StepFailed``);
- ``stop_child`` ends a child and what it started; ``finish_bridge`` lets the bridge end by itself
  (``peer_timeout``) and save its flight.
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
import time
from dataclasses import dataclass
from pathlib import Path
from typing import IO

from ..errors import TricopterError

__all__ = [
    "MAVLINK_PORT",
    "SAVE_S",
    "Child",
    "StepFailed",
    "TimedOut",
    "check_alive",
    "connect_mavlink",
    "find_arducopter",
    "finish_bridge",
    "log_tail",
    "pause",
    "start_children",
    "stop_child",
    "wait_for",
    "wait_serving",
]

SAVE_S = 120.0
"""How long the bridge may take to save the flight once ArduPilot is silent (a few seconds; its
saving is bounded), before it is stopped: a signal while it saves would lose the flight."""
MAVLINK_PORT = 5760
"""ArduPilot's MAVLink (SERIAL0) on TCP ``5760 + 10 N`` for ``-I N``."""


class StepFailed(Exception):
    """A step of the flight not reached (the message says why). Control flow inside a flight: the
    flights (``fly_check``, ``fly_sysid``) catch it and report it as ``failed_at``; it never reaches
    a user, so it is not one of :mod:`tricopter.errors`."""


class TimedOut(StepFailed):
    """A wait's deadline passed (a step may try again; a child's death is never retried)."""


@dataclass
class Child:
    """A started program: its name in messages, its process, its log file and when it started
    (monotonic s)."""

    name: str
    proc: subprocess.Popen
    log: Path
    started_s: float


def log_tail(path: Path, n: int) -> list[str]:
    """The last ``n`` non-blank lines of a log file (none when it cannot be read)."""
    try:
        return [line for line in path.read_text(errors="replace").splitlines() if line.strip()][-n:]
    except OSError:
        return []


def check_alive(children: list[Child]) -> None:
    """Raise :class:`StepFailed` naming the first child that has ended: its status or signal and its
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
        tail = log_tail(c.log, 4)
        raise StepFailed(
            f"{c.name} {how} {time.monotonic() - c.started_s:.1f} s after it started; its last lines: "
            + (" | ".join(tail) if tail else "(it wrote none)")
        )


def pause(seconds: float, children: list[Child], m=None) -> None:
    """Sleep, watching the children; with ``m``, read its messages meanwhile (a recorder sees them)."""
    end = time.monotonic() + seconds
    while (left := end - time.monotonic()) > 0:
        check_alive(children)
        if m is None:
            time.sleep(min(0.1, left))
        else:
            m.recv_match(blocking=True, timeout=min(0.1, left))


def connect_mavlink(port: int, deadline_s: float, children: list[Child], attempt_s: int = 5):
    """ArduPilot's MAVLink connection once it has sent a heartbeat: each connection waits
    ``attempt_s`` for one before it is closed and made again, until ``deadline_s``."""
    from pymavlink import mavutil

    end = time.monotonic() + deadline_s
    while True:
        check_alive(children)
        m = None
        try:  # one attempt (pymavlink's own retries sleep for seconds, blind to the children)
            m = mavutil.mavlink_connection(f"tcp:127.0.0.1:{port}", source_system=255, autoreconnect=False,
                                           retries=0)  # fmt: skip
            for _ in range(attempt_s):
                if m.wait_heartbeat(timeout=1) is not None:
                    return m
                check_alive(children)
        except OSError:
            pass
        if m is not None:
            m.close()  # ArduPilot's port serves one client
        if time.monotonic() > end:
            raise StepFailed(f"no MAVLink heartbeat on tcp:127.0.0.1:{port} within {deadline_s:g} s")
        pause(0.5, children)


def wait_serving(log: Path, timeout_s: float, children: list[Child]) -> None:
    """Wait until the bridge's log says it serves (its warm-up done), watching the children."""
    end = time.monotonic() + timeout_s
    while "serving" not in "".join(log_tail(log, 4)):
        if time.monotonic() > end:
            raise StepFailed(f"the bridge did not start serving within {timeout_s:g} s")
        pause(0.2, children)


def wait_for(m, what: str, test, timeout_s: float, children, types=None, deadline: float = math.inf):
    """The first MAVLink message (of ``types``) for which ``test`` holds, watching the children;
    :class:`TimedOut` naming ``what`` after ``timeout_s`` (wall) or at ``deadline``."""
    end = min(time.monotonic() + timeout_s, deadline)
    while time.monotonic() < end:
        check_alive(children)
        msg = m.recv_match(type=types, blocking=True, timeout=0.5)
        if msg is not None and test(msg):
            return msg
    raise TimedOut(f"{what}: not within {timeout_s:g} s (wall) or the check's overall limit")


def stop_child(proc, grace_s: float = 10.0) -> None:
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


def finish_bridge(proc, had_peer: bool, timeout_s: float) -> None:
    """Let the bridge end by itself once ArduPilot is silent (``peer_timeout`` after ``timeout_s``)
    when ArduPilot had started its physics; otherwise, or when it does not end in time, stop it
    (SIGTERM: it saves what it has; its saving is bounded) and kill it if that does not end it."""
    if had_peer:
        with contextlib.suppress(subprocess.TimeoutExpired):
            proc.wait(timeout=timeout_s)
    stop_child(proc, grace_s=SAVE_S)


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


def start_children(
    binary: str,
    defaults: list[str],
    speedup: float,
    instance: int,
    scenario_file: str,
    out: Path,
    work: Path,
    wipe: bool = False,
) -> tuple[subprocess.Popen, subprocess.Popen, list[Child], dict[str, IO[str]]]:
    """Start ArduPilot, then the bridge, each in its own session, their output in
    ``work/ardupilot.log`` and ``work/bridge.log``.

    ArduPilot starts first: it waits for a MAVLink client before its physics, and a program that
    fails to start starts nothing.

    Parameters
    ----------
    binary : str
        The ArduCopter SITL program (:func:`find_arducopter`).
    defaults : list of str
        Its ``--defaults`` parameter files, in order.
    speedup : float
        Its ``--speedup``.
    instance : int
        Its ``-I`` and the bridge's ``--instance``.
    scenario_file : str
        The scenario the bridge serves.
    out : Path
        Where the bridge saves the flight.
    work : Path
        The directory for the logs and ArduPilot's run directory ``work/ardupilot`` (its
        ``eeprom.bin`` and ``logs/``), created here.
    wipe : bool
        Start ArduPilot with ``-w`` (its parameters wiped to the defaults' at boot).

    Returns
    -------
    tuple
        ``(arducopter, bridge, children, logs)``: the two processes, the children as every wait
        watches them, and the open log files (the caller closes them).

    Raises
    ------
    TricopterError
        ArduPilot or the bridge cannot be started (nothing is left running; the logs are closed).
    """
    logs = {name: open(work / f"{name}.log", "w") for name in ("bridge", "ardupilot")}
    run_dir = work / "ardupilot"
    run_dir.mkdir()
    try:
        ap = subprocess.Popen(
            [binary, "--model", "JSON:127.0.0.1", "--speedup", f"{speedup:g}", f"-I{instance}",
             *(["-w"] if wipe else []), "--defaults", ",".join(defaults)],
            cwd=run_dir, stdout=logs["ardupilot"], stderr=subprocess.STDOUT, start_new_session=True,
        )  # fmt: skip
    except OSError as exc:
        for f in logs.values():
            f.close()
        raise TricopterError(f"the ArduCopter program {binary}: cannot start it: {exc.strerror or exc}") from None
    started = time.monotonic()
    try:
        bridge = subprocess.Popen(
            [sys.executable, "-m", "tricopter", "sitl", scenario_file, "--out", str(out), "--quiet",
             "--instance", str(instance)],
            stdout=logs["bridge"], stderr=subprocess.STDOUT, start_new_session=True,
        )  # fmt: skip
    except OSError as exc:  # (no memory or no processes left): ArduPilot is not left running alone
        stop_child(ap)
        for f in logs.values():
            f.close()
        raise TricopterError(
            f"the bridge ({sys.executable} -m tricopter sitl): cannot start it: {exc.strerror or exc}"
        ) from None
    children = [
        Child("arducopter", ap, work / "ardupilot.log", started),
        Child("the bridge", bridge, work / "bridge.log", time.monotonic()),
    ]
    return ap, bridge, children, logs
