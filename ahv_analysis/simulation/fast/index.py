"""Compile-and-cache of closed loops: one :class:`FastSystem` per structure, and its index.

:func:`compile_closed_loop` generates (or finds in the cache) and compiles the module
of an interconnected closed loop, once per structure and process; the cache index
(``index_<hash>.json``, keyed by the structure and a digest of this package's source)
lets another process skip generating the equations.  :func:`fast_system` is the
default blocks' compiled closed loop.
"""

from __future__ import annotations

import functools
import hashlib
import json
import re
import time
import types
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ahv_analysis.controllers.monitor import NORMALIZED_ERRORS
from ahv_analysis.controllers.scenario import paper_scenario
from ahv_analysis.model.aliases import ChokingLike
from ahv_analysis.model.propulsion import ChokingModel
from ahv_analysis.simulation.fast.cache import DamagedModule, cache_dir, import_module
from ahv_analysis.simulation.fast.system import FastSystem

if TYPE_CHECKING:
    import control as ct

    from ahv_analysis.controllers.scenario import Scenario

__all__ = ["fast_system", "compile_closed_loop"]


@functools.lru_cache(maxsize=None)
def fast_system(*, choking: ChokingLike = "rayleigh") -> FastSystem:
    """The compiled closed loop of the default blocks (cached per process).

    Parameters
    ----------
    choking : {"rayleigh", "constant"}, optional
        The thermal-choking model: the assumed Rayleigh / oblique-shock model, or a
        constant limit (the parameter ``choke_const``).

    Returns
    -------
    FastSystem

    Raises
    ------
    ValueError
        Unknown ``choking``.

    Examples
    --------
    >>> from ahv_analysis import fast_system
    >>> fs = fast_system()
    >>> len(fs.state_labels)
    19
    """
    from ahv_analysis.controllers.closedloop import build_closed_loop

    if choking not in ("rayleigh", "constant"):
        raise ValueError(f"choking = {choking!r}: the fast path has 'rayleigh' and "
                         "'constant' (a ChokingTable runs on the reference path only)")
    return compile_closed_loop(build_closed_loop(_template_scenario(choking)).system)


_COMPILED: dict[Any, FastSystem] = {}


def compile_closed_loop(system: ct.InterconnectedSystem, *, monitor: bool = True,
                        progress: bool = True, processes: int | None = None) -> FastSystem:
    """The :class:`FastSystem` of an interconnected closed loop (cached per process).

    The code is generated from ``system`` itself: its blocks' formulations and the
    connection maps of ``control.interconnect``
    (:func:`~ahv_analysis.simulation.fast.wiring.closed_loop_equations`).  Closed loops
    of the same structure (:func:`~ahv_analysis.simulation.fast.wiring.structure_key`)
    share one compiled module; their parameter values differ only in the vector.

    Every function of the module is compiled (or its machine code loaded) here
    (:func:`~ahv_analysis.simulation.fast.compiler.compile_module`); when there is code
    to generate or to compile, a progress line says so
    (:func:`ahv_analysis.progress.progress_steps`: "compiling the closed loop <key>
    once; cached in <folder>").

    Parameters
    ----------
    system : control.InterconnectedSystem
        ``build_closed_loop(...).system``.
    monitor : bool, optional
        Compile the stop rule's watch of the normalized errors the system outputs.
    progress : bool, optional
        Show the progress line of a compile (also off inside
        :func:`ahv_analysis.progress.silenced` or with ``AHV_ANALYSIS_PROGRESS=off``).
    processes : int, optional
        Child processes compiling the long functions' parts (default: the usable
        cores; ``1``: none).

    Raises
    ------
    FastPathError
        A block that cannot be evaluated on symbols (the message names it), or external
        inputs.
    """
    from ahv_analysis.simulation.fast.wiring import structure_key

    key = structure_key(system, monitor=monitor)
    cached = _COMPILED.get(key)
    if cached is not None:
        return cached
    fast = _compile(system, key, monitor, progress=progress, processes=processes)
    _COMPILED[key] = fast
    return fast


def _compile(system: ct.InterconnectedSystem, key: Any, monitor: bool, *,
             progress: bool = True, processes: int | None = None,
             timings: dict[str, Any] | None = None) -> FastSystem:
    """Generate (or find) and compile the module of ``system``: :func:`compile_closed_loop`.

    ``timings`` (a dict) receives the seconds of each phase: ``equations_s``,
    ``derivatives_s``, ``codegen_s`` and those of
    :func:`~ahv_analysis.simulation.fast.compiler.compile_module`
    (``benchmarks/bench_compile.py``).
    """
    from ahv_analysis.progress import progress_steps
    from ahv_analysis.simulation.fast.compiler import compile_module, machine_code_cached

    timings = {} if timings is None else timings
    index = _index_path(system, key)
    entry = _read_index(index)
    folder = cache_dir()
    rewrite = False
    if entry is not None:
        path = folder / f"{entry['module']}.py"
        try:
            cached = machine_code_cached(import_module(path), path)
        except DamagedModule:
            # damaged in the cache (truncated, edited, a disk error): generated again
            entry, cached, rewrite = None, False, True
    if entry is not None:
        if cached:
            # machine code there: loading it takes a fraction of a second, said by nothing
            module = compile_module(path, processes=1, timings=timings)
            timings["compiled"] = False
            return _from_entry(entry, path, module)
        label, steps = entry["module"], ["machine code"]
    else:
        label = (f"{system.name} ({len(system.syslist)} blocks, {system.nstates} "
                 "states)")
        steps = ["equations", "derivatives and code", "machine code"]
    desc = "compiling the closed loop {} once; cached in {}"
    with progress_steps(desc.format(label, folder), steps, enabled=progress) as line:
        if entry is None:
            from ahv_analysis.simulation.fast.codegen import generated_module
            from ahv_analysis.simulation.fast.wiring import closed_loop_equations

            line.step("equations")
            start = time.perf_counter()
            eqs = closed_loop_equations(system, monitor=monitor)
            timings["equations_s"] = time.perf_counter() - start
            line.step("derivatives and code")
            path = generated_module(eqs, timings, rewrite=rewrite)
            try:
                import_module(path)
            except DamagedModule:
                # a module from before seals that no longer imports: written again
                path = generated_module(eqs, timings, rewrite=True)
            line.describe(desc.format(path.stem, folder))
            labels = eqs.output_labels
            watched = tuple(labels.index(nor) for _, nor, *_ in NORMALIZED_ERRORS
                            if monitor and nor in labels)
            choking = system.params.get("choking")
            entry = {"module": path.stem, "state_labels": list(eqs.state_labels),
                     "output_labels": list(labels), "param_names": list(eqs.param_names),
                     "watched": list(watched),
                     "choking": choking.kind if isinstance(choking, ChokingModel) else "none"}
        if machine_code_cached(import_module(path), path):
            # the module was generated before (the index is keyed by this package's
            # source): its machine code is there to load
            module = compile_module(path, processes=1, timings=timings)
            timings["compiled"] = False
            line.summary = "found compiled, loaded"
        else:
            module = compile_module(path, processes=processes, steps=line,
                                    timings=timings)
            timings["compiled"] = True
            line.summary = "compiled"
    fast = _from_entry(entry, path, module)
    if index is not None:
        _write_index(index, fast)
    return fast


def _index_path(system: ct.InterconnectedSystem, key: Any) -> Path | None:
    """Where the cache records which module a structure compiles to (``None``: nowhere).

    Generating the equations takes seconds of sympy; the index lets another process
    skip it.  It is keyed by the structure key and a digest of this package's source,
    so it is kept only when every block is one of the toolkit's own formulations (a
    user's function may call code the structure key does not see).
    """
    for block in system.syslist:
        form = getattr(block, "form", None)
        fn = getattr(form, "evaluate", None)
        while isinstance(fn, functools.partial):
            fn = fn.func
        if not getattr(fn, "__module__", "").startswith("ahv_analysis."):
            return None
    # The numeric ops namespace is a default argument of the formulations, a stateless
    # module-level object whose code the package digest covers; any other object
    # (keyed by its id) is not known to another process.
    text = re.sub(r"\('object', 'NumericOps', \d+\)", "('ops', 'NumericOps')", repr(key))
    if "'object'" in text:
        return None
    digest = hashlib.sha256(text.encode())
    digest.update(_package_digest().encode())
    return cache_dir() / f"index_{digest.hexdigest()[:20]}.json"


@functools.lru_cache(maxsize=1)
def _package_digest() -> str:
    """Digest of every source file of ahv_analysis and of the code generator's versions."""
    import numba
    import sympy

    root = Path(__file__).resolve().parents[2]
    digest = hashlib.sha256(f"{sympy.__version__} {numba.__version__}".encode())
    for path in sorted(root.rglob("*.py")):
        digest.update(str(path.relative_to(root)).encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()


def _read_index(index: Path | None) -> dict[str, Any] | None:
    """The cache index entry of a structure, ``None`` if absent or unusable."""
    if index is None or not index.is_file():
        return None
    try:
        entry = json.loads(index.read_text())
        if not (index.parent / f"{entry['module']}.py").is_file():
            return None
        for name in ("state_labels", "output_labels", "param_names", "watched"):
            if not isinstance(entry[name], list):
                return None
        return entry if isinstance(entry["choking"], str) else None
    except (OSError, ValueError, KeyError, TypeError):
        return None  # an unreadable entry: generate again


def _from_entry(entry: dict[str, Any], path: Path, module: types.ModuleType) -> FastSystem:
    return FastSystem(tuple(entry["state_labels"]), tuple(entry["output_labels"]),
                      tuple(entry["param_names"]), tuple(entry["watched"]),
                      entry["choking"], path, module)


def _write_index(index: Path, fast: FastSystem) -> None:
    from ahv_analysis.simulation.fast.cache import atomic_write

    entry = {"module": Path(fast.source).stem, "state_labels": list(fast.state_labels),
             "output_labels": list(fast.output_labels),
             "param_names": list(fast.param_names), "watched": list(fast.watched),
             "choking": fast.choking}
    atomic_write(index, json.dumps(entry))


def _template_scenario(choking: str) -> Scenario:
    """A scenario whose closed loop has the labels and parameter names of every run."""
    return paper_scenario() if choking == "rayleigh" else paper_scenario(choking="2.0")
