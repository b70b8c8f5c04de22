"""``ahv-analysis compare``: the paper's controller beside its baselines.

Runs every controller of ``--controllers`` (default:
:data:`~ahv_analysis.baselines.registry.COMPARED`, tangent, log_ppc, lqr, abs) on the
scenario's nominal plant and on ``--runs`` seeded perturbed plants, and writes ``compare.json``,
``compare.csv``, ``compare.md`` and the figures to ``--out``
(:func:`ahv_analysis.comparison.study.write_comparison`), atomically
(:func:`ahv_analysis.outputs.owned_output`: a rerun replaces the previous comparison, a
folder holding anything else needs ``--force``).  Exit status
(:mod:`ahv_analysis.commands.status`): 0 once every run of every controller is
written, whatever the runs' outcomes (a baseline that breaches its bounds is a result of
the study, and says so in ``compare.json``); 2 for refused input.  ``--nominal`` means
the nominal runs only (``--runs 0``); the other scenario flags are those of
``reproduce``.
"""

import sys

from ahv_analysis.commands.flags import add_engine_argument, add_out_folder_arguments
from ahv_analysis.commands import status
from ahv_analysis.commands.reproduce import add_scenario_arguments, scenario_from_args
from ahv_analysis.outputs import owned_output

#: File names ``compare`` writes (ownership is decided by the marker alone, not by them).
OUTPUT_FILES = ("compare.json", "compare.csv", "compare.md", "trajectories.png",
                "complexity.png", "perturbed.png")

__all__ = ["add_arguments", "run", "DEFAULT_RUNS"]

DEFAULT_RUNS = 4


def add_arguments(parser):
    add_out_folder_arguments(parser, "compare")
    parser.add_argument("--controllers", metavar="NAMES",
                        help="comma-separated controllers (default: tangent,log_ppc,lqr,abs)")
    parser.add_argument("--runs", type=int, default=DEFAULT_RUNS, metavar="N",
                        help=f"perturbed runs per controller (default {DEFAULT_RUNS}; "
                             "0 for the nominal run only); seeds as the Monte Carlo "
                             "study's with --seed")
    parser.add_argument("--no-timing", action="store_true",
                        help="skip the compiled (numba) and Python evaluation timings")
    parser.add_argument("--no-figures", action="store_true", help="tables and JSON only")
    add_engine_argument(parser, default="auto")
    parser.add_argument("--json", action="store_true", help="print compare.json")
    add_scenario_arguments(parser)


def run(args):
    scenario = scenario_from_args(args)     # a refused scenario is said before the imports
    from ahv_analysis.baselines.registry import COMPARED, CONTROLLERS
    from ahv_analysis.comparison.study import markdown_tables, run_comparison, \
        write_comparison

    names = list(COMPARED) if args.controllers is None else \
        [n.strip() for n in args.controllers.split(",") if n.strip()]
    unknown = [n for n in names if n not in CONTROLLERS]
    if unknown or not names:
        raise ValueError(f"--controllers {args.controllers!r}: unknown {unknown}; known: "
                         f"{', '.join(CONTROLLERS)}")
    if args.runs < 0:
        raise ValueError(f"--runs {args.runs}: must be >= 0")
    runs = 0 if args.nominal else args.runs
    with owned_output(args.out, "compare", force=args.force) as staging:
        result = run_comparison(scenario, controllers=names, runs=runs,
                                timing=not args.no_timing, engine=args.engine,
                                progress=lambda msg: print(msg, file=sys.stderr))
        files = write_comparison(result, staging, figures=not args.no_figures)
        text = files["json"].read_text()
    if args.json:
        print(text)
    else:
        print(markdown_tables(result))
        print(f"compare.json, compare.csv, compare.md and figures in {args.out}")
    # Every run is accounted for: stopped runs are data of the comparison.
    return status.OK
