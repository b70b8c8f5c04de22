"""Arithmetic namespaces that let one formulation of the equations serve every use.

The model equations (:mod:`ahv_analysis.model.dynamics`) and the control laws
(:mod:`ahv_analysis.controllers.laws`) are written once, as plain functions of scalars
and of an ``ops`` namespace.  Evaluated with :data:`NUMERIC` they are the floating-point
right-hand sides behind the python-control blocks; evaluated with :data:`SYMBOLIC` on
sympy symbols they give the expressions used by the proofs (:mod:`ahv_analysis.symbolic`)
and by the generated, compiled fast path (:mod:`ahv_analysis.simulation.fast`).

Only the operations below may be used inside a formulation function; everything else
is ordinary ``+ - * / **`` on the arguments.
"""

import math

import sympy as sp

__all__ = ["NUMERIC", "SYMBOLIC", "NumericOps", "SymbolicOps"]


class NumericOps:
    """Scalar floating-point operations (the ``math`` module)."""

    name = "numeric"
    pi = math.pi
    sin = staticmethod(math.sin)
    cos = staticmethod(math.cos)
    tan = staticmethod(math.tan)
    asin = staticmethod(math.asin)
    acos = staticmethod(math.acos)
    atan = staticmethod(math.atan)
    tanh = staticmethod(math.tanh)
    exp = staticmethod(math.exp)
    log = staticmethod(math.log)
    sqrt = staticmethod(math.sqrt)

    @staticmethod
    def sign(x):
        """Sign of ``x`` (0 at 0)."""
        return (x > 0) - (x < 0)

    @staticmethod
    def clip(x, lo, hi):
        """``x`` limited to ``[lo, hi]``."""
        return min(max(x, lo), hi)

    @staticmethod
    def where(cond, a, b):
        """``a`` where ``cond`` holds, else ``b``."""
        return a if cond else b

    @staticmethod
    def abs(x):
        return abs(x)

    @staticmethod
    def lt(a, b):
        return a < b

    @staticmethod
    def gt(a, b):
        return a > b

    @staticmethod
    def le(a, b):
        return a <= b

    @staticmethod
    def ge(a, b):
        return a >= b

    @staticmethod
    def and_(*conds):
        return all(conds)

    @staticmethod
    def or_(*conds):
        return any(conds)


class SymbolicOps:
    """The same operations on sympy expressions."""

    name = "symbolic"
    pi = sp.pi
    sin = staticmethod(sp.sin)
    cos = staticmethod(sp.cos)
    tan = staticmethod(sp.tan)
    asin = staticmethod(sp.asin)
    acos = staticmethod(sp.acos)
    atan = staticmethod(sp.atan)
    tanh = staticmethod(sp.tanh)
    exp = staticmethod(sp.exp)
    log = staticmethod(sp.log)
    sqrt = staticmethod(sp.sqrt)
    sign = staticmethod(sp.sign)

    @staticmethod
    def clip(x, lo, hi):
        return sp.Min(sp.Max(x, lo), hi)

    @staticmethod
    def where(cond, a, b):
        return sp.Piecewise((a, cond), (b, True))

    abs = staticmethod(sp.Abs)

    @staticmethod
    def lt(a, b):
        return sp.Lt(a, b)

    @staticmethod
    def gt(a, b):
        return sp.Gt(a, b)

    @staticmethod
    def le(a, b):
        return sp.Le(a, b)

    @staticmethod
    def ge(a, b):
        return sp.Ge(a, b)

    @staticmethod
    def and_(*conds):
        return sp.And(*conds)

    @staticmethod
    def or_(*conds):
        return sp.Or(*conds)


NUMERIC = NumericOps()
SYMBOLIC = SymbolicOps()
