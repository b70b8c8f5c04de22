"""Benchmark: the Monte Carlo report's client memory against the number of runs.

A small real study (``--seed-runs`` runs of a short scenario, on the fast path) is
flown once; its chunk files are then copied, with the run numbers shifted, into study
folders of each size of ``--runs``, so that every folder holds real rows.  For each
size a fresh process writes the report (``write_robustness_report``, without the
re-simulated worst cases) and reports its peak resident memory; beside it, for
contrast, a fresh process reads the report's columns of every run into one table
(``read_results``), which is what the report held before it aggregated chunk by chunk.

    python benchmarks/bench_report_memory.py --json
    python benchmarks/bench_report_memory.py --runs 20000,200000

Keys of the JSON output: ``sizes``, per number of runs (as a string):
``report_peak_rss_mb`` and ``report_wall_s`` (the report's process), ``table_peak_rss_mb``
(the whole-table read), ``chunks``, ``exact_quantiles`` (from the summary's
``aggregation``); ``target_rss_mb`` (500) and ``targets_met`` (every report under it);
``machine``.
"""

import argparse
import json
import os
import platform
import shutil
import subprocess
import sys
import tempfile

TARGET_RSS_MB = 500.0

# The peak resident memory of this process image: VmHWM (getrusage's ru_maxrss would
# include the parent's peak, inherited across fork).
_PEAK = """
def peak_mb():
    for line in open("/proc/self/status"):
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024
"""

_REPORT = _PEAK + """
import json, sys, time
from ahv_analysis.reporting.robustness import write_robustness_report
t = time.perf_counter()
summary = write_robustness_report(sys.argv[1], rerun_worst=False)
wall = time.perf_counter() - t
print(json.dumps({"rss_mb": peak_mb(), "wall_s": wall, "runs": summary["runs"],
                  "aggregation": summary["aggregation"]}))
"""

_TABLE = _PEAK + """
import json, sys
from ahv_analysis.reporting.robustness import report_columns
from ahv_analysis.simulation.montecarlo import read_results, read_study
study = read_study(sys.argv[1])
table = read_results(sys.argv[1], columns=report_columns(study["scenario"]["params"]))
print(json.dumps({"rss_mb": peak_mb(), "runs": len(table)}))
"""


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", default="2000,20000,200000",
                        help="study sizes, comma-separated (default 2000,20000,200000)")
    parser.add_argument("--seed-runs", type=int, default=200, metavar="N",
                        help="runs of the real study copied into each folder (default 200)")
    parser.add_argument("--json", action="store_true", help="print the result as JSON")
    args = parser.parse_args(argv)
    try:
        sizes = sorted({int(n) for n in args.runs.split(",")})
    except ValueError:
        parser.error(f"--runs {args.runs!r}: give run counts such as 2000,20000")
    if not sizes or sizes[0] < 1:
        parser.error(f"--runs {args.runs!r}: counts must be >= 1")
    if args.seed_runs < 1:
        parser.error(f"--seed-runs {args.seed_runs!r}: must be >= 1")
    from ahv_analysis.controllers.scenario import paper_scenario
    from ahv_analysis.simulation.montecarlo import run_montecarlo

    record = {"sizes": {}, "target_rss_mb": TARGET_RSS_MB}
    with tempfile.TemporaryDirectory(prefix="bench_report_") as tmp:
        seed_dir = os.path.join(tmp, "seed")
        scenario = paper_scenario(duration=5.0, n_points=51, uncertainty=0.2)
        run_montecarlo(scenario, runs=args.seed_runs, seed=2020, out_dir=seed_dir,
                       workers=2, engine="fast", chunk_size=50, progress=False)
        for runs in sizes:
            folder = os.path.join(tmp, f"study-{runs}")
            replicate(seed_dir, folder, runs, args.seed_runs)
            report = _measure(_REPORT, folder)
            table = _measure(_TABLE, folder)
            record["sizes"][str(runs)] = {
                "report_peak_rss_mb": report["rss_mb"], "report_wall_s": report["wall_s"],
                "table_peak_rss_mb": table["rss_mb"],
                "chunks": report["aggregation"]["chunks"],
                "exact_quantiles": report["aggregation"]["exact_quantiles"]}
            assert report["runs"] == runs == table["runs"], (report, table, runs)
            shutil.rmtree(folder)
    record["targets_met"] = all(v["report_peak_rss_mb"] < TARGET_RSS_MB
                                for v in record["sizes"].values())
    record["machine"] = {"platform": platform.platform(), "cpu_count": os.cpu_count(),
                         "python": platform.python_version()}
    if args.json:
        print(json.dumps(record, indent=2))
    else:
        for runs, v in record["sizes"].items():
            print(f"{runs:>8s} runs: report {v['report_peak_rss_mb']:7.1f} MB in "
                  f"{v['report_wall_s']:6.1f} s; whole table {v['table_peak_rss_mb']:7.1f} MB")
    return 0 if record["targets_met"] else 1


def replicate(seed_dir, folder, runs, seed_runs):
    """A study folder of ``runs`` runs: the seed study's chunks, run numbers shifted."""
    import pyarrow as pa
    import pyarrow.compute as pc
    import pyarrow.parquet as pq

    from ahv_analysis.simulation.montecarlo import CHUNK_DIR, STUDY_FILE, write_chunk

    os.makedirs(os.path.join(folder, CHUNK_DIR))
    with open(os.path.join(seed_dir, STUDY_FILE)) as f:
        study = json.load(f)
    study["runs"] = runs
    with open(os.path.join(folder, STUDY_FILE), "w") as f:
        json.dump(study, f)
    chunks = [pq.read_table(os.path.join(seed_dir, CHUNK_DIR, name))
              for name in sorted(os.listdir(os.path.join(seed_dir, CHUNK_DIR)))
              if name.endswith(".parquet")]
    offset = 0
    while offset < runs:
        for chunk in chunks:
            keep = chunk.filter(pc.less(pc.add(chunk["run"], offset), runs))
            if keep.num_rows == 0:
                continue
            shifted = keep.set_column(keep.schema.get_field_index("run"), "run",
                                      pc.add(keep["run"], pa.scalar(offset, pa.int64())))
            # with its checksum, or the report would set it aside
            write_chunk(os.path.join(folder, CHUNK_DIR), shifted)
        offset += seed_runs


def _measure(code, folder):
    out = subprocess.run([sys.executable, "-c", code, folder], check=True,
                         capture_output=True, text=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


if __name__ == "__main__":
    sys.exit(main())
