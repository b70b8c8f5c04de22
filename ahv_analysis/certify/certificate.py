"""The certificate: every bracket, the lambda chain, and its re-check.

:func:`certify` computes, for the envelope's scenario and assumptions,

* the brackets ``[found, certified]`` of ``|f_x|max`` and ``|g_x|min`` for
  ``x = gamma, alpha, Q`` (:mod:`ahv_analysis.certify.bounds`), and ``|g_alpha|max``
  which the bound on ``v_Q_dot`` needs;
* the chain (:mod:`ahv_analysis.certify.chain`): ``lambda_gamma`` (44),
  ``lambda_alpha`` (52), ``|v_Q_dot|max`` through (49), (54) (it sets the
  ``v_Q_dot`` box of ``f_Q``), ``lambda_Q`` (59), and ``lambda_V`` (33) from
  ``Theta = sup ||Theta_V||`` and ``sup ||Theta_Phi||`` over the coefficient box;
* the guaranteed ``|e_x_nor| <= 2 arctan(lambda_x) / pi`` and ``|e_x| <= beta_x(t)``
  times it.

The certified side of the chain is computed in ball arithmetic from the certified
brackets; the *found* side (the same formulas on the found values) brackets the
paper's ``lambda_x``: with the true ``|f|max`` and ``|g|min`` inside their brackets,
``lambda_x`` lies in ``[lambda(found), lambda(certified)]``.

Conditions of validity, all stated by the envelope: the states, inputs, elastic
accelerations, normalized errors and ``gamma_ref_dot`` stay in their boxes; the
coefficients stay in their box at every time.  The velocity bound (33) also needs
``Theta_Phi`` constant (the paper's update law (31) is for a constant vector): the
relative thrust disturbance multiplies every thrust coefficient by ``1 + d(t)``,
which the bound folds into the boxes of ``Theta_V`` and ``Theta_Phi`` but which a
time-varying ``d`` makes ``Theta_Phi`` violate; the certificate says so in its
``assumptions``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any
import dataclasses
import json
import math
import os
import time
from pathlib import Path

import numpy as np
from flint import arb

from ahv_analysis.certify import chain
from ahv_analysis.controllers import performance
from ahv_analysis.certify.bounds import LP_SOLVER, Objective, _gap, bracket, replay_tree
from ahv_analysis.certify.envelope import Envelope, _validate_study, check_run
from ahv_analysis.certify.interval import compile_arb, interval, upper_float
from ahv_analysis.symbolic.expressions import (THETA_PHI_NAMES, THETA_V_NAMES,
                                               derive_expressions)

from ahv_analysis._types import PathLike

if TYPE_CHECKING:
    from ahv_analysis.controllers.closedloop import RunResult

__all__ = ["Certificate", "certify", "recheck_certificate", "compare_with_run",
           "RecheckResult", "LOOPS"]

LOOPS = ("gamma", "alpha", "Q")
_UNITS = {"gamma": "rad", "alpha": "rad", "Q": "rad/s", "V": "ft/s"}
# brackets whose branch-and-bound bisects the coefficient box too: the gains are
# products of a coefficient and a state function, which ball arithmetic over-widens
# when the coefficient box is wide (at +-80 % it would report |g| can vanish)
SPLIT_COEFFICIENTS = ("g_min", "g_max")
METHOD = ("found: vertices + seeded random sampling + L-BFGS-B over the states, "
          "coefficient worst case by LP (cvxpy, Clarabel); certified: interval branch-and-"
          "bound with python-flint arb balls (outward rounding), coefficients as balls "
          "(bisected too in the g brackets), look-ahead bisection")


@dataclasses.dataclass(frozen=True)
class Certificate:
    """A JSON-serialisable certificate (see the module docstring).

    Attributes
    ----------
    envelope : dict
        :meth:`Envelope.to_dict` of the assumptions.
    brackets : dict
        ``brackets[loop][quantity]`` = :meth:`Bracket.to_dict` for ``f_max``,
        ``g_min`` (and ``g_max`` for ``alpha``).
    chain : dict
        ``lambda``, ``bound_e_nor`` (both ``{"found", "certified"}``), ``bound_e``
        per loop, ``v_Q_dot_max``, and the velocity loop's ``Theta``,
        ``Theta_Phi_norm``, ``a_V``, ``b_V``, ``L_V0``.
    assumptions : dict
        Conditions of validity and self-consistency checks.
    method : str
    solver : dict
        LP solver name and per-bracket status.
    tolerance : float
    max_boxes : int
    wall_time_s : float
    """

    envelope: dict
    brackets: dict
    chain: dict
    assumptions: dict
    method: str
    solver: dict
    tolerance: float
    max_boxes: int
    wall_time_s: float
    closure: dict | None = None

    def to_dict(self):
        """Every field of the certificate as a dictionary.

        Returns
        -------
        dict
            Field name to value (see ``docs/guide-certify.md``).
        """
        return dataclasses.asdict(self)

    def to_json(self, path=None, *, indent=1):
        """The certificate as JSON text; written to ``path`` when given.

        Parameters
        ----------
        path : str or os.PathLike, optional
            File to write the text to.
        indent : int, optional
            JSON indentation.

        Returns
        -------
        str
            The JSON text.
        """
        text = json.dumps(_jsonable(self.to_dict()), indent=indent)
        if path is not None:
            Path(path).write_text(text)
        return text

    @classmethod
    def from_dict(cls, data):
        """Build a certificate from :meth:`to_dict` or its JSON.

        Parameters
        ----------
        data : mapping
            Field name to value; ``closure`` may be missing.

        Returns
        -------
        Certificate
            The certificate.

        Raises
        ------
        ValueError
            A field is missing.
        """
        fields = {f.name for f in dataclasses.fields(cls)}
        missing = sorted(fields - set(data) - {"closure"})
        if missing:
            raise ValueError(f"certificate: missing key(s) {', '.join(missing)}")
        return cls(**{k: data[k] for k in fields if k in data})

    @classmethod
    def load(cls, path):
        """Read a certificate written by :meth:`to_json` (errors name the file).

        Parameters
        ----------
        path : str or os.PathLike
            The JSON file.

        Returns
        -------
        Certificate
            The certificate of the file.
        """
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"certificate file {str(path)!r} does not exist")
        try:
            data = json.loads(path.read_text())
        except (OSError, UnicodeDecodeError, ValueError) as exc:
            raise ValueError(f"certificate file {str(path)!r} is not readable JSON: "
                             f"{_short(exc)}") from None
        if not isinstance(data, dict):
            raise ValueError(f"certificate file {str(path)!r}: top level must be an object, "
                             f"got {type(data).__name__}")
        try:
            return cls.from_dict(data)
        except ValueError as exc:
            raise ValueError(f"certificate file {str(path)!r}: {_short(exc)}") from None

    def summary(self):
        """The keys of ``ahv-analysis certify --json`` (issue 4, item 6), no others.

        ``lambda_gamma``, ``lambda_alpha``, ``lambda_Q``, ``lambda_V`` (certified);
        ``f_max`` and ``g_min`` per loop as ``{"found", "certified"}``; ``bound_e_nor``
        per loop and ``V``; ``assumptions``; ``wall_time_s``.  The command adds
        ``observed_e_nor`` and ``dominates_observed`` when it is given a run.

        Returns
        -------
        dict
            The summary described above, JSON-ready.
        """
        ch = self.chain
        out = {f"lambda_{x}": ch["lambda"][x]["certified"] for x in LOOPS + ("V",)}
        out["f_max"] = {x: _pair(self.brackets[x]["f_max"]) for x in LOOPS}
        out["g_min"] = {x: _pair(self.brackets[x]["g_min"]) for x in LOOPS}
        out["bound_e_nor"] = {x: ch["bound_e_nor"][x]["certified"] for x in LOOPS + ("V",)}
        out["assumptions"] = self.assumptions
        out["wall_time_s"] = self.wall_time_s
        return _jsonable(out)

    @property
    def boxes(self):
        """Boxes evaluated in ball arithmetic over every bracket."""
        return sum(b["boxes"] for loop in self.brackets.values() for b in loop.values())

    @property
    def max_gap(self):
        """The largest relative gap of the ``f_max`` and ``g_min`` brackets."""
        return max(self.brackets[x][q]["gap"] for x in LOOPS for q in ("f_max", "g_min"))


def certify(envelope: Envelope, *, tolerance: float = 0.01, max_boxes: int = 20000,
            seed: int = 0, progress: bool = False,
            bounding: str = "interval") -> Certificate:
    """Compute the certificate of ``envelope``.

    Parameters
    ----------
    envelope : Envelope
    tolerance : float, optional
        Relative gap at which a bracket's refinement stops, in (0, 1).
    max_boxes : int, optional
        Budget of ball evaluations per bracket (positive).
    seed : int, optional
        Seed of the random part of the search.
    progress : bool, optional
        A tqdm progress bar while boxes are refined.
    bounding : {"interval", "relaxation", "both"}, optional
        The branch-and-bound's bounding function (:class:`~ahv_analysis.certify.bounds.
        Objective`); ``"relaxation"`` and ``"both"`` solve a verified LP per box.

    Returns
    -------
    Certificate

    Raises
    ------
    ValueError
        Invalid ``tolerance`` or ``max_boxes``; an envelope in which some ``g_x`` can
        vanish (no certificate exists: ``|g_x|min = 0``).
    """
    if not isinstance(envelope, Envelope):
        raise TypeError(f"envelope must be an Envelope, got {type(envelope).__name__}")
    if isinstance(tolerance, bool) or not isinstance(tolerance, (int, float)) \
            or not 0.0 < tolerance < 1.0:
        raise ValueError(f"tolerance = {tolerance!r} must be a number in (0, 1)")
    if isinstance(max_boxes, bool) or not isinstance(max_boxes, int) or max_boxes < 1:
        raise ValueError(f"max_boxes = {max_boxes!r} must be a positive integer")
    start = time.perf_counter()
    expr = derive_expressions(envelope.to_scenario())
    boxes, coefs, fractions = _boxes(expr, envelope)
    opts = {"tolerance": tolerance, "max_boxes": max_boxes, "seed": seed,
            "progress": progress}

    def run(loop, quantity, box):
        e = expr.g(loop) if quantity.startswith("g") else expr.f(loop)
        sense = "min_abs" if quantity == "g_min" else "max_abs"
        obj = Objective(e, sense, box, coefs, fractions,
                        split_coefficients=quantity in SPLIT_COEFFICIENTS, bounding=bounding)
        return bracket(obj, label=f"{quantity} {loop}", **opts)

    br = {loop: {} for loop in LOOPS}
    for loop in ("gamma", "alpha"):
        br[loop]["g_min"] = run(loop, "g_min", boxes)
        if br[loop]["g_min"].certified <= 0.0:
            raise ValueError(f"|g_{loop}| can vanish in envelope {envelope.name!r} "
                             "(certified |g|min = 0): no bound exists")
        br[loop]["f_max"] = run(loop, "f_max", boxes)
    br["alpha"]["g_max"] = run("alpha", "g_max", boxes)
    br["Q"]["g_min"] = run("Q", "g_min", boxes)
    if br["Q"]["g_min"].certified <= 0.0:
        raise ValueError(f"|g_Q| can vanish in envelope {envelope.name!r}: no bound exists")

    pairs = {loop: {q: (b.found, b.certified) for q, b in d.items()} for loop, d in br.items()}
    vq = _v_Q_dot(expr, envelope, pairs)
    q_box = dict(boxes, v_Q_dot=(-vq["certified"], vq["certified"]))
    br["Q"]["f_max"] = run("Q", "f_max", q_box)
    pairs["Q"]["f_max"] = (br["Q"]["f_max"].found, br["Q"]["f_max"].certified)
    chain_out = _chain(expr, envelope, coefs, pairs)
    brackets = {loop: {q: _jsonable(b.to_dict()) for q, b in d.items()}
                for loop, d in br.items()}
    assumptions = _assumptions(envelope, expr, chain_out, brackets)
    solver = {"lp": str(LP_SOLVER), "status": {
        f"{q} {loop}": b.lp_status for loop, d in br.items() for q, b in d.items()},
        "versions": _versions()}
    return Certificate(envelope=envelope.to_dict(), brackets=brackets, chain=chain_out,
                       assumptions=assumptions, method=METHOD, solver=solver,
                       tolerance=float(tolerance), max_boxes=int(max_boxes),
                       wall_time_s=time.perf_counter() - start)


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


# relative tolerance of a re-derived number against the saved one: the re-check
# repeats the same ball computations, so anything but rounding noise is a difference
_REL = 1e-12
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
    checks, diffs = {}, []
    derived, pairs = {}, {}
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
            replay = _SECTION_RECHECKS.get("closure")
            if replay is None:
                diff, detail = "closure", ("no re-check of the closure is registered "
                                           "(import ahv_analysis.certify)")
            else:
                diff, detail = replay(cert, envelope, expr)
            checks["closure"] = {"ok": diff is None, "detail": detail}
            if diff:
                diffs.append(diff)
    ok = all(c["ok"] for c in checks.values()) and not diffs
    return RecheckResult(ok=ok, checks=checks, first_difference=diffs[0] if diffs else None)


# Re-checks of a certificate's optional sections, by field name: the module that writes a
# section registers its replay (the closure: ahv_analysis.certify.closure, imported with
# the package), so that this module needs no import of the modules built on it.
_SECTION_RECHECKS: dict = {}


def register_section_recheck(section, replay):
    """Register ``replay(cert, envelope, expr) -> (first difference or None, detail)``.

    ``section`` is the :class:`Certificate` field it re-checks (``"closure"``).
    """
    if section not in {f.name for f in dataclasses.fields(Certificate)}:
        raise ValueError(f"section = {section!r} is not a field of Certificate")
    _SECTION_RECHECKS[section] = replay


_QUANTITIES = {"gamma": ("g_min", "f_max"), "alpha": ("g_min", "f_max", "g_max"),
               "Q": ("g_min", "f_max")}


def _saved_pairs(brackets):
    out = {}
    for loop, quantities in brackets.items():
        for q, b in quantities.items():
            try:
                out.setdefault(loop, {})[q] = (float(b["found"]), float(b["certified"]))
            except (KeyError, TypeError, ValueError):
                out.setdefault(loop, {})[q] = (math.nan, math.nan)
    return out


def _recheck_bracket(expr, loop, quantity, b, box, coefs, fractions):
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


def _first_difference(saved, derived, path):
    """Dotted path of the first leaf where ``saved`` differs from ``derived``, or None."""
    if isinstance(derived, dict):
        if not isinstance(saved, dict):
            return path
        for key in derived:
            diff = _first_difference(saved.get(key, _MISSING), derived[key], f"{path}.{key}")
            if diff:
                return diff
        extra = sorted(set(saved) - set(derived))
        return f"{path}.{extra[0]}" if extra else None
    if isinstance(derived, (list, tuple)):
        if not isinstance(saved, (list, tuple)) or len(saved) != len(derived):
            return path
        for i, (a, b) in enumerate(zip(saved, derived)):
            diff = _first_difference(a, b, f"{path}[{i}]")
            if diff:
                return diff
        return None
    if isinstance(derived, bool) or isinstance(saved, bool):
        return None if saved is derived else path
    if isinstance(derived, (int, float)) and isinstance(saved, (int, float)):
        if math.isnan(derived) and math.isnan(saved):
            return None
        return None if math.isclose(saved, derived, rel_tol=_REL, abs_tol=1e-300) else path
    return None if saved == derived else path


_MISSING = object()


def compare_with_run(certificate: Certificate,
                     run: RunResult | PathLike) -> dict[str, Any]:
    """Certified bounds beside what a simulation observed.

    Parameters
    ----------
    certificate : Certificate
    run : RunResult or str or path-like
        A run, a ``reproduce`` output folder, or a Monte Carlo study folder
        (``study.json``; then the observed values are the maxima over its runs, and
        only the coefficient assumptions can be checked: a study keeps metrics, not
        time series, so the state boxes are listed in ``unchecked``).

    Returns
    -------
    dict
        ``observed_e_nor`` and ``bound_e_nor`` per loop, ``dominates_observed``
        (bound >= observed), ``ratio`` (bound / observed: how conservative),
        ``assumptions_respected`` (bool), ``broken`` (names) and ``items`` (every
        assumption with its box and the observed range).
    """
    envelope = Envelope.from_dict(certificate.envelope, origin="certificate")
    if isinstance(run, (str, os.PathLike)) and (Path(run) / "study.json").is_file():
        return _compare_with_study(certificate, envelope, Path(run))
    checked = check_run(envelope, run)
    bound = {x: certificate.chain["bound_e_nor"][x]["certified"] for x in LOOPS + ("V",)}
    observed = checked.observed_e_nor
    return _jsonable({
        "observed_e_nor": observed, "bound_e_nor": bound,
        "dominates_observed": {x: bool(bound[x] >= observed[x]) for x in bound},
        "ratio": {x: (bound[x] / observed[x] if observed[x] > 0 else math.inf)
                  for x in bound},
        "assumptions_respected": checked.respected, "broken": checked.broken,
        "observed_v_Q_dot": checked.observed_v_Q_dot,
        "items": checked.items,
    })


def _compare_with_study(certificate, envelope, folder):
    from ahv_analysis.model.parameters import load_parameters

    study, frame = _validate_study(folder)
    frame = frame[frame["status"] != "error"]
    from ahv_analysis.metrics import RATIO_KEYS

    observed = {x: float(frame[c].max()) for x, c in RATIO_KEYS.items()}
    bound = {x: certificate.chain["bound_e_nor"][x]["certified"] for x in LOOPS + ("V",)}
    pset = load_parameters(study["scenario"]["params"])
    items, broken = {}, []
    for col in frame.columns:
        if not col.startswith("d_"):
            continue
        key = col[2:]
        frac = envelope.uncertainty.get(pset.coefficients[key].group, 0.0)
        amp = frame[f"tv_amp_{key}"].abs() if f"tv_amp_{key}" in frame else 0.0
        low, high = float((frame[col] - amp).min()), float((frame[col] + amp).max())
        ok = bool(-frac <= low and high <= frac)
        items[f"coefficient_{key}"] = {"box": [-frac, frac], "observed": [low, high],
                                       "respected": ok, "unit": "relative"}
        if not ok:
            broken.append(f"coefficient_{key}")
    return _jsonable({
        "observed_e_nor": observed, "bound_e_nor": bound,
        "dominates_observed": {x: bool(bound[x] >= observed[x]) for x in bound},
        "ratio": {x: (bound[x] / observed[x] if observed[x] > 0 else math.inf)
                  for x in bound},
        "assumptions_respected": not broken, "broken": broken,
        "unchecked": sorted(envelope.boxes) + ["time"], "runs": int(len(frame)),
        "items": items,
    })


def _v_Q_dot(expr, envelope, pairs):
    """``|v_Q_dot|max`` through (47), (49), (54) (or the envelope's assumption).

    ``pairs[loop][quantity] = (found, certified)``; returns ``found`` (a float),
    ``certified`` (a float rounded up) and ``source``.
    """
    k = expr.constants
    init = envelope.initial.get("e_alpha_nor", 0.0)
    out = {}
    for i, side in enumerate(("found", "certified")):
        lam = chain.lambda_loop(chain.tangent_of(init, chain.BALL),
                                pairs["alpha"]["f_max"][i], pairs["alpha"]["g_min"][i],
                                k["k_alpha"], chain.BALL)
        out[side] = _num(chain.v_Q_rate_bound(lam, pairs["alpha"]["f_max"][i],
                                              pairs["alpha"]["g_max"][i], k["k_alpha"],
                                              chain.BALL))
    out["source"] = "chain (47), (49), (54)"
    if envelope.v_Q_dot_max is not None:
        out["certified"], out["source"] = float(envelope.v_Q_dot_max), "envelope assumption"
    return out


def _chain(expr, envelope, coefs, pairs):
    """Every number of the chain from the brackets' ``(found, certified)`` pairs.

    The one computation of the chain, used by :func:`certify` and by
    :func:`recheck_certificate` (which feeds it the values it re-derived).
    """
    k = expr.constants
    init = {x: envelope.initial.get(f"e_{x}_nor", 0.0) for x in LOOPS + ("V",)}
    lam = {}
    for loop in LOOPS:
        lam[loop] = {side: chain.lambda_loop(
            chain.tangent_of(init[loop], chain.BALL), pairs[loop]["f_max"][i],
            pairs[loop]["g_min"][i], k[f"k_{loop}"], chain.BALL)
            for i, side in enumerate(("found", "certified"))}
    velocity = _velocity(expr, envelope, coefs, init["V"])
    lam["V"] = {"found": velocity.pop("_lambda_found"),
                "certified": velocity.pop("_lambda_certified")}
    out = {"lambda": {}, "bound_e_nor": {}, "bound_e": {}}
    t0 = envelope.time[0]
    for loop, pair in lam.items():
        out["lambda"][loop] = {s: _num(v) for s, v in pair.items()}
        out["bound_e_nor"][loop] = {
            s: min(1.0, _num(chain.normalized_bound(v, chain.BALL))) for s, v in pair.items()}
        beta0 = performance.bound(t0, k[f"beta_{loop}_w0"], k[f"beta_{loop}_winf"],
                                  k[f"beta_{loop}_tau"])
        b = out["bound_e_nor"][loop]["certified"]
        out["bound_e"][loop] = {"max": _up(beta0 * b), "final": _up(k[f"beta_{loop}_winf"] * b),
                                "unit": _UNITS[loop]}
    out["v_Q_dot_max"] = _v_Q_dot(expr, envelope, pairs)
    out["velocity"] = velocity
    return _jsonable(out)


def _boxes(expr, envelope):
    """State boxes (with the decay symbols) and the coefficient box of an envelope."""
    boxes = dict(envelope.boxes)
    for name, tau in expr.decay.items():
        boxes[name] = envelope.decay_box(tau)
    coefs, fractions = {}, {}
    for name in expr.coefficients:
        frac = float(envelope.uncertainty.get(expr.groups[name], 0.0))
        nom = expr.nominal[name]
        lo, hi = sorted((nom * (1.0 - frac), nom * (1.0 + frac)))
        coefs[name] = (nom, lo, hi)
        fractions[name] = frac
    return boxes, coefs, fractions


def _velocity(expr, envelope, coefs, e_V_nor0):
    """Theta, ||Theta_Phi||, a_V, b_V, L_V(0) and lambda_V of (33) over the box.

    ``sup ||Theta||`` over a box is attained at the vertex of largest magnitudes, so
    the found and certified values agree up to rounding; the thrust entries are
    scaled by ``1 + thrust_dist`` over its box (the plant's ``T (1 + d)``).  With a
    thrust disturbance, ``Theta_Phi(t) = (1 + d(t)) Theta_Phi0`` varies, and (33) is
    the re-derived :func:`~ahv_analysis.symbolic.chain.velocity_constants_tv` with
    ``|d_dot| <= D`` from the scenario's disturbance law and the Young weight ``mu``
    (from a fixed grid) that gives the smallest certified ``lambda_V``.
    """
    k = expr.constants
    d_lo, d_hi = envelope.box("thrust_dist")
    scenario = envelope.to_scenario()

    def ball_of(name, disturbed=True):
        nom, lo, hi = coefs[name]
        frac = arb(float(envelope.uncertainty.get(expr.groups[name], 0.0)))
        b = (arb(nom) * (1 - frac)).union(arb(nom) * (1 + frac))
        if disturbed and expr.groups[name] == "thrust":
            b = b * interval(1.0 + d_lo, 1.0 + d_hi)
        return b

    def sup_norm(names, center=None, disturbed=True):
        total_ball, total_float = arb(0), 0.0
        for i, n in enumerate(names):
            b = ball_of(n, disturbed)
            if center is not None:
                b = b - arb(float(center[i]))
            top = b.abs_upper()
            total_ball += top * top
            total_float += float(top) ** 2
        return total_ball.sqrt(), math.sqrt(total_float)

    theta_b, theta_f = sup_norm(THETA_V_NAMES)
    phi_b, phi_f = sup_norm(THETA_PHI_NAMES)
    phi0_b, phi0_f = sup_norm(THETA_PHI_NAMES, disturbed=False)
    theta_phi0 = [expr.nominal[n] for n in THETA_PHI_NAMES]
    dphi_b, _ = sup_norm(THETA_PHI_NAMES, theta_phi0)
    theta_hat0 = arb(float(scenario.theta_hat0))
    dtheta = (theta_b - theta_hat0).abs_upper().max(theta_hat0.abs_upper())
    e_tan0 = chain.tangent_of(e_V_nor0, chain.BALL)
    L0 = (e_tan0 * e_tan0 / 2 + arb(k["rho_V1"]) * dtheta * dtheta / 2
          + arb(k["rho_V2"]) * dphi_b * dphi_b / 2)
    d_rate = _disturbance_rate(scenario) if (d_lo, d_hi) != (0.0, 0.0) else arb(0)
    gains = tuple(k[f] for f in ("k_V", "kappa_V1", "rho_V1", "kappa_V2", "rho_V2", "eps"))

    def constants(theta, phi, phi0, mu):
        if mu is None:
            return chain.velocity_constants(*gains, theta, phi, chain.BALL)
        return chain.velocity_constants_tv(*gains, theta, phi, phi0, d_rate, mu, chain.BALL)

    mu = None
    if d_rate != 0:
        def lam_of(m):
            return chain.lambda_velocity(L0, *constants(theta_b, phi_b, phi0_b, m),
                                         chain.BALL).upper()
        mu = min(_MU_GRID, key=lam_of)
    out = {}
    for side, theta, phi, phi0 in (("found", theta_f, phi_f, phi0_f),
                                   ("certified", theta_b, phi_b, phi0_b)):
        a, b = constants(theta, phi, phi0, mu)
        lam = chain.lambda_velocity(L0, a, b, chain.BALL)
        out[side] = {"Theta": _num(theta), "Theta_Phi_norm": _num(phi), "a_V": _num(a),
                     "b_V": _num(b), "L_V0": _num(L0)}
        out[f"_lambda_{side}"] = lam
    out["kappa_V1"] = k["kappa_V1"]
    out["disturbance_rate_max"] = _num(d_rate)
    out["mu"] = mu
    out["Theta_Phi0_norm"] = _num(phi0_b)
    out["note"] = ("b_V includes kappa_V1 Theta^2 / 2 with the scenario's kappa_V1; "
                   "lambda_V is reported as (33) gives it"
                   + ("" if mu is None else "; (33) re-derived for the time-varying "
                      "Theta_Phi (1 + d(t)) with |d_dot| <= disturbance_rate_max, Young "
                      "weight mu"))
    return out


# Young weights tried in the re-derived (33) (any mu in (0, 1) gives a valid bound)
_MU_GRID = (0.05, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9)


def _disturbance_rate(scenario):
    """``sup |d_dot|`` of the scenario's thrust disturbance, from its one law.

    The law :func:`~ahv_analysis.controllers.laws.thrust_disturbance` is
    differentiated in sympy; every ``sin``/``cos`` of time is then bounded by
    ``[-1, 1]`` in ball arithmetic.
    """
    import sympy as sp

    from ahv_analysis.controllers.laws import thrust_disturbance
    from ahv_analysis.ops import SYMBOLIC

    t = sp.Symbol("t", real=True)
    p = {"dist_disturbance_amplitude": float(scenario.disturbance_amplitude),
         "dist_disturbance_frequency": float(scenario.disturbance_frequency),
         "dist_disturbance_phase": 0.0}
    rate = sp.diff(thrust_disturbance(t, p, SYMBOLIC), t)
    units = {}
    for atom in rate.atoms(sp.sin, sp.cos):
        units[atom] = sp.Symbol(f"_u{len(units)}", real=True)
    rate = rate.xreplace(units)
    if t in rate.free_symbols:
        raise ValueError("thrust disturbance rate still depends on t after bounding its "
                         "trigonometric terms")
    syms = sorted(rate.free_symbols, key=lambda x: x.name)
    (value,) = compile_arb([rate], syms)(*[interval(-1.0, 1.0) for _ in syms])
    return arb(upper_float(value.abs_upper()))


def _assumptions(envelope, expr, ch, br):
    k = expr.constants
    implied = {
        "delta_c": k["k_gamma"] * ch["lambda"]["gamma"]["certified"],
        "delta_e": k["k_Q"] * ch["lambda"]["Q"]["certified"],
    }
    consistency = {}
    for name, mag in implied.items():
        lo, hi = envelope.box(name)
        consistency[f"{name}_implied_within_box"] = {
            "implied": [-mag, mag], "box": [lo, hi], "holds": bool(lo <= -mag and mag <= hi)}
    for loop in LOOPS + ("V",):
        lo, hi = envelope.box(f"e_{loop}_nor")
        b = ch["bound_e_nor"][loop]["certified"]
        consistency[f"e_{loop}_nor_bound_within_box"] = {
            "implied": [-b, b], "box": [lo, hi], "holds": bool(lo <= -b and b <= hi)}
    sign_ok = {}
    for loop, key in (("gamma", "CL_dc"), ("Q", "CM_de")):
        nom, frac = expr.nominal[key], envelope.uncertainty.get(expr.groups[key], 0.0)
        sign_ok[loop] = bool(frac < 1.0 and nom != 0.0)
    d_lo, d_hi = envelope.box("thrust_dist")
    return {
        "envelope": envelope.name,
        "stated": ("states, inputs, elastic accelerations, normalized errors and "
                   "gamma_ref_dot stay in their boxes; coefficients stay in their box at "
                   "every time; t in time_s"),
        "v_Q_dot": ch["v_Q_dot_max"]["source"],
        "velocity_theta_phi_constant": bool(d_lo == 0.0 and d_hi == 0.0),
        "velocity_note": ("the paper's (33) assumes a constant Theta_Phi; the thrust "
                          "disturbance d(t) makes it (1 + d(t)) Theta_Phi0, so lambda_V uses "
                          "(33) re-derived with d_dot as a bounded term (|d_dot| <= "
                          f"{ch['velocity']['disturbance_rate_max']:.6g} 1/s from the "
                          "scenario's disturbance law)" if (d_lo, d_hi) != (0.0, 0.0) else
                          "no thrust disturbance: Theta_Phi constant as (33) assumes"),
        "velocity_disturbance_covered": True,
        "sign_g_constant": {loop: bool(ok and br[loop]["g_min"]["certified"] > 0.0)
                            for loop, ok in sign_ok.items()},
        "all_brackets_converged": all(b["converged"] for d in br.values() for b in d.values()),
        "consistency": consistency,
    }


def _versions():
    from importlib.metadata import PackageNotFoundError, version

    out = {}
    for name in ("python-flint", "cvxpy", "clarabel", "sympy", "numpy", "scipy"):
        try:
            out[name] = version(name)
        except PackageNotFoundError:
            out[name] = None
    return out


def _short(exc, limit=300):
    """The message of ``exc``, cut to ``limit`` characters (no giant error texts)."""
    text = str(exc)
    return text if len(text) <= limit else text[:limit] + f"... ({len(text)} characters)"


def _num(x):
    """Upper float of a ball (or a float as is)."""
    if isinstance(x, arb):
        return upper_float(x)
    return float(x)


def _up(x):
    return math.nextafter(float(x), math.inf)


def _pair(b):
    return {"found": b["found"], "certified": b["certified"]}


def _jsonable(value):
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, (np.floating, float)):
        v = float(value)
        return v if math.isfinite(v) else ("inf" if v > 0 else "-inf" if v < 0 else "nan")
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    return value
