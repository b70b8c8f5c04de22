"""``ahv-analysis montecarlo``: a Monte Carlo robustness study on Dask, and its report.

Runs ``--runs`` closed-loop runs of the paper's scenario (or ``--scenario`` /
``--set``), each with the aerodynamic coefficients drawn within ``±--uncertainty``
percent (other groups through the scenario's ``uncertainty_<group>`` fields, e.g.
``--set uncertainty_thrust=0.1``), on a ``LocalCluster`` of ``--workers`` processes
or on the scheduler at ``--scheduler``; writes the runs to ``<out>/chunks/*.parquet``
as they finish, then the robustness report (``summary.json``, ``histograms.png``,
``sensitivity.png``, ``worst_cases.png``).  ``--resume`` finishes an interrupted study
in the same folder: without scenario flags it takes the study's own scenario, seed and
size.

The folder is locked for the study's life (:func:`ahv_analysis.outputs.hold_study_folder`):
a second study on the same ``--out`` is refused.  Exit status
(:mod:`ahv_analysis.commands.status`): 0 once every run is accounted for, whatever the
runs' outcomes; 4 when the study could not finish (scheduler, workers: resumable); 130
or 143 when interrupted by SIGINT or SIGTERM (the finished chunks and the session's
bookkeeping are kept).
"""

import argparse
import json
import math
import sys
from pathlib import Path

from ahv_analysis.commands.flags import (add_cluster_arguments, add_engine_argument,
                                        add_scenario_arguments)
from ahv_analysis.commands import status
from ahv_analysis.commands.reproduce import scenario_from_args
from ahv_analysis.outputs import hold_study_folder

# The study and its report (Dask, scipy, matplotlib) are imported where they run:
# --help stays light.

__all__ = ["add_arguments", "run", "DEFAULT_RUNS", "DEFAULT_UNCERTAINTY_PCT",
           "DEFAULT_SEED", "QUICK_RUNS", "QUICK_DURATION_S"]

DEFAULT_RUNS = 1000
DEFAULT_UNCERTAINTY_PCT = 20.0
DEFAULT_SEED = 2020
QUICK_RUNS = 8
QUICK_DURATION_S = 5.0

_HUMAN_KEYS = ("runs", "runs_completed", "runs_all_bounds_held", "runs_alpha_band_held",
               "runs_surface_limit_exceeded", "runs_bounds_held_only_beyond_surface_limit",
               "worst_ratio_eV_betaV", "worst_ratio_egamma_betagamma",
               "worst_alpha_band_margin_deg", "worst_max_abs_delta_e_deg", "wall_time_s",
               "runs_per_second", "engine", "max_worker_rss_mb")


def add_arguments(parser):
    study = parser.add_argument_group("study")
    study.add_argument("--runs", type=int, metavar="N",
                       help=f"number of runs (default {DEFAULT_RUNS}; {QUICK_RUNS} with "
                            "--quick; the study's own with --resume)")
    study.add_argument("--seed", type=int, metavar="S",
                       help=f"seed of the study (default {DEFAULT_SEED}); run i draws "
                            "with SeedSequence(S, spawn_key=(i,))")
    study.add_argument("--uncertainty", type=float, metavar="PCT",
                       help="largest relative deviation of the aerodynamic coefficients "
                            f"[percent] (default {DEFAULT_UNCERTAINTY_PCT:g})")
    study.add_argument("--time-varying", action="store_true",
                       help="time-varying coefficients (Assumption 1) instead of constant")
    study.add_argument("--quick", action="store_true",
                       help=f"a small study: {QUICK_RUNS} runs of {QUICK_DURATION_S:g} s "
                            "(unless --runs / --duration say otherwise)")
    study.add_argument("--envelope", metavar="FILE|paper",
                       help="check each run against this certificate hypothesis on its "
                            "trajectory (an envelope TOML/JSON file, or 'paper' for the "
                            "default envelope); off unless given: the check costs about "
                            "ten flights' time per run")
    add_engine_argument(study, default="auto")
    study.add_argument("--out", default="out/montecarlo", metavar="DIR",
                       help="study folder (default out/montecarlo); must be empty "
                            "unless --resume (or --force)")
    study.add_argument("--resume", action="store_true",
                       help="finish the study in --out, computing only missing runs")
    study.add_argument("--force", action="store_true",
                       help="start a new study in --out, discarding what it holds")
    add_scenario_arguments(parser, title="scenario", duration="250")
    dask = parser.add_argument_group("execution")
    add_cluster_arguments(dask, connect_timeout=5.0)
    dask.add_argument("--chunk-size", type=int, metavar="N",
                      help="runs per task (default: about 4 tasks per worker, at most 50)")
    out = parser.add_argument_group("output")
    out.add_argument("--no-rerun", action="store_true",
                     help="do not simulate and draw the worst cases again")
    out.add_argument("--no-progress", action="store_true", help="no progress bar")
    out.add_argument("--json", action="store_true", help="print summary.json")
    out.add_argument("--target-p", type=float, metavar="P",
                     help="also state the runs without a failure that would show a "
                          "failure probability below P at 95 %% confidence "
                          "(summary.json runs_needed_for_target_p)")


def run(args):
    if not (math.isfinite(args.connect_timeout) and args.connect_timeout > 0):
        raise ValueError(f"--connect-timeout {args.connect_timeout!r}: must be a finite "
                         "number of seconds > 0")
    if args.resume and args.force:
        raise ValueError("--resume and --force: give one (finish the study, or start "
                         "a new one)")
    target = getattr(args, "target_p", None)
    if target is not None and not (math.isfinite(target) and 0.0 < target < 1.0):
        raise ValueError(f"--target-p {target!r}: must be a probability in (0, 1)")
    if args.envelope not in (None, "paper") and not Path(args.envelope).is_file():
        raise ValueError(f"--envelope {args.envelope!r}: the file does not exist (give an "
                         "envelope file, or 'paper' for the default envelope)")
    with hold_study_folder(args.out, "montecarlo", resume=args.resume, force=args.force):
        return _run_locked(args)


def _run_check(envelope):
    """The per-run hypothesis check of ``--envelope`` (None: no check, null columns)."""
    if envelope is None:
        return None
    from ahv_analysis.certify.hypothesis import default_envelope, load_envelope
    from ahv_analysis.certify.hypothesis_trace import StudyCheck

    return StudyCheck.of(default_envelope() if envelope == "paper" else load_envelope(envelope))


def _run_locked(args):
    study = _existing_study(args.out) if args.resume else None
    scenario = _scenario(args, study)      # a refused scenario is said before the imports
    from ahv_analysis.reporting.robustness import write_robustness_report
    from ahv_analysis.simulation.montecarlo import run_montecarlo

    if args.runs is not None:
        runs = args.runs
    elif study is not None:
        runs = study["runs"]
    else:
        runs = QUICK_RUNS if args.quick else DEFAULT_RUNS
    if args.seed is not None:
        seed = args.seed
    else:
        seed = study["seed"] if study is not None else DEFAULT_SEED
    try:
        result = run_montecarlo(scenario, runs=runs, seed=seed, out_dir=args.out,
                                workers=args.workers, scheduler=args.scheduler,
                                resume=args.resume, engine=args.engine,
                                chunk_size=args.chunk_size, progress=not args.no_progress,
                                connect_timeout=args.connect_timeout,
                                run_check=_run_check(args.envelope))
    except KeyboardInterrupt as exc:
        what = "terminated (SIGTERM)" if isinstance(exc, status.Terminated) \
            else "interrupted"
        print(f"ahv-analysis montecarlo: {what}; the finished chunks are in "
              f"{args.out}: run again with --resume to finish", file=sys.stderr)
        return status.TERMINATED if isinstance(exc, status.Terminated) \
            else status.INTERRUPTED
    summary = write_robustness_report(args.out, rerun_worst=not args.no_rerun,
                                      target_p=getattr(args, "target_p", None))
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        print(f"{result.runs_computed} runs computed, {result.runs_in_study} in the study")
        for key in _HUMAN_KEYS:
            value = summary[key]
            print(f"{key:44s} {value:.6g}" if isinstance(value, float)
                  else f"{key:44s} {value}")
        for kind, p in (summary.get("failure_probability") or {}).items():
            bound = (f", one-sided upper {p['upper_one_sided']:.3g}"
                     if p["upper_one_sided"] is not None else "")
            print(f"P({kind}) = {p['estimate']:.3g}, 95 % interval [{p['lower']:.3g}, "
                  f"{p['upper']:.3g}] ({p['failures']} of {p['runs']}{bound})")
        needed = summary.get("runs_needed_for_target_p")
        if needed:
            print(f"runs without a failure to show p < {needed['target_p']:g} at 95 %: "
                  f"{needed['runs']}")
        for failure in summary["failures"][:10]:
            print(f"run {failure['run']} {failure['status']}: {failure['diagnostic']}")
        print(f"results, summary.json and figures in {args.out}")
    # Every run is accounted for: a study's runs are its data, whatever their outcome.
    return status.OK


def _existing_study(out):
    from ahv_analysis.simulation.montecarlo import read_study

    try:
        return read_study(out)
    except ValueError:
        # No study there yet: --resume then starts one (so a script may always pass it).
        return None


def _scenario(args, study):
    """The scenario the flags describe; with --resume and no scenario flag, the study's."""
    shaping = bool(args.scenario or args.params or args.set or args.time_varying
                   or args.quick or args.duration is not None
                   or args.uncertainty is not None)
    if study is not None and not shaping:
        from ahv_analysis.controllers.scenario import Scenario

        return Scenario(**study["scenario"])
    pct = DEFAULT_UNCERTAINTY_PCT if args.uncertainty is None else args.uncertainty
    if not 0.0 < pct < 100.0:
        raise ValueError(f"--uncertainty = {pct!r}: the percentage must be in (0, 100)")
    duration = args.duration
    if duration is None and args.quick:
        duration = QUICK_DURATION_S
    flags = argparse.Namespace(scenario=args.scenario, params=args.params, set=args.set,
                               duration=duration, seed=None, nominal=False)
    return scenario_from_args(flags).replace(uncertainty=pct / 100.0,
                                             time_varying=args.time_varying)

