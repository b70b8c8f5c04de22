"""Failure probabilities with confidence (reporting/probability.py).

Sources: the closed forms of the Clopper-Pearson interval at its edges (``k = 0``:
upper ``1 - (a/2)^(1/n)``; ``k = n``: lower ``(a/2)^(1/n)``), its symmetry
``CP(k, n) = 1 - CP(n - k, n)``, the beta-binomial identity it is built on (the
binomial tail at the bounds equals ``a/2``, evaluated with scipy.stats.binom, an
independent formulation), and the zero-failure sample size of Monte Carlo
requirements practice (2,995 runs for p < 1e-3 at 95 %: ln 0.05 / ln 0.999 = 2994.2).
"""

import math

import numpy as np
import pandas as pd
import pytest

from ahv_analysis.reporting.probability import (
    clopper_pearson, failure_flags, failure_probabilities, failure_probability,
    runs_for_zero_failures, zero_failure_upper)


@pytest.mark.parametrize("n", [1, 10, 50, 2995])
def test_edges_have_closed_forms(n):
    lo, up = clopper_pearson(0, n)
    assert lo == 0.0
    assert up == pytest.approx(1.0 - 0.025 ** (1.0 / n), rel=1e-10)
    lo, up = clopper_pearson(n, n)
    assert up == 1.0
    assert lo == pytest.approx(0.025 ** (1.0 / n), rel=1e-10)


@pytest.mark.parametrize("k, n", [(1, 10), (5, 10), (3, 50), (17, 400)])
def test_interval_solves_the_binomial_tails(k, n):
    from scipy.stats import binom

    lo, up = clopper_pearson(k, n)
    # P(X >= k | lo) = 0.025 and P(X <= k | up) = 0.025: the exact binomial interval
    assert binom.sf(k - 1, n, lo) == pytest.approx(0.025, rel=1e-8)
    assert binom.cdf(k, n, up) == pytest.approx(0.025, rel=1e-8)
    lo2, up2 = clopper_pearson(n - k, n)
    assert lo == pytest.approx(1.0 - up2, abs=1e-12)


def test_known_value():
    # 5 of 10: the textbook exact interval (0.1871, 0.8129)
    lo, up = clopper_pearson(5, 10)
    assert lo == pytest.approx(0.18709, abs=5e-5)
    assert up == pytest.approx(0.81291, abs=5e-5)


def test_zero_failure_bound_and_sample_size():
    assert runs_for_zero_failures(1e-3) == 2995
    assert math.log(0.05) / math.log(1 - 1e-3) == pytest.approx(2994.2, abs=0.1)
    assert runs_for_zero_failures(1e-2) == 299
    # the bound after the runs needed is just below the target
    assert zero_failure_upper(2995) < 1e-3 < zero_failure_upper(2994)
    assert zero_failure_upper(50) == pytest.approx(1 - 0.05 ** (1 / 50), rel=1e-12)
    p = failure_probability(0, 50)
    assert p["estimate"] == 0.0 and p["upper_one_sided"] == pytest.approx(0.0581, abs=1e-4)
    assert failure_probability(3, 50)["upper_one_sided"] is None


@pytest.mark.parametrize("call, match", [
    (lambda: clopper_pearson(3, 2), "failures = 3 must be an integer in"),
    (lambda: clopper_pearson(0, 0), "runs = 0 must be an integer >= 1"),
    (lambda: clopper_pearson(1, 10, confidence=1.0), "confidence = 1.0 must be"),
    (lambda: runs_for_zero_failures(0.0), "p_target = 0.0 must be a probability"),
])
def test_bad_input_is_refused(call, match):
    with pytest.raises(ValueError, match=match):
        call()


def test_failure_kinds_of_a_table():
    table = pd.DataFrame({
        "status": ["completed", "completed", "stopped", "error"],
        "stop_loop": [None, None, "pitch rate", None],
        "all_bounds_held": [True, True, False, None],
        "mission_completed": [True, False, False, None],
        "surface_limit_exceeded": [False, False, False, None],
        "time_at_position_limit_delta_e_s": [0.0, 1.5, np.nan, None],
        "time_at_rate_limit_delta_e_s": [np.nan, np.nan, 0.2, None],
    })
    flags = failure_flags(table)
    assert flags["bound_reached"].tolist() == [False, False, True, False]
    assert flags["mission_not_completed"].tolist() == [False, True, True, True]
    assert flags["limit_reached"].tolist() == [False, True, True, False]
    assert flags["diverged"].tolist() == [False, False, True, True]
    assert flags["any"].tolist() == [False, True, True, True]
    probs = failure_probabilities({k: int(v.sum()) for k, v in flags.items()}, 4)
    assert probs["any"]["estimate"] == 0.75 and probs["any"]["runs"] == 4
    assert probs["bound_reached"]["lower"] == pytest.approx(clopper_pearson(1, 4)[0])
