"""The re-check of a saved certificate, independently of the search that produced it.

Every bracket's split tree is replayed in ball arithmetic, every number of the chain and
every flag re-derived (:mod:`ahv_analysis.certify.compute`, the one computation), and
the closure (:mod:`ahv_analysis.certify.closure`) replayed when the certificate has one.
"""

from __future__ import annotations

import dataclasses
import json
from collections import Counter
import math
from pathlib import Path
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import numpy as np

from ahv_analysis.certify import closure as _closure
from ahv_analysis.certify.bounds import BOUNDING, Bracket, Objective, _gap, replay_tree
from ahv_analysis.certify.relaxation import LP_SOLVER
from ahv_analysis.certify.worst_case import coefficient_vertex
from ahv_analysis.certify.certificate import (LOOPS, Certificate, _first_difference,
                                              _jsonable, _MISSING)
from ahv_analysis.certify.compute import METHOD
from ahv_analysis.certify.compute import QUANTITIES as _QUANTITIES
from ahv_analysis.certify.compute import _assumptions, _boxes, _chain, _v_Q_dot
from ahv_analysis.certify.relaxation import DualsError
from ahv_analysis.certify.hypothesis import NORMALIZED, VARIABLES, Envelope
from ahv_analysis.controllers.scenario import Scenario
from ahv_analysis.model.parameters import PERTURBABLE_GROUPS
from ahv_analysis.symbolic.expressions import derive_expressions

from ahv_analysis._types import PathLike

if TYPE_CHECKING:
    from ahv_analysis.symbolic.expressions import BoundExpressions

__all__ = ["recheck_certificate", "RecheckResult", "INFORMATIONAL", "TOLERANCES"]

@dataclasses.dataclass(frozen=True)
class RecheckResult:
    """Outcome of :func:`recheck_certificate`.

    Attributes
    ----------
    ok : bool
    checks : dict
        Per check name: ``{"ok": bool, "detail": str}``.
    first_difference : str or None
        The first saved field (a dotted path such as
        ``chain.bound_e_nor.gamma.certified``) whose value the re-check does not
        reproduce, or the first failed check; ``None`` when everything holds.
    """

    ok: bool
    checks: dict[str, Any]
    first_difference: str | None = None


# the witness's coefficients come from an interior-point LP (solver tolerance)
# float rounding of one number evaluated two ways (a sum of some tens of products)
_ROUNDING = 1e-12
# a relaxation-bounded bracket written before its duals were stored
_NO_DUALS = ("duals missing: a relaxation-bounded bracket is re-checked from its stored LP "
             "duals in ball arithmetic, and this certificate (written before they were "
             "stored) has none; compute it again (ahv-analysis certify --bounding ... --out)")


def recheck_certificate(certificate: Certificate | Mapping[str, Any] | PathLike
                        ) -> RecheckResult:
    """Re-check a saved certificate independently of the search that produced it.

    Everything derived is recomputed from the saved split trees and witnesses, and
    compared with what the certificate says:

    * per bracket: the witness lies inside the envelope (states in their boxes,
      coefficients in their box) and its value is the saved ``found``; the LP's
      coefficients attain it; the split tree replayed in ball arithmetic gives the
      saved ``certified`` (``max(worst leaf, found)``), with ``found <= certified``
      (``>=`` for ``g_min``); ``gap``, ``converged`` and ``leaves`` follow; with the
      relaxation bounding, each node's LP bound is evaluated from the stored
      ``duals`` in balls (no LP solver) and compared with the stored ``bound``;
    * the chain (every lambda, normalized and absolute bound, ``|v_Q_dot|max``, the
      velocity loop's ``Theta``, ``a_V``, ``b_V``, ``L_V0``) from the re-derived
      brackets;
    * every assumption flag and consistency check;
    * the closure (:mod:`ahv_analysis.certify.closure`), when the certificate has one:
      every iteration's implied boxes and extra record, the verdict, and the fields of
      :func:`_closure_fields` (settings, the trim behind ``initial_eta``, lists);
    * the record (:func:`_record_checks`: settings against what the command allows,
      ``solver``, ``method``) and each bracket's ``quantity``, ``boxes``, ``lp_status``,
      ``lp_value`` and ``history``;
    * no key beyond the certificate's (:func:`_unknown_keys`).

    Numbers are compared exactly but where :data:`TOLERANCES` says; the fields of
    :data:`INFORMATIONAL` are not re-derived (``docs/guide-certify.md``).

    Parameters
    ----------
    certificate : Certificate or mapping or str or path-like
        A certificate, its JSON dictionary, or the path of its JSON file.

    Returns
    -------
    RecheckResult
    """
    if isinstance(certificate, Certificate):
        cert, raw = certificate, certificate.to_dict()
    elif isinstance(certificate, Mapping):
        cert, raw = Certificate.from_dict(certificate), dict(certificate)
    else:
        cert = Certificate.load(certificate)
        raw = json.loads(Path(certificate).read_text())
    unknown = _unknown_keys(raw)
    if unknown:
        # an added key is a difference: nothing unchecked rides along in a certificate
        return RecheckResult(ok=False, checks={"keys": {
            "ok": False, "detail": f"unknown key(s): {', '.join(unknown[:5])}"}},
            first_difference=unknown[0])
    checks: dict[str, dict[str, Any]] = {}
    diffs: list[str] = []
    for name, diff, detail in _record_checks(cert):
        checks[name] = {"ok": diff is None, "detail": detail}
        if diff:
            diffs.append(diff)
    envelope = Envelope.from_dict(cert.envelope, origin="certificate")
    diff = _first_difference(cert.envelope, envelope.to_dict(), "envelope")
    checks["envelope"] = {"ok": diff is None, "detail": "the boxes read back as saved"
                          if diff is None else f"{diff} does not read back as saved"}
    if diff:
        diffs.append(diff)
    expr = derive_expressions(envelope.to_scenario())
    boxes, coefs, fractions = _boxes(expr, envelope)
    derived: dict[tuple[str, str], dict[str, Any]] = {}
    pairs: dict[str, dict[str, tuple[Any, Any]]] = {}
    for loop in LOOPS:
        for quantity in _QUANTITIES[loop]:
            name = f"{quantity} {loop}"
            b = cert.brackets.get(loop, {}).get(quantity)
            if b is None:
                checks[name] = {"ok": False, "detail": "bracket missing"}
                diffs.append(f"brackets.{loop}.{quantity}")
                continue
            box = boxes
            if (loop, quantity) == ("Q", "f_max"):
                # the v_Q_dot box follows from the re-derived alpha brackets
                known = _saved_pairs(cert.brackets)
                for lp, qs in pairs.items():
                    known.setdefault(lp, {}).update(qs)
                vq = _v_Q_dot(expr, envelope, known)
                box = dict(boxes, v_Q_dot=(-vq["certified"], vq["certified"]))
            check, values, history_diff = _recheck_bracket(
                expr, loop, quantity, b, box, coefs, fractions, cert.max_boxes)
            checks[name] = check
            if not check["ok"]:
                diffs.append(f"brackets.{loop}.{quantity}.{check.get('field', 'tree')}")
            if values is None:
                continue
            derived[(loop, quantity)] = values
            pairs.setdefault(loop, {})[quantity] = (values["found"], values["certified"])
            for key, value in values.items():
                diff = _first_difference(b.get(key, _MISSING), value,
                                         f"brackets.{loop}.{quantity}.{key}")
                if diff:
                    diffs.append(diff)
                    check["detail"] = (f"{key}: saved {b.get(key)!r}, re-derived {value!r}; "
                                       + check["detail"]) if check["ok"] else check["detail"]
                    check["ok"] = False
                    check.setdefault("field", key)
            if history_diff:
                diffs.append(f"brackets.{loop}.{quantity}.{history_diff}")
                check["ok"] = False
                check["detail"] = ("lp_value: not the expression at the witness's "
                                   "coefficient vertex" if history_diff == "lp_value"
                                   else f"{history_diff} does not follow the split tree")
    complete = all(q in pairs.get(loop, {}) for loop in LOOPS for q in _QUANTITIES[loop])
    if complete:
        chain_re = _chain(expr, envelope, coefs, pairs)
        for loop in LOOPS + ("V",):
            saved = cert.chain.get("lambda", {}).get(loop, {}).get("certified")
            again = chain_re["lambda"][loop]["certified"]
            checks[f"lambda_{loop}"] = {
                "ok": _first_difference(saved, again, "x") is None,
                "detail": f"re-derived {again:.12g}, saved {saved!r}"}
        saved = cert.chain.get("v_Q_dot_max", {}).get("certified")
        again = chain_re["v_Q_dot_max"]["certified"]
        checks["v_Q_dot_max"] = {"ok": _first_difference(saved, again, "x") is None,
                                 "detail": f"re-derived {again:.12g}, saved {saved!r}"}
        diff = _first_difference(cert.chain, chain_re, "chain")
        checks["chain"] = {"ok": diff is None, "detail": "every lambda and bound re-derived"
                           if diff is None else f"{diff} differs from the re-derived value"}
        if diff:
            diffs.append(diff)
        br_re = {loop: {q: dict(cert.brackets[loop][q], **derived[(loop, q)])
                        for q in _QUANTITIES[loop]} for loop in LOOPS}
        assumptions_re = _assumptions(envelope, expr, chain_re, br_re)
        diff = _first_difference(cert.assumptions, assumptions_re, "assumptions")
        checks["assumptions"] = {"ok": diff is None, "detail": "every flag re-derived"
                                 if diff is None else f"{diff} differs from the re-derived "
                                 "value"}
        if diff:
            diffs.append(diff)
        if cert.closure is not None:
            # the settings first: a replay with a setting the command does not allow
            # would re-derive from what it should refuse
            diff, detail = _closure_settings(cert.closure)
            if diff is None:
                diff, detail = _closure.recheck_closure(cert, envelope, expr,
                                                        recheck_certificate)
            if diff is None:
                diff, detail = _closure_fields(cert, detail)
            checks["closure"] = {"ok": diff is None, "detail": detail}
            if diff:
                diffs.append(diff)
    ok = all(c["ok"] for c in checks.values()) and not diffs
    return RecheckResult(ok=ok, checks=checks, first_difference=diffs[0] if diffs else None)



def _saved_pairs(brackets: Mapping[str, Any]) -> dict[str, dict[str, tuple[Any, Any]]]:
    out: dict[str, dict[str, tuple[Any, Any]]] = {}
    for loop, quantities in brackets.items():
        for q, b in quantities.items():
            try:
                out.setdefault(loop, {})[q] = (float(b["found"]), float(b["certified"]))
            except (KeyError, TypeError, ValueError):
                out.setdefault(loop, {})[q] = (math.nan, math.nan)
    return out


def _recheck_bracket(expr: BoundExpressions, loop: str, quantity: str, b: Mapping[str, Any],
                     box: Mapping[str, tuple[float, float]], coefs: Mapping[str, Any],
                     fractions: Mapping[str, float], max_boxes: int
                     ) -> tuple[dict[str, Any], dict[str, Any] | None, str | None]:
    """One bracket re-derived: ``(check, values)`` (``values`` None if it cannot be)."""
    e = expr.g(loop) if quantity.startswith("g") else expr.f(loop)
    sense = "min_abs" if quantity == "g_min" else "max_abs"
    variables = tuple(b.get("variables", ()))
    split = any(v in coefs for v in variables)
    bounding = b.get("bounding", "interval")
    try:
        obj = Objective(e, sense, box, coefs, fractions, split_coefficients=split,
                        bounding=bounding)
    except ValueError as exc:
        return {"ok": False, "field": "bounding", "detail": str(exc)}, None, None
    if variables != tuple(obj.var_names):
        return ({"ok": False, "field": "variables", "detail": f"variables {variables} "
                 f"differ from the expression's {obj.var_names}"}, None, None)
    witness = b.get("witness", {})
    names = obj.state_names + obj.coef_names
    if set(witness) != set(names) or not all(
            isinstance(witness[n], (int, float)) and math.isfinite(witness[n]) for n in names):
        return ({"ok": False, "field": "witness", "detail": f"witness must give every one of "
                 f"{', '.join(names)} as a finite number"}, None, None)
    point = np.array([witness[n] for n in obj.state_names], dtype=float)
    outside = [n for n, v, lo, hi in zip(obj.state_names, point, obj.lo, obj.hi)
               if not lo <= v <= hi]
    c = np.array([witness[n] for n in obj.coef_names], dtype=float)
    outside += [n for n, v, lo, hi in zip(obj.coef_names, c, obj.c_lo, obj.c_hi)
                if not lo <= v <= hi]
    if outside:
        return ({"ok": False, "field": "witness", "detail": "witness outside the envelope: "
                 + ", ".join(outside)}, None, None)
    # the coefficient worst case at the witness's states is a vertex in closed form:
    # recomputed from the same floats, it is compared exactly
    vertex_value, vertex, _ = coefficient_vertex(obj, point)
    moved = [n for n in obj.coef_names if witness[n] != vertex[n]]
    if moved:
        return ({"ok": False, "field": "witness", "detail": "the witness's coefficients are "
                 "not the worst-case vertex at its states: " + ", ".join(moved)}, None, None)
    # the relaxation's bounds come from the stored duals, evaluated in balls: no LP is
    # solved here, and each node's bound comes out as the search's, bit for bit
    saved_duals = b.get("duals", _MISSING)
    relaxed = bounding != "interval"
    if relaxed and saved_duals is _MISSING:
        return ({"ok": False, "field": "duals", "detail": _NO_DUALS}, None, None)
    duals: list[Any] | None = None
    rederived: list[Any] = []
    if relaxed:
        if not isinstance(saved_duals, list):
            return ({"ok": False, "field": "duals", "detail": "duals must be a list, one "
                     "entry per node of the tree"}, None, None)
        duals = saved_duals
    try:
        worst, leaves = replay_tree(obj, b.get("tree", []), duals, rederived)
    except DualsError as exc:
        return ({"ok": False, "field": exc.field, "detail": str(exc)}, None, None)
    except (ValueError, TypeError) as exc:
        return ({"ok": False, "field": "tree", "detail": str(exc)}, None, None)
    sign = 1.0 if sense == "max_abs" else -1.0
    found = float(obj.values(point[None, :])[0])
    a, b0 = obj.affine_parts(point)
    at_coefs = abs(float(a @ c) + b0) if obj.coef_names else abs(b0)
    certified = sign * max(worst, sign * found)
    tol = float(b.get("tolerance", 0.0))
    score_gap = sign * certified - sign * found
    converged = bool(obj.dim == 0 or score_gap <= tol * abs(found))
    splits = sum(1 for k in b.get("tree", []) if k >= 0)
    boxes_evaluated = 1 + 2 * obj.dim * splits
    values = _jsonable({"quantity": "f_max" if sense == "max_abs" else "g_min",
                        # the stored multipliers and the bounds they give, re-derived
                        **({"duals": rederived if relaxed else None}
                           if relaxed or saved_duals is not _MISSING else {}),
                        "found": found, "certified": certified,
                        "gap": _gap(found, certified), "converged": converged,
                        "leaves": leaves, "boxes": boxes_evaluated,
                        "lp_status": "optimal" if obj.coef_names else "none"})
    problems = []
    if not boxes_evaluated < max_boxes + 2 * max(obj.dim, 1):
        problems.append(("tree", f"{splits} splits evaluate {boxes_evaluated} boxes, beyond "
                         f"the budget max_boxes = {max_boxes}"))
    # the root box's enclosure by the bounding the bracket names (so a switched bounding
    # shows), and the tolerance: every step followed by a split had a gap above it
    root = sign * obj.enclosure_score(obj.lo, obj.hi, duals[0] if duals else None)
    history_diff = _history_difference(b.get("history"), boxes_evaluated, obj.dim, splits,
                                       root, found, certified, tol)
    lp_value = b.get("lp_value")
    if not isinstance(lp_value, (int, float)) or isinstance(lp_value, bool) or \
            lp_value != vertex_value:
        # named after the re-derived fields: a moved witness names found first
        history_diff = history_diff or "lp_value"
    # found (|a^T c_mid + b| +- |a|^T r) and the expression at the vertex are one number
    # evaluated two ways in floats: they agree to the rounding of the terms' magnitude
    scale = float(np.abs(a) @ np.abs(c)) + abs(b0) if obj.coef_names else abs(b0)
    if not abs(at_coefs - found) <= _ROUNDING * scale:
        problems.append(("witness", f"the witness's coefficients give {at_coefs:.12g}, "
                         f"not the found value {found:.12g}"))
    if not sign * found <= sign * certified:
        problems.append(("certified", "found beyond certified"))
    ok = not problems
    detail = (f"{leaves} leaves, certified {certified:.12g} (saved {b.get('certified')!r}); "
              f"witness {found:.12g} (saved found {b.get('found')!r})")
    check = {"ok": ok, "detail": detail if ok else "; ".join(p[1] for p in problems)}
    if problems:
        check["field"] = problems[0][0]
    return check, values, history_diff


# The fields a re-check does not re-derive, and why (every other field of a certificate
# is recomputed and compared exactly, or is the setting it was computed with and checked
# against what the command allows).  Documented in docs/guide-certify.md.
INFORMATIONAL = {
    "wall_time_s": "time the computation took (a number >= 0)",
    "solver.versions": "versions of the libraries that computed it",
    "envelope.name": "a name (the assumptions repeat it, re-derived)",
    "envelope.description": "free text",
    "brackets.*.*.history[i].found": "the found value of a refinement step before the last "
                                     "(the search's, not re-run); the counts of every step, "
                                     "the root's enclosure and the last step are re-derived",
    "brackets.*.*.history[1:-1].certified": "the bound of a refinement step before the last",
    "closure.iterations[*].error": "the message of an iteration that stopped",
}
# Where a re-derived number is compared with a tolerance, and why.  One cross-check
# only, on the found side: ``found`` (the closed form |a^T c_mid + b| +- |a|^T r) against
# the expression evaluated at the witness's coefficient vertex -- one number computed two
# ways in floats, so they agree to the rounding of the terms' magnitude.  The witness's
# coefficients and ``lp_value`` are that vertex, recomputed and compared exactly; no
# certified bound needs a tolerance: the relaxation's bounds are evaluated from the
# stored duals in balls and compared exactly (each node's ``bound`` and every number
# derived from it).
TOLERANCES = {"brackets.*.*.witness (found against the expression at the vertex, "
              "relative to sum |a_i c_i| + |b|)": _ROUNDING}
# The command's limits on the settings (``ahv-analysis certify``, and ``close``'s defaults).
_LIMIT_FACTOR = 4.0
_SURFACE_LIMIT_DEG = (0.0, 90.0)

_TOP = {f.name for f in dataclasses.fields(Certificate)}
_BRACKET = {f.name for f in dataclasses.fields(Bracket)}
_ENVELOPE = {"name", "description", "time_s", "scenario", "uncertainty", "boxes", "initial",
             "v_Q_dot_max"}
_CLOSURE = {"closed", "invariant_envelope", "broken_by", "limits", "surface_limit_deg",
            "limit_factor", "max_iterations", "initial_eta", "quantities", "stated",
            "conditional", "iterations", "surface_bound", "initial_e_h", "ratio_max_boxes",
            "surface_ratio", "initial_eta_given", "gamma_ref_dot_implied", "growth_bound"}
_ITERATION = {"implied", "extra", "certificate", "error"}


def _unknown_keys(raw: Mapping[str, Any], path: str = "") -> list[str]:
    """Dotted paths of the keys a certificate (``raw``, its JSON) may not have.

    The chain, the assumptions and the closure's implied boxes are compared with their
    re-derived selves, which names any added key there; this covers the rest.
    """
    def extra(node: Any, known: set[str] | tuple[str, ...], where: str) -> list[str]:
        if not isinstance(node, Mapping):
            return []
        return [f"{where}.{k}" if where else str(k) for k in node if k not in known]

    out = extra(raw, _TOP, path)
    pre = f"{path}." if path else ""
    brackets = raw.get("brackets")
    out += extra(brackets, LOOPS, f"{pre}brackets")
    if isinstance(brackets, Mapping):
        for loop in LOOPS:
            quantities = brackets.get(loop)
            out += extra(quantities, _QUANTITIES[loop], f"{pre}brackets.{loop}")
            if isinstance(quantities, Mapping):
                for q, b in quantities.items():
                    out += extra(b, _BRACKET, f"{pre}brackets.{loop}.{q}")
    env = raw.get("envelope")
    out += extra(env, _ENVELOPE, f"{pre}envelope")
    if isinstance(env, Mapping):
        out += extra(env.get("boxes"), tuple(v[0] for v in VARIABLES.values()),
                     f"{pre}envelope.boxes")
        out += extra(env.get("initial"), NORMALIZED, f"{pre}envelope.initial")
        out += extra(env.get("uncertainty"), PERTURBABLE_GROUPS, f"{pre}envelope.uncertainty")
        out += extra(env.get("scenario"), {f.name for f in dataclasses.fields(Scenario)},
                     f"{pre}envelope.scenario")
    out += extra(raw.get("solver"), ("lp", "status", "versions"), f"{pre}solver")
    closure = raw.get("closure")
    out += extra(closure, _CLOSURE, f"{pre}closure")
    if isinstance(closure, Mapping) and isinstance(closure.get("iterations"), list):
        for i, it in enumerate(closure["iterations"]):
            out += extra(it, _ITERATION, f"{pre}closure.iterations[{i}]")
            if isinstance(it, Mapping) and isinstance(it.get("certificate"), Mapping):
                out += _unknown_keys(it["certificate"],
                                     f"{pre}closure.iterations[{i}].certificate")
    return out


def _record_checks(cert: Certificate) -> list[tuple[str, str | None, str]]:
    """The settings and the record's own fields: ``(check, first difference, detail)``."""
    out: list[tuple[str, str | None, str]] = []
    tol = cert.tolerance
    ok = isinstance(tol, (int, float)) and not isinstance(tol, bool) and 0.0 < tol < 1.0
    out.append(("tolerance", None if ok else "tolerance",
                f"tolerance = {tol!r}" + ("" if ok else " is not in (0, 1) as the command "
                                          "requires")))
    mb = cert.max_boxes
    ok = isinstance(mb, int) and not isinstance(mb, bool) and mb >= 1
    out.append(("max_boxes", None if ok else "max_boxes",
                f"max_boxes = {mb!r}" + ("" if ok else " is not a positive integer")))
    # one bounding for every bracket (the command's --bounding): the most common one
    named = Counter(str(b.get("bounding")) for d in cert.brackets.values()
                    for b in d.values()).most_common(1)
    common = named[0][0] if named else None
    first = None
    for loop, d in cert.brackets.items():
        for q, b in d.items():
            if b.get("bounding") not in BOUNDING or b.get("bounding") != common:
                first = first or f"brackets.{loop}.{q}.bounding"
            if b.get("tolerance") != tol:
                first = first or f"brackets.{loop}.{q}.tolerance"
    out.append(("settings", first, "one bounding of " + ", ".join(BOUNDING) + " and the "
                "certificate's tolerance in every bracket" if first is None else
                f"{first}: not the setting the command uses for every bracket"))
    labels = {f"{q} {loop}": b.get("lp_status") for loop, d in cert.brackets.items()
              for q, b in d.items()}
    solver = {"lp": str(LP_SOLVER), "status": labels,
              "versions": cert.solver.get("versions")}
    diff = _first_difference(cert.solver, solver, "solver")
    out.append(("solver", diff, "the LP solver and each bracket's status" if diff is None
                else f"{diff} is not the solver or status of the brackets"))
    diff = None if cert.method == METHOD else "method"
    out.append(("method", diff, "the method text of this version" if diff is None
                else "method is not the text this version writes"))
    wt = cert.wall_time_s
    ok = isinstance(wt, (int, float)) and not isinstance(wt, bool) and wt >= 0.0
    out.append(("wall_time_s", None if ok else "wall_time_s",
                "informational" if ok else f"wall_time_s = {wt!r} is not a time"))
    return out


def _history_difference(history: Any, boxes: int, dim: int, splits: int, root: float,
                        found: float, certified: float, tolerance: float) -> str | None:
    """The first entry of a bracket's ``history`` the split tree contradicts, or None.

    One entry per split between the root's ``(1, found, root enclosure)`` and the last
    ``(boxes, found, certified)``; split ``i`` has evaluated ``1 + 2 dim i`` boxes, and
    the refinement went on after a step only while its gap was above ``tolerance``
    (:func:`~ahv_analysis.certify.bounds.branch_and_bound`).
    """
    if not isinstance(history, list) or len(history) != splits + 2:
        return "history"
    for i, entry in enumerate(history):
        if not isinstance(entry, list) or len(entry) != 3:
            return f"history[{i}]"
        count = boxes if i == splits + 1 else 1 + 2 * dim * i
        if entry[0] != count:
            return f"history[{i}][0]"
    if history[0][2] != root:
        return "history[0][2]"
    for i, (_, f, c) in enumerate(history[:splits]):
        if not (isinstance(f, (int, float)) and isinstance(c, (int, float))
                and abs(c - f) > tolerance * abs(f)):
            return f"history[{i}]"
    if history[-1][1] != found:
        return f"history[{splits + 1}][1]"
    if history[-1][2] != certified:
        return f"history[{splits + 1}][2]"
    return None


def _closure_settings(closure: Mapping[str, Any]) -> tuple[str | None, str]:
    """The closure's settings against what the command allows (before any replay).

    Returns ``(first difference or None, detail)``.
    """
    limit = closure.get("surface_limit_deg")
    lo, hi = _SURFACE_LIMIT_DEG
    if not isinstance(limit, (int, float)) or isinstance(limit, bool) or not lo < limit < hi:
        return "closure.surface_limit_deg", f"surface_limit_deg = {limit!r} is not in (0, 90)"
    if closure.get("limit_factor") != _LIMIT_FACTOR:
        return "closure.limit_factor", (f"limit_factor = {closure.get('limit_factor')!r} is "
                                        f"not the command's {_LIMIT_FACTOR}")
    mi = closure.get("max_iterations")
    if not isinstance(mi, int) or isinstance(mi, bool) or mi < 1:
        return "closure.max_iterations", f"max_iterations = {mi!r} is not an integer >= 1"
    if closure.get("surface_bound", "quotient") not in ("quotient", "ratio"):
        return "closure.surface_bound", (f"surface_bound = {closure.get('surface_bound')!r} "
                                         "is not 'quotient' or 'ratio'")
    boxes = closure.get("ratio_max_boxes", 20000)
    if not isinstance(boxes, int) or isinstance(boxes, bool) or boxes < 1:
        return "closure.ratio_max_boxes", (f"ratio_max_boxes = {boxes!r} is not a positive "
                                           "integer")
    e_h = closure.get("initial_e_h")
    if e_h is not None and (not isinstance(e_h, (int, float)) or isinstance(e_h, bool)
                            or not math.isfinite(e_h)):
        return "closure.initial_e_h", f"initial_e_h = {e_h!r} is not a finite number or null"
    for key in ("initial_eta_given", "gamma_ref_dot_implied", "growth_bound"):
        if not isinstance(closure.get(key, False), bool):
            return f"closure.{key}", f"{key} = {closure.get(key)!r} is not a bool"
    return None, "settings allowed by the command"


def _closure_fields(cert: Certificate, detail: str) -> tuple[str | None, str]:
    """The closure's fields the replay does not re-derive: settings, trim, lists, verdict.

    Returns ``(first difference or None, detail)``.
    """
    closure = cert.closure or {}
    iterations = closure.get("iterations") or []
    saved = [it["certificate"] for it in iterations if "certificate" in it]
    if not saved:
        return "closure.iterations", "no iteration certificate saved"
    start = Envelope.from_dict(saved[0]["envelope"], origin="closure")
    limit = closure["surface_limit_deg"]
    given = closure.get("initial_eta_given", False)
    quantities = closure.get("quantities")
    stated = list(_closure.STATED) + ["coefficients", "initial errors"] + (
        [] if quantities is None else sorted(set(start.boxes) - set(_closure.STATED)
                                             - set(quantities))) + (
        ["initial elastic state"] if given else [])
    conditional = sorted({b["conditional"] for it in iterations
                          for b in (it.get("implied") or {}).values()
                          if isinstance(b, Mapping) and b.get("conditional")})
    top = {k: v for k, v in cert.to_dict().items() if k not in ("closure", "wall_time_s")}
    last = {k: v for k, v in saved[-1].items() if k not in ("closure", "wall_time_s")}
    expected = {
        "limits": _jsonable({k: list(v) for k, v in _closure.default_limits(
            start, surface_limit_deg=float(limit), limit_factor=_LIMIT_FACTOR).items()}),
        # a given initial elastic state is stated (a tube slice's); else the trim's
        "initial_eta": closure.get("initial_eta") if given
        else _jsonable(_closure.initial_elastic_state(start)),
        "stated": stated, "conditional": conditional,
        "invariant_envelope": Envelope.from_dict(cert.envelope, origin="closure").to_dict()
        if closure.get("closed") else None,
    }
    for key, value in expected.items():
        diff = _first_difference(closure.get(key, _MISSING), value, f"closure.{key}")
        if diff:
            return diff, f"closure.{key} is not what the closure's settings give"
    diff = _first_difference(top, last, "certificate")
    if diff:
        return diff, "the certificate is not its closure's last iteration's"
    return None, detail + "; settings, initial elastic state (trim) and lists re-derived"
