"""Monte Carlo robustness studies on dask.distributed: chunks, Parquet, resume.

A study is ``runs`` closed-loop runs of one scenario, each with the aerodynamic
coefficients drawn afresh (:func:`~ahv_analysis.model.parameters.perturb_parameters`,
Assumption 1 of An et al. 2020).  Run ``i`` of a study with seed ``S`` draws its
coefficients with the seed :func:`run_seeds` gives it, a function of ``(S, i)`` alone,
so a run's result does not depend on the worker count, the chunking, or the order in
which chunks finish.

Execution (:func:`run_montecarlo`): the runs still missing are cut into chunks of many
runs (coarse tasks); each task gets the scenario as a plain dictionary
(python-control systems are never pickled: the standard ``pickle`` fails on a
``StateSpace`` and on interconnected systems).  On the fast path the client also
builds the study's :class:`StudyPlan` once (the nominal trim, the parameter vector,
the sample times) and ships the compiled module to every worker
(:class:`~ahv_analysis.simulation.fast.shipping.ShipModule`) while a local cluster
starts; a worker then flies each run on plain arrays (:func:`run_chunk`), building no
python-control object.  On the reference path each run builds its closed loop inside
the worker.  The client writes each finished chunk at once to
``<out>/chunks/runs-<first>-<last>.parquet`` (written to a temporary name, then
renamed, so a file present is a whole chunk), so an interrupted study loses only the
chunks in flight, and ``resume=True`` runs only what is missing.

Layout of a study folder::

    <out>/study.json          what the study is (scenario, runs, seed, engine,
                              controller: a name of the comparison, default tangent) and
                              one entry per session (wall time, runs computed, and
                              ``startup_s``: connecting or starting the cluster and
                              loading the compiled module on every worker)
    <out>/chunks/*.parquet    one row per run, columns of :func:`result_columns`; the
                              file's schema metadata carries ``ahv_analysis.chunk_schema``
                              (:data:`CHUNK_SCHEMA`)
    <out>/chunks/*.parquet.sha256  the chunk's SHA-256, written before the chunk is
                              renamed into place (``sha256sum`` format: ``sha256sum -c``
                              checks it)
    <out>/chunks/*.corrupt-N  a chunk set aside: it could not be read, its bytes differ
                              from its recorded SHA-256 (or none is recorded), or its
                              schema version or columns are not the study's; its runs
                              count as missing and a resume flies them again
    <out>/.ahv-analysis-output.json   written by the command line: the folder is a
                              ``montecarlo`` study (:mod:`ahv_analysis.outputs`)

No hang: the scheduler is asked who it is under a hard deadline (``connect_timeout``)
before a ``Client`` is made, it must have a worker within that time, and a watchdog
ends the study (:class:`SchedulerError`, chunks kept) when no worker has been connected
for ``connect_timeout`` seconds while chunks are pending.

Columns of a result row (stable; ``<c>`` is every perturbable coefficient of the
parameter set, in table order):

===============================  ===========================================================
column                           meaning
===============================  ===========================================================
``run``                          run index ``0 .. runs-1``
``seed``                         seed of that run's coefficient draw (:func:`run_seeds`)
``status``                       ``completed``, ``stopped`` (a normalized error reached its
                                 bound or the solver failed) or ``error`` (the run could not
                                 start, e.g. an initial error outside its bound)
``stop_time_s``                  time the run stopped [s] (null when completed)
``stop_loop``                    loop whose bound stopped it (null when none)
``diagnostic``                   message saying why it stopped (null when completed)
``d_<c>``                        relative constant deviation of ``<c>`` (``c/c_nom - 1``)
``tv_amp_<c>``, ``tv_freq_<c>``  time variation ``a`` [-] and ``w`` [rad/s] of ``<c>``
``tv_phase_<c>``                 and its phase ``phi`` [rad] (zero for constant draws)
metrics                          the run metrics of :mod:`ahv_analysis.metrics` that have a
                                 column type (:data:`METRIC_COLUMNS`; null for ``error``
                                 runs)
``engine``                       simulator used: ``fast``, ``compiled-iosys`` or ``reference``
``wall_time_s``                  wall time of the integration [s]
``worker_rss_mb``                resident memory of the worker process after the run [MB]
===============================  ===========================================================

The last two (:data:`TIMING_COLUMNS`) are measurements, not results: they differ from
one execution to the next, everything else is identical for a seed.
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import contextlib
import dataclasses
import datetime
import functools
import json
import logging
import math
import os
import threading
import time
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import psutil
from distributed import Client, LocalCluster
from threadpoolctl import threadpool_limits

from ahv_analysis.outputs import MARKER
from ahv_analysis.model.parameters import PERTURBABLE_GROUPS, load_parameters
from ahv_analysis.metrics import metric_columns, run_metrics
from ahv_analysis.controllers.scenario import Scenario, parameter_sets
from ahv_analysis.simulation import engines as _engines
from ahv_analysis.simulation import run as _run
from ahv_analysis.simulation.errors import SchedulerError
from ahv_analysis.progress import progress_bar, progress_steps

from ahv_analysis._types import PathLike

# pandas and pyarrow are imported where the client reads and writes chunks, not here:
# workers import this module for run_chunk alone, and without them a worker stays
# about 60 MB smaller (the target is 500 MB per worker).

__all__ = ["MonteCarloError", "SchedulerError", "CorruptChunkWarning", "StudyResult",
           "run_montecarlo", "gather_bounded", "run_seeds", "read_results", "iter_results",
           "read_study", "resolve_engine", "simulator", "result_columns", "write_chunk",
           "METRIC_COLUMNS", "TIMING_COLUMNS", "ENGINES", "CHUNK_SCHEMA",
           "STUDY_FILE", "CHUNK_DIR", "LOCAL_CLUSTER_CONFIG"]

#: The engines a study's runs are flown with (``auto`` resolved):
#: :data:`ahv_analysis.simulation.engines.RESOLVED`.
ENGINES = _engines.RESOLVED
STUDY_FILE = "study.json"
CHUNK_DIR = "chunks"
# 2: metrics located on the trajectory (1: on the output samples)
_FORMAT = 2
#: Version of a chunk file's layout, in its Parquet schema metadata: a chunk of another
#: version is set aside and its runs flown again (1: issue 21, with a SHA-256 beside it).
CHUNK_SCHEMA = 1
_SCHEMA_KEY = b"ahv_analysis.chunk_schema"

# Run metrics kept per run, with the names of their Arrow types (None -> null): every
# metric of the metrics module with a column type (see its table).
METRIC_COLUMNS = metric_columns()
# A certificate's hypothesis checked on each run's trajectory, when the study is given a
# check (``run_check``: ahv_analysis.certify.hypothesis_trace.StudyCheck); else null.
HYPOTHESIS_COLUMNS = {"hypothesis_envelope": "string", "hypothesis_held": "bool_",
                      "hypothesis_broken": "string", "hypothesis_first_exit_s": "float64",
                      "hypothesis_first_exit_box": "string",
                      "hypothesis_first_exit_value": "float64",
                      "hypothesis_first_exit_limit": "float64",
                      "hypothesis_observed": "string"}
TIMING_COLUMNS = ("wall_time_s", "worker_rss_mb")

# Runs per chunk when not given: a few chunks per worker balance the load, and a
# ceiling bounds what an interruption can lose; chunks shrink towards the end of a
# study (_chunks) down to a floor that keeps the per-task cost small.
_CHUNKS_PER_WORKER = 4
_MAX_CHUNK = 50
_MIN_CHUNK = 4
# Imported by each local worker as it starts, on the fast path.
_WORKER_PRELOAD = "ahv_analysis.simulation.fast.shipping"
# The local cluster's own monitoring, slowed down: it serves a dashboard, which a local
# study does not start.  Dask's defaults sample every busy worker thread's stack every
# 10 ms (the statistical profiler), wake every server's event loop every 20 ms to time
# it, and read psutil every 0.5 s; on two cores with both workers integrating, that
# slows each run by about a tenth.  A cluster behind ``--scheduler`` keeps its own
# settings.
LOCAL_CLUSTER_CONFIG = {
    "distributed.worker.profile.enabled": False,
    "distributed.admin.tick.interval": "1s",
    "distributed.admin.system-monitor.interval": "5s",
}


class MonteCarloError(ValueError):
    """A study that cannot be run as asked (bad size, folder, or resume mismatch)."""


class CorruptChunkWarning(RuntimeWarning):
    """A chunk file that cannot be read was set aside; its runs count as missing."""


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
    study: dict
    runs_computed: int
    wall_time_s: float
    engine: str

    @functools.cached_property
    def table(self):
        return read_results(self.out_dir)

    @functools.cached_property
    def runs_in_study(self):
        return int(sum(len(f) for f in iter_results(self.out_dir, columns=["run"])))


def run_seeds(seed, runs):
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


def resolve_engine(engine="auto"):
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


def result_columns(params="an2020-substitute"):
    """The Arrow schema of a result row for a parameter set (see the module table).

    Parameters
    ----------
    params : str or path-like
        Parameter set name or file, as in :attr:`Scenario.params`.

    Returns
    -------
    pyarrow.Schema
    """
    import pyarrow as pa

    fields = [("run", pa.int64()), ("seed", pa.int64()), ("status", pa.string()),
              ("stop_time_s", pa.float64()), ("stop_loop", pa.string()),
              ("diagnostic", pa.string())]
    keys = _perturbed_keys(params)
    fields += [(f"d_{k}", pa.float64()) for k in keys]
    for prefix in ("tv_amp_", "tv_freq_", "tv_phase_"):
        fields += [(f"{prefix}{k}", pa.float64()) for k in keys]
    fields += [(k, getattr(pa, t)()) for k, t in METRIC_COLUMNS.items()]
    fields += [(k, getattr(pa, t)()) for k, t in HYPOTHESIS_COLUMNS.items()]
    fields += [("engine", pa.string()), ("wall_time_s", pa.float64()),
               ("worker_rss_mb", pa.float64())]
    return pa.schema(fields)


def run_montecarlo(scenario: Scenario, *, runs: int, seed: int, out_dir: PathLike,
                   workers: int = 2, scheduler: str | None = None, resume: bool = False,
                   engine: str = "auto", chunk_size: int | None = None,
                   progress: bool = True, connect_timeout: float = 5.0,
                   controller: str = "tangent", run_check=None) -> StudyResult:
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
        ``run_check(result) -> dict`` of the :data:`HYPOTHESIS_COLUMNS`, called by the
        worker on each run it flew (picklable).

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
    session = {
        "started_utc": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "wall_time_s": 0.0, "runs_computed": 0,
        "workers": None if scheduler else workers, "scheduler": scheduler,
        "engine": engine}
    start = time.perf_counter()
    try:
        if missing:
            _execute(missing, seeds, scenario.to_dict(), (engine, controller, run_check), out,
                     study, session, workers=workers, scheduler=scheduler, chunk_size=chunk_size,
                     connect_timeout=connect_timeout, progress=progress, total=runs,
                     initial=len(done))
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


def read_study(out_dir: PathLike) -> dict[str, Any]:
    """The ``study.json`` of a study folder (``MonteCarloError`` if there is none).

    Parameters
    ----------
    out_dir : str or os.PathLike
        The folder of a Monte Carlo study.

    Returns
    -------
    dict
        The content of its ``study.json`` (see ``docs/guide-monte-carlo.md``).
    """
    path = Path(out_dir) / STUDY_FILE
    if not path.is_file():
        raise MonteCarloError(f"out_dir = {str(out_dir)!r} holds no {STUDY_FILE}: "
                              "not a Monte Carlo study folder")
    try:
        study = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise MonteCarloError(f"{str(path)!r} cannot be read ({exc}); the study folder "
                              "is damaged") from exc
    if not isinstance(study, dict):
        raise MonteCarloError(f"{str(path)!r} is not a study (a JSON object expected)")
    return study


def read_results(out_dir, columns=None):
    """Every run written in a study folder, one row per run, sorted by ``run``.

    A run found in more than one chunk file (possible only if files were copied in
    by hand) is kept once, from the first file in name order.  The whole table is in
    memory: a report over a study of any size reads it chunk by chunk instead
    (:func:`iter_results`).

    Parameters
    ----------
    out_dir : path-like
        The study folder.
    columns : list of str, optional
        Read only these columns of each chunk file (``run`` is always read), so that
        a large study's table holds only what the caller needs.

    Returns
    -------
    pandas.DataFrame
        Columns of :func:`result_columns` (or ``columns``); empty when nothing was
        written yet.
    """
    import pandas as pd

    frames = list(iter_results(out_dir, columns))
    if not frames:
        empty = result_columns(_study_params(out_dir)).empty_table().to_pandas()
        return empty if columns is None else empty[["run"] + [c for c in columns
                                                              if c != "run"]]
    frame = pd.concat(frames, ignore_index=True)
    return frame.sort_values("run", kind="stable").reset_index(drop=True)


def iter_results(out_dir, columns=None):
    """The runs of a study folder, one chunk file at a time (bounded memory).

    Yields one ``pandas.DataFrame`` per sound chunk file, in file-name order (the
    chunks hold disjoint ranges of runs, named by their first run, so this is the
    order of the runs), each sorted by ``run``; a run already yielded from an earlier
    file is dropped.  A chunk is read only when its bytes match the SHA-256 recorded
    beside it, its schema version is :data:`CHUNK_SCHEMA` and its columns are the
    study's (:func:`result_columns`); any other is set aside
    (``<name>.corrupt-<n>``, :class:`CorruptChunkWarning`) and its runs count as
    missing, so a resume flies them again.

    Parameters
    ----------
    out_dir : path-like
        The study folder.
    columns : list of str, optional
        Read only these columns (``run`` is always read).
    """
    if columns is not None:
        columns = ["run"] + [c for c in columns if c != "run"]
    folder = Path(out_dir) / CHUNK_DIR
    files = sorted(folder.glob("runs-*.parquet")) if folder.is_dir() else []
    if not files:
        return
    import pyarrow as pa
    import pyarrow.parquet as pq

    schema = result_columns(_study_params(out_dir))
    seen = np.zeros(0, dtype=bool)   # one flag per run index: the runs yielded so far
    for f in files:
        data, problem = _checked_chunk(f, schema)
        if problem is None:
            try:
                frame = pq.ParquetFile(pa.BufferReader(data)).read(
                    columns=columns).to_pandas()
            except Exception as exc:    # pyarrow raises ArrowInvalid, OSError, ...
                problem = f"cannot be read ({type(exc).__name__}: " \
                    f"{' '.join(str(exc).split())[:200]})"
        if problem is not None:
            _set_aside(f, problem)
            continue
        runs = frame["run"].to_numpy(dtype=np.int64)
        if runs.size and runs.max() >= seen.size:
            seen = np.concatenate([seen, np.zeros(int(runs.max()) + 1 - seen.size,
                                                  dtype=bool)])
        fresh = ~seen[runs]
        # a run twice in one file is kept once too (its first row)
        fresh &= ~_repeated(runs)
        seen[runs[fresh]] = True
        if not fresh.all():
            frame = frame[fresh]
        yield frame.sort_values("run", kind="stable").reset_index(drop=True)


def _repeated(values):
    """``True`` where a value already occurred earlier in the 1-D array ``values``."""
    _, first = np.unique(values, return_index=True)
    out = np.ones(values.size, dtype=bool)
    out[first] = False
    return out


def _study_params(out_dir):
    study = Path(out_dir) / STUDY_FILE
    return read_study(out_dir)["scenario"]["params"] if study.is_file() \
        else Scenario.params


def _checksum_file(path):
    return path.with_name(path.name + ".sha256")


def _checked_chunk(path, schema):
    """``(bytes, None)`` of a sound chunk, or ``(None, what is wrong with it)``."""
    import hashlib

    import pyarrow as pa
    import pyarrow.parquet as pq

    side = _checksum_file(path)
    try:
        recorded = side.read_text().split()[0]
    except (OSError, IndexError):
        return None, f"has no SHA-256 recorded beside it ({side.name})"
    try:
        data = path.read_bytes()
    except OSError as exc:
        return None, f"cannot be read ({exc.strerror or exc})"
    if hashlib.sha256(data).hexdigest() != recorded:
        return None, (f"does not match the SHA-256 recorded in {side.name} (its bytes "
                      "changed after it was written)")
    try:
        found = pq.read_schema(pa.BufferReader(data))
    except Exception as exc:        # pyarrow raises ArrowInvalid, OSError, ...
        return None, f"cannot be read ({type(exc).__name__}: {str(exc)[:200]})"
    version = (found.metadata or {}).get(_SCHEMA_KEY, b"").decode(errors="replace")
    if version != str(CHUNK_SCHEMA):
        return None, (f"has chunk schema version {version or 'none'!r}, not "
                      f"{str(CHUNK_SCHEMA)!r}")
    if not found.remove_metadata().equals(schema):
        missing = [n for n in schema.names if n not in found.names]
        extra = [n for n in found.names if n not in schema.names]
        return None, ("does not have the study's columns (missing: "
                      f"{', '.join(missing[:5]) or 'none'}; not the study's: "
                      f"{', '.join(extra[:5]) or 'none'}; or of other types)")
    return data, None


def _set_aside(path, problem):
    """Rename a chunk that fails its checks to ``<name>.corrupt-<n>`` (its checksum file
    too): its runs are then missing."""
    n = 0
    while (aside := path.with_name(f"{path.name}.corrupt-{n}")).exists():
        n += 1
    os.replace(path, aside)
    side = _checksum_file(path)
    if side.exists():
        os.replace(side, _checksum_file(aside))
    warnings.warn(f"chunk {path.name} {problem}; set aside as {aside.name}: its runs "
                  "count as missing and --resume flies them again",
                  CorruptChunkWarning, stacklevel=3)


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


def _perturbed_keys(params):
    pset = load_parameters(params)
    return [k for k, c in pset.coefficients.items() if c.group in PERTURBABLE_GROUPS]


def _execute(missing, seeds, payload, flown, out, study, session, *, workers,
             scheduler, chunk_size, connect_timeout, progress, total, initial):
    """Connect, write ``study.json``, submit the chunks and write each as it finishes.

    ``flown`` is ``(engine, controller)``; ``session["runs_computed"]`` counts the runs
    written, as they are written.
    """
    engine, controller, run_check = flown
    schema = result_columns(payload["params"])
    started = time.perf_counter()
    cluster = plan = plugin = None
    with concurrent.futures.ThreadPoolExecutor(1) as pool:
        # The local cluster starts while this process builds the study's plan and finds
        # or generates its compiled module; on the fast path its workers import the
        # fast path's modules as they start (preload), so that installing the shipped
        # module later costs them only loading it.
        # Loopback only, no dashboard: nothing of a local study listens beyond 127.0.0.1.
        # The scheduler's HTTP server (health, metrics) always starts; it gets a free
        # loopback port rather than trying 8787, which another cluster may hold.
        starting = None if scheduler is not None else pool.submit(
            _local_cluster, workers, [_WORKER_PRELOAD] if engine == "fast" else [])
        try:
            if engine == "fast":
                plan, plugin = _fast_setup(payload, controller)
        finally:
            if starting is not None:
                cluster = starting.result()
    try:
        client = _connect(cluster or scheduler, scheduler, connect_timeout)
        with client:
            if plugin is not None:
                # Every worker installs the shipped module and runs it once, all at the
                # same time; workers that join later do it when they join.  The client
                # says what they are doing meanwhile; waited on with the watchdog
                # running and under a ceiling, as every other wait.
                shipped = plugin.shipped
                doing = ("loading its shipped machine code" if shipped.machine_code else
                         "compiling it (no machine code shipped)")
                with progress_steps(f"workers: installing the compiled closed loop "
                                    f"{shipped.key}, {doing}", 1,
                                    enabled=progress) as line:
                    line.step("installing")
                    _bounded_call(lambda: client.register_plugin(plugin),
                                  _Watchdog(client, connect_timeout, out, lambda left: (
                                      "the compiled module still to install on the "
                                      "workers")),
                                  ceiling=_INSTALL_CEILING_S,
                                  what="installing the compiled module on the workers")
                    line.summary = "ready"
            session["startup_s"] = time.perf_counter() - started
            folder = out / CHUNK_DIR
            folder.mkdir(parents=True, exist_ok=True)
            _write_json(out / STUDY_FILE, study)
            for stale in folder.glob("*.tmp"):
                stale.unlink()
            # The default size follows the worker threads actually there, so that a
            # large cluster behind --scheduler gets enough tasks.
            slots = sum(client.nthreads().values()) or workers
            chunks = _chunks(missing, chunk_size, slots)
            futures = {client.submit(run_chunk, payload, c, [int(seeds[i]) for i in c],
                                     engine, plan, controller, run_check,
                                     key=f"ahv-montecarlo-{c[0]}-{c[-1]}-"
                                     f"{os.getpid()}-{time.time_ns()}", pure=False): c
                       for c in chunks}
            with progress_bar(total=total, initial=initial, desc="montecarlo", unit="run",
                              enabled=progress) as bar:
                for future, rows in _finished(client, futures, connect_timeout, out):
                    # The chunk on disk and the session's count of it go together: a
                    # Ctrl-C or SIGTERM arriving in between is delivered after both.
                    with _signals_held():
                        _write_chunk(folder, rows, schema)
                        session["runs_computed"] += len(rows)
                    # Written: the worker may forget the result (a future held until the
                    # end of the study keeps its rows in the worker's memory).
                    future.release()
                    bar.update(len(rows))
    finally:
        if cluster is not None:
            cluster.close()


def _local_cluster(workers, preload):
    """The study's ``LocalCluster`` on loopback, its monitoring slowed down.

    The scheduler reads :data:`LOCAL_CLUSTER_CONFIG` as it starts here and each nanny
    hands the configuration to its worker process.
    """
    import dask

    with dask.config.set(LOCAL_CLUSTER_CONFIG):
        return LocalCluster(
            n_workers=workers, threads_per_worker=1, processes=True,
            host="127.0.0.1", dashboard_address=None,
            scheduler_kwargs={"dashboard": False, "dashboard_address": "127.0.0.1:0"},
            silence_logs=logging.ERROR, preload=preload)


def _fast_setup(payload, controller="tangent"):
    """The study's plan and the worker plugin that ships its compiled module."""
    from ahv_analysis.simulation.fast.shipping import ShipModule, bundle

    plan, fast = plan_study(payload, controller)
    warm_at = fast.params_vector(plan.base_params)
    return plan, ShipModule(bundle(fast), warm_at, plan.x0)


def _finished(client, futures, patience, out):
    """Yield ``(future, rows)`` as chunks finish; no wait here is without a deadline.

    Each future reports its end once, to a queue (``add_done_callback``): waiting on
    the pending set again and again (``distributed.wait`` with ``FIRST_COMPLETED``)
    would leave a waiter on every pending future at every call, and the client's
    memory would grow with the study's length times its pending chunks.

    A finished future's rows are then fetched with ``Future.result(timeout=...)`` in
    short tries, the watchdog running between them: a worker killed right after its
    chunk finished takes the only copy of the rows with it, and the scheduler sends
    the chunk back to be computed again, so the fetch waits for a worker like any
    pending chunk (an unbounded ``result()`` waited for ever there, issue 21).

    The watchdog (:class:`_Watchdog`): every ``patience / 4`` seconds (between 0.25
    and 1 s) the scheduler is asked for its workers; when none has been connected for
    ``patience`` seconds (the ``connect_timeout``), a :class:`SchedulerError` ends the
    study (the chunks written so far stay, and a resume finishes it).  A task that
    failed on a worker ends it too, naming the chunk.
    """
    import queue

    ended = queue.SimpleQueue()
    pending = set(futures)
    for future in futures:
        future.add_done_callback(ended.put)
    watchdog = _Watchdog(client, patience, out, lambda left: (
        f"{len(left)} chunk(s) still to run (from run {min(futures[f][0] for f in left)})"))
    while pending:
        try:
            future = ended.get(timeout=watchdog.poll)
        except queue.Empty:
            future = None
        if future is not None and future in pending:
            c = futures[future]
            rows = _fetch(future, f"chunk of runs {c[0]}-{c[-1]}", watchdog, pending, out)
            pending.discard(future)
            yield future, rows
        if pending:
            watchdog.check(pending)


def gather_bounded(client, futures, patience, *, what, out):
    """The results of ``futures`` in order, every wait bounded (see :func:`_finished`).

    For other task batches on a study's cluster (the robustness map's searches and
    confirmations): a :class:`SchedulerError` when no worker has been there for
    ``patience`` seconds or a task failed, instead of ``client.gather`` waiting for
    ever on a cluster that lost its last worker.
    """
    futures = list(futures)
    pending = set(futures)
    watchdog = _Watchdog(client, patience, out,
                         lambda left: f"{len(left)} task(s) of {what} still to run")
    results = []
    for future in futures:
        results.append(_fetch(future, f"a task of {what}", watchdog, pending, out))
        pending.discard(future)
    return results


def _fetch(future, label, watchdog, pending, out):
    """The result of a finished task, fetched in bounded tries with the watchdog between."""
    while True:
        try:
            return future.result(timeout=watchdog.poll)
        except Exception as exc:
            # A try that timed out (the task's own error has status "error"): the rows
            # are not here yet, e.g. being computed again after their worker died.
            if isinstance(exc, TimeoutError) and future.status != "error":
                watchdog.check(pending)
                continue
            # A task fails only outside a run (worker lost, package missing on a
            # remote worker): stop, keeping what is written.
            raise SchedulerError(
                f"{label} failed on a worker "
                f"({type(exc).__name__}: {exc}); the finished chunks are in "
                f"{str(out)!r}: resume to finish") from exc


class _Watchdog:
    """Ends a study (:class:`SchedulerError`) that has had no worker for ``patience`` s."""

    def __init__(self, client, patience, out, describe):
        self.client, self.patience, self.out, self.describe = client, patience, out, describe
        self.poll = min(1.0, max(0.25, patience / 4.0))
        self.seen = self.checked = time.monotonic()

    def check(self, pending):
        """Ask for the workers at most once a poll; raise when none for too long."""
        if time.monotonic() - self.checked < self.poll:
            return
        self.checked = time.monotonic()
        # A slow answer from a busy scheduler is not "no worker": give it 2 s at least.
        if _worker_count(self.client, max(2.0, self.poll)) > 0:
            self.seen = time.monotonic()
        elif time.monotonic() - self.seen > self.patience:
            raise SchedulerError(
                f"no Dask worker for {self.patience:g} s (--connect-timeout) with "
                f"{self.describe(pending)}; what is finished is in {str(self.out)!r}: "
                "start workers, then resume to finish")


#: Longest wait [s] for the workers to install the study's compiled module (each one
#: loads it and flies it once; without shipped machine code numba compiles it first).
_INSTALL_CEILING_S = 1800.0


def _bounded_call(fn, watchdog, *, ceiling, what):
    """``fn()`` in a thread of its own, waited on with ``watchdog`` and a ``ceiling`` [s].

    :class:`SchedulerError` when the watchdog sees no worker for its patience, or
    after ``ceiling`` seconds; an exception of ``fn`` is raised here.
    """
    box = {}

    def call():
        try:
            box["value"] = fn()
        except BaseException as exc:    # reported in the caller's thread
            box["error"] = exc

    thread = threading.Thread(target=call, name="ahv-bounded", daemon=True)
    thread.start()
    deadline = time.monotonic() + ceiling
    while thread.is_alive():
        thread.join(watchdog.poll)
        if not thread.is_alive():
            break
        watchdog.check(("call",))
        if time.monotonic() > deadline:
            raise SchedulerError(f"{what} took more than {ceiling:g} s; the finished "
                                 f"chunks are in {str(watchdog.out)!r}: resume to finish")
    if "error" in box:
        raise box["error"]
    return box.get("value")


def _worker_count(client, timeout):
    """Workers the scheduler has now (0 when it cannot say within ``timeout``)."""
    try:
        info = client.sync(client.scheduler.identity, callback_timeout=timeout)
    except Exception:       # scheduler gone or too slow: no worker to be seen
        return 0
    return len(info.get("workers", {})) if isinstance(info, dict) else 0


def _connect(address, scheduler, timeout):
    """A ``Client`` on ``address``, or :class:`SchedulerError` within about ``timeout``.

    An external ``scheduler`` is first asked who it is over a bare Dask comm, under a
    hard deadline (``asyncio.wait_for`` in a thread of its own): ``Client`` alone
    waits for ever on a listener that accepts the connection but does not speak Dask
    (an HTTP server, a bare socket).  Then the client itself is made under the same
    deadline, and at least one worker must join within ``timeout`` seconds.
    """
    if scheduler is not None:
        identity = _identity(scheduler, timeout)
        if not (isinstance(identity, dict) and identity.get("type") == "Scheduler"):
            kind = identity.get("type") if isinstance(identity, dict) else \
                type(identity).__name__
            raise SchedulerError(f"scheduler = {scheduler!r} answered as {kind!r}, not a "
                                 "Dask scheduler")
    box = {}

    def make():
        try:
            box["client"] = Client(address, timeout=f"{timeout}s")
        except Exception as exc:
            box["error"] = exc

    thread = threading.Thread(target=make, name="ahv-connect", daemon=True)
    thread.start()
    thread.join(timeout + 5.0)
    if "client" not in box:
        exc = box.get("error")
        detail = f"{type(exc).__name__}: {exc}" if exc is not None else "no answer"
        raise SchedulerError(
            f"scheduler = {scheduler!r}: cannot connect within {timeout} s ({detail}); "
            "give the address of a running Dask scheduler, e.g. tcp://host:8786, or "
            "omit --scheduler for a LocalCluster") from exc
    client = box["client"]
    try:
        client.wait_for_workers(1, timeout=timeout)
    except Exception as exc:
        client.close()
        raise SchedulerError(f"scheduler = {scheduler or 'LocalCluster'!r} has no worker "
                             f"after {timeout:g} s (--connect-timeout); start workers "
                             "for it, then run again") from exc
    return client


def _identity(address, timeout):
    """The scheduler's ``identity`` reply, within ``timeout`` seconds or an error."""
    from distributed.comm import connect

    async def ask():
        comm = await connect(address, timeout=timeout)
        try:
            await comm.write({"op": "identity", "reply": True})
            return await comm.read()
        finally:
            comm.abort()

    async def bounded():
        return await asyncio.wait_for(ask(), timeout)

    box = {}

    def probe():
        try:
            box["reply"] = asyncio.run(bounded())
        except BaseException as exc:        # reported in the caller's thread
            box["error"] = exc

    # A daemon thread of its own: nothing here can keep the process from ending.
    thread = threading.Thread(target=probe, name="ahv-probe", daemon=True)
    thread.start()
    thread.join(timeout + 5.0)
    if "reply" in box:
        return box["reply"]
    exc = box.get("error")
    if exc is None or isinstance(exc, (TimeoutError, asyncio.TimeoutError)):
        detail = "no Dask answer (is something else listening there?)"
    else:
        detail = f"{type(exc).__name__}: {' '.join(str(exc).split())[:300]}"
    raise SchedulerError(
        f"scheduler = {address!r}: cannot connect within {timeout} s ({detail}); "
        "give the address of a running Dask scheduler, e.g. tcp://host:8786, or "
        "omit --scheduler for a LocalCluster") from exc


@contextlib.contextmanager
def _signals_held():
    """Hold SIGINT and SIGTERM for the block (POSIX, main thread); delivered after it."""
    import signal

    held = {signal.SIGINT, signal.SIGTERM}
    if not hasattr(signal, "pthread_sigmask") or \
            threading.current_thread() is not threading.main_thread():
        yield
        return
    before = signal.pthread_sigmask(signal.SIG_BLOCK, held)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, before)


def _write_chunk(folder, rows, schema):
    import pyarrow as pa

    write_chunk(folder, pa.Table.from_pylist(rows, schema=schema))


def write_chunk(folder, table):
    """Write one chunk of a study: ``runs-<first>-<last>.parquet`` and its SHA-256.

    ``table`` holds the rows (columns of :func:`result_columns`, sorted by ``run``);
    the file carries :data:`CHUNK_SCHEMA` in its schema metadata, and its checksum is
    renamed into place before the chunk, so a chunk present always has its own.
    """
    import hashlib

    import pyarrow.parquet as pq

    table = table.replace_schema_metadata({_SCHEMA_KEY: str(CHUNK_SCHEMA).encode()})
    runs = table.column("run")
    first, last = runs[0].as_py(), runs[-1].as_py()
    folder = Path(folder)
    final = folder / f"runs-{first:07d}-{last:07d}.parquet"
    tmp = final.with_suffix(".parquet.tmp")
    pq.write_table(table, tmp)
    # The checksum first: a chunk in place always has its own beside it.
    digest = hashlib.sha256(tmp.read_bytes()).hexdigest()
    side = _checksum_file(final)
    side_tmp = side.with_name(side.name + ".tmp")
    side_tmp.write_text(f"{digest}  {final.name}\n")
    os.replace(side_tmp, side)
    os.replace(tmp, final)


# Scenario fields added after studies were written, with the value a study written
# before them flew: such a study's runs started from the zero-error start and had no
# python-control budget (which the fast path never reads).
_FIELDS_BEFORE = {"start": "zero-error", "max_evaluations": 1_000_000, "max_wall_s": 1800.0}


def _as_now(fields):
    """A stored study's scenario fields in today's terms (for the resume check)."""
    old = dict(fields)
    for key, value in _FIELDS_BEFORE.items():
        old.setdefault(key, value)
    # k_V_governor followed k_V by value before it followed it by None
    if old.get("k_V_governor") is not None and old.get("k_V_governor") == old.get("k_V"):
        old["k_V_governor"] = None
    return old


def _check_study(out, scenario, *, runs, seed, resume, engine, controller="tangent"):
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


def _default_chunk(missing, slots):
    return max(1, min(_MAX_CHUNK, math.ceil(missing / (_CHUNKS_PER_WORKER * slots))))


def _chunks(missing, chunk_size, slots):
    """The runs of each task: ``chunk_size`` each, or by default shrinking chunks.

    By default each chunk takes :func:`_default_chunk` of the runs still left after the
    chunks before it (at least :data:`_MIN_CHUNK`): large chunks first, small ones
    last, so that the workers finish together instead of one waiting for another's
    last large chunk.  The results do not depend on the chunking.
    """
    if chunk_size:
        return [missing[k:k + chunk_size] for k in range(0, len(missing), chunk_size)]
    chunks, start = [], 0
    while start < len(missing):
        size = max(min(_MIN_CHUNK, len(missing) - start),
                   _default_chunk(len(missing) - start, slots))
        chunks.append(missing[start:start + size])
        start += size
    return chunks


def _write_json(path, data):
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(data, indent=2))
    os.replace(tmp, path)


def _check_int(name, value, *, minimum):
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) \
            or value < minimum:
        raise MonteCarloError(f"{name} = {value!r} must be an integer >= {minimum}")
