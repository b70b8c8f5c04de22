"""Benchmark: coverage of the rare-event estimators on a limit state of known probability.

The limit state ``g(z) = beta - a.z`` of 16 standard normal inputs with a unit ``a``
(as many inputs as the aerodynamic coefficients the Monte Carlo perturbs) has
``P[g < 0] = Phi(-beta)``.  For each probability, samples per level and method
(``ahv_analysis.comparison.rare_event.estimate_probability``: OpenTURNS cross-entropy
importance sampling or subset sampling), ``--seeds`` independent estimates give the
mean estimate over the truth, the spread of the estimates (empirical coefficient of
variation) beside the one the estimator reports, how often its 95 % interval holds the
truth (``coverage``), and the runs it took.  What decided the default method
(``docs/guide-rare-events.md``).

    python benchmarks/bench_rare_event.py            # human-readable
    python benchmarks/bench_rare_event.py --json     # machine-readable
"""

import argparse
import json

import numpy as np
from scipy.stats import norm

from ahv_analysis.comparison.rare_event import METHODS, estimate_probability

DIM = 16


def study(p, samples, method, seeds):
    beta = norm.isf(p)
    a = np.ones(DIM) / np.sqrt(DIM)
    estimates, cvs, covered, runs, refused = [], [], 0, [], 0
    for seed in range(seeds):
        try:
            r = estimate_probability(lambda Z: beta - np.asarray(Z) @ a, DIM,
                                     samples_per_level=samples, seed=seed, method=method)
        except Exception:       # an estimate OpenTURNS refuses counts as not covering
            refused += 1
            continue
        estimates.append(r["probability"])
        cvs.append(r["coefficient_of_variation"] or float("nan"))
        runs.append(r["runs"])
        covered += bool(r["ci_95"] and r["ci_95"][0] <= p <= r["ci_95"][1])
    est = np.array(estimates)
    return {"p": p, "samples_per_level": samples, "method": method, "seeds": seeds,
            "mean_over_p": float(est.mean() / p), "empirical_cv": float(est.std() / p),
            "reported_cv": float(np.nanmean(cvs)), "coverage": covered / seeds,
            "mean_runs": float(np.mean(runs)), "refused": refused}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=60)
    parser.add_argument("--p", type=float, nargs="+", default=[1e-2, 1e-4, 1e-5])
    parser.add_argument("--samples", type=int, nargs="+", default=[500, 1000, 2000])
    parser.add_argument("--method", nargs="+", default=list(METHODS))
    parser.add_argument("--json", action="store_true", help="print the result as JSON")
    args = parser.parse_args(argv)
    rows = [study(p, n, m, args.seeds) for m in args.method for p in args.p
            for n in args.samples]
    if args.json:
        print(json.dumps(rows, indent=2))
        return
    for r in rows:
        print(f"{r['method']:13s} p={r['p']:<7g} N={r['samples_per_level']:<5d} "
              f"mean/p={r['mean_over_p']:.3f} empirical cv={r['empirical_cv']:.3f} "
              f"reported cv={r['reported_cv']:.3f} coverage={r['coverage']:.2f} "
              f"runs={r['mean_runs']:.0f} refused={r['refused']}")


if __name__ == "__main__":
    main()
