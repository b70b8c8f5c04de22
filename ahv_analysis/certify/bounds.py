"""Brackets ``[found, certified]`` for ``|f|max`` and ``|g|min`` over an envelope.

Every ``f_x`` and ``g_x`` of :mod:`ahv_analysis.symbolic.expressions` is affine in the
uncertain coefficients at fixed states, ``f = a(x)^T c + b(x)``.  Two sides:

*found*
    A value the expression really takes, so a lower bound of ``|f|max`` and an upper
    bound of ``|g|min``.  Over the coefficient box at fixed states the worst case is a
    linear program, ``max_c |a^T c + b| = |a^T c_mid + b| + |a|^T r``, whose optimum is a
    vertex of the box in closed form
    (:func:`~ahv_analysis.certify.worst_case.coefficient_vertex`); the state search
    samples the vertices and seeded random points of the state box, polishes the best
    ones by bounded local optimisation (L-BFGS-B), and records the vertex at the
    witness (its coefficients and ``lp_value``), so that a re-check recomputes both
    exactly.  :func:`~ahv_analysis.certify.worst_case.coefficient_worst_case_lp` solves
    the same LP with cvxpy
    (Clarabel, named; HiGHS would print a banner on stdout, which corrupts ``--json``
    output): the tests' independent cross-check of the vertex.

*certified*
    A sound bound.  Interval branch-and-bound over the state box: each box is evaluated with
    python-flint ``arb`` ball arithmetic (outward rounding) with the coefficients as
    balls, which encloses the expression over box and coefficient box together;
    boxes that cannot beat the found value are discarded; the box with the worst
    enclosure is bisected along the variable whose split lowers the children's worst
    enclosure most.  Refinement stops when ``certified - found <= tolerance * |found|``.
    With ``split_coefficients`` the coefficients are variables of the box too (their
    float box contains their rigorous ball), so the bisection may split them: a
    product of coefficients, or a coefficient times a state function that changes
    sign, is then enclosed over smaller pieces, and ``|g|min`` over a wide
    coefficient box is not lost to the dependency problem of interval arithmetic.

The split tree is kept (pre-order list of split variables, ``-1`` for a leaf), so a
saved certificate can be re-checked by replaying it (:func:`replay_tree`).  With the
relaxation bounding, the LP duals of every node of the tree are kept too (``duals``):
the replay evaluates each node's Neumaier--Shcherbina bound from them in balls, with
no LP solver, and gets the search's bound bit for bit (``docs/guide-certify.md``).
"""

import dataclasses
import heapq
import itertools
import math
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np
import scipy.optimize
import sympy as sp
from flint import arb
from numpy.typing import ArrayLike, NDArray

from ahv_analysis.certify.interval import (compile_arb, compile_numpy, interval,
                                           lower_float, upper_float)
from ahv_analysis.certify.worst_case import coefficient_vertex
from ahv_analysis.progress import progress_bar

__all__ = ["BOUNDING", "Objective", "Bracket", "bracket", "search", "branch_and_bound",
           "replay_tree"]

BOUNDING = ("interval", "relaxation", "both")


@dataclasses.dataclass(frozen=True)
class Bracket:
    """``[found, certified]`` for one quantity.

    Attributes
    ----------
    quantity : str
        ``"f_max"`` (``max |f|``) or ``"g_min"`` (``min |g|``).
    found : float
        A value the expression takes inside the envelope.
    certified : float
        Sound bound: ``>= max |f|`` or ``<= min |g|``.
    gap : float
        ``|certified - found| / |found|`` (``inf`` when ``found`` is 0).
    witness : dict
        The variables and coefficients at which ``found`` is attained.
    boxes : int
        Boxes evaluated with ball arithmetic.
    leaves : int
        Boxes of the final partition.
    converged : bool
        Whether the gap reached the tolerance within the box budget.
    tolerance : float
    tree : list of int
        Split tree (pre-order; index of the split variable, ``-1`` for a leaf).
    variables : tuple of str
        Variable order of ``tree`` and of the box: the states, then the coefficients
        when they were split.
    history : list of (int, float, float)
        ``(boxes, found, certified)`` as refinement went on.
    lp_status : str
        Status of the coefficient worst case at the witness (``"optimal"``, its closed
        form; ``"none"`` without coefficients).
    lp_value : float or None
        Its optimum, the expression at the witness's coefficient vertex (equals
        ``found`` up to float rounding).
    bounding : str
        The bounding function of the branch-and-bound (:class:`Objective`).
    duals : list or None
        ``None`` for the ``interval`` bounding.  Otherwise one entry per node of
        ``tree`` (same pre-order): ``{"max": {"y", "z", "bound"}, "min": {...}}``, the
        LP duals of the relaxation of ``max f`` and of ``max -f`` over the node's box
        (``y`` per inequality row, ``z`` per equality, lists of floats; ``None`` when
        there was no LP solution) and the verified bound they give (``>= f``, resp.
        ``>= -f``, over the box; ``inf`` without an LP solution).
    """

    quantity: str
    found: float
    certified: float
    gap: float
    witness: dict
    boxes: int
    leaves: int
    converged: bool
    tolerance: float
    tree: list
    variables: tuple
    history: list
    lp_status: str
    lp_value: float | None
    bounding: str = "interval"
    duals: list | None = None

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


class Objective:
    """``max |expr|`` or ``min |expr|`` over a state box and a coefficient box.

    Parameters
    ----------
    expr : sympy.Expr
        Affine in the coefficient symbols.
    sense : {"max_abs", "min_abs"}
    box : mapping of str to (float, float)
        Every non-coefficient variable of ``expr`` [native units].
    coefficients : mapping of str to (float, float, float)
        ``(nominal, lower, upper)`` of each coefficient symbol in ``expr``; the
        ball of each is computed in ``arb`` from ``nominal`` and the fraction.
    fractions : mapping of str to float
        Relative half-width per coefficient (to build the rigorous ball).
    split_coefficients : bool, optional
        Whether the coefficients are variables of the branch-and-bound box (bisected
        like the states) rather than balls held whole in every enclosure.
    bounding : {"interval", "relaxation", "both"}, optional
        The bounding function of the branch-and-bound: ``arb`` interval evaluation,
        the verified linear relaxation of :mod:`ahv_analysis.certify.relaxation`
        (McCormick, secants and tangents, cvxpy, Neumaier--Shcherbina bound), or the
        smaller of the two.  The relaxation's maximisers are kept in
        ``candidates`` for the found side.
    """

    def __init__(self, expr: sp.Expr, sense: str, box: Mapping[str, Sequence[float]],
                 coefficients: Mapping[str, Sequence[float]], fractions: Mapping[str, float], *,
                 split_coefficients: bool = False, bounding: str = "interval") -> None:
        if sense not in ("max_abs", "min_abs"):
            raise ValueError(f"sense = {sense!r} must be 'max_abs' or 'min_abs'")
        if bounding not in BOUNDING:
            raise ValueError(f"bounding = {bounding!r} must be one of {', '.join(BOUNDING)}")
        self.bounding = bounding
        self.expr = expr
        self.candidates = []
        # the relaxation's duals of the last box evaluated (None for interval bounding)
        self.last_duals: dict | None = None
        free = {s.name: s for s in expr.free_symbols}
        self.sense = sense
        self.coef_names = tuple(sorted(n for n in free if n in coefficients))
        self.state_names = tuple(sorted(n for n in free if n not in coefficients))
        self.split_coefficients = bool(split_coefficients) and bool(self.coef_names)
        self.var_names = self.state_names + (self.coef_names if self.split_coefficients
                                             else ())
        missing = [n for n in self.state_names if n not in box]
        if missing:
            raise ValueError(f"no box for variable(s) {', '.join(missing)} of the expression")
        cs = [free[n] for n in self.coef_names]
        vs = [free[n] for n in self.state_names]
        a = [sp.diff(expr, c) for c in cs]
        for name, ai in zip(self.coef_names, a):
            if set(cs) & ai.free_symbols:
                raise ValueError(f"expression is not affine in coefficient {name}")
        b = expr.subs({c: 0 for c in cs})
        self._affine = compile_numpy([b] + a, vs)
        self.c_lo = np.array([coefficients[n][1] for n in self.coef_names], dtype=float)
        self.c_hi = np.array([coefficients[n][2] for n in self.coef_names], dtype=float)
        self.c_mid = 0.5 * (self.c_lo + self.c_hi)
        self.c_rad = 0.5 * (self.c_hi - self.c_lo)
        self._arb = compile_arb([expr], vs + cs)
        self._coef_balls = []
        for n in self.coef_names:
            nom, frac = arb(float(coefficients[n][0])), arb(float(fractions[n]))
            self._coef_balls.append((nom * (1 - frac)).union(nom * (1 + frac)))
        lo = [box[n][0] for n in self.state_names]
        hi = [box[n][1] for n in self.state_names]
        if self.split_coefficients:
            # float boxes that contain the rigorous coefficient balls (outward rounded)
            lo += [lower_float(c) for c in self._coef_balls]
            hi += [upper_float(c) for c in self._coef_balls]
        self.lo = np.array(lo, dtype=float)
        self.hi = np.array(hi, dtype=float)

    @property
    def dim(self):
        """Variables of the branch-and-bound box (states, and coefficients when split)."""
        return len(self.var_names)

    @property
    def n_states(self):
        """State variables (the found side's search space)."""
        return len(self.state_names)

    # --- found side --------------------------------------------------------------
    def values(self, points: ArrayLike) -> NDArray[np.float64]:
        """Worst case over the coefficient box at each row of ``points`` (N x dim).

        Returns ``|f|max`` per point (``max_abs``) or ``|g|min`` (``min_abs``).
        """
        points = np.atleast_2d(np.asarray(points, dtype=float))
        cols = [points[:, i] for i in range(self.n_states)]
        out = self._affine(*cols) if cols else [np.atleast_1d(v) for v in self._affine()]
        b = np.asarray(out[0], dtype=float).reshape(-1)
        # sums term by term in the coefficients' order, element-wise: a matrix product
        # (BLAS) rounds one row differently from a batch of rows, and the re-check
        # evaluates the witness alone what the search evaluated among thousands
        nominal, spread = b.copy(), np.zeros_like(b)
        for j, v in enumerate(out[1:]):
            col = np.asarray(v, dtype=float).reshape(-1)
            nominal = nominal + col * self.c_mid[j]
            spread = spread + np.abs(col) * self.c_rad[j]
        if self.sense == "max_abs":
            return np.abs(nominal) + spread
        return np.maximum(np.abs(nominal) - spread, 0.0)

    def score(self, points):
        """Objective to maximise: ``|f|max`` or ``-|g|min``."""
        v = self.values(points)
        return v if self.sense == "max_abs" else -v

    def affine_parts(self,
                     point: Sequence[float] | np.ndarray) -> tuple[NDArray[np.float64], float]:
        """``(a, b)`` of ``f = a^T c + b`` at one point."""
        cols = [np.atleast_1d(float(v)) for v in point[:self.n_states]]
        out = self._affine(*cols)
        b = float(np.asarray(out[0]).reshape(-1)[0])
        a = np.array([float(np.asarray(v).reshape(-1)[0]) for v in out[1:]])
        return a, b

    # --- certified side ----------------------------------------------------------
    def enclosure_score(self, lo: np.ndarray, hi: np.ndarray,
                        duals: Mapping[str, Any] | None = None) -> float:
        """Sound upper bound of the score over the box ``[lo, hi]``.

        The coefficients range over their whole box, or over the box's coefficient
        components when they are split.  The relaxation's duals are left in
        ``last_duals`` (:attr:`Bracket.duals`'s entry for this box).

        Parameters
        ----------
        lo, hi : numpy.ndarray
        duals : mapping, optional
            Stored duals of this box (``{"max", "min"}``, as ``last_duals``): the
            relaxation's bound is then evaluated from them in balls, no LP is solved
            (the re-check).  A :class:`~ahv_analysis.certify.relaxation.DualsError`
            names an unusable entry.
        """
        score = math.inf
        self.last_duals = None
        if self.bounding in ("interval", "both"):
            score = self._interval_score(lo, hi)
        if self.bounding in ("relaxation", "both"):
            score = min(score, self._relaxation_score(lo, hi, duals))
        return score

    def _interval_score(self, lo, hi):
        balls = [interval(a, b) for a, b in zip(lo, hi)]
        if not self.split_coefficients:
            balls += self._coef_balls
        (value,) = self._arb(*balls)
        if not value.is_finite():
            return math.inf
        if self.sense == "max_abs":
            return upper_float(value.abs_upper())
        return -lower_float(value.abs_lower())

    def _relaxation_score(self, lo, hi, duals=None):
        from ahv_analysis.certify.relaxation import (DualsError, build_relaxation,
                                                     failed_duals)

        coef_balls = [] if self.split_coefficients else self._coef_balls
        coef_names = () if self.split_coefficients else self.coef_names
        if duals is not None and not isinstance(duals, Mapping):
            raise DualsError("", f"must be an object {{max, min}}, got {duals!r:.60}")
        try:
            relax, index = build_relaxation(self.expr, self.var_names, coef_names, lo, hi,
                                            coef_balls)
        except ValueError:
            self.last_duals = {"max": failed_duals(), "min": failed_duals()}
            return math.inf
        entries = {}
        for key, sense in (("max", 1), ("min", -1)):
            if duals is None:
                _, _, x, entries[key] = relax.solve(sense)
                if x is not None:
                    point = np.array([x[i] for i in index], dtype=float)
                    self.candidates.append(np.clip(point, lo, hi))
                continue
            try:
                entries[key] = relax.bound_from_duals(sense, duals.get(key))
            except DualsError as exc:
                raise DualsError(f"{key}.{exc.field}".rstrip("."),
                                 str(exc)[len(exc.field):].strip()) from None
        self.last_duals = entries
        up, down = entries["max"]["bound"], entries["min"]["bound"]
        if self.sense == "max_abs":
            return max(up, down)
        # min |g| >= max(0, min g, min -g) = max(0, -max(-g), -max(g))
        return -max(0.0, -up, -down)


def search(objective, *, seed=0, n_random=4000, n_polish=6):
    """Found side: vertices, seeded random points and local polishing.

    Returns
    -------
    tuple
        ``(score, point)`` of the best point found (score as :meth:`Objective.score`).
    """
    rng = np.random.default_rng(seed)
    d = objective.n_states
    lo, hi = objective.lo[:d], objective.hi[:d]
    pad = np.asarray(objective.c_mid if objective.split_coefficients else [], dtype=float)
    best_score, best_point = _search_states(objective, rng, lo, hi, d, n_random, n_polish)
    return best_score, np.concatenate([best_point, pad])


def _search_states(objective, rng, lo, hi, d, n_random, n_polish):
    if d == 0:
        return float(objective.score(np.zeros((1, 0)))[0]), np.zeros(0)
    pts = [lo + (hi - lo) * rng.random((n_random, d)), 0.5 * (lo + hi)[None, :]]
    if d <= 12:
        corners = np.array(list(itertools.product((0.0, 1.0), repeat=d)))
        pts.append(lo + (hi - lo) * corners)
    # lo + (hi - lo) * 1 can land one unit in the last place beyond hi
    pts = np.clip(np.vstack(pts), lo, hi)
    scores = objective.score(pts)
    order = np.argsort(scores)[::-1][:n_polish]
    best_score, best_point = float(scores[order[0]]), pts[order[0]]
    bounds = list(zip(lo, hi))
    for idx in order:
        res = scipy.optimize.minimize(lambda x: -float(objective.score(x[None, :])[0]),
                                      pts[idx], method="L-BFGS-B", bounds=bounds)
        x = np.clip(res.x, lo, hi)
        val = float(objective.score(x[None, :])[0])
        if val > best_score:
            best_score, best_point = val, x
    return best_score, best_point


def branch_and_bound(objective, found_score, found_point, *, tolerance=0.01,
                     max_boxes=20000, progress=False, label=""):
    """Certified side by interval branch-and-bound (see the module docstring).

    Returns
    -------
    dict
        ``certified_score``, ``found_score``, ``found_point``, ``boxes``, ``leaves``,
        ``converged``, ``tree`` (pre-order), ``history``.
    """
    lo0, hi0 = objective.lo.copy(), objective.hi.copy()
    d = objective.dim
    width0 = np.where(hi0 > lo0, hi0 - lo0, 1.0)
    counter = itertools.count()
    boxes = 1
    root_score = objective.enclosure_score(lo0, hi0)
    # the relaxation's duals of every node of the tree (the chosen children's)
    record = objective.bounding != "interval"
    node_duals = {0: objective.last_duals} if record else {}
    splits = {}
    heap = [(-root_score, next(counter), 0, lo0, hi0)]
    history = [(boxes, found_score, root_score)]
    bar = progress_bar(total=None, desc=f"refining {label}", leave=False, enabled=progress,
                       unit="box")

    def done(top):
        return top - found_score <= tolerance * abs(found_score)

    converged = d == 0 or done(root_score)
    while heap and not converged and boxes < max_boxes:
        neg, _, node, lo, hi = heapq.heappop(heap)
        top = -neg
        if done(top):
            heapq.heappush(heap, (neg, next(counter), node, lo, hi))
            converged = True
            break
        best = None
        for k in range(d):
            if hi[k] <= lo[k]:
                continue
            mid = 0.5 * (lo[k] + hi[k])
            if not lo[k] < mid < hi[k]:
                continue
            hi_a, lo_b = hi.copy(), lo.copy()
            hi_a[k], lo_b[k] = mid, mid
            s_a = objective.enclosure_score(lo, hi_a)
            d_a = objective.last_duals if record else None
            s_b = objective.enclosure_score(lo_b, hi)
            d_b = objective.last_duals if record else None
            boxes += 2
            # ties (an enclosure no split improves, e.g. one stuck at |g| >= 0) go to
            # the variable that is widest relative to its initial range
            key = (max(s_a, s_b), -(hi[k] - lo[k]) / width0[k])
            if best is None or key < best[0]:
                best = (key, k, (lo, hi_a, s_a, d_a), (lo_b, hi, s_b, d_b))
        if best is None:
            # a box too small to split: its enclosure is final
            heapq.heappush(heap, (neg, next(counter), node, lo, hi))
            break
        _, k, child_a, child_b = best
        splits[node] = k
        for j, (clo, chi, cs, dual) in ((2 * node + 1, child_a), (2 * node + 2, child_b)):
            if record:
                node_duals[j] = dual
            # a child lies inside its parent, so the parent's bound holds for it too;
            # ball arithmetic is not inclusion-monotone, and this keeps refinement so
            cs = min(cs, top)
            mid_point = 0.5 * (clo + chi)
            value = float(objective.score(mid_point[None, :])[0])
            if value > found_score:
                found_score, found_point = value, mid_point
            if cs > found_score:
                heapq.heappush(heap, (-cs, next(counter), j, clo, chi))
        while objective.candidates:
            cand = objective.candidates.pop()
            value = float(objective.score(cand[None, :])[0])
            if value > found_score:
                found_score, found_point = value, cand
        top_now = -heap[0][0] if heap else found_score
        history.append((boxes, found_score, max(top_now, found_score)))
        bar.update(2 * d)
        bar.set_postfix_str(f"gap {_gap(found_score, top_now):.2%}")
        if not heap:
            converged = True
    bar.close()
    certified = max(-heap[0][0], found_score) if heap else found_score
    if heap and done(certified):
        converged = True
    history.append((boxes, found_score, certified))
    return {"certified_score": certified, "found_score": found_score,
            "found_point": found_point, "boxes": boxes, "leaves": _count_leaves(splits),
            "converged": bool(converged), "tree": _preorder(splits), "history": history,
            "duals": [node_duals[n] for n in _preorder_nodes(splits)] if record else None}


def replay_tree(objective: Objective, tree: Iterable[int],
                duals: Sequence[Any] | None = None,
                rederived: list[Any] | None = None) -> tuple[float, int]:
    """Re-evaluate a saved split tree; returns ``(worst leaf score, number of leaves)``.

    The boxes are rebuilt by the same float bisections, so the leaves cover the
    state box exactly.  Each node's bound is its own ball enclosure or its parent's,
    whichever is lower (a child lies inside its parent), as in
    :func:`branch_and_bound`; the worst leaf bound is a sound bound of the score.

    Parameters
    ----------
    objective : Objective
    tree : iterable of int
    duals : sequence, optional
        The bracket's stored duals (:attr:`Bracket.duals`, one entry per node): each
        node's relaxation bound is evaluated from them, no LP is solved.
    rederived : list, optional
        Receives each node's duals entry as evaluated (the stored multipliers and the
        bound they give), to compare with the stored one.

    Raises
    ------
    ValueError
        A tree that does not match the box; a
        :class:`~ahv_analysis.certify.relaxation.DualsError` (its ``field`` such as
        ``duals[3].max.y[7]``) for unusable stored duals.
    """
    from ahv_analysis.certify.relaxation import DualsError

    if duals is not None and not isinstance(duals, list):
        raise DualsError("duals", f"must be a list (one entry per node of the tree), got "
                         f"{type(duals).__name__}")
    it = iter(tree)
    worst = -math.inf
    stack = [(objective.lo.copy(), objective.hi.copy(), math.inf)]
    count = 0
    node = 0
    while stack:
        lo, hi, parent = stack.pop()
        try:
            k = next(it)
        except StopIteration:
            raise ValueError("split tree ends before every box is a leaf") from None
        if duals is None:
            own = objective.enclosure_score(lo, hi)
        elif node >= len(duals):
            raise DualsError("duals", f"has {len(duals)} entries; the tree has more nodes")
        else:
            try:
                own = objective.enclosure_score(lo, hi, duals[node])
            except DualsError as exc:
                field = f"duals[{node}].{exc.field}".rstrip(".")
                raise DualsError(field, str(exc)[len(exc.field):].strip()) from None
        if rederived is not None:
            rederived.append(objective.last_duals)
        node += 1
        score = min(own, parent)
        if k < 0:
            worst = max(worst, score)
            count += 1
            continue
        if k >= objective.dim:
            raise ValueError(f"split tree names variable {k}; the box has {objective.dim}")
        mid = 0.5 * (lo[k] + hi[k])
        hi_a, lo_b = hi.copy(), lo.copy()
        hi_a[k], lo_b[k] = mid, mid
        stack.append((lo_b, hi, score))
        stack.append((lo, hi_a, score))
    if next(it, None) is not None:
        raise ValueError("split tree has entries after its last leaf")
    if duals is not None and len(duals) != node:
        raise DualsError("duals", f"has {len(duals)} entries; the tree has {node} nodes")
    return worst, count


def bracket(objective: Objective, *, tolerance: float = 0.01, max_boxes: int = 20000,
            seed: int = 0, progress: bool = False, label: str = "") -> Bracket:
    """Search, then branch-and-bound, then the coefficient vertex at the witness.

    Returns a :class:`Bracket`; its ``lp_value`` is the expression at the witness's
    coefficient vertex (:func:`~ahv_analysis.certify.worst_case.coefficient_vertex`).
    """
    score, point = search(objective, seed=seed)
    bb = branch_and_bound(objective, score, point, tolerance=tolerance, max_boxes=max_boxes,
                          progress=progress, label=label)
    point = bb["found_point"]
    lp_value, coef, status = coefficient_vertex(objective, point)
    sign = 1.0 if objective.sense == "max_abs" else -1.0
    found, certified = sign * bb["found_score"], sign * bb["certified_score"]
    witness = {n: float(v) for n, v in zip(objective.state_names, point)}
    witness.update(coef)
    history = [(b, sign * f, sign * c) for b, f, c in bb["history"]]
    return Bracket(
        quantity="f_max" if objective.sense == "max_abs" else "g_min", found=found,
        certified=certified, gap=_gap(found, certified), witness=witness,
        boxes=bb["boxes"], leaves=bb["leaves"], converged=bb["converged"],
        tolerance=tolerance, tree=bb["tree"], variables=objective.var_names,
        history=history, lp_status=status, lp_value=lp_value,
        bounding=objective.bounding, duals=bb["duals"])


def _gap(found: float, certified: float) -> float:
    if found == 0.0:
        return 0.0 if certified == 0.0 else math.inf
    return abs(certified - found) / abs(found)


def _preorder(splits):
    out, stack = [], [0]
    while stack:
        node = stack.pop()
        k = splits.get(node, -1)
        out.append(k)
        if k >= 0:
            stack.append(2 * node + 2)
            stack.append(2 * node + 1)
    return out


def _preorder_nodes(splits):
    """The node numbers of the tree in the order of :func:`_preorder`."""
    out, stack = [], [0]
    while stack:
        node = stack.pop()
        out.append(node)
        if splits.get(node, -1) >= 0:
            stack.append(2 * node + 2)
            stack.append(2 * node + 1)
    return out


def _count_leaves(splits):
    return len(splits) + 1
