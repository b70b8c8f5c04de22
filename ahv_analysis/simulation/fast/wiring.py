"""The closed loop as assignments, read from the interconnection that python-control built.

There is one wiring: the ``control.InterconnectedSystem`` made by
:func:`~ahv_analysis.controllers.closedloop.build_closed_loop`.  This module reads its
blocks (``syslist``), their state, input and output offsets and the connection maps
``interconnect`` computed (``connect_map``: block inputs from block outputs;
``output_map``: closed-loop outputs), and evaluates each block once on sympy symbols:

* a block that carries its formulation (``block.form``, a
  :class:`~ahv_analysis.forms.ControllerForm`; every block of the toolkit does, the
  plant and the baselines included) is evaluated through ``form.evaluate`` with a
  :class:`~ahv_analysis.ops.TracingOps` namespace, so a formulation's named
  intermediate results (``ops.signal``) become assignments of their own;
* any other block (a user's ``ct.nlsys`` with plain NumPy functions) is traced: its
  update and output functions are called on object arrays of symbols.  A function that
  cannot run on symbols (``math.tan`` of a symbol, a float conversion, a branch on a
  symbolic comparison) is refused with :class:`FastPathError`, naming the block and how
  to make it compilable; it is never replaced by a default.

Each block output is one symbol ``s_<block>__<signal>`` defined by one assignment, each
block input the sum the connection map gives, so an added, removed or replaced block
reaches the generated code with no edit here.  Algebraic loops are found by
:func:`~ahv_analysis.simulation.fast.codegen.dependency_order`.
"""

import dataclasses
import functools
import hashlib
import numbers
import types
from typing import TYPE_CHECKING, Any

import numpy as np
import sympy as sp

from ahv_analysis.controllers.monitor import NORMALIZED_ERRORS
from ahv_analysis.model.propulsion import ChokingModel
from ahv_analysis.ops import TracingOps
from ahv_analysis.simulation.errors import FastPathError
from ahv_analysis.simulation.fast.codegen import Equations, Signals, dependency_order

if TYPE_CHECKING:
    import control as ct

__all__ = ["FastPathError", "closed_loop_equations", "numeric_param_names", "structure_key"]


def numeric_param_names(params):
    """Sorted names of the parameters that enter the parameter vector.

    Numbers (``bool`` included) and ``None`` (no limit: ``inf``) are parameters; any
    other value (the plant's choking model object) is structure, fixed in the code.
    """
    return tuple(sorted(k for k, v in params.items()
                        if v is None or isinstance(v, (numbers.Real, np.floating))))


def closed_loop_equations(system: "ct.InterconnectedSystem", *, monitor: bool = True) -> Equations:
    """The closed loop ``system`` as ordered assignments.

    Parameters
    ----------
    system : control.InterconnectedSystem
        A closed loop without external inputs (``build_closed_loop(...).system``).
    monitor : bool, optional
        Watch the normalized errors of :data:`NORMALIZED_ERRORS` the system outputs.

    Returns
    -------
    Equations

    Raises
    ------
    FastPathError
        External inputs, or a block that cannot be evaluated on symbols.
    """
    if system.ninputs:
        raise FastPathError(f"closed loop {system.name!r} has external inputs "
                            f"{list(system.input_labels)}; the fast path needs none")
    t = sp.Symbol("t", real=True)
    xs = tuple(sp.Symbol(f"x_{i}", real=True) for i in range(system.nstates))
    param_names = numeric_param_names(system.params)
    p = {k: sp.Symbol(f"p_{k}", real=True) for k in param_names}
    sig = Signals()

    blocks = list(system.syslist)
    y_all = []
    for block in blocks:
        y_all += [sp.Symbol(f"s_{block.name}__{label}", real=True)
                  for label in block.output_labels]
    u_all = [_weighted_sum(row, y_all) for row in np.asarray(system.connect_map)]

    derivatives = []
    for i, block in enumerate(blocks):
        x_i = xs[system.state_offset[i]:system.state_offset[i] + block.nstates]
        u_i = u_all[system.input_offset[i]:system.input_offset[i] + block.ninputs]
        rates, outputs = _evaluate_block(block, t, x_i, u_i, p, sig)
        y_i = y_all[system.output_offset[i]:system.output_offset[i] + block.noutputs]
        for symbol, expr in zip(y_i, outputs):
            sig.assign(symbol, expr)
        for label, rate in zip(block.state_labels, rates):
            derivatives.append(sig.define(f"d_{block.name}__{label}", rate))

    outputs = tuple(_weighted_sum(row, y_all + u_all)
                    for row in np.asarray(system.output_map))
    output_labels = tuple(system.output_labels)
    watched = tuple(outputs[output_labels.index(nor)] for _, nor, *_ in NORMALIZED_ERRORS
                    if monitor and nor in output_labels)
    order = dependency_order(sig.assignments)
    return Equations(t, xs, p, order, tuple(derivatives), outputs, watched, param_names,
                     tuple(system.state_labels), output_labels)


def structure_key(system: "ct.InterconnectedSystem", *, monitor: bool = True) -> tuple[Any, ...]:
    """A hashable description of everything that shapes the generated code of ``system``.

    Two closed loops with the same key compile to the same module: the same blocks
    (names, signals, the code and fixed settings of their formulations), the same
    connection maps and the same parameter names.  Parameter *values* are not part of
    it (they are the parameter vector).
    """
    parts = [system.name, bool(monitor), numeric_param_names(system.params),
             np.asarray(system.connect_map).tobytes(), np.asarray(system.output_map).tobytes(),
             tuple(system.state_labels), tuple(system.output_labels)]
    for block in system.syslist:
        form = getattr(block, "form", None)
        code = (("form", _callable_key(form.evaluate)) if form is not None else
                ("opaque", _callable_key(block.updfcn), _callable_key(block.outfcn)))
        parts.append((block.name, tuple(block.input_labels), tuple(block.state_labels),
                      tuple(block.output_labels), code))
    return tuple(parts)


# -------------------------------------------------------------------------------------


def _weighted_sum(row, symbols):
    terms = [sp.Float(g) * s if g != 1.0 else s for g, s in zip(row, symbols) if g != 0.0]
    return sp.Add(*terms) if terms else sp.Integer(0)


def _evaluate_block(block, t, x, u, p, sig):
    """``(rates, outputs)`` of one block on symbols, in the block's signal order."""
    form = getattr(block, "form", None)
    ops = TracingOps(sig.define, prefix=f"{block.name}_")
    if form is not None:
        try:
            rates, named = form.evaluate(t, tuple(x), tuple(u), p, ops)
            outputs = [named[k] for k in block.output_labels]
        except Exception as exc:  # the formulation itself refuses symbols
            raise FastPathError(
                f"block {block.name!r}: its formulation cannot be compiled "
                f"({type(exc).__name__}: {_short(exc)}); run this closed loop on the "
                "python-control path (simulate)") from exc
        return _as_exprs(block, "state rates", rates, block.nstates), \
            _as_exprs(block, "outputs", outputs, block.noutputs)
    return _trace_opaque(block, t, x, u, p)


def _trace_opaque(block, t, x, u, p):
    """Run a plain python-control block's functions on object arrays of symbols."""
    xa = np.array(x, dtype=object)
    ua = np.array(u, dtype=object)
    try:
        rates = block.updfcn(t, xa, ua, p) if block.nstates else ()
        outputs = block.outfcn(t, xa, ua, p) if block.outfcn is not None else xa
        rates = _as_exprs(block, "state rates", rates, block.nstates)
        outputs = _as_exprs(block, "outputs", outputs, block.noutputs)
    except Exception as exc:
        raise FastPathError(
            f"block {block.name!r} cannot be compiled: its functions could not be "
            f"evaluated on symbols ({type(exc).__name__}: {_short(exc)}). Write it on the "
            "formulation -- a ControllerForm whose evaluate(t, x, u, p, ops) uses only the "
            "ops namespace (ahv_analysis.forms.block_from_form; see the README, 'a "
            "compilable replacement') -- or run it on the python-control path "
            "(simulate)") from exc
    return rates, outputs


def _as_exprs(block, what, values, count):
    values = list(np.ravel(np.asarray(values, dtype=object))) if count else []
    if len(values) != count:
        raise FastPathError(f"block {block.name!r}: {count} {what} expected, "
                            f"got {len(values)}")
    out = []
    for v in values:
        expr = sp.sympify(v)
        if not isinstance(expr, sp.Expr) or expr.is_Boolean:
            raise FastPathError(f"block {block.name!r}: {what} include {v!r}, which is "
                                "not an arithmetic expression")
        out.append(expr)
    return out


def _short(exc, limit=200):
    text = " ".join(str(exc).split())
    return text if len(text) <= limit else text[:limit] + " ..."


def _callable_key(fn):
    if fn is None:
        return None
    if isinstance(fn, functools.partial):
        return ("partial", _callable_key(fn.func), tuple(_value_key(a) for a in fn.args),
                tuple(sorted((k, _value_key(v)) for k, v in fn.keywords.items())))
    if isinstance(fn, types.MethodType):
        return ("method", _callable_key(fn.__func__), _value_key(fn.__self__))
    if isinstance(fn, types.FunctionType):
        cells = tuple(_value_key(c.cell_contents) for c in fn.__closure__ or ())
        defaults = tuple(_value_key(d) for d in fn.__defaults__ or ())
        kwdefaults = tuple(sorted((k, _value_key(v))
                                  for k, v in (fn.__kwdefaults__ or {}).items()))
        return ("function", fn.__module__, fn.__qualname__, _code_key(fn.__code__), cells,
                defaults, kwdefaults)
    return ("object", id(fn))


def _code_key(code):
    digest = hashlib.sha256(code.co_code)
    for const in code.co_consts:
        digest.update((_code_key(const) if isinstance(const, types.CodeType)
                       else repr(const)).encode())
    digest.update(repr(code.co_names).encode())
    return digest.hexdigest()


def _value_key(value):
    if value is None or isinstance(value, (bool, int, float, str, complex)):
        return value
    if isinstance(value, (np.floating, np.integer)):
        return value.item()
    if isinstance(value, np.ndarray):
        return ("array", value.dtype.str, value.shape, value.tobytes())
    if isinstance(value, (tuple, list)):
        return tuple(_value_key(v) for v in value)
    if isinstance(value, dict):
        return tuple(sorted((str(k), _value_key(v)) for k, v in value.items()))
    if isinstance(value, ChokingModel):
        return ("choking",) + value.key
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return (type(value).__qualname__,) + tuple(
            (f.name, _value_key(getattr(value, f.name))) for f in dataclasses.fields(value))
    if callable(value):
        return _callable_key(value)
    return ("object", type(value).__qualname__, id(value))
