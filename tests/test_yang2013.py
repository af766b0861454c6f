"""Yang, Cui & Yu (2013) reproduction: linear model, PID study, LQG recovery and redesign.

The reference numbers are those of docs/yang2013-notes.md (§2 model, §3 PID, §4 LQG).
"""

from __future__ import annotations

import json
import math

import control
import numpy as np
import pytest

from tricopter import load_vehicle
from tricopter.experiments import yang2013 as Y

YANG = load_vehicle("yang2013")
M, L_ARM, IX, IY, IZ, G = 5.4, 1.0, 0.92, 0.92, 0.78, 9.81
PID_CHANNELS = ("z", "zdot", "phi", "theta", "psi")
PID_VARIANTS = ("P", "PI", "PID_unit", "PID_tuned")
METRIC_KEYS = {"stable", "rise_s", "overshoot_pct", "settling_s", "peak"}
DOUBLE_INTEGRATORS = ("z", "phi", "theta", "psi")


@pytest.fixture(scope="module")
def reproduction(tmp_path_factory):
    out = tmp_path_factory.mktemp("yang2013")
    return out, Y.run_reproduction(out)


# --- 1. linear models -----------------------------------------------------------------------------


@pytest.mark.parametrize("K", [0.0, 0.7])
def test_linearization_equals_the_analytic_model(K):
    lin = Y.virtual_input_model(YANG, K=K)
    ref = Y.analytic_model(M, L_ARM, IX, IY, IZ, G, K)
    for name in "ABCD":
        np.testing.assert_allclose(getattr(lin, name), getattr(ref, name), rtol=1e-7, atol=1e-8, err_msg=name)
    assert list(lin.state_labels)[:6] == ["p_W_x_m", "p_W_y_m", "p_W_z_m", "roll_rad", "pitch_rad", "yaw_rad"]


@pytest.mark.parametrize("K", [0.0, 0.7])
def test_ten_state_layout_equals_the_corrected_eq_14(K):
    lin = Y.ten_state_model(YANG, K=K)
    ref = Y.analytic_ten_state_model(M, L_ARM, IX, IY, IZ, G, K)
    for name in "ABCD":
        np.testing.assert_allclose(getattr(lin, name), getattr(ref, name), rtol=1e-7, atol=1e-8, err_msg=name)
    np.testing.assert_array_equal(lin.C, np.hstack([np.zeros((4, 6)), np.eye(4)]))
    # the reduction drops x and y without changing G(s)
    s = 0.3 + 1.7j
    np.testing.assert_allclose(
        lin(s), Y.virtual_input_model(YANG, K=K)(s), rtol=1e-9, atol=1e-12, err_msg="G(s) differs"
    )


def test_channel_transfer_functions_have_the_papers_numbers():
    plants = Y.channel_plants(YANG)
    expected = {
        "z": (1 / M, 2),
        "zdot": (1 / M, 1),
        "phi": (L_ARM / IX, 2),
        "theta": (L_ARM / IY, 2),
        "psi": (L_ARM / IZ, 2),
    }
    for name, (b, order) in expected.items():
        num, den = plants[name].num[0][0], plants[name].den[0][0]
        assert num == pytest.approx([b], rel=1e-7), name
        np.testing.assert_array_equal(den, np.r_[1.0, np.zeros(order)])
    gains = Y.channel_gains(YANG)
    assert [round(gains[n], 4) for n in ("z", "phi", "psi")] == [0.1852, 1.087, 1.2821]


def test_drag_gives_one_over_s_times_m_s_plus_K():
    K = 0.5
    plants = Y.channel_plants(YANG, K=K)
    for name, ref in (("z", control.tf([1.0], [M, K, 0.0])), ("zdot", control.tf([1.0], [M, K]))):
        for s in (0.2j, 1.0 + 2.0j, 5.0):
            assert complex(plants[name](s)) == pytest.approx(complex(ref(s)), rel=1e-7), (name, s)
    # linear drag at the centre of mass leaves the attitude channels alone
    assert complex(plants["phi"](1j)) == pytest.approx(-L_ARM / IX, rel=1e-7)


def test_linearize_report_is_data_and_text():
    report = Y.linearize_report(YANG)
    again = json.loads(json.dumps(report))
    assert again == report
    assert np.asarray(report["model"]["A"]).shape == (12, 12)
    assert np.asarray(report["ten_state"]["C"]).shape == (4, 10)
    assert report["transfer_functions"]["phi"]["text"] == "1.087/s^2"
    assert report["transfer_functions"]["zdot"]["text"] == "0.1852/s"
    text = Y.format_linearize_report(report)
    for piece in ("0.1852/s^2", "1.282/s^2", "A (12x12)", "B (10x4)"):
        assert piece in text
    drag = Y.linearize_report(YANG, K=0.5)["transfer_functions"]["z"]["text"]
    assert drag == "0.1852/(s^2 + 0.09259 s)"


# --- 2. PID ---------------------------------------------------------------------------------------


@pytest.mark.parametrize("channel", DOUBLE_INTEGRATORS)
def test_p_is_undamped_and_pi_unstable_on_double_integrators(channel):
    G_ = Y.channel_plants(YANG)[channel]
    b = Y.channel_gains(YANG)[channel]
    p_loop = control.feedback(Y.pid_controller(Y.PidGains(1.0)) * G_, 1)
    pi_loop = control.feedback(Y.pid_controller(Y.PidGains(1.0, 1.0)) * G_, 1)
    p_poles = control.poles(p_loop)
    np.testing.assert_allclose(p_poles.real, 0.0, atol=1e-9)  # s² + b = 0
    np.testing.assert_allclose(np.sort(np.abs(p_poles.imag)), [math.sqrt(b)] * 2, rtol=1e-9)
    assert Y.loop_metrics(p_loop).status is Y.LoopStatus.UNDAMPED
    # s³ + b s + b has no s² term: a root in the right half plane for every b > 0
    assert control.poles(pi_loop).real.max() > 0.0
    assert Y.loop_metrics(pi_loop).status is Y.LoopStatus.UNSTABLE


def test_unit_and_tuned_pid_match_the_notes(reproduction):
    _, m = reproduction
    pid = m["pid"]
    phi, psi = pid["phi"]["PID_unit"], pid["psi"]["PID_unit"]
    assert phi["overshoot_pct"] == pytest.approx(65.8, abs=0.3)
    assert phi["settling_s"] == pytest.approx(71.2, abs=0.5)
    assert phi["rise_s"] == pytest.approx(0.69, abs=0.02)
    assert psi["overshoot_pct"] == pytest.approx(59.1, abs=0.3)
    assert psi["settling_s"] == pytest.approx(31.4, abs=0.5)
    assert pid["z"]["PID_unit"]["stable"] is False and pid["z"]["PID_unit"]["status"] == "unstable"
    assert pid["zdot"]["P"]["settling_s"] == pytest.approx(math.log(50.0) * M, rel=0.01)  # pole at -1/m
    for ch in DOUBLE_INTEGRATORS:
        assert pid[ch]["P"]["status"] == "undamped" and pid[ch]["P"]["settling_s"] is None
        assert pid[ch]["PI"]["status"] == "unstable" and pid[ch]["PI"]["peak"] is None
        tuned = pid[ch]["PID_tuned"]
        assert tuned["stable"] and tuned["settling_s"] <= 2.1
        assert tuned["overshoot_pct"] == pytest.approx(25.9, abs=0.3)
    assert pid["phi"]["PID_tuned"]["gains"] == pytest.approx([5.62, 2.65, 3.79], abs=0.01)
    assert pid["z"]["PID_tuned"]["gains"] == pytest.approx([33.0, 15.6, 22.3], abs=0.1)
    assert pid["psi"]["PID_tuned"]["gains"] == pytest.approx([4.77, 2.25, 3.22], abs=0.01)
    assert pid["zdot"]["PID_tuned"]["settling_s"] <= 2.1


# --- 3. LQG ---------------------------------------------------------------------------------------


@pytest.mark.parametrize("channel", ["zdot", "phi", "psi"])
def test_recovered_compensators_equal_the_printed_ones(channel):
    b_inverted = 1.0 / Y.channel_gains(YANG)[channel]
    rec = Y.recover_lqg(channel, b_inverted)
    assert rec.chosen.admissible
    assert rec.errors["max_pct"] < 0.5
    # independent check: the weights through control.lqr / control.lqe give the printed zpk
    again = Y.lqg_design(b_inverted, rec.design.order, rec.chosen.q, rec.chosen.w).zpk
    assert Y.compensator_errors(again, Y.PRINTED_COMPENSATORS[channel])["max_pct"] < 0.5


@pytest.mark.parametrize(
    ("channel", "b", "q", "w"),
    [
        ("phi", IX, [1053.0, 1.86], [1.389, 1.414]),
        ("psi", IZ, [1059.0, 2.37], [1.389, 1.414]),
        ("zdot", M, [1000.0], [4.4]),
    ],
)
def test_notes_rounded_weights_reproduce_the_printed_compensators(channel, b, q, w):
    zpk = Y.lqg_design(b, 1 if channel == "zdot" else 2, q, w).zpk
    assert Y.compensator_errors(zpk, Y.PRINTED_COMPENSATORS[channel])["max_pct"] < 0.5


def test_phi_and_psi_share_one_kalman_filter():
    gains = Y.channel_gains(YANG)
    w_phi = Y.recover_lqg("phi", 1.0 / gains["phi"]).chosen.w
    w_psi = Y.recover_lqg("psi", 1.0 / gains["psi"]).chosen.w
    np.testing.assert_allclose(w_phi, w_psi, rtol=5e-3)
    np.testing.assert_allclose(w_phi, [1.389, 1.414], rtol=2e-3)


@pytest.mark.parametrize("channel", ["phi", "psi"])
def test_physical_gains_need_a_negative_weight(channel):
    b = Y.channel_gains(YANG)[channel]
    sols = Y.physical_inverse(channel, b)
    assert sols, "the inversion found no real solution"
    for s in sols:
        # each solution is exact (the compensator is reproduced) but not an LQG design
        A, B, C = Y.integrator_plant(b, 2)
        zpk = Y.ZpkForm.from_lti(Y.lqg_compensator(A, B, C, np.array([s.k]), np.array(s.L)))
        assert Y.compensator_errors(zpk, Y.PRINTED_COMPENSATORS[channel])["max_pct"] < 1e-6
        assert s.min_weight < 0.0 and not s.admissible
    if channel == "psi":
        assert max(s.min_weight for s in sols) < -5.0
        _, err = Y.best_psd_fit(channel, b)
        assert err["max_pct"] > 5.0  # the closest positive-weight design is far off


def test_physical_z_design_would_settle_in_55_s(reproduction):
    _, m = reproduction
    b = Y.channel_gains(YANG)["zdot"]
    assert any(s.admissible for s in Y.physical_inverse("zdot", b))
    loop = m["lqg"]["zdot"]["printed_on_physical"]
    assert loop["settling_s"] == pytest.approx(54.9, abs=0.3)
    assert m["lqg"]["z"]["printed_on_physical"]["stable"] is False


def test_redesigned_loops_settle_within_2_1_s(reproduction):
    _, m = reproduction
    for ch in PID_CHANNELS:
        red = m["lqg"][ch]["redesign"]
        assert red["stable"] and red["settling_s"] <= 2.1, ch
        assert red["peak"] < 1.5
    phi = m["lqg_weights"]["phi"]["redesign"]
    assert phi["k"] == pytest.approx([8.18, 3.88], abs=0.01)
    assert phi["regulator_wc_radps"] == pytest.approx(2.98, abs=0.01)


def test_printed_compensators_on_their_plants_match_the_notes(reproduction):
    _, m = reproduction
    lqg = m["lqg"]
    assert lqg["zdot"]["as_designed"]["settling_s"] == pytest.approx(1.87, abs=0.02)
    assert lqg["phi"]["as_designed"]["overshoot_pct"] == pytest.approx(24.5, abs=0.2)
    assert lqg["phi"]["printed_on_physical"]["settling_s"] == pytest.approx(4.95, abs=0.05)
    assert lqg["psi"]["printed_on_physical"]["overshoot_pct"] == pytest.approx(32.1, abs=0.2)


# --- 4. reproduction -----------------------------------------------------------------------------


def test_metrics_json_schema(reproduction):
    out, m = reproduction
    on_disk = json.loads((out / "metrics.json").read_text(encoding="utf-8"))
    assert on_disk == json.loads(json.dumps(m))
    assert set(on_disk["pid"]) == set(PID_CHANNELS)
    for ch in PID_CHANNELS:
        assert set(on_disk["pid"][ch]) == set(PID_VARIANTS)
        for v in PID_VARIANTS:
            entry = on_disk["pid"][ch][v]
            assert METRIC_KEYS <= set(entry)
            assert isinstance(entry["stable"], bool)
            if not entry["stable"]:
                assert all(entry[k] is None for k in METRIC_KEYS - {"stable"})
        assert {"printed_on_physical", "as_designed", "redesign"} <= set(on_disk["lqg"][ch])
        for loop in on_disk["lqg"][ch].values():
            assert METRIC_KEYS <= set(loop)
        comp = on_disk["compensators"][ch]
        for key in ("printed", "recovered", "redesign"):
            assert set(comp[key]) == {"gain", "zeros", "poles"}
            assert all(len(p) == 2 for p in comp[key]["poles"])
    phi = on_disk["compensators"]["phi"]["printed"]
    assert phi["gain"] == 73.12 and phi["zeros"] == [-0.5279]
    assert sorted(map(tuple, phi["poles"])) == [(-4.885, -4.731), (-4.885, 4.731)]
    md = (out / "metrics.md").read_text(encoding="utf-8")
    assert "80-100 s" in md and "within 1.5" in md and "73.12" in md
    for ch in PID_CHANNELS:
        assert (out / f"pid_step_{ch}.png").stat().st_size > 0
        assert (out / f"lqg_{ch}.png").stat().st_size > 0


def test_notes_one_dof_redesign_compensator_is_at_wc_2_656_not_2_98():
    """A correction to yang2013-notes §4: its 1-DOF K(s) = 213.3(s+1.341)/(s²+13.15s+86.41) is the
    redesign at wc = 2.656 rad/s (which makes the 1-DOF loop settle in 2 s), not at the stated 2.98."""
    b = Y.channel_gains(YANG)["phi"]
    notes = Y.ZpkForm.from_lti(control.tf([213.3, 213.3 * 1.341], [1.0, 13.15, 86.41]))
    at_2656 = Y.ZpkForm.from_lti(Y._redesign_at(b, 2, 2.656, 2.5).compensator)
    at_298 = Y.ZpkForm.from_lti(Y._redesign_at(b, 2, 2.98, 2.5).compensator)
    assert Y.compensator_errors(at_2656, notes)["max_pct"] < 0.5
    assert Y.compensator_errors(at_298, notes)["max_pct"] > 10.0
