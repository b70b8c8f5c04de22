"""Arithmetic namespaces that let one formulation of the equations serve every use.

The model equations (:mod:`ahv_analysis.model.dynamics`) and the control laws
(:mod:`ahv_analysis.controllers.laws`) are written once, as plain functions of scalars
and of an ``ops`` namespace.  Evaluated with :data:`NUMERIC` they are the floating-point
right-hand sides behind the python-control blocks; evaluated with :data:`SYMBOLIC` on
sympy symbols they give the expressions used by the proofs (:mod:`ahv_analysis.symbolic`)
and by the generated, compiled fast path (:mod:`ahv_analysis.simulation.fast`).

Only the operations below may be used inside a formulation function; everything else
is ordinary ``+ - * / **`` on the arguments.

``ops.signal(name, value)`` marks an intermediate result worth naming (the dynamic
pressure, the choking limit, ...).  It returns ``value`` unchanged in :data:`NUMERIC`
and :data:`SYMBOLIC`; a :class:`TracingOps` namespace (the fast path's code generator)
turns it into one assignment of its own, so that generated code never inlines a large
expression into another.

:data:`BALL` evaluates the same functions on python-flint ``arb`` balls (outward
rounding); the certificate computes the lambda chain (:mod:`ahv_analysis.symbolic.chain`)
with it.
"""

import math
from collections.abc import Mapping
from typing import Any

from flint import arb

__all__ = ["NUMERIC", "SYMBOLIC", "BALL", "NumericOps", "SymbolicOps", "TracingOps",
           "LocalSymbolicOps", "BallOps"]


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
    def max(a, b):
        return max(a, b)

    @staticmethod
    def min(a, b):
        return min(a, b)

    @staticmethod
    def number(x):
        """A numeric constant in this namespace's kind (a float)."""
        return float(x)

    @staticmethod
    def signal(name, value):
        """``value``: naming an intermediate result changes nothing numerically."""
        return value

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


def _sympy(name):
    """The operation ``sympy.<name>`` as a static method; sympy is imported at its call.

    A process that evaluates the formulations only numerically (a Monte Carlo worker on
    the fast path) imports this module and never pays for sympy.
    """
    def operation(*args):
        import sympy

        return getattr(sympy, name)(*args)

    operation.__name__ = operation.__qualname__ = name
    return staticmethod(operation)


class SymbolicOps:
    """The same operations on sympy expressions."""

    name = "symbolic"
    sin = _sympy("sin")
    cos = _sympy("cos")
    tan = _sympy("tan")
    asin = _sympy("asin")
    acos = _sympy("acos")
    atan = _sympy("atan")
    tanh = _sympy("tanh")
    exp = _sympy("exp")
    log = _sympy("log")
    sqrt = _sympy("sqrt")
    sign = _sympy("sign")
    max = _sympy("Max")
    min = _sympy("Min")
    number = _sympy("sympify")  # a numeric constant as an exact-enough Float (or Integer)
    abs = _sympy("Abs")
    lt = _sympy("Lt")
    gt = _sympy("Gt")
    le = _sympy("Le")
    ge = _sympy("Ge")
    and_ = _sympy("And")
    or_ = _sympy("Or")

    @property
    def pi(self):
        import sympy

        return sympy.pi

    @staticmethod
    def signal(name, value):
        return value

    @staticmethod
    def clip(x, lo, hi):
        import sympy

        return sympy.Min(sympy.Max(x, lo), hi)

    @staticmethod
    def where(cond, a, b):
        import sympy

        return sympy.Piecewise((a, cond), (b, True))


class TracingOps(SymbolicOps):
    """Symbolic operations that record every :meth:`signal` as one assignment.

    Parameters
    ----------
    define : callable
        ``define(name, expression) -> symbol``: called for each named intermediate
        result; its return value replaces the expression in what follows.
    prefix : str, optional
        Prepended to every signal name (the block's name, so that two blocks may name
        an intermediate result alike).
    """

    name = "symbolic"

    def __init__(self, define, prefix=""):
        self._define = define
        self._prefix = prefix

    def signal(self, name, value):
        return self._define(f"{self._prefix}{name}", value)

    def within(self, prefix):
        """The same recorder with another name prefix."""
        return TracingOps(self._define, prefix)


class LocalSymbolicOps(SymbolicOps):
    """Sympy operations with every branch resolved at one numeric point.

    Comparisons, ``where``, ``clip``, ``max`` and ``min`` take the branch that is active
    at ``point`` (a dict of symbol to value), so the expressions carry no
    ``Piecewise``/``Min``/``Max`` and their derivatives at ``point`` are exact unless it
    lies on a branch boundary (the exact Jacobian of a linearisation).
    """

    name = "symbolic-local"

    def __init__(self, point: Mapping[Any, Any]) -> None:
        self._point = point

    def _value(self, expr):
        import sympy

        return float(sympy.sympify(expr).xreplace(self._point))

    def lt(self, a, b):
        return self._value(a) < self._value(b)

    def gt(self, a, b):
        return self._value(a) > self._value(b)

    def le(self, a, b):
        return self._value(a) <= self._value(b)

    def ge(self, a, b):
        return self._value(a) >= self._value(b)

    def and_(self, *conds):
        return all(conds)

    def or_(self, *conds):
        return any(conds)

    def where(self, cond, a, b):
        return a if cond else b

    def max(self, a, b):
        return a if self._value(a) >= self._value(b) else b

    def min(self, a, b):
        return a if self._value(a) <= self._value(b) else b

    def clip(self, x, lo, hi):
        value = self._value(x)
        if value < self._value(lo):
            return lo
        if value > self._value(hi):
            return hi
        return x


def _ball(x):
    if isinstance(x, arb):
        return x
    if isinstance(x, float) and not math.isfinite(x):
        raise ValueError(f"ball value {x!r} is not finite")
    return arb(x)


class BallOps:
    """The operations on python-flint ``arb`` balls (outward rounding).

    Plain numbers become exact balls (a float is a binary number, so its ball is that
    number); a non-finite float is refused.  Comparisons and branches are not offered:
    a ball comparison has no single truth value.
    """

    name = "ball"
    pi = arb.pi()
    number = staticmethod(_ball)          # a numeric constant as an exact ball
    signal = staticmethod(NumericOps.signal)

    @staticmethod
    def sin(x):
        return _ball(x).sin()

    @staticmethod
    def cos(x):
        return _ball(x).cos()

    @staticmethod
    def tan(x):
        return _ball(x).tan()

    @staticmethod
    def asin(x):
        return _ball(x).asin()

    @staticmethod
    def acos(x):
        return _ball(x).acos()

    @staticmethod
    def atan(x):
        return _ball(x).atan()

    @staticmethod
    def tanh(x):
        return _ball(x).tanh()

    @staticmethod
    def exp(x):
        return _ball(x).exp()

    @staticmethod
    def log(x):
        return _ball(x).log()

    @staticmethod
    def sqrt(x):
        return _ball(x).sqrt()

    @staticmethod
    def abs(x):
        return abs(_ball(x))

    @staticmethod
    def max(a, b):
        return _ball(a).max(_ball(b))

    @staticmethod
    def min(a, b):
        return _ball(a).min(_ball(b))


NUMERIC = NumericOps()
SYMBOLIC = SymbolicOps()
BALL = BallOps()
