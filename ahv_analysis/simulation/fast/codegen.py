"""Code generation and cache of the fast path: assignments to compiled straight-line code.

See :mod:`ahv_analysis.simulation.fast` for how the code is generated and cached.
"""

import dataclasses
import hashlib
import os

import numba
import sympy as sp
from sympy.printing.pycode import PythonCodePrinter

from ahv_analysis.simulation.fast.cache import cache_dir, import_module, intact, seal
from ahv_analysis.simulation.fast.rodas import solver_source

__all__ = ["cache_dir", "Signals", "Equations", "dependency_order", "generated_module",
           "import_module"]

_CODEGEN_VERSION = "1"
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
        self.assignments.append((symbol, expr))
        return symbol

    def assign(self, symbol, expr):
        """Define the given ``symbol`` as ``expr`` (a block output's placeholder)."""
        if symbol.name in self.names:
            raise RuntimeError(f"signal {symbol.name!r} defined twice in the generated "
                               "closed loop")
        self.names.add(symbol.name)
        self.assignments.append((symbol, self._branch_arguments(sp.sympify(expr))))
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


def generated_module(eqs, *, rewrite=False):
    """Path of the generated module of ``eqs``, writing it when it is not cached.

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
        text = seal(_module_source(eqs))
        tmp = path.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text(text)
        os.replace(tmp, path)
    return path


def _module_source(eqs):
    """Source text of the generated module (values, Jacobian, outputs, solver)."""
    n = len(eqs.states)
    index = {x: i for i, x in enumerate(eqs.states)}
    index[eqs.t] = n
    grads = _forward_gradients(eqs.assignments, index)
    jac_targets = [(f"dx[{i}]", e) for i, e in enumerate(eqs.derivatives)]
    for i, expr in enumerate(eqs.derivatives):
        row = _chain_rule(expr, index, grads)
        jac_targets += [(f"jac[{i}, {j}]", row.get(j, sp.Integer(0))) for j in range(n)]
        jac_targets.append((f"dt[{i}]", row.get(n, sp.Integer(0))))
    lines = [
        '"""Generated by ahv_analysis.simulation.fast: do not edit (see its docstring)."""',
        "import math", "", "import numpy as np", "from numba import njit", "",
        "_JIT = njit(cache=True, error_model='numpy', nogil=True)", "",
    ]
    lines += _function("rhs", ("dx",), eqs, {},
                       [(f"dx[{i}]", e) for i, e in enumerate(eqs.derivatives)])
    lines += _function("jac", ("dx", "jac", "dt"), eqs, grads, jac_targets)
    lines += _function("outputs", ("y",), eqs, {},
                       [(f"y[{i}]", e) for i, e in enumerate(eqs.outputs)])
    lines += _function("watch", ("y",), eqs, {},
                       [(f"y[{i}]", e) for i, e in enumerate(eqs.watched)])
    lines += ["@_JIT", "def outputs_many(ts, xs, p, ys):",
              "    for k in range(ts.size):", "        outputs(ts[k], xs[k], p, ys[k])", "", ""]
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


def _function(name, out_args, eqs, grads, targets):
    """Source lines of a generated function ``name(t, x, p, *out_args)``.

    Only the assignments (and gradient assignments) that ``targets`` need are
    emitted, in dependency order, each group reduced by ``sympy.cse``.  Long bodies
    are split into parts of about :data:`_PART_LINES` lines that pass their results
    through a work array: the compile time grows faster than linearly with the size
    of a function (the Jacobian in one 3500-line function took 45 s to compile, in
    parts of 250 lines 21 s; parts of 100 lines gave no further gain).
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

    groups = []  # (code lines, names defined, names used)
    counter = [0]

    def emit(pairs):
        tag = counter[0]
        counter[0] += 1
        reps, reduced = sp.cse([e for _, e in pairs],
                               symbols=sp.numbered_symbols(f"w{tag}_"), order="none")
        used = set().union(*(sp.sympify(e).free_symbols for _, e in pairs))
        code = [f"    {r.name} = {printer.doprint(e)}" for r, e in reps]
        code += [f"    {target} = {printer.doprint(r)}" for (target, _), r in zip(pairs, reduced)]
        groups.append((code, {t for t, _ in pairs}, {s.name for s in used}))

    for symbol, _ in eqs.assignments:
        if symbol in need:
            emit([(symbol.name, definition[symbol])])
        gdefs = [(g.name, e) for g, e in grads.get(symbol, ((), {}))[0] if g in need]
        if gdefs:
            emit(gdefs)
    for start in range(0, len(targets), 64):
        emit(targets[start:start + 64])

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
        return _part_lines(name, args, parts[0], loads, {}, set())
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
    lines += ["@_JIT", f"def {name}({args}):", f"    w = np.empty({max(1, len(slots))})"]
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

