"""Scenario validation: every bad input names its key path, its value and the allowed range."""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

import pytest

from tricopter.cli import main
from tricopter.errors import ScenarioError
from tricopter.sim.scenario import load_scenario, scenario_from_table

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = sorted((ROOT / "scenarios").glob("*.toml"))

MINIMAL = """
duration_s = 1.0
[vehicle]
preset = "jin2017"
[controller]
kind = "cascaded_pid"
[reference]
altitude_m = 1.0
"""


def _table(extra: str = "", top: str = "") -> dict:
    """MINIMAL with ``top`` put before its tables and ``extra`` (tables) after them."""
    return tomllib.loads(top + "\n" + MINIMAL + "\n" + extra)


def _issues(table: dict) -> list[str]:
    with pytest.raises(ScenarioError) as info:
        scenario_from_table(table, base_dir=ROOT / "scenarios")
    return [str(i) for i in info.value.issues]


def test_minimal_scenario_is_valid():
    s = scenario_from_table(_table())
    assert s.sim.duration_s == 1.0
    assert s.sim.dt_s == 1e-3 and s.sim.control_rate_hz == 500.0
    # documented default: the controller's model is the vehicle's preset without overrides
    assert s.controller_model == s.vehicle


@pytest.mark.parametrize("path", SCENARIOS, ids=[p.name for p in SCENARIOS])
def test_shipped_scenarios_validate(path):
    load_scenario(path)


def test_unknown_keys_are_rejected_with_their_path():
    issues = _issues(_table(top="colour = 'red'", extra="[controller.gains]\nrate_kp_per_s = [1, 1, 1]\nfoo = 1"))
    assert any(i.startswith("colour is not a known key") for i in issues)
    assert any(i.startswith("controller.gains.foo is not a known key") for i in issues)


def test_unknown_override_key_is_reported_at_the_override():
    t = _table()
    t["vehicle"]["overrides"] = {"rotor": {"thrust_coef": 1e-6}}
    issues = _issues(t)
    assert issues == [issues[0]]
    assert issues[0].startswith("vehicle.overrides.rotor.thrust_coef is not a known key")


def test_negative_mass_names_key_value_and_range():
    t = _table()
    t["vehicle"]["overrides"] = {"mass_kg": -0.5}
    (issue,) = _issues(t)
    assert issue == "vehicle.overrides.mass_kg must be in [0.001, 1000], got -0.5"


def test_missing_fields():
    t = _table()
    del t["duration_s"]
    del t["reference"]["altitude_m"]
    issues = _issues(t)
    assert "duration_s is required (a number in (0, 1e+06])" in issues
    assert any(i.startswith("reference.altitude_m is required") for i in issues)


def test_wrong_type_and_nan_and_bool():
    t = _table()
    t["duration_s"] = "long"
    t["dt_s"] = math.nan
    t["control_rate_hz"] = True
    issues = _issues(t)
    assert "duration_s must be a number in (0, 1e+06], got 'long' (string)" in issues
    assert any(i.startswith("dt_s must be a finite number") and "nan" in i for i in issues)
    assert any(i.startswith("control_rate_hz must be a number") and "boolean" in i for i in issues)


def test_all_problems_reported_at_once():
    t = _table(top="seed = -3\nmount = 'ceiling'", extra="[initial]\npitch_deg = 95.0")
    issues = _issues(t)
    assert any(i.startswith("seed must be an integer >= 0, got -3") for i in issues)
    assert any(i.startswith("mount must be one of 'free', 'testbed', got 'ceiling'") for i in issues)
    assert any(i.startswith("initial.pitch_deg must be in (-90, 90), got 95.0") for i in issues)


def test_timing_must_divide():
    (issue,) = _issues(_table(top="dt_s = 0.0007"))
    assert issue.startswith("dt_s ") and "must divide the control period" in issue


def test_disturbance_errors():
    extra = """
[[disturbances]]
type = "push"
start_s = 5.0
end_s = 4.0
torque_B_Nm = [1.0, 0.0]
[[disturbances]]
type = "tornado"
start_s = 0.0
end_s = 1.0
"""
    issues = _issues(_table(extra))
    assert any(i.startswith("disturbances[0].end_s must be > start_s = 5, got 4") for i in issues)
    assert any(i.startswith("disturbances[0].torque_B_Nm must be an array of 3 numbers") for i in issues)
    assert any(i.startswith("disturbances[1].type must be one of") and "'tornado'" in i for i in issues)


def test_vehicle_reference_errors(tmp_path):
    t = _table()
    t["vehicle"] = {"preset": "jin2017", "file": "x.toml"}
    assert any("vehicle.file cannot be given together with preset" in i for i in _issues(t))
    t["vehicle"] = {"preset": "jin2018"}
    assert any(i.startswith("vehicle.preset must be one of 'jin2017', 'yang2013'") for i in _issues(t))
    t["vehicle"] = {}
    assert any(i.startswith("vehicle needs one of 'preset'") for i in _issues(t))


def test_user_vehicle_file_relative_to_scenario(tmp_path):
    from tricopter.params import preset_table

    vehicle = preset_table("jin2017")
    vehicle["name"] = "mine"
    vehicle["mass_kg"] = 0.6
    lines = []
    import json

    def emit(table, prefix=""):
        scalars = {k: v for k, v in table.items() if not isinstance(v, dict)}
        if prefix:
            lines.append(f"[{prefix}]")
        for k, v in scalars.items():
            lines.append(f"{k} = {json.dumps(v)}")
        for k, v in table.items():
            if isinstance(v, dict):
                emit(v, f"{prefix}.{k}" if prefix else k)

    emit(vehicle)
    (tmp_path / "mine.toml").write_text("\n".join(lines))
    scenario = tmp_path / "s.toml"
    scenario.write_text(MINIMAL.replace('preset = "jin2017"', 'file = "mine.toml"'))
    s = load_scenario(scenario)
    assert s.vehicle.name == "mine" and s.vehicle.mass_kg == 0.6


def test_not_toml_names_the_line(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('duration_s = 1.0\n[vehicle\npreset = "jin2017"\n')
    with pytest.raises(ScenarioError) as info:
        load_scenario(bad)
    assert "line 2" in str(info.value)


def test_cli_validate_exit_codes(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text(MINIMAL + "\n[vehicle.overrides]\nmass_kg = -1.0\n")
    assert main(["validate", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "vehicle.overrides.mass_kg must be in [0.001, 1000], got -1.0" in err
    not_toml = tmp_path / "nt.toml"
    not_toml.write_text("this is = = not toml\n")
    assert main(["validate", str(not_toml)]) == 2
    assert "line 1" in capsys.readouterr().err
    assert main(["validate", str(SCENARIOS[0])]) == 0


def test_cli_run_bad_file_exit_2(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text(MINIMAL.replace("duration_s = 1.0", "duration_s = -1.0"))
    assert main(["run", str(bad), "--out", str(tmp_path / "o"), "--quiet"]) == 2
    assert "duration_s must be in (0, 1e+06], got -1.0" in capsys.readouterr().err


def test_duration_and_gains_and_trim_checks():
    t = _table()
    t["duration_s"] = 0.003  # 1.5 periods at 500 Hz
    assert any(i.startswith("duration_s must be a whole number (>= 1) of control periods") for i in _issues(t))
    t["duration_s"] = 0.001  # half a period
    assert any(i.startswith("duration_s must be a whole number") for i in _issues(t))
    t = _table(extra="[controller.gains]\nsettling_s = [0.0, 2.0, 2.0, 2.0]")
    t["controller"]["kind"] = "pid"
    assert any(i.startswith("controller.gains.settling_s[0] must be in [0.01, 1000], got 0.0") for i in _issues(t))
    t = _table()
    t["vehicle"]["overrides"] = {"rotor": {"speed_max_radps": 500.0}}
    assert any("cannot hover: rotor 3 needs" in i for i in _issues(t))
    t = _table(extra="[initial]\nposition_m = [0.0, 0.0, -0.5]")
    assert any(i.startswith("initial.position_m height must be >= termination.ground_z_m") for i in _issues(t))
    t = _table(extra="[sensors]\nnoiseless = true\nyaw_drift_deg = 1.0")
    assert any(i.startswith("sensors.yaw_drift_deg cannot be given together with noiseless") for i in _issues(t))
