"""Benchmark: one trim, one linearisation and a 20 x 20 envelope.

Targets of issue 2 on a 2-core machine: a trim under 50 ms, a linearisation under
100 ms, a 20 x 20 envelope (trim and linearise at every point) under 30 s.  The trim
and the linearisation are timed as the median of ``--repeat`` calls after one warm-up
call (imports and caches apart); the envelope is timed once, as a user runs it.

    python benchmarks/bench_model.py            # human-readable
    python benchmarks/bench_model.py --json     # machine-readable
"""

import argparse
import json
import math
import platform
import statistics
import time

import numpy as np

from ahv_analysis.analysis.flight_envelope import sweep_envelope
from ahv_analysis.analysis.linearize import linearize_at_trim
from ahv_analysis.analysis.trim import find_trim

TARGETS_S = {"trim": 0.050, "linearize": 0.100, "envelope_20x20": 30.0}
# The paper's initial condition (Sect. 4).
CONDITION = {"V": 6000.0, "h": 80000.0, "gamma": 0.0, "alpha": math.radians(3.5)}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=20,
                        help="calls per timing of trim and linearisation (median)")
    parser.add_argument("--grid", type=int, default=20,
                        help="envelope grid points per axis (target: 20)")
    parser.add_argument("--json", action="store_true", help="print the result as JSON")
    args = parser.parse_args(argv)
    if args.repeat < 1 or args.grid < 1:
        parser.error("--repeat and --grid must be >= 1")

    def trim():
        return find_trim(CONDITION["V"], CONDITION["h"], CONDITION["gamma"],
                         alpha=CONDITION["alpha"])

    point = trim()
    measured = {
        "trim": _median_time(trim, args.repeat),
        "linearize": _median_time(lambda: linearize_at_trim(point), args.repeat),
    }
    start = time.perf_counter()
    table = sweep_envelope(np.linspace(5000.0, 9000.0, args.grid),
                           np.linspace(70000.0, 100000.0, args.grid), progress=False)
    measured[f"envelope_{args.grid}x{args.grid}"] = time.perf_counter() - start

    report = {
        "machine": {"python": platform.python_version(), "processor": platform.machine()},
        "envelope_points": len(table),
        "envelope_points_ok": int((table["status"] == "ok").sum()),
        "results": {},
    }
    for name, seconds in measured.items():
        target = TARGETS_S.get(name)
        report["results"][name] = {
            "seconds": seconds,
            "target_seconds": target,
            "ratio_to_target": seconds / target if target else None,
            "meets_target": seconds < target if target else None,
        }
    if args.json:
        print(json.dumps(report, indent=2))
        return 0
    print(f"{'benchmark':16s} {'measured':>12s} {'target':>10s} {'ratio':>7s}")
    for name, res in report["results"].items():
        target = res["target_seconds"]
        ratio = f"{res['ratio_to_target']:.3f}" if target else "-"
        print(f"{name:16s} {_ms(res['seconds']):>12s} {_ms(target) if target else '-':>10s} "
              f"{ratio:>7s}")
    print(f"envelope: {report['envelope_points_ok']} of {report['envelope_points']} points "
          "trimmed and linearised (the rest recorded as failed)")
    return 0


def _median_time(func, repeat):
    func()                                       # warm-up: first-call costs apart
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        func()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def _ms(seconds):
    return f"{seconds * 1000:.1f} ms" if seconds < 1.0 else f"{seconds:.2f} s"


if __name__ == "__main__":
    raise SystemExit(main())
