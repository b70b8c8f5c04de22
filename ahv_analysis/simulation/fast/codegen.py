"""Code generation and cache of the fast path: assignments to compiled straight-line code.

See :mod:`ahv_analysis.simulation.fast` for how the code is generated and cached.
"""

import dataclasses
import hashlib
import time
from pathlib import Path
from typing import Any

import numba
import sympy as sp
from sympy.printing.pycode import PythonCodePrinter

from ahv_analysis.simulation.fast.cache import (atomic_write, cache_dir, import_module,
                                               intact, seal)
from ahv_analysis.simulation.fast.rodas import solver_source

__all__ = ["cache_dir", "Signals", "Equations", "dependency_order", "generated_module",
           "import_module"]

_CODEGEN_VERSION = "2"
# Lines per compiled part of a generated function (see _function).
_PART_LINES = 250


# -------------------------------------------------------------------------------------
# Equations: the block diagram as a list of assignments


@dataclasses.dataclass
class Equations:
    """The closed loop as ordered assignments ``symbol = expression``.

    ``assignments`` are in dependency order; ``derivatives`` and ``outputs`` are the
    symbols (or expressions of states) giving ``dx/dt`` and each output.
    """

    t: sp.Symbol
    states: tuple
    params: dict
    assignments: list
    derivatives: tuple
    outputs: tuple
    watched: tuple
    param_names: tuple
    state_labels: tuple
    output_labels: tuple


class Signals:
    """Collects one assignment per signal: a fresh symbol for every named result.

    The arguments of ``Min``/``Max``/``Abs`` and the sides of the conditions of a
    ``Piecewise`` become signals of their own (``s_h<k>``), so that every branch
    condition compares symbols: sympy then builds and differentiates the branches
    at once (on nested expressions its ``Piecewise`` folding runs ``simplify``), and
    ``d|a|/da`` is ``sign(a)`` (on an expression such as ``tan(u)``, whose realness
    sympy cannot decide, it is ``tan(u) d tan(u) / |tan(u)|``: 0/0 at 0).
    """

    def __init__(self):
        self.assignments = []
        self.names = set()
        self.hoisted = 0
        # Each expression is defined once: a signal whose expression another signal
        # already has is that signal (the formulations compute some quantities in
        # more than one place; each copy would be compiled with its gradient).
        self.by_expr = {}

    def _hoist(self, expr):
        if expr.is_Symbol or expr.is_Number:
            return expr
        self.hoisted += 1
        return self.define(f"h{self.hoisted}", expr)

    def _branch_arguments(self, expr):
        def minmax(e):
            return e.func(*[self._hoist(a) for a in e.args])

        def piecewise(e):
            pairs = []
            for branch, cond in e.args:
                if isinstance(cond, sp.core.relational.Relational):
                    cond = cond.func(self._hoist(cond.lhs), self._hoist(cond.rhs))
                elif cond is not sp.true:
                    cond = cond.replace(
                        lambda c: isinstance(c, sp.core.relational.Relational),
                        lambda c: c.func(self._hoist(c.lhs), self._hoist(c.rhs)))
                pairs.append((branch, cond))
            return sp.Piecewise(*pairs)

        expr = expr.replace(lambda e: isinstance(e, (sp.Min, sp.Max, sp.Abs)), minmax)
        return expr.replace(lambda e: isinstance(e, sp.Piecewise), piecewise)

    def define(self, name, expr):
        expr = sp.sympify(expr)
        if expr.is_Symbol or expr.is_Number:
            return expr
        expr = self._branch_arguments(expr)
        symbol = sp.Symbol(f"s_{name}", real=True)
        if symbol.name in self.names:
            raise RuntimeError(f"signal {name!r} defined twice in the generated closed loop")
        self.names.add(symbol.name)
        if expr in self.by_expr:
            return self.by_expr[expr]
        self.by_expr[expr] = symbol
        self.assignments.append((symbol, expr))
        return symbol

    def assign(self, symbol, expr):
        """Define the given ``symbol`` as ``expr`` (a block output's placeholder)."""
        if symbol.name in self.names:
            raise RuntimeError(f"signal {symbol.name!r} defined twice in the generated "
                               "closed loop")
        self.names.add(symbol.name)
        expr = self._branch_arguments(sp.sympify(expr))
        self.assignments.append((symbol, self.by_expr.get(expr, expr)))
        self.by_expr.setdefault(expr, symbol)
        return symbol


def dependency_order(assignments):
    """Assignments sorted so that every symbol is defined before it is used."""
    defined = {s: e for s, e in assignments}
    done, order = set(), []

    def visit(symbol, path):
        if symbol in done:
            return
        if symbol in path:
            raise RuntimeError(f"algebraic loop through {symbol} in the closed loop")
        path.add(symbol)
        for dep in sorted(defined[symbol].free_symbols & defined.keys(), key=str):
            visit(dep, path)
        path.discard(symbol)
        done.add(symbol)
        order.append((symbol, defined[symbol]))

    for symbol, _ in assignments:
        visit(symbol, set())
    return order


# -------------------------------------------------------------------------------------
# Code generation


def generated_module(eqs: Equations, timings: dict[str, Any] | None = None, *,
                     rewrite: bool = False) -> Path:
    """Path of the generated module of ``eqs``, writing it when it is not cached.

    ``timings``: see :func:`_module_source` (left untouched when the module is cached).
    A cached module that fails its seal (:func:`~ahv_analysis.simulation.fast.cache.intact`),
    or any with ``rewrite`` (one that did not import), is written again.
    """
    digest = hashlib.sha256()
    for part in (_CODEGEN_VERSION, sp.__version__, numba.__version__,
                 repr(eqs.param_names), repr(eqs.state_labels), repr(eqs.output_labels),
                 solver_source()):
        digest.update(part.encode())
    for symbol, expr in eqs.assignments:
        digest.update(f"{symbol.name}={sp.srepr(expr)}\n".encode())
    for expr in eqs.derivatives + eqs.outputs + eqs.watched:
        digest.update(sp.srepr(expr).encode())
    folder = cache_dir()
    path = folder / f"closed_loop_{digest.hexdigest()[:20]}.py"
    if rewrite or not path.is_file() or not intact(path):
        folder.mkdir(parents=True, exist_ok=True)
        atomic_write(path, seal(_module_source(eqs, timings)))
    return path


def _module_source(eqs, timings=None):
    """Source text of the generated module (values, Jacobian, outputs, solver).

    ``timings``, a dict, receives ``derivatives_s`` (the chain rule) and ``codegen_s``
    (common subexpressions and printing) [s] (``benchmarks/bench_compile.py``).
    """
    start = time.perf_counter()
    n = len(eqs.states)
    index = {x: i for i, x in enumerate(eqs.states)}
    index[eqs.t] = n
    grads = _forward_gradients(eqs.assignments, index)
    jac_targets = [(f"dx[{i}]", e) for i, e in enumerate(eqs.derivatives)]
    for i, expr in enumerate(eqs.derivatives):
        row = _chain_rule(expr, index, grads)
        # structural zeros are not written one by one: the arrays are zeroed first
        jac_targets += [(f"jac[{i}, {j}]", row[j]) for j in range(n) if j in row]
        if n in row:
            jac_targets.append((f"dt[{i}]", row[n]))
    derived = time.perf_counter()
    lines = [
        '"""Generated by ahv_analysis.simulation.fast: do not edit (see its docstring)."""',
        "import math", "", "import numpy as np", "from numba import njit", "",
        "_JIT = njit(cache=True, error_model='numpy', nogil=True)", "",
    ]
    lines += _function("rhs", ("dx",), eqs, {},
                       [(f"dx[{i}]", e) for i, e in enumerate(eqs.derivatives)])
    lines += _function("jac", ("dx", "jac", "dt"), eqs, grads, jac_targets,
                       prelude=("    jac[:, :] = 0.0", "    dt[:] = 0.0"))
    lines += _function("outputs", ("y",), eqs, {},
                       [(f"y[{i}]", e) for i, e in enumerate(eqs.outputs)])
    lines += _function("watch", ("y",), eqs, {},
                       [(f"y[{i}]", e) for i, e in enumerate(eqs.watched)])
    lines += ["@_JIT", "def outputs_many(ts, xs, p, ys):",
              "    for k in range(ts.size):", "        outputs(ts[k], xs[k], p, ys[k])", "", ""]
    if timings is not None:
        timings["derivatives_s"] = derived - start
        timings["codegen_s"] = time.perf_counter() - derived
    return "\n".join(lines) + solver_source() + "\n"


def _piecewise(expr):
    """``Min``/``Max`` as ``Piecewise`` (their derivatives would be ``Heaviside``)."""
    return expr.replace(lambda e: isinstance(e, (sp.Min, sp.Max)),
                        lambda e: e.rewrite(sp.Piecewise))


def _chain_rule(expr, index, grads):
    """``{column: expression}``: the nonzero entries of the gradient of ``expr``.

    Columns are the states and, last, time; ``grads`` gives the gradient symbols of
    the signals (:func:`_forward_gradients`).
    """
    pw = _piecewise(expr)
    entries = {}
    for a in sorted(expr.free_symbols, key=str):
        if a in index:
            sources = {index[a]: sp.Integer(1)}
        elif a in grads:
            sources = grads[a][1]
        else:
            continue
        d = sp.diff(pw, a)
        if d == 0:
            continue
        for j, g in sources.items():
            entries[j] = entries.get(j, 0) + d * g
    return {j: e for j, e in entries.items() if e != 0}


def _forward_gradients(assignments, index):
    """``{signal: (definitions, {column: gradient symbol})}``, assignment by assignment.

    Each gradient entry of a signal is a new assignment
    ``g = sum_a (d expr / d a) * (d a / d column)`` over the arguments ``a`` of its
    expression (:func:`_chain_rule`); structurally zero entries are left out.
    """
    grads = {}
    for symbol, expr in assignments:
        entries = _chain_rule(expr, index, grads)
        defs = [(sp.Symbol(f"g_{symbol.name}_{j}", real=True), entries[j])
                for j in sorted(entries)]
        grads[symbol] = (defs, {j: g for j, (g, _) in zip(sorted(entries), defs)})
    return grads


def _function(name, out_args, eqs, grads, targets, prelude=()):
    """Source lines of a generated function ``name(t, x, p, *out_args)``.

    ``prelude``: lines run first (zeroing the outputs that ``targets`` leave out).

    Only the assignments (and gradient assignments) that ``targets`` need are
    emitted, in dependency order, all reduced by one ``sympy.cse``; each target comes
    right after the last definition it reads.  Long bodies are split into parts of
    about :data:`_PART_LINES` lines that pass their results through a work array: the
    compile time grows faster than linearly with the size of a function (the Jacobian
    in one 3500-line function took 45 s to compile, in parts of 250 lines 21 s; parts
    of 100 lines gave no further gain), and the parts compile in parallel processes
    (:mod:`ahv_analysis.simulation.fast.compiler`).
    """
    printer = PythonCodePrinter({"fully_qualified_modules": True, "standard": "python3"})
    definition = {}
    for symbol, expr in eqs.assignments:
        definition[symbol] = expr
        for g_sym, g_expr in grads.get(symbol, ((), {}))[0]:
            definition[g_sym] = g_expr
    need, stack = set(), [s for _, e in targets for s in sp.sympify(e).free_symbols]
    while stack:
        s = stack.pop()
        if s in need or s not in definition:
            continue
        need.add(s)
        stack.extend(definition[s].free_symbols)

    pairs = []
    for symbol, _ in eqs.assignments:
        if symbol in need:
            pairs.append((symbol.name, definition[symbol]))
        pairs += [(g.name, e) for g, e in grads.get(symbol, ((), {}))[0] if g in need]
    # Each target right after the last definition it reads: it then lands in the part
    # that computes its arguments, which need not cross to a later part (the work
    # array's loads and stores are compiled too).
    position = {sp.Symbol(name, real=True): k for k, (name, _) in enumerate(pairs)}
    placed_at = [(max((position.get(a, -1) for a in sp.sympify(e).free_symbols),
                      default=-1), k) for k, (_, e) in enumerate(targets)]
    order = sorted(range(len(pairs) + len(targets)),
                   key=lambda i: (i, -1) if i < len(pairs) else placed_at[i - len(pairs)])
    pairs = [pairs[i] if i < len(pairs) else targets[i - len(pairs)] for i in order]
    # One sympy.cse over the whole function: a subexpression is computed once however
    # many signals, gradients and targets share it.  Each replacement is placed just
    # before the first line that uses it (its own symbols are defined by then: it is a
    # part of that line's expression, whose arguments come earlier).
    reps, reduced = sp.cse([e for _, e in pairs], symbols=sp.numbered_symbols("w_"),
                           order="none")
    rep_expr = dict(reps)
    groups, placed = [], set()  # (code lines, names defined, names used)

    def place(expr):
        for s in sorted(expr.free_symbols, key=str):
            if s in rep_expr and s not in placed:
                placed.add(s)
                place(rep_expr[s])
                groups.append(([f"    {s.name} = {printer.doprint(rep_expr[s])}"], {s.name},
                               {f.name for f in rep_expr[s].free_symbols}))

    for (target, _), expr in zip(pairs, reduced):
        expr = sp.sympify(expr)
        place(expr)
        groups.append(([f"    {target} = {printer.doprint(expr)}"], {target},
                       {f.name for f in expr.free_symbols}))

    parts, size = [[]], 0
    for group in groups:
        if size > _PART_LINES:
            parts.append([])
            size = 0
        parts[-1].append(group)
        size += len(group[0])
    loads = {x.name: f"x[{i}]" for i, x in enumerate(eqs.states)}
    loads.update({eqs.params[k].name: f"p[{i}]" for i, k in enumerate(eqs.param_names)})
    args = ", ".join(("t", "x", "p") + tuple(out_args))
    if len(parts) == 1:
        lines = _part_lines(name, args, parts[0], loads, {}, set())
        return lines[:2] + list(prelude) + lines[2:]
    defined_in = {}
    for k, part in enumerate(parts):
        for _, defined, _ in part:
            for s in defined:
                defined_in[s] = k
    crossing = sorted({s for k, part in enumerate(parts) for _, _, used in part
                       for s in used if defined_in.get(s, k) < k})
    slots = {s: i for i, s in enumerate(crossing)}
    lines = []
    for k, part in enumerate(parts):
        later = {s for part_ in parts[k + 1:] for _, _, used in part_ for s in used}
        lines += _part_lines(f"_{name}_{k}", f"{args}, w", part, loads, slots, later)
    lines += ["@_JIT", f"def {name}({args}):", *prelude,
              f"    w = np.empty({max(1, len(slots))})"]
    lines += [f"    _{name}_{k}({args}, w)" for k in range(len(parts))]
    return lines + ["", ""]


def _part_lines(name, args, groups, loads, slots, later):
    """One compiled function of :func:`_function`: loads, the groups, stores."""
    defined = set().union(*(d for _, d, _ in groups))
    used = set().union(*(u for _, _, u in groups))
    lines = ["@_JIT", f"def {name}({args}):"]
    if not groups:
        lines.append("    pass")
    for s in sorted(used - defined):
        if s in loads:
            lines.append(f"    {s} = {loads[s]}")
        elif s in slots:
            lines.append(f"    {s} = w[{slots[s]}]")
    for code, _, _ in groups:
        lines += code
    lines += [f"    w[{slots[s]}] = {s}" for s in sorted(defined & later)]
    return lines + ["", ""]

