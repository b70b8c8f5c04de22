"""The shipped closed-loop structures, compiled ahead of use (``ahv-analysis warm``).

A structure is what shapes the generated code of a closed loop
(:func:`~ahv_analysis.simulation.fast.wiring.structure_key`): the same blocks, wiring and
parameter names compile to one module whatever the parameter values.  The toolkit's
commands fly these:

==================  =====================================================================
name                closed loop
==================  =====================================================================
``tangent``         the paper's controller, Rayleigh choking model (``reproduce --fast``,
                    ``montecarlo``, ``sensitivity``, ``compare``, ``robustness-map``)
``tangent_const``   the same with a constant choking limit (``--set choking=2.0``)
``log_ppc``         the logarithmic-error PPC baseline (``compare``)
``lqr``             the LQR baseline (``compare``)
``abs``             the adaptive back-stepping baseline (``compare``)
==================  =====================================================================

:func:`warm` compiles them into the cache (:func:`~ahv_analysis.simulation.fast.cache_dir`)
in parallel processes, as many as the usable cores, one structure per process at a time;
a structure already compiled is only loaded.
"""

from __future__ import annotations

import time
from collections.abc import Sequence

__all__ = ["STRUCTURES", "closed_loop_of", "warm"]

STRUCTURES = {
    "tangent": "the paper's controller, Rayleigh choking model",
    "tangent_const": "the paper's controller, constant choking limit (choking = 2.0)",
    "log_ppc": "logarithmic-error PPC baseline",
    "lqr": "decentralised LQR baseline",
    "abs": "adaptive back-stepping baseline",
}
# The longest wait for a structure [s]: beyond it the machine is overloaded past use.
WARM_DEADLINE_S = 3600.0


def closed_loop_of(name):
    """``(ClosedLoop, monitor)`` of the shipped structure ``name`` (the paper's scenario)."""
    from ahv_analysis.baselines.registry import get_controller
    from ahv_analysis.controllers.closedloop import build_closed_loop
    from ahv_analysis.controllers.scenario import paper_scenario

    if name not in STRUCTURES:
        raise ValueError(f"structure {name!r} is unknown; known: {', '.join(STRUCTURES)}")
    scenario = paper_scenario(choking="2.0") if name == "tangent_const" else paper_scenario()
    spec = get_controller("tangent" if name.startswith("tangent") else name)
    return build_closed_loop(scenario, replace=spec.blocks(scenario)), spec.monitored


def _warm_one(name, processes, progress=False):
    """Compile (or load) one structure; its record for :func:`warm`."""
    from ahv_analysis.simulation.fast import index as system
    from ahv_analysis.simulation.fast.wiring import structure_key

    start = time.perf_counter()
    cl, monitor = closed_loop_of(name)
    built = time.perf_counter()
    key = structure_key(cl.system, monitor=monitor)
    timings = {}
    fast = system._COMPILED.get(key)
    if fast is None:
        fast = system._compile(cl.system, key, monitor, progress=progress,
                               processes=processes, timings=timings)
        system._COMPILED[key] = fast
    return {"name": name, "module": fast.source.stem, "build_s": built - start,
            "compile_s": time.perf_counter() - built,
            "compiled": bool(timings.get("compiled", False))}


def warm(names: Sequence[str] | None = None, *, processes: int | None = None,
         progress: bool = True) -> list[dict]:
    """Compile the shipped structures into the cache.

    Parameters
    ----------
    names : sequence of str, optional
        Structures of :data:`STRUCTURES` (default: all).
    processes : int, optional
        Structures compiled at the same time, each in its own process (default: the
        usable cores, at most the number of structures); ``1`` compiles them one
        after the other in this process, each with its parts in parallel
        (:func:`~ahv_analysis.simulation.fast.compiler.compile_module`).
    progress : bool, optional
        One progress line per structure (in this process), or a bar over the
        structures with a line as each ends (in parallel processes).

    Returns
    -------
    list of dict
        Per structure, in the order given: ``name``, ``module`` (the cache key),
        ``build_s`` (the python-control closed loop), ``compile_s`` (generation and
        compilation, or loading) [s], ``compiled`` (``False``: its machine code was in
        the cache already).

    Raises
    ------
    ValueError
        An unknown name or a ``processes`` below 1, before anything is compiled.
    """
    from ahv_analysis.progress import progress_bar, progress_write
    from ahv_analysis.simulation.fast.compiler import usable_cores

    names = list(STRUCTURES) if names is None else list(names)
    unknown = [n for n in names if n not in STRUCTURES]
    if unknown:
        raise ValueError(f"structure {unknown[0]!r} is unknown; known: "
                         f"{', '.join(STRUCTURES)}")
    if processes is not None and (isinstance(processes, bool) or
                                  not isinstance(processes, int) or processes < 1):
        raise ValueError(f"processes = {processes!r} must be an integer >= 1")
    names = list(dict.fromkeys(names))
    n = min(usable_cores() if processes is None else processes, len(names))
    if n <= 1:
        return [_warm_one(name, None, progress) for name in names]
    import json
    import sys

    from ahv_analysis.simulation.fast.cache import cache_dir
    from ahv_analysis.simulation.fast.compiler import run_children

    if progress:
        progress_write(f"warm: compiling or loading {len(names)} closed-loop structures "
                       f"({', '.join(names)}), {n} at a time; cached in {cache_dir()}")
    records = {}
    commands = [[sys.executable, "-m", "ahv_analysis.simulation.fast.warm", name]
                for name in names]
    with progress_bar(total=len(names), desc="warm: structures ready",
                      unit="structure", enabled=progress) as bar:
        for out in run_children(commands, n, what="warm",
                                deadline_s=WARM_DEADLINE_S * len(names)):
            rec = json.loads(out.strip().splitlines()[-1])
            records[rec["name"]] = rec
            bar.update(1)
            if progress:
                progress_write(f"{rec['name']}: {rec['module']} "
                               f"{'compiled' if rec['compiled'] else 'loaded'} in "
                               f"{rec['compile_s']:.1f} s")
    return [records[name] for name in names]


if __name__ == "__main__":   # a child of warm(): one structure, its record as JSON
    import json
    import sys

    print(json.dumps(_warm_one(sys.argv[1], 1)))
