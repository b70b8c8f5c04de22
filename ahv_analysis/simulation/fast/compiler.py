"""Compiling a generated module: numba's machine code for every entry point, in parallel.

A generated module (:mod:`ahv_analysis.simulation.fast.codegen`) defines its functions
with numba's ``njit(cache=True)``: numba compiles a function at its first call and
keeps the machine code in the cache folder.  :func:`compile_module` compiles them all
at once instead, so that the time is spent, and said, where the closed loop is built:

1. the *parts* of the long generated functions (``_jac_0``, ``_jac_1``, ...,
   ``_rhs_0``, ...: about 250 lines each, see
   :func:`~ahv_analysis.simulation.fast.codegen.generated_module`) are compiled by
   child processes, as many as this process may use cores, each writing its machine
   code to numba's cache;
2. this process then compiles the entry points (``rhs``, ``jac``, ``outputs``,
   ``watch``, ``outputs_many``, ``integrate``, ``dense_many``) for the argument types
   :class:`~ahv_analysis.simulation.fast.system.FastSystem` passes: the parts load
   from the cache, what is left is the solver and the linking.

Interruption: the children ignore SIGINT (a Ctrl-C at a terminal reaches the whole
process group); the parent, interrupted (SIGINT, or SIGTERM turned into an exception
by the command line), terminates them and re-raises.  numba writes each cache file
under a temporary name and renames it, so an interrupted compile leaves no entry that
a later process would read half-written; the next process compiles what is missing.
"""

from __future__ import annotations

import os
import re
import signal
import time
from pathlib import Path

from ahv_analysis.simulation.fast.cache import import_module

__all__ = ["ENTRY_POINTS", "compile_module", "entry_signatures", "machine_code_cached",
           "machine_code_folder", "part_functions", "usable_cores"]

ENTRY_POINTS = ("rhs", "jac", "outputs", "watch", "outputs_many", "integrate",
                "dense_many")
# The longest wait for the child processes [s]: a compile that has not ended by then
# (a machine overloaded beyond use) is an error, not a wait without end.
COMPILE_DEADLINE_S = 3600.0
_PART = re.compile(r"^def (_(rhs|jac|outputs|watch)_\d+)\(", re.MULTILINE)


def entry_signatures():
    """numba signatures of the entry points, as :class:`FastSystem` calls them."""
    from numba import types as nt

    f8, i8 = nt.float64, nt.int64
    v, m = nt.float64[::1], nt.float64[:, ::1]
    return {"rhs": (f8, v, v, v), "jac": (f8, v, v, v, m, v), "outputs": (f8, v, v, v),
            "watch": (f8, v, v, v), "outputs_many": (v, m, v, m),
            "integrate": (v, v, v, f8, f8, f8, i8, f8, nt.int64[::1]),
            "dense_many": (m, v, m)}


def part_functions(source):
    """``[(name, entry point, lines)]``: the parts of the generated functions in ``source``."""
    starts = [(m.start(), m.group(1), m.group(2)) for m in _PART.finditer(source)]
    out = []
    for k, (pos, name, entry) in enumerate(starts):
        end = starts[k + 1][0] if k + 1 < len(starts) else len(source)
        out.append((name, entry, source.count("\n", pos, end)))
    return out


def _part_signature(entry):
    from numba import types as nt

    return entry_signatures()[entry] + (nt.float64[::1],)


def usable_cores():
    """Cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def machine_code_folder(module, path):
    """Where numba keeps the machine code of the generated module at ``path``."""
    for name in ENTRY_POINTS:
        folder = getattr(getattr(getattr(module, name, None), "_cache", None),
                         "_cache_path", None)
        if folder:
            return Path(folder)
    return Path(path).parent / "__pycache__"


def machine_code_cached(module, path):
    """Whether numba's cache holds machine code of every entry point of a module.

    One index file per entry point (``<stem>.<function>-<line>.py<ver>.nbi``); it
    may still be for another CPU or source, and numba then compiles again.
    """
    path = Path(path)
    folder = machine_code_folder(module, path)
    return folder.is_dir() and all(any(folder.glob(f"{path.stem}.{name}-*.nbi"))
                                   for name in ENTRY_POINTS)


def _compile_parts(path, names):
    """Child process: compile the part functions ``names`` of the module at ``path``."""
    module = import_module(Path(path))
    times = {}
    for name, entry in names:
        start = time.perf_counter()
        getattr(module, name).compile(_part_signature(entry))
        times[name] = time.perf_counter() - start
    return times


def _ignore_sigint():
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _groups(parts, n):
    """``parts`` in ``n`` groups of about equal lines (longest first, to the lightest)."""
    groups = [[] for _ in range(n)]
    load = [0] * n
    for name, entry, lines in sorted(parts, key=lambda p: -p[2]):
        k = load.index(min(load))
        groups[k].append((name, entry))
        load[k] += lines
    return [g for g in groups if g]


def compile_module(path, *, processes=None, steps=None, timings=None):
    """Compile every function of the generated module at ``path`` and import it.

    Parameters
    ----------
    path : pathlib.Path
        The generated module (``closed_loop_<hash>.py``).
    processes : int, optional
        Child processes compiling the parts (default: the usable cores, at most the
        number of parts; ``1`` compiles everything in this process).
    steps : ahv_analysis.progress.Steps, optional
        Told the step running (the progress line).
    timings : dict, optional
        Receives ``numba_parts_s`` (the children's wall time), ``numba_parts_cpu_s``
        (the sum of their compile times), ``numba_<entry point>_s`` [s] and
        ``processes``.

    Returns
    -------
    module
    """
    source = Path(path).read_text()
    parts = part_functions(source)
    n = usable_cores() if processes is None else int(processes)
    n = max(1, min(n, len(parts)))
    timings = {} if timings is None else timings
    timings["processes"] = n if n > 1 else 0
    if n > 1:
        if steps is not None:
            steps.step(f"machine code of {len(parts)} parts in {n} processes")
        start = time.perf_counter()
        per_part = _run_children(path, _groups(parts, n))
        timings["numba_parts_s"] = time.perf_counter() - start
        timings["numba_parts_cpu_s"] = sum(per_part.values())
    module = import_module(Path(path))
    for name, signature in entry_signatures().items():
        if steps is not None:
            steps.step(f"machine code of {name}")
        start = time.perf_counter()
        getattr(module, name).compile(signature)
        timings[f"numba_{name}_s"] = time.perf_counter() - start
    return module


def _run_children(path, groups):
    import multiprocessing

    context = multiprocessing.get_context("spawn")
    pool = context.Pool(len(groups), initializer=_ignore_sigint)
    try:
        pending = pool.map_async(_compile_parts_star, [(str(path), g) for g in groups])
        results = pending.get(timeout=COMPILE_DEADLINE_S)
    except BaseException:
        pool.terminate()
        pool.join()
        raise
    pool.close()
    pool.join()
    return {k: v for r in results for k, v in r.items()}


def _compile_parts_star(args):
    return _compile_parts(*args)
