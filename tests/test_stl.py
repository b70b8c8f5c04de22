"""The paper's claims as STL (issue 25, item 4): robustness by rtamt, falsification.

Expected values are computed by hand from the signals (dense-time robustness of
``always(abs(x) < 1)`` on a piecewise-linear signal is ``1 - max |x|`` over its
vertices; ``always[0.71:T]`` reads the signal interpolated at 0.71 s).
"""

import numpy as np
import pytest

from ahv_analysis.controllers.scenario import Scenario
from ahv_analysis.reporting.stl import (CLAUSES, claim_robustness, claim_signals,
                                        claims_formula, stl_objective, stl_robustness)

TIMES = np.array([0.0, 0.5, 1.0, 2.0])


def _quiet():
    return {name: np.zeros(TIMES.size) for name in ("xV", "xg", "xa", "xQ", "ab", "dc",
                                                     "de", "ev")}


def test_bound_clause_by_hand():
    s = _quiet()
    s["xg"] = np.array([0.1, -0.85, 0.3, 0.2])      # 1 - 0.85 = 0.15
    s["de"] = np.array([0.0, 0.2, -0.6, 0.4])       # 1 - 0.6 = 0.4
    assert stl_robustness(TIMES, s, 2.0) == pytest.approx(0.15, abs=1e-12)


def test_limit_exceeded_is_negative():
    s = _quiet()
    s["dc"] = np.array([0.0, 1.25, 0.5, 0.0])       # |delta_c| 25 % beyond the limit
    assert stl_robustness(TIMES, s, 2.0) == pytest.approx(-0.25, abs=1e-12)


def test_precision_clause_from_0_71_s_by_hand():
    s = _quiet()
    # e_V of 20, 20, 3 and 1 ft/s, over 5 ft/s.  rtamt's dense time holds a sample's
    # value until the next one, so 0.71 s reads the 0.5-s sample: 1 - 4 = -3
    s["ev"] = np.array([4.0, 4.0, 0.6, 0.2])
    assert stl_robustness(TIMES, s, 2.0) == pytest.approx(-3.0, abs=1e-12)
    # with a sample at 0.71 s (what claim_signals adds from the interpolant):
    # 4 + (0.21 / 0.5) (0.6 - 4) = 2.572, robustness 1 - 2.572
    t = np.insert(TIMES, 2, 0.71)
    s2 = {k: np.interp(t, TIMES, v) for k, v in s.items()}
    assert stl_robustness(t, s2, 2.0) == pytest.approx(1.0 - 2.572, abs=1e-12)
    # the first 0.71 s do not count: a large e_V at 0.5 s alone is allowed
    s2["ev"] = np.where(t < 0.71, 4.0, 0.2)
    assert stl_robustness(t, s2, 2.0) == pytest.approx(0.8, abs=1e-12)
    assert stl_robustness(TIMES, s, 2.0, ["e_V_nor"]) == pytest.approx(1.0, abs=1e-12)


def test_formula_names_every_claim():
    text = claims_formula(250.0)
    assert text.count("always") == len(CLAUSES)
    assert "always[0.71:250.0](abs(ev) < 1)" in text
    # a run shorter than 0.71 s has no precision clause
    assert "ev" not in claims_formula(0.5)


def test_objective_on_one_cheap_run():
    from ahv_analysis.simulation.run import fly

    result = fly(Scenario(duration=1.0, n_points=11), engine="fast")
    rho = stl_objective(result)
    # by hand from the run's accepted steps: every clause is 1 - max |x| at the steps
    # (the precision clause from 0.71 s on)
    t, s = claim_signals(result)
    worst = [1.0 - np.max(np.abs(s[v])) for v in ("xV", "xg", "xa", "xQ", "ab", "dc",
                                                   "de")]
    assert 0.71 in t            # a sample of its own, on the interpolant
    late = s["ev"][t >= 0.71]
    worst.append(1.0 - np.max(np.abs(late)))
    assert rho == pytest.approx(min(worst), abs=1e-9)
    assert result.completed and 0.0 < rho < 1.0
    full = claim_robustness(result, per_clause=True)
    assert full["robustness"] == rho and full["clauses"][full["most_violated"]] == rho


def test_stopped_run_is_scored_below_zero():
    class _Run:                 # a run stopped at 125 s of 250 s, its trace inside bounds
        completed = False

    from types import SimpleNamespace

    t = np.linspace(0.0, 125.0, 6)
    s = {k: np.full(t.size, 0.5) for k in ("xV", "xg", "xa", "xQ", "ab", "dc", "de", "ev")}
    run = _Run()
    labels = ["e_V_nor", "e_gamma_nor", "e_alpha_nor", "e_Q_nor", "alpha", "alpha_lo",
              "alpha_hi", "delta_c", "delta_e", "e_V"]
    limit = np.radians(30.0)
    rows = [s["xV"], s["xg"], s["xa"], s["xQ"], np.full(t.size, 0.05),
            np.zeros(t.size), np.full(t.size, 0.08), s["dc"] * limit, s["de"] * limit,
            s["ev"] * 5.0]
    run.trajectory = SimpleNamespace(
        output_labels=labels, step_outputs=np.array(rows), step_times=t,
        outputs=lambda tt: np.array([np.interp(tt, t, r) for r in rows]))
    run.closed_loop = SimpleNamespace(scenario=Scenario(duration=250.0))
    out = claim_robustness(run)
    # trace: every clause 1 - 0.5 (alpha 0.05 in [0, 0.08]: 1 - 0.25); stopped at half
    assert out["trace_robustness"] == pytest.approx(0.5, abs=1e-12)
    assert out["robustness"] == pytest.approx(0.0 - (1.0 - 125.0 / 250.0), abs=1e-12)
    assert out["stop_time_s"] == 125.0


def test_falsification_objective_drives_the_search():
    from ahv_analysis.comparison.robustness_map import cell_scenario, search_worst_corner
    from ahv_analysis.comparison.falsify import fly_deviations

    base = Scenario(duration=0.8, n_points=9)
    entry = search_worst_corner(base, "tangent", 20.0, evaluations=10, seed=3,
                                objective=stl_objective)
    scenario = cell_scenario(base, "ideal", 20.0, 30.0).replace(nominal=True)
    again = stl_objective(fly_deviations(scenario, "tangent", entry["deviations"], "fast"))
    assert entry["score"] == pytest.approx(again, abs=1e-9)
    assert entry["evaluations"] == 10
