"""The certificate's hypothesis checked on a flight's trajectory, and on a study's runs.

One 12 s flight of the paper's scenario on the fast path (the compiled structure the
suite already uses) from the zero-error start, whose boxes the default envelope states:
the check locates every box's extremes between the solver steps and the first exit.
Expected values: the located ranges contain the sampled ones (the samples are points of
the same trajectory); the FER saturates by choking during the climb (``Phi_com`` above
``Phi``), and the located first time of saturation is bracketed by the trajectory
itself (inside at ``t - 1 ms``, saturated at ``t + 1 ms``).  The study summary is
checked on rows written as a worker writes them.
"""

import json

import numpy as np
import pytest

from ahv_analysis.certify.hypothesis import default_envelope
from ahv_analysis.certify.hypothesis_trace import FER_TOLERANCE, StudyCheck, trace


@pytest.fixture(scope="module")
def flight():
    from ahv_analysis.controllers.scenario import paper_scenario
    from ahv_analysis.simulation.run import fly

    return fly(paper_scenario(duration=12.0, n_points=121, start="zero-error"), engine="fast")


@pytest.fixture(scope="module")
def traced(flight):
    return trace(default_envelope(), flight)


def test_located_ranges_contain_the_samples(flight, traced):
    resp = flight.response
    labels = list(resp.output_labels)
    for name in ("V", "alpha", "Q", "eta1_dot", "delta_e", "delta_c", "e_gamma_nor"):
        samples = np.asarray(resp.outputs[labels.index(name)], dtype=float)
        lo, hi = traced["items"][name]["observed"]
        assert lo <= samples.min() + 1e-12 and samples.max() <= hi + 1e-12, name
    # eta_ddot and gamma_ref_dot are located too (recomputed / differenced on the run)
    for name in ("eta1_ddot", "eta2_ddot", "gamma_ref_dot"):
        assert traced["items"][name]["observed"] is not None


def test_a_choked_flight_says_when_and_is_judged_by_its_boxes(flight, traced):
    """A saturated FER is reported (``choked``), not a condition: (33) holds through it.

    Source: the governor (14) cancels ``V_adj`` from ``e_V_dot``
    (``test_the_governor_keeps_the_velocity_error_dynamics``); what the saturation moves
    is ``V_adj``, whose box the envelope states and the check holds like any other.
    """
    from ahv_analysis.metrics import RunView

    item = traced["items"]["fer_not_saturated"]
    assert item["respected"] is False and item["informational"] is True
    assert "fer_not_saturated" not in traced["broken"]
    assert traced["choked"] == {"saturated": True, "first_s": item["first_exit_s"]}
    # V_adj is a box of the hypothesis (a condition), not an informational item
    assert "informational" not in traced["items"]["V_adj"]
    assert traced["items"]["V_adj"]["observed"][0] < -1.0     # the governor moved it
    lo, hi = traced["items"]["V_adj"]["observed"]
    assert traced["items"]["V_adj"]["respected"] is (default_envelope().box("V_adj")[0]
                                                      <= lo and hi
                                                      <= default_envelope().box("V_adj")[1])
    # from the zero-error start the law commands Phi_com(0) = 0 below the FER's lower
    # limit 0.01 (saturated at t = 0); the climb then chokes (Phi_com above Phi)
    assert item["first_exit_s"] == 0.0
    assert item["observed"][0] == pytest.approx(-0.01, abs=1e-12)
    assert item["observed"][1] > 0.1
    view = RunView(flight)
    labels = list(flight.trajectory.output_labels)

    def excess(t, y):
        return y("Phi_com") - y("Phi")
    t = view.first_reach(excess, FER_TOLERANCE)
    out = flight.trajectory.outputs(np.array([t - 1e-3, t + 1e-3]))
    gap = out[labels.index("Phi_com")] - out[labels.index("Phi")]
    assert gap[0] <= FER_TOLERANCE < gap[1]
    assert 5.0 < t < 12.0                           # choked during the climb
    # the earliest exit is first_exit, and the list is ordered by exit time
    times = [traced["items"][n]["first_exit_s"] for n in traced["broken"]]
    assert times == sorted(times)
    assert traced["first_exit"]["box"] == traced["broken"][0]
    assert traced["first_exit"]["time_s"] == times[0]
    # the zero-error start meets the stated zero initial errors
    assert traced["items"]["initial_e_gamma_nor"]["respected"] is True


def test_study_columns_repeat_the_trace(flight, traced):
    row = StudyCheck.of(default_envelope())(flight)
    assert row["hypothesis_held"] is False
    assert row["hypothesis_first_exit_box"] == traced["first_exit"]["box"]
    assert row["hypothesis_first_exit_s"] == traced["first_exit"]["time_s"]
    assert row["hypothesis_broken"].split(",") == traced["broken"]
    assert json.loads(row["hypothesis_observed"])["V"] == traced["items"]["V"]["observed"]


def test_study_reports_the_fraction_held(tmp_path):
    """Two checked runs of three, one held: fraction 1/2 over the runs checked."""
    import pyarrow as pa

    from ahv_analysis.certify import certify, compare_with_run
    from ahv_analysis.simulation.montecarlo import result_columns, write_chunk

    (tmp_path / "study.json").write_text(json.dumps({"scenario": {"params":
                                                                   "an2020-substitute"}}))
    (tmp_path / "chunks").mkdir()
    schema = result_columns("an2020-substitute")
    base = {n: 0.0 for n in schema.names if n.startswith(("d_", "tv_"))}
    base.update(status="completed", max_ratio_eV_betaV=0.1, max_ratio_egamma_betagamma=0.1,
                max_ratio_ealpha_betaalpha=1e-4, max_ratio_eQ_betaQ=0.01)
    observed = json.dumps({"V": [6000.0, 8000.0], "eta1_dot": [-0.25, 0.1]})
    rows = [dict(base, run=0, hypothesis_envelope="paper-default", hypothesis_held=True,
                 hypothesis_observed=json.dumps({"V": [5990.0, 7990.0]})),
            dict(base, run=1, hypothesis_envelope="paper-default", hypothesis_held=False,
                 hypothesis_broken="eta1_dot,fer_not_saturated",
                 hypothesis_first_exit_s=0.05, hypothesis_first_exit_box="eta1_dot",
                 hypothesis_first_exit_value=-0.25, hypothesis_first_exit_limit=-0.2,
                 hypothesis_observed=observed),
            dict(base, run=2),                           # a run without the check
            # written when fer_not_saturated was a condition: only that one "broken"
            dict(base, run=3, hypothesis_envelope="paper-default", hypothesis_held=False,
                 hypothesis_broken="fer_not_saturated",
                 hypothesis_observed=json.dumps({"V": [5995.0, 7995.0]})),
            # written now: held, its FER saturated from 8.8 s (informational)
            dict(base, run=4, hypothesis_envelope="paper-default", hypothesis_held=True,
                 hypothesis_choked_at_s=8.8,
                 hypothesis_observed=json.dumps({"V": [5995.0, 7995.0]}))]
    write_chunk(tmp_path / "chunks", pa.Table.from_pylist(rows, schema=schema))
    cert = certify(default_envelope(), tolerance=0.05, max_boxes=200)
    cmp = compare_with_run(cert, tmp_path)
    # held: runs 0, 3 (only an informational name), 4; not: run 1 (eta1_dot)
    assert cmp["fraction_hypothesis_held"] == 0.75
    assert cmp["fraction_boxes_held"] == 0.75
    assert cmp["fraction_choked"] == 0.75                # runs 1, 3 (recorded) and 4
    assert cmp["runs_checked"] == 4
    assert cmp["fraction_held_by_condition"] == {"eta1_dot": 0.75}
    assert cmp["first_exit"] == {"run": 1, "time_s": 0.05, "box": "eta1_dot",
                                 "value": -0.25, "limit": -0.2}
    assert cmp["hypothesis_matches_certificate"] is True
    assert cmp["hypothesis_items"]["V"]["observed"] == [5990.0, 8000.0]
    assert cmp["assumptions_respected"] is False
    assert "eta1_dot" in cmp["broken"]


def test_montecarlo_checks_the_hypothesis_only_when_given_an_envelope(tmp_path):
    """``montecarlo --envelope paper`` fills the hypothesis columns; without it they are null.

    Expected: the 1-s run from the zero-error start (at which the law commands
    ``Phi_com(0) = 0``, below the FER's lower limit 0.01) is saturated from t = 0
    (``hypothesis_choked_at_s`` = 0, informational) and leaves the default envelope
    through the boxes the check finds on the trajectory itself (``trace`` of the same
    run, flown again in the test: the two formulations must agree).
    """
    from ahv_analysis.cli import main
    from ahv_analysis.simulation.montecarlo import read_results

    base = ["montecarlo", "--runs", "1", "--duration", "1", "--workers", "1",
            "--engine", "fast", "--no-progress", "--no-rerun", "--set", "start=zero-error"]
    assert main(base + ["--out", str(tmp_path / "off")]) == 0
    assert main(base + ["--envelope", "paper", "--out", str(tmp_path / "on")]) == 0
    off = read_results(tmp_path / "off")
    on = read_results(tmp_path / "on")
    assert off["hypothesis_held"].isna().all()
    assert on["hypothesis_envelope"].tolist() == ["paper-default"]
    assert on["hypothesis_choked_at_s"].tolist() == [0.0]
    assert off["hypothesis_choked_at_s"].isna().all()
    from ahv_analysis.controllers.scenario import paper_scenario
    from ahv_analysis.simulation.run import fly

    # the same draw flown again: the study's scenario with the run's seed
    study = json.loads((tmp_path / "on" / "study.json").read_text())["scenario"]
    scenario = paper_scenario(**{k: study[k] for k in ("duration", "start", "uncertainty")},
                              seed=int(on["seed"].iloc[0]))
    again = trace(default_envelope(), fly(scenario, engine="fast"))
    assert on["hypothesis_held"].tolist() == [again["respected"]]
    assert on["hypothesis_first_exit_box"].tolist() == [again["first_exit"]["box"]]
    assert on["hypothesis_first_exit_s"].tolist() == pytest.approx(
        [again["first_exit"]["time_s"]], abs=1e-9)


def test_the_governor_keeps_the_velocity_error_dynamics():
    """Why a saturated FER is not a condition of the hypothesis: proved on the formulation.

    The plant's ``V_dot`` (``plant_equations``), the FER law (29) and the governor (14)
    (``velocity_law``, ``velocity_governor_rate``), all on sympy symbols: with
    ``V_ref = V_des + V_adj`` and ``e_V = V - V_ref``,
    ``e_V_dot = V_dot - V_des_dot - V_adj_dot``.  Expected (analytic): ``V_adj`` cancels
    (``d e_V_dot / d V_adj = 0`` at fixed ``e_V``), and the applied FER ``Phi`` enters
    only through ``(Theta_Phi - Theta_Phi_hat)^T Psi_Phi Phi`` -- the term the update
    law (31), fed the applied ``Phi``, cancels in (33)'s Lyapunov function -- so with
    the estimate at the true ``Theta_Phi``, ``d e_V_dot / d Phi = 0``: whatever
    ``Sat(Phi_com)`` does, the error obeys the unsaturated loop's equation.
    """
    import sympy as sp

    from ahv_analysis.controllers.laws import velocity_governor_rate, velocity_law
    from ahv_analysis.controllers.scenario import controller_params, paper_scenario
    from ahv_analysis.model.dynamics import INPUTS, STATES, flight_condition, plant_equations
    from ahv_analysis.model.parameters import load_parameters
    from ahv_analysis.model.propulsion import CONSTANT, fer_saturation
    from ahv_analysis.ops import SYMBOLIC
    from ahv_analysis.symbolic.expressions import THETA_PHI_NAMES

    s = paper_scenario()
    nominal = load_parameters(s.params)
    c = nominal.to_params()
    t = sp.Symbol("t", real=True)
    x = [sp.Symbol(n, real=True) for n in STATES]
    phi, dc, de = (sp.Symbol(n, real=True) for n in ("Phi", "delta_c", "delta_e"))
    choke = sp.Symbol("Phi_choke", positive=True)
    # the plant's first input is Phi_com, which it saturates; it is fed the applied Phi
    assert INPUTS[:3] == ("Phi_com", "delta_c", "delta_e")
    cond = flight_condition(t, x, dict(c, choke_const=choke), SYMBOLIC, choking=CONSTANT)
    xdot, _ = plant_equations(t, x, (phi, dc, de, 0.0), c, SYMBOLIC, condition=cond)
    # the plant is fed the applied FER: Sat(Phi) of an applied Phi is Phi
    v_dot = sp.sympify(xdot[0]).xreplace(
        {fer_saturation(phi, c["Phi_cool"], choke, SYMBOLIC): phi})
    e_V, v_adj, v_des_dot, theta_hat = sp.symbols("e_V V_adj V_des_dot theta_hat", real=True)
    est = sp.symbols("th0:4", real=True)
    p = controller_params(s, nominal)["velocity"]
    law = velocity_law(t, x[0], x[0] - e_V, v_des_dot, v_adj, x[2], x[3], dc, de,
                       cond["qbar"], phi, theta_hat, est, p, SYMBOLIC)
    v_adj_dot = velocity_governor_rate(v_adj, law["Phi_com"], phi, law["thetaphi_psi"],
                                       p["vel_k_V"])
    e_V_dot = v_dot - v_des_dot - v_adj_dot
    assert v_adj in e_V_dot.free_symbols                    # it is there before cancelling
    assert sp.simplify(sp.diff(e_V_dot, v_adj)) == 0
    true = {e: c[n] for e, n in zip(est, THETA_PHI_NAMES)}
    assert sp.simplify(sp.diff(e_V_dot, phi).subs(true)) == 0


def test_the_restated_envelope_holds_on_other_draws():
    """The shipped ``consistent-start`` envelope, restated from seed-2024 flights, on others.

    Expected (measured, ``docs/guide-certify.md``): 49 of 50 seed-2025 study runs keep
    it; here three more draws (scenario seeds 1-3, not the study's), full 250 s climbs
    from the consistent start at +-20 %, each saturating its FER (informational) and
    keeping every box, checked on the trajectory.  The default envelope, which states
    zero initial errors, is left by the same runs at t = 0 (``initial_e_gamma_nor``).
    """
    from importlib import resources

    from ahv_analysis.certify.hypothesis import load_envelope
    from ahv_analysis.controllers.scenario import paper_scenario
    from ahv_analysis.simulation.run import fly

    path = resources.files("ahv_analysis.certify") / "data" / "consistent-start.toml"
    env = load_envelope(str(path))
    assert env.box("V_adj")[0] < -700.0            # the nominal climb reaches -762 ft/s
    for seed in (1, 2, 3):
        run = fly(paper_scenario(seed=seed, uncertainty=0.2), engine="fast")
        assert run.completed
        out = trace(env, run)
        assert out["respected"] is True, (seed, out["broken"])
        assert out["choked"]["saturated"] is True and 5.0 < out["choked"]["first_s"] < 20.0
        default = trace(default_envelope(), run)
        assert default["first_exit"]["box"] == "initial_e_gamma_nor"
        assert default["first_exit"]["time_s"] == 0.0
