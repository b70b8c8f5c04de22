"""A Monte Carlo study: its runs' seeds, :func:`run_montecarlo`, its result and the resume check.

A study is ``runs`` runs of one scenario with seed ``S``; run ``i`` draws its
coefficients with :func:`run_seeds` ``(S, runs)[i]``.  :func:`run_montecarlo` checks
the arguments (before any cluster starts), creates or checks ``study.json``
(a resume needs the same scenario, seed, engine and controller), runs what is missing
(:mod:`ahv_analysis.simulation.montecarlo.cluster`) and records the session.
"""

from __future__ import annotations

import dataclasses
import datetime
import functools
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ahv_analysis._types import PathLike
from ahv_analysis.controllers.scenario import Scenario
from ahv_analysis.outputs import MARKER
from ahv_analysis.simulation.errors import MonteCarloError
from ahv_analysis.simulation.montecarlo import cluster as _cluster
from ahv_analysis.simulation.montecarlo.store import (STUDY_FILE, _write_json,
                                                      iter_results, read_results,
                                                      read_study)
from ahv_analysis.simulation.montecarlo.worker import resolve_engine

if TYPE_CHECKING:
    import pandas as pd

__all__ = ["StudyResult", "run_montecarlo", "run_seeds"]

# 2: metrics located on the trajectory (1: on the output samples)
_FORMAT = 2


@dataclasses.dataclass(frozen=True)
class StudyResult:
    """Outcome of :func:`run_montecarlo`.

    Attributes
    ----------
    out_dir : pathlib.Path
        The study folder.
    study : dict
        The content of ``study.json``.
    runs_computed : int
        Runs computed in this session (the others were read back).
    wall_time_s : float
        Wall time of this session [s], from connecting to the last chunk written.
    engine : str
        Simulator used (``fast`` or ``reference``).
    table : pandas.DataFrame
        Every run of the study, one row each, sorted by ``run``: read from the
        study folder when first asked for (:func:`read_results`), so that a study of
        any size runs and reports (:func:`iter_results`) in bounded client memory.
    runs_in_study : int
        Runs the study folder holds (its ``run`` column alone is read).
    """

    out_dir: Path
    study: dict[str, Any]
    runs_computed: int
    wall_time_s: float
    engine: str

    @functools.cached_property
    def table(self) -> pd.DataFrame:
        return read_results(self.out_dir)

    @functools.cached_property
    def runs_in_study(self) -> int:
        return int(sum(len(f) for f in iter_results(self.out_dir, columns=["run"])))


def run_seeds(seed: int, runs: int) -> np.ndarray:
    """Seeds of the coefficient draws of runs 0 to ``runs - 1`` of a study.

    Run ``i`` gets the first 32-bit word of ``numpy.random.SeedSequence(seed,
    spawn_key=(i,))``, the ``i``-th child :meth:`~numpy.random.SeedSequence.spawn`
    would give: independent streams, and a function of ``(seed, i)`` alone.

    Parameters
    ----------
    seed : int
        Seed of the study (>= 0).
    runs : int
        Number of runs (>= 1).

    Returns
    -------
    ndarray of int64
    """
    _check_int("seed", seed, minimum=0)
    _check_int("runs", runs, minimum=1)
    return np.array([np.random.SeedSequence(seed, spawn_key=(i,)).generate_state(1)[0]
                     for i in range(runs)], dtype=np.int64)


def run_montecarlo(scenario: Scenario, *, runs: int, seed: int, out_dir: PathLike,
                   workers: int = 2, scheduler: str | None = None, resume: bool = False,
                   engine: str = "auto", chunk_size: int | None = None,
                   progress: bool = True, connect_timeout: float = 5.0,
                   controller: str = "tangent",
                   run_check: Callable[[Any], dict[str, Any]] | None = None) -> StudyResult:
    """Run (or finish) a Monte Carlo study of ``scenario`` on dask.distributed.

    Parameters
    ----------
    scenario : Scenario
        The scenario of every run; its ``uncertainty`` [fraction] and
        ``time_varying`` set the draws, its ``seed`` is replaced per run.
    runs : int
        Number of runs (>= 1).
    seed : int
        Seed of the study (>= 0); run ``i`` uses ``run_seeds(seed, runs)[i]``.
    out_dir : path-like
        Study folder.  It must be absent or empty unless ``resume`` is set.
    workers : int, optional
        Worker processes of the ``LocalCluster`` (one thread each); ignored with
        ``scheduler``.
    scheduler : str, optional
        Address of an existing Dask scheduler (``tcp://host:8786``); its workers need
        ``ahv_analysis`` installed.  The client gives up after ``connect_timeout``.
    resume : bool, optional
        Read the runs already in ``out_dir`` and compute only the missing ones; the
        scenario and seed must be those of the study there (``runs`` may grow).  An
        absent or empty folder starts the study.
    engine : {"auto", "fast", "compiled-iosys", "reference"}, optional
        Simulator (see :func:`resolve_engine`); on resume, ``auto`` takes the study's.
    chunk_size : int, optional
        Runs per task (default: about four tasks per worker thread, at most 50 runs).
    progress : bool, optional
        Show a progress bar over runs.
    connect_timeout : float, optional
        Seconds [s] to wait for the scheduler's answer (a hard deadline, whatever
        listens at the address), for its first worker, and, during the study, for a
        worker when none is left (the watchdog, see :func:`_finished`).
    controller : str, optional
        The controller every run flies (a name of
        :data:`~ahv_analysis.comparison.controllers.CONTROLLERS`; default the paper's
        ``tangent``); recorded in ``study.json``, and a resume must name the same.
    run_check : callable, optional
        ``run_check(result) -> dict`` of the
        :data:`~ahv_analysis.simulation.montecarlo.store.HYPOTHESIS_COLUMNS`, called by
        the worker on each run it flew (picklable).

    Returns
    -------
    StudyResult

    Raises
    ------
    MonteCarloError
        Bad ``runs``, ``seed``, ``workers``, ``chunk_size``, ``engine`` or
        uncertainty; a non-empty ``out_dir`` without ``resume``; a resume whose
        scenario, seed or engine differ from the study's.
    SchedulerError
        The scheduler cannot be reached in ``connect_timeout`` seconds, is not a
        Dask scheduler, has had no worker for ``connect_timeout`` seconds, or a task
        failed on a worker (the chunks written so far stay; resume to finish).
    """
    if not isinstance(scenario, Scenario):
        raise TypeError(f"scenario must be a Scenario, got {type(scenario).__name__}")
    _check_int("runs", runs, minimum=1)
    _check_int("seed", seed, minimum=0)
    _check_int("workers", workers, minimum=1)
    if chunk_size is not None:
        _check_int("chunk_size", chunk_size, minimum=1)
    if not scenario.uncertainty_fractions():
        raise MonteCarloError(
            f"scenario uncertainty = {scenario.uncertainty!r} (nominal = "
            f"{scenario.nominal!r}, no group perturbed): a Monte Carlo study needs "
            "0 < uncertainty < 1 for at least one group (uncertainty or "
            "uncertainty_<group>) and nominal = False")
    if not (isinstance(connect_timeout, (int, float)) and connect_timeout > 0):
        raise MonteCarloError(f"connect_timeout = {connect_timeout!r} must be a number "
                              "of seconds > 0")
    out = Path(out_dir)
    from ahv_analysis.baselines.registry import get_controller
    get_controller(controller)
    study = _check_study(out, scenario, runs=runs, seed=seed, resume=resume,
                         engine=engine, controller=controller)
    engine = study["engine"]
    seeds = run_seeds(seed, runs)
    done = set(read_results(out, columns=["run"])["run"]) if resume else set()
    missing = [i for i in range(runs) if i not in done]
    session: dict[str, Any] = {
        "started_utc": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "wall_time_s": 0.0, "runs_computed": 0,
        "workers": None if scheduler else workers, "scheduler": scheduler,
        "engine": engine}
    start = time.perf_counter()
    try:
        if missing:
            _cluster._execute(missing, seeds, scenario.to_dict(), (engine, controller, run_check),
                              out, study, session, workers=workers, scheduler=scheduler,
                              chunk_size=chunk_size, connect_timeout=connect_timeout,
                              progress=progress, total=runs, initial=len(done))
    finally:
        # Recorded even when interrupted, so that the runs this session wrote count
        # with their wall time in runs_per_second; a session that wrote nothing
        # (scheduler unreachable, nothing missing) is not a session of the study.
        session["wall_time_s"] = time.perf_counter() - start
        if session["runs_computed"]:
            study["sessions"].append(session)
            _write_json(out / STUDY_FILE, study)
    return StudyResult(out, study, session["runs_computed"], session["wall_time_s"],
                       engine)


# Scenario fields added after studies were written, with the value a study written
# before them flew: such a study's runs started from the zero-error start and had no
# python-control budget (which the fast path never reads).
_FIELDS_BEFORE = {"start": "zero-error", "max_evaluations": 1_000_000, "max_wall_s": 1800.0,
                  "aux_decay": 1.0, "aux_gain_scale": 1.0}


def _as_now(fields: dict[str, Any]) -> dict[str, Any]:
    """A stored study's scenario fields in today's terms (for the resume check)."""
    old = dict(fields)
    for key, value in _FIELDS_BEFORE.items():
        old.setdefault(key, value)
    # k_V_governor followed k_V by value before it followed it by None
    if old.get("k_V_governor") is not None and old.get("k_V_governor") == old.get("k_V"):
        old["k_V_governor"] = None
    return old


def _check_study(out: Path, scenario: Scenario, *, runs: int, seed: int, resume: bool,
                 engine: str, controller: str = "tangent") -> dict[str, Any]:
    """The study dictionary to run: the one in ``out`` (checked) or a new one."""
    fields = scenario.to_dict()
    # The command's ownership marker (ahv_analysis.outputs.MARKER) is not study content.
    exists = out.exists() and any(p.name != MARKER for p in out.iterdir())
    if exists and not resume:
        raise MonteCarloError(f"out_dir = {str(out)!r} is not empty; pass resume=True "
                              "(--resume) to finish the study there, or choose a new "
                              "folder")
    if exists:
        study = read_study(out)
        if study.get("format") != _FORMAT:
            raise MonteCarloError(f"{out / STUDY_FILE}: format {study.get('format')!r} "
                                  f"is not {_FORMAT}")
        if study["seed"] != seed:
            raise MonteCarloError(f"seed = {seed!r} differs from the study's seed "
                                  f"{study['seed']!r} in {str(out)!r}")
        old = _as_now(study["scenario"])
        changed = sorted(k for k in set(fields) | set(old) if fields.get(k) != old.get(k))
        if changed:
            detail = ", ".join(f"{k}: {old.get(k)!r} -> {fields.get(k)!r}"
                               for k in changed)
            raise MonteCarloError(f"scenario differs from the study's in {str(out)!r} "
                                  f"({detail}); resume needs the same scenario")
        if study.get("controller", "tangent") != controller:
            raise MonteCarloError(f"controller = {controller!r} differs from the study's "
                                  f"{study.get('controller', 'tangent')!r} in {str(out)!r}")
        if runs < study["runs"]:
            raise MonteCarloError(f"runs = {runs!r} is below the study's {study['runs']} "
                                  f"runs in {str(out)!r}; resume can only add runs")
        if engine == "auto":
            engine = study["engine"]
        elif engine != study["engine"]:
            raise MonteCarloError(f"engine = {engine!r} differs from the study's engine "
                                  f"{study['engine']!r} in {str(out)!r}; resume with the "
                                  "same engine so every run comes from one simulator")
        study["runs"] = runs
        resolve_engine(engine)
        return study
    return {"format": _FORMAT, "runs": runs, "seed": seed,
            "seed_rule": "run i draws with SeedSequence(seed, spawn_key=(i,))"
                         ".generate_state(1)[0]",
            "engine": resolve_engine(engine), "controller": controller,
            "scenario": fields, "sessions": []}


def _check_int(name: str, value: object, *, minimum: int) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) \
            or value < minimum:
        raise MonteCarloError(f"{name} = {value!r} must be an integer >= {minimum}")
