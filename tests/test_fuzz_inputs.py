"""Fuzzing: valid scenario and sweep files mutated at random are never met with a traceback.

Each example deletes, replaces, renames or adds keys anywhere in a valid file (values of every
TOML type, including NaN, infinities, huge numbers, odd text, nested arrays and tables), writes it,
and runs ``validate``; a file that validates is also flown (``run``, or a two-run ``sweep``). The
command must end with status 0 or 2 and never print a traceback or an internal error.
"""

from __future__ import annotations

import copy
import datetime as dt
from pathlib import Path

import tomli_w
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from test_cli_errors import SCENARIO, SWEEP
from tricopter.cli import main

BASES = [
    SCENARIO,
    {**SCENARIO, "controller": {"kind": "adaptive_st"}},
    {**SCENARIO, "controller": {"kind": "hinf"}},
    {**SCENARIO, "controller": {"kind": "pid", "model": {"preset": "jin2017"}}},
    {
        **SCENARIO,
        "controller": {"kind": "lqg"},
        "reference": {"altitude_m": 1.0, "steps": [{"time_s": 0.1, "roll_deg": 3}]},
    },
    {
        **SCENARIO,
        "mount": "free",
        "sensors": {"noiseless": True},
        "disturbances": [
            {"type": "wind_steady", "start_s": 0.0, "end_s": 0.2, "velocity_W_mps": [1.0, 0.0, 0.0]},
            {"type": "wind_gust", "start_s": 0.05, "end_s": 0.15, "velocity_W_mps": [0.0, 1.0, 0.0]},
            {
                "type": "wind_dryden",
                "start_s": 0.0,
                "end_s": 0.2,
                "sigma_mps": [0.5, 0.5, 0.2],
                "length_scale_m": [50.0, 50.0, 10.0],
                "airspeed_mps": 2.0,
            },
            {"type": "wrench_window", "start_s": 0.0, "end_s": 0.2, "torque_B_Nm": [0.01, 0, 0], "gust_fraction": 0.5},
        ],
    },
]

scalars = st.one_of(
    st.integers(min_value=-(2**63), max_value=2**63 - 1),
    st.sampled_from([0, 1, -1, 2**31, 10**18]),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0.0, -0.0, 1e-300, 1e300, 1e6, 0.0007, 0.2, 3200.0, float("nan"), float("inf")]),
    st.text(max_size=12),
    st.sampled_from(["", "jin2017", "numba", "free", "trim", "explicit", "push", "adaptive_st", "../x.toml"]),
    st.booleans(),
    st.just(dt.datetime(2026, 12, 15, 14, 0, 0)),
    st.just(dt.date(2026, 12, 15)),
)
values = st.recursive(
    scalars,
    lambda inner: st.one_of(
        st.lists(inner, max_size=4), st.dictionaries(st.text(min_size=1, max_size=8), inner, max_size=3)
    ),
    max_leaves=6,
)


WORDS = ["jin2017", "yang2013", "numba", "python", "free", "testbed", "trim", "explicit", "push", "wind_dryden"]
WORDS += ["wrench_window", "wind_gust", "adaptive_st", "hinf", "pid", "lqg", "cascaded_pid", "literal", "paper"]


def _near(value):
    """Values of the same kind as ``value``: most keep a file valid, some cross its ranges."""
    if isinstance(value, bool):
        return st.booleans()
    if isinstance(value, (int, float)):
        scale = st.sampled_from([2.0, 0.5, 1.1, 0.9, 10.0, -1.0, 0.0, 1e3, 1e-3])
        return st.one_of(scale.map(lambda f: type(value)(value * f)), st.floats(-1e4, 1e4), st.integers(-10, 10**4))
    if isinstance(value, str):
        return st.sampled_from(WORDS)
    if isinstance(value, list) and value and all(isinstance(v, (int, float)) for v in value):
        return st.lists(st.floats(-50.0, 50.0), min_size=len(value), max_size=len(value))
    return values


def _paths(node, prefix=()):
    """Every (container, key) pair of the nested table."""
    items = node.items() if isinstance(node, dict) else enumerate(node) if isinstance(node, list) else []
    for key, value in items:
        yield node, key
        yield from _paths(value, (*prefix, key))


@st.composite
def mutated(draw, bases):
    table = copy.deepcopy(draw(st.sampled_from(bases)))
    for _ in range(draw(st.integers(1, 3))):
        spots = list(_paths(table))
        if not spots:
            break
        node, key = draw(st.sampled_from(spots))
        action = draw(st.sampled_from(["perturb", "perturb", "perturb", "delete", "replace", "rename", "add"]))
        if action == "perturb":
            node[key] = draw(_near(node[key]))
        elif action == "delete":
            del node[key]
        elif action == "replace":
            node[key] = draw(values)
        elif action == "rename" and isinstance(node, dict):
            node[draw(st.text(min_size=1, max_size=10))] = node.pop(key)
        elif isinstance(node, dict):
            node[draw(st.text(min_size=1, max_size=10))] = draw(values)
        else:
            node.append(draw(values))
    return table


def _toml(table) -> str | None:
    try:
        return tomli_w.dumps(table)
    except (TypeError, ValueError):  # e.g. an array mixing tables and values: not writable as TOML
        return None


def _status(argv, capsys) -> tuple[int, str]:
    try:
        code = main(argv)
    except SystemExit as exc:
        code = exc.code
    return code, capsys.readouterr().err


FUZZ = settings(
    max_examples=120,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)


@FUZZ
@given(table=mutated(BASES))
def test_mutated_scenarios_never_crash(tmp_path_factory, capsys, table):
    text = _toml(table)
    if text is None:
        return
    d = tmp_path_factory.mktemp("fuzz")
    path = d / "s.toml"
    path.write_text(text, encoding="utf-8")
    code, err = _status(["validate", str(path)], capsys)
    assert code in (0, 2) and "Traceback" not in err and "internal error" not in err, err
    duration = table.get("duration_s")
    if code == 0 and isinstance(duration, (int, float)) and duration <= 0.5:
        code, err = _status(["run", str(path), "--out", str(d / "o"), "--quiet", "--no-figures"], capsys)
        assert code in (0, 2) and "Traceback" not in err and "internal error" not in err, err


@FUZZ
@given(table=mutated([SWEEP, {**SWEEP, "controllers": ["cascaded_pid", "pid"], "metrics": {"events": {"e": 0.1}}}]))
def test_mutated_sweeps_never_crash(tmp_path_factory, capsys, table):
    text = _toml(table)
    if text is None:
        return
    d = tmp_path_factory.mktemp("fuzz")
    (d / "s.toml").write_text(tomli_w.dumps(SCENARIO), encoding="utf-8")
    path = d / "sw.toml"
    path.write_text(text, encoding="utf-8")
    code, err = _status(["validate", str(path)], capsys)
    assert code in (0, 2) and "Traceback" not in err and "internal error" not in err, err
    if code == 0:
        argv = ["sweep", str(path), "--out", str(d / "o"), "--quiet", "--n-runs", "2", "--workers", "1"]
        code, err = _status(argv, capsys)
        assert code in (0, 2) and "Traceback" not in err and "internal error" not in err, err
        assert Path(d / "o" / "runs.parquet").is_file() or code == 2


def _numbers(node):
    """Every (container, key) holding a number (not a bool)."""
    for container, key in _paths(node):
        v = container[key]
        if isinstance(v, (int, float)) and not isinstance(v, bool):
            yield container, key


@st.composite
def scaled(draw, bases):
    """A base with a few numbers scaled by factors in [0.3, 3]: mostly still valid, so the run
    (controller design, trim, the compiled and readable loops) meets odd but legal vehicles."""
    table = copy.deepcopy(draw(st.sampled_from(bases)))
    vehicle = table.setdefault("vehicle", {}).setdefault("overrides", {})
    for key, base in (("mass_kg", 0.5), ("gravity_mps2", 9.81)):
        if draw(st.booleans()):
            vehicle[key] = base * draw(st.floats(0.3, 3.0))
    spots = list(_numbers(table))
    for _ in range(draw(st.integers(1, 4))):
        node, key = draw(st.sampled_from(spots))
        if key in ("duration_s", "dt_s", "control_rate_hz", "seed"):
            continue
        node[key] = node[key] * draw(st.floats(0.3, 3.0))
    return table


@FUZZ
@given(table=scaled(BASES))
def test_scaled_scenarios_fly_or_are_refused(tmp_path_factory, capsys, table):
    d = tmp_path_factory.mktemp("fuzz")
    path = d / "s.toml"
    path.write_text(tomli_w.dumps(table), encoding="utf-8")
    code, err = _status(["run", str(path), "--out", str(d / "o"), "--quiet", "--no-figures"], capsys)
    assert code in (0, 2) and "Traceback" not in err and "internal error" not in err, err
