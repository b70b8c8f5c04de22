"""A map of where the guarantees survive real hardware: Monte Carlo cells on one cluster.

The map is a grid of Monte Carlo studies
(:func:`~ahv_analysis.simulation.montecarlo.run_montecarlo`), one per cell:
controller × actuator model × uncertainty level × surface position limit.  Every
cell with the same uncertainty draws the same coefficients (the map's seed and the run
index fix a draw, whatever the controller, the actuators or the limit), so cells
differ only in what they vary.

Actuator models of a cell (:mod:`ahv_analysis.controllers.actuators`):

* ``ideal``: instantaneous surfaces clipped to the cell's limit
  (``limit_surfaces = true``) and an instantaneous engine;
* ``second-order``: limited second-order surface servos and the engine lag.

Layout of a map folder::

    <out>/map.json                    settings, cells, worst corners (results only)
    <out>/timing.json                 wall time per cell and search (measurements)
    <out>/cells/<cell-id>/            one Monte Carlo study per cell (study.json,
                                      chunks/*.parquet), or nominal.json for a cell
                                      without uncertainty (one nominal run)
    <out>/worst_corner/<id>.json      each finished worst-corner search
    <out>/heatmap_<controller>.png    fraction of runs that held every bound
                                      without reaching a limit
    <out>/index.html                  the page

Keys of a cell in ``map.json`` (stable):

=================================  =============================================================
key                                meaning
=================================  =============================================================
``id``                             ``<controller>-<actuators>-u<pct>-L<deg>``
``controller``, ``actuators``      controller name, actuator model
``uncertainty_pct``                largest relative coefficient deviation [%]
``surface_limit_deg``              position limit of both surfaces [deg]
``runs``                           runs in the cell
``fraction_held``                  held every bound, never reached a position or rate
                                   limit (``all_bounds_held``, zero time at each limit,
                                   no surface beyond the limit) and completed the mission
                                   (``mission_completed``)
``fraction_mission_completed``     completed the mission (saturation over, V and h at the
                                   filtered commands at the end; run metrics)
``fraction_bounds_held``           held every bound (limits reached or not)
``fraction_diverged``              did not reach the duration (stopped at a bound, solver
                                   failure, or could not start)
``worst_bound_margin``             smallest ``1 - max |e| / beta`` over runs and loops (< 0:
                                   a bound was crossed; a stopped run has at most 0.001)
``worst_ratio_<loop>``             largest ``max |e| / beta`` per loop (``eV_betaV``,
                                   ``egamma_betagamma``, ``ealpha_betaalpha``, ``eQ_betaQ``)
``worst_alpha_band_margin_deg``    smallest AoA band margin [deg]
``worst_max_abs_delta_c_deg``      largest canard and elevator positions [deg]
``worst_max_abs_delta_e_deg``
``max_time_at_position_limit_s``   longest time a surface spent at its position limit [s]
``max_time_at_rate_limit_s``       longest time a rate limiter was active [s] (null: ideal)
``failure_probability``            per failure kind the probability with its 95 %
                                   Clopper-Pearson interval (as a Monte Carlo summary's,
                                   :mod:`ahv_analysis.reporting.probability`)
=================================  =============================================================

Worst corner (:func:`worst_corner`): per controller and uncertainty level, at the
stated limit, a seeded differential evolution (:func:`scipy.optimize.differential_evolution`)
over the relative deviations of the perturbed coefficients, each within
``±uncertainty``, on the fast path, minimising the score of :func:`run_score` (the
smallest bound margin, with a run that stops early scored below any completed run);
the draw found is flown again on the python-control path to confirm.  Keys of a
``worst_corner`` entry: ``controller``, ``actuators``, ``uncertainty_pct``,
``surface_limit_deg``, ``evaluations``, ``deviations`` (coefficient to relative
deviation), ``score``, ``fast`` and ``reference`` (each: ``completed``,
``stop_time_s``, ``bound_margin``, ``all_bounds_held``, ``max_abs_delta_c_deg``,
``max_abs_delta_e_deg``, the four ``max_ratio_*``), ``confirmed`` (the reference run
agrees with the fast one: same completion and bound margins within 0.01).
"""

import dataclasses
import functools
import json
import math
import os
import time
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_limits

from ahv_analysis.controllers.scenario import ACTUATOR_MODELS, Scenario
from ahv_analysis.metrics import RATIO_KEYS as _RATIO_BY_LOOP
from ahv_analysis.simulation.montecarlo import (MonteCarloError, gather_bounded,
                                                resolve_engine, run_chunk, run_montecarlo,
                                                run_seeds)

__all__ = ["MapSettings", "run_robustness_map", "summarize_cell", "run_score",
           "worst_corner", "search_worst_corner", "confirm_worst_corner", "cell_id",
           "MAP_FILE", "DEFAULT_UNCERTAINTY_PCT", "DEFAULT_LIMITS_DEG", "RATIO_KEYS"]

MAP_FILE = "map.json"
TIMING_FILE = "timing.json"
DEFAULT_UNCERTAINTY_PCT = (5.0, 10.0, 15.0, 20.0, 25.0, 30.0)
DEFAULT_LIMITS_DEG = (15.0, 20.0, 30.0, 45.0, 60.0)
#: The four bound ratios of a cell's ``worst_ratio_<loop>`` and of a corner's run
#: (:data:`ahv_analysis.metrics.RATIO_KEYS`, in loop order V, gamma, alpha, Q).
RATIO_KEYS = tuple(_RATIO_BY_LOOP.values())
_FORMAT = 1


@dataclasses.dataclass(frozen=True)
class MapSettings:
    """What a map computes (``map.json["settings"]``).

    Attributes
    ----------
    controllers : tuple of str
        Names of :data:`~ahv_analysis.comparison.controllers.CONTROLLERS`.
    actuators : tuple of str
        Actuator models (:data:`~ahv_analysis.controllers.scenario.ACTUATOR_MODELS`).
    uncertainty_pct : tuple of float
        Uncertainty levels [%], each in ``[0, 100)``; a level 0 is one nominal run.
    limits_deg : tuple of float
        Surface position limits [deg], each > 0.
    runs_per_cell : int
        Runs per cell (>= 1).
    seed : int
        Seed of every cell's study.
    worst_corner_evals : int
        Fast-path runs per worst-corner search (0: no search).
    worst_corner_limit_deg : float
        The stated limit the searches fly at [deg].
    worst_corner_actuators : str
        Actuator model of the searches.
    """

    controllers: tuple = ("tangent",)
    actuators: tuple = ACTUATOR_MODELS
    uncertainty_pct: tuple = DEFAULT_UNCERTAINTY_PCT
    limits_deg: tuple = DEFAULT_LIMITS_DEG
    runs_per_cell: int = 40
    seed: int = 2020
    worst_corner_evals: int = 48
    worst_corner_limit_deg: float = 30.0
    worst_corner_actuators: str = "ideal"

    def __post_init__(self):
        from ahv_analysis.baselines.registry import CONTROLLERS

        for label, values, pool in (("controllers", self.controllers, CONTROLLERS),
                                    ("actuators", self.actuators, ACTUATOR_MODELS)):
            if not values or not isinstance(values, tuple):
                raise MonteCarloError(f"{label} = {values!r} must be a non-empty tuple")
            unknown = [v for v in values if v not in pool]
            if unknown or len(set(values)) != len(values):
                raise MonteCarloError(f"{label} = {list(values)}: each once, from "
                                      f"{', '.join(pool)}")
        for label, values, lo, closed in (("uncertainty_pct", self.uncertainty_pct, 0.0, True),
                                          ("limits_deg", self.limits_deg, 0.0, False)):
            if not values or not isinstance(values, tuple) or len(set(values)) != len(values):
                raise MonteCarloError(f"{label} = {values!r} must be a non-empty tuple of "
                                      "distinct numbers")
            for v in values:
                ok = isinstance(v, (int, float)) and not isinstance(v, bool) \
                    and math.isfinite(v) and (v >= lo if closed else v > lo)
                if not ok or (label == "uncertainty_pct" and not v < 100.0):
                    rule = "in [0, 100)" if label == "uncertainty_pct" else "> 0"
                    raise MonteCarloError(f"{label}: {v!r} must be a finite number {rule}")
        for label, value, minimum in (("runs_per_cell", self.runs_per_cell, 1),
                                      ("seed", self.seed, 0),
                                      ("worst_corner_evals", self.worst_corner_evals, 0)):
            if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
                raise MonteCarloError(f"{label} = {value!r} must be an integer >= {minimum}")
        if 0 < self.worst_corner_evals < 10:
            raise MonteCarloError(f"worst_corner_evals = {self.worst_corner_evals!r}: a "
                                  "search needs at least 10 runs (or 0: no search)")
        if not (isinstance(self.worst_corner_limit_deg, (int, float))
                and math.isfinite(self.worst_corner_limit_deg)
                and self.worst_corner_limit_deg > 0):
            raise MonteCarloError(f"worst_corner_limit_deg = {self.worst_corner_limit_deg!r}"
                                  " must be a finite number > 0")
        if self.worst_corner_actuators not in ACTUATOR_MODELS:
            raise MonteCarloError(f"worst_corner_actuators = "
                                  f"{self.worst_corner_actuators!r}: use one of "
                                  f"{', '.join(ACTUATOR_MODELS)}")

    def to_dict(self):
        return {k: list(v) if isinstance(v, tuple) else v
                for k, v in dataclasses.asdict(self).items()}


def cell_id(controller, actuators, uncertainty_pct, limit_deg):
    """The name of a cell and of its folder: ``<controller>-<actuators>-u<pct>-L<deg>``."""
    return f"{controller}-{actuators}-u{uncertainty_pct:g}-L{limit_deg:g}"


def cell_scenario(base, actuators, uncertainty_pct, limit_deg):
    """The scenario of a cell: ``base`` with its actuators, uncertainty and limit."""
    changes = {"actuators": actuators, "surface_limit_deg": float(limit_deg),
               "limit_surfaces": actuators == "ideal"}
    if uncertainty_pct > 0.0:
        changes.update(uncertainty=uncertainty_pct / 100.0, nominal=False)
    else:
        changes.update(uncertainty=0.0, nominal=True)
    return base.replace(**changes)


def run_robustness_map(base, settings, *, out_dir, workers=2, scheduler=None,
                       resume=False, engine="fast", progress=True, connect_timeout=5.0):
    """Compute (or finish) a robustness map; write ``map.json``, figures and the page.

    Parameters
    ----------
    base : Scenario
        The scenario of every cell before its actuators, uncertainty and limit.
    settings : MapSettings
    out_dir : path-like
        Map folder; absent or empty unless ``resume``.
    workers : int, optional
        Worker processes of the one ``LocalCluster`` all cells share (ignored with
        ``scheduler``).
    scheduler : str, optional
        Address of a running Dask scheduler (``tcp://host:8786``).
    resume : bool, optional
        Keep the finished cells, runs and searches in ``out_dir`` and compute the rest;
        the settings and scenario must be the map's.
    engine : {"fast", "compiled-iosys", "reference", "auto"}, optional
        Simulator of the cells and searches (:mod:`ahv_analysis.simulation.engines`;
        the confirmation always flies the python-control path).
    progress : bool, optional
        Print one line per finished cell.
    connect_timeout : float, optional
        Seconds to wait for the scheduler [s].

    Returns
    -------
    dict
        The content of ``map.json``.

    Raises
    ------
    MonteCarloError
        Bad settings, a non-empty folder without ``resume``, or a resume with other
        settings.
    SchedulerError
        The scheduler cannot be reached or a task failed (finished cells stay).
    """
    if not isinstance(base, Scenario):
        raise TypeError(f"base must be a Scenario, got {type(base).__name__}")
    if not isinstance(settings, MapSettings):
        raise TypeError(f"settings must be MapSettings, got {type(settings).__name__}")
    engine = resolve_engine(engine)
    out = Path(out_dir)
    header = {"format": _FORMAT, "settings": settings.to_dict(), "engine": engine,
              "scenario": base.to_dict()}
    cells = [(c, a, u, lim) for c in settings.controllers for a in settings.actuators
             for u in settings.uncertainty_pct for lim in settings.limits_deg]
    # Every cell's scenario is checked before anything is written or started.
    for _, a, u, lim in cells:
        cell_scenario(base, a, u, lim)
    _check_folder(out, header, resume=resume)
    timing = _read_json(out / TIMING_FILE) or {"cells": {}, "worst_corner": {}}
    start = time.perf_counter()
    from distributed import LocalCluster
    import logging

    if engine in ("fast", "compiled-iosys"):
        _precompile(base, settings)
    cluster = None
    if scheduler is None:
        # Scheduler, workers and the scheduler's HTTP server all on loopback.
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                               host="127.0.0.1", dashboard_address=None,
                               scheduler_kwargs={"dashboard": False,
                                                 "dashboard_address": "127.0.0.1:0"},
                               silence_logs=logging.ERROR)
    address = scheduler or cluster.scheduler_address
    try:
        done = []
        for controller, act, pct, lim in cells:
            ident = cell_id(controller, act, pct, lim)
            t0 = time.perf_counter()
            table = _run_cell(base, controller, act, pct, lim, settings, out / "cells" / ident,
                              address=address, engine=engine,
                              connect_timeout=connect_timeout)
            cell = {"id": ident, "controller": controller, "actuators": act,
                    "uncertainty_pct": float(pct), "surface_limit_deg": float(lim)}
            cell.update(summarize_cell(table))
            done.append(cell)
            timing["cells"].setdefault(ident, 0.0)
            timing["cells"][ident] += time.perf_counter() - t0
            _write_json(out / MAP_FILE, dict(header, cells=done, worst_corner=[]))
            _write_json(out / TIMING_FILE, timing)
            if progress:
                print(f"cell {ident}: {cell['runs']} runs, held {cell['fraction_held']:.2f}, "
                      f"diverged {cell['fraction_diverged']:.2f}", flush=True)
        corners = []
        if settings.worst_corner_evals:
            corners = _worst_corners(out, base, settings, engine, address, connect_timeout,
                                     timing, progress)
            _write_json(out / TIMING_FILE, timing)
    finally:
        if cluster is not None:
            cluster.close()
    result = dict(header, cells=done, worst_corner=corners)
    _write_json(out / MAP_FILE, result)
    timing["sessions"] = timing.get("sessions", []) + [time.perf_counter() - start]
    _write_json(out / TIMING_FILE, timing)
    from ahv_analysis.reporting.map_report import write_map_report

    write_map_report(out, result, timing)
    return result


def summarize_cell(table):
    """The result keys of one cell (module table) from its runs (a DataFrame)."""
    runs = int(len(table))
    if runs == 0:
        raise MonteCarloError("a cell without runs cannot be summarised")

    def column(key):
        return np.array([np.nan if v is None else float(v) for v in table[key]], dtype=float)

    def flag(key):
        return np.array([bool(v) if v is not None and v == v else False
                         for v in table[key]])

    held_bounds = flag("all_bounds_held")
    at_limit = np.zeros(runs, dtype=bool)
    for key in ("time_at_position_limit_delta_c_s", "time_at_position_limit_delta_e_s",
                "time_at_rate_limit_delta_c_s", "time_at_rate_limit_delta_e_s"):
        at_limit |= np.nan_to_num(column(key), nan=0.0) > 0.0
    at_limit |= flag("surface_limit_exceeded")
    completed = np.array([s == "completed" for s in table["status"]])
    # a mission that did not complete is a failure whatever the bounds did
    mission = flag("mission_completed") if "mission_completed" in table else completed
    ratios = np.column_stack([column(k) for k in RATIO_KEYS])
    from ahv_analysis.reporting.probability import failure_flags, failure_probabilities

    out = {"runs": runs,
           "fraction_held": float(np.mean(held_bounds & ~at_limit & mission)),
           "fraction_mission_completed": float(np.mean(mission)),
           "fraction_bounds_held": float(np.mean(held_bounds)),
           "fraction_diverged": float(np.mean(~completed))}
    worst = _nanmax(ratios)
    out["worst_bound_margin"] = None if worst is None else 1.0 - worst
    for key in RATIO_KEYS:
        out[key.replace("max_ratio", "worst_ratio")] = _nanmax(column(key))
    out["worst_alpha_band_margin_deg"] = _nanmin(column("alpha_band_margin_deg"))
    out["worst_max_abs_delta_c_deg"] = _nanmax(column("max_abs_delta_c_deg"))
    out["worst_max_abs_delta_e_deg"] = _nanmax(column("max_abs_delta_e_deg"))
    out["max_time_at_position_limit_s"] = _nanmax(np.concatenate(
        [column("time_at_position_limit_delta_c_s"),
         column("time_at_position_limit_delta_e_s")]))
    out["max_time_at_rate_limit_s"] = _nanmax(np.concatenate(
        [column("time_at_rate_limit_delta_c_s"), column("time_at_rate_limit_delta_e_s")]))
    out["failure_probability"] = failure_probabilities(
        {kind: int(flags.sum()) for kind, flags in failure_flags(table).items()}, runs)
    return out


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
    ratios = [summary[k] for k in RATIO_KEYS if summary.get(k) is not None]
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


def _run_cell(base, controller, act, pct, lim, settings, folder, *, address, engine,
              connect_timeout):
    """The runs of one cell (computing what is missing) as a DataFrame."""
    import pandas as pd

    scenario = cell_scenario(base, act, pct, lim)
    if pct > 0.0:
        result = run_montecarlo(scenario, runs=settings.runs_per_cell, seed=settings.seed,
                                out_dir=folder, scheduler=address, resume=True,
                                engine=engine, progress=False, controller=controller,
                                connect_timeout=connect_timeout)
        return result.table
    # No uncertainty: every run would be the same, so the cell is one nominal run,
    # flown by the same task function as a study's runs.
    path = folder / "nominal.json"
    rows = _read_json(path)
    if rows is None:
        rows = run_chunk(scenario.to_dict(), [0], [int(run_seeds(settings.seed, 1)[0])],
                         engine, controller=controller)
        for row in rows:
            row.pop("worker_rss_mb", None)
        _write_json(path, rows)
    return pd.DataFrame(rows)


def _precompile(base, settings):
    """Generate and compile every closed-loop structure of the map once, here.

    The compiled modules are cached on disk, so the workers only load them.
    """
    from ahv_analysis.simulation.montecarlo import simulator

    for controller in settings.controllers:
        for act in settings.actuators:
            scenario = cell_scenario(base, act, 0.0, settings.limits_deg[0]).replace(
                duration=0.1, n_points=2)
            simulator("fast", controller)(scenario)


def _worst_corners(out, base, settings, engine, address, connect_timeout, timing,
                   progress):
    """Every worst corner of the map: searches in turn, confirmations as parallel tasks.

    A finished search is kept in ``worst_corner/<id>.search.json``, a confirmed corner
    in ``worst_corner/<id>.json``, so a resumed map redoes neither.
    """
    from distributed import Client

    folder = out / "worst_corner"
    keys = [(c, pct) for c in settings.controllers for pct in settings.uncertainty_pct
            if pct > 0.0]
    entries, pending = {}, {}
    with Client(address, timeout=f"{connect_timeout}s") as client:
        def map_function(f, xs):
            return gather_bounded(client, client.map(f, list(xs), pure=False),
                                  connect_timeout, what="a worst-corner search", out=out)

        for controller, pct in keys:
            ident = f"{controller}-u{pct:g}"
            done = _read_json(folder / f"{ident}.json")
            if done is not None:
                entries[ident] = done
                continue
            t0 = time.perf_counter()
            search = _read_json(folder / f"{ident}.search.json")
            if search is None:
                search = search_worst_corner(
                    base, controller, pct, limit_deg=settings.worst_corner_limit_deg,
                    actuators=settings.worst_corner_actuators,
                    evaluations=settings.worst_corner_evals, seed=settings.seed,
                    engine=engine, map_function=map_function)
                _write_json(folder / f"{ident}.search.json", search)
            timing["worst_corner"][ident] = timing["worst_corner"].get(ident, 0.0) \
                + time.perf_counter() - t0
            pending[ident] = client.submit(confirm_worst_corner, search, base, pure=False)
            if progress:
                print(f"worst corner {ident}: score {search['score']:.4f} after "
                      f"{search['evaluations']} runs", flush=True)
        for ident, future in pending.items():
            entries[ident], = gather_bounded(client, [future], connect_timeout,
                                             what=f"the confirmation {ident}", out=out)
            _write_json(folder / f"{ident}.json", entries[ident])
            if progress:
                print(f"worst corner {ident} on python-control: confirmed "
                      f"{entries[ident]['confirmed']}", flush=True)
    return [entries[f"{c}-u{pct:g}"] for c, pct in keys]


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
    ratios = [summary[k] for k in RATIO_KEYS if summary.get(k) is not None]
    out = {"completed": summary["completed"],
           "stop_time_s": None if summary["completed"] else summary["duration_s"],
           "bound_margin": 1.0 - max(ratios) if ratios else None,
           "all_bounds_held": summary["all_bounds_held"],
           "max_abs_delta_c_deg": summary["max_abs_delta_c_deg"],
           "max_abs_delta_e_deg": summary["max_abs_delta_e_deg"]}
    out.update({k: summary[k] for k in RATIO_KEYS})
    return out


def _check_folder(out, header, *, resume):
    from ahv_analysis.outputs import MARKER

    # The command's ownership marker (ahv_analysis.outputs.MARKER) is not map content.
    exists = out.exists() and any(p.name != MARKER for p in out.iterdir())
    if exists and not resume:
        raise MonteCarloError(f"out_dir = {str(out)!r} is not empty; pass resume=True "
                              "(--resume) to finish the map there, or choose a new folder")
    if exists:
        old = _read_json(out / MAP_FILE)
        if old is None:
            raise MonteCarloError(f"out_dir = {str(out)!r} holds no {MAP_FILE}: not a "
                                  "robustness map folder")
        for key in ("format", "settings", "engine", "scenario"):
            if old.get(key) != header[key]:
                raise MonteCarloError(f"{key} differs from the map's in {str(out)!r} "
                                      f"({old.get(key)!r} -> {header[key]!r}); resume needs "
                                      "the same settings")
    else:
        _write_json(out / MAP_FILE, dict(header, cells=[], worst_corner=[]))


def _nanmax(values):
    values = np.asarray(values, dtype=float)
    return None if np.all(np.isnan(values)) else float(np.nanmax(values))


def _nanmin(values):
    values = np.asarray(values, dtype=float)
    return None if np.all(np.isnan(values)) else float(np.nanmin(values))


def _read_json(path):
    path = Path(path)
    return json.loads(path.read_text()) if path.is_file() else None


def _write_json(path, data):
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(data, indent=2))
    os.replace(tmp, path)
