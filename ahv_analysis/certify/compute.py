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

import math
import time
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any, cast

from flint import arb

from ahv_analysis.certify import chain
from ahv_analysis.controllers import performance
from ahv_analysis.certify.bounds import Bracket, Objective, bracket
from ahv_analysis.certify.relaxation import LP_SOLVER
from ahv_analysis.certify.certificate import LOOPS, Certificate, _jsonable
from ahv_analysis.certify.hypothesis import Envelope
from ahv_analysis.certify.interval import compile_arb, interval, upper_float
from ahv_analysis.symbolic.expressions import (THETA_PHI_NAMES, THETA_V_NAMES,
                                               derive_expressions)

if TYPE_CHECKING:
    from ahv_analysis.controllers.scenario import Scenario
    from ahv_analysis.symbolic.expressions import BoundExpressions

__all__ = ["certify", "METHOD", "QUANTITIES"]

_UNITS = {"gamma": "rad", "alpha": "rad", "Q": "rad/s", "V": "ft/s"}
# brackets whose branch-and-bound bisects the coefficient box too: the gains are
# products of a coefficient and a state function, which ball arithmetic over-widens
# when the coefficient box is wide (at +-80 % it would report |g| can vanish)
SPLIT_COEFFICIENTS = ("g_min", "g_max")
METHOD = ("found: vertices + seeded random sampling + L-BFGS-B over the states, "
          "coefficient worst case by LP (cvxpy, Clarabel); certified: interval branch-and-"
          "bound with python-flint arb balls (outward rounding), coefficients as balls "
          "(bisected too in the g brackets), look-ahead bisection")


# the brackets of each loop, in the order certify computes them
QUANTITIES = {"gamma": ("g_min", "f_max"), "alpha": ("g_min", "f_max", "g_max"),
               "Q": ("g_min", "f_max")}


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
    opts: dict[str, Any] = {"tolerance": tolerance, "max_boxes": max_boxes, "seed": seed,
                            "progress": progress}

    def run(loop: str, quantity: str, box: Mapping[str, tuple[float, float]]) -> Bracket:
        e = expr.g(loop) if quantity.startswith("g") else expr.f(loop)
        sense = "min_abs" if quantity == "g_min" else "max_abs"
        obj = Objective(e, sense, box, coefs, fractions,
                        split_coefficients=quantity in SPLIT_COEFFICIENTS, bounding=bounding)
        return bracket(obj, label=f"{quantity} {loop}", **opts)

    br: dict[str, dict[str, Bracket]] = {loop: {} for loop in LOOPS}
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


def _v_Q_dot(expr: BoundExpressions, envelope: Envelope,
             pairs: Mapping[str, Mapping[str, tuple[Any, Any]]]) -> dict[str, Any]:
    """``|v_Q_dot|max`` through (47), (49), (54) (or the envelope's assumption).

    ``pairs[loop][quantity] = (found, certified)``; returns ``found`` (a float),
    ``certified`` (a float rounded up) and ``source``.
    """
    k = expr.constants
    init = envelope.initial.get("e_alpha_nor", 0.0)
    out: dict[str, Any] = {}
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


def _chain(expr: BoundExpressions, envelope: Envelope, coefs: Mapping[str, Any],
           pairs: Mapping[str, Mapping[str, tuple[Any, Any]]]) -> dict[str, Any]:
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
    out: dict[str, Any] = {"lambda": {}, "bound_e_nor": {}, "bound_e": {}}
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
    return cast(dict[str, Any], _jsonable(out))


def _boxes(expr: BoundExpressions, envelope: Envelope) -> tuple[
        dict[str, tuple[float, float]], dict[str, tuple[float, float, float]],
        dict[str, float]]:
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


def _velocity(expr: BoundExpressions, envelope: Envelope, coefs: Mapping[str, Any],
              e_V_nor0: float) -> dict[str, Any]:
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

    def ball_of(name: str, disturbed: bool = True) -> arb:
        nom, lo, hi = coefs[name]
        frac = arb(float(envelope.uncertainty.get(expr.groups[name], 0.0)))
        b = (arb(nom) * (1 - frac)).union(arb(nom) * (1 + frac))
        if disturbed and expr.groups[name] == "thrust":
            b = b * interval(1.0 + d_lo, 1.0 + d_hi)
        return b

    def sup_norm(names: Sequence[str], center: Sequence[float] | None = None,
                 disturbed: bool = True) -> tuple[arb, float]:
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
    gains = (k["k_V"], k["kappa_V1"], k["rho_V1"], k["kappa_V2"], k["rho_V2"], k["eps"])

    def constants(theta: Any, phi: Any, phi0: Any, mu: float | None) -> Any:
        if mu is None:
            return chain.velocity_constants(*gains, theta, phi, chain.BALL)
        return chain.velocity_constants_tv(*gains, theta, phi, phi0, d_rate, mu, chain.BALL)

    mu: float | None = None
    if d_rate != 0:
        def lam_of(m: float) -> Any:
            a_m, b_m = constants(theta_b, phi_b, phi0_b, m)
            return chain.lambda_velocity(L0, a_m, b_m, chain.BALL).upper()
        mu = min(_MU_GRID, key=lam_of)
    out: dict[str, Any] = {}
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


def _disturbance_rate(scenario: Scenario) -> arb:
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
    units: dict[Any, Any] = {}
    for atom in rate.atoms(sp.sin, sp.cos):
        units[atom] = sp.Symbol(f"_u{len(units)}", real=True)
    rate = rate.xreplace(units)
    if t in rate.free_symbols:
        raise ValueError("thrust disturbance rate still depends on t after bounding its "
                         "trigonometric terms")
    syms = sorted(rate.free_symbols, key=lambda x: x.name)
    (value,) = compile_arb([rate], syms)(*[interval(-1.0, 1.0) for _ in syms])
    return arb(upper_float(value.abs_upper()))


def _assumptions(envelope: Envelope, expr: BoundExpressions, ch: Mapping[str, Any],
                 br: Mapping[str, Any]) -> dict[str, Any]:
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
                   "every time; t in time_s; the governor state V_adj stays in its box "
                   "(the FER may saturate: the governor (14) cancels V_adj from "
                   "e_V_dot, so (33) holds through it); the initial normalized errors "
                   "are the envelope's"),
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


def _versions() -> dict[str, str | None]:
    from importlib.metadata import PackageNotFoundError, version

    out: dict[str, str | None] = {}
    for name in ("python-flint", "cvxpy", "clarabel", "sympy", "numpy", "scipy"):
        try:
            out[name] = version(name)
        except PackageNotFoundError:
            out[name] = None
    return out


def _num(x: Any) -> float:
    """Upper float of a ball (or a float as is)."""
    if isinstance(x, arb):
        return upper_float(x)
    return float(x)


def _up(x: float) -> float:
    return math.nextafter(float(x), math.inf)
