"""Benchmark: a Monte Carlo study of the 250-s scenario on a LocalCluster, at 1 and 2 workers.

Targets on a 2-core machine: 1000 runs with ±20 % uncertainty in under 5 minutes,
under 500 MB resident memory per worker (issue 5); an ``efficiency`` of at least
0.75 with start-up included, and a steady-state speedup of at least 1.8 from 1 to 2
workers (issue 14).  The wall time is the whole session (cluster start-up, every
run, every Parquet chunk written, the cluster closed); the worker memory is the
largest worker RSS measured inside the tasks (psutil, after each run); the client
memory is this process's peak RSS.

    python benchmarks/bench_montecarlo.py --json                  # the target study
    python benchmarks/bench_montecarlo.py --runs 40 --duration 50 # a smaller look
    python benchmarks/bench_montecarlo.py --workers 2              # one worker count

Keys of the JSON output (stable; the study keys are those of the largest worker
count, the last study run):

===============================  ==============================================================
key                              meaning
===============================  ==============================================================
``runs``, ``duration_s``         the study: runs and simulated time per run [s]
``uncertainty_pct``, ``engine``  its draws and simulator
``workers``                      worker processes of the study reported
``wall_time_s``                  its session's wall time [s]
``startup_s``                    of which start-up: cluster started, module loaded on every
                                 worker, until the first task is submitted [s]
``runs_per_second``              runs / ``wall_time_s``
``steady_runs_per_second``       runs / (``wall_time_s`` - ``startup_s``)
``single_run_s``                 mean integration time of one run measured alone in this
                                 process: ``--alone`` runs spread evenly over the study,
                                 flown before the first study and after each; the mean
                                 of those measurements [s]
``efficiency``                   runs x ``single_run_s`` / (workers x ``wall_time_s``),
                                 ``single_run_s`` here the mean of the measurements just
                                 before and just after the study (the machine drifts)
``simulated_s_per_wall_s``       runs x duration / ``wall_time_s``
``mean_run_wall_time_s``         mean integration time of a run inside the study [s]
``max_worker_rss_mb``            largest worker resident memory [MB]
``client_peak_rss_mb``           peak resident memory of this process (the client) [MB]
``runs_completed`` ...           outcome counts of the robustness summary
``scaling``                      per worker count: ``wall_time_s``, ``startup_s``,
                                 ``runs_per_second``, ``single_run_s`` (its own, above),
                                 ``steady_runs_per_second``,
                                 ``efficiency``, ``max_worker_rss_mb``
``steady_state_speedup``         ``steady_runs_per_second`` at the largest worker count over
                                 the smallest (null with one worker count)
``targets``, ``targets_met``     the targets above and each outcome (null when not measured)
``machine``                      platform, processor, CPU count, Python, NumPy
===============================  ==============================================================
"""

import argparse
import json
import os
import platform
import resource
import sys
import tempfile

import numpy as np

from ahv_analysis.controllers.scenario import paper_scenario
from ahv_analysis.reporting.robustness import summarize_study
from ahv_analysis.simulation.montecarlo import run_chunk, run_montecarlo, run_seeds

TARGET_WALL_S = 300.0
TARGET_RSS_MB = 500.0
TARGET_RUNS = 1000
TARGET_DURATION_S = 250.0
TARGET_EFFICIENCY = 0.75
TARGET_SPEEDUP = 1.8


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=TARGET_RUNS)
    parser.add_argument("--duration", type=float, default=TARGET_DURATION_S,
                        help="simulated time per run [s] (default 250)")
    parser.add_argument("--uncertainty", type=float, default=20.0, metavar="PCT")
    parser.add_argument("--workers", default="1,2",
                        help="worker counts, comma-separated, each a study (default 1,2)")
    parser.add_argument("--engine", choices=("auto", "fast", "reference"), default="auto")
    parser.add_argument("--seed", type=int, default=2020)
    parser.add_argument("--alone", type=int, default=50, metavar="N",
                        help="runs flown alone in this process for single_run_s, spread "
                             "over the study, before the first study and after each "
                             "(default 50)")
    parser.add_argument("--out", help="study folder of the last study (default: temporary)")
    parser.add_argument("--json", action="store_true", help="print the result as JSON")
    args = parser.parse_args(argv)
    try:
        counts = sorted({int(w) for w in args.workers.split(",")})
    except ValueError:
        parser.error(f"--workers {args.workers!r}: give worker counts such as 1,2")
    if not counts or counts[0] < 1:
        parser.error(f"--workers {args.workers!r}: counts must be >= 1")
    if args.alone < 1:
        parser.error(f"--alone {args.alone!r}: must be >= 1")
    scenario = paper_scenario(duration=args.duration, uncertainty=args.uncertainty / 100,
                              n_points=int(round(args.duration * 10)) + 1)
    alone = [single_run_s(scenario, args.seed, args.runs, args.alone, args.engine)]
    scaling, last = {}, None
    with tempfile.TemporaryDirectory(prefix="bench_mc_") as tmp:
        for workers in counts:
            out = args.out if args.out and workers == counts[-1] else \
                os.path.join(tmp, f"study-{workers}")
            result = run_montecarlo(scenario, runs=args.runs, seed=args.seed, out_dir=out,
                                    workers=workers, engine=args.engine,
                                    progress=not args.json)
            summary = summarize_study(result.table, result.study)
            # the machine's speed drifts: each study is measured against the runs flown
            # alone just before it and just after it
            alone.append(single_run_s(scenario, args.seed, args.runs, args.alone,
                                      args.engine))
            scaling[str(workers)] = _study_record(result, summary, workers,
                                                  0.5 * (alone[-2] + alone[-1]))
            last = (result, summary, workers)
    single = float(np.mean(alone))
    result, summary, workers = last
    record = scaling[str(workers)]
    speedup = (record["steady_runs_per_second"]
               / scaling[str(counts[0])]["steady_runs_per_second"]) \
        if len(counts) > 1 else None
    target = args.runs == TARGET_RUNS and args.duration == TARGET_DURATION_S
    report = {
        "runs": summary["runs"], "duration_s": args.duration,
        "uncertainty_pct": args.uncertainty, "workers": workers, "engine": result.engine,
        **{k: record[k] for k in ("wall_time_s", "startup_s", "runs_per_second",
                                  "steady_runs_per_second")},
        "single_run_s": single, "efficiency": record["efficiency"],
        "simulated_s_per_wall_s": result.runs_computed * args.duration / result.wall_time_s,
        "mean_run_wall_time_s": float(result.table["wall_time_s"].mean()),
        "max_worker_rss_mb": summary["max_worker_rss_mb"],
        "client_peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
        "runs_completed": summary["runs_completed"],
        "runs_all_bounds_held": summary["runs_all_bounds_held"],
        "runs_surface_limit_exceeded": summary["runs_surface_limit_exceeded"],
        "scaling": scaling,
        "steady_state_speedup": speedup,
        "target_wall_s": TARGET_WALL_S, "target_rss_mb": TARGET_RSS_MB,
        "is_target_study": target,
        "meets_wall_target": result.wall_time_s < TARGET_WALL_S if target else None,
        "meets_memory_target": summary["max_worker_rss_mb"] < TARGET_RSS_MB,
        "targets": {"efficiency_min": TARGET_EFFICIENCY,
                    "steady_state_speedup_min": TARGET_SPEEDUP,
                    "wall_s_max": TARGET_WALL_S, "worker_rss_mb_max": TARGET_RSS_MB},
        "targets_met": {
            "efficiency": record["efficiency"] >= TARGET_EFFICIENCY
            if target and workers == 2 else None,
            "steady_state_speedup": speedup >= TARGET_SPEEDUP
            if speedup is not None and counts[-1] == 2 and counts[0] == 1 else None,
        },
        "machine": {"platform": platform.platform(), "processor": platform.processor(),
                    "cpu_count": os.cpu_count(), "python": platform.python_version(),
                    "numpy": np.__version__},
    }
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        for key, value in report.items():
            print(f"{key:26s} {value}")
    met = report["meets_memory_target"] and report["meets_wall_target"] is not False \
        and all(v is not False for v in report["targets_met"].values())
    return 0 if met else 1


def single_run_s(scenario, seed, runs, alone, engine):
    """Mean integration time of one run of the study, flown alone in this process [s].

    ``alone`` runs spread evenly over the study's ``runs`` (runs cost differently:
    the first few are not a fair sample), one after the other in this process with no
    study running, after one run that loads the compiled module.
    """
    seeds = [int(s) for s in run_seeds(seed, runs)]
    picked = sorted({int(i) for i in np.linspace(0, runs - 1, min(alone, runs))})
    engine = "fast" if engine == "auto" else engine
    fields = scenario.to_dict()
    run_chunk(fields, [0], seeds[:1], engine)  # load (or compile) the module
    rows = run_chunk(fields, picked, [seeds[i] for i in picked], engine)
    return float(np.mean([r["wall_time_s"] for r in rows]))


def _study_record(result, summary, workers, single):
    session = result.study["sessions"][-1]
    wall = result.wall_time_s
    startup = session.get("startup_s")
    runs = result.runs_computed
    return {"wall_time_s": wall, "startup_s": startup, "runs_per_second": runs / wall,
            "single_run_s": single,
            "steady_runs_per_second": runs / (wall - startup) if startup is not None
            and wall > startup else None,
            "efficiency": runs * single / (workers * wall),
            "max_worker_rss_mb": summary["max_worker_rss_mb"]}


if __name__ == "__main__":
    sys.exit(main())
