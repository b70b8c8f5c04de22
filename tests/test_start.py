"""Where a run starts (``Scenario.start``), the mission metrics and the verdicts' kinds.

Sources of the expected values: the trim of the plant a run flies
(:func:`ahv_analysis.controllers.start.plant_trim`, an independent root solve of the
plant's equilibrium) for the commands at ``t = 0``; the laws written out by hand from
eqs. (15), (35), (38), (39), (41), (48), (56) for the moves; the closed-form command
filter for the mission tolerances; the verdict rules of the reproduction page for the
verdicts.
"""

import math

import numpy as np
import pytest

from ahv_analysis.controllers.closedloop import build_closed_loop
from ahv_analysis.controllers.scenario import ScenarioError, paper_scenario
from ahv_analysis.controllers.start import plant_trim, trim_targets
from ahv_analysis.reporting.verdicts import VALUE_TOLERANCE, claim_verdicts


def _commands(labels, y):
    labels = list(labels)
    pick = {}
    for family in ("delta_c", "delta_e", "Phi_com"):
        name = f"{family}_cmd" if f"{family}_cmd" in labels else family
        pick[family] = float(y[labels.index(name)])
    return pick


def _both_paths_at_start(scenario, replace=None):
    fast = pytest.importorskip("ahv_analysis.simulation.fast")
    cl = build_closed_loop(scenario, replace=replace)
    y_ref = cl.system.output(0.0, cl.x0, np.zeros(0))
    system, params, x0 = fast.fast_inputs(cl)
    y_fast = system.outputs(0.0, x0, params)
    return cl, _commands(cl.system.output_labels, y_ref), \
        _commands(system.output_labels, y_fast)


@pytest.mark.parametrize("changes", [{}, {"actuators": "second-order"}, {"nominal": True},
                                     {"seed": 7, "time_varying": True}])
def test_consistent_start_commands_the_plants_own_trim_on_both_paths(changes):
    scenario = paper_scenario(**changes)
    cl, ref, fast = _both_paths_at_start(scenario)
    # the trim of the plant the run flies, solved on its own (not the nominal one)
    trim = plant_trim(scenario, cl.plant_set,
                      choking="rayleigh" if scenario.choking == "rayleigh"
                      else float(scenario.choking))
    target = trim_targets(trim)
    for family in ("delta_c", "delta_e", "Phi_com"):
        assert ref[family] == pytest.approx(target[family], abs=1e-9)
        assert fast[family] == pytest.approx(target[family], abs=1e-9)
    assert cl.start.mode == "consistent"
    assert cl.start.residual <= 1e-9
    assert set(cl.start.offsets) == {"gamma_deg", "alpha_deg", "V_adj_ftps"}


def test_consistent_start_moves_are_the_laws_inverted_by_hand():
    # (41): delta_c = -sign * k_gamma * tan(pi/2 * e_gamma / beta_gamma(0)), with e_h0 = 0
    # gamma_ref(0) = 0 (15), so gamma(0) - gamma_trim = e_gamma solves the canard's
    # equation; the elevator's through (35), (48), (56) with Q(0) = 0.
    s = paper_scenario()
    cl = build_closed_loop(s)
    trim = plant_trim(s, cl.plant_set)
    k_g, k_a, k_q = s.k_gamma, s.k_alpha, s.k_Q
    bg, ba, bq = (math.radians(w) for w in (s.beta_gamma_w0_deg, s.beta_alpha_w0_deg,
                                            s.beta_Q_w0_deg))
    sg = math.copysign(1.0, cl.nominal_set["CL_dc"])
    sq = math.copysign(1.0, cl.nominal_set["CM_de"])
    e_g = bg * 2.0 / math.pi * math.atan(-trim.delta_c / (sg * k_g))
    e_q = bq * 2.0 / math.pi * math.atan(-trim.delta_e / (sq * k_q))
    v_q = -e_q                                   # e_Q = Q - v_Q with Q(0) = 0
    e_a = ba * 2.0 / math.pi * math.atan(-v_q / k_a)
    alpha_nom0 = math.radians(s.alpha_nom_a_deg + s.alpha_nom_b_deg)
    alpha0 = e_a + alpha_nom0 - e_g              # e_alpha = alpha - (alpha_nom - e_gamma)
    assert cl.start.offsets["gamma_deg"] == pytest.approx(math.degrees(e_g), abs=1e-9)
    assert cl.start.offsets["alpha_deg"] == pytest.approx(
        math.degrees(alpha0 - trim.alpha), abs=1e-9)
    # (29) at e_V = 0 with Theta_hat(0) = 0: Phi_com = (g sin gamma - k_V V_adj) / thetaphi_psi
    labels = list(cl.system.output_labels)
    y = cl.system.output(0.0, cl.x0, np.zeros(0))
    tp = y[labels.index("thetaphi_psi")]
    gamma0 = cl.x0[list(cl.system.state_labels).index("plant_gamma")]
    v_adj = (cl.nominal_set["g0"] * math.sin(gamma0) - trim.Phi * tp) / s.k_V
    assert cl.start.offsets["V_adj_ftps"] == pytest.approx(v_adj, rel=1e-9)
    # e_V(0) stays the scenario's e_V0 = 0: V_des(0) moved against V_adj(0)
    assert y[labels.index("e_V")] == pytest.approx(0.0, abs=1e-9)


def test_initial_errors_are_answered_on_top_of_the_trim():
    # Sect. 3.1: e_V0 is a velocity measurement error.  The start is solved with zero
    # initial errors, then V_des(0) is offset: Phi_com(0) is the trim FER plus the FER
    # law's answer to e_V0, written out from (18), (26), (29) with Theta_hat(0) = 0:
    # Delta Phi = (-k_V e_tan / Upsilon + beta_dot(0) e / beta(0)) / (Theta_Phi^T Psi_Phi).
    e0 = -20.0
    s = paper_scenario(e_V0=e0)
    cl = build_closed_loop(s)
    zero = build_closed_loop(paper_scenario())
    labels = list(cl.system.output_labels)
    y = cl.system.output(0.0, cl.x0, np.zeros(0))
    assert y[labels.index("e_V")] == pytest.approx(e0, abs=1e-9)
    b0, bdot0 = s.beta_V_w0, -s.beta_V_tau * (s.beta_V_w0 - s.beta_V_winf)
    n = e0 / b0
    e_tan = math.tan(0.5 * math.pi * n)
    upsilon = math.pi * (1.0 + e_tan ** 2) / (2.0 * b0)
    tp = y[labels.index("thetaphi_psi")]
    expected = (-s.k_V * e_tan / upsilon + bdot0 * e0 / b0) / tp
    trim = trim_targets(plant_trim(s, cl.plant_set))
    assert y[labels.index("Phi_com")] - trim["Phi_com"] == pytest.approx(expected, rel=1e-9)
    # the plant's own moves are those of the zero-error case
    assert cl.start.offsets == pytest.approx(zero.start.offsets, rel=1e-12)


@pytest.mark.parametrize("controller", ["log_ppc", "abs", "lqr"])
def test_consistent_start_for_the_baselines(controller):
    from ahv_analysis.baselines.registry import get_controller

    scenario = paper_scenario(duration=5.0, n_points=51)
    spec = get_controller(controller)
    cl, ref, fast = _both_paths_at_start(scenario, replace=spec.blocks(scenario))
    target = trim_targets(plant_trim(scenario, cl.plant_set))
    matched = {k.removesuffix("_cmd") for k in cl.start.commands}
    assert {"delta_c", "delta_e"} <= matched
    for family in matched:
        assert ref[family] == pytest.approx(target[family], abs=1e-9)
        assert fast[family] == pytest.approx(target[family], abs=1e-9)


def test_no_consistent_start_inside_the_limits_is_refused():
    # The trim of the seed-2020 plant needs delta_e = 12.3 deg; clipped at 10 deg the
    # elevator law can never command it.
    with pytest.raises(ScenarioError, match="no initial state near the trim makes the "
                                            "laws command the trim's inputs"):
        build_closed_loop(paper_scenario(limit_surfaces=True, surface_limit_deg=10.0))


def test_zero_error_start_is_the_former_one():
    s = paper_scenario(start="zero-error")
    cl = build_closed_loop(s)
    labels = list(cl.system.output_labels)
    y = cl.system.output(0.0, cl.x0, np.zeros(0))
    # zero errors: the CDA and EDA laws command nothing at t = 0 (41), (56)
    assert y[labels.index("delta_c")] == pytest.approx(0.0, abs=1e-15)
    assert y[labels.index("delta_e")] == pytest.approx(0.0, abs=1e-15)
    # the plant at the nominal trim, whatever is drawn
    from ahv_analysis.analysis.trim import find_trim
    from ahv_analysis.model.plant import plant_params

    nominal = find_trim(s.V0, s.h0, 0.0, alpha=math.radians(s.alpha0_deg),
                        params=plant_params(cl.nominal_set))
    np.testing.assert_allclose(cl.x0[:9], nominal.states, rtol=0, atol=1e-12)
    assert cl.start.offsets == {}


def test_k_V_governor_other_than_k_V_is_refused():
    with pytest.raises(ScenarioError, match="k_V_governor = 3.0 must equal k_V = 5.0"):
        paper_scenario(k_V_governor=3.0)
    assert paper_scenario(k_V_governor=5.0).k_V_governor == 5.0


# -- mission metrics ---------------------------------------------------------------

@pytest.fixture(scope="module")
def default_and_choked():
    fast = pytest.importorskip("ahv_analysis.simulation.fast")
    from ahv_analysis.reporting.summary import summarize_run

    return (summarize_run(fast.simulate_fast(paper_scenario())),
            summarize_run(fast.simulate_fast(paper_scenario(choke_scale=0.8))))


def test_mission_metrics_of_a_completed_and_a_failed_run(default_and_choked):
    ok, choked = default_and_choked
    assert ok["all_bounds_held"] and ok["mission_completed"]
    assert ok["fer_saturated_at_end"] is False
    assert ok["fer_saturation_end_s"] is not None and ok["fer_saturation_end_s"] < 250.0
    # Choked to 0.8 the engine cannot climb and accelerate: every bound holds (the
    # governor moves V_ref onto the vehicle) but the mission fails, saturated to the end.
    assert choked["all_bounds_held"] is True
    assert choked["mission_completed"] is False
    assert choked["fer_saturated"] is True and choked["fer_saturated_at_end"] is True
    assert choked["fer_saturation_end_s"] is None
    assert choked["final_V_error_ftps"] < -1000.0
    assert ok["start"] == "consistent" and set(ok["initial_offsets"]) == {
        "gamma_deg", "alpha_deg", "V_adj_ftps"}


def test_default_run_meets_the_start_targets(default_and_choked):
    ok, _ = default_and_choked
    # no millisecond transient: the peak elevator deflection is below 20 deg and late
    assert ok["max_abs_delta_e_deg"] <= 20.0
    assert ok["t_max_abs_delta_e_s"] > 0.1


def test_default_run_meets_the_start_targets_on_python_control():
    # The other path: control.input_output_response (Radau) over the compiled closed
    # loop, the same 250-s default run; it agrees with the fast path (Rodas5P) on the
    # peak to the integrators' tolerance.
    pytest.importorskip("ahv_analysis.simulation.fast")
    from ahv_analysis.reporting.summary import summarize_run
    from ahv_analysis.simulation.engines import simulate_with

    run = summarize_run(simulate_with(build_closed_loop(paper_scenario()), "compiled-iosys"))
    assert run["all_bounds_held"] and run["mission_completed"]
    assert run["max_abs_delta_e_deg"] <= 20.0 and run["t_max_abs_delta_e_s"] > 0.1
    assert run["start"] == "consistent"


def test_mission_tolerances_follow_the_command():
    # 1 % of the commanded change: 2,000 ft/s and 10,000 ft in Sect. 4
    from ahv_analysis.metrics import mission_tolerances

    assert mission_tolerances(paper_scenario()) == pytest.approx((20.0, 100.0))
    assert mission_tolerances(paper_scenario(V_cmd=6000.0, h_cmd=80000.0)) == \
        pytest.approx((5.0, 50.0))


def test_verdicts_of_a_failed_mission_say_so(default_and_choked):
    _, choked = default_and_choked
    v = claim_verdicts(choked)
    assert v["mission"]["status"] == "missed"
    assert v["final_abs_eV"]["status"] == "not_exercised"
    assert v["fer_saturation_end"]["status"] == "not_reproduced"
    assert v["fer_saturation_end"]["note"] == "saturation never ended"


# -- verdict rules -----------------------------------------------------------------

def _summary(**changes):
    base = {"paper": {"t_precision_V_s": 0.71, "final_abs_eV_ftps_below": 0.15,
                      "fer_saturation_end_s": 113.0, "bounds_held": True,
                      "alpha_band_held": True},
            "completed": True, "t_precision_V_s": 0.71, "final_abs_eV_ftps": 0.05,
            "fer_saturated": True, "fer_saturated_at_end": False,
            "fer_saturation_end_s": 113.0, "max_ratio_eV_betaV": 0.5,
            "alpha_band_margin_deg": 0.3, "mission_completed": True}
    base.update(changes)
    return base


@pytest.mark.parametrize("value, status, deviation", [
    (0.71, "reproduced", 0.0),
    (0.71 * 1.19, "reproduced", 0.19),        # inside the edge of +-20 %
    (0.71 * 0.81, "reproduced", -0.19),
    (0.403, "not_reproduced", (0.403 - 0.71) / 0.71),    # -43 %
    (0.9, "not_reproduced", (0.9 - 0.71) / 0.71),        # +27 %
])
def test_reported_value_is_reproduced_within_twenty_percent(value, status, deviation):
    v = claim_verdicts(_summary(t_precision_V_s=value))["precision_time_V"]
    assert v["kind"] == "reported_value" and v["tolerance"] == VALUE_TOLERANCE
    assert v["status"] == status
    assert v["deviation"] == pytest.approx(deviation, abs=1e-12)
    assert v["met"] is (status == "reproduced")


def test_a_value_slightly_above_the_paper_is_reproduced_not_missed():
    # 113.94 s against 113 s is 0.8 % off: reproduced (an upper-limit reading missed it)
    v = claim_verdicts(_summary(fer_saturation_end_s=113.94))["fer_saturation_end"]
    assert v["status"] == "reproduced"
    assert v["deviation"] == pytest.approx(0.94 / 113.0, rel=1e-12)


def test_claims_the_run_cannot_exercise():
    v = claim_verdicts(_summary(t_precision_V_s=0.0, fer_saturated=False,
                                fer_saturation_end_s=None))
    assert v["precision_time_V"]["status"] == "not_exercised"
    assert v["precision_time_V"]["met"] is None
    assert v["fer_saturation_end"]["status"] == "not_exercised"


@pytest.mark.parametrize("key, changes, status", [
    ("final_abs_eV", {"final_abs_eV_ftps": 0.149}, "met"),
    ("final_abs_eV", {"final_abs_eV_ftps": 0.15}, "missed"),       # strict "below"
    ("normalized_errors", {"max_ratio_eV_betaV": 0.999}, "met"),
    ("normalized_errors", {"max_ratio_eV_betaV": 0.5, "completed": False}, "missed"),
    ("alpha_band", {"alpha_band_margin_deg": -0.01}, "missed"),
    ("mission", {"mission_completed": False}, "missed"),
    ("mission", {}, "met"),
])
def test_bound_claims_are_met_or_missed(key, changes, status):
    v = claim_verdicts(_summary(**changes))[key]
    assert v["kind"] == "bound"
    assert v["status"] == status
