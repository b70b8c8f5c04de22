"""Rare failures: their probability by importance sampling over the coefficient draws.

The Monte Carlo study (:mod:`ahv_analysis.simulation.montecarlo`) draws each
perturbed coefficient ``c`` as ``c_nom (1 + x_g u)`` with ``u`` uniform on ``[-1, 1]``
and ``x_g`` the largest relative deviation of its group
(:func:`~ahv_analysis.model.parameters.perturb_parameters`, constant draws).  Here the
same draw is written on standard normal inputs ``z`` (one per perturbed coefficient,
in table order): ``u = 2 Phi(z) - 1``, ``Phi`` the standard normal distribution
function, so ``z ~ N(0, I)`` gives exactly the Monte Carlo's draws
(:func:`deviations_from_standard`, :func:`standard_from_seed`).

The failure probability ``P[g(z) < 0]`` is estimated by OpenTURNS
(``openturns.StandardSpaceCrossEntropyImportanceSampling``, the default ``method =
"cross-entropy"``, or ``openturns.SubsetSampling``, ``method = "subset"``): each level
flies ``samples_per_level`` draws, the level's threshold is the ``quantile_level``
quantile of their ``g`` (never below 0), and the next level's draws come from the
Gaussian fitted to the draws below it (cross entropy) or from Markov chains started at
them (subset); the last level is the one whose threshold is 0.  Why this method by
default, and its measured coverage, are in ``docs/guide-rare-events.md``.

The limit state (:func:`run_limit_state`): ``g`` is the robustness map's
:func:`~ahv_analysis.comparison.robustness_map.run_score` of the run flown on the fast
path: for a run that reached its duration, its smallest bound margin ``1 - max |e| /
beta`` over the four loops (at least +0.001, since the monitor stops a run at 0.999);
for a run that stopped early, ``min(margin, 0) - (1 - t_stop / T)``, below 0; -2 for a
run that could not start.  So ``g < 0`` is the failure kind ``diverged`` of
:func:`~ahv_analysis.reporting.probability.failure_flags` (the run did not reach its
duration: a bound reached, the solver failed, or it could not start), and the
intermediate levels follow the smallest bound margin down towards it.

Resume: every evaluated draw is kept in ``<out>/evaluations/level-<k>.npz`` (written
under a temporary name, then renamed) with its ``z`` and ``g``; the algorithm is
seeded, so a run started again in the same folder asks for the same draws in the
same order, reads the ones already flown and flies only the rest: its result is the
uninterrupted run's.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
from pathlib import Path

import numpy as np

__all__ = ["RareEventError", "METHODS", "RESULT_FILE", "LEVELS_FIGURE", "Draws",
           "draw_inputs", "deviations_from_standard", "standard_from_seed",
           "estimate_probability", "run_limit_state", "fly_draws", "deviated_set",
           "local_cluster", "run_rare_event",
           "write_levels_figure"]

#: The estimators: OpenTURNS class names by ``method``.
METHODS = {"cross-entropy": "StandardSpaceCrossEntropyImportanceSampling",
           "subset": "SubsetSampling"}
RESULT_FILE = "rare_event.json"
LEVELS_FIGURE = "levels.png"
EVALUATIONS = "evaluations"
_FORMAT = 1
# z = 0 for a coefficient means no deviation; a draw's u = 2 Phi(z) - 1 stays in
# (-1, 1): the Monte Carlo's uniform support, never beyond it.


class RareEventError(ValueError):
    """A rare-event estimate that cannot be made as asked (argument, folder, resume)."""


@dataclasses.dataclass(frozen=True)
class Draws:
    """The inputs of a scenario's coefficient draws.

    Attributes
    ----------
    keys : tuple of str
        The perturbed coefficients, in table order (one standard normal input each).
    fractions : tuple of float
        Each one's largest relative deviation ``x_g`` (its group's).
    """

    keys: tuple
    fractions: tuple

    @property
    def dimension(self):
        return len(self.keys)


def draw_inputs(scenario):
    """The :class:`Draws` of ``scenario`` (its uncertainty fractions, constant draws).

    Raises
    ------
    RareEventError
        No group perturbed, or time-varying draws (their four uniforms per coefficient
        are not mapped here).
    """
    from ahv_analysis.model.parameters import PERTURBABLE_GROUPS, load_parameters

    fractions = scenario.uncertainty_fractions()
    if not fractions:
        raise RareEventError(f"scenario uncertainty = {scenario.uncertainty!r} (nominal = "
                             f"{scenario.nominal!r}): a rare-event estimate needs "
                             "0 < uncertainty < 1 for at least one group")
    if scenario.time_varying:
        raise RareEventError("time_varying = True: the rare-event estimate maps the "
                             "constant draws only; set time_varying = False")
    pset = load_parameters(scenario.params)
    keys = [k for k, c in pset.coefficients.items()
            if c.group in PERTURBABLE_GROUPS and fractions.get(c.group, 0.0) > 0.0]
    return Draws(tuple(keys), tuple(float(fractions[pset.coefficients[k].group])
                                    for k in keys))


def deviations_from_standard(z, draws):
    """Relative deviations ``x_g (2 Phi(z) - 1)`` of a point ``z`` of the inputs.

    Returns
    -------
    dict
        Coefficient name to relative deviation ``c / c_nom - 1``.
    """
    from scipy.special import ndtr

    z = np.asarray(z, dtype=float)
    if z.shape != (draws.dimension,):
        raise RareEventError(f"z has shape {z.shape}; the draws have "
                             f"{draws.dimension} inputs")
    u = 2.0 * ndtr(z) - 1.0
    return {k: float(x * v) for k, x, v in zip(draws.keys, draws.fractions, u)}


def standard_from_seed(scenario, seed):
    """The standard normal point of the Monte Carlo draw with ``seed`` (for checks).

    ``perturb_parameters`` draws four uniforms per perturbable coefficient and uses the
    first for a constant draw; this returns ``Phi^-1((u + 1) / 2)`` of those.
    """
    from scipy.special import ndtri

    from ahv_analysis.model.parameters import PERTURBABLE_GROUPS, load_parameters

    draws = draw_inputs(scenario)
    rng = np.random.default_rng(int(seed))
    pset = load_parameters(scenario.params)
    first = {}
    for key, coef in pset.coefficients.items():
        if coef.group in PERTURBABLE_GROUPS:
            first[key] = rng.uniform(-1.0, 1.0, size=4)[0]
    return np.array([ndtri((first[k] + 1.0) / 2.0) for k in draws.keys])


# -- the estimator ------------------------------------------------------------------------

def estimate_probability(limit_state, dimension, *, samples_per_level=1000,
                         quantile_level=0.1, seed=2020, method="cross-entropy",
                         cache_dir=None, max_levels=12, stop_after_levels=None):
    """``P[g(z) < 0]`` for ``z ~ N(0, I_dimension)`` with OpenTURNS, resumable.

    Parameters
    ----------
    limit_state : callable
        ``limit_state(Z) -> g`` on an array ``(n, dimension)``, returning ``n`` values.
    dimension : int
        Number of standard normal inputs (>= 1).
    samples_per_level : int, optional
        Evaluations of ``g`` per level (>= 10).
    quantile_level : float, optional
        Fraction of a level's draws below its threshold, in ``(0, 0.5)``: the
        cross-entropy quantile level or the subset conditional probability.
    seed : int, optional
        Seed of OpenTURNS' random generator (>= 0).
    method : {"cross-entropy", "subset"}, optional
    cache_dir : path-like, optional
        Keep every evaluation there (``level-<k>.npz``) and read them back on a second
        call with the same settings: only missing draws are evaluated.
    max_levels : int, optional
        At most this many levels (>= 1); an estimate that needs more is refused.
    stop_after_levels : int, optional
        Stop (:class:`KeyboardInterrupt`) after this many levels were evaluated: an
        interruption, for tests of the resume.

    Returns
    -------
    dict
        ``probability``, ``ci_95`` (``p (1 -+ 1.96 cv)``, lower clipped at 0),
        ``coefficient_of_variation``, ``relative_half_width_95``, ``runs`` (evaluations
        of ``g``), ``evaluated`` (of them, evaluated in this call), ``levels`` (per
        level: ``threshold``, ``runs``, ``below``), ``method``, ``library``, ``seed``,
        ``samples_per_level``, ``quantile_level``; and ``inputs``/``values`` (every
        evaluated ``z`` and ``g``, arrays, for the caller).
    """
    import openturns as ot

    if method not in METHODS:
        raise RareEventError(f"method = {method!r} must be one of {', '.join(METHODS)}")
    for name, value, lo in (("dimension", dimension, 1), ("samples_per_level",
                                                           samples_per_level, 10),
                            ("seed", seed, 0), ("max_levels", max_levels, 1)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < lo:
            raise RareEventError(f"{name} = {value!r} must be an integer >= {lo}")
    if not (isinstance(quantile_level, (int, float)) and 0.0 < quantile_level < 0.5):
        raise RareEventError(f"quantile_level = {quantile_level!r} must be in (0, 0.5)")
    settings = {"format": _FORMAT, "method": method, "dimension": int(dimension),
                "samples_per_level": int(samples_per_level),
                "quantile_level": float(quantile_level), "seed": int(seed)}
    cache = _Cache(cache_dir, settings)
    log = {"levels": [], "evaluated": 0}

    def batch(X):
        Z = np.asarray(X, dtype=float)
        level = len(log["levels"])
        if level >= max_levels:
            raise RareEventError(f"the estimate needs more than max_levels = {max_levels} "
                                 "levels; raise it, or the samples per level")
        g, fresh = cache.values(level, Z, limit_state)
        g = np.asarray(g, dtype=float).reshape(-1)
        if g.shape != (Z.shape[0],) or not np.all(np.isfinite(g)):
            raise RareEventError("the limit state must return one finite value per draw")
        log["evaluated"] += fresh
        log["levels"].append((Z, g))
        if stop_after_levels is not None and len(log["levels"]) >= stop_after_levels:
            raise KeyboardInterrupt(f"stopped after {stop_after_levels} level(s)")
        return g.reshape(-1, 1)

    previous = ot.RandomGenerator.GetState()
    ot.RandomGenerator.SetSeed(int(seed))
    try:
        function = ot.PythonFunction(int(dimension), 1, func_sample=batch)
        event = ot.ThresholdEvent(ot.CompositeRandomVector(
            function, ot.RandomVector(ot.Normal(int(dimension)))), ot.Less(), 0.0)
        if method == "cross-entropy":
            algo = ot.StandardSpaceCrossEntropyImportanceSampling(event,
                                                                  float(quantile_level))
        else:
            algo = ot.SubsetSampling(event)
            algo.setConditionalProbability(float(quantile_level))
        algo.setMaximumOuterSampling(1)
        algo.setBlockSize(int(samples_per_level))
        try:
            algo.run()
        except Exception as exc:
            # OpenTURNS wraps an exception of the Python function in its own
            cause = exc.__context__ or exc.__cause__
            while cause is not None and not isinstance(cause, (RareEventError,
                                                               KeyboardInterrupt)):
                cause = cause.__context__ or cause.__cause__
            if cause is not None:
                raise cause from None
            raise
        result = algo.getResult()
        thresholds = [float(t) for t in algo.getThresholdPerStep()]
    finally:
        ot.RandomGenerator.SetState(previous)
    p = float(result.getProbabilityEstimate())
    cv = float(result.getCoefficientOfVariation()) if p > 0.0 else None
    half = None if cv is None else 1.959963984540054 * cv
    levels = []
    for k, (_, g) in enumerate(log["levels"]):
        threshold = thresholds[k] if k < len(thresholds) else 0.0
        levels.append({"level": k, "threshold": max(threshold, 0.0), "runs": int(g.size),
                       "below": int(np.sum(g < max(threshold, 0.0))),
                       "failing": int(np.sum(g < 0.0))})
    inputs = np.concatenate([Z for Z, _ in log["levels"]]) if log["levels"] else \
        np.zeros((0, dimension))
    values = np.concatenate([g for _, g in log["levels"]]) if log["levels"] else \
        np.zeros(0)
    return {"probability": p,
            "ci_95": None if half is None else [max(0.0, p * (1.0 - half)),
                                                p * (1.0 + half)],
            "coefficient_of_variation": cv, "relative_half_width_95": half,
            "runs": int(values.size), "evaluated": int(log["evaluated"]),
            "levels": levels, "method": method,
            "library": f"openturns {ot.__version__} {METHODS[method]}",
            "seed": int(seed), "samples_per_level": int(samples_per_level),
            "quantile_level": float(quantile_level), "inputs": inputs, "values": values}


class _Cache:
    """The evaluations of an estimate, one ``level-<k>.npz`` per level (or in memory)."""

    def __init__(self, folder, settings):
        self.folder = None if folder is None else Path(folder)
        if self.folder is None:
            return
        self.folder.mkdir(parents=True, exist_ok=True)
        path = self.folder / "settings.json"
        if path.is_file():
            old = json.loads(path.read_text())
            if old != settings:
                changed = sorted(k for k in set(old) | set(settings)
                                 if old.get(k) != settings.get(k))
                raise RareEventError(
                    f"{str(self.folder)!r} holds evaluations of other settings ("
                    + ", ".join(f"{k}: {old.get(k)!r} -> {settings.get(k)!r}"
                                for k in changed) + "); resume needs the same ones")
        else:
            _atomic_json(path, settings)

    def values(self, level, Z, limit_state):
        """``(g of Z, how many were evaluated now)``: cached rows read, others computed."""
        if self.folder is None:
            return limit_state(Z), Z.shape[0]
        path = self.folder / f"level-{level:02d}.npz"
        digest = hashlib.sha256(np.ascontiguousarray(Z).tobytes()).hexdigest()
        if path.is_file():
            with np.load(path) as data:
                if str(data["digest"]) == digest:
                    return np.array(data["g"]), 0
            raise RareEventError(f"{path}: its draws are not the ones this estimate asks "
                                 "for at that level (the folder was written by another "
                                 "version or settings)")
        g = np.asarray(limit_state(Z), dtype=float).reshape(-1)
        tmp = path.with_name(f".{path.stem}.tmp-{os.getpid()}.npz")
        np.savez(tmp, z=Z, g=g, digest=np.array(digest))
        os.replace(tmp, path)
        return g, Z.shape[0]


def _atomic_json(path, data):
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    tmp.write_text(json.dumps(data, indent=2))
    os.replace(tmp, path)


# -- the flights --------------------------------------------------------------------------

def deviated_set(nominal, deviations):
    """``nominal`` with each coefficient ``c`` of ``deviations`` at ``c (1 + d)``.

    The plant set of a draw, as ``perturb_parameters`` makes it from its deviations
    (``perturbation`` records them).
    """
    import dataclasses as _dc
    import types

    pset = nominal.with_overrides({k: nominal[k] * (1.0 + d) for k, d in deviations.items()},
                                  source="stated draw", name=f"{nominal.name}~draw")
    return _dc.replace(pset, nominal=nominal,
                       perturbation=types.MappingProxyType(dict(deviations)))


_PLANS: dict = {}


def run_limit_state(result):
    """``g`` of one flown run: the robustness map's ``run_score`` (module docstring).

    Parameters
    ----------
    result : RunResult or None
        The run (``None``: it could not start, ``g = -2``).
    """
    from ahv_analysis.comparison.worst_corner import run_score
    from ahv_analysis.metrics import RATIO_KEYS, run_metrics

    if result is None:
        return run_score(None, duration=1.0)
    summary = run_metrics(result, ("completed", "duration_s") + tuple(RATIO_KEYS.values()))
    return float(run_score(summary, duration=result.closed_loop.scenario.duration))


def fly_draws(scenario_fields, controller, draws, Z):
    """``g`` of each row of ``Z`` flown on the fast path (the task a worker runs).

    The study's compiled closed loop and its plan
    (:func:`~ahv_analysis.simulation.montecarlo.plan_study`) are made once per process;
    each draw's plant set is the nominal one with the deviations of
    :func:`deviations_from_standard`, flown with
    :func:`~ahv_analysis.simulation.run.fly_compiled` from its own trim.

    Returns
    -------
    list of float
    """
    from threadpoolctl import threadpool_limits

    from ahv_analysis.controllers.scenario import Scenario, parameter_sets
    from ahv_analysis.simulation.montecarlo import plan_study
    from ahv_analysis.simulation.run import fly_compiled

    token = json.dumps([scenario_fields, controller], sort_keys=True, default=str)
    if token not in _PLANS:
        _PLANS[token] = plan_study(scenario_fields, controller)
    plan, fast = _PLANS[token]
    scenario = Scenario(**scenario_fields)
    nominal = parameter_sets(scenario)[0]
    out = []
    with threadpool_limits(limits=1):
        for z in np.asarray(Z, dtype=float):
            deviations = deviations_from_standard(z, draws)
            try:
                pset = deviated_set(nominal, deviations)
                result = fly_compiled(fast, scenario, pset, base_params=plan.base_params,
                                      template=plan.x0, times=plan.times,
                                      monitor=plan.monitor)
            except (ValueError, RuntimeError, ArithmeticError, np.linalg.LinAlgError):
                result = None       # could not start (trim, initial error): g = -2
            out.append(run_limit_state(result))
    return out


def local_cluster(workers):
    """A ``LocalCluster`` of ``workers`` one-thread processes on loopback, no dashboard.

    With the Monte Carlo's settings
    (:data:`~ahv_analysis.simulation.montecarlo.LOCAL_CLUSTER_CONFIG`).
    """
    import dask
    from distributed import LocalCluster

    from ahv_analysis.simulation.montecarlo import LOCAL_CLUSTER_CONFIG

    with dask.config.set(LOCAL_CLUSTER_CONFIG):
        return LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                            host="127.0.0.1", dashboard_address=None,
                            scheduler_kwargs={"dashboard": False,
                                              "dashboard_address": "127.0.0.1:0"},
                            silence_logs=50)


def run_rare_event(scenario, out_dir, *, samples_per_level=1000, quantile_level=0.1,
                   seed=2020, method="cross-entropy", controller="tangent", workers=2,
                   scheduler=None, connect_timeout=10.0, max_levels=12,
                   progress=True):
    """Estimate the failure probability of ``scenario``'s draws, flying on Dask.

    Each level's draws are cut into tasks of about ``samples_per_level / (4 x
    workers)`` draws flown by :func:`fly_draws` on a ``LocalCluster`` of ``workers``
    processes on loopback (:data:`~ahv_analysis.simulation.montecarlo.LOCAL_CLUSTER_CONFIG`)
    or on the scheduler at ``scheduler``, every wait bounded
    (:func:`~ahv_analysis.simulation.montecarlo.gather_bounded`).  Writes
    ``<out_dir>/rare_event.json`` and ``levels.png``; the evaluations are kept in
    ``<out_dir>/evaluations`` so that a second call finishes an interrupted one.

    Returns
    -------
    dict
        The content of ``rare_event.json`` (``docs/guide-rare-events.md``).
    """
    import time

    from distributed import Client

    from ahv_analysis.simulation.montecarlo import gather_bounded, plan_study

    draws = draw_inputs(scenario)
    out = Path(out_dir)
    fields = scenario.to_dict()
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise RareEventError(f"workers = {workers!r} must be an integer >= 1")
    if not (isinstance(connect_timeout, (int, float)) and connect_timeout > 0):
        raise RareEventError(f"connect_timeout = {connect_timeout!r} must be a number of "
                             "seconds > 0")
    header = {"scenario": fields, "controller": controller, "keys": list(draws.keys),
              "fractions": list(draws.fractions)}
    head_path = out / EVALUATIONS / "flights.json"
    if head_path.is_file() and json.loads(head_path.read_text()) != header:
        raise RareEventError(f"{str(out)!r} holds evaluations of another scenario or "
                             "controller; resume needs the same ones")
    t0 = time.perf_counter()
    plan_study(fields, controller)          # compiled (or read from the cache) here once
    cluster = None if scheduler is not None else local_cluster(workers)
    try:
        with Client(cluster or scheduler, timeout=f"{connect_timeout}s") as client:
            client.wait_for_workers(1, timeout=connect_timeout)
            slots = max(1, sum(client.nthreads().values()))

            def limit_state(Z):
                size = max(1, math.ceil(len(Z) / (4 * slots)))
                parts = [Z[i:i + size] for i in range(0, len(Z), size)]
                futures = [client.submit(fly_draws, fields, controller, draws, part,
                                         pure=False) for part in parts]
                values = gather_bounded(client, futures, connect_timeout,
                                        what="a rare-event level", out=out)
                g = np.concatenate([np.asarray(v, dtype=float) for v in values])
                if progress:
                    print(f"rare-event: level of {len(Z)} runs flown, "
                          f"{int(np.sum(g < 0))} failing", flush=True)
                return g

            (out / EVALUATIONS).mkdir(parents=True, exist_ok=True)
            _atomic_json(head_path, header)
            estimate = estimate_probability(limit_state, draws.dimension,
                                            samples_per_level=samples_per_level,
                                            quantile_level=quantile_level, seed=seed,
                                            method=method, cache_dir=out / EVALUATIONS,
                                            max_levels=max_levels)
    finally:
        if cluster is not None:
            cluster.close()
    inputs, values = estimate.pop("inputs"), estimate.pop("values")
    failing = [{"g": float(g), "deviations": deviations_from_standard(z, draws),
                "z": [float(v) for v in z]}
               for z, g in sorted(zip(inputs, values), key=lambda p: p[1]) if g < 0.0]
    report = dict(estimate, failing_draws=failing, failing_runs=len(failing),
                  limit_state="run_score < 0 (run_score of the robustness map: the run "
                              "did not reach its duration; failure kind diverged)",
                  uncertainty=scenario.uncertainty_fractions(), controller=controller,
                  engine="fast", scenario=fields, inputs=list(draws.keys),
                  wall_time_s=time.perf_counter() - t0)
    from ahv_analysis.outputs import atomic_write_text, finite_or_null

    atomic_write_text(out / RESULT_FILE, json.dumps(finite_or_null(report)[0], indent=2))
    write_levels_figure(out, report, inputs, values)
    return report


def write_levels_figure(out_dir, report, inputs, values):
    """``levels.png``: each level's ``g`` of its draws, sorted, with its threshold."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ahv_analysis.outputs import atomic_savefig

    fig, ax = plt.subplots(figsize=(7.0, 4.2))
    start = 0
    for level in report["levels"]:
        g = np.sort(values[start:start + level["runs"]])
        start += level["runs"]
        frac = (np.arange(g.size) + 0.5) / g.size
        line, = ax.plot(frac, g, lw=1.2, label=f"level {level['level']}: threshold "
                        f"{level['threshold']:.3g}")
        ax.axhline(level["threshold"], color=line.get_color(), lw=0.8, ls="--")
    ax.axhline(0.0, color="k", lw=1.0)
    ax.set_xscale("log")
    ax.set_xlabel("fraction of the level's draws (sorted by g)")
    ax.set_ylabel("g = run_score (< 0: failure)")
    ax.set_ylim(max(-2.1, float(np.min(values)) - 0.05) if values.size else -1, 1.0)
    ax.set_title(f"{report['method']}: P = {report['probability']:.3g} in "
                 f"{report['runs']} runs")
    ax.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    atomic_savefig(fig, Path(out_dir) / LEVELS_FIGURE, dpi=120)
    plt.close(fig)
