"""Study: 1000 runs of the paper's scenario with ±20 % aerodynamic uncertainty.

Every run draws the lift, drag and moment coefficients within ±20 % of nominal
(Assumption 1 of An et al. 2020; ``--time-varying`` for the time-varying draws), flies
the 250-s scenario of Sect. 4 and is summarized; the robustness report counts the runs
that kept every prescribed bound and the AoA band, those that did so only with surface
deflections beyond the stated limit, and draws the worst cases again.

    python studies/monte_carlo_robustness.py --out out/monte_carlo          # full study
    python studies/monte_carlo_robustness.py --out out/mc_quick --quick     # 8 runs of 5 s

Rerunning the same command resumes an interrupted study (finished chunks are kept in
``<out>/chunks``); ``--scheduler tcp://host:8786`` runs it on an existing Dask cluster.
"""

import argparse
import sys

from ahv_analysis.cli import main as cli_main

RUNS = 1000
UNCERTAINTY_PCT = 20.0
SEED = 2020


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="out/monte_carlo")
    parser.add_argument("--quick", action="store_true",
                        help="8 runs of 5 s (the command's --quick size)")
    parser.add_argument("--time-varying", action="store_true",
                        help="time-varying coefficient draws")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--scheduler", metavar="ADDRESS")
    parser.add_argument("--engine", choices=("auto", "fast", "reference"), default="auto")
    args = parser.parse_args(argv)
    command = ["montecarlo", "--out", args.out, "--resume", "--seed", str(SEED),
               "--uncertainty", str(UNCERTAINTY_PCT), "--workers", str(args.workers),
               "--engine", args.engine]
    command += ["--quick"] if args.quick else ["--runs", str(RUNS)]
    if args.time_varying:
        command.append("--time-varying")
    if args.scheduler:
        command += ["--scheduler", args.scheduler]
    return cli_main(command)


if __name__ == "__main__":
    sys.exit(main())
