"""The closed loop: wiring, short runs against the prescribed bounds, block swap, refusals."""

import math
import warnings

import control as ct
import numpy as np
import pytest

from ahv_analysis.controllers import blocks, laws
from ahv_analysis.controllers.closedloop import BOUND_THRESHOLD, build_closed_loop
from ahv_analysis.simulation.reference import simulate
from ahv_analysis.simulation.run import run_scenario
from ahv_analysis.reporting.summary import signal, summarize_run
from ahv_analysis.controllers.scenario import (
    ScenarioError, controller_params, load_scenario, paper_scenario)
from ahv_analysis.model.parameters import load_parameters


@pytest.fixture(scope="module")
def nominal_run():
    # 25 s: long enough for the FER to saturate (Phi_choke ~ 0.69 at Mach 6.1).
    return run_scenario(paper_scenario(nominal=True, duration=25.0, n_points=251))


@pytest.fixture(scope="module")
def perturbed_run():
    return run_scenario(paper_scenario(duration=10.0, n_points=101, seed=7))


def test_wiring_has_no_unconnected_signal():
    # Every block input is fed by an output of the same name; interconnect warns
    # otherwise, so a warning here is a wiring error.
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        cl = build_closed_loop(paper_scenario(nominal=True, duration=1.0))
    names = {b.name for b in cl.blocks.values()}
    assert names == {"plant", "vfilter", "hfilter", "fpa_governor", "vgovernor",
                     "velocity", "altitude", "disturbance"}
    assert cl.system.ninputs == 0 and cl.system.nstates == 19
    # Parameter names are unique across blocks (python-control merges them).
    seen = {}
    for block in cl.blocks.values():
        for key in block.params:
            assert key not in seen, f"parameter {key} in {block.name} and {seen.get(key)}"
            seen[key] = block.name


def test_initial_state_is_the_trim(nominal_run):
    cl = nominal_run.closed_loop
    x0 = dict(zip(cl.system.state_labels, cl.x0))
    # the trim's alpha plus the consistent start's move (controllers/start.py)
    assert x0["plant_alpha"] == pytest.approx(
        math.radians(3.5 + cl.start.offsets["alpha_deg"]), rel=1e-14)
    assert x0["plant_eta1"] == pytest.approx(cl.trim.eta1, rel=1e-14)
    assert x0["velocity_ThetaPhi_hat_0"] == pytest.approx(0.187603, rel=1e-12)


def test_nominal_run_holds_every_bound(nominal_run):
    s = summarize_run(nominal_run)
    assert nominal_run.completed and nominal_run.diagnostic is None
    for key in ("max_ratio_eV_betaV", "max_ratio_egamma_betagamma",
                "max_ratio_ealpha_betaalpha", "max_ratio_eQ_betaQ"):
        assert 0.0 < s[key] < 1.0, key
    assert s["alpha_band_margin_deg"] > 0.0
    resp = nominal_run.response
    alpha = signal(resp, "alpha")
    assert np.all(alpha > signal(resp, "alpha_lo")) and np.all(alpha < signal(resp, "alpha_hi"))
    assert np.all(np.isfinite(resp.outputs))


def test_perturbed_run_holds_every_bound(perturbed_run):
    s = summarize_run(perturbed_run)
    assert perturbed_run.closed_loop.plant_set.nominal is not None
    assert s["all_bounds_held"], s


def test_governor_lowers_reference_under_saturation(nominal_run):
    # eq. (14): while Sat(Phi_com) < Phi_com, V_adj_dot < 0 drives V_ref below V_des.
    resp = nominal_run.response
    phi_com, phi_choke = signal(resp, "Phi_com"), signal(resp, "Phi_choke")
    saturated = phi_com > phi_choke + 1e-6
    assert saturated[-50:].all(), "the FER should be saturated by t = 20 s"
    v_adj = signal(resp, "V_adj")
    assert v_adj[-1] < -1.0
    np.testing.assert_allclose(signal(resp, "V_ref"), signal(resp, "V_des") + v_adj,
                               rtol=1e-12)
    assert signal(resp, "Phi")[-1] == pytest.approx(phi_choke[-1], rel=1e-12)


def test_every_signal_named(nominal_run):
    frame = nominal_run.response.to_pandas()
    for name in ("time", "V", "Phi_com", "Phi", "delta_c", "delta_e", "e_V_nor",
                 "e_gamma_nor", "e_alpha_nor", "e_Q_nor", "alpha_lo", "alpha_hi",
                 "gamma_ref", "V_ref", "V_des", "h_ref", "thrust_dist"):
        assert name in frame.columns, name


def test_block_swap_by_name():
    # A user's altitude law: the paper's law with a doubled k_Q, built from the same
    # formulation under the block name "altitude".
    scenario = paper_scenario(nominal=True, duration=2.0, n_points=21)
    params = controller_params(scenario, load_parameters())["altitude"]
    params["alt_k_Q"] = 50.0

    def my_law(t, x, u, p):
        r = laws.altitude_law(t, *u, p)
        return np.array([r[k] for k in blocks.ALTITUDE_OUTPUTS])

    mine = ct.nlsys(None, my_law, inputs=["gamma", "gamma_ref", "alpha", "Q"],
                    outputs=list(blocks.ALTITUDE_OUTPUTS), name="altitude", params=params)
    swapped = run_scenario(scenario, replace={"altitude": mine})
    default = run_scenario(scenario)
    assert swapped.completed and default.completed
    assert swapped.closed_loop.blocks["altitude"] is mine
    # Doubling k_Q halves the pitch-rate error needed for the same elevator command.
    ratio = (np.max(np.abs(signal(swapped.response, "e_Q_nor")))
             / np.max(np.abs(signal(default.response, "e_Q_nor"))))
    assert 0.3 < ratio < 0.8
    with pytest.raises(ValueError, match="unknown block 'autopilot'"):
        build_closed_loop(scenario, replace={"autopilot": mine})


@pytest.mark.parametrize("changes, match", [
    ({"alpha0_deg": 4.5}, r"angle of attack loop: initial error e_alpha\(0\) = 1 deg"),
    ({"gamma0_deg": 1.0}, r"flight-path angle loop: initial error e_gamma\(0\) = 1 deg"),
])
def test_initial_error_outside_bound_refused(changes, match):
    # The scenario refuses it on construction, before any trim or integration.
    with pytest.raises(ScenarioError, match=match):
        paper_scenario(nominal=True, duration=1.0, **changes)


def test_initial_error_refused_by_simulate_for_a_changed_initial_state():
    # A closed loop whose filter state is set 60 ft/s off after construction: only
    # simulate's own check at t = 0 sees it (|e_V(0)| = 60 >= beta_V(0) = 50 ft/s).
    scenario = paper_scenario(nominal=True, duration=1.0)
    cl = build_closed_loop(scenario)
    cl.x0[list(cl.system.state_labels).index("vfilter_V_des")] = scenario.V0 + 60.0
    with pytest.raises(ScenarioError, match=r"velocity loop: initial error \|e_V\(0\)\|"):
        simulate(cl)


@pytest.mark.parametrize("changes, match", [
    ({"k_Q": -1.0}, "k_Q = -1.0 must be a finite number > 0"),
    ({"k_gamma": 0.0}, "k_gamma = 0.0 must be a finite number > 0"),
    ({"beta_V_winf": 60.0}, r"beta_V: need 0 < winf < w0"),
    ({"beta_gamma_w0_deg": 0.1}, r"beta_gamma: need 0 < winf < w0"),
    ({"alpha_min_deg": 3.0}, "AoA band inconsistent at t = 0.00 s"),
    ({"alpha_max_deg": 3.0}, "AoA band inconsistent"),
    ({"uncertainty": 1.5}, r"uncertainty = 1.5 must be a fraction in \[0, 1\)"),
    ({"method": "Euler"}, "method = 'Euler'"),
    ({"projection_halfwidth": 0.95}, None),
])
def test_inconsistent_scenarios_refused(changes, match):
    if match is None:
        # A box too wide for positivity of Theta_Phi_hat^T Psi_Phi is refused when
        # the controller is built.
        with pytest.raises(ScenarioError, match="projection box of Theta_Phi_hat"):
            controller_params(paper_scenario(**changes), load_parameters())
        return
    with pytest.raises(ScenarioError, match=match):
        paper_scenario(**changes)


def test_unknown_scenario_field_refused(tmp_path):
    with pytest.raises(ScenarioError, match="unknown scenario field"):
        paper_scenario(k_X=1.0)
    bad = tmp_path / "s.toml"
    bad.write_text("k_Q = 'fast'\n")
    with pytest.raises(ScenarioError, match="k_Q = 'fast' must be a finite number"):
        load_scenario(bad)
    good = tmp_path / "g.toml"
    good.write_text("[scenario]\nk_Q = 30.0\nduration = 5.0\n")
    assert load_scenario(good).k_Q == 30.0


def test_bound_reached_stops_with_diagnostic_and_keeps_results():
    # Surfaces limited to 5 deg cannot hold the 12 deg trim elevator: the pitch-rate
    # error must reach its bound; the run stops there and keeps its samples.
    # (the zero-error start: no consistent start exists below the trim elevator)
    r = run_scenario(paper_scenario(nominal=True, duration=5.0, n_points=51,
                                    limit_surfaces=True, surface_limit_deg=5.0,
                                    start="zero-error"))
    assert not r.completed
    d = r.diagnostic
    assert d["loop"] == "pitch rate" and d["signal"] == "e_Q_nor"
    assert abs(d["value"] / d["bound"]) == pytest.approx(BOUND_THRESHOLD, abs=1e-4)
    assert "run stopped" in d["message"]
    resp = r.response
    assert resp.time[-1] == pytest.approx(d["time"]) and resp.time[-1] > 0.0
    assert np.all(np.isfinite(resp.outputs))
    assert summarize_run(r)["all_bounds_held"] is False


def test_loop_without_normalized_errors_runs_unmonitored():
    # Open-loop surfaces and FER held at the trim (blocks with no *_nor outputs): no
    # bound monitor, and the run still completes.
    scenario = paper_scenario(nominal=True, duration=1.0, n_points=11,
                              disturbance_amplitude=0.0)
    trim = build_closed_loop(scenario).trim
    hold_surfaces = ct.nlsys(None, lambda t, x, u, p: np.array([trim.delta_c, trim.delta_e]),
                             inputs=["gamma", "gamma_ref", "alpha", "Q"],
                             outputs=["delta_c", "delta_e"], name="altitude")
    hold_fer = ct.nlsys(None, lambda t, x, u, p: np.array([trim.Phi, 1.0]),
                        inputs=list(blocks.VELOCITY_INPUTS),
                        outputs=["Phi_com", "thetaphi_psi"], name="velocity")
    r = run_scenario(scenario, replace={"altitude": hold_surfaces, "velocity": hold_fer})
    assert r.completed and r.diagnostic is None
    # Without the thrust disturbance the state stays at the trim for 1 s (the unstable
    # short period, +1.6 1/s, starts from a trim residual below 1e-8).
    assert abs(signal(r.response, "alpha")[-1] - trim.alpha) < 1e-4


def test_solver_failure_keeps_samples_before_it():
    # A disturbance source that turns non-finite at t = 0.5 s makes the integration
    # fail (python-control's signal iteration never settles on a NaN); the samples and
    # solver steps before the failure stay, with a diagnostic naming the failure.
    scenario = paper_scenario(nominal=True, duration=2.0, n_points=21)
    broken = ct.nlsys(None, lambda t, x, u, p: np.array([0.0 if t < 0.5 else np.nan]),
                      inputs=[], outputs=["thrust_dist"], name="disturbance")
    with np.errstate(invalid="ignore"):
        r = run_scenario(scenario, replace={"disturbance": broken})
    assert not r.completed
    assert "integration failed" in r.diagnostic["message"]
    t = r.response.time
    assert 0.4 < t[-1] < 0.5 and np.all(np.diff(t) > 0)
    assert t[0] == 0.0 and t.size > 10   # the solver's accepted steps up to the failure
    assert np.all(np.isfinite(r.response.outputs))
