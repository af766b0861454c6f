"""Closed-loop runs: the shipped hover scenario, determinism, termination, results files."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest

from tricopter.analysis.metrics import tracking_errors
from tricopter.cli import main
from tricopter.dynamics.trim import trim
from tricopter.params import read_toml
from tricopter.references.setpoint import REF_POS
from tricopter.sensors.suite import MEAS_EULER
from tricopter.sim import SimResult, load_scenario, run_scenario
from tricopter.sim.scenario import scenario_from_table
from tricopter.state import I_P_Z, INPUT_SIZE, OMEGA, STATE_NAMES

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def hover():
    return run_scenario(load_scenario(ROOT / "scenarios" / "hover_pid.toml"))


def short(path: str, duration_s: float, **changes):
    s = load_scenario(ROOT / "scenarios" / path)
    return dataclasses.replace(s, sim=dataclasses.replace(s.sim, duration_s=duration_s), **changes)


def test_hover_pid_holds_attitude_and_altitude(hover):
    """Acceptance of issue 2: roll and pitch within 2 deg, altitude within 5 cm after 5 s (true state)."""
    assert hover.termination == "completed"
    assert hover.t_end_s == pytest.approx(30.0)
    err = tracking_errors(hover, "true")
    after = hover.t_s >= 5.0
    assert np.max(np.abs(err[after, 0])) < 2.0
    assert np.max(np.abs(err[after, 1])) < 2.0
    assert np.max(np.abs(err[after, 3])) < 0.05
    # and it really started away from the set point (5, -4, 8 deg at 0.7 m)
    assert err[0, 0] == pytest.approx(5.0, abs=1e-9)
    assert hover.state[0, I_P_Z] == pytest.approx(0.7)
    # the metrics in the summary are the same numbers
    assert hover.metrics["tracking"]["alt_m"]["max_abs"] == pytest.approx(np.max(np.abs(err[after, 3])))


def test_hover_pid_nominal_model_differs_from_truth(hover):
    s = load_scenario(ROOT / "scenarios" / "hover_pid.toml")
    assert s.controller_model.rotor.thrust_coeff_Ns2prad2 != s.vehicle.rotor.thrust_coeff_Ns2prad2
    # the actuators settle at the TRUE plant's trim although the controller's b is 15 % off
    op = trim(s.vehicle, s.mount)
    late = hover.t_s > 20.0
    omega_mean = hover.state[late][:, OMEGA].mean(axis=0)
    np.testing.assert_allclose(omega_mean, op.omega_radps, rtol=0.01)


def test_same_seed_identical_other_seed_changes_noise_only():
    s = short("wind_testbed_pid.toml", 1.0)
    a, b = run_scenario(s), run_scenario(s)
    for field in ("state", "measurement", "command", "external", "signals"):
        np.testing.assert_array_equal(getattr(a, field), getattr(b, field))
    c = run_scenario(s, seed=s.seed + 1)
    # the noise differs...
    noise_a = a.measurement[:, MEAS_EULER] - a.euler_rad
    noise_c = c.measurement[:, MEAS_EULER] - c.euler_rad
    assert np.max(np.abs(noise_a - noise_c)) > 1e-4
    # ...the deterministic inputs do not
    np.testing.assert_array_equal(a.reference, c.reference)
    np.testing.assert_array_equal(a.t_s, c.t_s)
    np.testing.assert_array_equal(a.state[0], c.state[0])


def test_deterministic_disturbances_do_not_depend_on_the_seed():
    s = short("wind_testbed_pid.toml", 0.5)
    table = dict(s.table)
    table["disturbances"] = [
        {"type": "wrench_window", "start_s": 0.1, "end_s": 0.4, "ramp_s": 0.05, "torque_B_Nm": [0.01, 0.0, 0.0]}
    ]
    table["duration_s"] = 0.5
    sc = scenario_from_table(table, base_dir=ROOT / "scenarios")
    a, b = run_scenario(sc, seed=1), run_scenario(sc, seed=2)
    np.testing.assert_array_equal(a.external, b.external)
    assert np.max(np.abs(a.external)) == pytest.approx(0.01)


class _RollHard:
    """A broken controller: rotor 1 at full speed, rotor 2 at minimum."""

    rate_hz = 500.0
    signal_names = ("k",)

    def reset(self, rng):
        self.k = 0

    def update(self, t_s, y, ref):
        self.k += 1
        return np.array([3200.0, 100.0, 2130.0, 0.0])

    def signals(self):
        return np.array([float(self.k)])


class _NaNAfter:
    rate_hz = 500.0
    signal_names = ()

    def reset(self, rng):
        self.k = 0

    def update(self, t_s, y, ref):
        self.k += 1
        u = np.array([850.0, 850.0, 2130.0, -0.061])
        return u if self.k < 50 else u * math.nan

    def signals(self):
        return np.zeros(0)


def _simulate_with(controller, x0, scenario):
    from tricopter.sensors.suite import SensorSuite
    from tricopter.sim.scenario import build_disturbances
    from tricopter.sim.simulator import simulate

    # an arbitrary start state (run_scenario starts from the scenario's [initial])
    return simulate(
        scenario.vehicle,
        controller,
        SensorSuite(scenario.sensors, 1.0 / scenario.sim.control_rate_hz),
        build_disturbances(scenario.disturbance_specs),
        scenario.reference,
        x0,
        scenario.sim,
        np.random.default_rng(0),
        mount=scenario.mount,
        limits=scenario.limits,
    )


def test_divergence_stops_with_reason_and_keeps_the_record():
    s = short("hover_pid.toml", 10.0)
    x0 = trim(s.vehicle, s.mount).state
    r = _simulate_with(_RollHard(), x0, s)
    assert r.termination == "attitude_limit"
    assert 0.0 < r.t_end_s < 2.0
    n = r.t_s.size
    assert r.state.shape == (n, len(STATE_NAMES)) and r.command.shape == (n, INPUT_SIZE)
    # every row up to the end is kept; the last row is the state that crossed the 80 deg bound
    assert np.all(np.diff(r.t_s) > 0) and r.t_s[-1] == pytest.approx(r.t_end_s)
    assert abs(np.degrees(r.euler_rad[-1, 0])) > 80.0
    assert abs(np.degrees(r.euler_rad[-2, 0])) < 80.0
    assert r.signals[-2, 0] == n - 1  # the controller ran once per logged period


def test_nonfinite_command_stops():
    s = short("hover_pid.toml", 5.0)
    r = _simulate_with(_NaNAfter(), trim(s.vehicle, s.mount).state, s)
    assert r.termination == "nonfinite_command"
    assert r.t_end_s == pytest.approx(49 / 500.0)
    assert np.all(np.isfinite(r.state))


def test_ground_impact_stops_a_falling_vehicle():
    s = short("free_flight_steps.toml", 5.0)

    class Off(_RollHard):
        def update(self, t_s, y, ref):
            return np.zeros(INPUT_SIZE)

    x0 = trim(s.vehicle, s.mount).state.copy()
    x0[I_P_Z] = 2.0
    r = _simulate_with(Off(), x0, s)
    assert r.termination == "ground_impact"
    # free fall from 2 m (rotors spin down over 30 ms, drag is small): about sqrt(2 h / g)
    assert r.t_end_s == pytest.approx(math.sqrt(2 * 2.0 / 9.8), abs=0.1)
    assert r.state[-1, I_P_Z] == 0.0


def test_results_round_trip_and_columns(hover, tmp_path):
    hover.save(tmp_path)
    back = SimResult.load(tmp_path)
    for field in ("t_s", "state", "measurement", "reference", "command", "applied", "external", "signals"):
        np.testing.assert_array_equal(getattr(back, field), getattr(hover, field))
    assert back.signal_names == hover.signal_names
    assert back.metrics == json.loads(json.dumps(hover.metrics))
    summary = json.loads((tmp_path / "summary.json").read_text())
    for key in ("termination_reason", "t_end_s", "seed", "version", "scenario", "metrics"):
        assert key in summary
    assert summary["termination_reason"] == "completed" and summary["seed"] == 1
    assert summary["scenario"]["vehicle"]["preset"] == "jin2017"
    df = hover.to_dataframe()
    assert len(df) == hover.t_s.size
    for col in ("t_s", "p_W_z_m", "roll_rad", "omega1_radps", "tilt_rad", "meas_roll_rad", "ref_alt_m"):
        assert col in df.columns
    assert "cmd_omega1_radps" in df.columns and "ctrl_tau_des_x_Nm" in df.columns
    np.testing.assert_allclose(df["ref_alt_m"].to_numpy(), hover.reference[:, REF_POS][:, 3])


def test_progress_is_reported():
    seen = []
    run_scenario(short("hover_pid.toml", 0.5), progress=seen.append)
    assert seen[-1] == 1.0 and seen == sorted(seen) and len(seen) >= 50


def test_cli_run_trim_plot(tmp_path, capsys):
    scenario = tmp_path / "s.toml"
    text = (ROOT / "scenarios" / "hover_pid.toml").read_text().replace("duration_s = 30.0", "duration_s = 1.0")
    scenario.write_text(text)
    out = tmp_path / "out"
    assert main(["run", str(scenario), "--out", str(out), "--quiet", "--seed", "4"]) == 0
    for f in ("timeseries.parquet", "summary.json", "attitude.png", "altitude.png", "actuators.png"):
        assert (out / f).is_file(), f
    assert json.loads((out / "summary.json").read_text())["seed"] == 4
    (out / "attitude.png").unlink()
    assert main(["plot", str(out)]) == 0
    assert (out / "attitude.png").is_file()
    assert main(["plot", str(tmp_path)]) == 2
    capsys.readouterr()
    assert main(["trim", "--vehicle", "jin2017", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert set(data) >= {"omega_radps", "tilt_rad", "roll_rad", "residual_norm"}
    assert data["omega_radps"][0] == pytest.approx(847.5, abs=2.0)
    assert data["omega_radps"][2] == pytest.approx(2131.0, abs=5.0)
    assert math.degrees(data["tilt_rad"]) == pytest.approx(-3.49, abs=0.01)
    assert data["residual_norm"] < 1e-9
    assert main(["trim", "--vehicle", "jin2017"]) == 0
    text = capsys.readouterr().out
    assert "krad/s" in text and "rpm" in text and "roll" in text


@pytest.mark.parametrize("command", ["run", "validate", "trim", "plot"])
def test_help(command, capsys):
    with pytest.raises(SystemExit) as info:
        main([command, "--help"])
    assert info.value.code == 0
    assert "usage: tricopter " + command in capsys.readouterr().out


def test_bench_help():
    with pytest.raises(SystemExit) as info:
        main(["bench", "--help"])
    assert info.value.code == 0


def test_without_random_channels_the_seed_changes_nothing():
    """Noiseless sensors and deterministic disturbances: another seed gives the identical run."""
    table = read_toml(ROOT / "scenarios" / "wind_testbed_pid.toml")
    table["duration_s"] = 1.0
    table["sensors"] = {"noiseless": True}
    table["disturbances"] = [
        {"type": "push", "start_s": 0.2, "end_s": 0.3, "torque_B_Nm": [0.1, 0.0, 0.0]},
        {"type": "wind_gust", "start_s": 0.1, "end_s": 0.9, "velocity_W_mps": [1.0, 0.0, 0.0]},
    ]
    s = scenario_from_table(table, base_dir=ROOT / "scenarios")
    a, b = run_scenario(s, seed=1), run_scenario(s, seed=99)
    for field in ("state", "measurement", "command", "external", "signals"):
        np.testing.assert_array_equal(getattr(a, field), getattr(b, field))
