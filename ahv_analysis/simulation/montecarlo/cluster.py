"""The Dask plumbing of a Monte Carlo study: cluster, connection, bounded waits, chunk writing.

:func:`_execute` connects to a scheduler (or starts a loopback ``LocalCluster``),
ships the compiled module to the workers, submits the chunks of runs
(:func:`~ahv_analysis.simulation.montecarlo.worker.run_chunk`) and writes each as it
finishes (:func:`~ahv_analysis.simulation.montecarlo.store.write_chunk`).  No wait is
without a deadline: the scheduler is asked who it is under a hard deadline, a watchdog
ends the study when no worker has been there for ``connect_timeout`` seconds
(:class:`~ahv_analysis.simulation.errors.SchedulerError`, the chunks kept), and
:func:`gather_bounded` gives other task batches the same bounded waits.
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import contextlib
import logging
import math
import os
import threading
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from distributed import Client, LocalCluster

if TYPE_CHECKING:
    import numpy as np

from ahv_analysis.progress import progress_bar, progress_steps
from ahv_analysis.simulation.errors import SchedulerError
from ahv_analysis.simulation.montecarlo.store import (CHUNK_DIR, STUDY_FILE, _write_json,
                                                      result_columns, write_chunk)
from ahv_analysis.simulation.montecarlo.worker import plan_study, run_chunk

__all__ = ["gather_bounded", "LOCAL_CLUSTER_CONFIG"]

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


def _execute(missing: Sequence[int], seeds: np.ndarray, payload: dict[str, Any],
             flown: tuple[str, str, Callable[[Any], dict[str, Any]] | None], out: Path,
             study: dict[str, Any], session: dict[str, Any], *, workers: int,
             scheduler: str | None, chunk_size: int | None, connect_timeout: float, progress: bool,
             total: int, initial: int) -> None:
    """Connect, write ``study.json``, submit the chunks and write each as it finishes.

    ``flown`` is ``(engine, controller, run_check)``; ``session["runs_computed"]`` counts the runs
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

