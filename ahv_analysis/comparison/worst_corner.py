"""The worst corner of a map row: a seeded search of the deviations, confirmed on python-control.

Per controller and uncertainty level, at the stated limit, a seeded differential
evolution (:func:`scipy.optimize.differential_evolution`) over the relative deviations
of the perturbed coefficients minimises :func:`run_score`; the draw found is flown
again on the python-control path (:func:`confirm_worst_corner`).  Every run is
:func:`ahv_analysis.simulation.run.fly` with the draw as its ``plant_set``: nothing of
a built closed loop is changed.  The keys of an entry: the module docstring of
:mod:`ahv_analysis.comparison.robustness_map`.
"""

import functools
import math

import numpy as np
from threadpoolctl import threadpool_limits

from ahv_analysis.controllers.scenario import Scenario
from ahv_analysis.metrics import RATIO_KEYS
from ahv_analysis.simulation.errors import MonteCarloError

__all__ = ["worst_corner", "search_worst_corner", "confirm_worst_corner", "run_score",
           "cell_scenario"]


def cell_scenario(base, actuators, uncertainty_pct, limit_deg):
    """The scenario of a cell: ``base`` with its actuators, uncertainty and limit."""
    changes = {"actuators": actuators, "surface_limit_deg": float(limit_deg),
               "limit_surfaces": actuators == "ideal"}
    if uncertainty_pct > 0.0:
        changes.update(uncertainty=uncertainty_pct / 100.0, nominal=False)
    else:
        changes.update(uncertainty=0.0, nominal=True)
    return base.replace(**changes)


def run_score(summary, *, duration):
    """Score of one run for the worst-corner search (lower is worse).

    The smallest bound margin ``1 - max |e| / beta`` over the four loops for a run
    that reached ``duration``; a run that stopped early scores ``min(margin, 0) - (1 -
    t_stop / duration)``, below every completed run and lower the earlier it stopped.
    A run that could not start scores -2.

    Parameters
    ----------
    summary : dict or None
        :func:`~ahv_analysis.reporting.summary.summarize_run` of the run (None: it
        could not start).
    duration : float
        The scenario's duration [s].
    """
    if summary is None:
        return -2.0
    ratios = [summary[k] for k in RATIO_KEYS.values() if summary.get(k) is not None]
    margin = 1.0 - max(ratios) if ratios else 0.0
    if not math.isfinite(margin):
        margin = -1.0
    if summary["completed"]:
        return margin
    return min(margin, 0.0) - (1.0 - summary["duration_s"] / duration)


def worst_corner(base, controller, uncertainty_pct, *, limit_deg=30.0, actuators="ideal",
                 evaluations=48, seed=2020, engine="fast", map_function=map):
    """Search the coefficient deviations for the worst draw, then confirm it.

    :func:`search_worst_corner` then :func:`confirm_worst_corner`; the parameters are
    the search's.
    """
    entry = search_worst_corner(base, controller, uncertainty_pct, limit_deg=limit_deg,
                                actuators=actuators, evaluations=evaluations, seed=seed,
                                engine=engine, map_function=map_function)
    return confirm_worst_corner(entry, base)


def confirm_worst_corner(entry, base):
    """``entry`` of :func:`search_worst_corner` with its draw flown on python-control.

    Adds ``reference`` and ``confirmed`` (same completion as the fast run and bound
    margins within 0.01).
    """
    fields = _corner_scenario(base, entry).to_dict()
    reference = _fly(fields, entry["controller"], entry["deviations"], "reference")
    fast = entry["fast"]
    confirmed = (fast is not None and reference is not None
                 and fast["completed"] == reference["completed"]
                 and fast["bound_margin"] is not None and reference["bound_margin"] is not None
                 and abs(fast["bound_margin"] - reference["bound_margin"]) <= 0.01)
    return dict(entry, reference=reference, confirmed=bool(confirmed))


def search_worst_corner(base, controller, uncertainty_pct, *, limit_deg=30.0,
                        actuators="ideal", evaluations=48, seed=2020, engine="fast",
                        map_function=map, objective=None):
    """The seeded differential-evolution search of :func:`worst_corner`, unconfirmed.

    Parameters
    ----------
    base : Scenario
    controller : str
    uncertainty_pct : float
        Each deviation is searched within ``±uncertainty_pct`` percent (> 0).
    limit_deg : float, optional
        Surface position limit of the search [deg].
    actuators : str, optional
        Actuator model of the search.
    evaluations : int, optional
        Budget in runs (>= 10): an initial Latin-hypercube population of
        ``max(5, evaluations // 4)`` draws and as many generations of it as the rest
        allows.
    seed : int, optional
        Seed of the population and of the evolution.
    engine : str, optional
        Simulator of the search (``fast``; ``reference`` works, slowly).
    map_function : callable, optional
        ``map``-like ``(function, iterable) -> iterable`` evaluating a population (a
        Dask client's map gives parallel searches).
    objective : callable, optional
        ``objective(run_result) -> float`` minimised instead of :func:`run_score`
        (picklable; e.g. :func:`ahv_analysis.reporting.stl.stl_objective`); a draw
        that cannot be flown scores -2.

    Returns
    -------
    dict
        The ``worst_corner`` entry (module docstring).
    """
    from scipy.optimize import differential_evolution
    from scipy.stats import qmc

    if not uncertainty_pct > 0.0:
        raise MonteCarloError(f"uncertainty_pct = {uncertainty_pct!r}: a worst-corner "
                              "search needs an uncertainty > 0")
    if isinstance(evaluations, bool) or not isinstance(evaluations, int) or evaluations < 10:
        raise MonteCarloError(f"evaluations = {evaluations!r} must be an integer >= 10")
    entry = {"controller": controller, "actuators": actuators,
             "uncertainty_pct": float(uncertainty_pct), "surface_limit_deg": float(limit_deg)}
    scenario = _corner_scenario(base, entry)
    keys = _search_keys(scenario)
    x = uncertainty_pct / 100.0
    size = max(5, evaluations // 4)
    generations = max(0, evaluations // size - 1)
    init = qmc.scale(qmc.LatinHypercube(d=len(keys), seed=seed).random(size),
                     [-x] * len(keys), [x] * len(keys))
    fields = scenario.to_dict()
    evaluate = functools.partial(_search_objective, fields=fields, controller=controller,
                                 keys=tuple(keys), engine=engine, objective=objective)
    log = []

    def workers(func, population):
        values = list(map_function(func, [tuple(map(float, p)) for p in population]))
        log.extend(values)
        return values

    if generations:
        result = differential_evolution(
            evaluate, [(-x, x)] * len(keys), init=init, maxiter=generations, seed=seed,
            polish=False, updating="deferred", workers=workers, tol=0.0, atol=0.0)
        best, score = result.x, float(result.fun)
    else:
        scores = workers(evaluate, init)
        best, score = init[int(np.argmin(scores))], float(np.min(scores))
    deviations = {k: float(v) for k, v in zip(keys, best)}
    return dict(entry, evaluations=len(log), deviations=deviations, score=score,
                fast=_fly(fields, controller, deviations, engine))


def _corner_scenario(base, entry):
    """The nominal scenario a search flies (the deviations make its plant)."""
    return cell_scenario(base, entry["actuators"], entry["uncertainty_pct"],
                         entry["surface_limit_deg"]).replace(nominal=True)


# -------------------------------------------------------------------------------------


def _search_keys(scenario):
    """The coefficients a draw of ``scenario.uncertainty`` perturbs (table order)."""
    from ahv_analysis.model.parameters import AERO_GROUPS, load_parameters

    pset = load_parameters(scenario.params)
    return [k for k, c in pset.coefficients.items() if c.group in AERO_GROUPS]


def _search_objective(deviations, *, fields, controller, keys, engine, objective=None):
    if objective is not None:
        try:
            return float(objective(_fly_deviated(fields, controller,
                                                 dict(zip(keys, deviations)), engine)))
        except (ValueError, ArithmeticError, np.linalg.LinAlgError):
            return -2.0         # could not be flown (as run_score of a run not started)
    summary = _fly_summary(fields, controller, dict(zip(keys, deviations)), engine)
    return run_score(summary, duration=fields["duration"])


def _fly_summary(fields, controller, deviations, engine):
    """``summarize_run`` of the scenario flown with the plant's coefficients deviated."""
    from ahv_analysis.reporting.summary import summarize_run
    from ahv_analysis.controllers.scenario import ScenarioError

    try:
        return summarize_run(_fly_deviated(fields, controller, deviations, engine))
    except (ScenarioError, ValueError, ArithmeticError, np.linalg.LinAlgError):
        return None


def _fly_deviated(fields, controller, deviations, engine):
    """The run with the plant's coefficients deviated from the scenario's nominal set."""
    from ahv_analysis.controllers.scenario import parameter_sets
    from ahv_analysis.simulation.run import fly

    scenario = Scenario(**fields)
    nominal = parameter_sets(scenario)[0]
    pset = nominal.with_overrides({k: nominal[k] * (1.0 + d) for k, d in deviations.items()},
                                  source="worst-corner search")
    if engine == "fast":
        return fly(scenario, controller=controller, engine=engine, plant_set=pset)
    # one BLAS thread, as the Monte Carlo tasks: the same numbers in any process
    with threadpool_limits(limits=1):
        return fly(scenario, controller=controller, engine=engine, plant_set=pset)


def _fly(fields, controller, deviations, engine):
    summary = _fly_summary(fields, controller, deviations, engine)
    if summary is None:
        return None
    ratios = [summary[k] for k in RATIO_KEYS.values() if summary.get(k) is not None]
    out = {"completed": summary["completed"],
           "stop_time_s": None if summary["completed"] else summary["duration_s"],
           "bound_margin": 1.0 - max(ratios) if ratios else None,
           "all_bounds_held": summary["all_bounds_held"],
           "max_abs_delta_c_deg": summary["max_abs_delta_c_deg"],
           "max_abs_delta_e_deg": summary["max_abs_delta_e_deg"]}
    out.update({k: summary[k] for k in RATIO_KEYS.values()})
    return out
