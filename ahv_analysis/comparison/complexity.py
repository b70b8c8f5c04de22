"""Complexity of a controller block, measured from its one formulation.

A controller is described by a :class:`ControllerForm`: its signal names and an
``evaluate(t, x, u, p, ops)`` function written against :mod:`ahv_analysis.ops`, the
same function the python-control block runs (:func:`block_from_form` builds the block
from it).  :func:`measure_complexity` then reports, for one block:

=============================  ===============================================================
key                            meaning
=============================  ===============================================================
``dynamic_order``              number of controller states
``update_laws``                states that are parameter estimates (one update law each)
``operations``                 arithmetic operations of one control evaluation: sympy
                               ``count_ops`` of the commands and the state rates after
                               common-subexpression elimination (``sympy.cse``), the
                               parameters substituted by their numbers; every ``+ - * /``,
                               power, function call (``tan``, ``sqrt``, ...), comparison and
                               ``Min``/``Max``/``Piecewise`` counts as one
``operations_without_cse``     the same count without ``cse``
``operations_by_kind``         ``operations`` split by kind (``ADD``, ``MUL``, ``TAN``, ...)
``eval_time_compiled_s``       wall time of one evaluation compiled by numba: the sympy
                               expressions after ``cse`` printed by ``sympy.lambdify``
                               (``modules="math"``) and ``numba.njit``-compiled, timed
                               inside a compiled loop (best of 5 repeats)
``eval_time_python_s``         wall time of one evaluation of ``evaluate`` with
                               :data:`~ahv_analysis.ops.NUMERIC` in CPython (the reference
                               python-control path), best of 5 repeats
``inputs_used``                inputs the commands and rates actually depend on
``derivatives_needed``         inputs that are time derivatives of a signal (declared)
``model_knowledge``            model coefficients the law needs (declared)
``parameters_used``            every parameter the law reads (recorded during evaluation)
=============================  ===============================================================

Only the *commands* (:attr:`ControllerForm.control_outputs`) and the state rates are
counted: diagnostic outputs (bounds, normalized errors) are there for plotting and the
bound monitor, not for control.
"""

import dataclasses
import math
import time
from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np
import sympy as sp

from ahv_analysis.forms import ControllerForm, block_from_form
from ahv_analysis.ops import NUMERIC, SYMBOLIC

__all__ = ["ControllerForm", "Complexity", "block_from_form", "control_expressions",
           "measure_complexity", "sum_complexities"]

_TIMING_REPEATS = 5


@dataclasses.dataclass(frozen=True)
class Complexity:
    """Measured complexity of one block (keys: see the module docstring)."""

    block: str
    dynamic_order: int
    update_laws: int
    operations: int
    operations_without_cse: int
    operations_by_kind: dict
    eval_time_compiled_s: float | None
    eval_time_python_s: float | None
    inputs_used: tuple
    derivatives_needed: tuple
    model_knowledge: tuple
    parameters_used: tuple

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dictionary with the keys of the module docstring."""
        out = dataclasses.asdict(self)
        for key in ("inputs_used", "derivatives_needed", "model_knowledge",
                    "parameters_used"):
            out[key] = list(out[key])
        return out


def control_expressions(form):
    """Symbolic commands and state rates of ``form``.

    Returns
    -------
    symbols : dict of str to sympy.Symbol
        ``t`` and every state and input.
    expressions : list of sympy.Expr
        The :attr:`~ControllerForm.control_outputs`, then the state rates.
    parameters_used : tuple of str
        Parameter names read during the evaluation, in first-read order.
    """
    symbols = {"t": sp.Symbol("t", real=True)}
    for label in form.states + form.inputs:
        if label in symbols:
            raise ValueError(f"ControllerForm {form.name!r}: signal name {label!r} is "
                             "used twice (states and inputs must be distinct)")
        symbols[label] = sp.Symbol(label, real=True)
    recorder = _RecordingMapping(form.params)
    rates, outs = form.evaluate(symbols["t"], [symbols[k] for k in form.states],
                                [symbols[k] for k in form.inputs], recorder, SYMBOLIC)
    if len(rates) != len(form.states):
        raise ValueError(f"ControllerForm {form.name!r}: evaluate returned {len(rates)} "
                         f"rates for {len(form.states)} states")
    exprs = [sp.sympify(outs[k]) for k in form.control_outputs]
    exprs += [sp.sympify(r) for r in rates]
    return symbols, exprs, tuple(recorder.read)


def measure_complexity(form: ControllerForm, *, timing: bool = True,
                       timing_calls: int = 20000) -> Complexity:
    """Complexity figures of one block (module docstring).

    Parameters
    ----------
    form : ControllerForm
    timing : bool, optional
        Measure ``eval_time_compiled_s`` and ``eval_time_python_s`` (needs
        ``form.sample_point``); otherwise both are ``None``.
    timing_calls : int, optional
        Evaluations per compiled timing repeat (> 0).

    Returns
    -------
    Complexity
    """
    if not isinstance(timing_calls, int) or timing_calls <= 0:
        raise ValueError(f"timing_calls = {timing_calls!r} must be a positive integer")
    symbols, exprs, used = control_expressions(form)
    replacements, reduced = sp.cse(exprs)
    parts = [e for _, e in replacements] + list(reduced)
    operations = int(sum(sp.count_ops(e) for e in parts))
    kinds = {}
    for e in parts:
        for kind, n in _ops_by_kind(e).items():
            kinds[kind] = kinds.get(kind, 0) + n
    free = set().union(*(e.free_symbols for e in exprs)) if exprs else set()
    inputs_used = tuple(k for k in form.inputs if symbols[k] in free)
    compiled = python = None
    if timing:
        if form.sample_point is None:
            raise ValueError(f"ControllerForm {form.name!r}: timing=True needs a "
                             "sample_point (t, states and inputs)")
        compiled = _time_compiled(form, symbols, exprs, timing_calls)
        python = _time_python(form)
    return Complexity(
        block=form.name, dynamic_order=len(form.states), update_laws=len(form.estimates),
        operations=operations,
        operations_without_cse=int(sum(sp.count_ops(e) for e in exprs)),
        operations_by_kind=dict(sorted(kinds.items())), eval_time_compiled_s=compiled,
        eval_time_python_s=python, inputs_used=inputs_used,
        derivatives_needed=form.derivatives_needed, model_knowledge=form.model_knowledge,
        parameters_used=used)


def sum_complexities(items: Iterable[Complexity]) -> dict[str, Any]:
    """Totals over the blocks of one controller, as a JSON-ready dictionary.

    Counts and times add; the signal lists are merged without repeats.
    """
    items = list(items)
    if not items:
        raise ValueError("sum_complexities needs at least one Complexity")
    out = {"blocks": [c.block for c in items]}
    for key in ("dynamic_order", "update_laws", "operations", "operations_without_cse"):
        out[key] = int(sum(getattr(c, key) for c in items))
    for key in ("eval_time_compiled_s", "eval_time_python_s"):
        values = [getattr(c, key) for c in items]
        out[key] = None if any(v is None for v in values) else float(sum(values))
    kinds = {}
    for c in items:
        for kind, n in c.operations_by_kind.items():
            kinds[kind] = kinds.get(kind, 0) + n
    out["operations_by_kind"] = dict(sorted(kinds.items()))
    for key in ("inputs_used", "derivatives_needed", "model_knowledge", "parameters_used"):
        merged = []
        for c in items:
            merged.extend(v for v in getattr(c, key) if v not in merged)
        out[key] = merged
    return out


class _RecordingMapping(Mapping):
    """A read-only view of a mapping that remembers which keys were read."""

    def __init__(self, data):
        self._data = data
        self.read = []

    def __getitem__(self, key):
        value = self._data[key]
        if key not in self.read:
            self.read.append(key)
        return value

    def __iter__(self):
        return iter(self._data)

    def __len__(self):
        return len(self._data)


def _ops_by_kind(expr):
    visual = sp.count_ops(expr, visual=True)
    out = {}
    for term in sp.Add.make_args(visual):
        coeff, rest = term.as_coeff_Mul()
        if rest == 1 or coeff == 0:
            continue
        out[str(rest)] = out.get(str(rest), 0) + int(coeff)
    return out


def _sample_arrays(form):
    point = form.sample_point
    missing = [k for k in ("t",) + form.states + form.inputs if k not in point]
    if missing:
        raise ValueError(f"ControllerForm {form.name!r}: sample_point lacks {missing}")
    t = float(point["t"])
    x = [float(point[k]) for k in form.states]
    u = [float(point[k]) for k in form.inputs]
    return t, x, u


def _time_compiled(form, symbols, exprs, calls):
    import numba

    args = [symbols["t"]] + [symbols[k] for k in form.states + form.inputs]
    func = sp.lambdify(args, tuple(exprs), modules="math", cse=True)
    kernel = numba.njit(func)
    n_args, n_out = len(args), len(exprs)
    call = ", ".join(f"row[{i}]" for i in range(n_args))
    acc = " + ".join(f"r[{i}]" for i in range(n_out)) if n_out else "0.0"
    source = (
        "def loop(data, n):\n"
        "    total = 0.0\n"
        "    for k in range(n):\n"
        "        row = data[k % data.shape[0]]\n"
        f"        r = kernel({call})\n"
        f"        total += {acc}\n"
        "    return total\n")
    scope = {"kernel": kernel}
    exec(source, scope)
    loop = numba.njit(scope["loop"])
    t, x, u = _sample_arrays(form)
    base = np.array([t] + x + u, dtype=float)
    # Eight nearby points (relative 1e-6) so that no result can be hoisted out of
    # the loop; every point stays inside the law's domain.
    rng = np.random.default_rng(0)
    data = base * (1.0 + 1e-6 * rng.standard_normal((8, base.size)))
    loop(data, 10)
    best = math.inf
    for _ in range(_TIMING_REPEATS):
        start = time.perf_counter()
        loop(data, calls)
        best = min(best, time.perf_counter() - start)
    return best / calls


def _time_python(form):
    t, x, u = _sample_arrays(form)
    calls = 200
    best = math.inf
    for _ in range(_TIMING_REPEATS):
        start = time.perf_counter()
        for _ in range(calls):
            form.evaluate(t, x, u, form.params, NUMERIC)
        best = min(best, time.perf_counter() - start)
    return best / calls
