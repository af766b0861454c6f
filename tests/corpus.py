"""The harness of the bad-input corpora: tables changed one key at a time, files written, the
command line run in this process, and the directory compared before and after."""

from __future__ import annotations

import copy
from pathlib import Path

import tomli_w

from tricopter.cli import main


def set_key(table: dict, dotted: str, value) -> dict:
    """A copy of ``table`` with ``dotted`` (``a.b[0].c``) set (or deleted when value is ``...``)."""
    out = copy.deepcopy(table)
    node = out
    parts = dotted.replace("]", "").replace("[", ".").split(".")
    for part in parts[:-1]:
        node = node[int(part)] if isinstance(node, list) else node.setdefault(part, {})
    last = parts[-1]
    if value is ...:
        del node[int(last) if isinstance(node, list) else last]
    elif isinstance(node, list):
        node[int(last)] = value
    else:
        node[last] = value
    return out


def changed(table: dict, change: dict) -> dict:
    """``table`` with every ``{dotted key: value}`` of ``change`` applied (:func:`set_key`)."""
    for key, value in change.items():
        table = set_key(table, key, value)
    return table


def write(path: Path, content) -> Path:
    """Write a table as TOML, bytes as they are, or text; the path."""
    if isinstance(content, dict):
        path.write_bytes(tomli_w.dumps(content).encode())
    elif isinstance(content, bytes):
        path.write_bytes(content)
    else:
        path.write_text(content)
    return path


def files(root: Path) -> set[str]:
    """Every path below ``root``, relative to it."""
    return {str(p.relative_to(root)) for p in root.rglob("*")}


def cli(argv, tmp: Path, monkeypatch, capsys) -> tuple[int, str, str]:
    """Run the command line in ``tmp``: ``(exit status, stdout, stderr)``."""
    monkeypatch.chdir(tmp)
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse's own usage errors
        code = exc.code
    out, err = capsys.readouterr()
    return code, out, err


def assert_refused(code: int, err: str, needles, before: set[str], tmp: Path) -> None:
    """Exit 2, no traceback, every needle in the message, and nothing written below ``tmp``."""
    assert code == 2, err
    assert "Traceback" not in err and "internal error" not in err, err
    for needle in needles:
        assert needle in err, (needle, err)
    assert files(tmp) == before, sorted(files(tmp) ^ before)


SITL_SCENARIO = {
    "description": "an ArduPilot-only scenario",
    "duration_s": 60.0,
    "dt_s": 0.001,
    "control_rate_hz": 1000,
    "seed": 1,
    "mount": "free",
    "vehicle": {"preset": "generic_y3"},
    "initial": {
        "position_m": [0.0, 0.0, 0.0],
        "actuators": "explicit",
        "omega_radps": [0.0, 0.0, 0.0],
        "tilt_deg": 0.0,
    },
    "sitl": {"timeout_s": 0.5, "wait_s": 0.5},
}
"""A valid ArduPilot-only scenario (no [controller]); a bridge serving it waits 0.5 s for a frame."""
