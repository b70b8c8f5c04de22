"""Study: is the paper's controller really low complexity?  Controllers side by side.

Runs the paper's tangent-error controller, the logarithmic-error PPC of Bechlioulis and
Rovithakis, an LQR with integral action and an adaptive back-stepping design with one
update law per uncertain coefficient on the paper's 250-s scenario, nominal and
with seeded ±20 % aerodynamic perturbations (the Monte Carlo study's seeds), and writes
the comparison (``compare.json``, ``compare.csv``, ``compare.md``, figures).

    python studies/controller_comparison.py --out out/controller_comparison        # 8 runs
    python studies/controller_comparison.py --out out/cmp_quick --quick            # 10 s, 1 run

It is ``ahv-analysis compare`` with the study's defaults.
"""

import argparse
import sys

from ahv_analysis.cli import main as cli_main

RUNS = 8
QUICK_RUNS = 1
QUICK_DURATION_S = 10.0


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="out/controller_comparison")
    parser.add_argument("--quick", action="store_true",
                        help=f"{QUICK_RUNS} perturbed run, {QUICK_DURATION_S:g} s each")
    parser.add_argument("--runs", type=int, help=f"perturbed runs (default {RUNS})")
    args = parser.parse_args(argv)
    runs = args.runs if args.runs is not None else QUICK_RUNS if args.quick else RUNS
    command = ["compare", "--out", args.out, "--runs", str(runs)]
    if args.quick:
        command += ["--duration", str(QUICK_DURATION_S)]
    return cli_main(command)


if __name__ == "__main__":
    sys.exit(main())
