"""Rare-event estimate (issue 25, items 2-3): the estimator, its resume, the draws.

The estimator is checked on a limit state with a closed-form probability (a linear
limit state of standard normal inputs, ``P[beta - a.z < 0] = Phi(-beta)`` for a unit
``a``); the draws against the Monte Carlo's own (``perturb_parameters``); the flights
against a Monte Carlo run of the same draw.
"""

import numpy as np
import pytest
from scipy.stats import norm

from ahv_analysis.controllers.scenario import Scenario, parameter_sets
from ahv_analysis.comparison.rare_event import (RareEventError, deviated_set,
                                                deviations_from_standard, draw_inputs,
                                                estimate_probability, fly_draws,
                                                standard_from_seed)

DIM = 16
P_TRUE = 1e-5


def _linear(Z):
    # Gaussian linear limit state: g = beta - a.z with |a| = 1, so P[g < 0] = Phi(-beta)
    a = np.ones(DIM) / np.sqrt(DIM)
    return norm.isf(P_TRUE) - np.asarray(Z) @ a


def test_linear_limit_state_at_1e_5_inside_its_interval():
    r = estimate_probability(_linear, DIM, samples_per_level=1000, seed=2020)
    lo, hi = r["ci_95"]
    assert lo <= P_TRUE <= hi, r["ci_95"]
    # the interval is p (1 -+ 1.96 cv): its half-width is 1.96 cv of the estimate
    assert r["relative_half_width_95"] == pytest.approx(1.959964 * r["coefficient_of_variation"],
                                                        rel=1e-6)
    assert r["relative_half_width_95"] < 0.5
    assert r["runs"] == 1000 * len(r["levels"])
    assert r["levels"][-1]["threshold"] == 0.0
    assert all(a["threshold"] > b["threshold"] for a, b in zip(r["levels"], r["levels"][1:]))


def test_subset_method_on_the_same_limit_state():
    r = estimate_probability(_linear, DIM, samples_per_level=1000, seed=2020,
                             method="subset")
    assert r["method"] == "subset" and "SubsetSampling" in r["library"]
    # subset sampling's 1e-5 takes five levels of ten percent (p0^5 = 1e-5)
    assert 4 <= len(r["levels"]) <= 6
    assert 1e-6 < r["probability"] < 1e-4


def test_resume_equals_an_uninterrupted_estimate(tmp_path):
    whole = estimate_probability(_linear, DIM, samples_per_level=200, seed=7,
                                 cache_dir=tmp_path / "a")
    with pytest.raises(KeyboardInterrupt):
        estimate_probability(_linear, DIM, samples_per_level=200, seed=7,
                             cache_dir=tmp_path / "b", stop_after_levels=1)
    calls = []

    def counting(Z):
        calls.append(len(Z))
        return _linear(Z)

    resumed = estimate_probability(counting, DIM, samples_per_level=200, seed=7,
                                   cache_dir=tmp_path / "b")
    for key in ("probability", "ci_95", "runs", "levels", "coefficient_of_variation"):
        assert resumed[key] == whole[key], key
    np.testing.assert_array_equal(resumed["values"], whole["values"])
    # only the levels after the first were evaluated again
    assert resumed["evaluated"] == whole["runs"] - 200 == sum(calls)


def test_resume_with_other_settings_is_refused(tmp_path):
    estimate_probability(_linear, DIM, samples_per_level=100, seed=1, cache_dir=tmp_path)
    with pytest.raises(RareEventError, match="seed: 1 -> 2"):
        estimate_probability(_linear, DIM, samples_per_level=100, seed=2,
                             cache_dir=tmp_path)


@pytest.mark.parametrize("kwargs, match", [
    ({"method": "line"}, "method = 'line'"),
    ({"quantile_level": 0.7}, "quantile_level = 0.7"),
    ({"samples_per_level": 5}, "samples_per_level = 5"),
])
def test_bad_arguments_are_refused(kwargs, match):
    with pytest.raises(RareEventError, match=match):
        estimate_probability(_linear, DIM, **kwargs)


def test_standard_inputs_give_the_monte_carlo_draw():
    scenario = Scenario(uncertainty=0.2)
    draws = draw_inputs(scenario)
    nominal, drawn = parameter_sets(scenario, seed=12345)
    mapped = deviated_set(nominal, deviations_from_standard(
        standard_from_seed(scenario, 12345), draws))
    for key in draws.keys:
        assert mapped[key] == pytest.approx(drawn[key], rel=1e-12)
        assert mapped.perturbation[key] == pytest.approx(drawn.perturbation[key],
                                                         abs=1e-12)
    assert abs(max(drawn.perturbation.values(), key=abs)) <= 0.2


def test_time_varying_draws_are_refused():
    with pytest.raises(RareEventError, match="time_varying"):
        draw_inputs(Scenario(uncertainty=0.2, time_varying=True))


def test_flown_draw_scores_as_its_monte_carlo_run():
    from ahv_analysis.comparison.robustness_map import run_score
    from ahv_analysis.simulation.montecarlo import run_chunk

    scenario = Scenario(uncertainty=0.3, duration=1.0, n_points=11)
    seeds = [11, 12]
    rows = run_chunk(scenario.to_dict(), [0, 1], seeds, "fast")
    draws = draw_inputs(scenario)
    z = np.array([standard_from_seed(scenario, s) for s in seeds])
    g = fly_draws(scenario.to_dict(), "tangent", draws, z)
    for row, value in zip(rows, g):
        summary = dict(row, completed=row["status"] == "completed")
        assert value == pytest.approx(run_score(summary, duration=1.0), abs=1e-9)


@pytest.mark.parametrize("argv, message", [
    (["--uncertainty", "0"], "--uncertainty 0.0"),
    (["--samples-per-level", "5"], "--samples-per-level 5"),
    (["--set", "time_varying=true"], "time_varying = True"),
    (["--resume", "--force"], "--resume and --force"),
])
def test_command_refuses_before_any_flight(tmp_path, capsys, argv, message):
    from ahv_analysis.cli import main

    out = tmp_path / "re"
    assert main(["rare-event", "--out", str(out)] + argv) == 2
    assert message in capsys.readouterr().err
    assert not out.exists()
