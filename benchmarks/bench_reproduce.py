"""Benchmark: the main job, ``ahv-analysis reproduce``, on each engine, side by side.

Target (issue 22): ``reproduce`` on its default engine (``compiled-iosys``) takes at
most 0.2 times as long as ``reproduce --engine reference``, the whole command measured
(start of the interpreter, imports, the run, figures, files).  Each engine's command
runs in a fresh interpreter, in turn, ``--repeat`` times (the median is reported); the
compiled modules are expected in the cache (the first run of a fresh clone compiles
them: run once before measuring).

    python benchmarks/bench_reproduce.py [--duration S] [--repeat N] [--json]

JSON keys: ``benchmark``, ``duration_s``, ``repeat``, ``results`` (per engine
``command_s`` (median wall time of the command), ``integration_s`` and ``nfev`` (from
its ``summary.json``: ``wall_time_s``, ``nfev``)), ``ratio`` (default engine's
``command_s`` / reference's), ``integration_ratio``, ``target_ratio``, ``target_met``,
``load_average``.
"""

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ENGINES = ("compiled-iosys", "reference", "fast")
TARGET_RATIO = 0.2


def _run(engine, duration, out):
    cmd = [sys.executable, "-m", "ahv_analysis.cli", "reproduce", "--engine", engine,
           "--out", str(out), "--no-progress", "--json"]
    if duration is not None:
        cmd += ["--duration", str(duration)]
    start = time.perf_counter()
    done = subprocess.run(cmd, capture_output=True, text=True, check=True,
                          env=dict(os.environ, MPLBACKEND="Agg"))
    wall = time.perf_counter() - start
    summary = json.loads(done.stdout)
    return wall, summary


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, help="simulated time [s] (default 250)")
    parser.add_argument("--repeat", type=int, default=1, help="runs per engine (median)")
    parser.add_argument("--json", action="store_true", help="print the result as JSON")
    args = parser.parse_args(argv)
    if args.repeat < 1:
        parser.error(f"--repeat {args.repeat}: must be >= 1")
    runs = {e: [] for e in ENGINES}
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(args.repeat):
            for engine in ENGINES:
                runs[engine].append(_run(engine, args.duration, Path(tmp) / f"{engine}-{k}"))
    results = {}
    for engine, measured in runs.items():
        results[engine] = {
            "command_s": statistics.median(w for w, _ in measured),
            "integration_s": statistics.median(s["wall_time_s"] for _, s in measured),
            "nfev": measured[-1][1]["nfev"], "engine": measured[-1][1]["engine"]}
    ratio = results["compiled-iosys"]["command_s"] / results["reference"]["command_s"]
    report = {"benchmark": "reproduce", "duration_s": args.duration or 250.0,
              "repeat": args.repeat, "results": results, "ratio": ratio,
              "integration_ratio": results["compiled-iosys"]["integration_s"]
              / results["reference"]["integration_s"],
              "target_ratio": TARGET_RATIO, "target_met": ratio <= TARGET_RATIO,
              "load_average": os.getloadavg()}
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        for engine, r in results.items():
            print(f"{engine:16s} command {r['command_s']:7.2f} s   integration "
                  f"{r['integration_s']:7.3f} s   {r['nfev']} evaluations")
        print(f"default / reference: {ratio:.3f} (target <= {TARGET_RATIO}); integration "
              f"{report['integration_ratio']:.3f}")
    return 0 if report["target_met"] else 1


if __name__ == "__main__":
    sys.exit(main())
