"""The compiled adaptive super-twisting controller equals the readable one, for every option."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from tricopter.control.adaptive_st import AdaptiveSTGains, AdaptiveSuperTwisting
from tricopter.dynamics import rk4_step
from tricopter.dynamics.integrate import normalize_attitude
from tricopter.fast.ctrl_adaptive_st import CP_SIZE, CS_B_HAT, CS_R_HAT, CS_SIZE, CS_V, N_SIGNALS, pack, update
from tricopter.params import load_vehicle
from tricopter.sensors.suite import SensorSuite
from tricopter.sim.scenario import build_controller, initial_state, load_scenario

SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios"
JIN = load_vehicle("jin2017")
YANG = load_vehicle("yang2013")
RTOL = 1e-12

OPTIONS = {
    "default": {},
    "literal": {"gain_reading": "literal"},
    "paper": {"gradient": "paper"},
    "project_r": {"project_r": True, "r_min": 0.0, "r_max": 0.003, "r_hat0": 0.002},
    "freeze": {"freeze_on_saturation": True},
    "dead_zone": {"dead_zone": 0.3},
    "attitude": {"priority": "attitude"},
    "everything": {
        "priority": "attitude",
        "freeze_on_saturation": True,
        "project_r": True,
        "r_max": 0.01,
        "dead_zone": 0.1,
        "gradient": "paper",
        "gain_reading": "literal",
    },
}
# yang2013's b is 79 N/(krad/s)^2: estimates and bounds around it (the defaults are for jin2017)
YANG_ESTIMATES = {"b_hat0": 70.0, "b_lower": 40.0, "b_upper": 120.0, "epsilon": 5.0}


def controller(options: dict, vehicle=JIN, rate_hz=500.0) -> AdaptiveSuperTwisting:
    ctrl = AdaptiveSuperTwisting(vehicle, replace(AdaptiveSTGains(), **options), rate_hz)
    ctrl.reset(np.random.default_rng(0))
    return ctrl


def varied_inputs(rng: np.random.Generator, hover_alt: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """One (y, ref): near hover, large errors (mixer saturation, tilt limit, negative collective
    demands when far above the reference), yaw measurement and reference up to ±3.5 rad (wrap)."""
    scale = rng.choice([0.005, 0.05, 0.3, 1.0])
    y = np.empty(12)
    y[0:2] = rng.uniform(-1.2, 1.2, 2) * scale
    y[2] = rng.uniform(-3.5, 3.5)
    y[3:6] = rng.normal(size=3) * 3.0 * scale
    y[6:8] = rng.normal(size=2)
    y[8] = hover_alt + rng.normal() * 3.0 * scale
    y[9:12] = rng.normal(size=3) * 2.0 * scale
    ref = np.empty(12)
    ref[0:2] = rng.uniform(-0.3, 0.3, 2) * scale
    ref[2] = rng.uniform(-3.5, 3.5)
    ref[3] = hover_alt + rng.uniform(-0.5, 0.5)
    ref[4:8] = rng.normal(size=4) * scale
    ref[8:12] = rng.normal(size=4) * scale
    return y, ref


def check_step(ctrl, cp, cs, t, y, ref, u_f, sig_f, sync=False):
    """One update of both; ``sync`` first copies the readable state into ``cs`` (a per-call check:
    the projections' thin boundary layers amplify the last-bit differences of the estimates)."""
    if sync:
        cs[CS_V : CS_V + 4] = ctrl.v
        cs[CS_B_HAT], cs[CS_R_HAT] = ctrl.b_hat, ctrl.r_hat
    u = ctrl.update(t, y, ref)
    sig = ctrl.signals()
    update(t, y, ref, cp, cs, u_f, sig_f)
    np.testing.assert_allclose(u_f, u, rtol=RTOL, atol=1e-12)
    np.testing.assert_allclose(sig_f, sig, rtol=RTOL, atol=1e-14)
    np.testing.assert_allclose(cs[CS_V : CS_V + 4], ctrl.v, rtol=RTOL, atol=1e-14)
    assert cs[CS_B_HAT] == pytest.approx(ctrl.b_hat, rel=RTOL, abs=1e-14)
    assert cs[CS_R_HAT] == pytest.approx(ctrl.r_hat, rel=RTOL, abs=1e-14)
    return u, sig


def test_pack_shapes_and_reset_state():
    ctrl = controller({"b_hat0": 0.7, "r_hat0": 0.01})
    cp, cs = pack(ctrl)
    assert cp.shape == (CP_SIZE,) and cs.shape == (CS_SIZE,)
    assert N_SIGNALS == len(ctrl.signal_names) == 11
    np.testing.assert_array_equal(cs, [0.0, 0.0, 0.0, 0.0, 0.7, 0.01])


@pytest.mark.parametrize("name", sorted(OPTIONS))
@pytest.mark.parametrize("vehicle", ["jin2017", "yang2013"])
def test_varied_steps_equal_readable(name, vehicle):
    """400 steps of varied (y, ref) per option, each call from the readable controller's state;
    the branches of the option are all exercised."""
    params = JIN if vehicle == "jin2017" else YANG
    options = OPTIONS[name] if vehicle == "jin2017" else {**YANG_ESTIMATES, **OPTIONS[name]}
    ctrl = controller(options, params)
    cp, cs = pack(ctrl)
    rng = np.random.default_rng(sum(map(ord, name + vehicle)))
    u_f, sig_f = np.empty(4), np.empty(N_SIGNALS)
    n_sat = n_tilt_limit = n_below_dz = n_negative = 0
    r_hats = []
    for k in range(400):
        y, ref = varied_inputs(rng, hover_alt=1.0)
        if k % 50 == 0:
            y[8] = ref[3] + 20.0  # far above: a negative collective demand
            n_negative += 1
        u, sig = check_step(ctrl, cp, cs, k * ctrl.dt_s, y, ref, u_f, sig_f, sync=True)
        n_sat += sig[10] == 1.0
        n_tilt_limit += abs(u[3]) == params.servo.tilt_max_rad
        n_below_dz += np.any(np.abs(sig[:4]) < 0.3)
        r_hats.append(ctrl.r_hat)
    assert 20 < n_sat < 390, n_sat
    assert n_tilt_limit > 5
    assert n_below_dz > 5
    if options.get("project_r") and vehicle == "jin2017":
        assert max(r_hats) > options["r_max"]  # the projection is active


@pytest.mark.parametrize("name", sorted(OPTIONS))
def test_closed_loop_equal_readable(name):
    """The jin2017 experiment's start (test bed, 5°/-4°/8° initial attitude, 0.3 m below the
    reference, sensor noise) for 1.5 s: the readable controller flies the readable plant, the port
    is fed the same measurements; b_hat, r_hat and v evolve as in a real run."""
    scenario = load_scenario(SCENARIOS / "jin2017_experiment.toml")
    base = build_controller(scenario)
    ctrl = AdaptiveSuperTwisting(base.model, replace(base.gains, **OPTIONS[name]), base.rate_hz)
    rng = np.random.default_rng(scenario.seed)
    rng_sensors, _, rng_ctrl = rng.spawn(3)
    sensors = SensorSuite(scenario.sensors, ctrl.dt_s)
    sensors.reset(rng_sensors)
    ctrl.reset(rng_ctrl)
    cp, cs = pack(ctrl)
    x = initial_state(scenario)
    n_sub = round(ctrl.dt_s / scenario.sim.dt_s)
    u_f, sig_f = np.empty(4), np.empty(N_SIGNALS)
    ref = np.zeros(12)
    ref[3] = 1.0
    b_hat0 = ctrl.b_hat
    for k in range(750):
        t = k * ctrl.dt_s
        if k == 300:
            ref[2] = 0.4  # a yaw step
        y = sensors.measure(x)
        u, _ = check_step(ctrl, cp, cs, t, y, ref, u_f, sig_f)
        for _ in range(n_sub):
            x = normalize_attitude(rk4_step(x, u, scenario.vehicle, scenario.sim.dt_s, mount=scenario.mount))
    assert abs(ctrl.b_hat - b_hat0) > 1e-4
    assert np.any(ctrl.v != 0.0)
