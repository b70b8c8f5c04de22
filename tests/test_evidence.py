"""The Sect. 4 study as evidence: initial errors, Remark 5, per-group uncertainty, the
choking scale, the sensitivity study and the paper-calibrated preset (fast path)."""

import json
import math

import numpy as np
import pytest

from ahv_analysis.cli import main
from ahv_analysis.controllers.closedloop import build_closed_loop
from ahv_analysis.controllers.scenario import (
    ScenarioError, load_scenario, paper_scenario, parameter_sets)
from ahv_analysis.model.plant import plant_output, plant_params
from ahv_analysis.reporting.summary import signal, summarize_run
from ahv_analysis.simulation.calibration import load_preset, preset_path
from ahv_analysis.simulation.fast import simulate_fast
from ahv_analysis.simulation.sensitivity import (
    FACTORS, HEADLINES, headline_numbers, run_sensitivity)

THETA_PHI = ("CTPhi_3", "CTPhi_2", "CTPhi_1", "CTPhi_0")


# ---- initial errors ------------------------------------------------------------------

@pytest.mark.parametrize("changes, match", [
    ({"e_V0": 50.0}, r"e_V0 = 50.0 ft/s: \|e_V\(0\)\| must be below beta_V\(0\)"),
    ({"e_V0": -60.0}, r"e_V0 = -60.0 ft/s"),
    ({"e_V0": math.nan}, r"e_V0 = nan must be a finite number"),
    # e_h0 = 42 ft: gamma_ref(0) = asin(0.02 * 42 / 6000) = 0.00802 deg, so e_alpha(0)
    # = e_gamma(0) (alpha0 = alpha_nom(0)) and v_Q = -8 tan(pi e_alpha / (2 beta_alpha))
    # exceeds beta_Q(0) = 14 deg/s first (eqs. (15), (35), (48)).
    ({"e_h0": 42.0}, r"pitch rate loop: initial error e_Q\(0\) = .* from e_h0 = 42.0 ft"),
    ({"e_h0": -4e5}, r"e_h0 = -400000.0 ft: the FPA governor \(15\) argument"),
    ({"gamma0_deg": 0.5}, r"flight-path angle loop: initial error e_gamma\(0\) = 0.5 deg"),
    ({"theta_phi_hat0_scale": 1.6}, r"theta_phi_hat0_scale = 1.6 must lie in .* = \[0.5, 1.5\]"),
    ({"uncertainty_thrust": 1.0}, r"uncertainty_thrust = 1.0 must be a fraction in \[0, 1\)"),
    ({"uncertainty_drag": -0.1}, r"uncertainty_drag = -0.1 must be a fraction"),
    ({"choke_scale": 0.0}, r"choke_scale = 0.0 must be a finite number > 0"),
])
def test_refused_scenarios(changes, match):
    with pytest.raises(ScenarioError, match=match):
        paper_scenario(**changes)


def test_initial_errors_refused_from_the_command_line(capsys, tmp_path):
    code = main(["reproduce", "--fast", "--set", "e_V0=55", "--out", str(tmp_path / "r")])
    assert code == 2
    assert "e_V0 = 55.0 ft/s: |e_V(0)| must be below beta_V(0)" in capsys.readouterr().err
    assert not (tmp_path / "r").exists()  # refused before anything ran or was written


def test_initial_errors_offset_the_references_not_the_plant(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text("[scenario]\ne_V0 = -20.0\ne_h0 = 10.0\n")
    scenario = load_scenario(path, duration=1.0, n_points=11)
    cl = build_closed_loop(scenario)
    y0 = cl.system.output(0.0, cl.x0, np.zeros(0))
    labels = list(cl.system.output_labels)
    # By construction V_des(0) = V0 - e_V0, V_adj(0) = 0, h_ref(0) = h0 - e_h0
    # (exact), with the plant at its trim V0, h0.
    assert y0[labels.index("V")] == 6000.0 and y0[labels.index("h")] == 80000.0
    assert y0[labels.index("e_V")] == pytest.approx(-20.0, abs=1e-9)
    assert y0[labels.index("h")] - y0[labels.index("h_ref")] == pytest.approx(10.0, abs=1e-9)
    summary = summarize_run(simulate_fast(scenario))
    assert summary["e_V0_ftps"] == -20.0 and summary["e_h0_ft"] == 10.0


def test_precision_time_positive_and_reproducible():
    scenario = paper_scenario(e_V0=-30.0, duration=20.0, n_points=201, start="zero-error")
    first, second = headline_numbers(scenario), headline_numbers(scenario)
    # Read on the 1-ms grid of the first 5 s (the last excursion ends inside it).
    assert first["t_precision_resolution_s"] == 0.001
    assert first["t_precision_V_s"] > 0.0
    assert first["t_precision_V_s"] == second["t_precision_V_s"]
    # Regression value (fast path, Remark-5 defaults): 0.163 s; the 250-s run of the
    # sensitivity study gives the same (its excursion ends long before 20 s).
    assert first["t_precision_V_s"] == pytest.approx(0.163, abs=1e-3)
    # |e_V| at the precision time is below 5 ft/s and was above it one step before.
    resp = simulate_fast(scenario.replace(duration=1.0, n_points=1001)).response
    e_V = np.abs(signal(resp, "e_V"))
    i = int(round(first["t_precision_V_s"] / 0.001))
    assert e_V[i] < 5.0 <= e_V[i - 1]


# ---- per-group uncertainty, Theta_Phi_hat(0), choking scale ------------------------------

def test_thrust_group_drawn_only_when_asked():
    nominal, paper = parameter_sets(paper_scenario())
    _, with_thrust = parameter_sets(paper_scenario(uncertainty_thrust=0.2))
    for key in THETA_PHI:
        assert paper[key] == nominal[key]          # the paper's scenario: thrust exact
        assert abs(with_thrust[key] / nominal[key] - 1.0) <= 0.2
    assert any(with_thrust[k] != nominal[k] for k in THETA_PHI)
    # Seed-stable layout: the aerodynamic draws are the same with or without thrust.
    for key in ("CD_0", "CM_alpha", "CL_alpha"):
        assert with_thrust[key] == paper[key]
    _, lift_only = parameter_sets(paper_scenario(uncertainty=0.0, uncertainty_lift=0.2))
    assert lift_only["CL_alpha"] == paper["CL_alpha"] and lift_only["CD_0"] == nominal["CD_0"]
    assert paper_scenario(nominal=True, uncertainty_thrust=0.2).uncertainty_fractions() == {}


def test_theta_phi_hat0_scale_sets_the_initial_estimate():
    cl = build_closed_loop(paper_scenario(theta_phi_hat0_scale=0.75))
    x0 = dict(zip(cl.system.state_labels, cl.x0))
    for key in THETA_PHI:
        assert x0[f"velocity_ThetaPhi_hat_{key[-1]}"] == pytest.approx(
            0.75 * cl.nominal_set[key], rel=1e-15)


def test_choke_scale_scales_the_limit_on_both_paths():
    # Phi_choke is linear in choke_scale (choking_fer): exact ratio 1.3 at the trim.
    base, scaled = (build_closed_loop(paper_scenario(choke_scale=c, duration=0.1,
                                                     n_points=2, start="zero-error"))
                    for c in (None, 1.3))
    x = base.trim.states
    u = [0.3, 0.0, 0.0, 0.0]
    ref = [plant_output(0.0, x, u, plant_params(cl.plant_set))[
        list(cl.blocks["plant"].output_labels).index("Phi_choke")] for cl in (base, scaled)]
    assert ref[1] / ref[0] == pytest.approx(1.3, rel=1e-13)
    fast = [signal(simulate_fast(cl.scenario).response, "Phi_choke")[0] for cl in (base, scaled)]
    np.testing.assert_allclose(fast, ref, rtol=1e-12)


# ---- the sensitivity study ---------------------------------------------------------------

@pytest.fixture(scope="module")
def quick_study():
    return run_sensitivity(quick=True, factors=["choke_scale", "kappa_V1", "eps", "draw"])


def test_sensitivity_keys(quick_study):
    study = quick_study
    assert {"baseline", "factors", "headlines", "attribution", "quick",
            "wall_time_s"} <= set(study)
    assert set(study["headlines"]) == set(HEADLINES)
    assert set(study["baseline"]["headline"]) >= set(HEADLINES)
    for entry in study["factors"].values():
        assert set(entry) >= {"admissible", "values", "response", "completed",
                              "all_bounds_held"}
        assert set(entry["response"]) == set(HEADLINES)
        assert all(len(v) == len(entry["values"]) for v in entry["response"].values())
    assert set(study["attribution"]) == set(HEADLINES)
    json.dumps(study)  # JSON-ready


def test_larger_choking_scale_never_ends_saturation_later():
    # Physics: a higher choking limit is more thrust while saturated, so the vehicle
    # reaches V_des (and the governor releases V_ref) no later.
    study = run_sensitivity(factors=["choke_scale"])
    entry = study["factors"]["choke_scale"]
    ends = [250.0 if v is None else v for v in entry["response"]["fer_saturation_end_s"]]
    assert entry["values"] == sorted(entry["values"])
    assert all(b <= a for a, b in zip(ends, ends[1:])), ends
    assert ends[0] > ends[-1]


def test_robust_term_sets_the_final_bias(quick_study):
    # Physics of (29)-(30): the robust term's gain grows as kappa_V1 falls and as eps
    # falls, so the steady |e_V| left by the disturbance grows with both.
    for name in ("kappa_V1", "eps"):
        entry = quick_study["factors"][name]
        finals = entry["response"]["final_abs_eV_ftps"]
        order = np.argsort(entry["values"])
        assert all(np.diff(np.asarray(finals)[order]) > 0), (name, finals)


def test_sensitivity_command_writes_json_and_tornados(tmp_path, capsys):
    out = tmp_path / "sens"
    code = main(["sensitivity", "--quick", "--factors", "choke_scale,e_V0", "--out",
                 str(out)])
    assert code == 0
    study = json.loads((out / "sensitivity.json").read_text())
    assert list(study["factors"]) == ["choke_scale", "e_V0"] and study["quick"] is True
    for key in HEADLINES:
        assert (out / f"tornado_{key}.png").stat().st_size > 0
    assert "end of FER saturation" in capsys.readouterr().out
    assert main(["sensitivity", "--factors", "nope", "--out", str(out)]) == 2


def test_every_factor_value_is_an_admissible_scenario():
    base = paper_scenario()
    for factor in FACTORS:
        for value in factor.values:
            base.replace(**factor.changes(value))  # validated on construction


# ---- the paper-calibrated preset ---------------------------------------------------------

@pytest.mark.parametrize("name", ["paper-calibrated", "paper-slow-adaptation"])
def test_preset_regression(name):
    scenario = load_preset(name)
    doc = json.loads(preset_path(name).read_text())
    fit = doc["fit"]
    if name == "paper-calibrated":
        # Remark 5 kept: rho_V1 = kappa_V1 / (2 k_V), rho_V2 = kappa_V2 / (2 k_V).
        assert scenario.rho_V1 == pytest.approx(scenario.kappa_V1 / (2 * scenario.k_V),
                                                rel=1e-12)
        assert scenario.rho_V2 == pytest.approx(scenario.kappa_V2 / (2 * scenario.k_V),
                                                rel=1e-12)
        assert fit["remark_5_kept"] is True
    else:
        # off the rule, as its name says: rho_V1 a thousand times kappa_V1
        assert scenario.rho_V1 == pytest.approx(1000.0 * scenario.kappa_V1, rel=1e-12)
        assert fit["remark_5_kept"] is False
        # and its three reported numbers within 20 % of the paper's (Sect. 4)
        for key, paper in (("t_precision_V_s", 0.71), ("fer_saturation_end_s", 113.0)):
            assert abs(fit["headline"][key] - paper) <= 0.2 * paper, key
        assert fit["headline"]["final_abs_eV_ftps"] < 0.15
    summary = headline_numbers(scenario)
    # The record cannot go stale: every headline number the preset file records
    # (studies/calibrate_paper.py --write, located metrics on the consistent start)
    # is what a fresh run of the preset gives.  Tolerance: 1e-3 relative, the
    # integrator's repeatability across changes of the generated code's rounding (a
    # new common-subexpression order moves the step sequence: 3.5e-5 relative seen on
    # the final |e_V|, a difference of two ~7,000 ft/s states at rtol 1e-6), and one
    # 1-ms step of the grid the time to precision is read on.
    for key, recorded in fit["headline"].items():
        if isinstance(recorded, bool) or recorded is None:
            assert summary[key] == recorded, key
        elif key == "t_precision_V_s":
            assert summary[key] == pytest.approx(recorded, abs=1.5e-3), key
        else:
            assert summary[key] == pytest.approx(recorded, rel=1e-3, abs=1e-9), key
    assert summary["all_bounds_held"] and summary["completed"]
    assert summary["mission_completed"] is True
    # the fit keeps the 30-deg surface limit, and its residuals are its objective's
    assert summary["max_abs_delta_e_deg"] <= 30.0 and summary["max_abs_delta_c_deg"] <= 30.0
    assert fit["residuals"]["penalty"] == 0.0
    assert fit["residuals"]["J"] == pytest.approx(
        sum(fit["residuals"][k] ** 2 for k in ("t_precision", "final_eV", "saturation_end")),
        rel=1e-12)
    assert isinstance(fit["converged"], bool) and "optimizer_status" in fit


def test_reproduce_preset_and_scenario_are_exclusive(tmp_path, capsys):
    code = main(["reproduce", "--preset", "paper-calibrated", "--scenario", "x.toml",
                 "--out", str(tmp_path)])
    assert code == 2 and "give one" in capsys.readouterr().err
    code = main(["reproduce", "--preset", "nope", "--out", str(tmp_path)])
    assert code == 2 and "preset 'nope' is not one of paper-calibrated" in \
        capsys.readouterr().err


def test_montecarlo_rows_record_the_thrust_draw():
    from ahv_analysis.simulation.montecarlo import run_chunk

    scenario = paper_scenario(uncertainty_thrust=0.2, duration=1.0, n_points=11)
    (row,) = run_chunk(scenario.to_dict(), [0], [7], "fast")
    assert row["status"] == "completed"
    _, drawn = parameter_sets(scenario.replace(seed=7))
    for key in THETA_PHI:
        # The row's relative deviation is the draw's (same seed, same layout), nonzero.
        assert row[f"d_{key}"] == drawn.perturbation[key] != 0.0


def test_without_the_robust_term_the_time_to_precision_is_not_capped():
    # The README's mechanism of the Remark-5 limit: with the robust term of (29)
    # switched off (kappa_V1 = 1e6, rho_V1 = 1e5 keep Theta_hat at 0) saturation and
    # the governor do not cap the time to precision: it grows with |e_V0| past the
    # calibrated preset's 0.391 s.  Regression values (fast path, consistent start,
    # 2026-12-24): 0.534 s and 0.666 s at e_V0 = -40 and -45 ft/s, final |e_V| 0.86.
    times = [headline_numbers(paper_scenario(kappa_V1=1e6, rho_V1=1e5, e_V0=e))
             for e in (-40.0, -45.0)]
    assert times[0]["t_precision_V_s"] == pytest.approx(0.534, abs=2e-3)
    assert times[1]["t_precision_V_s"] == pytest.approx(0.666, abs=2e-3)
    assert all(t["all_bounds_held"] and t["fer_saturated"] for t in times)
    assert times[1]["final_abs_eV_ftps"] == pytest.approx(0.86, abs=0.01)
