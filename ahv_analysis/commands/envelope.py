"""``ahv-analysis envelope``: trim and linearise over a velocity x altitude grid.

Grid flags: ``--velocity-min --velocity-max --velocity-points`` [ft/s] and
``--altitude-min --altitude-max --altitude-points`` [ft] (evenly spaced, ends
included); the trim rule flags of ``ahv-analysis trim`` (``--gamma-deg``,
``--alpha-deg`` | ``--delta-c-deg``, ``--params``).  Writes to ``--out DIR``:

* ``envelope.csv``: one row per grid point, the columns of
  :func:`ahv_analysis.analysis.flight_envelope.envelope_columns` (failed points included,
  with their status and error);
* ``unstable_pole.png``: the unstable-pole map;
* ``rhp_zeros.png``: the map of each channel's largest right-half-plane zero.

Prints a summary (``--json``: keys ``csv figures points ok failed``).  ``--out`` is
written atomically (:func:`ahv_analysis.outputs.owned_output`): a rerun replaces the
previous sweep, a folder holding anything else needs ``--force``.
"""

import json
import math
from pathlib import Path

import numpy as np

from ahv_analysis.commands.trim import add_condition_arguments
from ahv_analysis.model.parameters import load_parameters
from ahv_analysis.outputs import add_force_argument, owned_output

# The sweep (python-control, scipy, pandas, matplotlib) is imported by run(): --help
# stays light.

__all__ = ["add_arguments", "run"]


def add_arguments(parser):
    """Flags of ``ahv-analysis envelope``."""
    grid = parser.add_argument_group("grid")
    for name, unit, low, high, points in (("velocity", "ft/s", 5000.0, 9000.0, 9),
                                          ("altitude", "ft", 70000.0, 100000.0, 7)):
        grid.add_argument(f"--{name}-min", type=float, default=low, metavar=unit.upper(),
                          help=f"lowest {name} [{unit}] (default {low:g})")
        grid.add_argument(f"--{name}-max", type=float, default=high, metavar=unit.upper(),
                          help=f"highest {name} [{unit}] (default {high:g})")
        grid.add_argument(f"--{name}-points", type=int, default=points, metavar="N",
                          help=f"number of {name} points (default {points})")
    add_condition_arguments(parser, point=False)
    parser.add_argument("--out", default="out/envelope", metavar="DIR",
                        help="output folder (default out/envelope; created if needed, "
                             "a previous envelope output there replaced)")
    add_force_argument(parser)
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--json", action="store_true", help="print the summary as JSON")


def run(args):
    """Sweep the grid, write CSV and PNG, print a summary."""
    velocities = _grid(args, "velocity")
    altitudes = _grid(args, "altitude")
    if args.alpha_deg is not None:
        rule = {"alpha_deg": args.alpha_deg}
    else:
        rule = {"delta_c_deg": args.delta_c_deg or 0.0}
    pset = load_parameters(args.params)
    # imported once the flags are checked: a refused input is said at once
    from ahv_analysis.analysis.flight_envelope import (
        plot_rhp_zero_map, plot_unstable_pole_map, sweep_envelope)

    out = Path(args.out)
    names = ("envelope.csv", "unstable_pole.png", "rhp_zeros.png")
    with owned_output(out, "envelope", force=args.force) as staging:
        table = sweep_envelope(velocities, altitudes, gamma=math.radians(args.gamma_deg),
                               alpha_rule=rule, params=pset, progress=not args.no_progress,
                               **_envelope_kw(args))
        table.to_csv(staging / names[0], index=False)
        plot_unstable_pole_map(table).savefig(staging / names[1], dpi=120)
        plot_rhp_zero_map(table).savefig(staging / names[2], dpi=120)
    csv = out / names[0]
    figures = [out / names[1], out / names[2]]
    ok = int((table["status"] == "ok").sum())
    summary = {"csv": str(csv), "figures": [str(f) for f in figures],
               "points": len(table), "ok": ok, "failed": len(table) - ok}
    if args.json:
        print(json.dumps(summary, indent=2))
        return 0
    print(f"{len(table)} points ({velocities.size} velocities x {altitudes.size} "
          f"altitudes, parameter set {pset.name}): {ok} trimmed and linearised, "
          f"{len(table) - ok} failed (recorded in the CSV)")
    good = table[table["status"] == "ok"]
    if ok:
        print(f"unstable pole {good['unstable_pole'].min():.4g} .. "
              f"{good['unstable_pole'].max():.4g} 1/s")
    print(f"table {csv}; figures {', '.join(str(f) for f in figures)}")
    return 0


def _envelope_kw(args):
    return {"outside_envelope": args.outside_envelope}


def _grid(args, name):
    low, high = getattr(args, f"{name}_min"), getattr(args, f"{name}_max")
    for end, value in (("min", low), ("max", high)):
        if not np.isfinite(value):
            raise ValueError(f"--{name}-{end} = {value!r} must be a finite number")
    points = getattr(args, f"{name}_points")
    if points < 1:
        raise ValueError(f"--{name}-points = {points} must be >= 1")
    if not low <= high:
        raise ValueError(f"--{name}-min = {low:g} must not exceed --{name}-max = {high:g}")
    if points == 1 and low != high:
        raise ValueError(f"--{name}-points = 1 needs --{name}-min = --{name}-max "
                         f"(got {low:g}, {high:g})")
    return np.linspace(low, high, points)
