"""Study: altitude-loop gains against tracking margin and surface deflection.

Sweeps k_gamma, k_alpha, k_Q (jointly and one at a time) on the paper's scenario and
plots the tracking margin against the peak canard and elevator deflections.  The runs
start with a flight-path-angle error of 0.2 deg (half of beta_gamma(0)): from the
paper's exact initial trim every error starts at zero and the peak deflections are set
by the trim demand alone, which hides the cost of the gains.  The AoA starts at
3.3 deg so that e_alpha(0) = alpha - (alpha_nom - e_gamma) = 0 (eq. (35)).

    python studies/gain_tradeoff.py --out out/gain_tradeoff            # full study
    python studies/gain_tradeoff.py --out out/gain_tradeoff --quick    # a few seconds

Finished runs are kept in ``runs.csv``; rerunning the same command resumes.
"""

import argparse
import sys

from ahv_analysis.controllers.scenario import paper_scenario
from ahv_analysis.outputs import OutputError, atomic_savefig, hold_study_folder
from ahv_analysis.simulation.sweeps import gain_sweep, plot_gain_tradeoff


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="out/gain_tradeoff")
    parser.add_argument("--duration", type=float, default=60.0,
                        help="simulated time per run [s] (default 60)")
    parser.add_argument("--quick", action="store_true",
                        help="3 factors, joint sweep only, 2-s runs")
    args = parser.parse_args(argv)
    if args.quick:
        factors, gains, duration = (0.5, 1.0, 2.0), ("joint",), 2.0
    else:
        factors = (0.25, 0.5, 1.0, 2.0, 4.0)
        gains, duration = ("joint", "k_gamma", "k_alpha", "k_Q"), args.duration
    scenario = paper_scenario(nominal=True, duration=duration, gamma0_deg=0.2, alpha0_deg=3.3,
                              n_points=int(duration * 10) + 1)
    # The sweep appends each run to runs.csv and resumes from it: the folder is locked
    # for the sweep's life and refused if it holds anything but this sweep.
    try:
        with hold_study_folder(args.out, "gain-tradeoff", resume=True) as out:
            table = gain_sweep(scenario, factors, gains=gains, out_csv=out / "runs.csv")
            fig = plot_gain_tradeoff(table)
            atomic_savefig(fig, out / "gain_tradeoff.png", dpi=110)
    except OutputError as exc:
        print(f"gain_tradeoff: error: {exc}", file=sys.stderr)
        return 2
    print(table.to_string(index=False))
    print(f"table and figure in {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
