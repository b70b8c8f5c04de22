"""Benchmark: the tube of time slices (``certify --close --tube``) and the ratio (43).

Targets of issue 24 on a 2-core machine: the whole ``certify --close --tube`` under
10 minutes; ``closed_loops`` containing ``gamma``, ``alpha`` and ``V`` in every slice
and the canard closed.  It times :func:`ahv_analysis.certify.tube.tube` on the default
envelope (wall and CPU time, and the load average, since the machine may be shared)
and the certified ``sup |f_gamma / g_gamma|`` of the default box beside the chain's
quotient; and (``windows_from_flights``) the whole tube at ``--level`` (default +-15 %)
on the consistent-start envelope with its windows stated from 50 flights of that box
and checked on 50 others, flights included in its wall time
(``docs/certificate-tube.md``, "Windows from flights").

    python benchmarks/bench_tube.py            # human-readable
    python benchmarks/bench_tube.py --json     # machine-readable

Exit status 0 when the wall-time target is met (the closure targets are reported as
``closed_loops_all``, ``canard_closes`` and ``meets_closure_target``).
"""

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from machine import machine_record  # noqa: E402

TARGET_WALL_S = 600.0


def main(argv=None):
    from ahv_analysis.certify.hypothesis import default_envelope
    from ahv_analysis.certify.ratio import envelope_boxes, ratio_bracket
    from ahv_analysis.certify.tube import tube
    from ahv_analysis.symbolic.expressions import derive_expressions

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print the result as JSON")
    parser.add_argument("--level", type=float, default=15.0, metavar="PCT",
                        help="uncertainty of the windows-from-flights tube (default 15)")
    args = parser.parse_args(argv)
    if not 0.0 <= args.level < 100.0:
        parser.error(f"--level {args.level!r}: must be a percentage in [0, 100)")

    env = default_envelope()
    expr = derive_expressions(env.to_scenario())
    boxes, coefs, fractions = envelope_boxes(expr, env)
    start = time.perf_counter()
    br = ratio_bracket(expr.f("gamma"), expr.g("gamma"), boxes, coefs, fractions,
                       max_boxes=100000)
    ratio_wall = time.perf_counter() - start

    load_before = os.getloadavg()
    cpu0, start = time.process_time(), time.perf_counter()
    result = tube(env)
    wall, cpu = time.perf_counter() - start, time.process_time() - cpu0
    slices = [{k: s[k] for k in ("t0", "t1", "closed", "closed_loops",
                                 "delta_c_implied_deg")}
              | {"broken_by": (s["broken_by"] or {}).get("quantity")}
              for s in result["slices"]]
    closure_target = all({"gamma", "alpha", "V"} <= set(s["closed_loops"])
                         for s in result["slices"]) and result["canard_closes"]
    level = _windows_level(args.level / 100.0)
    out = {
        "wall_time_s": wall, "cpu_time_s": cpu, "target_wall_time_s": TARGET_WALL_S,
        "meets_wall_target": bool(wall < TARGET_WALL_S),
        "load_average": {"before": list(load_before), "after": list(os.getloadavg())},
        "slices": slices, "closed_loops_all": result["closed_loops_all"],
        "canard_closes": result["canard_closes"],
        "meets_closure_target": bool(closure_target),
        "ratio_default_box": {"found_deg": math.degrees(br["found"]),
                              "certified_deg": math.degrees(br["certified"]),
                              "gap": br["gap"], "converged": br["converged"],
                              "boxes": br["boxes"], "wall_time_s": ratio_wall},
        "windows_from_flights": level,
        "machine": machine_record(),
    }
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        r = out["ratio_default_box"]
        print(f"sup |f_gamma/g_gamma| on the default box: found {r['found_deg']:.2f} deg, "
              f"certified {r['certified_deg']:.2f} deg ({r['wall_time_s']:.1f} s)")
        for s in slices:
            print(f"  [{s['t0']:g}, {s['t1']:g}] s: "
                  + ("closed" if s["closed"] else f"broken by {s['broken_by']}")
                  + f", loops {', '.join(s['closed_loops']) or 'none'}")
        print(f"tube: {wall:.0f} s wall, {cpu:.0f} s CPU (target < {TARGET_WALL_S:.0f} s), "
              f"load {load_before[0]:.1f}; closure target "
              + ("met" if closure_target else "NOT met"))
        w = out["windows_from_flights"]
        print(f"at +-{args.level:g} % with windows from 50 flights: {w['wall_time_s']:.0f} s, "
              f"closed in every slice: {', '.join(w['closed_loops_all'])}; canard "
              f"{w['canard_closes']}; windows held by {w['held']} of {w['runs']} others")
    return 0 if out["meets_wall_target"] and level["meets_wall_target"] else 1


def _windows_level(fraction):
    """The tube at one uncertainty level, its windows from that box's own flights."""
    from ahv_analysis.certify.hypothesis import load_envelope
    from ahv_analysis.certify.tube import tube
    from ahv_analysis.certify.tube_windows import (
        fly_windows,
        windows_from_flights,
        windows_held,
    )

    root = Path(__file__).resolve().parents[1]
    env = load_envelope(root / "ahv_analysis" / "certify" / "data" / "consistent-start.toml")
    env = env.replace(uncertainty={g: fraction for g in ("lift", "drag", "moment")})
    cpu0, start = time.process_time(), time.perf_counter()
    rows = windows_from_flights(fly_windows(env, range(1, 51)), margin=0.2)
    held = windows_held(rows, fly_windows(env, range(1001, 1051)))
    result = tube(env, windows=rows)
    wall, cpu = time.perf_counter() - start, time.process_time() - cpu0
    return {"uncertainty": fraction, "wall_time_s": wall, "cpu_time_s": cpu,
            "meets_wall_target": bool(wall < TARGET_WALL_S),
            "closed_loops_all": result["closed_loops_all"],
            "canard_closes": result["canard_closes"],
            "meets_closure_target": bool({"gamma", "alpha", "V"}
                                         <= set(result["closed_loops_all"])
                                         and result["canard_closes"]),
            "runs": held["count"], "held": held["held"],
            "fraction_held": held["fraction_held"]}


if __name__ == "__main__":
    raise SystemExit(main())
