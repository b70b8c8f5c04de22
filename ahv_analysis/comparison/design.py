"""The design search of ``ahv-analysis design``: a variant's free parameters for real actuators.

For one variant (:data:`~ahv_analysis.baselines.designed.VARIANTS`) the search looks
for the free parameters (Scenario fields) that maximise the fraction of runs that
hold every bound, complete the mission and never reach a position or rate limit
(the ``fraction_held`` of :func:`~ahv_analysis.comparison.robustness_map.summarize_cell`),
averaged over the cells; a thousandth of the peak elevator deflection over 30° breaks
ties towards gentler designs.

* Optimiser: SciPy's :func:`scipy.optimize.differential_evolution` on the unit cube
  of the log-scaled parameters (``seed``, ``updating="deferred"``, ``polish=False``).
  Chosen over optuna and nevergrad because it is already a dependency, a generation is
  one batch of independent evaluations (its ``workers`` map sends a whole population
  to the cluster at once), and with a seed it is deterministic, so a resumed search
  replays the same populations.  The objective is a fraction of a few runs: a
  population-based search copes with its plateaus, where a gradient polish would not.
* Evaluations: every candidate's cells run as tasks of
  :func:`~ahv_analysis.simulation.montecarlo.run_chunk` on the fast path, on the Dask
  cluster the Monte Carlo uses (a ``LocalCluster`` on loopback with
  :data:`~ahv_analysis.simulation.montecarlo.LOCAL_CLUSTER_CONFIG`, or ``scheduler``),
  gathered with :func:`~ahv_analysis.simulation.montecarlo.gather_bounded`; the draws
  of a cell are :func:`~ahv_analysis.simulation.montecarlo.run_seeds` of the seed, the
  same for every candidate.
* Resumable: each evaluation is appended to ``evaluations.jsonl`` in the output folder
  as it finishes; a resumed search replays the optimiser from its seed and takes the
  evaluations it finds there instead of flying them again, so it ends on the same
  ``design.json``.

The page ``docs/guide-design.md`` describes the keys of ``design.json``.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import math
import time
from pathlib import Path

import numpy as np

from ahv_analysis.baselines.designed import (SEARCHED, VARIANTS, designed_scenario,
                                             parameters_from_vector)
from ahv_analysis.outputs import atomic_savefig, atomic_write_text, finite_or_null

__all__ = ["DesignSettings", "DEFAULT_CELLS", "QUICK", "EVALUATIONS_FILE", "DESIGN_FILE",
           "run_design", "cell_key", "variant_ops"]

EVALUATIONS_FILE = "evaluations.jsonl"
DESIGN_FILE = "design.json"
#: The default cells: ±20 % uncertainty, ±30°, second-order servos at their defaults and
#: the FER lag.
DEFAULT_CELLS = ((20.0, 30.0),)
#: ``--quick``: a small population over few generations, few runs per evaluation.
QUICK = {"runs_per_evaluation": 6, "popsize": 3, "maxiter": 2, "final_runs": 20}
_TIE_BREAK = 1e-3


@dataclasses.dataclass(frozen=True)
class DesignSettings:
    """What a design search does (all of it recorded in ``design.json``).

    Attributes
    ----------
    variant : str
        A key of :data:`~ahv_analysis.baselines.designed.VARIANTS`.
    cells : tuple of (float, float)
        ``(uncertainty [percent], surface limit [deg])`` per cell, second-order servos.
    runs_per_evaluation : int
        Runs per cell for one candidate.
    popsize, maxiter : int
        :func:`scipy.optimize.differential_evolution`'s population multiplier and
        generations.
    final_runs : int
        Runs per cell for the chosen design's ``fraction_held``.
    seed : int
        Seed of the optimiser and of the draws.
    certify : bool
        Re-certify the chosen design's λ chain (variant ``tangent``).
    """

    variant: str = "tangent"
    cells: tuple = DEFAULT_CELLS
    runs_per_evaluation: int = 20
    popsize: int = 6
    maxiter: int = 8
    final_runs: int = 200
    seed: int = 2020
    certify: bool = True

    def __post_init__(self):
        if self.variant not in VARIANTS:
            raise ValueError(f"variant = {self.variant!r} is unknown; known: "
                             f"{', '.join(VARIANTS)}")
        for name in ("runs_per_evaluation", "popsize", "maxiter", "final_runs"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"{name} = {value!r} must be an integer >= 1")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ValueError(f"seed = {self.seed!r} must be an integer >= 0")
        if not self.cells:
            raise ValueError("cells: give at least one (uncertainty_pct, limit_deg) cell")
        for pct, lim in self.cells:
            if not (0.0 < pct < 100.0):
                raise ValueError(f"cell uncertainty {pct!r} % must lie in (0, 100)")
            if not (0.0 < lim <= 90.0):
                raise ValueError(f"cell surface limit {lim!r} deg must lie in (0, 90]")

    def to_dict(self):
        out = dataclasses.asdict(self)
        out["cells"] = [list(c) for c in self.cells]
        return out


def cell_key(pct, lim):
    """The name of a cell in ``fraction_held``: ``second-order-u20-l30``."""
    return f"second-order-u{pct:g}-l{lim:g}"


def variant_ops(variant, scenario):
    """Operations of one control evaluation of ``variant`` at ``scenario`` (complexity measure)."""
    from ahv_analysis.baselines.registry import get_controller
    from ahv_analysis.comparison.complexity import measure_complexity, sum_complexities

    forms = get_controller(SEARCHED[variant]).forms(scenario)
    return sum_complexities([measure_complexity(f, timing=False)
                             for f in forms.values()])["operations"]


def run_design(base, settings, *, out_dir, workers=2, scheduler=None, resume=False,
               connect_timeout=5.0, progress=True):
    """Search ``settings.variant``'s free parameters; write ``design.json``, the figure, the page.

    Parameters
    ----------
    base : Scenario
        The scenario of every cell before its uncertainty, limit and actuators.
    settings : DesignSettings
    out_dir : path-like
        The folder (held by the caller, :func:`ahv_analysis.outputs.hold_study_folder`).
    workers : int, optional
        Worker processes of the ``LocalCluster`` (ignored with ``scheduler``).
    scheduler : str, optional
        Address of a running Dask scheduler.
    resume : bool, optional
        Take the evaluations of ``evaluations.jsonl`` in ``out_dir`` (same settings).
    connect_timeout : float, optional
        Seconds to wait for the scheduler or for a worker [s].
    progress : bool, optional
        One line per generation.

    Returns
    -------
    dict
        The content of ``design.json``.
    """
    from scipy.optimize import differential_evolution

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    header = {"settings": settings.to_dict(), "scenario": base.to_dict()}
    cache = _read_cache(out, header, resume=resume)
    free = VARIANTS[settings.variant]
    started = time.perf_counter()
    with _cluster(workers, scheduler, connect_timeout) as client:
        def evaluate_all(points, runs):
            return _evaluate(client, base, settings, points, runs, cache, out,
                             connect_timeout)

        generations = []

        def population_map(func, xs):
            xs = [np.asarray(x, dtype=float) for x in xs]
            values = [e["objective"] for e in evaluate_all(xs, settings.runs_per_evaluation)]
            generations.append(min(values))
            if progress:
                print(f"design {settings.variant}: evaluation batch {len(generations)}, "
                      f"{len(xs)} candidates, best objective {min(values):.4f}", flush=True)
            return values

        paper_u = _paper_point(base, free)
        paper_eval, = evaluate_all([paper_u], settings.runs_per_evaluation)
        result = differential_evolution(
            _unused_objective, [(0.0, 1.0)] * len(free), seed=settings.seed,
            popsize=settings.popsize, maxiter=settings.maxiter, updating="deferred",
            workers=population_map, polish=False, init="latinhypercube", tol=0.0)
        best, = evaluate_all([result.x], settings.runs_per_evaluation)
        final, = evaluate_all([result.x], settings.final_runs)
    parameters = best["parameters"]
    scenario = designed_scenario(base, settings.variant, parameters)
    design = {
        "variant": settings.variant,
        "controller": SEARCHED[settings.variant],
        "parameters": dict(designed_scenario_fields(base, settings.variant, parameters)),
        "objective": best["objective"],
        "fraction_held": final["fraction_held"],
        "runs_per_cell": settings.final_runs,
        "ops": variant_ops(settings.variant, scenario),
        "peak_abs_delta_e_deg": final["peak_abs_delta_e_deg"],
        "certified": _certified(settings, scenario),
        "paper": {"parameters": paper_eval["parameters"],
                  "fraction_held": paper_eval["fraction_held"],
                  "peak_abs_delta_e_deg": paper_eval["peak_abs_delta_e_deg"]},
        "evaluations": len(cache),
        "optimiser": {"name": "scipy.optimize.differential_evolution",
                      "nfev": int(result.nfev), "nit": int(result.nit),
                      "seed": settings.seed},
        **header,
    }
    _write_outputs(out, design, cache)
    # Wall time apart, so that a resumed search writes the same design.json.
    atomic_write_text(out / "timing.json", json.dumps(
        {"wall_time_s": time.perf_counter() - started, "workers": workers,
         "scheduler": scheduler}, indent=2))
    return design


def designed_scenario_fields(base, variant, parameters):
    """The Scenario fields a design sets (free and tied), with their values."""
    scenario = designed_scenario(base, variant, parameters)
    fields = dict(parameters)
    from ahv_analysis.baselines.designed import TIED

    for field, (source, _) in TIED.items():
        if source in parameters:
            fields[field] = getattr(scenario, field)
    return fields


def _unused_objective(x):
    # differential_evolution requires a callable; every evaluation goes through its
    # workers map (population_map), which sends the population to the cluster.
    raise RuntimeError("the design objective is evaluated through the workers map")


def _paper_point(base, free):
    """The unit-cube point of the scenario's own values (clipped to the box)."""
    u = []
    for p in free:
        v = getattr(base, p.field)
        u.append(min(1.0, max(0.0, (math.log(v) - math.log(p.low))
                              / (math.log(p.high) - math.log(p.low)))))
    return np.array(u)


def _evaluate(client, base, settings, points, runs, cache, out, patience):
    """Evaluations of ``points`` (cached ones taken, the rest flown on the cluster)."""
    from ahv_analysis.comparison.robustness_map import cell_scenario, summarize_cell
    from ahv_analysis.simulation.montecarlo import gather_bounded, run_chunk, run_seeds

    import pandas as pd

    controller = SEARCHED[settings.variant]
    seeds = [int(s) for s in run_seeds(settings.seed, runs)]
    keyed = []
    for u in points:
        parameters = parameters_from_vector(settings.variant, u)
        keyed.append((_key(parameters, runs), parameters))
    todo = {}
    for key, parameters in keyed:
        if key in cache or key in todo:
            continue
        try:
            scenario = designed_scenario(base, settings.variant, parameters)
        except ValueError as exc:
            # A candidate the scenario refuses (an initial error outside a bound)
            # holds nothing.
            cache[key] = _record(parameters, runs, None, reason=str(exc)[:300])
            _append(out, cache[key])
            continue
        tasks = []
        for pct, lim in settings.cells:
            fields = cell_scenario(scenario, "second-order", pct, lim).to_dict()
            tasks.append(client.submit(run_chunk, fields, list(range(runs)), seeds,
                                       "fast", None, controller, pure=False))
        todo[key] = (parameters, tasks)
    for key, (parameters, tasks) in todo.items():
        tables = gather_bounded(client, tasks, patience, what="a design evaluation",
                                out=out)
        cells = {}
        peak = 0.0
        for (pct, lim), rows in zip(settings.cells, tables):
            frame = pd.DataFrame(rows)
            cells[cell_key(pct, lim)] = summarize_cell(frame)["fraction_held"]
            values = [r.get("max_abs_delta_e_deg") for r in rows]
            values = [float(v) for v in values if v is not None and math.isfinite(v)]
            peak = max([peak] + values)
        cache[key] = _record(parameters, runs, cells, peak=peak)
        _append(out, cache[key])
    return [cache[key] for key, _ in keyed]


def _record(parameters, runs, cells, *, peak=None, reason=None):
    if cells is None:
        return {"parameters": parameters, "runs": runs, "fraction_held": None,
                "peak_abs_delta_e_deg": None, "objective": 1.0, "refused": reason}
    mean = float(np.mean(list(cells.values())))
    return {"parameters": parameters, "runs": runs, "fraction_held": cells,
            "peak_abs_delta_e_deg": peak,
            "objective": -mean + _TIE_BREAK * min(peak, 90.0) / 30.0}


def _key(parameters, runs):
    return json.dumps([parameters, runs], sort_keys=True)


def _read_cache(out, header, *, resume):
    path = out / EVALUATIONS_FILE
    head = out / "search.json"
    if not resume or not path.is_file():
        atomic_write_text(head, json.dumps(header, indent=2, sort_keys=True))
        atomic_write_text(path, "")
        return {}
    saved = json.loads(head.read_text()) if head.is_file() else None
    if saved != json.loads(json.dumps(header)):
        raise ValueError(f"--resume: the search in {str(out)!r} has other settings or "
                         "another scenario; start a new one (--force) or give the same")
    cache = {}
    for line in path.read_text().splitlines():
        if not line.strip():
            continue
        try:
            entry = json.loads(line)
        except json.JSONDecodeError:
            break          # a line cut by an interruption: flown again
        cache[_key(entry["parameters"], entry["runs"])] = entry
    return cache


def _append(out, entry):
    # One line per evaluation, flushed as it finishes: what an interruption can lose
    # is the evaluation under way (a cut last line is dropped on resume).
    with open(out / EVALUATIONS_FILE, "a") as f:
        f.write(json.dumps(finite_or_null(entry)[0], sort_keys=True) + "\n")


def _certified(settings, scenario):
    if settings.variant != "tangent":
        return {"value": None, "reason": "the auxiliary system changes the error dynamics "
                "(54)-(56) the paper's lambda chain bounds; no chain of its own is derived "
                "(docs/guide-design.md)"}
    if not settings.certify:
        return {"value": None, "reason": "not asked (--no-certify)"}
    from ahv_analysis.certify import certify, default_envelope

    env = default_envelope()
    fields = {f: getattr(scenario, f) for f in ("k_Q", "k_alpha", "beta_alpha_w0_deg",
                                               "beta_alpha_winf_deg", "beta_Q_w0_deg",
                                               "beta_Q_winf_deg")}
    try:
        cert = certify(env.replace(scenario=dict(env.scenario, **fields)))
    except (ValueError, ArithmeticError) as exc:
        return {"value": None, "reason": f"certify refused: {str(exc)[:300]}"}
    return {"value": finite_or_null(cert.summary())[0], "reason": None}


class _cluster:
    """A client of the Monte Carlo's kind of cluster (loopback), or of ``scheduler``."""

    def __init__(self, workers, scheduler, timeout):
        self.workers, self.scheduler, self.timeout = workers, scheduler, timeout
        self.cluster = self.client = None

    def __enter__(self):
        import dask
        from distributed import Client, LocalCluster

        from ahv_analysis.simulation.montecarlo import LOCAL_CLUSTER_CONFIG

        if self.scheduler is None:
            with dask.config.set(LOCAL_CLUSTER_CONFIG):
                self.cluster = LocalCluster(
                    n_workers=self.workers, threads_per_worker=1, processes=True,
                    host="127.0.0.1", dashboard_address=None,
                    scheduler_kwargs={"dashboard": False,
                                      "dashboard_address": "127.0.0.1:0"},
                    silence_logs=logging.ERROR)
        self.client = Client(self.scheduler or self.cluster.scheduler_address,
                             timeout=f"{self.timeout}s")
        return self.client

    def __exit__(self, *exc):
        self.client.close()
        if self.cluster is not None:
            self.cluster.close()
        return False


def _write_outputs(out, design, cache):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    atomic_write_text(out / DESIGN_FILE,
                      json.dumps(finite_or_null(design)[0], indent=2, sort_keys=True))
    ops = design["ops"]
    points = [(np.mean(list(e["fraction_held"].values())), e["peak_abs_delta_e_deg"])
              for e in cache.values() if e["fraction_held"]]
    fig, ax = plt.subplots(figsize=(6, 4))
    if points:
        held, peak = np.array(points).T
        sc = ax.scatter(np.full(len(held), ops), held, c=peak, cmap="viridis", s=18,
                        vmin=0.0, vmax=max(30.0, float(np.nanmax(peak))))
        fig.colorbar(sc, ax=ax, label="peak |delta_e| [deg]")
    paper = design["paper"]["fraction_held"]
    if paper:
        ax.scatter([ops], [np.mean(list(paper.values()))], marker="s", s=60,
                   facecolor="none", edgecolor="black", label="the paper's values")
    ax.scatter([ops], [np.mean(list(design["fraction_held"].values()))], marker="*",
               s=160, facecolor="none", edgecolor="red", label="chosen design")
    ax.set_xlabel("operations per control evaluation")
    ax.set_ylabel("fraction held (bounds, mission, off limits)")
    ax.set_ylim(-0.05, 1.05)
    ax.set_title(f"design search: variant {design['variant']}")
    ax.legend(loc="lower right")
    atomic_savefig(fig, out / "pareto.png", dpi=110)
    plt.close(fig)
    from ahv_analysis.reporting.pages import render

    html = render("design", d=json.loads(json.dumps(finite_or_null(design)[0])))
    atomic_write_text(out / "index.html", html)
