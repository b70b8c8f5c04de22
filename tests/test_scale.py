"""Studies at compiled speed: runs on arrays, the shipped module, the compiled iosys.

What is checked, and against what:

* a Monte Carlo worker's run on plain arrays (:func:`run_chunk` with the study's plan)
  gives exactly the numbers of :func:`simulate_fast` on the run's own scenario, whose
  closed loop python-control assembles per run (independent set-up, same solver);
* a study gives the same results whichever engine layout (workers, chunk size) ran it;
* a worker whose cache is empty, on a scheduler and worker started here on loopback,
  installs the module the client ships and loads its machine code (numba's own cache
  statistics say it loaded and did not compile), and flies the same runs;
* :func:`compiled_iosys` is the block-by-block interconnection: the same outputs at a
  state, and the same trajectory from ``control.input_output_response``;
* the default chunks shrink and hold every missing run once; the cache index gives a
  fresh process the same module without generating the equations;
* a worker process that installs a shipped module and flies a chunk imports neither
  python-control, sympy nor matplotlib (each costs a worker start seconds of CPU).

The compiled module comes from the disk cache (generated and compiled once, on a clean
cache, by whichever test needs it first).
"""

import os
import socket
import subprocess
import sys

import control as ct
import numpy as np
import pandas as pd
import pyarrow as pa
import pytest

from ahv_analysis.controllers.closedloop import build_closed_loop
from ahv_analysis.controllers.scenario import paper_scenario
from ahv_analysis.simulation.fast import fast_inputs, simulate_fast
from ahv_analysis.simulation.fast.shipping import ShipModule, bundle, warm
from ahv_analysis.simulation.fast import compiled_iosys
from ahv_analysis.simulation.montecarlo import (TIMING_COLUMNS, plan_study, result_columns,
                                                run_chunk, run_montecarlo, run_seeds)
from ahv_analysis.simulation.montecarlo.store import _perturbed_keys
from ahv_analysis.simulation.montecarlo.worker import _run_one

SCENARIO = paper_scenario(duration=2.0, n_points=21, uncertainty=0.2)
SEED = 14
RUNS = 4


def _frame(rows):
    table = pa.Table.from_pylist(rows, schema=result_columns(SCENARIO.params)).to_pandas()
    return table.drop(columns=list(TIMING_COLUMNS))


@pytest.fixture(scope="module")
def plan():
    plan, fast = plan_study(SCENARIO.to_dict())
    warm(fast, fast.params_vector(plan.base_params), plan.x0)  # compiled, cache written
    return plan, fast


@pytest.fixture(scope="module")
def rows_here(plan):
    seeds = [int(s) for s in run_seeds(SEED, RUNS)]
    return run_chunk(SCENARIO.to_dict(), list(range(RUNS)), seeds, "fast", plan[0])


def test_worker_runs_are_the_runs_of_simulate_fast(plan, rows_here):
    import psutil

    from ahv_analysis.controllers.scenario import Scenario

    seeds = [int(s) for s in run_seeds(SEED, RUNS)]
    base = Scenario(**SCENARIO.to_dict())
    keys = _perturbed_keys(base.params)
    # the python-control closed loop assembled per run, flown by simulate_fast
    per_run = [_run_one(base, simulate_fast, keys, psutil.Process(), i, s, "fast")
               for i, s in enumerate(seeds)]
    # The two starts agree to 1e-12 (below); the step control carries that to the
    # integrator's tolerance on e_V = V - V_ref (two ~6,000 ft/s states, rtol 1e-6):
    # 3e-5 relative on max |e_V| / beta_V seen, so the rows agree to 1e-4.
    pd.testing.assert_frame_equal(_frame(rows_here), _frame(per_run), rtol=1e-4)
    assert all(r["status"] == "completed" for r in rows_here)
    # the parameter vector of a draw is the one of the run's own closed loop, exactly
    from ahv_analysis.model.parameters import load_parameters, perturb_parameters
    from ahv_analysis.model.plant import plant_params

    the_plan, fast = plan
    draw = perturb_parameters(load_parameters(base.params), uncertainty=base.uncertainty,
                              seed=seeds[1])
    values = dict(the_plan.base_params)
    values.update(plant_params(draw, choking=the_plan.choking))
    _, own, x0 = fast_inputs(build_closed_loop(base.replace(seed=seeds[1])))
    np.testing.assert_array_equal(fast.params_vector(values), own)
    # each run starts at its own draw's consistent start: the worker's solve on the
    # compiled outputs finds the python-control closed loop's
    from ahv_analysis.controllers.start import compiled_start

    mine = compiled_start(base.replace(seed=seeds[1]), fast, own, draw,
                          template=the_plan.x0, choking=the_plan.choking).x0
    np.testing.assert_allclose(mine, x0, rtol=1e-12, atol=1e-13)


def test_study_results_identical_whatever_layout_or_chunk_size(tmp_path, rows_here):
    two = run_montecarlo(SCENARIO, runs=RUNS, seed=SEED, out_dir=tmp_path / "two",
                         workers=2, engine="fast", chunk_size=1, progress=False)
    one = run_montecarlo(SCENARIO, runs=RUNS, seed=SEED, out_dir=tmp_path / "one",
                         workers=1, engine="fast", chunk_size=3, progress=False)
    assert len(list((tmp_path / "two" / "chunks").glob("*.parquet"))) == RUNS
    assert len(list((tmp_path / "one" / "chunks").glob("*.parquet"))) == 2
    drop = list(TIMING_COLUMNS)
    pd.testing.assert_frame_equal(two.table.drop(columns=drop), one.table.drop(columns=drop))
    pd.testing.assert_frame_equal(one.table.drop(columns=drop), _frame(rows_here))
    assert two.study["sessions"][0]["startup_s"] > 0


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _worker_report(key):
    """Run on the worker: what it installed, and numba's cache statistics."""
    from ahv_analysis.simulation.fast import cache_dir
    from ahv_analysis.simulation.fast import index as system
    from ahv_analysis.simulation.fast.shipping import installed

    fast = installed(key)
    stats = fast.module.integrate.stats
    return {"installed": fast is not None, "cache_dir": str(cache_dir()),
            "source_there": (cache_dir() / f"{key}.py").is_file(),
            "cache_hits": sum(stats.cache_hits.values()),
            "cache_misses": sum(stats.cache_misses.values()),
            "compiled_here": len(system._COMPILED)}


@pytest.fixture
def loopback_cluster(tmp_path):
    """A Dask scheduler and one worker with an empty cache, started as processes."""
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    env = dict(os.environ, AHV_ANALYSIS_CACHE=str(tmp_path / "worker-cache"),
               PYTHONPATH=os.pathsep.join(p for p in sys.path if p))
    logs = open(tmp_path / "cluster.log", "w")
    scheduler = subprocess.Popen(
        [sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1",
         "--port", str(port), "--dashboard-address", "127.0.0.1:0"], env=env, stdout=logs,
        stderr=logs)
    # (their HTTP servers on a free loopback port: --no-dashboard alone leaves the
    # scheduler's on 8787)
    worker = subprocess.Popen(
        [sys.executable, "-m", "distributed.cli.dask_worker", address, "--host",
         "127.0.0.1", "--nthreads", "1", "--nworkers", "1", "--dashboard-address",
         "127.0.0.1:0", "--no-nanny"], env=env, stdout=logs, stderr=logs)
    try:
        yield address, tmp_path / "worker-cache"
    finally:
        for proc in (worker, scheduler):
            proc.terminate()
            try:
                proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                proc.kill()
        logs.close()


def test_shipped_module_is_loaded_by_a_worker_with_an_empty_cache(plan, rows_here,
                                                                   loopback_cluster):
    from distributed import Client

    address, worker_cache = loopback_cluster
    the_plan, fast = plan
    shipped = bundle(fast)
    assert shipped.key == the_plan.key and shipped.machine_code  # compiled here first
    plugin = ShipModule(shipped, fast.params_vector(the_plan.base_params), the_plan.x0)
    with Client(address, timeout="60s") as client:
        client.wait_for_workers(1, timeout=120)
        assert not worker_cache.exists()  # the worker starts with nothing cached
        client.register_plugin(plugin)
        (report,) = client.run(_worker_report, the_plan.key).values()
        seeds = [int(s) for s in run_seeds(SEED, RUNS)]
        rows = client.submit(run_chunk, SCENARIO.to_dict(), list(range(RUNS)), seeds,
                             "fast", the_plan, pure=False).result(timeout=300)
    assert report["installed"] and report["source_there"]
    assert report["cache_dir"] == str(worker_cache / "fast")
    # numba loaded the shipped machine code: a cache hit, nothing compiled there
    assert report["cache_hits"] >= 1 and report["cache_misses"] == 0
    # and the worker never generated equations nor compiled a closed loop itself
    assert report["compiled_here"] == 0
    pd.testing.assert_frame_equal(_frame(rows), _frame(rows_here))


def test_compiled_iosys_is_the_block_by_block_interconnection():
    scenario = paper_scenario(duration=1.0, n_points=11)
    cl = build_closed_loop(scenario)
    compiled = compiled_iosys(cl)
    assert compiled.state_labels == cl.system.state_labels
    assert compiled.output_labels == cl.system.output_labels
    assert compiled.name == cl.system.name and compiled.ninputs == 0
    # the same outputs and derivative at a state off the trim (rounding only)
    x = cl.x0 * (1 + 1e-3 * np.sin(np.arange(cl.x0.size)))
    for t in (0.0, 0.7):
        np.testing.assert_allclose(compiled.output(t, x, []), cl.system.output(t, x, []),
                                   rtol=1e-11, atol=1e-12)
        np.testing.assert_allclose(compiled.dynamics(t, x, []), cl.system.dynamics(t, x, []),
                                   rtol=1e-10, atol=1e-12)
    # the same trajectory through input_output_response (both Radau, tight tolerances:
    # the difference is the integration error)
    timepts = np.linspace(0.0, scenario.duration, scenario.n_points)
    opts = {"rtol": 1e-10, "atol": 1e-10}
    ref = ct.input_output_response(cl.system, timepts, 0.0, cl.x0, solve_ivp_method="Radau",
                                   solve_ivp_kwargs=opts)
    new = ct.input_output_response(compiled, timepts, 0.0, cl.x0, solve_ivp_method="Radau",
                                   solve_ivp_kwargs=dict(opts, jac=compiled.jacobian))
    assert new.output_labels == ref.output_labels and new.state_labels == ref.state_labels
    scale = np.maximum(np.max(np.abs(ref.outputs), axis=1), 1e-12)
    rel = np.max(np.abs(new.outputs - ref.outputs), axis=1) / scale
    assert rel.max() < 1e-6, cl.system.output_labels[int(np.argmax(rel))]
    # parameters given to input_output_response reach the compiled code
    faster = ct.input_output_response(compiled, timepts, 0.0, cl.x0,
                                      params={"vfilt_filter_omega_n": 2 * scenario.filter_omega_n},
                                      solve_ivp_method="Radau", solve_ivp_kwargs=opts)
    assert not np.allclose(faster.outputs, new.outputs)


def test_default_chunks_shrink_and_cover_every_run_once():
    from ahv_analysis.simulation.montecarlo.cluster import _MAX_CHUNK, _MIN_CHUNK, _chunks

    missing = [i for i in range(1000) if i % 7]  # a resume: some runs already there
    chunks = _chunks(missing, None, 2)
    assert [r for c in chunks for r in c] == missing  # every missing run once, in order
    sizes = [len(c) for c in chunks]
    assert sizes[0] == _MAX_CHUNK and sizes == sorted(sizes, reverse=True)
    assert min(sizes[:-1]) >= _MIN_CHUNK
    # a size given is kept as given
    assert [len(c) for c in _chunks(list(range(10)), 4, 2)] == [4, 4, 2]


def test_cache_index_finds_the_module_without_generating_equations(plan, monkeypatch):
    from ahv_analysis.simulation.fast import index as system
    from ahv_analysis.simulation.fast import wiring

    _, fast = plan
    cl = build_closed_loop(SCENARIO)
    assert system._index_path(cl.system, wiring.structure_key(cl.system)).is_file()

    def refuse(*args, **kwargs):
        raise AssertionError("the equations were generated again")

    # a fresh process: nothing compiled in memory, and no sympy generation allowed
    monkeypatch.setattr(system, "_COMPILED", {})
    monkeypatch.setattr(wiring, "closed_loop_equations", refuse)
    again = system.compile_closed_loop(cl.system)
    assert again.source == fast.source
    assert (again.state_labels, again.output_labels, again.param_names, again.watched,
            again.choking) == (fast.state_labels, fast.output_labels, fast.param_names,
                               fast.watched, fast.choking)


def _worker_config():
    import dask

    from ahv_analysis.simulation.montecarlo import LOCAL_CLUSTER_CONFIG

    return {k: dask.config.get(k) for k in LOCAL_CLUSTER_CONFIG}


def test_local_cluster_runs_with_its_monitoring_slowed_and_leaves_the_config():
    # The study's LocalCluster hands its settings to the worker processes; this
    # process's Dask configuration is as it was afterwards.
    import dask
    from distributed import Client

    from ahv_analysis.simulation.montecarlo.cluster import LOCAL_CLUSTER_CONFIG, _local_cluster

    before = {k: dask.config.get(k) for k in LOCAL_CLUSTER_CONFIG}
    assert before != LOCAL_CLUSTER_CONFIG  # Dask's defaults differ (10 ms profiler ...)
    cluster = _local_cluster(1, [])
    try:
        with Client(cluster) as client:
            (seen,) = client.run(_worker_config).values()
    finally:
        cluster.close()
    assert seen == LOCAL_CLUSTER_CONFIG
    assert {k: dask.config.get(k) for k in LOCAL_CLUSTER_CONFIG} == before


_WORKER = """
import pickle, sys
import ahv_analysis.simulation.fast.shipping, ahv_analysis.simulation.montecarlo
from ahv_analysis.simulation.fast.shipping import install
from ahv_analysis.simulation.montecarlo import run_chunk
with open(sys.argv[1], "rb") as f:
    shipped, fields, seeds, the_plan = pickle.load(f)
imported = sorted(sys.modules)
install(shipped)
rows = run_chunk(fields, list(range(len(seeds))), seeds, "fast", the_plan)
with open(sys.argv[1], "wb") as f:
    pickle.dump((imported, sorted(sys.modules), rows), f)
"""


def test_a_worker_flies_a_shipped_module_without_control_sympy_or_matplotlib(
        plan, rows_here, tmp_path):
    # What a local worker does, in a fresh process: the cluster's preload and the task's
    # module, then the plugin's install and one chunk on the fast path.
    import pickle

    the_plan, fast = plan
    seeds = [int(s) for s in run_seeds(SEED, RUNS)][:1]
    exchange = tmp_path / "worker.pickle"
    exchange.write_bytes(pickle.dumps((bundle(fast), SCENARIO.to_dict(), seeds, the_plan)))
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(p for p in sys.path if p))
    subprocess.run([sys.executable, "-c", _WORKER, str(exchange)], env=env, check=True,
                   timeout=300)
    imported, after_chunk, rows = pickle.loads(exchange.read_bytes())
    heavy = ("control", "sympy", "matplotlib")
    for stage, modules in (("imports", imported), ("chunk", after_chunk)):
        assert not [m for m in modules if m.split(".")[0] in heavy], stage
    pd.testing.assert_frame_equal(_frame(rows), _frame(rows_here[:1]))


def test_a_workers_draw_is_the_draw_of_the_runs_scenario():
    # Source: the scenario of run i, scenario.replace(seed=s), drawn by the closed
    # loop's own parameter_sets; a worker draws with the seed override instead.
    from ahv_analysis.controllers.scenario import parameter_sets

    scenario = SCENARIO.replace(time_varying=True, uncertainty_thrust=0.1)
    for seed in (0, 7, 123456):
        here = parameter_sets(scenario, seed=seed)
        there = parameter_sets(scenario.replace(seed=seed))
        for a, b in zip(here, there):
            assert a.name == b.name
            assert dict(a.coefficients) == dict(b.coefficients)
            assert dict(a.variation) == dict(b.variation)
    assert parameter_sets(scenario, seed=1)[1]["CL_alpha"] != \
        parameter_sets(scenario, seed=2)[1]["CL_alpha"]


def test_finished_waits_on_each_chunk_once(monkeypatch):
    # The client waits on each chunk's future through one callback: re-waiting on the
    # pending set at every completion left a waiter per pending future per call, and the
    # client's memory grew with the study's length (measured: +160 MB over 400 tasks).
    import threading

    import ahv_analysis.simulation.montecarlo.cluster as mc

    class Future:
        def __init__(self, i):
            self.i, self.callbacks = i, []

        def add_done_callback(self, fn):
            self.callbacks.append(fn)

        def result(self, timeout=None):
            return [{"run": self.i}]

    futures = {Future(i): [i] for i in range(6)}
    monkeypatch.setattr(mc, "_worker_count", lambda client, timeout: 1)

    def finish():
        for future in reversed(list(futures)):
            for fn in future.callbacks:
                fn(future)

    threading.Timer(0.2, finish).start()
    got = list(mc._finished(None, futures, 1.0, "out"))
    assert [f.i for f, _ in got] == [5, 4, 3, 2, 1, 0]
    assert [rows for _, rows in got] == [[{"run": i}] for i in (5, 4, 3, 2, 1, 0)]
    assert all(len(f.callbacks) == 1 for f in futures)
