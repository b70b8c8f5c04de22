"""The re-check of a saved certificate, independently of the search that produced it.

Every bracket's split tree is replayed in ball arithmetic, every number of the chain and
every flag re-derived (:mod:`ahv_analysis.certify.compute`, the one computation), and
the closure (:mod:`ahv_analysis.certify.closure`) replayed when the certificate has one.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import numpy as np

from ahv_analysis.certify import closure as _closure
from ahv_analysis.certify.bounds import Objective, _gap, replay_tree
from ahv_analysis.certify.certificate import (LOOPS, Certificate, _first_difference,
                                              _jsonable, _MISSING)
from ahv_analysis.certify.compute import QUANTITIES as _QUANTITIES
from ahv_analysis.certify.compute import _assumptions, _boxes, _chain, _v_Q_dot
from ahv_analysis.certify.hypothesis import Envelope
from ahv_analysis.symbolic.expressions import derive_expressions

from ahv_analysis._types import PathLike

if TYPE_CHECKING:
    from ahv_analysis.symbolic.expressions import BoundExpressions

__all__ = ["recheck_certificate", "RecheckResult"]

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
    checks: dict
    first_difference: str | None = None


# the witness's coefficients come from an interior-point LP (solver tolerance)
_LP_REL = 1e-6


def recheck_certificate(certificate: Certificate | PathLike) -> RecheckResult:
    """Re-check a saved certificate independently of the search that produced it.

    Everything derived is recomputed from the saved split trees and witnesses, and
    compared with what the certificate says:

    * per bracket: the witness lies inside the envelope (states in their boxes,
      coefficients in their box) and its value is the saved ``found``; the LP's
      coefficients attain it; the split tree replayed in ball arithmetic gives the
      saved ``certified`` (``max(worst leaf, found)``), with ``found <= certified``
      (``>=`` for ``g_min``); ``gap``, ``converged`` and ``leaves`` follow;
    * the chain (every lambda, normalized and absolute bound, ``|v_Q_dot|max``, the
      velocity loop's ``Theta``, ``a_V``, ``b_V``, ``L_V0``) from the re-derived
      brackets;
    * every assumption flag and consistency check;
    * the closure (:mod:`ahv_analysis.certify.closure`), when the certificate has one:
      every iteration's implied boxes and the verdict.

    Parameters
    ----------
    certificate : Certificate or str or path-like
        A certificate or the path of its JSON file.

    Returns
    -------
    RecheckResult
    """
    cert = certificate if isinstance(certificate, Certificate) \
        else Certificate.load(certificate)
    envelope = Envelope.from_dict(cert.envelope, origin="certificate")
    expr = derive_expressions(envelope.to_scenario())
    boxes, coefs, fractions = _boxes(expr, envelope)
    checks: dict[str, dict[str, Any]] = {}
    diffs: list[str] = []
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
            check, values = _recheck_bracket(expr, loop, quantity, b, box, coefs, fractions)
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
            diff, detail = _closure.recheck_closure(cert, envelope, expr)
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
                     fractions: Mapping[str, float]
                     ) -> tuple[dict[str, Any], dict[str, Any] | None]:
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
        return {"ok": False, "field": "bounding", "detail": str(exc)}, None
    if variables != tuple(obj.var_names):
        return ({"ok": False, "field": "variables", "detail": f"variables {variables} "
                 f"differ from the expression's {obj.var_names}"}, None)
    witness = b.get("witness", {})
    names = obj.state_names + obj.coef_names
    if set(witness) != set(names) or not all(
            isinstance(witness[n], (int, float)) and math.isfinite(witness[n]) for n in names):
        return ({"ok": False, "field": "witness", "detail": f"witness must give every one of "
                 f"{', '.join(names)} as a finite number"}, None)
    point = np.array([witness[n] for n in obj.state_names], dtype=float)
    outside = [n for n, v, lo, hi in zip(obj.state_names, point, obj.lo, obj.hi)
               if not lo <= v <= hi]
    c = np.array([witness[n] for n in obj.coef_names], dtype=float)
    slack = _LP_REL * np.maximum(np.abs(obj.c_hi - obj.c_lo), np.abs(obj.c_mid))
    outside += [n for n, v, lo, hi, tol in zip(obj.coef_names, c, obj.c_lo, obj.c_hi, slack)
                if not lo - tol <= v <= hi + tol]
    if outside:
        return ({"ok": False, "field": "witness", "detail": "witness outside the envelope: "
                 + ", ".join(outside)}, None)
    try:
        worst, leaves = replay_tree(obj, b.get("tree", []))
    except (ValueError, TypeError) as exc:
        return ({"ok": False, "field": "tree", "detail": str(exc)}, None)
    sign = 1.0 if sense == "max_abs" else -1.0
    found = float(obj.values(point[None, :])[0])
    a, b0 = obj.affine_parts(point)
    at_coefs = abs(float(a @ c) + b0) if obj.coef_names else abs(b0)
    certified = sign * max(worst, sign * found)
    if bounding != "interval":
        # the relaxation's duals come from a solver run again here: the bound they give
        # is verified whatever they are, so the saved value stands if the replay
        # supports it (is at or inside it)
        saved = b.get("certified")
        if isinstance(saved, (int, float)) and sign * certified <= sign * saved:
            certified = float(saved)
    tol = float(b.get("tolerance", 0.0))
    score_gap = sign * certified - sign * found
    converged = bool(obj.dim == 0 or score_gap <= tol * abs(found))
    values = _jsonable({"found": found, "certified": certified,
                        "gap": _gap(found, certified), "converged": converged,
                        "leaves": leaves})
    problems = []
    if not math.isclose(at_coefs, found, rel_tol=_LP_REL, abs_tol=1e-300):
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
    return check, values
