"""Where a cold compile of a closed loop spends its time, structure by structure (issue 26).

Usage::

    python benchmarks/bench_compile.py [--json] [--structure NAME ...] [--processes N]

Each structure (:data:`ahv_analysis.simulation.fast.warm.STRUCTURES`: the paper's
closed loop with the Rayleigh and the constant choking limit, and the baselines
``log_ppc``, ``lqr``, ``abs``) is compiled in a fresh Python process into an empty
temporary cache folder (``AHV_ANALYSIS_CACHE``; ``NUMBA_CACHE_DIR`` is unset there),
so nothing of the user's cache is read or written; then a second fresh process loads
it from that folder.  The folder is removed at the end.

Keys of the JSON output (stable):

=======================  ==================================================================
key                      meaning
=======================  ==================================================================
``structures``           one record per structure, by name:
``  cold_s``             wall time of the cold compile in its process, from the built
                         python-control system to every entry point compiled [s]
``  build_s``            building the python-control closed loop (trim included) [s]
``  equations_s``        the block diagram evaluated on sympy symbols (assignments) [s]
``  derivatives_s``      the exact Jacobian and ``df/dt`` by the chain rule (sympy) [s]
``  codegen_s``          common subexpressions (``sympy.cse``) and printing the source [s]
``  numba_parts_s``      wall time of the child processes compiling the parts of the long
                         functions (absent with ``--processes 1``) [s]
``  numba_parts_cpu_s``  the sum of their compile times [s]
``  numba_<fn>_s``       compiling (or, for the parts compiled by the children, loading and
                         linking) each entry point: ``rhs``, ``jac``, ``outputs``, ``watch``,
                         ``outputs_many``, ``integrate`` (the solver), ``dense_many`` [s]
``  cpu_s``              CPU time of the cold compile, this process and its child processes
                         [s]: what the compile costs whatever else the machine runs
``  processes``          child processes used (0: none)
``  warm_s``             a second process finding the structure in the cache and loading its
                         machine code [s]
``  source_lines``       lines of the generated module
``  target_s``           the cold-compile target: 60 s for the paper's closed loop
                         (``tangent``), 20 s for each other structure
``  target_met``         ``cold_s <= target_s``
``load_average``         the 1-minute load average before and after the run
``machine``              platform, processor, CPU count, Python, numba
=======================  ==================================================================

The targets are stated for a quiet machine with two cores; under load the numbers
grow with the load average, which is recorded with them.
"""

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TARGETS = {"tangent": 60.0}
DEFAULT_TARGET = 20.0


def main(argv=None):
    from ahv_analysis.simulation.fast.warm import STRUCTURES

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print the JSON record only")
    parser.add_argument("--structure", action="append", choices=sorted(STRUCTURES),
                        help="measure this structure only (repeatable; default: all)")
    parser.add_argument("--processes", type=int, default=None, metavar="N",
                        help="child processes compiling the parts (default: the usable "
                             "cores; 1: none)")
    parser.add_argument("--child", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.processes is not None and args.processes < 1:
        parser.error(f"--processes {args.processes!r}: must be >= 1")
    if args.child:
        print(json.dumps(_child(args.child, args.processes)))
        return 0
    names = args.structure or list(STRUCTURES)
    record = {"load_average": {"before": os.getloadavg()[0]}, "structures": {}}
    for name in names:
        folder = tempfile.mkdtemp(prefix="ahv-bench-compile-")
        try:
            cold = _run_child(name, folder, args.processes)
            warm = _run_child(name, folder, args.processes)
        finally:
            shutil.rmtree(folder, ignore_errors=True)
        cold["warm_s"] = warm["cold_s"]
        cold["target_s"] = TARGETS.get(name, DEFAULT_TARGET)
        cold["target_met"] = cold["cold_s"] <= cold["target_s"]
        record["structures"][name] = cold
        if not args.json:
            print(f"{name:18s} cold {cold['cold_s']:6.1f} s  warm {cold['warm_s']:5.1f} s  "
                  f"(target {cold['target_s']:g} s)", file=sys.stderr)
    record["load_average"]["after"] = os.getloadavg()[0]
    from machine import machine_record      # benchmarks/machine.py, beside this script

    record["machine"] = machine_record()
    if args.json:
        print(json.dumps(record, indent=2))
    else:
        for name, rec in record["structures"].items():
            print(name)
            for key, value in rec.items():
                print(f"  {key:22s} {value}")
    return 0 if all(r["target_met"] for r in record["structures"].values()) else 1


def _run_child(name, folder, processes):
    env = dict(os.environ, AHV_ANALYSIS_CACHE=folder, AHV_ANALYSIS_PROGRESS="off")
    env.pop("NUMBA_CACHE_DIR", None)
    cmd = [sys.executable, str(Path(__file__).resolve()), "--child", name]
    if processes is not None:
        cmd += ["--processes", str(processes)]
    done = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=3600,
                          check=False)
    if done.returncode != 0:
        raise RuntimeError(f"compiling {name} failed:\n{done.stderr[-3000:]}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def _child(name, processes):
    from ahv_analysis.simulation.fast import index as fast_system
    from ahv_analysis.simulation.fast.warm import closed_loop_of
    from ahv_analysis.simulation.fast.wiring import structure_key

    import resource

    start = time.perf_counter()
    cl, monitor = closed_loop_of(name)
    built = time.perf_counter()
    timings = {"build_s": built - start}
    cpu = time.process_time()
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    key = structure_key(cl.system, monitor=monitor)
    fast = fast_system._compile(cl.system, key, monitor, progress=False,
                                processes=processes, timings=timings)
    timings["cold_s"] = time.perf_counter() - built
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    timings["cpu_s"] = (time.process_time() - cpu + after.ru_utime + after.ru_stime
                        - children.ru_utime - children.ru_stime)
    timings.pop("compiled", None)
    timings["source_lines"] = Path(fast.source).read_text().count("\n")
    return timings


if __name__ == "__main__":
    sys.exit(main())
