"""Falsification beside sampling: the draw that violates the paper's claims the most.

The robustness map's worst-corner search
(:func:`~ahv_analysis.comparison.robustness_map.search_worst_corner`: seeded
differential evolution over the relative deviations of the perturbed coefficients,
each within ``±uncertainty``, on the fast path) minimises the STL robustness of the
claims (:func:`ahv_analysis.reporting.stl.stl_objective`) instead of the map's score;
the draw it finds is flown again on the fast path and on the python-control path
(``engine="reference"``), each with the robustness of every clause.  See
``docs/guide-rare-events.md``.

Keys of ``falsify.json`` (:func:`falsify`): ``controller``, ``actuators``,
``uncertainty_pct``, ``surface_limit_deg``, ``evaluations``, ``seed``, ``formula``,
``deviations`` (coefficient to relative deviation), ``robustness`` (the search's best,
fast path), ``fast`` and ``reference`` (each: ``robustness``, ``trace_robustness``,
``completed``, ``stop_time_s``, ``clauses``, ``most_violated``), ``confirmed`` (the
reference run gives the same sign of robustness and the same most-violated clause, and
robustness within :data:`CONFIRM_TOLERANCE`), ``violated`` (robustness < 0).
"""

from __future__ import annotations

__all__ = ["CONFIRM_TOLERANCE", "falsify", "fly_deviations"]

#: Largest difference of the fast and reference robustness of a confirmed draw.
CONFIRM_TOLERANCE = 0.02


def fly_deviations(scenario, controller, deviations, engine):
    """The run of ``scenario`` with its plant's coefficients at the relative deviations.

    ``scenario`` is flown as the worst-corner search flies it (its nominal set
    deviated, :func:`ahv_analysis.comparison.rare_event.deviated_set`), on ``engine``.
    """
    from threadpoolctl import threadpool_limits

    from ahv_analysis.controllers.scenario import parameter_sets
    from ahv_analysis.comparison.rare_event import deviated_set
    from ahv_analysis.simulation.run import fly

    pset = deviated_set(parameter_sets(scenario)[0], deviations)
    with threadpool_limits(limits=1):
        return fly(scenario, controller=controller, engine=engine, plant_set=pset)


def falsify(base, *, uncertainty_pct=20.0, evaluations=48, seed=2020, limit_deg=30.0,
            actuators="ideal", controller="tangent", map_function=map, reference=True):
    """Search the most-violating draw of the claims and fly it on both paths.

    Parameters
    ----------
    base : Scenario
        The scenario before actuators, uncertainty and limit (the map's ``base``).
    uncertainty_pct : float, optional
        Each deviation within ``±uncertainty_pct`` percent (> 0).
    evaluations : int, optional
        Budget of the search in runs (>= 10).
    seed : int, optional
    limit_deg : float, optional
        Surface position limit [deg] of the runs and of the claim.
    actuators : str, optional
        Actuator model (``ideal``: surfaces clipped at the limit).
    controller : str, optional
    map_function : callable, optional
        ``map``-like evaluation of a population (a Dask client's for parallel runs).
    reference : bool, optional
        Fly the draw on the python-control path too (``False``: ``reference`` is None).

    Returns
    -------
    dict
        The keys of the module docstring.
    """
    from ahv_analysis.comparison.robustness_map import cell_scenario, search_worst_corner
    from ahv_analysis.reporting.stl import claim_robustness, claims_formula, stl_objective

    entry = search_worst_corner(base, controller, uncertainty_pct, limit_deg=limit_deg,
                                actuators=actuators, evaluations=evaluations, seed=seed,
                                engine="fast", map_function=map_function,
                                objective=stl_objective)
    scenario = cell_scenario(base, actuators, uncertainty_pct, limit_deg).replace(
        nominal=True)
    deviations = entry["deviations"]
    fast = claim_robustness(fly_deviations(scenario, controller, deviations, "fast"),
                            per_clause=True)
    ref = None
    if reference:
        ref = claim_robustness(fly_deviations(scenario, controller, deviations,
                                              "reference"), per_clause=True)
    confirmed = None if ref is None else bool(
        (fast["robustness"] < 0.0) == (ref["robustness"] < 0.0)
        and fast["most_violated"] == ref["most_violated"]
        and abs(fast["robustness"] - ref["robustness"]) <= CONFIRM_TOLERANCE)
    return {"controller": controller, "actuators": actuators,
            "uncertainty_pct": float(uncertainty_pct), "surface_limit_deg": float(limit_deg),
            "evaluations": entry["evaluations"], "seed": int(seed),
            "formula": claims_formula(scenario.duration), "deviations": deviations,
            "robustness": float(entry["score"]), "fast": fast, "reference": ref,
            "confirmed": confirmed, "violated": bool(fast["robustness"] < 0.0)}
