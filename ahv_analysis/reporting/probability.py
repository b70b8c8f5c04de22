"""Failure probabilities with confidence: Clopper-Pearson intervals and run counts.

A Monte Carlo study counts runs; a flight-control engineer needs the probability of a
failure with its confidence.  For ``k`` failures in ``n`` independent runs:

* the two-sided Clopper-Pearson interval at confidence ``C`` is ``[B(a/2; k, n-k+1),
  B(1-a/2; k+1, n-k)]`` with ``a = 1 - C`` and ``B(q; a, b)`` the beta distribution's
  quantile (the exact binomial interval; ``lower = 0`` when ``k = 0``, ``upper = 1``
  when ``k = n``), from :func:`scipy.stats.beta.ppf`;
* with zero failures the one-sided upper bound is ``1 - (1 - C)^(1/n)``, and the runs
  needed to show ``p < p_target`` with zero failures are ``N = ln(1 - C) / ln(1 -
  p_target)`` rounded up (the zero-failure sample size of Monte Carlo requirements
  practice: 2,995 runs for ``p < 1e-3`` at 95 %).

:func:`failure_probabilities` applies them to the failure kinds of a study
(``summary.json`` key ``failure_probability``; the robustness map's cells carry the
same object).
"""

from __future__ import annotations

import math
from collections.abc import Mapping

__all__ = ["CONFIDENCE", "FAILURE_KINDS", "clopper_pearson", "zero_failure_upper",
           "runs_for_zero_failures", "failure_probability", "failure_probabilities",
           "failure_flags"]

#: Confidence of every interval unless told otherwise.
CONFIDENCE = 0.95

#: The failure kinds of a run, in the order they are reported.
FAILURE_KINDS = {
    "bound_reached": "the bound monitor stopped the run (a normalized error reached "
                     "0.999)",
    "mission_not_completed": "the mission was not completed (mission_completed false: "
                             "stopped, saturated at the end or short of the commands)",
    "limit_reached": "a surface reached its position or rate limit, or went beyond the "
                     "stated limit",
    "diverged": "the run did not reach its duration (stopped, solver failure or could "
                "not start; fraction_diverged of the robustness map)",
    "any": "any of the above, or a bound not held",
}


def _check(k, n, confidence):
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ValueError(f"runs = {n!r} must be an integer >= 1")
    if isinstance(k, bool) or not isinstance(k, int) or not 0 <= k <= n:
        raise ValueError(f"failures = {k!r} must be an integer in [0, runs = {n}]")
    if not (isinstance(confidence, (int, float)) and 0.0 < confidence < 1.0):
        raise ValueError(f"confidence = {confidence!r} must be a number in (0, 1)")


def clopper_pearson(k: int, n: int, confidence: float = CONFIDENCE) -> tuple[float, float]:
    """Two-sided Clopper-Pearson interval ``(lower, upper)`` of ``k`` failures in ``n``.

    Raises
    ------
    ValueError
        ``n < 1``, ``k`` outside ``[0, n]`` or ``confidence`` outside ``(0, 1)``.
    """
    from scipy.stats import beta

    _check(k, n, confidence)
    alpha = 1.0 - confidence
    lower = 0.0 if k == 0 else float(beta.ppf(alpha / 2.0, k, n - k + 1))
    upper = 1.0 if k == n else float(beta.ppf(1.0 - alpha / 2.0, k + 1, n - k))
    return lower, upper


def zero_failure_upper(n: int, confidence: float = CONFIDENCE) -> float:
    """One-sided upper bound of ``p`` after ``n`` runs without a failure."""
    _check(0, n, confidence)
    return 1.0 - (1.0 - confidence) ** (1.0 / n)


def runs_for_zero_failures(p_target: float, confidence: float = CONFIDENCE) -> int:
    """Runs without a failure that show ``p < p_target`` at ``confidence``.

    Raises
    ------
    ValueError
        ``p_target`` outside ``(0, 1)`` or ``confidence`` outside ``(0, 1)``.
    """
    if not (isinstance(p_target, (int, float)) and 0.0 < p_target < 1.0):
        raise ValueError(f"p_target = {p_target!r} must be a probability in (0, 1)")
    _check(0, 1, confidence)
    return int(math.ceil(math.log(1.0 - confidence) / math.log1p(-p_target) - 1e-9))


def failure_probability(k: int, n: int, confidence: float = CONFIDENCE) -> dict:
    """``{estimate, lower, upper, confidence, runs, failures, upper_one_sided}``.

    ``upper_one_sided`` is :func:`zero_failure_upper` when ``k = 0``, else ``None``.
    """
    lower, upper = clopper_pearson(k, n, confidence)
    return {"estimate": k / n, "lower": lower, "upper": upper, "confidence": confidence,
            "runs": n, "failures": k,
            "upper_one_sided": zero_failure_upper(n, confidence) if k == 0 else None}


def failure_probabilities(counts: Mapping[str, int], runs: int,
                          confidence: float = CONFIDENCE) -> dict | None:
    """:func:`failure_probability` per failure kind of :data:`FAILURE_KINDS`.

    ``counts`` maps a kind to its number of failing runs (kinds not given are left
    out); ``None`` for a study without runs.
    """
    if not runs:
        return None
    return {kind: failure_probability(int(counts[kind]), int(runs), confidence)
            for kind in FAILURE_KINDS if kind in counts}


def failure_flags(table) -> dict:
    """Boolean arrays, one per failure kind, over the runs of a study table.

    ``table`` is a ``pandas.DataFrame`` with a study's columns (``status``,
    ``stop_loop``, ``all_bounds_held``, ``mission_completed``, the actuator limit
    columns, ``surface_limit_exceeded``); a missing value (a run that could not start)
    counts as the failure it hides.
    """
    import numpy as np

    runs = len(table)

    def flag(column):
        if column not in table:
            return np.zeros(runs, dtype=bool)
        return np.array([bool(v) if v is not None and v == v else False
                         for v in table[column]])

    def positive(column):
        if column not in table:
            return np.zeros(runs, dtype=bool)
        return np.array([v is not None and v == v and float(v) > 0.0
                         for v in table[column]])

    completed = np.array([s == "completed" for s in table["status"]])
    stopped = np.array([s == "stopped" for s in table["status"]])
    loop = table["stop_loop"] if "stop_loop" in table else [None] * runs
    bound = stopped & np.array([v is not None and v == v for v in loop])
    mission = flag("mission_completed") if "mission_completed" in table else completed
    limit = flag("surface_limit_exceeded")
    for d in ("delta_c", "delta_e"):
        limit |= positive(f"time_at_position_limit_{d}_s")
        limit |= positive(f"time_at_rate_limit_{d}_s")
    out = {"bound_reached": bound, "mission_not_completed": ~mission,
           "limit_reached": limit, "diverged": ~completed}
    out["any"] = bound | ~mission | limit | ~completed | ~flag("all_bounds_held")
    return out
