"""Rigorous interval evaluation of sympy expressions with python-flint ``arb`` balls.

:func:`compile_arb` turns expressions into one Python function of ``arb`` arguments
(common subexpressions shared).  Every operation is ``arb`` ball arithmetic, which
rounds outward, so the returned balls contain every value the expressions take for
arguments inside the argument balls.  Constants are exact: sympy floats are the
binary numbers of the model data, rationals are divided in ``arb``, ``pi`` is
``arb.pi()``.

Other rational powers are ``exp(r log x)`` (non-finite for a ball reaching ``x <= 0``).
Integer powers are not sent to ``arb.__pow__``, which returns NaN for a ball that
contains zero (python-flint 0.9); :func:`ipow` computes them from the endpoints
(monotone for odd powers, through zero for even ones), which is also tighter than
repeated ball products.
"""

import math
from collections.abc import Callable, Sequence

import numpy as np
import sympy as sp
from flint import arb

__all__ = ["compile_arb", "compile_numpy", "interval", "ipow", "upper_float",
           "lower_float"]


def interval(lo: float, hi: float) -> arb:
    """The ``arb`` ball that contains ``[lo, hi]`` (floats, ``lo <= hi``)."""
    lo, hi = float(lo), float(hi)
    if not (math.isfinite(lo) and math.isfinite(hi)) or lo > hi:
        raise ValueError(f"interval [{lo!r}, {hi!r}] must be finite with lo <= hi")
    return arb(lo) if lo == hi else arb(lo).union(arb(hi))


def upper_float(x: arb) -> float:
    """A float ``>=`` every point of ball ``x`` (``inf`` for a non-finite ball)."""
    if not x.is_finite():
        return math.inf
    return math.nextafter(float(x.upper()), math.inf)


def lower_float(x: arb) -> float:
    """A float ``<=`` every point of ball ``x`` (``-inf`` for a non-finite ball)."""
    if not x.is_finite():
        return -math.inf
    return math.nextafter(float(x.lower()), -math.inf)


def ipow(x, n):
    """``x ** n`` for an ``arb`` ball and an integer ``n >= 1``, enclosing tightly."""
    if n == 1:
        return x
    lo, hi = x.lower(), x.upper()
    if n % 2:
        return _mulpow(lo, n).union(_mulpow(hi, n))
    top = _mulpow(x.abs_upper(), n)
    if x.contains(0):
        return arb(0).union(top)
    return _mulpow(x.abs_lower(), n).union(top)


def compile_arb(exprs: Sequence[sp.Expr],
                variables: Sequence[sp.Symbol]) -> Callable[..., tuple[arb, ...]]:
    """One function ``fn(*balls) -> tuple of balls`` evaluating ``exprs`` rigorously.

    Parameters
    ----------
    exprs : sequence of sympy.Expr
    variables : sequence of sympy.Symbol
        The argument order; every free symbol of ``exprs`` must be among them.

    Raises
    ------
    ValueError
        For a free symbol not in ``variables`` or an operation with no rigorous ball
        counterpart here (non-integer powers other than 1/2, unknown functions).
    """
    exprs = [sp.sympify(e) for e in exprs]
    variables = list(variables)
    missing = set().union(*(e.free_symbols for e in exprs)) - set(variables)
    if missing:
        raise ValueError(f"compile_arb: free symbols {sorted(map(str, missing))} are not "
                         "among the variables")
    replacements, reduced = sp.cse(exprs, symbols=sp.numbered_symbols("_cse"))
    names = {v: f"v{i}" for i, v in enumerate(variables)}
    printer = _ArbPrinter(names)
    lines = [f"def _fn({', '.join(names[v] for v in variables)}):"]
    for sym, sub in replacements:
        name = f"w{len(printer.names)}"
        lines.append(f"    {name} = {printer.code(sub)}")
        printer.names[sym] = name
    lines.append(f"    return ({', '.join(printer.code(e) for e in reduced)},)")
    namespace = {"ipow": ipow, "arb": arb, **printer.constants}
    exec(compile("\n".join(lines), "<compile_arb>", "exec"), namespace)  # noqa: S102
    return namespace["_fn"]


def compile_numpy(exprs, variables):
    """``sympy.lambdify`` of ``exprs`` for numpy arrays (the fast, non-rigorous side)."""
    fn = sp.lambdify(list(variables), list(exprs), modules="numpy", cse=True)

    def wrapped(*args):
        shape = np.broadcast(*args).shape if args else ()
        return [np.broadcast_to(np.asarray(v, dtype=float), shape) for v in fn(*args)]
    return wrapped


def _mulpow(x, n):
    out = x
    for _ in range(n - 1):
        out = out * x
    return out


class _ArbPrinter:
    _FUNCTIONS = {sp.sin: "sin", sp.cos: "cos", sp.tan: "tan", sp.exp: "exp",
                  sp.log: "log", sp.atan: "atan", sp.tanh: "tanh", sp.asin: "asin",
                  sp.sqrt: "sqrt"}

    def __init__(self, names):
        self.names = dict(names)
        self.constants = {}

    def constant(self, value):
        key = f"c{len(self.constants)}"
        self.constants[key] = value
        return key

    def code(self, e):
        if e in self.names:
            return self.names[e]
        if e.is_Integer:
            return self.constant(arb(int(e)))
        if e.is_Rational:
            return self.constant(arb(int(e.p)) / int(e.q))
        if e.is_Float:
            return self.constant(arb(float(e)))
        if e is sp.pi:
            return self.constant(arb.pi())
        if e.is_Add:
            return "(" + " + ".join(self.code(a) for a in e.args) + ")"
        if e.is_Mul:
            num, den = [], []
            for a in e.args:
                if a.is_Pow and a.exp.is_Integer and a.exp < 0:
                    den.append(a.base ** (-a.exp))
                else:
                    num.append(a)
            top = " * ".join(self.code(a) for a in num) if num else self.code(sp.Integer(1))
            if not den:
                return f"({top})"
            return f"({top} / ({' * '.join(self.code(a) for a in den)}))"
        if e.is_Pow:
            base, ex = e.base, e.exp
            if ex.is_Integer:
                n = int(ex)
                if n > 0:
                    return f"ipow({self.code(base)}, {n})"
                return f"({self.code(sp.Integer(1))} / ipow({self.code(base)}, {-n}))"
            if ex == sp.Rational(1, 2):
                return f"{self.code(base)}.sqrt()"
            if ex == sp.Rational(-1, 2):
                return f"{self.code(base)}.rsqrt()"
            if ex.is_Rational:
                # x ** (p/q) = exp((p/q) log x): a ball reaching x <= 0 has a non-finite
                # log, so the result is non-finite there (never a wrong finite ball)
                return f"({self.code(ex)} * {self.code(base)}.log()).exp()"
            raise ValueError(f"compile_arb: power {e} has no rigorous ball form here")
        if e.func in self._FUNCTIONS and len(e.args) == 1:
            return f"{self.code(e.args[0])}.{self._FUNCTIONS[e.func]}()"
        raise ValueError(f"compile_arb: cannot evaluate {e.func.__name__} ({e}) with balls")
