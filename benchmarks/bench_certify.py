"""Benchmark: the whole certificate of the default envelope.

Target of issue 4 on a 2-core machine: the certificate for the default envelope (the
paper's scenario) in under 60 s, with every bracket's gap below 5 % of its value.  The
wall time is one :func:`certify` call after the imports, expression derivation
included (its cache is cleared first), as ``ahv-analysis certify`` runs it; the
re-check of the saved certificate is timed too.

    python benchmarks/bench_certify.py            # human-readable
    python benchmarks/bench_certify.py --json     # machine-readable

It also compares the two bounding functions of the branch-and-bound (issue 15, item
5) side by side -- ``interval`` (arb balls), ``relaxation`` (the verified cvxpy LP
relaxation) and ``both`` -- on the default envelope and on a fixed-point envelope (the
default widened once by the closure's implied boxes, the wide boxes a fixed point
produces), each with ``--max-boxes`` per bracket: key ``bounding``, per envelope and
function ``wall_time_s``, ``boxes``, ``max_gap``, ``certified`` (per bracket), and the
re-check of that certificate: ``recheck_ok``, ``recheck_wall_time_s`` (one call, from
the JSON text; the relaxation's bounds come from the stored LP duals, no solver) and
``certificate_bytes`` (its JSON text, duals included).  ``--skip-bounding`` leaves it
out.
"""

import argparse
import json
import platform
import tempfile
import time
from pathlib import Path

from ahv_analysis.certify import certify, recheck_certificate
from ahv_analysis.certify.hypothesis import default_envelope
from ahv_analysis.symbolic.expressions import derive_expressions

TARGET_WALL_S = 60.0
TARGET_GAP = 0.05


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tolerance", type=float, default=0.01,
                        help="refinement tolerance (default 0.01, the command's default)")
    parser.add_argument("--json", action="store_true", help="print the result as JSON")
    parser.add_argument("--skip-bounding", action="store_true",
                        help="leave out the comparison of the bounding functions")
    parser.add_argument("--max-boxes", type=int, default=2000,
                        help="ball evaluations per bracket in the comparison (default 2000)")
    args = parser.parse_args(argv)
    if not 0.0 < args.tolerance < 1.0:
        parser.error("--tolerance must be in (0, 1)")

    envelope = default_envelope()
    derive_expressions.cache_clear()
    start = time.perf_counter()
    cert = certify(envelope, tolerance=args.tolerance)
    wall = time.perf_counter() - start
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "certificate.json"
        cert.to_json(path)
        start = time.perf_counter()
        recheck = recheck_certificate(path)
        recheck_wall = time.perf_counter() - start
    gaps = {f"{q} {loop}": b["gap"] for loop, d in cert.brackets.items()
            for q, b in d.items()}
    result = {
        "wall_time_s": wall, "target_wall_time_s": TARGET_WALL_S,
        "max_gap": max(gaps.values()), "target_gap": TARGET_GAP, "gaps": gaps,
        "boxes": cert.boxes, "recheck_ok": recheck.ok, "recheck_wall_time_s": recheck_wall,
        "meets_target": bool(wall < TARGET_WALL_S and max(gaps.values()) < TARGET_GAP
                             and recheck.ok),
        "tolerance": args.tolerance, "machine": platform.platform(),
        "python": platform.python_version(),
    }
    if not args.skip_bounding:
        result["bounding"] = _bounding_comparison(args.tolerance, args.max_boxes)
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        print(f"certificate: {wall:.2f} s (target < {TARGET_WALL_S:.0f} s), {cert.boxes} boxes")
        for name, gap in gaps.items():
            print(f"  gap {name:12s} {gap:8.3%}")
        print(f"largest gap {result['max_gap']:.3%} (target < {TARGET_GAP:.0%}); re-check "
              f"{'ok' if recheck.ok else 'FAILED'} in {recheck_wall:.2f} s")
        print("target met" if result["meets_target"] else "target NOT met")
        for env_name, rows in result.get("bounding", {}).items():
            print(f"bounding functions on {env_name}:")
            for mode, row in rows.items():
                print(f"  {mode:10s} {row['wall_time_s']:7.2f} s {row['boxes']:6d} boxes "
                      f"largest gap {row['max_gap']:.3%}; re-check "
                      f"{'ok' if row['recheck_ok'] else 'FAILED'} in "
                      f"{row['recheck_wall_time_s']:.2f} s")
    return 0 if result["meets_target"] else 1


def fixed_point_envelope():
    """The default envelope widened once by the boxes its certificate implies."""
    from ahv_analysis.certify.closure import implied_boxes, initial_elastic_state

    env = default_envelope()
    cert = certify(env)
    implied, _ = implied_boxes(env, cert, derive_expressions(env.to_scenario()),
                               initial_elastic_state(env))
    boxes = {k: (min(env.boxes[k][0], v["box"][0]), max(env.boxes[k][1], v["box"][1]))
             for k, v in implied.items()}
    return env.replace(boxes=boxes, name="fixed-point-1")


def _bounding_comparison(tolerance, max_boxes):
    import warnings

    out = {}
    for env in (default_envelope(), fixed_point_envelope()):
        rows = {}
        for mode in ("interval", "relaxation", "both"):
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")      # cvxpy's "may be inaccurate"
                start = time.perf_counter()
                cert = certify(env, tolerance=tolerance, max_boxes=max_boxes, bounding=mode)
                wall = time.perf_counter() - start
                text = cert.to_json()
                start = time.perf_counter()
                again = recheck_certificate(json.loads(text))
                recheck_wall = time.perf_counter() - start
            rows[mode] = {"wall_time_s": wall, "boxes": cert.boxes, "max_gap": cert.max_gap,
                          "recheck_ok": again.ok, "recheck_wall_time_s": recheck_wall,
                          "certificate_bytes": len(text.encode()),
                          "certified": {f"{q} {loop}": b["certified"]
                                        for loop, d in cert.brackets.items()
                                        for q, b in d.items()},
                          "found": {f"{q} {loop}": b["found"]
                                    for loop, d in cert.brackets.items()
                                    for q, b in d.items()}}
        out[env.name] = rows
    return out


if __name__ == "__main__":
    raise SystemExit(main())
