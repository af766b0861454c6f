"""Vehicle parameters: preset values, immutability and every validation branch of the loader."""

from __future__ import annotations

import copy
import dataclasses
import math

import numpy as np
import pytest

from tricopter import ParameterError, ScenarioError, VehicleParams, load_vehicle
from tricopter.params import PRESETS, preset_table, vehicle_from_table

JIN_TABLE = preset_table("jin2017")


def with_changes(changes: dict, deletions: tuple[tuple[str, ...], ...] = ()) -> dict:
    """A deep copy of the jin2017 table with dotted keys set and key paths deleted."""
    t = copy.deepcopy(JIN_TABLE)
    for dotted, value in changes.items():
        *parents, leaf = dotted.split(".")
        node = t
        for part in parents:
            node = node[part]
        node[leaf] = value
    for path in deletions:
        node = t
        for part in path[:-1]:
            node = node[part]
        del node[path[-1]]
    return t


def rejected(table: dict) -> ParameterError:
    with pytest.raises(ParameterError) as info:
        vehicle_from_table(table, source="test.toml")
    return info.value


# --- presets ------------------------------------------------------------------------------------


def test_jin2017_preset_has_the_papers_values():
    p = load_vehicle("jin2017")
    assert p.name == "jin2017"
    assert p.mass_kg == 0.5
    assert p.gravity_mps2 == 9.8
    g = p.geometry
    assert (g.l1_tail_m, g.l2_lateral_m, g.l3_front_m, g.rotor_height_m) == (0.06, 0.14, 0.19, 0.0)
    np.testing.assert_array_equal(p.J, np.diag([0.015, 0.027, 0.016]))
    np.testing.assert_allclose(p.J_inv @ p.J, np.eye(3), atol=1e-14)
    r = p.rotor
    assert r.thrust_coeff_Ns2prad2 == 8.2e-7  # b = 0.82 N/(krad/s)^2
    assert r.reaction_coeff_m == 0.00366
    assert (r.speed_min_radps, r.speed_max_radps) == (100.0, 3200.0)
    assert r.time_constant_s == 0.03
    s = p.servo
    assert s.tilt_max_rad == pytest.approx(math.radians(40.0), rel=1e-15)
    assert s.rate_max_radps == pytest.approx(math.radians(500.0), rel=1e-15)
    assert s.time_constant_s == 0.03
    assert p.effects.tail_side_force and p.effects.tail_reaction_pitch
    # spec §1: r = c b = 0.003 in (krad/s) units, i.e. 3.0e-9 N m s^2/rad^2
    assert p.reaction_ratio == pytest.approx(0.00366 * 8.2e-7, rel=1e-15)
    np.testing.assert_array_equal(
        p.geometry.rotor_positions_B_m, [[0.19, -0.14, 0.0], [0.19, 0.14, 0.0], [-0.06, 0.0, 0.0]]
    )


def test_yang2013_preset_carries_equal_rotor_loads():
    p = load_vehicle("yang2013")
    assert (p.mass_kg, p.gravity_mps2) == (5.4, 9.81)
    np.testing.assert_array_equal(p.J, np.diag([0.92, 0.92, 0.78]))
    g = p.geometry
    # spec §2.8 trim split: f1 = f2 = l1 W / (2 (l1 + l3)), f3 ~ l3 W / (l1 + l3): all mg/3 here
    weight = p.mass_kg * p.gravity_mps2
    f12 = g.l1_tail_m * weight / (2 * (g.l1_tail_m + g.l3_front_m))
    f3 = g.l3_front_m * weight / (g.l1_tail_m + g.l3_front_m)
    assert f12 == pytest.approx(weight / 3) and f3 == pytest.approx(weight / 3)
    # hover speed within the motor range, with a thrust-to-weight ratio of about 2
    hover = math.sqrt(weight / 3 / p.rotor.thrust_coeff_Ns2prad2)
    assert p.rotor.speed_min_radps < hover < p.rotor.speed_max_radps
    assert 3 * p.rotor.thrust_coeff_Ns2prad2 * p.rotor.speed_max_radps**2 / weight == pytest.approx(2.0, rel=0.05)


@pytest.mark.parametrize("name", PRESETS)
def test_presets_are_frozen(name):
    p = load_vehicle(name)
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.mass_kg = 1.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.rotor.speed_max_radps = 1.0
    with pytest.raises(ValueError, match="read-only"):
        p.J[0, 0] = 1.0
    with pytest.raises(ValueError, match="read-only"):
        p.geometry.rotor_positions_B_m[0, 0] = 1.0


@pytest.mark.parametrize("name", PRESETS)
def test_to_table_round_trip(name):
    p = load_vehicle(name)
    back = vehicle_from_table(p.to_table())
    assert back == p
    assert back.description == p.description
    assert back.servo.tilt_max_rad == p.servo.tilt_max_rad


def test_unknown_preset_name_is_rejected():
    with pytest.raises(ParameterError, match=r"vehicle\.preset.*jin2017.*'nope'"):
        preset_table("nope")


# --- validation branches -----------------------------------------------------------------------

# (changes, key path the message must name, a fragment naming the bad value)
BAD_VALUES = [
    ({"mass_kg": -0.5}, "mass_kg", "got -0.5"),
    ({"mass_kg": 0.0}, "mass_kg", "got 0.0"),
    ({"mass_kg": "heavy"}, "mass_kg", "'heavy' (string)"),
    ({"mass_kg": True}, "mass_kg", "True (boolean)"),
    ({"mass_kg": math.nan}, "mass_kg", "nan"),
    ({"rotor.thrust_coeff_Ns2prad2": math.inf}, "rotor.thrust_coeff_Ns2prad2", "inf"),
    ({"gravity_mps2": -math.inf}, "gravity_mps2", "-inf"),
    ({"rotor.time_constant_s": 0.0}, "rotor.time_constant_s", "got 0.0"),
    ({"servo.time_constant_s": -0.01}, "servo.time_constant_s", "got -0.01"),
    ({"rotor.speed_max_radps": 100.0}, "rotor.speed_max_radps", "got 100"),
    ({"rotor.speed_max_radps": 50.0}, "rotor.speed_max_radps", "got 50"),
    ({"servo.tilt_max_deg": 90.0}, "servo.tilt_max_deg", "got 90.0"),
    ({"servo.tilt_max_deg": 120.0}, "servo.tilt_max_deg", "got 120.0"),
    ({"rotor.reaction_coeff_m": -0.001}, "rotor.reaction_coeff_m", "got -0.001"),
    ({"drag.linear_Nspm": [0.0, -1.0, 0.0]}, "drag.linear_Nspm[1]", "got -1.0"),
    ({"drag.quadratic_Ns2pm2": [0.1, 0.1]}, "drag.quadratic_Ns2pm2", "[0.1, 0.1]"),
    ({"effects.tail_side_force": 1}, "effects.tail_side_force", "1 (number)"),
    ({"name": 3}, "name", "3 (number)"),
    ({"inertia_kgm2": [[1.0, 0.0], [0.0, 1.0]]}, "inertia_kgm2", "3x3"),
    ({"inertia_kgm2": [[0.015, 0.0, 0.0], [0.0, "a", 0.0], [0.0, 0.0, 0.016]]}, "inertia_kgm2[1][1]", "'a'"),
    (
        {"inertia_kgm2": [[0.015, 0.001, 0.0], [0.0, 0.027, 0.0], [0.0, 0.0, 0.016]]},
        "inertia_kgm2",
        "symmetric",
    ),
    (
        {"inertia_kgm2": [[0.015, 0.0, 0.0], [0.0, -0.027, 0.0], [0.0, 0.0, 0.016]]},
        "inertia_kgm2",
        "positive definite, got eigenvalues [-0.027",
    ),
    (
        {"inertia_kgm2": [[0.01, 0.0, 0.0], [0.0, 0.01, 0.0], [0.0, 0.0, 0.03]]},
        "inertia_kgm2",
        "triangle inequality",
    ),
]


@pytest.mark.parametrize(("changes", "path", "fragment"), BAD_VALUES, ids=[c[1] + ":" + c[2] for c in BAD_VALUES])
def test_bad_value_is_reported_with_its_key_path(changes, path, fragment):
    err = rejected(with_changes(changes))
    assert [issue.path for issue in err.issues] == [path]
    assert fragment in str(err)
    assert str(err).startswith(f"test.toml: {path} ")
    # a ParameterError is a ValueError, so callers need not import tricopter.errors
    assert isinstance(err, ValueError)


def test_range_is_stated_in_the_message():
    assert "must be in [0.001, 1000], got -0.5" in str(rejected(with_changes({"mass_kg": -0.5})))
    assert "must be in (0, 90), got 90.0" in str(rejected(with_changes({"servo.tilt_max_deg": 90.0})))
    assert "must be > speed_min_radps = 100" in str(rejected(with_changes({"rotor.speed_max_radps": 100.0})))


def test_inertia_on_the_triangle_boundary_is_accepted():
    # a thin flat plate: J3 = J1 + J2 exactly
    p = vehicle_from_table(with_changes({"inertia_kgm2": [[0.01, 0.0, 0.0], [0.0, 0.02, 0.0], [0.0, 0.0, 0.03]]}))
    assert p.J[2, 2] == 0.03


@pytest.mark.parametrize(
    ("table_changes", "path"),
    [({"foo": 1}, "foo"), ({"rotor.foo": 1}, "rotor.foo"), ({"drag.wind": [0, 0, 0]}, "drag.wind")],
)
def test_unknown_keys_are_rejected(table_changes, path):
    err = rejected(with_changes(table_changes))
    assert [i.path for i in err.issues] == [path]
    assert f"{path} is not a known key" in str(err)
    # the message lists what is allowed there
    if path == "rotor.foo":
        assert "time_constant_s" in str(err)


@pytest.mark.parametrize(
    "deleted", [("mass_kg",), ("name",), ("rotor", "time_constant_s"), ("effects", "tail_reaction_pitch")]
)
def test_missing_field_is_reported(deleted):
    err = rejected(with_changes({}, deletions=(deleted,)))
    path = ".".join(deleted)
    assert [i.path for i in err.issues] == [path]
    assert f"{path} is required" in str(err)


def test_missing_table_reports_the_table_and_its_keys():
    err = rejected(with_changes({}, deletions=(("geometry",),)))
    paths = [i.path for i in err.issues]
    assert paths[0] == "geometry"
    assert "geometry.l1_tail_m" in paths and "geometry.rotor_height_m" in paths


@pytest.mark.parametrize(
    ("changes", "deleted", "path"),
    [
        ({}, ("inertia_kgm2",), "inertia_kgm2"),
        ({}, ("rotor", "speed_min_radps"), "rotor.speed_min_radps"),
        ({}, ("rotor", "speed_max_radps"), "rotor.speed_max_radps"),
        ({}, ("servo", "tilt_max_deg"), "servo.tilt_max_deg"),
        ({}, ("servo", "rate_max_degps"), "servo.rate_max_degps"),
        ({}, ("servo",), "servo"),
        ({"rotor": "fast"}, None, "rotor"),
    ],
)
def test_missing_field_used_in_a_cross_check_is_reported(changes, deleted, path):
    """Keys that feed a cross-check (symmetry, speed_min < speed_max, deg -> rad) when absent.

    Once raised TypeError: the getters returned the REQUIRED sentinel instead of None.
    """
    err = rejected(with_changes(changes, deletions=(deleted,) if deleted else ()))
    assert path in [i.path for i in err.issues]
    assert f"{path} is required" in str(err) or f"{path} must be a table" in str(err)


def test_all_errors_of_a_file_are_reported_at_once():
    table = with_changes(
        {
            "mass_kg": -1.0,
            "rotor.time_constant_s": 0.0,
            "rotor.bogus": 2,
            "servo.tilt_max_deg": 95.0,
            "drag.linear_Nspm": [0.0, math.nan, 0.0],
        }
    )
    err = rejected(table)
    paths = {i.path for i in err.issues}
    assert paths == {"mass_kg", "rotor.time_constant_s", "rotor.bogus", "servo.tilt_max_deg", "drag.linear_Nspm[1]"}
    text = str(err)
    assert text.startswith("test.toml: 5 problems:")
    for path in paths:
        assert f"  - {path} " in text


def test_nested_path_prefix_is_used_in_messages():
    with pytest.raises(ParameterError) as info:
        vehicle_from_table(with_changes({"rotor.time_constant_s": -1.0}), path="vehicle")
    assert [i.path for i in info.value.issues] == ["vehicle.rotor.time_constant_s"]


# --- replace, overrides and user files -----------------------------------------------------------


def test_replace_changes_a_field_and_revalidates():
    p = load_vehicle("jin2017")
    q = p.replace(**{"mass_kg": 0.55, "rotor.thrust_coeff_Ns2prad2": 7e-7, "servo.tilt_max_deg": 30.0})
    assert (q.mass_kg, q.rotor.thrust_coeff_Ns2prad2) == (0.55, 7e-7)
    assert q.servo.tilt_max_rad == pytest.approx(math.radians(30.0), rel=1e-15)
    assert q.geometry == p.geometry and p.mass_kg == 0.5  # the original is untouched
    assert q != p
    with pytest.raises(ParameterError, match=r"rotor\.time_constant_s must be in \[0\.0001, 10\], got -1"):
        p.replace(**{"rotor.time_constant_s": -1})
    with pytest.raises(ParameterError, match=r"rotor\.tau is not a known key"):
        p.replace(**{"rotor.tau": 0.1})
    with pytest.raises(ParameterError, match=r"inertia_kgm2 must be symmetric"):
        p.replace(inertia_kgm2=[[0.015, 0.002, 0.0], [0.0, 0.027, 0.0], [0.0, 0.0, 0.016]])


def test_load_vehicle_with_overrides():
    p = load_vehicle("yang2013", {"rotor": {"speed_max_radps": 700.0}})
    assert p.rotor.speed_max_radps == 700.0 and p.rotor.speed_min_radps == 80.0
    with pytest.raises(ParameterError, match=r"yang2013: rotor\.speed_max_radps"):
        load_vehicle("yang2013", {"rotor": {"speed_max_radps": 10.0}})


def toml_text(p: VehicleParams, name: str = "custom") -> str:
    t = p.to_table()

    def fmt(v) -> str:
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, str):
            return '"' + v.replace('"', '\\"') + '"'
        if isinstance(v, (list, tuple)):
            return "[" + ", ".join(fmt(x) for x in v) + "]"
        return repr(float(v))

    lines = [f'name = "{name}"']
    lines += [f"{k} = {fmt(v)}" for k, v in t.items() if not isinstance(v, dict) and k != "name"]
    for section, table in t.items():
        if isinstance(table, dict):
            lines.append(f"[{section}]")
            lines += [f"{k} = {fmt(v)}" for k, v in table.items()]
    return "\n".join(lines) + "\n"


def test_load_vehicle_from_a_user_file(tmp_path):
    heavy = load_vehicle("jin2017").replace(mass_kg=0.7)
    path = tmp_path / "heavy.toml"
    path.write_text(toml_text(heavy), encoding="utf-8")
    p = load_vehicle(path)
    assert p.name == "custom" and p.mass_kg == 0.7
    assert dataclasses.replace(p, name=heavy.name) == heavy
    # a str path works as well as a Path
    assert load_vehicle(str(path)) == p


def test_user_file_errors_name_the_file(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text(toml_text(load_vehicle("jin2017")).replace("mass_kg = 0.5", "mass_kg = -0.5"), encoding="utf-8")
    with pytest.raises(ParameterError) as info:
        load_vehicle(path)
    assert str(info.value).startswith(f"{path}: mass_kg must be in [0.001, 1000], got -0.5")


def test_file_that_is_not_toml_raises_scenario_error_with_the_line(tmp_path):
    path = tmp_path / "broken.toml"
    path.write_text('name = "x"\nmass_kg = 0.5\nthis line is not toml\n', encoding="utf-8")
    with pytest.raises(ScenarioError) as info:
        load_vehicle(path)
    assert str(path) in str(info.value)
    assert "line 3" in str(info.value)
    assert isinstance(info.value, ValueError)


def test_missing_file_raises_scenario_error(tmp_path):
    with pytest.raises(ScenarioError, match="is neither a preset"):
        load_vehicle(tmp_path / "nope.toml")
