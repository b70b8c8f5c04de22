"""The coefficient worst case of an affine expression at fixed states.

Every ``f_x`` and ``g_x`` is affine in the uncertain coefficients at fixed states,
``f = a(x)^T c + b(x)`` (:mod:`ahv_analysis.certify.bounds`), so its largest (or
smallest) ``|f|`` over the coefficient box is a linear program whose optimum is a
vertex of the box.  :func:`coefficient_vertex` gives that vertex in closed form: the
brackets record it at their witness, and a re-check recomputes it from the same floats
and compares it exactly.  :func:`coefficient_worst_case_lp` solves the same LP with
cvxpy, the independent cross-check of the tests.
"""

from __future__ import annotations

from typing import Any

import cvxpy as cp
import numpy as np
from numpy.typing import ArrayLike

from ahv_analysis.certify.relaxation import LP_SOLVER

__all__ = ["coefficient_vertex", "coefficient_worst_case_lp"]


def coefficient_vertex(objective: Any,
                       point: ArrayLike) -> tuple[float, dict[str, float], str]:
    """The coefficient worst case at fixed states, in closed form (no solver).

    ``f = a^T c + b`` is affine in the coefficients, so its worst case over the
    coefficient box is a vertex: for ``max |f|``, ``c = c_mid + s sign(a) r`` with
    ``s = sign(a^T c_mid + b)``; for ``min |f|``, ``c = c_mid - s sign(a) r`` when that
    keeps the sign of ``f``, else the point of that segment where ``f = 0`` (clipped into
    the box).  The coefficients lie in the box exactly, and the same floats give the
    same vertex in a re-check, so the witness is compared exactly
    (:func:`coefficient_worst_case_lp` solves the same problem as an LP, the
    independent cross-check of the tests).

    Returns
    -------
    tuple
        ``(value, coefficients, status)``: ``|a^T c + b|`` at the vertex, the vertex by
        coefficient name, ``"optimal"`` (``"none"`` without coefficients).
    """
    a, b = objective.affine_parts(point)
    if not objective.coef_names:
        return abs(b), {}, "none"
    nominal = float(a @ objective.c_mid + b)
    s = 1.0 if nominal >= 0.0 else -1.0
    step = np.sign(a) * objective.c_rad
    if objective.sense == "max_abs":
        c = objective.c_mid + s * step
    else:
        spread = float(np.abs(a) @ objective.c_rad)
        t = 1.0 if spread <= abs(nominal) else abs(nominal) / spread
        c = objective.c_mid - s * t * step
    c = np.clip(c, objective.c_lo, objective.c_hi)
    value = abs(sum(float(ai) * float(ci) for ai, ci in zip(a, c)) + float(b))
    return value, dict(zip(objective.coef_names, map(float, c))), "optimal"


def coefficient_worst_case_lp(objective, point):
    """The LP of the coefficient worst case at fixed states, solved with cvxpy and Clarabel.

    Returns
    -------
    tuple
        ``(value, coefficients, status)``: ``max |a^T c + b|`` (or ``min``) over the
        box, the maximising coefficient vector, and the solver status.
    """
    a, b = objective.affine_parts(point)
    if not objective.coef_names:
        return abs(b), {}, "none"
    c = cp.Variable(len(a))
    cons = [c >= objective.c_lo, c <= objective.c_hi]
    expr = a @ c + b
    if objective.sense == "max_abs":
        best = None
        for sign in (1.0, -1.0):
            prob = cp.Problem(cp.Maximize(sign * expr), cons)
            prob.solve(solver=LP_SOLVER)
            if best is None or prob.value > best[0]:
                best = (float(prob.value), np.array(c.value, dtype=float), prob.status)
    else:
        # min |a^T c + b| = min s.t. -s <= a^T c + b <= s
        s = cp.Variable()
        prob = cp.Problem(cp.Minimize(s), cons + [expr <= s, -expr <= s])
        prob.solve(solver=LP_SOLVER)
        best = (float(prob.value), np.array(c.value, dtype=float), prob.status)
    value, vec, status = best
    return value, dict(zip(objective.coef_names, map(float, vec))), status
