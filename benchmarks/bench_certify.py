"""Benchmark: the whole certificate of the default envelope.

Target of issue 4 on a 2-core machine: the certificate for the default envelope (the
paper's scenario) in under 60 s, with every bracket's gap below 5 % of its value.  The
wall time is one :func:`certify` call after the imports, expression derivation
included (its cache is cleared first), as ``ahv-analysis certify`` runs it; the
re-check of the saved certificate is timed too.

    python benchmarks/bench_certify.py            # human-readable
    python benchmarks/bench_certify.py --json     # machine-readable
"""

import argparse
import json
import platform
import tempfile
import time
from pathlib import Path

from ahv_analysis.certify.certificate import certify, recheck_certificate
from ahv_analysis.certify.envelope import default_envelope
from ahv_analysis.symbolic.expressions import derive_expressions

TARGET_WALL_S = 60.0
TARGET_GAP = 0.05


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tolerance", type=float, default=0.01,
                        help="refinement tolerance (default 0.01, the command's default)")
    parser.add_argument("--json", action="store_true", help="print the result as JSON")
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
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        print(f"certificate: {wall:.2f} s (target < {TARGET_WALL_S:.0f} s), {cert.boxes} boxes")
        for name, gap in gaps.items():
            print(f"  gap {name:12s} {gap:8.3%}")
        print(f"largest gap {result['max_gap']:.3%} (target < {TARGET_GAP:.0%}); re-check "
              f"{'ok' if recheck.ok else 'FAILED'} in {recheck_wall:.2f} s")
        print("target met" if result["meets_target"] else "target NOT met")
    return 0 if result["meets_target"] else 1


if __name__ == "__main__":
    raise SystemExit(main())
