"""ArduCopter rate-loop gains designed on a vehicle's model: the axis gains are the truth plant's,
the margins are python-control's, the design keeps its margins, and the command writes them."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from corpus import assert_refused, cli, files
from tricopter.control.margins import loop_margins
from tricopter.dynamics.plant import Mount, derivatives
from tricopter.dynamics.trim import trim
from tricopter.params import load_vehicle
from tricopter.sitl.rate_gains import (
    ARDUPILOT_DEFAULTS,
    GAIN_MARGIN_DB,
    PHASE_MARGIN_DEG,
    _margins,
    axis_plant_gain,
    default_margins,
    design_rate_gains,
    loop_transfer,
)
from tricopter.state import OMEGA, TILT, W_B, make_state

control = pytest.importorskip("control")
VEHICLE = load_vehicle("generic_y3")


def _angular_acceleration(vehicle, thrust_change_N, tilt_rad=0.0) -> np.ndarray:
    """The truth plant's body angular acceleration at hover trim with the rotors' thrusts changed
    by ``thrust_change_N`` (N, per rotor) and the tail tilted."""
    op = trim(vehicle, Mount.FREE)
    b = vehicle.rotor.thrust_coeff_Ns2prad2
    thrust = b * np.asarray(op.omega_radps) ** 2 + np.asarray(thrust_change_N)
    x = make_state(omega_radps=np.sqrt(thrust / b), tilt_rad=tilt_rad)
    u = np.concatenate([x[OMEGA], x[TILT]])
    return derivatives(x, u, vehicle)[W_B]


@pytest.mark.parametrize("axis", ["RLL", "PIT"])
def test_the_roll_and_pitch_gains_are_the_truth_plants(axis):
    """ArduPilot's tricopter mixer (right -u/2, left +u/2 on roll; fronts +u/2, tail -u/2 on pitch,
    thrust fractions of T_max) through the plant: the angular acceleration per unit input."""
    u = 1e-3
    t_max = VEHICLE.rotor.thrust_coeff_Ns2prad2 * VEHICLE.rotor.speed_max_radps**2
    change = {"RLL": [-0.5 * u, 0.5 * u, 0.0], "PIT": [0.5 * u, 0.5 * u, -0.5 * u]}[axis]
    base = _angular_acceleration(VEHICLE, [0.0, 0.0, 0.0])
    dw = (_angular_acceleration(VEHICLE, np.array(change) * t_max) - base) / u
    k, tau = axis_plant_gain(VEHICLE, axis, 30.0)
    i = {"RLL": 0, "PIT": 1}[axis]
    sign = {"RLL": 1.0, "PIT": -1.0}[axis]  # ArduPilot's pitch is nose up (FRD); ours about y left (FLU)
    assert sign * dw[i] == pytest.approx(k, rel=1e-3)
    assert tau == VEHICLE.rotor.time_constant_s


def test_the_yaw_gain_is_the_truth_plants():
    u = 1e-3
    alpha = math.asin(u * math.sin(math.radians(30.0)))
    base = _angular_acceleration(VEHICLE, [0.0, 0.0, 0.0])
    dw = (_angular_acceleration(VEHICLE, [0.0, 0.0, 0.0], tilt_rad=alpha) - base) / u
    k, _ = axis_plant_gain(VEHICLE, "YAW", 30.0)
    # ArduPilot's yaw is clockwise from above (FRD z down); ours counter-clockwise (FLU): the tail's
    # side force is the torque; the reaction torque's tilted part changes it by c / l1 at most
    assert -dw[2] == pytest.approx(k, rel=2 * VEHICLE.rotor.reaction_coeff_m / VEHICLE.geometry.l1_tail_m)


def test_the_margins_are_python_controls():
    for d in [*default_margins(VEHICLE), *design_rate_gains(VEHICLE)]:
        args = (d.gain_per_s, d.lag_s, d.P, d.I, d.D, d.flte_hz, d.fltd_hz, 20.0, 400.0)
        ours = _margins(*args)
        ref = loop_margins(control.ss(loop_transfer(*args)), 1e-2, 1e4)
        assert ours.crossover_radps == pytest.approx(ref.crossover_radps, rel=1e-3)
        assert ours.phase_margin_deg == pytest.approx(ref.phase_margin_deg, abs=0.2)  # Padé(3) of the delay
        assert ours.gain_margin_db == pytest.approx(ref.gain_margin_db, abs=0.1)


def test_the_design_keeps_its_margins_and_is_faster_than_the_defaults():
    designs = design_rate_gains(VEHICLE)
    defaults = default_margins(VEHICLE)
    for d, a in zip(designs, defaults, strict=True):
        assert d.margins.phase_margin_deg >= PHASE_MARGIN_DEG - 1e-6
        assert d.margins.gain_margin_db >= GAIN_MARGIN_DB - 1e-6
        assert d.margins.crossover_radps <= 2 * math.pi * 400.0 / 20.0 + 1e-9
        assert d.margins.crossover_radps > a.margins.crossover_radps  # more bandwidth within the same rules
    # a heavier vehicle (inertias x 2) gets larger gains for the same loop
    heavy = VEHICLE.replace(inertia_kgm2=[[2 * v for v in row] for row in VEHICLE.inertia_kgm2])
    for d, h in zip(designs, design_rate_gains(heavy), strict=True):
        assert h.P == pytest.approx(2 * d.P, rel=0.02)


def test_sitl_params_writes_the_designed_gains(tmp_path, monkeypatch, capsys):
    scenario = str(Path(__file__).resolve().parents[1] / "scenarios" / "sitl_tri.toml")
    code, out, err = cli(["sitl", "params", scenario, "--gains-for", "generic_y3"], tmp_path, monkeypatch, capsys)
    assert code == 0, err
    params = dict(line.split() for line in out.splitlines() if line and not line.startswith("#"))
    designs = {d.axis: d for d in design_rate_gains(VEHICLE, {"MOT_YAW_SV_ANGLE": float(params["MOT_YAW_SV_ANGLE"])})}
    for axis in ("RLL", "PIT", "YAW"):
        assert float(params[f"ATC_RAT_{axis}_P"]) == pytest.approx(designs[axis].P, rel=1e-3)
        assert float(params[f"ATC_RAT_{axis}_I"]) == pytest.approx(designs[axis].I, rel=1e-3)
    assert "crossover" in out and "phase margin" in out and "ArduPilot's own gains" in out
    assert set(ARDUPILOT_DEFAULTS) >= {f"ATC_RAT_{a}_P" for a in ("RLL", "PIT", "YAW")}
    before = files(tmp_path)
    for argv, needles in (
        (["sitl", "params", scenario, "--gains-for", "nosuch"], ["nosuch"]),
        (["sitl", scenario, "--gains-for", "generic_y3"], ["--gains-for is not used by 'tricopter sitl serve'"]),
    ):
        code, _, err = cli(argv, tmp_path, monkeypatch, capsys)
        assert_refused(code, err, needles, before, tmp_path)
