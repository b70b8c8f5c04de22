"""A convex (linear) relaxation of ``f`` over a box, solved with cvxpy, its bound verified.

The second bounding function of the branch-and-bound (:mod:`ahv_analysis.certify.bounds`).
The expression's tree is walked once per box; every node gets an LP variable with
the node's interval enclosure (``arb`` balls) as its bounds, and constraints that hold
for every point of the box (the auxiliary-variable method of factorable programming):

* sums and constant multiples: equalities;
* a product of two nodes ``w = u v`` -- the products of coefficients and state
  functions among them: the four McCormick inequalities from the factors' bounds;
* a function of one node (``exp``, ``sin``, ``cos``, ``tan``, ``atan``, ``sqrt``,
  integer and reciprocal powers): on an interval where it is convex (or concave, the
  sign of its second derivative enclosed in balls), the secant above (below) and
  tangents at both ends and the middle below (above); otherwise only its bounds.

The LP ``max w_root`` is solved by cvxpy (Clarabel).  The solver's number is not
trusted: with its dual ``y >= 0`` of the inequalities ``A x <= b`` and ``z`` (any sign)
of the equalities ``E x = e``, the bound of Neumaier and Shcherbina,
``w_root <= y^T b + z^T e + sum_i sup((c - A^T y - E^T z)_i [l_i, u_i])``, is evaluated
in ball arithmetic with the constraint data as balls, so it holds for any ``y >= 0``,
any ``z`` and any rounding in the solver.  The LP's maximiser is returned too: its
state part is a candidate point for the found side.

The duals are kept (:meth:`Relaxation.solve`): a certificate stores them, and its
re-check rebuilds the rows from the expression and the box and evaluates the same
bound from the stored duals (:meth:`Relaxation.bound_from_duals`) in balls, with no LP
solver -- ball arithmetic is deterministic, so the bound comes out bit for bit
(``docs/guide-certify.md``).

Every coefficient of the constraints is computed in ``arb``: the LP receives their
midpoints, the verification their balls.
"""

from __future__ import annotations

import itertools
import math
import warnings
from collections.abc import Sequence

import cvxpy as cp
import numpy as np
import sympy as sp
from flint import arb

from ahv_analysis.certify.interval import interval, ipow, upper_float

__all__ = ["Relaxation", "relaxation_bound", "build_relaxation", "DualsError",
           "failed_duals"]

LP_SOLVER = cp.CLARABEL


class Relaxation:
    """The linear relaxation of one expression over one box.

    Parameters
    ----------
    expr : sympy.Expr
    boxes : mapping of sympy.Symbol to arb
        A ball for every free symbol (states and coefficients alike).
    """

    def __init__(self, expr, boxes):
        self.rows = []          # (dict var -> arb coefficient, arb rhs): sum <= rhs
        self.eqs = []           # (dict var -> arb coefficient, arb rhs): sum == rhs
        self.lo, self.hi = [], []
        self.index = {}
        self.symbols = {}
        for s, ball in boxes.items():
            self.symbols[s] = self._new(ball)
        self.root, self.root_ball = self._node(sp.sympify(expr), boxes)

    # --- building ------------------------------------------------------------------
    def _new(self, ball):
        self.lo.append(ball.lower())
        self.hi.append(ball.upper())
        return len(self.lo) - 1

    def _node(self, e, boxes):
        if e in self.index:
            return self.index[e]
        if e.is_Symbol:
            out = (self.symbols[e], boxes[e])
        elif e.is_Number or e is sp.pi:
            out = (None, _const(e))
        elif e.is_Add:
            out = self._linear([(arb(1), self._node(a, boxes)) for a in e.args])
        elif e.is_Mul:
            const, factors = arb(1), []
            for a in e.args:
                if a.is_Number or a is sp.pi:
                    const = const * _const(a)
                else:
                    factors.append(self._node(a, boxes))
            acc = factors[0]
            for f in factors[1:]:
                acc = self._product(acc, f)
            out = self._linear([(const, acc)]) if const != 1 else acc
        elif e.is_Pow and e.exp.is_Integer and int(e.exp) > 0:
            out = self._unary(e, self._node(e.base, boxes), "pow", int(e.exp))
        elif e.is_Pow and e.exp.is_Integer and int(e.exp) < 0:
            inner = self._unary(e, self._node(e.base, boxes), "pow", -int(e.exp))
            out = self._unary(e, inner, "inv", None)
        elif e.is_Pow and e.exp == sp.Rational(1, 2):
            out = self._unary(e, self._node(e.base, boxes), "sqrt", None)
        elif e.func in _UNARY and len(e.args) == 1:
            out = self._unary(e, self._node(e.args[0], boxes), _UNARY[e.func], None)
        else:
            raise ValueError(f"relaxation: no rule for {e.func.__name__} ({e})")
        self.index[e] = out
        return out

    def _linear(self, terms):
        """``w = sum k_i u_i`` (constants folded)."""
        ball, coeffs, rhs = arb(0), {}, arb(0)
        for k, (var, b) in terms:
            ball = ball + k * b
            if var is None:
                rhs = rhs - k * b
            else:
                coeffs[var] = coeffs.get(var, arb(0)) + k
        w = self._new(ball)
        coeffs[w] = coeffs.get(w, arb(0)) - 1
        self.eqs.append((coeffs, rhs))        # sum k_i u_i - w = -const
        return w, ball

    def _product(self, a, b):
        (u, bu), (v, bv) = a, b
        if u is None or v is None:
            var, ball = (v, bv) if u is None else (u, bu)
            k = bu if u is None else bv
            return self._linear([(k, (var, ball))])
        ball = _mul(bu, bv)
        w = self._new(ball)
        ul, uh, vl, vh = (arb(x) for x in (bu.lower(), bu.upper(), bv.lower(), bv.upper()))
        # McCormick: w >= ul v + vl u - ul vl, w >= uh v + vh u - uh vh,
        #            w <= uh v + vl u - uh vl, w <= ul v + vh u - ul vh
        for (cu, cv, c0), sign in (((vl, ul, ul * vl), -1), ((vh, uh, uh * vh), -1),
                                   ((vl, uh, uh * vl), 1), ((vh, ul, ul * vh), 1)):
            row = {u: cu}
            row[v] = row.get(v, arb(0)) + cv    # x * x (u is v): the two terms add up
            if sign < 0:        # cu u + cv v - w <= c0
                self.rows.append(({**row, w: arb(-1)}, c0))
            else:               # w - cu u - cv v <= -c0
                self.rows.append(({**{k: -c for k, c in row.items()}, w: arb(1)}, -c0))
        return w, ball

    def _unary(self, e, arg, kind, n):
        var, b = arg
        fn, d1, d2 = _derivatives(kind, n)
        ball = fn(b)
        if var is None:
            return None, ball
        if not ball.is_finite():
            raise ValueError(f"relaxation: {e} is not finite over the box")
        w = self._new(ball)
        lo, hi = b.lower(), b.upper()
        if hi > lo:
            curv = d2(b)
            convex = curv.lower() >= 0
            concave = curv.upper() <= 0
            if convex or concave:
                s = 1 if convex else -1
                flo, fhi = fn(arb(lo)), fn(arb(hi))
                slope = (fhi - flo) / (arb(hi) - arb(lo))
                # secant on the far side: s (w - flo - slope (x - lo)) <= 0
                self.rows.append(({w: arb(s), var: -s * slope}, s * (flo - slope * arb(lo))))
                # tangents on the near side: s (f(p) + f'(p)(x - p) - w) <= 0
                for p in (lo, hi, (lo + hi) / 2):
                    p = arb(p)
                    fp, dp = fn(p), d1(p)
                    self.rows.append(({w: arb(-s), var: s * dp}, -s * (fp - dp * p)))
        return w, ball

    # --- solving -------------------------------------------------------------------
    def maximize(self, sense=1):
        """``max sense * w_root``: ``(verified upper bound, LP value, maximiser)``.

        The verified bound is a float ``>=`` every value of ``sense * expr`` over the
        box (Neumaier--Shcherbina with the LP dual); the maximiser is the LP's point
        (all variables, in their order).
        """
        bound, value, x, _ = self.solve(sense)
        return bound, value, x

    def solve(self, sense=1):
        """:meth:`maximize` and the duals of its bound.

        Returns
        -------
        tuple
            ``(bound, lp_value, maximiser, duals)``; ``duals`` is ``{"y", "z",
            "bound"}``: ``y`` (one per inequality row, ``>= 0``) and ``z`` (one per
            equality, the sign that gave the smaller bound) as lists of floats, and the
            bound they give; ``y`` and ``z`` are ``None`` when there is no LP (a
            constant expression: the bound is its ball's) or the LP failed (the bound
            is ``inf``).
        """
        root, ball = self.root, self.root_ball
        if root is None:
            bound = self._constant_bound(sense)
            top = float((ball if sense > 0 else -ball).upper())
            return bound, top, None, {"y": None, "z": None, "bound": bound}
        nv = len(self.lo)
        lo = np.array([float(x) for x in self.lo])
        hi = np.array([float(x) for x in self.hi])
        A = _dense(self.rows, nv)
        E = _dense(self.eqs, nv)
        b = np.array([float(r.mid()) for _, r in self.rows]).reshape(-1)
        e = np.array([float(r.mid()) for _, r in self.eqs]).reshape(-1)
        # scaled for the solver: x = mid + rad xi with xi in [-1, 1], rows divided by
        # their largest entry (the duals are mapped back for the verified bound)
        mid, rad = 0.5 * (lo + hi), np.maximum(0.5 * (hi - lo), 1e-300)
        fixed = hi <= lo
        rad[fixed] = 0.0
        As, bs = A * rad, b - A @ mid
        Es, es = E * rad, e - E @ mid
        ra = np.maximum(np.abs(As).max(axis=1), 1e-300) if len(b) else np.ones(0)
        re = np.maximum(np.abs(Es).max(axis=1), 1e-300) if len(e) else np.ones(0)
        xi = cp.Variable(nv)
        cons = [xi >= -1.0, xi <= 1.0]
        if len(b):
            cons.append((As / ra[:, None]) @ xi <= bs / ra)
        if len(e):
            cons.append((Es / re[:, None]) @ xi == es / re)
        obj = sense * (mid[root] + rad[root] * xi[root])
        prob = cp.Problem(cp.Maximize(obj), cons)
        failed = math.inf, math.inf, None, failed_duals()
        try:
            with warnings.catch_warnings():
                # "solution may be inaccurate": the bound below is verified anyway
                warnings.simplefilter("ignore")
                prob.solve(solver=LP_SOLVER)
        except cp.error.SolverError:
            return failed
        if prob.status not in ("optimal", "optimal_inaccurate"):
            return failed
        y = np.maximum(np.asarray(cons[2].dual_value, dtype=float), 0.0) / ra \
            if len(b) else np.zeros(0)
        z = np.asarray(cons[-1].dual_value, dtype=float) / re if len(e) else np.zeros(0)
        if not (np.all(np.isfinite(y)) and np.all(np.isfinite(z))):
            return failed
        # any multiplier of an equality is valid; the sign convention only changes
        # tightness: the better sign is kept (and stored)
        plus, minus = self._verified(sense, y, z), self._verified(sense, y, -z)
        if minus < plus:
            z, plus = -z, minus
        x = mid + rad * np.asarray(xi.value, dtype=float)
        duals = {"y": [float(v) for v in y], "z": [float(v) for v in z], "bound": plus}
        return plus, float(prob.value), x, duals

    def bound_from_duals(self, sense, duals):
        """The Neumaier--Shcherbina bound of ``max sense * w_root`` from given duals.

        No LP is solved: the bound is evaluated in balls from ``duals["y"]`` and
        ``duals["z"]`` (as :meth:`solve` returns and a certificate stores), so it is
        the same float as the solver run's for the same duals, and it holds for any
        ``y >= 0`` and any ``z``.

        Parameters
        ----------
        sense : {1, -1}
        duals : mapping
            ``{"y", "z", ...}``: lists of finite numbers, one per inequality row
            (``>= 0``) and per equality, or both ``None`` (no LP: the constant's bound,
            or ``inf``).

        Returns
        -------
        dict
            ``{"y", "z", "bound"}``: the duals as used and the bound they give.

        Raises
        ------
        DualsError
            Duals of the wrong form, length or sign (``field`` names the entry).
        """
        if not isinstance(duals, dict):
            raise DualsError("", f"must be an object {{y, z, bound}}, got {duals!r:.60}")
        y, z = duals.get("y"), duals.get("z")
        if y is None and z is None:
            bound = self._constant_bound(sense) if self.root is None else math.inf
            return {"y": None, "z": None, "bound": bound}
        if self.root is None:
            raise DualsError("y", "the expression is constant over the box: no LP, so no "
                             "duals (y and z null)")
        y = _numbers(y, len(self.rows), "y", "inequality rows")
        z = _numbers(z, len(self.eqs), "z", "equalities")
        negative = [i for i, v in enumerate(y) if v < 0.0]
        if negative:
            raise DualsError(f"y[{negative[0]}]", f"= {y[negative[0]]!r} is negative: the "
                             "bound holds for multipliers y >= 0 of the inequalities")
        return {"y": y, "z": z, "bound": self._verified(sense, y, z)}

    def _constant_bound(self, sense):
        top = (self.root_ball if sense > 0 else -self.root_ball).upper()
        return upper_float(arb(top))

    def _verified(self, sense, y, z):
        """``y^T b + z^T e + sum_i sup((c - A^T y - E^T z)_i [l_i, u_i])`` in balls."""
        nv = len(self.lo)
        r = [arb(0)] * nv
        r[self.root] = arb(sense)
        total = arb(0)
        # the inequalities with y >= 0, the equalities with any sign
        for (coeffs, rhs), m in itertools.chain(zip(self.rows, y), zip(self.eqs, z)):
            if m == 0.0:
                continue
            mb = arb(float(m))
            total += mb * rhs
            for var, k in coeffs.items():
                r[var] = r[var] - mb * k
        for ri, lo, hi in zip(r, self.lo, self.hi):
            box = arb(lo).union(arb(hi)) if hi > lo else arb(lo)
            total += _mul(ri, box)
        return upper_float(total)


def build_relaxation(expr: sp.Expr, var_names: Sequence[str], coef_names: Sequence[str],
                     lo: Sequence[float], hi: Sequence[float],
                     coef_balls: Sequence[arb]) -> tuple[Relaxation, list[int]]:
    """The relaxation of ``expr`` over a box, and the LP indices of ``var_names``.

    Parameters as :func:`relaxation_bound`.  Deterministic: the same expression and
    box give the same rows in the same order (the re-check relies on it).

    Raises
    ------
    ValueError
        An operation with no rule, or a node not finite over the box.
    """
    free = {s.name: s for s in expr.free_symbols}
    boxes = {}
    names = list(var_names)
    for n, a, b in zip(names, lo, hi):
        boxes[free[n]] = interval(a, b)
    for n, ball in zip(coef_names, coef_balls):
        if free[n] not in boxes:
            boxes[free[n]] = ball
    relax = Relaxation(expr, boxes)
    return relax, [relax.symbols[free[n]] for n in names]


def relaxation_bound(expr: sp.Expr, var_names: Sequence[str], coef_names: Sequence[str],
                     lo: Sequence[float], hi: Sequence[float], coef_balls: Sequence[arb],
                     sense: int) -> tuple[float, float, np.ndarray | None]:
    """Verified ``max sense * expr`` over a box, and the maximiser's state part.

    Parameters
    ----------
    expr : sympy.Expr
    var_names, coef_names : sequence of str
    lo, hi : sequence of float
        The state box (and the coefficients', when they are split).
    coef_balls : sequence of arb
        Balls of the coefficients not in ``lo``/``hi``.
    sense : {1, -1}

    Returns
    -------
    tuple
        ``(bound, lp_value, point)``: ``point`` holds the states (``None`` if the LP
        failed).
    """
    relax, index = build_relaxation(expr, var_names, coef_names, lo, hi, coef_balls)
    bound, value, x = relax.maximize(sense)
    point = None if x is None else np.array([x[i] for i in index], dtype=float)
    return bound, value, point


class DualsError(ValueError):
    """Stored duals that cannot be used: ``field`` names the entry (``"y[3]"``)."""

    def __init__(self, field: str, message: str) -> None:
        super().__init__(f"{field} {message}".strip())
        self.field = field


def failed_duals() -> dict:
    """The duals entry of a bound without an LP solution: ``inf``, no multipliers."""
    return {"y": None, "z": None, "bound": math.inf}


def _numbers(values, n, name, what):
    if not isinstance(values, list) or len(values) != n:
        got = len(values) if isinstance(values, list) else type(values).__name__
        raise DualsError(name, f"must be a list of {n} numbers (one per {what}), got {got}")
    out = []
    for i, v in enumerate(values):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise DualsError(f"{name}[{i}]", f"= {v!r:.40} is not a finite number")
        out.append(float(v))
    return out


def _const(e):
    if e is sp.pi:
        return arb.pi()
    if e.is_Integer:
        return arb(int(e))
    if e.is_Rational:
        return arb(int(e.p)) / int(e.q)
    return arb(float(e))


def _mul(a, b):
    """Product of two balls from their endpoints (tighter than midpoint-radius for wide ones)."""
    if a.rad() == 0 or b.rad() == 0:
        return a * b
    al, ah, bl, bh = (arb(x) for x in (a.lower(), a.upper(), b.lower(), b.upper()))
    prods = [al * bl, al * bh, ah * bl, ah * bh]
    out = prods[0]
    for p in prods[1:]:
        out = out.union(p)
    return out


def _dense(rows, nv):
    A = np.zeros((len(rows), nv))
    for i, (coeffs, _) in enumerate(rows):
        for var, k in coeffs.items():
            A[i, var] += float(k.mid())
    return A


_UNARY = {sp.exp: "exp", sp.sin: "sin", sp.cos: "cos", sp.tan: "tan", sp.atan: "atan",
          sp.log: "log"}


def _derivatives(kind, n):
    """``(f, f', f'')`` on balls for a unary rule."""
    if kind == "pow":
        return (lambda x: ipow(x, n),
                lambda x: n * ipow(x, n - 1) if n > 1 else arb(1),
                lambda x: n * (n - 1) * ipow(x, n - 2) if n > 2 else arb(n * (n - 1)))
    if kind == "inv":
        return (lambda x: 1 / x, lambda x: -1 / (x * x), lambda x: 2 / (x * x * x))
    if kind == "sqrt":
        return (lambda x: x.sqrt(), lambda x: 1 / (2 * x.sqrt()),
                lambda x: -1 / (4 * x * x.sqrt()))
    if kind == "exp":
        return (lambda x: x.exp(), lambda x: x.exp(), lambda x: x.exp())
    if kind == "log":
        return (lambda x: x.log(), lambda x: 1 / x, lambda x: -1 / (x * x))
    if kind == "sin":
        return (lambda x: x.sin(), lambda x: x.cos(), lambda x: -x.sin())
    if kind == "cos":
        return (lambda x: x.cos(), lambda x: -x.sin(), lambda x: -x.cos())
    if kind == "tan":
        return (lambda x: x.tan(), lambda x: 1 + x.tan() ** 2,
                lambda x: 2 * x.tan() * (1 + x.tan() ** 2))
    if kind == "atan":
        return (lambda x: x.atan(), lambda x: 1 / (1 + x * x),
                lambda x: -2 * x / ((1 + x * x) * (1 + x * x)))
    raise ValueError(kind)
