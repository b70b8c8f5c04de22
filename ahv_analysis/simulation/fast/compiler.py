"""Compiling a generated module: numba's machine code for every entry point, in parallel.

A generated module (:mod:`ahv_analysis.simulation.fast.codegen`) defines its functions
with numba's ``njit(cache=True)``: numba compiles a function at its first call and
keeps the machine code in the cache folder.  :func:`compile_module` compiles them all
at once instead, so that the time is spent, and said, where the closed loop is built:

1. the *parts* of the long generated functions (``_jac_0``, ``_jac_1``, ...,
   ``_rhs_0``, ...: about 250 lines each, see
   :func:`~ahv_analysis.simulation.fast.codegen.generated_module`) and the solver's
   helpers are compiled by child processes, as many as this process may use cores,
   each writing its machine code to numba's cache;
2. the same children then compile the entry points for the argument types
   :class:`~ahv_analysis.simulation.fast.system.FastSystem` passes, in two groups
   (``rhs``, ``jac``, ``watch`` and the solver ``integrate``; ``outputs``,
   ``outputs_many``, ``dense_many``): the parts load from the cache, what is left is
   the solver and the linking;
3. this process loads the machine code of the entry points (a fraction of a second).

Interruption: the children run in a session of their own (a Ctrl-C at a terminal
reaches this process only); this process, interrupted while it waits for them
(SIGINT, or SIGTERM turned into an exception by the command line), terminates them
and re-raises, so the command stops with its usual message and status.  While this
process loads the machine code, the two signals are held and delivered when it is
done.  numba writes each cache file under a temporary name and renames it, so an
interrupted compile leaves no entry that a later process would read half-written; the
next process compiles what is missing.
"""

from __future__ import annotations

import os
import re
import signal
import sys
import time
import types
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from ahv_analysis.progress import Steps

# Only the standard library at the top: a child process runs this file as a script
# (``python compiler.py``), importing numba and the generated module but nothing of
# the package (which would cost it a second of imports).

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


def machine_code_cached(module: types.ModuleType, path: str | os.PathLike[str]) -> bool:
    """Whether numba's cache holds machine code of every entry point of a module.

    One index file per entry point (``<stem>.<function>-<line>.py<ver>.nbi``); it
    may still be for another CPU or source, and numba then compiles again.
    """
    path = Path(path)
    folder = machine_code_folder(module, path)
    return folder.is_dir() and all(any(folder.glob(f"{path.stem}.{name}-*.nbi"))
                                   for name in ENTRY_POINTS)


def _helper_signatures():
    """numba signatures of the solver's helpers that call no generated function."""
    from numba import types as nt

    f8, i8 = nt.float64, nt.int64
    v, m, iv = nt.float64[::1], nt.float64[:, ::1], nt.int64[::1]
    return {"_lu_factor": (m, iv), "_lu_solve": (m, iv, v), "_dense": (f8, v, v, m, v),
            "_grow": (m, i8)}


def _compile_functions(module, names):
    """Compile the functions ``[(name, kind)]`` of a generated module.

    ``kind`` is the entry point a part belongs to (``"jac"`` for ``_jac_3``), the
    name itself for an entry point, ``"helper"`` for a solver helper.
    """
    signatures = entry_signatures()
    times = {}
    for name, kind in names:
        start = time.perf_counter()
        if kind == "helper":
            sig = _helper_signatures()[name]
        else:
            sig = signatures[name] if name == kind else _part_signature(kind)
        getattr(module, name).compile(sig)
        times[name] = time.perf_counter() - start
    return times


def _groups(parts, n):
    """``parts`` in ``n`` groups of about equal lines (longest first, to the lightest).

    The solver's helpers that call no generated function go to the lightest group.
    """
    groups = [[] for _ in range(n)]
    load = [0] * n
    for name, entry, lines in sorted(parts, key=lambda p: -p[2]):
        k = load.index(min(load))
        groups[k].append((name, entry))
        load[k] += lines
    groups[load.index(min(load))] += [(name, "helper") for name in _helper_signatures()]
    return [g for g in groups if g]


# The entry points compiled in the second round, in two independent groups: the
# solver with what it calls, and the outputs with the dense output.
_SECOND_ROUND = (("rhs", "jac", "watch", "integrate"),
                 ("outputs", "outputs_many", "dense_many"))


def compile_module(path: Path, *, processes: int | None = None, steps: Steps | None = None,
                   timings: dict[str, Any] | None = None) -> types.ModuleType:
    """Compile every function of the generated module at ``path`` and import it.

    With child processes (the default on more than one core) the parts are compiled
    first, then the entry points in two groups (the solver and what it calls; the
    outputs); this process then loads their machine code from the cache.  With
    ``processes=1`` this process compiles everything itself.

    Parameters
    ----------
    path : pathlib.Path
        The generated module (``closed_loop_<hash>.py``).
    processes : int, optional
        Child processes (default: the usable cores, at most the number of parts;
        ``1``: none).
    steps : ahv_analysis.progress.Steps, optional
        Told the step running (the progress line).
    timings : dict, optional
        Receives ``processes`` (0: none), ``numba_parts_s`` (the children's wall time
        on the parts), ``numba_parts_cpu_s`` (the sum of their compile times),
        ``numba_entry_points_s`` (the children's wall time on the entry points) and
        ``numba_<entry point>_s`` (its compile time in a child, or here) [s].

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
        rounds = [_groups(parts, n), [[(name, name) for name in group]
                                      for group in _SECOND_ROUND]]
        ended = []

        def next_round():
            ended.append(time.perf_counter())
            if steps is not None and len(ended) == 2:
                steps.step("machine code of the solver and the outputs")

        next_round()
        per_part, per_entry = _compile_in_children(path, rounds, next_round)
        timings["numba_parts_s"] = ended[1] - ended[0]
        timings["numba_parts_cpu_s"] = sum(per_part.values())
        timings["numba_entry_points_s"] = ended[2] - ended[1]
        timings.update({f"numba_{k}_s": v for k, v in per_entry.items()})
        if steps is not None:
            steps.step("loading the machine code")
        # Loaded from the cache the children wrote: a second; a signal arriving then
        # is delivered once the loading is done (numba's compiler does not survive
        # an exception raised inside it).
        with _signals_deferred():
            module = _import(path)
            start = time.perf_counter()
            for name, signature in entry_signatures().items():
                getattr(module, name).compile(signature)
            timings["load_s"] = time.perf_counter() - start
        return module
    module = _import(path)
    for name, signature in entry_signatures().items():
        if steps is not None:
            steps.step(f"machine code of {name}")
        start = time.perf_counter()
        try:
            getattr(module, name).compile(signature)
        except Exception as exc:
            # an interruption inside numba's compiler can surface as another error
            # raised by its clean-up ("no compiled object yet for <Library ...>")
            interrupt = _interrupt_in(exc)
            if interrupt is not None:
                raise interrupt from None
            raise
        timings[f"numba_{name}_s"] = time.perf_counter() - start
    return module


def _import(path):
    from ahv_analysis.simulation.fast.cache import import_module

    return import_module(Path(path))


def _interrupt_in(exc):
    """The ``KeyboardInterrupt`` an exception was raised while handling, if any."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        seen.add(id(exc))
        if isinstance(exc, KeyboardInterrupt):
            return exc
        exc = exc.__context__ or exc.__cause__
    return None


def _compile_in_children(path, rounds, round_ended):
    """Compile ``rounds`` of groups of functions in child processes; their times.

    One child process per group of the largest round, kept for every round (numba's
    first compile in a process costs it a second of set-up): round ``k``'s groups go
    to the first children, and a round starts when the previous one has ended (its
    machine code is in the cache for the next).  ``round_ended()`` is called after
    each round.  The children run in a session of their own; interrupted or failing,
    this process terminates them.

    Returns
    -------
    list of dict
        Per round, the compile time of each function [s].
    """
    import json
    import selectors
    import subprocess
    import tempfile

    from ahv_analysis.simulation.errors import FastPathError

    what = f"compiling {Path(path).name}"
    end = time.monotonic() + COMPILE_DEADLINE_S
    count = max(len(r) for r in rounds)
    errors = [tempfile.TemporaryFile() for _ in range(count)]
    procs = []
    try:
        for err in errors:
            procs.append(subprocess.Popen(
                [sys.executable, str(Path(__file__).resolve()), str(path)],
                stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=err,
                env=_child_env(), start_new_session=True))
        results = []
        for groups in rounds:
            for proc, group in zip(procs, groups):
                proc.stdin.write((json.dumps(group) + "\n").encode())
                proc.stdin.flush()
            times = {}
            for proc, err in zip(procs[:len(groups)], errors):
                line = _read_line(proc, err, end, what, selectors, FastPathError)
                times.update(json.loads(line))
            results.append(times)
            round_ended()
        for proc in procs:
            proc.stdin.close()
        for proc in procs:
            proc.wait(timeout=max(1.0, end - time.monotonic()))
        return results
    finally:
        for proc in procs:
            if proc.poll() is None:
                proc.terminate()
        for proc in procs:
            try:
                proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        for err in errors:
            err.close()


def _read_line(proc, err, end, what, selectors, error):
    """The next line a child writes, waiting at most until ``end`` (monotonic)."""
    with selectors.DefaultSelector() as sel:
        sel.register(proc.stdout, selectors.EVENT_READ)
        while not sel.select(timeout=0.2):
            if proc.poll() is not None:
                break
            if time.monotonic() > end:
                raise error(f"{what} took more than {COMPILE_DEADLINE_S:g} s; stopped "
                            "(is the machine overloaded?)")
    line = proc.stdout.readline()
    if not line:
        proc.wait()
        err.seek(0)
        raise error(f"{what} failed in a child process (status {proc.returncode}):\n"
                    f"{err.read().decode(errors='replace')[-3000:]}")
    return line.decode()


def _child_env():
    """The environment of a child: this package first on its path."""
    return dict(os.environ, PYTHONPATH=os.pathsep.join(
        [str(Path(__file__).resolve().parents[3])]
        + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p]))


def run_children(commands, parallel, *, what, deadline_s=COMPILE_DEADLINE_S):
    """Run the Python ``commands`` (argument lists), at most ``parallel`` at a time.

    Plain child processes (not ``multiprocessing``, which would import the caller's
    main script again in each child), in a session of their own so that a Ctrl-C at a
    terminal reaches only this process; this process terminates them when it is
    interrupted or fails, and waits for them at most ``deadline_s`` seconds in all.

    Yields
    ------
    str
        The standard output of each command, in the order they end.

    Raises
    ------
    FastPathError
        A command failed (its standard error is quoted) or the deadline passed.
    """
    import subprocess

    from ahv_analysis.simulation.errors import FastPathError

    env = _child_env()
    waiting, running = list(commands), []
    end = time.monotonic() + deadline_s
    try:
        while waiting or running:
            while waiting and len(running) < parallel:
                running.append(subprocess.Popen(
                    waiting.pop(0), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                    stdin=subprocess.DEVNULL, env=env, start_new_session=True))
            proc = running[0]
            try:
                out, err = proc.communicate(timeout=0.2)
            except subprocess.TimeoutExpired:
                if time.monotonic() > end:
                    raise FastPathError(f"{what} took more than {deadline_s:g} s; "
                                        "stopped (is the machine overloaded?)") from None
                running.append(running.pop(0))   # look at the next one
                continue
            running.pop(0)
            if proc.returncode != 0:
                raise FastPathError(f"{what} failed in a child process (status "
                                    f"{proc.returncode}):\n{err.decode()[-3000:]}")
            yield out.decode()
    finally:
        for proc in running:
            if proc.poll() is None:
                proc.terminate()
        for proc in running:
            try:
                proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()


class _signals_deferred:
    """SIGINT and SIGTERM held inside the block, then delivered (main thread only)."""

    def __enter__(self):
        import threading

        self.got, self.old = [], {}
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                self.old[sig] = signal.signal(sig, lambda s, f: self.got.append(s))
        return self

    def __exit__(self, *exc):
        for sig, handler in self.old.items():
            signal.signal(sig, handler)
        if self.got:
            signal.raise_signal(self.got[0])


def _load_as_child(path):
    """The generated module at ``path``, imported as the cache does (no package import)."""
    import importlib.util

    spec = importlib.util.spec_from_file_location(f"ahv_fast_{Path(path).stem}", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


if __name__ == "__main__":
    # A child of _compile_in_children: the module's path as argument, then one JSON
    # group of functions a line on stdin, each answered by a JSON line of times.
    import json

    child_module = _load_as_child(sys.argv[1])
    for request in sys.stdin:
        done = _compile_functions(child_module, [tuple(g) for g in json.loads(request)])
        print(json.dumps(done), flush=True)
