"""``ahv-analysis falsify``: the draw that violates the paper's claims the most.

The robustness map's worst-corner search with the STL robustness of the claims as its
objective (:func:`ahv_analysis.comparison.falsify.falsify`, formula in
:mod:`ahv_analysis.reporting.stl`), its populations flown on a ``LocalCluster`` of
``--workers`` processes; the draw found is flown again on the fast and the
python-control paths.  Writes ``<out>/falsify.json`` (replaced whole, atomically; a
folder this command did not write needs ``--force``).  See
``docs/guide-rare-events.md``.

Exit status (:mod:`ahv_analysis.commands.status`): 0 done (whatever the robustness);
2 refused; 4 the cluster could not finish.
"""

import argparse
import json
import math

from ahv_analysis.commands import status
from ahv_analysis.commands.flags import add_cluster_arguments, add_scenario_arguments
from ahv_analysis.commands.reproduce import scenario_from_args
from ahv_analysis.outputs import add_force_argument, atomic_write_text, owned_output

__all__ = ["add_arguments", "run", "RESULT_FILE"]

RESULT_FILE = "falsify.json"


def add_arguments(parser):
    search = parser.add_argument_group("search")
    search.add_argument("--uncertainty", type=float, default=20.0, metavar="PCT",
                        help="each coefficient deviation within ±PCT percent (default 20)")
    search.add_argument("--evaluations", type=int, default=48, metavar="N",
                        help="runs of the search (default 48, at least 10)")
    search.add_argument("--seed", type=int, default=2020, metavar="S",
                        help="seed of the search (default 2020)")
    search.add_argument("--limit-deg", type=float, default=30.0, metavar="DEG",
                        help="surface position limit of the runs and the claim [deg] "
                             "(default 30)")
    search.add_argument("--actuators", default="ideal",
                        help="actuator model (default ideal: surfaces clipped at the "
                             "limit)")
    search.add_argument("--controller", default="tangent",
                        help="controller (a name of the comparison; default tangent)")
    search.add_argument("--no-reference", action="store_true",
                        help="do not fly the draw found on the python-control path")
    search.add_argument("--out", default="out/falsify", metavar="DIR",
                        help="output folder (default out/falsify)")
    add_force_argument(search)
    add_scenario_arguments(parser, title="scenario", duration="250")
    dask = parser.add_argument_group("execution")
    add_cluster_arguments(dask, connect_timeout=10.0, scheduler=False,
                          workers_note="; 1: no cluster, runs in this process")
    parser.add_argument("--json", action="store_true", help="print falsify.json")


def run(args):
    from ahv_analysis.baselines.registry import get_controller
    from ahv_analysis.controllers.scenario import ACTUATOR_MODELS

    if not (math.isfinite(args.uncertainty) and 0.0 < args.uncertainty < 100.0):
        raise ValueError(f"--uncertainty {args.uncertainty!r}: must be in (0, 100)")
    if args.evaluations < 10:
        raise ValueError(f"--evaluations {args.evaluations!r}: must be an integer >= 10")
    if not (math.isfinite(args.limit_deg) and args.limit_deg > 0.0):
        raise ValueError(f"--limit-deg {args.limit_deg!r}: must be a number > 0")
    if args.actuators not in ACTUATOR_MODELS:
        raise ValueError(f"--actuators {args.actuators!r}: must be one of "
                         f"{', '.join(ACTUATOR_MODELS)}")
    if args.seed < 0 or args.workers < 1:
        raise ValueError(f"--seed {args.seed}, --workers {args.workers}: need seed >= 0 "
                         "and workers >= 1")
    if not (math.isfinite(args.connect_timeout) and args.connect_timeout > 0):
        raise ValueError(f"--connect-timeout {args.connect_timeout!r}: must be a finite "
                         "number of seconds > 0")
    get_controller(args.controller)
    flags = argparse.Namespace(scenario=args.scenario, params=args.params, set=args.set,
                               duration=args.duration, seed=None, nominal=False)
    base = scenario_from_args(flags)
    from ahv_analysis.comparison.falsify import falsify

    with owned_output(args.out, "falsify", force=args.force) as folder:
        settings = dict(uncertainty_pct=args.uncertainty, evaluations=args.evaluations,
                        seed=args.seed, limit_deg=args.limit_deg,
                        actuators=args.actuators, controller=args.controller,
                        reference=not args.no_reference)
        if args.workers == 1:
            result = falsify(base, **settings)
        else:
            result = _on_cluster(base, settings, args.workers, args.connect_timeout,
                                 folder)
        from ahv_analysis.outputs import finite_or_null

        atomic_write_text(folder / RESULT_FILE,
                          json.dumps(finite_or_null(result)[0], indent=2))
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        fast, ref = result["fast"], result["reference"]
        print(f"most-violating draw after {result['evaluations']} runs: robustness "
              f"{fast['robustness']:.4g} (fast), most violated {fast['most_violated']}")
        if ref is not None:
            print(f"on python-control: robustness {ref['robustness']:.4g}, most violated "
                  f"{ref['most_violated']}; confirmed {result['confirmed']}")
        print(f"{RESULT_FILE} in {args.out}")
    return status.OK


def _on_cluster(base, settings, workers, connect_timeout, folder):
    from distributed import Client

    from ahv_analysis.comparison.falsify import falsify
    from ahv_analysis.simulation.montecarlo import gather_bounded
    from ahv_analysis.comparison.rare_event import local_cluster

    cluster = local_cluster(workers)
    try:
        with Client(cluster, timeout=f"{connect_timeout}s") as client:
            client.wait_for_workers(1, timeout=connect_timeout)

            def map_function(f, xs):
                return gather_bounded(client, client.map(f, list(xs), pure=False),
                                      connect_timeout, what="a falsification search",
                                      out=folder)

            return falsify(base, map_function=map_function, **settings)
    finally:
        cluster.close()
