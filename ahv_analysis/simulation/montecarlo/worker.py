"""The Monte Carlo worker: one chunk of a study's runs flown in one process, as result rows.

:func:`run_chunk` is the task a Dask worker executes.  On the fast path it flies each
run on plain arrays from the study's :class:`StudyPlan`
(:func:`ahv_analysis.simulation.run.fly_compiled`), building no python-control
object; on the other engines each run is :func:`ahv_analysis.simulation.run.fly`.
A run that cannot start is a row too (``status = "error"``, its draw recorded).
"""

from __future__ import annotations

import dataclasses
import functools
import json
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import psutil
from threadpoolctl import threadpool_limits

from ahv_analysis.controllers.scenario import Scenario, parameter_sets
from ahv_analysis.metrics import run_metrics
from ahv_analysis.simulation import engines as _engines
from ahv_analysis.simulation import run as _run
from ahv_analysis.simulation.errors import MonteCarloError
from ahv_analysis.simulation.montecarlo.store import METRIC_COLUMNS, _perturbed_keys

if TYPE_CHECKING:
    pass

__all__ = ["StudyPlan", "plan_study", "run_chunk", "resolve_engine", "simulator",
           "ENGINES"]

#: The engines a study's runs are flown with (``auto`` resolved):
#: :data:`ahv_analysis.simulation.engines.RESOLVED`.
ENGINES = _engines.RESOLVED


def resolve_engine(engine: str = "auto") -> str:
    """:func:`~ahv_analysis.simulation.engines.resolve_engine` with :class:`MonteCarloError`.

    Parameters
    ----------
    engine : {"auto", "fast", "compiled-iosys", "reference"}
        ``auto`` is ``fast`` when :mod:`ahv_analysis.simulation.fast` imports, else
        ``reference`` (the python-control path); ``compiled-iosys`` is python-control
        over the compiled closed loop (:mod:`ahv_analysis.simulation.engines`).

    Returns
    -------
    str
        A name of :data:`ENGINES`.
    """
    if engine not in _engines.ENGINES:
        names = [repr(n) for n in _engines.ENGINES]
        raise MonteCarloError(f"engine = {engine!r} must be {', '.join(names[:-1])} or "
                              f"{names[-1]}")
    try:
        return _engines.resolve_engine(engine)
    except ValueError as exc:
        raise MonteCarloError(str(exc)) from exc


def simulator(engine, controller="tangent"):
    """The function ``scenario -> RunResult`` of a resolved engine name.

    :func:`ahv_analysis.simulation.run.fly` with ``engine`` and ``controller`` (a name
    of :mod:`ahv_analysis.baselines.registry`, default the paper's ``tangent``, flown
    through its registry entry like every other, with its bound-monitor setting).
    """
    if engine not in ENGINES:
        raise MonteCarloError(f"engine = {engine!r} must be one of {', '.join(ENGINES)}")
    return functools.partial(_run.fly, engine=engine, controller=controller)


@dataclasses.dataclass(frozen=True)
class StudyPlan:
    """What every fast-path run of a study shares, as plain data (see :func:`plan_study`).

    A worker needs nothing else to fly a run besides the run's seed: the compiled
    module (installed by :class:`~ahv_analysis.simulation.fast.shipping.ShipModule`, or
    compiled by the worker itself when it was not shipped), this plan, and the
    nominal parameter set it reads once per task.

    Attributes
    ----------
    key : str
        Cache key of the compiled module (``closed_loop_<hash>``).
    base_params : dict
        Every entry of the parameter vector for the study's closed loop; each run
        overwrites the plant's entries with its draw.
    x0 : ndarray
        Initial state: the trim of the nominal model, the same for every run.
    times : ndarray
        Sample times [s].
    rtol, atol : float
        Tolerances.
    choking : str or float
        The scenario's choking setting, as ``build_closed_loop`` reads it.
    surface_limit_deg : float
        The scenario's deflection limit [deg].
    surface_rate_limit_deg_s : float
        The scenario's actuator rate limit [deg/s].
    monitor : bool
        The runs stop at the bounds (the controller's setting).
    """

    key: str
    base_params: dict
    x0: np.ndarray
    times: np.ndarray
    rtol: float
    atol: float
    choking: object
    surface_limit_deg: float
    surface_rate_limit_deg_s: float = 60.0
    monitor: bool = True


def plan_study(scenario_fields, controller="tangent"):
    """The :class:`StudyPlan` of a scenario and its compiled closed loop.

    Builds the python-control closed loop once (its trim, its parameters) and compiles
    it (:func:`~ahv_analysis.simulation.fast.compile_closed_loop`: generated from the
    interconnection, or read from the cache; numba compiles at the first call).

    Parameters
    ----------
    scenario_fields : dict
        :meth:`Scenario.to_dict` of the study's scenario.
    controller : str, optional
        The controller of the runs (:func:`simulator`): its replacement blocks are
        compiled, with its bound-monitor setting.

    Returns
    -------
    tuple
        ``(StudyPlan, FastSystem)``.
    """
    from ahv_analysis.baselines.registry import get_controller
    from ahv_analysis.simulation.fast import compile_closed_loop

    scenario = Scenario(**scenario_fields)
    cl = _run.run_loop(scenario, controller=controller)
    monitor = get_controller(controller).monitored
    fast = compile_closed_loop(cl.system, monitor=monitor)
    plan = StudyPlan(
        key=Path(fast.source).stem,
        base_params={k: cl.system.params[k] for k in fast.param_names},
        x0=np.array(cl.x0, dtype=float),
        times=np.linspace(0.0, scenario.duration, scenario.n_points),
        rtol=scenario.rtol, atol=scenario.atol,
        choking=scenario.choking_model,
        surface_limit_deg=float(scenario.surface_limit_deg),
        surface_rate_limit_deg_s=float(scenario.surface_rate_limit_deg_s), monitor=monitor)
    return plan, fast


def run_chunk(scenario_fields, runs, seeds, engine, plan=None, controller="tangent",
              run_check=None):
    """Simulate runs of a study in one process (the task each worker executes).

    On the fast path the runs are flown on plain arrays: per run, the coefficient draw
    and its parameter vector, the compiled integration from the nominal trim, and the
    the run metrics of :mod:`ahv_analysis.metrics` on its trajectory (every accepted step
    and the dense output); no python-control object is built.  The numbers are those of
    :func:`~ahv_analysis.simulation.fast.simulate_fast` on the run's scenario.

    Parameters
    ----------
    scenario_fields : dict
        :meth:`Scenario.to_dict` of the study's scenario (plain data).
    runs, seeds : list of int
        Run indices and their draw seeds (:func:`run_seeds`).
    engine : str
        One of :data:`ENGINES`.
    plan : StudyPlan, optional
        The study's plan (fast path); made here when not given.  The compiled module
        is the one installed under ``plan.key`` in this process, if any.
    controller : str, optional
        Controller of the runs (see :func:`simulator`).
    run_check : callable, optional
        ``run_check(result) -> dict`` of the hypothesis columns, called on each run flown.

    Returns
    -------
    list of dict
        One row per run, keys of :func:`result_columns`.
    """
    base = Scenario(**scenario_fields)
    keys = _perturbed_keys(base.params)
    process = psutil.Process()
    # One BLAS thread per task: the reference path's Radau factorizes small matrices,
    # where the BLAS thread count changes the rounding and with it the step sequence;
    # single-threaded, a run gives the same numbers in any worker, thread or process.
    with threadpool_limits(limits=1):
        if engine == "fast":
            plan, fast = _fast_plan(scenario_fields, plan, controller)
            return [_fly_one(base, fast, plan, keys, process, run, seed, run_check)
                    for run, seed in zip(runs, seeds)]
        simulate = simulator(engine, controller)
        return [_run_one(base, simulate, keys, process, run, seed, engine, run_check)
                for run, seed in zip(runs, seeds)]


_PLANS = {}


def _fast_plan(scenario_fields, plan, controller="tangent"):
    """The plan and compiled module of a task: shipped ones first, else made here."""
    from ahv_analysis.simulation.fast.shipping import installed

    if plan is not None:
        fast = installed(plan.key)
        if fast is not None:
            return plan, fast
    token = json.dumps([scenario_fields, controller], sort_keys=True, default=str)
    if token not in _PLANS:
        _PLANS[token] = plan_study(scenario_fields, controller)
    made, fast = _PLANS[token]
    if plan is not None and made.key != plan.key:
        raise MonteCarloError(f"the compiled module here ({made.key}) is not the study's "
                              f"({plan.key}): the worker's ahv_analysis differs from the "
                              "client's")
    return plan or made, fast


def _fly_one(base, fast, plan, keys, process, run, seed, run_check=None):
    """One fast-path run of a chunk as a result row, on plain arrays."""
    row = {"run": int(run), "seed": int(seed), "engine": "fast"}
    # Drawn as the closed loop draws it (every group of the scenario, its choke_scale).
    pset = parameter_sets(base, seed=int(seed))[1]
    try:
        # The run starts where its own plant is (Scenario.start): the draw's trim.
        result = _run.fly_compiled(fast, base, pset, base_params=plan.base_params,
                                   template=plan.x0, times=plan.times,
                                   monitor=plan.monitor)
    except (ValueError, RuntimeError, ArithmeticError, np.linalg.LinAlgError) as exc:
        row.update(status="error", diagnostic=f"{type(exc).__name__}: {exc}",
                   stop_time_s=0.0, wall_time_s=0.0)
    else:
        # The metrics read the run's trajectory (every accepted step and the dense
        # output), its scenario and the plant's Phi_cool: no python-control object.
        row.update(_outcome_columns(result.completed, result.diagnostic,
                                    result.wall_time_s, run_metrics(result, METRIC_COLUMNS)))
        row.update(run_check(result) if run_check else {})
    row.update(_perturbation_columns(pset, keys))
    row["worker_rss_mb"] = process.memory_info().rss / 2 ** 20
    return row


def _run_one(base, simulate, keys, process, run, seed, engine, run_check=None):
    """One run of a chunk as a result row (a run that cannot start is a row too)."""
    scenario = base.replace(seed=int(seed))
    row = {"run": int(run), "seed": int(seed), "engine": engine}
    try:
        result = simulate(scenario)
    except (ValueError, RuntimeError, ArithmeticError, np.linalg.LinAlgError) as exc:
        # The run could not start (trim, an initial error outside its bound); its
        # draw is still recorded so the study says which perturbation did this.
        row.update(status="error", diagnostic=f"{type(exc).__name__}: {exc}",
                   stop_time_s=0.0, wall_time_s=0.0)
        row.update(_draw_columns(base, seed, keys))
    else:
        row.update(_result_row(result, keys))
        row.update(run_check(result) if run_check else {})
    row["worker_rss_mb"] = process.memory_info().rss / 2 ** 20
    return row


def _result_row(result, keys):
    row = _outcome_columns(result.completed, result.diagnostic, result.wall_time_s,
                           run_metrics(result, METRIC_COLUMNS))
    row.update(_perturbation_columns(result.closed_loop.plant_set, keys))
    return row


def _outcome_columns(completed, diag, wall_time_s, summary):
    row = {
        "status": "completed" if completed else "stopped",
        "stop_time_s": None if diag is None else diag.get("time"),
        "stop_loop": None if diag is None else diag.get("loop"),
        "diagnostic": None if diag is None else diag.get("message"),
        "wall_time_s": float(wall_time_s),
    }
    row.update({k: summary.get(k) for k in METRIC_COLUMNS})
    return row


def _draw_columns(scenario, seed, keys):
    pset = parameter_sets(scenario, seed=int(seed))[1]
    return _perturbation_columns(pset, keys)


def _perturbation_columns(pset, keys):
    row = {}
    for k in keys:
        amp, freq, phase = pset.variation.get(k, (0.0, 0.0, 0.0))
        row[f"d_{k}"] = float(pset.perturbation.get(k, 0.0))
        row[f"tv_amp_{k}"] = float(amp)
        row[f"tv_freq_{k}"] = float(freq)
        row[f"tv_phase_{k}"] = float(phase)
    return row
