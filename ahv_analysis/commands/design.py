"""``ahv-analysis design``: search a variant's free parameters for second-order servos.

Seeded differential evolution over the variant's Scenario fields, every candidate's
cells flown on the fast path on the Dask cluster, resumable; writes ``design.json``,
``pareto.png``, ``index.html``, ``evaluations.jsonl`` and ``timing.json``
(:mod:`ahv_analysis.comparison.design`, ``docs/guide-design.md``).
"""

import json
import sys

from ahv_analysis.outputs import hold_study_folder
from ahv_analysis.commands.flags import add_cluster_arguments, add_scenario_arguments

__all__ = ["add_arguments", "run"]


def add_arguments(parser):
    g = parser.add_argument_group("search")
    g.add_argument("--out", default="out/design", metavar="DIR",
                   help="output folder (default out/design); must be empty unless "
                        "--resume (or --force)")
    g.add_argument("--force", action="store_true",
                   help="start a new search in --out, discarding what it holds")
    g.add_argument("--resume", action="store_true",
                   help="finish the search in --out (same settings), keeping its "
                        "evaluations")
    g.add_argument("--variant", default="tangent", metavar="NAME",
                   help="variant: tangent (the paper's laws retuned) or aux (with the "
                        "servo-aware auxiliary system); default tangent")
    g.add_argument("--cells", default=None, metavar="PCT:DEG,...",
                   help="cells as uncertainty percent:surface limit deg, second-order "
                        "servos (default 20:30)")
    g.add_argument("--runs-per-evaluation", type=int, metavar="N",
                   help="runs per cell for one candidate (default 20; 6 with --quick)")
    g.add_argument("--popsize", type=int, metavar="N",
                   help="population multiplier of differential evolution (default 6; 3 "
                        "with --quick)")
    g.add_argument("--maxiter", type=int, metavar="N",
                   help="generations (default 8; 2 with --quick)")
    g.add_argument("--final-runs", type=int, metavar="N",
                   help="runs per cell for the chosen design (default 200; 20 with "
                        "--quick)")
    g.add_argument("--seed", type=int, default=2020, metavar="S",
                   help="seed of the optimiser and the draws (default 2020)")
    g.add_argument("--no-certify", action="store_true",
                   help="do not re-certify the chosen design's lambda chain")
    g.add_argument("--quick", action="store_true",
                   help="a small search: 6 runs per evaluation, population 3, 2 "
                        "generations, 20 final runs (unless other flags say otherwise)")
    d = parser.add_argument_group("execution")
    add_cluster_arguments(d, connect_timeout=5.0)
    d.add_argument("--no-progress", action="store_true", help="no line per batch")
    d.add_argument("--json", action="store_true", help="print design.json")
    add_scenario_arguments(parser, title="scenario (of every cell, before its own settings)",
                           duration="250")


def run(args):
    import argparse

    from ahv_analysis.comparison.design import QUICK, DesignSettings, run_design
    from ahv_analysis.commands.reproduce import scenario_from_args

    if args.workers < 1:
        raise ValueError(f"--workers = {args.workers!r} must be an integer >= 1")
    if args.resume and args.force:
        raise ValueError("--resume and --force: give one (finish the search, or start "
                         "a new one)")
    flags = argparse.Namespace(scenario=args.scenario, params=args.params, set=args.set,
                               duration=args.duration, seed=None, nominal=False)
    base = scenario_from_args(flags)
    defaults = DesignSettings()
    options = {}
    for name in ("runs_per_evaluation", "popsize", "maxiter", "final_runs"):
        given = getattr(args, name)
        options[name] = given if given is not None else \
            QUICK[name] if args.quick else getattr(defaults, name)
    settings = DesignSettings(variant=args.variant, cells=_cells(args.cells),
                              seed=args.seed, certify=not args.no_certify, **options)
    try:
        with hold_study_folder(args.out, "design", resume=args.resume, force=args.force):
            design = run_design(base, settings, out_dir=args.out, workers=args.workers,
                                scheduler=args.scheduler, resume=args.resume,
                                connect_timeout=args.connect_timeout,
                                progress=not args.no_progress)
    except KeyboardInterrupt:
        print(f"ahv-analysis design: interrupted; the evaluations so far are in "
              f"{args.out}: run again with --resume to finish", file=sys.stderr)
        return 130
    if args.json:
        print(json.dumps(design, indent=2))
    else:
        held = ", ".join(f"{k} {v:.3f}" for k, v in design["fraction_held"].items())
        print(f"design {design['variant']}: {design['ops']} operations, fraction held "
              f"{held}; design.json, pareto.png and index.html in {args.out}")
    return 0


def _cells(text):
    from ahv_analysis.comparison.design import DEFAULT_CELLS

    if text is None:
        return DEFAULT_CELLS
    cells = []
    for item in text.split(","):
        try:
            pct, lim = (float(v) for v in item.split(":"))
        except ValueError:
            raise ValueError(f"--cells {text!r}: each cell is PCT:DEG (e.g. 20:30), got "
                             f"{item!r}") from None
        cells.append((pct, lim))
    return tuple(cells)
