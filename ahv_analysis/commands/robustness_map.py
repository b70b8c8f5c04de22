"""``ahv-analysis robustness-map``: where the guarantees survive limited actuators.

Monte Carlo cells over uncertainty level × surface position limit × actuator model ×
controller, on the same Dask machinery as ``montecarlo`` (one study per cell, one
cluster for the map), then a worst-corner search per controller and uncertainty
level; writes ``map.json``, ``timing.json``, a heat map per controller and
``index.html`` (:mod:`ahv_analysis.comparison.robustness_map`).
"""

import json
import sys

from ahv_analysis.commands.flags import (add_cluster_arguments, add_engine_argument,
                                        add_scenario_arguments)
from ahv_analysis.outputs import hold_study_folder

__all__ = ["add_arguments", "run", "DEFAULT_RUNS_PER_CELL", "QUICK"]

DEFAULT_RUNS_PER_CELL = 40
DEFAULT_WORST_CORNER_EVALS = 48
# --quick: a small grid of short runs (each still flies the whole closed loop)
QUICK = {"uncertainty_pct": (20.0,), "limits_deg": (15.0, 30.0), "runs_per_cell": 4,
         "duration": 10.0, "worst_corner_evals": 10}


def add_arguments(parser):
    grid = parser.add_argument_group("map")
    grid.add_argument("--out", default="out/robustness-map", metavar="DIR",
                      help="map folder (default out/robustness-map); must be empty unless "
                           "--resume (or --force)")
    grid.add_argument("--force", action="store_true",
                      help="start a new map in --out, discarding what it holds")
    grid.add_argument("--controllers", default="tangent", metavar="NAMES",
                      help="comma-separated controllers: tangent, log_ppc, lqr, abs "
                           "(default tangent)")
    grid.add_argument("--uncertainty", metavar="PCTS",
                      help="comma-separated uncertainty levels [percent] (default "
                           "5,10,15,20,25,30; 0 is one nominal run)")
    grid.add_argument("--limits", metavar="DEGS",
                      help="comma-separated surface position limits [deg] (default "
                           "15,20,30,45,60)")
    grid.add_argument("--actuators", default="ideal,second-order", metavar="MODELS",
                      help="comma-separated actuator models (default ideal,second-order)")
    grid.add_argument("--runs-per-cell", type=int, metavar="N",
                      help=f"runs per cell (default {DEFAULT_RUNS_PER_CELL}; "
                           f"{QUICK['runs_per_cell']} with --quick)")
    grid.add_argument("--seed", type=int, default=2020, metavar="S",
                      help="seed of every cell's study (default 2020)")
    grid.add_argument("--worst-corner-evals", type=int, metavar="N",
                      help="fast-path runs per worst-corner search, 0 for none (default "
                           f"{DEFAULT_WORST_CORNER_EVALS}; {QUICK['worst_corner_evals']} "
                           "with --quick)")
    grid.add_argument("--worst-corner-limit", type=float, default=30.0, metavar="DEG",
                      help="position limit of the worst-corner searches (default 30)")
    grid.add_argument("--worst-corner-actuators", default="ideal", metavar="MODEL",
                      help="actuator model of the worst-corner searches (default ideal)")
    grid.add_argument("--quick", action="store_true",
                      help="uncertainty 20 %%, limits 15,30 deg, 4 runs of 10 s per "
                           "cell, 10-run searches (unless other flags say otherwise)")
    grid.add_argument("--resume", action="store_true",
                      help="finish the map in --out (same settings), keeping what is done")
    add_engine_argument(grid, default="fast", what="simulator of the cells and searches",
                        note="; the worst corners are always confirmed on python-control")
    dask = parser.add_argument_group("execution")
    add_cluster_arguments(dask, connect_timeout=5.0)
    dask.add_argument("--no-progress", action="store_true", help="no line per cell")
    dask.add_argument("--json", action="store_true", help="print map.json")
    add_scenario_arguments(parser, title="scenario (of every cell, before its own settings)",
                           duration="250; 10 with --quick")


def run(args):
    import argparse

    from ahv_analysis.commands.reproduce import scenario_from_args
    from ahv_analysis.comparison.robustness_map import (DEFAULT_LIMITS_DEG,
                                                        DEFAULT_UNCERTAINTY_PCT, MapSettings,
                                                        run_robustness_map)

    if args.workers < 1:
        raise ValueError(f"--workers = {args.workers!r} must be an integer >= 1")
    duration = args.duration
    if duration is None and args.quick:
        duration = QUICK["duration"]
    flags = argparse.Namespace(scenario=args.scenario, params=args.params, set=args.set,
                               duration=duration, seed=None, nominal=False)
    base = scenario_from_args(flags)
    quick = args.quick
    settings = MapSettings(
        controllers=_names("--controllers", args.controllers),
        actuators=_names("--actuators", args.actuators),
        uncertainty_pct=_numbers("--uncertainty", args.uncertainty,
                                 QUICK["uncertainty_pct"] if quick else DEFAULT_UNCERTAINTY_PCT),
        limits_deg=_numbers("--limits", args.limits,
                            QUICK["limits_deg"] if quick else DEFAULT_LIMITS_DEG),
        runs_per_cell=args.runs_per_cell if args.runs_per_cell is not None
        else QUICK["runs_per_cell"] if quick else DEFAULT_RUNS_PER_CELL,
        seed=args.seed,
        worst_corner_evals=args.worst_corner_evals if args.worst_corner_evals is not None
        else QUICK["worst_corner_evals"] if quick else DEFAULT_WORST_CORNER_EVALS,
        worst_corner_limit_deg=args.worst_corner_limit,
        worst_corner_actuators=args.worst_corner_actuators)
    if args.resume and args.force:
        raise ValueError("--resume and --force: give one (finish the map, or start a new "
                         "one)")
    try:
        # One lock for writers and resumers alike, the folder checked before any cell.
        with hold_study_folder(args.out, "robustness-map", resume=args.resume,
                               force=args.force):
            result = run_robustness_map(base, settings, out_dir=args.out,
                                        workers=args.workers, scheduler=args.scheduler,
                                        resume=args.resume, engine=args.engine,
                                        progress=not args.no_progress,
                                        connect_timeout=args.connect_timeout)
    except KeyboardInterrupt:
        print(f"ahv-analysis robustness-map: interrupted; finished cells are in {args.out}: "
              "run again with --resume to finish", file=sys.stderr)
        return 130
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        print(f"{len(result['cells'])} cells, {len(result['worst_corner'])} worst corners; "
              f"map.json, heat maps and index.html in {args.out}")
    return 0


def _names(flag, text):
    names = tuple(v.strip() for v in text.split(",") if v.strip())
    if not names:
        raise ValueError(f"{flag} {text!r}: give at least one name")
    return names


def _numbers(flag, text, default):
    if text is None:
        return tuple(float(v) for v in default)
    try:
        values = tuple(float(v) for v in text.split(",") if v.strip())
    except ValueError:
        raise ValueError(f"{flag} {text!r}: expected comma-separated numbers") from None
    if not values:
        raise ValueError(f"{flag} {text!r}: give at least one number")
    return values
