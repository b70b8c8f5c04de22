"""Benchmark: start-up time of ``ahv-analysis --help``, of every subcommand's ``--help``
and of ``import ahv_analysis``.

Target (issues 12 and 22): ``ahv-analysis --help`` and ``ahv-analysis COMMAND --help``
of every subcommand under 0.5 s (a subcommand imports its heavy libraries when it
runs, not for its help; ``tests/test_cli_imports.py`` checks which modules the help
loads).  Each command runs in a fresh interpreter (as a user starts it); the median of
``--repeat`` runs is reported.

    python benchmarks/bench_cli.py            # human-readable
    python benchmarks/bench_cli.py --json     # machine-readable

JSON keys: ``benchmark``, ``python``, ``repeat``, ``results`` (per command
``median_s``, ``min_s``, ``target_s``), ``failed`` (the commands over their target).
"""

import argparse
import json
import platform
import statistics
import subprocess
import sys
import time

from ahv_analysis.cli import COMMANDS as SUBCOMMANDS

HELP_TARGET_S = 0.5
CLI = [sys.executable, "-m", "ahv_analysis.cli"]
COMMANDS = {
    "cli_help": CLI + ["--help"],
    "cli_version": CLI + ["--version"],
    **{f"help_{name}": CLI + [name, "--help"] for name in SUBCOMMANDS},
    "import_package": [sys.executable, "-c", "import ahv_analysis"],
    "python_alone": [sys.executable, "-c", "pass"],
}
TARGETS_S = {"cli_help": HELP_TARGET_S,
             **{f"help_{name}": HELP_TARGET_S for name in SUBCOMMANDS}}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=7, help="runs per command (median)")
    parser.add_argument("--json", action="store_true", help="print the result as JSON")
    args = parser.parse_args(argv)
    if args.repeat < 1:
        parser.error(f"--repeat {args.repeat}: must be >= 1")
    results = {}
    for name, cmd in COMMANDS.items():
        times = []
        for _ in range(args.repeat):
            start = time.perf_counter()
            subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
            times.append(time.perf_counter() - start)
        results[name] = {"median_s": statistics.median(times), "min_s": min(times),
                         "target_s": TARGETS_S.get(name)}
    failed = [n for n, r in results.items() if r["target_s"] and r["median_s"] > r["target_s"]]
    report = {"benchmark": "cli", "python": platform.python_version(),
              "repeat": args.repeat, "results": results, "failed": failed}
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        for name, r in results.items():
            target = f" (target {r['target_s']} s)" if r["target_s"] else ""
            print(f"{name:24s} median {r['median_s'] * 1e3:7.1f} ms{target}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
