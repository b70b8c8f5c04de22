"""Partitioning the coefficient box of a tube slice: the canard's ``sup |f_gamma/g_gamma|``
per piece.

The tube (``docs/certificate-tube.md``, section 2) states each slice's ``delta_e``,
``Phi`` and ``V_adj`` boxes from flights of many coefficient draws and certifies over
the whole coefficient box, so it combines the worst ``delta_e`` of one draw, the worst
``V`` (the most choked draw) and the worst coefficients.  The certificate over the box
is the union of certificates over pieces of it; this study measures, for a partition
of some coefficients' ranges into equal pieces, per piece:

* its stated windows: the hull of ``delta_e``, ``Phi``, ``V_adj`` over the slice of
  ``--draws`` flights whose coefficients lie in the piece (draws of seeds 1..N at
  ``+-20 %``, the partitioned coefficients mapped affinely into the piece), widened by
  20 % of the range on each side, ``V_adj`` up to +1 ft/s (as ``STATED_WINDOWS``);
* whether ``--check`` other draws in the piece (the next seeds) stay in those windows;
* the certified ``sup |f_gamma/g_gamma|`` (:func:`ahv_analysis.certify.ratio.ratio_bracket`)
  over the slice's first envelope (:func:`ahv_analysis.certify.tube.slice_envelope`,
  ``rho_gamma`` given) with the piece's windows and the piece's coefficient box;
* the largest flown ``|delta_c|`` of the piece's draws over the slice.

::

    python studies/tube_pieces.py --slice 240 250 0.678 --split CD_de2 --pieces 2
    python studies/tube_pieces.py --slice 240 250 0.678 --split CD_de2 CM_de --pieces 4

prints one JSON document (the unpartitioned row first, then one row per piece).
"""

import argparse
import dataclasses
import itertools
import json
import math
import types

import numpy as np

from ahv_analysis.certify.hypothesis import load_envelope
from ahv_analysis.certify.ratio import envelope_boxes, ratio_bracket
from ahv_analysis.certify.tube import slice_envelope
from ahv_analysis.controllers.scenario import paper_scenario, parameter_sets
from ahv_analysis.model.parameters import ParameterSet, perturb_parameters
from ahv_analysis.simulation.run import fly
from ahv_analysis.symbolic.expressions import derive_expressions

ENVELOPE = "ahv_analysis/certify/data/consistent-start.toml"
X = 0.2  # the draws' and the envelope's relative half-width
_FLIGHTS: dict = {}


def draw(nominal, seed, piece):
    """The ``+-X`` draw of ``seed`` with each coefficient of ``piece`` mapped into its
    ``(lo, hi)`` relative deviation."""
    p = perturb_parameters(nominal, uncertainty=X, seed=seed)
    table, dev = dict(p.coefficients), dict(p.perturbation)
    for key, (a, b) in piece.items():
        d = a + (dev[key] + X) / (2 * X) * (b - a)
        dev[key] = d
        coef = nominal.coefficients[key]
        table[key] = dataclasses.replace(coef, value=coef.value * (1 + d))
    return ParameterSet(name=f"{p.name}~piece", coefficients=types.MappingProxyType(table),
                        variation=p.variation, nominal=nominal,
                        perturbation=types.MappingProxyType(dev))


def flight(nominal, seed, piece):
    """The 0.1-s samples of ``delta_e``, ``Phi``, ``V_adj``, ``delta_c`` of one draw."""
    key = (seed, tuple(sorted(piece.items())))
    if key not in _FLIGHTS:
        resp = fly(paper_scenario(seed=seed), engine="fast",
                   plant_set=draw(nominal, seed, piece)).response
        labels = list(resp.output_labels)
        y = np.asarray(resp.outputs)
        _FLIGHTS[key] = (np.asarray(resp.t), {n: y[labels.index(n)] for n in
                                              ("delta_e", "Phi", "V_adj", "delta_c")})
    return _FLIGHTS[key]


def windows(nominal, seeds, piece, t0, t1, margin=0.2):
    """The piece's stated windows over ``[t0, t1]`` (module docstring)."""
    lo, hi = {}, {}
    for seed in seeds:
        t, y = flight(nominal, seed, piece)
        m = (t >= t0) & (t <= t1)
        for n in ("delta_e", "Phi", "V_adj"):
            lo[n] = min(lo.get(n, math.inf), float(y[n][m].min()))
            hi[n] = max(hi.get(n, -math.inf), float(y[n][m].max()))
    out = {n: (lo[n] - margin * (hi[n] - lo[n]), hi[n] + margin * (hi[n] - lo[n]))
           for n in lo}
    out["V_adj"] = (out["V_adj"][0], 1.0)
    return out


def inside(nominal, seed, piece, box, t0, t1):
    t, y = flight(nominal, seed, piece)
    m = (t >= t0) & (t <= t1)
    return all(box[n][0] <= float(y[n][m].min()) and float(y[n][m].max()) <= box[n][1]
               for n in ("delta_e", "Phi", "V_adj"))


def flown_dc_deg(nominal, seeds, piece, t0, t1):
    worst = 0.0
    for seed in seeds:
        t, y = flight(nominal, seed, piece)
        m = (t >= t0) & (t <= t1)
        worst = max(worst, float(np.abs(y["delta_c"][m]).max()))
    return math.degrees(worst)


def piece_coefficients(coefs, fractions, piece):
    """The coefficient box of ``piece`` in the form ``ratio_bracket`` takes.

    ``coefs``/``fractions`` as :func:`~ahv_analysis.certify.ratio.envelope_boxes` gives
    them (``(nominal, lo, hi)`` and the relative half-width); each coefficient of
    ``piece`` becomes ``nominal (1 + [a, b])`` as a ball about a shifted nominal,
    widened by a relative 1e-12 so that the pieces' balls cover the whole box.
    """
    coefs, fractions = dict(coefs), dict(fractions)
    for key, (a, b) in piece.items():
        if key not in coefs:
            continue
        nom, mid, half = float(coefs[key][0]), 0.5 * (a + b), 0.5 * (b - a)
        centre, frac = nom * (1 + mid), half / (1 + mid) * (1 + 1e-12)
        coefs[key] = (centre, *sorted((centre * (1 - frac), centre * (1 + frac))))
        fractions[key] = frac
    return coefs, fractions


def ratio_deg(base, t0, t1, rho_gamma, stated, piece, max_boxes):
    """``[found, certified]`` of ``sup |f_gamma/g_gamma|`` [deg] over the piece."""
    env = slice_envelope(base, t0, t1, rho={"V": 0.5, "gamma": rho_gamma, "alpha": 0.1},
                         stated=stated)
    expr = derive_expressions(env.to_scenario())
    boxes, coefs, fractions = envelope_boxes(expr, env)
    coefs, fractions = piece_coefficients(coefs, fractions, piece)
    br = ratio_bracket(expr.f("gamma"), expr.g("gamma"), boxes, coefs, fractions,
                       max_boxes=max_boxes)
    return math.degrees(br["found"]), math.degrees(br["certified"])


def pieces(keys, n):
    edges = np.linspace(-X, X, n + 1)
    cells = list(zip(edges[:-1], edges[1:]))
    for combo in itertools.product(*([cells] * len(keys))):
        yield {k: (float(a), float(b)) for k, (a, b) in zip(keys, combo)}


def row(nominal, base, args, piece):
    t0, t1, rho = args.slice
    seeds = range(1, args.draws + 1)
    check = range(args.draws + 1, args.draws + 1 + args.check)
    w = windows(nominal, seeds, piece, t0, t1)
    found, certified = ratio_deg(base, t0, t1, rho, w, piece, args.max_boxes)
    return {"piece": piece,
            "delta_e_deg": [math.degrees(v) for v in w["delta_e"]],
            "Phi": list(w["Phi"]), "V_adj": list(w["V_adj"]),
            "other_draws_inside": sum(inside(nominal, s, piece, w, t0, t1) for s in check),
            "other_draws": len(check),
            "ratio_found_deg": found, "ratio_certified_deg": certified,
            "flown_abs_delta_c_deg": flown_dc_deg(nominal, seeds, piece, t0, t1)}


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--slice", nargs=3, type=float, metavar=("T0", "T1", "RHO_GAMMA"),
                   required=True, help="the slice [s] and its |e_gamma_nor| box")
    p.add_argument("--split", nargs="+", default=["CD_de2"],
                   help="coefficients whose range is cut into --pieces equal pieces")
    p.add_argument("--pieces", type=int, default=2)
    p.add_argument("--draws", type=int, default=8, help="flights per piece (windows)")
    p.add_argument("--check", type=int, default=4, help="other flights per piece (check)")
    p.add_argument("--max-boxes", type=int, default=20000)
    args = p.parse_args(argv)
    if not 0 <= args.slice[0] < args.slice[1]:
        p.error(f"--slice {args.slice[0]!r} {args.slice[1]!r}: must satisfy 0 <= T0 < T1")
    if not 0 < args.slice[2] <= 1:
        p.error(f"--slice RHO_GAMMA = {args.slice[2]!r}: must lie in (0, 1]")
    if args.pieces < 1 or args.draws < 1 or args.check < 0:
        p.error("--pieces and --draws must be >= 1, --check >= 0")
    base = load_envelope(ENVELOPE)
    nominal = parameter_sets(paper_scenario())[0]
    unknown = [k for k in args.split if nominal.coefficients.get(k) is None
               or nominal.coefficients[k].group not in ("lift", "drag", "moment")]
    if unknown:
        p.error(f"--split {' '.join(unknown)}: not an aerodynamic coefficient")
    rows = [row(nominal, base, args, piece) for piece in pieces(args.split, args.pieces)]
    whole = row(nominal, base, args, {})
    print(json.dumps({"slice": args.slice, "split": args.split, "pieces": args.pieces,
                      "whole": whole, "rows": rows,
                      "max_ratio_certified_deg": max(r["ratio_certified_deg"] for r in rows),
                      "pieces_under_30_deg": sum(r["ratio_certified_deg"] < 30 for r in rows)},
                     indent=1))


if __name__ == "__main__":
    main()
