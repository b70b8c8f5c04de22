"""``ahv-analysis warm``: compile the shipped closed-loop structures ahead of use.

The fast path compiles a closed loop the first time a process flies it and keeps the
machine code in the cache folder (:mod:`ahv_analysis.simulation.fast`); ``warm``
compiles every structure the toolkit's commands fly
(:data:`ahv_analysis.simulation.fast.warm.STRUCTURES`; ``--list`` names them) now, as
many at a time as there are usable cores, so that the first ``reproduce --fast``,
``montecarlo`` or ``compare`` starts at once.  A structure already in the cache is only
loaded.  ``--json`` prints one record per structure (``name``, ``module``, ``build_s``,
``compile_s``, ``compiled``) and the ``cache`` folder.  Optional: every command compiles
what it needs by itself, saying so on stderr.
"""

import json

__all__ = ["add_arguments", "run"]


def add_arguments(parser):
    parser.add_argument("--structure", action="append", metavar="NAME",
                        help="compile this structure only (repeatable; default: all, "
                             "see --list)")
    parser.add_argument("--processes", type=int, default=None, metavar="N",
                        help="structures compiled at the same time (default: the usable "
                             "cores)")
    parser.add_argument("--list", action="store_true",
                        help="name the structures and exit")
    parser.add_argument("--json", action="store_true", help="print the records as JSON")
    parser.add_argument("--no-progress", action="store_true", help="no progress line")


def run(args):
    from ahv_analysis.simulation.fast.cache import cache_dir
    from ahv_analysis.simulation.fast.warm import STRUCTURES, warm

    if args.list:
        for name, text in STRUCTURES.items():
            print(f"{name:14s} {text}")
        return 0
    if args.processes is not None and args.processes < 1:
        raise ValueError(f"--processes {args.processes}: must be >= 1")
    records = warm(args.structure, processes=args.processes, progress=not args.no_progress)
    if args.json:
        print(json.dumps({"cache": str(cache_dir()), "structures": records}, indent=2))
    else:
        for rec in records:
            print(f"{rec['name']:14s} {rec['module']}  "
                  f"{'compiled' if rec['compiled'] else 'loaded'} in {rec['compile_s']:.1f} s")
        print(f"cache: {cache_dir()}")
    return 0
