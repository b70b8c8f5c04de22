"""Baselines hold their own design guarantees; swapping them needs no scenario change."""

import math
import warnings

import numpy as np
import pytest

from ahv_analysis.baselines.backstepping import backstepping_blocks, backstepping_forms
from ahv_analysis.baselines.log_ppc import (DOMAIN_LIMIT, log_error, log_error_gain,
                                            log_ppc_blocks, log_ppc_forms)
from ahv_analysis.baselines.lqr import (LQRWeights, design_lqr, linear_closed_loop,
                                        lqr_blocks, lqr_forms)
from ahv_analysis.comparison.controllers import CONTROLLERS, get_controller, paper_forms
from ahv_analysis.controllers.closedloop import build_closed_loop
from ahv_analysis.simulation.run import run_scenario
from ahv_analysis.ops import NUMERIC
from ahv_analysis.controllers.scenario import paper_scenario


@pytest.fixture(scope="module")
def scenario():
    return paper_scenario(nominal=True, duration=2.0, n_points=21)


@pytest.fixture(scope="module")
def design(scenario):
    return design_lqr(scenario)


# --- logarithmic PPC --------------------------------------------------------------

def test_log_error_inverts_tanh_and_its_gain_is_its_derivative():
    # e_log = artanh(e_nor) (analytic), so e_log(tanh(s)) = s; the gain is
    # d e_log / d e = 1 / (beta (1 - e_nor^2)), checked by a central difference
    # (step 1e-6: truncation error ~1e-12, hence rtol 1e-7).
    rng = np.random.default_rng(6)
    beta = 2.5
    for s in rng.uniform(-3.0, 3.0, 20):
        assert log_error(math.tanh(s)) == pytest.approx(s, rel=1e-9, abs=1e-12)
        e = beta * math.tanh(s / 4.0)
        h = 1e-6
        numeric = (log_error((e + h) / beta) - log_error((e - h) / beta)) / (2 * h)
        assert log_error_gain(e / beta, beta) == pytest.approx(numeric, rel=1e-7)


def test_log_error_outside_its_domain_is_held_at_the_limit_numerically():
    # Only unresolved interconnection passes reach it (module docstring of log_ppc).
    assert log_error(3.0) == pytest.approx(math.atanh(DOMAIN_LIMIT), rel=1e-12)
    assert log_error(-3.0) == pytest.approx(-math.atanh(DOMAIN_LIMIT), rel=1e-12)


def test_log_ppc_matches_the_tangent_law_to_first_order(scenario):
    # With match_small_signal, k_log = k_tan * pi/2 and e_log ~ e_nor, e_tan ~ (pi/2)
    # e_nor: the two altitude laws agree to O(e_nor^2) relative (e_nor = 1e-5 here).
    log_alt = log_ppc_forms(scenario)["altitude"]
    tan_alt = paper_forms(scenario)["altitude"]
    t = 2.0
    a_nom = scenario.alpha_nom(t)
    u = (1e-5 * scenario.beta_gamma.value(t), 0.0, a_nom, 0.0)
    _, log_out = log_alt.evaluate(t, (), u, log_alt.params, NUMERIC)
    _, tan_out = tan_alt.evaluate(t, (), u, tan_alt.params, NUMERIC)
    assert log_out["delta_c"] == pytest.approx(tan_out["delta_c"], rel=1e-6)
    assert log_out["delta_e"] == pytest.approx(tan_out["delta_e"], rel=1e-6)


def test_log_ppc_keeps_its_bounds_on_a_short_nominal_run(scenario):
    # Design guarantee of prescribed-performance control: |e| < beta in every loop.
    result = run_scenario(scenario, replace=log_ppc_blocks(scenario))
    assert result.completed, result.diagnostic
    y = result.response.outputs
    labels = list(result.response.output_labels)
    for name in ("e_V_nor", "e_gamma_nor", "e_alpha_nor", "e_Q_nor"):
        assert np.max(np.abs(y[labels.index(name)])) < 1.0, name


# --- LQR -------------------------------------------------------------------------

def test_lqr_design_models_are_stabilized(design):
    # ct.lqr closed-loop eigenvalues of each design model are in the open LHP, and
    # A - BK reproduces them (independent computation).
    for model, K, poles in ((design.velocity_model, design.K_velocity,
                             design.velocity_poles),
                            (design.altitude_model, design.K_altitude,
                             design.altitude_poles)):
        assert np.all(poles.real < 0.0)
        eig = np.linalg.eigvals(model.A - model.B @ K)
        np.testing.assert_allclose(np.sort_complex(eig), np.sort_complex(poles),
                                   rtol=1e-8)


def test_lqr_designs_elsewhere_in_the_envelope(scenario):
    # Design at the commanded end point (V, h) = (8000 ft/s, 90,000 ft): the trim is
    # there and both design models are stabilized (ct.lqr).
    end = design_lqr(scenario, V=8000.0, h=90000.0)
    assert end.trim.V == 8000.0 and end.trim.h == 90000.0
    assert np.all(end.velocity_poles.real < 0.0) and np.all(end.altitude_poles.real < 0.0)


def test_lqr_closed_loop_is_stable_at_its_design_point(scenario, design):
    # The design guarantee, checked on the assembled nonlinear loop (plant with
    # elastic modes, governors, filters) linearised at the initial trim.
    cl = build_closed_loop(scenario, replace=lqr_blocks(design, scenario))
    lin = linear_closed_loop(cl)
    assert lin.stable, lin.poles
    assert lin.A.shape == (cl.system.nstates, cl.system.nstates)


def test_lqr_gives_the_trim_at_the_trim(scenario, design):
    # Zero error and zero integral: the law's output is the trim input (by its form).
    forms = lqr_forms(design, scenario)
    tr = design.trim
    u_v = (tr.V, tr.V, 0.0, 0.0, tr.gamma, tr.alpha, tr.delta_c, tr.delta_e,
           tr.signals["qbar"], tr.Phi)
    _, out_v = forms["velocity"].evaluate(1.0, (0.0,), u_v, forms["velocity"].params,
                                          NUMERIC)
    _, out_a = forms["altitude"].evaluate(1.0, (0.0,), (tr.gamma, tr.gamma, tr.alpha, 0.0),
                                          forms["altitude"].params, NUMERIC)
    assert out_v["Phi_com"] == pytest.approx(tr.Phi, rel=1e-12)
    assert out_a["delta_c"] == pytest.approx(tr.delta_c, rel=1e-12)
    assert out_a["delta_e"] == pytest.approx(tr.delta_e, rel=1e-12)


def test_lqr_anti_windup_back_calculates_the_integral(scenario, design):
    # z_V_dot = e_V + (Phi_com - Phi) / (k_z T_aw) (module docstring of lqr); without
    # anti-windup z_V_dot = e_V.
    tr = design.trim
    u = (tr.V + 2.0, tr.V, 0.0, 0.0, tr.gamma, tr.alpha, tr.delta_c, tr.delta_e,
         tr.signals["qbar"], 0.5)
    k_z = float(design.K_velocity[0, 1])
    for t_aw, form in ((None, lqr_forms(design, scenario)["velocity"]),
                       (2.0, lqr_forms(design, scenario, anti_windup_s=2.0)["velocity"])):
        (rate,), out = form.evaluate(1.0, (0.3,), u, form.params, NUMERIC)
        expected = 2.0 if t_aw is None else 2.0 + (out["Phi_com"] - 0.5) / (k_z * t_aw)
        assert rate == pytest.approx(expected, rel=1e-12)
    with pytest.raises(ValueError, match="anti_windup_s = 0 must be"):
        lqr_forms(design, scenario, anti_windup_s=0)


def test_lqr_weights_are_validated():
    with pytest.raises(ValueError, match="e_V = -1.0 must be"):
        LQRWeights(e_V=-1.0)
    with pytest.raises(TypeError, match="weights must be an LQRWeights"):
        design_lqr(paper_scenario(), weights={"e_V": 1.0})


# --- swapping --------------------------------------------------------------------

def test_swapping_controllers_needs_no_change_to_the_scenario(scenario):
    # One scenario object for every controller; the swap leaves it equal to a fresh
    # one, every block input is connected (no interconnect warning) and the signals
    # the comparison measures are there.
    reference = paper_scenario(nominal=True, duration=2.0, n_points=21)
    needed = {"V", "V_ref", "V_des", "h", "h_ref", "gamma", "gamma_ref", "alpha", "Phi",
              "Phi_com", "Phi_choke", "delta_c", "delta_e"}
    for name, spec in CONTROLLERS.items():
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            cl = build_closed_loop(scenario, replace=spec.blocks(scenario))
        assert scenario == reference
        assert needed <= set(cl.system.output_labels), name
        assert cl.system.ninputs == 0


def test_unknown_controller_is_refused():
    with pytest.raises(ValueError, match="controller 'pid' is unknown"):
        get_controller("pid")


# --- adaptive back-stepping ---------------------------------------------------------

def test_backstepping_has_one_update_law_per_uncertain_coefficient(scenario):
    # Independent count: the thrust/drag coefficients of Psi_V (22) and Psi_Phi (24)
    # and the lift/moment coefficients of eqs. (7), (9) in the parameter set.
    from ahv_analysis.model.parameters import load_parameters

    pset = load_parameters(scenario.params).to_params()
    velocity = [k for k in pset if k.startswith(("CT_", "CTPhi_"))] + [
        k for k in pset if k.startswith("CD_") and not k.endswith(("_tv_amp", "_tv_freq",
                                                                   "_tv_phase"))]
    altitude = [k for k in pset if k.startswith(("CL_", "CM_"))
                and not k.endswith(("_tv_amp", "_tv_freq", "_tv_phase"))]
    forms = backstepping_forms(scenario)
    assert len(forms["velocity"].estimates) == len(velocity) == 15
    assert len(forms["altitude"].estimates) == len(altitude) == 9
    # The altitude block's other states are its three filters (gamma_ref, Q_c, T).
    assert len(forms["altitude"].states) == 9 + 3


def test_backstepping_closed_loop_is_stable_at_the_initial_trim(scenario):
    # Certainty equivalence at the nominal model: the assembled loop linearised at the
    # trim is asymptotically stable (its estimates start at the nominal values).
    cl = build_closed_loop(scenario, replace=backstepping_blocks(scenario))
    assert linear_closed_loop(cl).stable
