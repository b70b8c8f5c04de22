"""``ahv-analysis rare-event``: the probability of a rare failure, by importance sampling.

Estimates ``P[run_score < 0]`` (the run does not reach its duration) over the Monte
Carlo's coefficient draws within ``±--uncertainty`` percent, with OpenTURNS' cross-entropy
importance sampling (``--method subset``: its subset sampling), flying the fast path
on a ``LocalCluster`` of ``--workers`` processes or on ``--scheduler``
(:func:`ahv_analysis.comparison.rare_event.run_rare_event`).  Writes
``<out>/rare_event.json`` and ``<out>/levels.png``; ``--resume`` finishes an
interrupted estimate in the same folder (the levels already flown are read back).
The method, the limit state and the measured validation are in
``docs/guide-rare-events.md``.

Exit status (:mod:`ahv_analysis.commands.status`): 0 done; 2 refused; 4 the cluster
could not finish (resumable); 130 / 143 interrupted (the levels flown are kept).
"""

import argparse
import json
import math
import sys

from ahv_analysis.commands import status
from ahv_analysis.commands.flags import add_cluster_arguments, add_scenario_arguments
from ahv_analysis.commands.reproduce import scenario_from_args
from ahv_analysis.outputs import hold_study_folder

__all__ = ["add_arguments", "run", "DEFAULT_UNCERTAINTY_PCT", "DEFAULT_SAMPLES",
           "QUICK_UNCERTAINTY_PCT", "QUICK_SAMPLES", "DEFAULT_SEED"]

DEFAULT_UNCERTAINTY_PCT = 20.0
DEFAULT_SAMPLES = 1000
DEFAULT_SEED = 2020
QUICK_UNCERTAINTY_PCT = 30.0
QUICK_SAMPLES = 200


def add_arguments(parser):
    est = parser.add_argument_group("estimate")
    est.add_argument("--uncertainty", type=float, metavar="PCT",
                     help="largest relative deviation of the aerodynamic coefficients "
                          f"[percent] (default {DEFAULT_UNCERTAINTY_PCT:g}; "
                          f"{QUICK_UNCERTAINTY_PCT:g} with --quick)")
    est.add_argument("--samples-per-level", type=int, metavar="N",
                     help=f"runs per level (default {DEFAULT_SAMPLES}; {QUICK_SAMPLES} "
                          "with --quick)")
    est.add_argument("--quantile-level", type=float, default=0.1, metavar="Q",
                     help="fraction of a level's runs below its threshold (default 0.1)")
    est.add_argument("--method", choices=("cross-entropy", "subset"),
                     default="cross-entropy",
                     help="OpenTURNS estimator (default cross-entropy importance "
                          "sampling in the standard space)")
    est.add_argument("--seed", type=int, default=DEFAULT_SEED, metavar="S",
                     help=f"seed of the estimator (default {DEFAULT_SEED})")
    est.add_argument("--max-levels", type=int, default=12, metavar="K",
                     help="refuse an estimate that needs more levels (default 12)")
    est.add_argument("--controller", default="tangent",
                     help="controller flown (a name of the comparison; default tangent)")
    est.add_argument("--quick", action="store_true",
                     help=f"a small estimate: {QUICK_SAMPLES} runs per level at "
                          f"±{QUICK_UNCERTAINTY_PCT:g} %% (unless the flags say otherwise)")
    est.add_argument("--out", default="out/rare-event", metavar="DIR",
                     help="output folder (default out/rare-event)")
    est.add_argument("--resume", action="store_true",
                     help="finish the estimate in --out, flying only missing levels")
    est.add_argument("--force", action="store_true",
                     help="start a new estimate in --out, discarding what it holds")
    add_scenario_arguments(parser, title="scenario", duration="250")
    dask = parser.add_argument_group("execution")
    add_cluster_arguments(dask, connect_timeout=10.0)
    out = parser.add_argument_group("output")
    out.add_argument("--no-progress", action="store_true", help="no progress lines")
    out.add_argument("--json", action="store_true", help="print rare_event.json")


def run(args):
    pct = args.uncertainty if args.uncertainty is not None else (
        QUICK_UNCERTAINTY_PCT if args.quick else DEFAULT_UNCERTAINTY_PCT)
    if not (math.isfinite(pct) and 0.0 < pct < 100.0):
        raise ValueError(f"--uncertainty {pct!r}: the percentage must be in (0, 100)")
    samples = args.samples_per_level if args.samples_per_level is not None else (
        QUICK_SAMPLES if args.quick else DEFAULT_SAMPLES)
    if samples < 10:
        raise ValueError(f"--samples-per-level {samples!r}: must be an integer >= 10")
    if not 0.0 < args.quantile_level < 0.5:
        raise ValueError(f"--quantile-level {args.quantile_level!r}: must be in (0, 0.5)")
    if args.seed < 0 or args.max_levels < 1 or args.workers < 1:
        raise ValueError(f"--seed {args.seed}, --max-levels {args.max_levels}, --workers "
                         f"{args.workers}: need seed >= 0, max levels >= 1, workers >= 1")
    if not (math.isfinite(args.connect_timeout) and args.connect_timeout > 0):
        raise ValueError(f"--connect-timeout {args.connect_timeout!r}: must be a finite "
                         "number of seconds > 0")
    if args.resume and args.force:
        raise ValueError("--resume and --force: give one")
    from ahv_analysis.baselines.registry import get_controller

    get_controller(args.controller)
    flags = argparse.Namespace(scenario=args.scenario, params=args.params, set=args.set,
                               duration=args.duration, seed=None, nominal=False)
    scenario = scenario_from_args(flags).replace(uncertainty=pct / 100.0)
    from ahv_analysis.comparison.rare_event import draw_inputs, run_rare_event

    draw_inputs(scenario)                       # refused here, before any flight
    with hold_study_folder(args.out, "rare-event", resume=args.resume, force=args.force):
        try:
            report = run_rare_event(
                scenario, args.out, samples_per_level=samples,
                quantile_level=args.quantile_level, seed=args.seed, method=args.method,
                controller=args.controller, workers=args.workers,
                scheduler=args.scheduler, connect_timeout=args.connect_timeout,
                max_levels=args.max_levels, progress=not args.no_progress)
        except KeyboardInterrupt as exc:
            what = "terminated (SIGTERM)" if isinstance(exc, status.Terminated) \
                else "interrupted"
            print(f"ahv-analysis rare-event: {what}; the levels flown are in {args.out}: "
                  "run again with --resume to finish", file=sys.stderr)
            return status.TERMINATED if isinstance(exc, status.Terminated) \
                else status.INTERRUPTED
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        ci = report["ci_95"]
        interval = "none (no failing run)" if ci is None else f"[{ci[0]:.3g}, {ci[1]:.3g}]"
        print(f"P(run_score < 0) = {report['probability']:.3g}, 95 % interval {interval}, "
              f"{report['runs']} runs in {len(report['levels'])} levels "
              f"({report['method']}, seed {report['seed']}), "
              f"{report['failing_runs']} failing runs")
        print(f"rare_event.json and levels.png in {args.out}")
    return status.OK
