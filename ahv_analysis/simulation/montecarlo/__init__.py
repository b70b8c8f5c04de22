"""Monte Carlo robustness studies on dask.distributed: chunks, Parquet, resume.

The package holds one idea per module: the study (:mod:`.study`: seeds,
:func:`run_montecarlo`, the resume check), the result store (:mod:`.store`: the
folder, ``study.json``, the checked Parquet chunks), the worker (:mod:`.worker`: a
chunk of runs flown in one process) and the cluster (:mod:`.cluster`: the Dask
plumbing and its bounded waits).  Every public name is importable from here.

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

from ahv_analysis.simulation.errors import MonteCarloError, SchedulerError
from ahv_analysis.simulation.montecarlo.cluster import LOCAL_CLUSTER_CONFIG, gather_bounded
from ahv_analysis.simulation.montecarlo.store import (CHUNK_DIR, CHUNK_SCHEMA,
                                                      METRIC_COLUMNS, STUDY_FILE,
                                                      TIMING_COLUMNS, CorruptChunkWarning,
                                                      iter_results, read_results,
                                                      read_study, result_columns,
                                                      write_chunk)
from ahv_analysis.simulation.montecarlo.study import StudyResult, run_montecarlo, run_seeds
from ahv_analysis.simulation.montecarlo.worker import (ENGINES, StudyPlan, plan_study,
                                                       resolve_engine, run_chunk,
                                                       simulator)

# pandas and pyarrow are imported where the client reads and writes chunks, not here:
# workers import this package for run_chunk alone, and without them a worker stays
# about 60 MB smaller (the target is 500 MB per worker).

__all__ = ["MonteCarloError", "SchedulerError", "CorruptChunkWarning", "StudyResult",
           "run_montecarlo", "gather_bounded", "run_seeds", "read_results", "iter_results",
           "read_study", "resolve_engine", "simulator", "result_columns", "write_chunk",
           "METRIC_COLUMNS", "TIMING_COLUMNS", "ENGINES", "CHUNK_SCHEMA",
           "STUDY_FILE", "CHUNK_DIR", "LOCAL_CLUSTER_CONFIG", "StudyPlan", "plan_study",
           "run_chunk"]
