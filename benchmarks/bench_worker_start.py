"""Benchmark: a cold Dask worker's time to its first run, with and without the shipped module.

Each way starts its own scheduler and one worker as processes on loopback, the worker
with an empty cache folder (``AHV_ANALYSIS_CACHE``), and times from the worker being
connected to the first run's result coming back:

``regenerate``     nothing shipped: the task builds the closed loop, generates the
                   equations from sympy, compiles them with numba, then flies (the
                   behaviour before the module was shipped);
``source``         the client ships the module's source and cache key
                   (:class:`~ahv_analysis.simulation.fast.shipping.ShipModule`): the worker
                   compiles once from the source, then flies;
``machine_code``   the client ships the source with numba's machine code: the worker
                   loads it, then flies.

    python benchmarks/bench_worker_start.py --json
    python benchmarks/bench_worker_start.py --ways machine_code   # one way only

Keys of the JSON output: per way, ``first_run_s`` (worker connected -> first result
[s]), ``worker_start_s`` (process started -> connected [s]), ``shipped_bytes``,
``install_s`` and ``warm_s`` (the plugin's own timings on the worker, null when
nothing was shipped); ``duration_s`` of the run; ``machine``.
"""

import argparse
import json
import os
import socket
import subprocess
import sys
import tempfile
import time

WAYS = ("regenerate", "source", "machine_code")


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--ways", default=",".join(WAYS),
                        help=f"comma-separated, of {', '.join(WAYS)} (default all)")
    parser.add_argument("--duration", type=float, default=250.0,
                        help="simulated time of the first run [s] (default 250)")
    parser.add_argument("--json", action="store_true", help="print the result as JSON")
    args = parser.parse_args(argv)
    ways = [w.strip() for w in args.ways.split(",") if w.strip()]
    unknown = sorted(set(ways) - set(WAYS))
    if unknown or not ways:
        parser.error(f"--ways {args.ways!r}: choose from {', '.join(WAYS)}")
    from ahv_analysis.controllers.scenario import paper_scenario
    from ahv_analysis.simulation.fast.shipping import bundle, warm
    from ahv_analysis.simulation.montecarlo import plan_study

    scenario = paper_scenario(duration=args.duration, uncertainty=0.2,
                              n_points=int(round(args.duration * 10)) + 1)
    plan, fast = plan_study(scenario.to_dict())
    warm(fast, fast.params_vector(plan.base_params), plan.x0)  # machine code on disk
    record = {"duration_s": args.duration}
    for way in ways:
        record[way] = cold_worker(way, scenario, plan, fast, bundle)
    from machine import machine_record      # benchmarks/machine.py, beside this script

    record["machine"] = machine_record()
    if args.json:
        print(json.dumps(record, indent=2))
    else:
        for key, value in record.items():
            print(f"{key:14s} {value}")
    return 0


def cold_worker(way, scenario, plan, fast, make_bundle):
    """One way: a fresh loopback scheduler and empty-cache worker, timed to a first run."""
    from distributed import Client

    from ahv_analysis.simulation.fast.shipping import ShipModule
    from ahv_analysis.simulation.montecarlo import run_chunk, run_seeds

    with tempfile.TemporaryDirectory(prefix="ahv-cold-worker-") as cache:
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            port = s.getsockname()[1]
        address = f"tcp://127.0.0.1:{port}"
        env = dict(os.environ, AHV_ANALYSIS_CACHE=cache,
                   PYTHONPATH=os.pathsep.join(p for p in sys.path if p))
        quiet = subprocess.DEVNULL
        procs = [subprocess.Popen(
            [sys.executable, "-m", "distributed.cli.dask_scheduler", "--host",
             "127.0.0.1", "--port", str(port), "--no-dashboard"],
            env=env, stdout=quiet, stderr=quiet)]
        try:
            with Client(address, timeout="60s") as client:
                spawned = time.perf_counter()
                procs.append(subprocess.Popen(
                    [sys.executable, "-m", "distributed.cli.dask_worker", address,
                     "--host", "127.0.0.1", "--nthreads", "1", "--no-nanny",
                     "--no-dashboard"], env=env, stdout=quiet, stderr=quiet))
                client.wait_for_workers(1, timeout=300)
                connected = time.perf_counter()
                shipped = plugin = None
                if way != "regenerate":
                    shipped = make_bundle(fast, machine_code=way == "machine_code")
                    plugin = ShipModule(shipped, fast.params_vector(plan.base_params),
                                        plan.x0)
                    client.register_plugin(plugin)
                seed = int(run_seeds(2020, 1)[0])
                rows = client.submit(run_chunk, scenario.to_dict(), [0], [seed], "fast",
                                     plan if plugin else None,
                                     pure=False).result(timeout=1800)
                done = time.perf_counter()
                timings = {}
                if plugin is not None:
                    (timings,) = client.run(
                        lambda dask_worker, name=plugin.name:
                        dask_worker.plugins[name].timings).values()
        finally:
            for proc in reversed(procs):
                proc.terminate()
                try:
                    proc.wait(timeout=30)
                except subprocess.TimeoutExpired:
                    proc.kill()
    return {"first_run_s": done - connected, "worker_start_s": connected - spawned,
            "shipped_bytes": shipped.nbytes if shipped else 0,
            "install_s": timings.get("install_s"), "warm_s": timings.get("warm_s"),
            "run_status": rows[0]["status"], "run_wall_time_s": rows[0]["wall_time_s"]}


if __name__ == "__main__":
    sys.exit(main())
