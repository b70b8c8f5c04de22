"""``ahv-analysis sensitivity``: what drives each headline number (compiled by default).

Varies each choice the paper leaves open alone, over its stated admissible range,
from the scenario the flags describe (default: the paper's, uncalibrated), and writes
``sensitivity.json`` (keys ``baseline``, ``factors``, ``headlines``, ``attribution``,
``quick``, ``engine``, ``wall_time_s``) and one tornado figure per headline number
(``tornado_<key>.png``) to ``--out``
(:mod:`ahv_analysis.simulation.sensitivity`).  ``--quick`` runs about 25 runs, the
full study about 60; both on the compiled fast path unless ``--engine`` says otherwise
(:mod:`ahv_analysis.simulation.engines`).  ``--out`` follows the rule of
:mod:`ahv_analysis.outputs`: checked and locked before the first run, written whole
and atomically, a folder it did not write replaced only with ``--force``.
"""

import json

from ahv_analysis.commands.flags import add_engine_argument, add_out_folder_arguments
from ahv_analysis.commands.reproduce import add_scenario_arguments, scenario_from_args
from ahv_analysis.outputs import owned_output

__all__ = ["add_arguments", "run"]


def add_arguments(parser):
    add_out_folder_arguments(parser, "sensitivity")
    parser.add_argument("--quick", action="store_true",
                        help="two or three values per factor (under 30 s)")
    parser.add_argument("--factors", metavar="NAMES",
                        help="comma-separated factors (default: all; see "
                             "ahv_analysis.simulation.sensitivity.FACTORS)")
    add_engine_argument(parser, default="fast", what="simulator of every run")
    parser.add_argument("--json", action="store_true", help="print the attribution as JSON")
    add_scenario_arguments(parser)


def run(args):
    from ahv_analysis.simulation.sensitivity import run_sensitivity, write_sensitivity

    baseline = scenario_from_args(args)
    factors = None if args.factors is None else [
        f.strip() for f in args.factors.split(",") if f.strip()]
    with owned_output(args.out, "sensitivity", force=args.force) as staging:
        study = run_sensitivity(baseline=baseline, quick=args.quick, factors=factors,
                                engine=args.engine)
        write_sensitivity(study, staging)
    if args.json:
        print(json.dumps(study["attribution"], indent=2))
    else:
        for entry in study["attribution"].values():
            print(entry["text"])
        print(f"{sum(len(f['values']) for f in study['factors'].values())} runs in "
              f"{study['wall_time_s']:.1f} s; sensitivity.json and tornado figures in "
              f"{args.out}")
    return 0
