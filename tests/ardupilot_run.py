"""The real ArduCopter SITL in the tests: whether it can fly here, and a ``tricopter sitl``
command run in a private loopback-only network namespace with its JSON report."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
ARDUPILOT = os.environ.get("ARDUPILOT_SITL")
"""The arducopter SITL program (CI sets it), or None."""

needs_ardupilot = pytest.mark.skipif(
    not ARDUPILOT or shutil.which("unshare") is None,
    reason="set ARDUPILOT_SITL to an arducopter SITL binary to fly ArduPilot"
    if not ARDUPILOT
    else "needs unshare for a loopback-only network namespace",
)
"""Skip a test that flies ArduPilot where it cannot, saying why."""


def tricopter_in_netns(args: list[str], timeout_s: float) -> tuple[subprocess.CompletedProcess, dict]:
    """``python -m tricopter ARGS --arducopter $ARDUPILOT_SITL`` from the repository's root inside
    ``unshare -rn`` (loopback up, nothing else reachable): the finished process and the JSON
    report it printed last on stdout."""
    command = " ".join([sys.executable, "-m", "tricopter", *map(str, args), "--arducopter", str(ARDUPILOT)])
    script = f"ip link set lo up && cd {ROOT} && {command}"
    done = subprocess.run(["unshare", "-rn", "bash", "-c", script], capture_output=True, text=True, timeout=timeout_s)
    start = done.stdout.find("{")
    assert start >= 0, (done.returncode, done.stdout[-2000:], done.stderr[-2000:])
    return done, json.loads(done.stdout[start:])
