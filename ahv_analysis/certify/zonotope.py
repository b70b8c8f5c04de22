"""Zonotopes and the first-order validated step of a reach set (``docs/certificate-tube.md``).

The set of states is a zonotope ``{c + G e : e in [-1, 1]^m}``; :func:`reach_linear`
propagates one through a linear system exactly, :func:`reach` through a
:class:`ReachSystem` (rates and outputs compiled for ``arb`` balls) by the first-order
step that :mod:`ahv_analysis.certify.reach` describes (``method="euler"``).  The
vehicle's closed loop and its reach sets over the first second are in
:mod:`ahv_analysis.certify.reach`; the exact-flow steps in
:mod:`ahv_analysis.certify.reach_flow`.  Both build on what is here.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Mapping, Sequence

import numpy as np
import sympy as sp
from flint import arb, arb_mat

from ahv_analysis.certify.interval import compile_arb, interval, lower_float, upper_float

__all__ = ["Zonotope", "LinearReach", "reach_linear", "ReachSystem", "reach"]

_EPS = np.finfo(float).eps
_UP = 1.0 + 1e-10          # margin on float sums of non-negative bounds


def _gamma(k: int) -> float:
    """A bound on the relative rounding error of a float dot product of length ``k``."""
    return (k + 2) * _EPS


def _mid_rad_list(values) -> tuple[np.ndarray, np.ndarray]:
    """Float midpoints and radii of ``arb`` balls such that ``[m - r, m + r]`` holds each."""
    mid = np.array([float(v.mid()) for v in values])
    rad = np.array([float(v.rad()) for v in values])
    finite = np.array([v.is_finite() for v in values], dtype=bool)
    rad = rad * (1 + 4 * _EPS) + np.abs(mid) * 2 * _EPS + 1e-300
    rad[~finite] = np.inf
    mid[~finite] = 0.0
    return mid, rad


def _mat_mid_rad(m: arb_mat) -> tuple[np.ndarray, np.ndarray]:
    mid, rad = _mid_rad_list(m.entries())
    return mid.reshape(m.nrows(), m.ncols()), rad.reshape(m.nrows(), m.ncols())


def _product(am: np.ndarray, ar: np.ndarray | None, g: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(A) g`` for a ball matrix ``A = am +/- ar``: the float product and a row bound.

    Every ``A' g`` with ``A'`` in the ball lies in ``am @ g`` plus a box of the returned
    radius per row (the ball's radius and the rounding of the float product).
    """
    prod = am @ g
    absg = np.abs(g)
    err = _gamma(am.shape[1]) * (np.abs(am) @ absg)
    if ar is not None:
        err = err + ar @ absg
    if err.ndim == 2:
        err = err.sum(axis=1)
    return prod, err * _UP + 1e-300




# --- zonotopes ----------------------------------------------------------------------------
@dataclasses.dataclass
class Zonotope:
    """``{center + generators @ e : e in [-1, 1]^m}``.

    ``keep`` leading generators are never reduced (the coefficient generators).
    """

    center: np.ndarray
    generators: np.ndarray
    keep: int = 0

    @property
    def radius(self) -> np.ndarray:
        """Half-widths of the interval hull."""
        return np.abs(self.generators).sum(axis=1)

    def hull(self) -> tuple[np.ndarray, np.ndarray]:
        """The interval hull, rounded outward (``lo``, ``hi``)."""
        r = self.radius * (1 + 4 * _EPS * self.generators.shape[1]) + _tiny(self.center)
        return self.center - r, self.center + r

    def add_box(self, radius: np.ndarray) -> Zonotope:
        """Minkowski sum with the box ``[-radius, radius]`` (axis-aligned generators)."""
        radius = np.asarray(radius, dtype=float)
        idx = np.nonzero(radius > 0)[0]
        extra = np.zeros((len(self.center), len(idx)))
        extra[idx, np.arange(len(idx))] = radius[idx]
        return Zonotope(self.center.copy(), np.hstack([self.generators, extra]), self.keep)

    def reduce(self, max_generators: int) -> Zonotope:
        """Girard's reduction: box the smallest free generators beyond ``max_generators``."""
        g = self.generators
        if g.shape[1] <= max_generators:
            return self
        n = len(self.center)
        head, tail = g[:, :self.keep], g[:, self.keep:]
        stay = max(max_generators - self.keep - n, 0)
        # each row scaled by the set's own width, so that a generator that matters in a
        # state of small range is not boxed for being small in raw units
        scale = np.abs(g).sum(axis=1)
        scaled = np.abs(tail) / np.where(scale > 0, scale, 1.0)[:, None]
        score = scaled.sum(axis=0) - scaled.max(axis=0)
        order = np.argsort(score)[::-1]
        kept, boxed = tail[:, order[:stay]], tail[:, order[stay:]]
        box = np.abs(boxed).sum(axis=1) * (1 + 4 * _EPS * boxed.shape[1])
        return Zonotope(self.center.copy(), np.hstack([head, kept]), self.keep).add_box(box)


def _tiny(x):
    return 4 * _EPS * np.abs(x) + 1e-300


# --- a linear system: the exact reach set is known ---------------------------------------
@dataclasses.dataclass(frozen=True)
class LinearReach:
    """Outcome of :func:`reach_linear`: the zonotope at the end and the hull per step."""

    zonotope: Zonotope
    lo: np.ndarray
    hi: np.ndarray


def reach_linear(a: np.ndarray, x0: Zonotope, horizon: float, steps: int) -> LinearReach:
    """Reach set of ``x' = A x`` from ``x0`` at ``t = horizon`` by the step of :func:`reach`.

    The same validated step as the vehicle's (a-priori box, mean-value remainder,
    rounding terms), for a system whose exact reach set ``exp(A T) x0`` is known; the
    tests check containment and tightness against it.
    """
    a = np.asarray(a, dtype=float)
    n = a.shape[0]
    syms = sp.symbols(f"x0:{n}")
    rates = [sum(sp.Float(a[i, j]) * syms[j] for j in range(n)) for i in range(n)]
    system = ReachSystem(rates=rates, states=list(syms), parameters=[], inputs={},
                         outputs={})
    res = reach(system, x0, 0.0, horizon, steps)
    return LinearReach(res["zonotope"], res["lo"], res["hi"])


# --- the generic validated step ----------------------------------------------------------
@dataclasses.dataclass
class ReachSystem:
    """``x' = rates(x, p, u, t)`` with named outputs, compiled for balls.

    ``states`` and ``parameters`` are sympy symbols (the zonotope's rows: states, then
    parameters, which have rate 0); ``inputs`` maps a symbol to its ``(lo, hi)`` box
    (held whole); ``t`` (the symbol ``t``, if it appears) is the time.
    """

    rates: Sequence
    states: Sequence
    parameters: Sequence
    inputs: Mapping
    outputs: Mapping

    def __post_init__(self):
        self.t = sp.Symbol("t", real=True)
        self.rows = list(self.states) + list(self.parameters)
        self.input_syms = list(self.inputs)
        args = self.rows + self.input_syms + [self.t]
        n = len(self.states)
        jac = [[sp.diff(r, v) for v in self.rows] for r in self.rates]
        self._f = compile_arb(list(self.rates), args)
        self._jac = compile_arb([e for row in jac for e in row], args)
        self._shape = (n, len(self.rows))
        names = list(self.outputs)
        self.output_names = names
        outs = [sp.sympify(self.outputs[k]) for k in names]
        self._out = compile_arb(outs, args) if outs else None
        self._out_jac = compile_arb([sp.diff(e, v) for e in outs for v in self.rows],
                                    args) if outs else None
        self._input_balls = [interval(*self.inputs[s]) for s in self.input_syms]

    def _args(self, balls, t_ball):
        return list(balls) + self._input_balls + [t_ball]

    def f(self, balls, t_ball):
        return self._f(*self._args(balls, t_ball))

    def jac(self, balls, t_ball):
        return self._jac(*self._args(balls, t_ball))

    def out(self, balls, t_ball):
        return self._out(*self._args(balls, t_ball))

    def out_jac(self, balls, t_ball):
        return self._out_jac(*self._args(balls, t_ball))


def _balls(lo, hi):
    return [interval(a, b) for a, b in zip(lo, hi)]


def _mid_rad(values):
    """Midpoints and radii (rounded up) of a sequence of balls, as float arrays."""
    mid = np.array([float(v.mid()) for v in values])
    rad = np.array([upper_float(abs(v - arb(float(v.mid())))) for v in values])
    return mid, rad


def _apriori(system, lo, hi, t_ball, h, n):
    """A box ``B`` of the states over the step (Picard iteration); ``(B_lo, B_hi, F(B))``.

    ``B_{k+1} = hull(Z) + [0, h] F(B_k)``; when ``B_{k+1}`` lies inside ``B_k`` every
    solution from ``hull(Z)`` stays in ``B_k`` over the step (the Picard operator maps
    ``B_k`` into itself).  Otherwise ``B_{k+1}`` is widened by 10 % and tried again.
    """
    step = interval(0.0, h)
    b_lo, b_hi = lo.copy(), hi.copy()
    pad = 1e-12 * (1.0 + np.maximum(np.abs(lo[:n]), np.abs(hi[:n])))
    for _ in range(40):
        fb = system.f(_balls(b_lo, b_hi), t_ball)
        if not all(v.is_finite() for v in fb):
            raise ArithmeticError("the a-priori enclosure is not finite (a law leaves its "
                                  "domain within the step, or the step is too long)")
        move = [step * v for v in fb]
        new_lo = lo[:n] + np.array([lower_float(m) for m in move])
        new_hi = hi[:n] + np.array([upper_float(m) for m in move])
        if np.all(new_lo >= b_lo[:n]) and np.all(new_hi <= b_hi[:n]):
            return b_lo, b_hi, fb
        width = new_hi - new_lo
        b_lo[:n] = np.minimum(b_lo[:n], new_lo - 0.1 * width - pad)
        b_hi[:n] = np.maximum(b_hi[:n], new_hi + 0.1 * width + pad)
    raise ArithmeticError("no a-priori enclosure of the step (take a smaller step)")


def _mean_value(center_vals, jac_vals, z, n_rows_out, rows):
    """Mean-value form over ``z``: midpoint, generator rows and interval radius."""
    mid, rad = _mid_rad(center_vals)
    jac_mid, jac_rad = _mid_rad(jac_vals)
    jm = jac_mid.reshape(n_rows_out, rows)
    jr = jac_rad.reshape(n_rows_out, rows)
    g = z.generators
    lin = jm @ g
    absg = np.abs(g).sum(axis=1)
    rem = rad + jr @ absg
    # rounding of jm @ g (gamma_k bound of a dot product of length rows)
    rem += rows * 2 * _EPS * (np.abs(jm) @ np.abs(g)).sum(axis=1) + 1e-300
    return mid, lin, rem


def reach(system: ReachSystem, x0: Zonotope, t0: float, horizon: float, steps: int, *,
          max_generators: int = 60, record_every: int = 1) -> dict:
    """Propagate the zonotope ``x0`` (states and parameters) over ``[t0, t0 + horizon]``.

    Returns
    -------
    dict
        ``zonotope`` (at the end), ``lo``, ``hi`` (state hull at the end), ``times``
        (step starts), ``outputs`` (name -> array ``(steps, 2)`` of ``[lo, hi]`` over
        each step), ``states`` (array ``(steps, n, 2)`` of the a-priori boxes) and
        ``wall_time_s``.

    Raises
    ------
    ArithmeticError
        When no enclosure of a step exists at this step size (a law left its domain):
        the reach set cannot be continued.
    """
    start = time.perf_counter()
    n, rows = len(system.states), len(system.rows)
    h = float(horizon) / int(steps)
    z = x0
    outs = {k: [] for k in system.output_names}
    boxes, times = [], []
    t_true = arb(float(t0))    # the exact sum of the steps' lengths, as a ball
    for k in range(int(steps)):
        t = t0 + k * h
        t_ball = t_true.union(t_true + arb(h)).union(
            interval(t, t + h) if k + 1 < steps else interval(t, t0 + horizon))
        t_true = t_true + arb(h)
        lo, hi = z.hull()
        b_lo, b_hi, fb = _apriori(system, lo, hi, t_ball, h, n)
        b_balls = _balls(b_lo, b_hi)
        # second-order term: int_0^h [f(x(t+s)) - f(x(t))] ds = int_0^h s J(xi_s) phi_s ds
        # with J(xi_s) phi_s in W = J_x(B) F(B) (a box) and s >= 0, so it lies in
        # h^2/2 W: W's midpoint goes to the centre, only its radius is a remainder
        jb = system.jac(b_balls, t_ball)
        w_balls = []
        for i in range(n):
            acc = arb(0)
            for j in range(n):
                acc += jb[i * rows + j] * fb[j]
            w_balls.append(arb(h) * arb(h) / 2 * acc)
        w_mid, w_rad = _mid_rad(w_balls)
        if not np.all(np.isfinite(w_rad)):
            raise ArithmeticError(f"the step at t = {t:.6g} s has no finite enclosure")
        pic = w_rad
        # mean value over the zonotope
        c_balls = [arb(float(v)) for v in z.center]
        mid, lin, rem = _mean_value(system.f(c_balls, t_ball), system.jac(_balls(lo, hi),
                                    t_ball), z, n, rows)
        if not (np.all(np.isfinite(rem)) and np.all(np.isfinite(mid))):
            raise ArithmeticError(f"the step at t = {t:.6g} s has no finite enclosure")
        # outputs over the step: Z + [0, h] F(B), mean value, and directly on B
        if system._out is not None:
            wide = z.add_box(np.array([max(abs(lower_float(v)), abs(upper_float(v))) * h
                                       for v in fb] + [0.0] * (rows - n)))
            wlo, whi = wide.hull()
            omid, olin, orem = _mean_value(system.out([arb(float(v)) for v in wide.center],
                                                      t_ball),
                                           system.out_jac(_balls(wlo, whi), t_ball), wide,
                                           len(system.output_names), rows)
            direct = system.out(b_balls, t_ball)
            spread = np.abs(olin).sum(axis=1) + orem
            for i, name in enumerate(system.output_names):
                lo_o = omid[i] - spread[i] * (1 + 1e-12)
                hi_o = omid[i] + spread[i] * (1 + 1e-12)
                d = direct[i]
                if d.is_finite():
                    lo_o, hi_o = max(lo_o, lower_float(d)), min(hi_o, upper_float(d))
                outs[name].append((lo_o, hi_o))
        if k % record_every == 0:
            boxes.append(np.stack([b_lo[:n], b_hi[:n]], axis=1))
            times.append(t)
        g = z.generators.copy()
        center = z.center.copy()
        step_lin = h * lin
        g[:n] = g[:n] + step_lin
        new_center = center.copy()
        new_center[:n] = center[:n] + h * mid + w_mid
        err = (h * rem + np.array(pic) + 4 * _EPS * (np.abs(center[:n]) + h * np.abs(mid)
                                                     + np.abs(w_mid))
               + 2 * _EPS * np.abs(step_lin).sum(axis=1) + 2 * _EPS * np.abs(g[:n]).sum(axis=1))
        z = Zonotope(new_center, g, z.keep).add_box(np.concatenate([err, np.zeros(rows - n)]))
        z = z.reduce(max_generators)
    lo, hi = z.hull()
    return {"zonotope": z, "lo": lo[:n], "hi": hi[:n], "times": np.array(times),
            "outputs": {k: np.array(v) for k, v in outs.items()},
            "states": np.array(boxes), "wall_time_s": time.perf_counter() - start}


