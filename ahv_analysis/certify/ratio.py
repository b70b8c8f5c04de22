"""``sup |f_x / g_x|`` at one point: the bound (43) needs, certified by branch-and-bound.

The paper's (43) reads ``Q_dot <= pi |e_tan| / (2 cos^2) (|f| - k |g| |e_tan|)``: the
tangent error decreases as soon as ``|e_tan| > |f| / (k |g|)`` *at the current point*.
So ``|e_tan| <= max(|e_tan(0)|, R / k)`` with ``R = sup |f / g|`` over the envelope,
and the surface law gives ``|delta| = k |e_tan| <= max(k |e_tan(0)|, R)``.  The
certificate's chain uses ``|f|max / |g|min``, the two taken at different corners,
which is larger (often much larger) than ``R``.

:func:`ratio_bracket` brackets ``R``:

*found*
    A value the ratio really takes: at a state point the coefficient worst case of
    ``|f|`` (the LP ``|a^T c_mid + b| + |a|^T r``) and of ``|g|`` are attained at the
    *same* coefficient vector when ``f`` and ``g`` share no coefficient (checked; it
    holds for every loop of the model: ``g`` carries only the control derivative),
    so the ratio of the two is a value of ``|f / g|``.  Seeded random points,
    vertices and L-BFGS-B polishing, then every midpoint of the branch-and-bound.

*certified*
    The interval branch-and-bound of :func:`ahv_analysis.certify.bounds.branch_and_bound`
    over the state box with the enclosure ``|F|upper / |G|lower`` of the ``arb`` balls
    ``F``, ``G`` of ``f`` and ``g`` over the same sub-box (coefficients as balls):
    every point of the sub-box has ``|f / g| <= |F|upper / |G|lower``, and the
    sub-boxes cover the box, so the largest leaf bound is a sound bound of ``R``.

The method and the measured numbers are in ``docs/certificate-tube.md``.
"""

from __future__ import annotations

import math

import numpy as np
from flint import arb

from ahv_analysis.certify.bounds import Objective, branch_and_bound, search
from ahv_analysis.certify.worst_case import coefficient_vertex
from ahv_analysis.certify.interval import interval, upper_float

__all__ = ["RatioObjective", "ratio_bracket", "envelope_boxes", "surface_ratios"]


class RatioObjective:
    """``max |f / g|`` over a state box, the coefficients in their box.

    Parameters
    ----------
    f, g : sympy.Expr
        Affine in the coefficient symbols, with no coefficient in common.
    box : mapping of str to (float, float)
        Every state variable of ``f`` and ``g`` [native units].
    coefficients, fractions : mapping
        As for :class:`~ahv_analysis.certify.bounds.Objective`.

    Raises
    ------
    ValueError
        When ``f`` and ``g`` share a coefficient (the found side would not be a value
        the ratio takes) or a variable has no box.
    """

    split_coefficients = False
    bounding = "interval"

    def __init__(self, f, g, box, coefficients, fractions):
        self.f = Objective(f, "max_abs", box, coefficients, fractions)
        self.g = Objective(g, "min_abs", box, coefficients, fractions)
        shared = set(self.f.coef_names) & set(self.g.coef_names)
        if shared:
            raise ValueError(f"f and g share coefficient(s) {', '.join(sorted(shared))}: the "
                             "ratio's found side needs them disjoint")
        self.state_names = tuple(sorted(set(self.f.state_names) | set(self.g.state_names)))
        self.var_names = self.state_names
        self.coef_names = ()
        self.c_mid = np.zeros(0)
        self._fi = [self.state_names.index(n) for n in self.f.state_names]
        self._gi = [self.state_names.index(n) for n in self.g.state_names]
        self.lo = np.array([box[n][0] for n in self.state_names], dtype=float)
        self.hi = np.array([box[n][1] for n in self.state_names], dtype=float)
        self.candidates: list = []

    @property
    def dim(self):
        return len(self.state_names)

    @property
    def n_states(self):
        return len(self.state_names)

    def values(self, points):
        """``sup_c |f| / inf_c |g|`` per row of ``points``: a value of ``|f / g|``."""
        points = np.atleast_2d(np.asarray(points, dtype=float))
        fv = self.f.values(points[:, self._fi])
        gv = self.g.values(points[:, self._gi])
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(gv > 0.0, fv / np.where(gv > 0.0, gv, 1.0), np.inf)

    score = values

    def enclosure_score(self, lo, hi):
        """``|F|upper / |G|lower`` over ``[lo, hi]`` (``inf`` when ``G`` contains 0)."""
        balls = [interval(a, b) for a, b in zip(lo, hi)]
        (fb,) = self.f._arb(*[balls[i] for i in self._fi], *self.f._coef_balls)
        (gb,) = self.g._arb(*[balls[i] for i in self._gi], *self.g._coef_balls)
        if not (fb.is_finite() and gb.is_finite()) or gb.contains(0):
            return math.inf
        return upper_float(fb.abs_upper() / gb.abs_lower())

    def witness(self, point):
        """The state point with the coefficients at which the ratio is attained.

        ``f`` and ``g`` are affine in their coefficients, ``a^T c + b``, so the worst
        case over the coefficient box is a vertex, in closed form: for ``sup |f|``,
        ``c = c_mid + s sign(a) r`` with ``s = sign(a^T c_mid + b)``; for ``inf |g|``,
        ``c = c_mid - s sign(a) r`` when that keeps the sign of ``g``, else the point on
        the segment where ``g = 0``.  No LP solver is needed, here or in a re-check
        (the value is what :meth:`values` gives: ``|a^T c_mid + b| +- |a|^T r``).
        """
        point = np.asarray(point, dtype=float)
        out = {n: float(v) for n, v in zip(self.state_names, point)}
        for obj, idx in ((self.f, self._fi), (self.g, self._gi)):
            out.update(_vertex(obj, point[idx]))
        return out


def _vertex(obj, point):
    """The coefficients (by name) at which ``obj`` takes its worst case at ``point``."""
    return coefficient_vertex(obj, point)[1]


def ratio_bracket(f, g, box, coefficients, fractions, *, tolerance=0.01, max_boxes=20000,
                  seed=0):
    """``[found, certified]`` of ``sup |f / g|`` over a box (module docstring).

    Returns
    -------
    dict
        ``found``, ``certified`` (``>= sup |f/g|``), ``gap`` (relative), ``converged``,
        ``boxes``, ``leaves``, ``tolerance``, ``variables``, ``tree`` (the split tree,
        pre-order), ``witness`` (states and coefficients where ``found`` is taken).
    """
    obj = RatioObjective(f, g, box, coefficients, fractions)
    score, point = search(obj, seed=seed)
    bb = branch_and_bound(obj, score, point, tolerance=tolerance, max_boxes=max_boxes)
    found, certified = float(bb["found_score"]), float(bb["certified_score"])
    return {"found": found, "certified": certified,
            "gap": (certified - found) / found if found > 0 else math.inf,
            "converged": bool(bb["converged"]), "boxes": int(bb["boxes"]),
            "leaves": int(bb["leaves"]), "tolerance": float(tolerance),
            "variables": list(obj.state_names), "tree": bb["tree"],
            "witness": obj.witness(bb["found_point"])}


def envelope_boxes(expr, envelope, v_Q_dot_max=None):
    """The state boxes of ``envelope`` (decay symbols included) and its coefficient box.

    Returns ``(boxes, coefficients, fractions)`` in the form :class:`RatioObjective`
    takes; ``v_Q_dot_max`` adds the ``v_Q_dot`` box ``f_Q`` needs.
    """
    boxes = dict(envelope.boxes)
    for name, tau in expr.decay.items():
        boxes[name] = envelope.decay_box(tau)
    if v_Q_dot_max is not None:
        boxes["v_Q_dot"] = (-float(v_Q_dot_max), float(v_Q_dot_max))
    coefs, fractions = {}, {}
    for name in expr.coefficients:
        frac = float(envelope.uncertainty.get(expr.groups[name], 0.0))
        nom = float(expr.nominal[name])
        lo, hi = sorted((nom * (1.0 - frac), nom * (1.0 + frac)))
        coefs[name] = (nom, lo, hi)
        fractions[name] = frac
    return boxes, coefs, fractions


# the surface each loop's law sets, and the law
_SURFACE = {"gamma": ("delta_c", "(41)"), "Q": ("delta_e", "(56)")}


def surface_ratios(envelope, certificate, expr, *, tolerance=0.01, max_boxes=20000,
                   loops=("gamma", "Q")) -> dict:
    """The implied surface bounds from ``sup |f/g|`` (43) beside today's quotient.

    For ``x`` in ``loops``: ``ratio`` (:func:`ratio_bracket` of ``f_x / g_x``),
    ``lambda_ratio = max(|e_tan(0)|, R / k_x)`` (certified), ``surface_bound`` =
    ``k_x lambda_ratio`` [rad] and ``surface_bound_deg``, and ``quotient_bound`` /
    ``quotient_bound_deg``: ``k_x |f|max / (k_x |g|min)`` from the certificate's
    brackets (the chain's ``k_x lambda_x``).  ``f_Q`` is taken over the certificate's
    ``v_Q_dot`` box.
    """
    k = expr.constants
    vq = float(certificate.chain["v_Q_dot_max"]["certified"])
    boxes, coefs, fractions = envelope_boxes(expr, envelope, vq)
    out = {}
    for loop in loops:
        surface, law = _SURFACE[loop]
        br = ratio_bracket(expr.f(loop), expr.g(loop), boxes, coefs, fractions,
                           tolerance=tolerance, max_boxes=max_boxes)
        kx = arb(float(k[f"k_{loop}"]))
        e0 = float(envelope.initial.get(f"e_{loop}_nor", 0.0))
        tan0 = abs(arb(math.pi * e0 / 2).tan()) if e0 else arb(0)
        lam = tan0.max(arb(br["certified"]) / kx)
        bound = kx * lam
        quotient = float(k[f"k_{loop}"]) * float(certificate.chain["lambda"][loop]["certified"])
        out[surface] = {"loop": loop, "law": law, "ratio": br,
                        "lambda_ratio": upper_float(lam),
                        "surface_bound": upper_float(bound),
                        "surface_bound_deg": math.degrees(upper_float(bound)),
                        "quotient_bound": quotient,
                        "quotient_bound_deg": math.degrees(quotient)}
    return out

