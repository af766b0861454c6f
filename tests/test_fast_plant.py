"""The compiled plant equals the readable one (derivatives, RK4 steps, whole open-loop runs)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tricopter.dynamics import Mount, derivatives, rk4_step, trim
from tricopter.fast import PARAM_NAMES, PARAM_SIZE, derivatives_fast, pack_vehicle, rk4_step_fast
from tricopter.params import load_vehicle
from tricopter.rotation import quat_normalize
from tricopter.state import EXT_SIZE, EXT_WIND_W, I_TILT, INPUT_SIZE, OMEGA, Q_WB, STATE_SIZE, V_W, W_B

VEHICLES = {
    "jin2017": load_vehicle("jin2017").replace(
        **{"drag.linear_Nspm": [0.1, 0.2, 0.3], "drag.center_of_pressure_B_m": [0.01, -0.02, 0.03]}
    ),
    "yang2013": load_vehicle("yang2013").replace(**{"geometry.rotor_height_m": 0.05}),
    "ablated": load_vehicle("jin2017").replace(
        **{"effects.tail_side_force": False, "effects.tail_reaction_pitch": False}
    ),
}
finite = st.floats(-1.0, 1.0)


def test_packed_layout():
    p = VEHICLES["jin2017"]
    v = pack_vehicle(p)
    assert v.shape == (PARAM_SIZE,) == (len(PARAM_NAMES),)
    assert v[PARAM_NAMES.index("mass_kg")] == p.mass_kg
    assert v[PARAM_NAMES.index("J_11")] == p.J[1, 1]
    assert v[PARAM_NAMES.index("tilt_max_rad")] == p.servo.tilt_max_rad


@settings(max_examples=80, deadline=None)
@given(
    name=st.sampled_from(sorted(VEHICLES)),
    mount=st.sampled_from([Mount.FREE, Mount.TESTBED]),
    v=st.tuples(finite, finite, finite),
    q=st.tuples(finite, finite, finite, finite).filter(lambda q: sum(c * c for c in q) > 0.1),
    w=st.tuples(finite, finite, finite),
    omega=st.tuples(*[st.floats(0.0, 4000.0)] * 3),
    tilt=st.floats(-0.8, 0.8),
    u=st.tuples(*[st.floats(-100.0, 5000.0)] * 3, st.floats(-1.5, 1.5)),
    ext=st.tuples(*[st.floats(-2.0, 2.0)] * EXT_SIZE),
)
def test_derivatives_equal_the_readable_plant(name, mount, v, q, w, omega, tilt, u, ext):
    params = VEHICLES[name]
    x = np.zeros(STATE_SIZE)
    x[V_W], x[Q_WB], x[W_B], x[OMEGA], x[I_TILT] = v, quat_normalize(np.array(q)), w, omega, tilt
    u, ext = np.array(u), np.array(ext)
    expected = derivatives(x, u, params, ext, mount)
    got = np.empty(STATE_SIZE)
    derivatives_fast(x, u, pack_vehicle(params), ext, int(mount), got)
    np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-12 * (1.0 + np.abs(expected).max()))


@pytest.mark.parametrize("name", sorted(VEHICLES))
def test_open_loop_run_equals_the_readable_plant(name):
    params = VEHICLES[name]
    op = trim(params, Mount.FREE)
    x_ref = op.state.copy()
    x_ref[W_B] = [0.3, -0.2, 0.1]
    x_fast = x_ref.copy()
    u = op.command * np.array([1.01, 0.99, 1.0, 1.0]) + np.array([0.0, 0.0, 0.0, 0.05])
    ext = np.zeros(EXT_SIZE)
    ext[EXT_WIND_W] = [1.0, -0.5, 0.2]
    p = pack_vehicle(params)
    work = np.empty((5, STATE_SIZE))
    out = np.empty(STATE_SIZE)
    for _ in range(500):
        x_ref = rk4_step(x_ref, u, params, 1e-3, ext)
        rk4_step_fast(x_fast, u, p, ext, 1e-3, 0, out, work)
        x_fast, out = out.copy(), x_fast
    np.testing.assert_allclose(x_fast, x_ref, rtol=1e-9, atol=1e-12)
    assert INPUT_SIZE == u.size
