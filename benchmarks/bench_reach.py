"""Benchmark: the pitch loop's reach set (``pitch_reach``, docs/certificate-reach.md).

Target of issue 24: the reach set certifies ``|delta_e|`` within the ±30° limit over at
least the first second, with the consistent start at ±20 % coefficient uncertainty.
It runs :func:`ahv_analysis.certify.reach.pitch_reach` (the exact-flow step, 1-ms
steps) over one second for the nominal coefficients, and over 4 ms in 25-µs steps for
the envelope's ±20 %, and ``method="param"`` (the coefficients kept structured) over
20 ms in 25-µs steps at ±20 % (``uncertain_20pct_param``, with ``method`` in each
record), with ``Phi`` held at the trim FER (a stated input). It records
wall and CPU time, the load average, ``reached``, the ``|delta_e|`` bound, where it
first passes the limit and the per-0.1-s windows.

    python benchmarks/bench_reach.py            # human-readable
    python benchmarks/bench_reach.py --json     # machine-readable

Exit status 0 when both runs meet the target (today the ±20 % run does not, see the
docs page).
"""

import argparse
import dataclasses
import json
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from machine import machine_record  # noqa: E402

PHI = (0.3179, 0.3179)        # the trim's FER at the consistent start
TARGET_HORIZON_S = 1.0


def _run(env, horizon, steps, method="flow"):
    from ahv_analysis.certify.reach import pitch_reach

    load = os.getloadavg()
    cpu0, start = time.process_time(), time.perf_counter()
    r = pitch_reach(env, horizon=horizon, steps=steps, inputs={"Phi": PHI}, method=method)
    wall, cpu = time.perf_counter() - start, time.process_time() - cpu0
    within_until = r.first_over if r.first_over is not None else r.reached
    return {"method": method, "horizon_s": horizon, "steps": steps, "reached_s": r.reached,
            "delta_e_max_deg": r.delta_e_max_deg, "first_over_s": r.first_over,
            "within_limit_until_s": within_until,
            "meets_target": bool(r.within_limit and r.reached >= TARGET_HORIZON_S),
            "error": r.error, "windows": r.windows, "wall_time_s": wall,
            "cpu_time_s": cpu, "stepping_s": r.wall_time_s,
            "load_average": {"before": list(load), "after": list(os.getloadavg())}}


def main(argv=None):
    from ahv_analysis.certify.hypothesis import default_envelope

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print the result as JSON")
    args = parser.parse_args(argv)
    env = default_envelope()
    nominal = dataclasses.replace(env, uncertainty={k: 0.0 for k in env.uncertainty})
    out = {"nominal": _run(nominal, 1.0, 1000),
           "uncertain_20pct": _run(env, 0.004, 160),
           "uncertain_20pct_param": _run(env, 0.02, 800, method="param"),
           "target_horizon_s": TARGET_HORIZON_S, "machine": machine_record()}
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        for name in ("nominal", "uncertain_20pct", "uncertain_20pct_param"):
            r = out[name]
            print(f"{name}: reached {r['reached_s']:g} s of {r['horizon_s']:g} s, "
                  f"|delta_e| <= 30 deg until {r['within_limit_until_s']:g} s "
                  f"(max {r['delta_e_max_deg']:.4g} deg), {r['wall_time_s']:.1f} s wall")
    uncertain = out["uncertain_20pct"]["meets_target"] or out["uncertain_20pct_param"][
        "meets_target"]
    return 0 if out["nominal"]["meets_target"] and uncertain else 1


if __name__ == "__main__":
    raise SystemExit(main())
