"""The compiled closed loop carried to other processes: a bundle and a Dask worker plugin.

A generated module is a file ``closed_loop_<hash>.py`` of the cache folder
(:func:`~ahv_analysis.simulation.fast.cache.cache_dir`), named by the hash of its
equations, with numba's machine code beside it (``__pycache__``).  A
:class:`ModuleBundle` is that file's text, its cache key (the name), the machine code
files the sending process found, and what a :class:`~ahv_analysis.simulation.fast.system.FastSystem`
needs besides the module (labels, parameter names, watched outputs).  Installing it
(:func:`install`) in a process whose cache does not hold the key writes the source and
the machine code there, so the process

* loads the machine code when it was compiled for the same CPU and numba version (the
  usual case: workers of one machine or of one cluster image), or
* compiles once from the shipped source otherwise (in that worker, at its warm-up),

and never generates the equations from sympy nor builds a python-control system.  A
cache that holds the key already is used as it is.

:class:`ShipModule` is the ``distributed`` worker plugin that installs a bundle on
every worker of a cluster, those that join later included, and runs the compiled
functions once (numba compiles or loads lazily, at the first call), so the first task
finds a warm worker.
"""

import asyncio
import dataclasses
import os
import time
from pathlib import Path

import numpy as np
from distributed import WorkerPlugin

from ahv_analysis.simulation.fast.cache import atomic_write, cache_dir, import_module, intact
from ahv_analysis.simulation.fast.compiler import machine_code_folder
from ahv_analysis.simulation.fast.system import FastSystem

__all__ = ["ModuleBundle", "ShipModule", "bundle", "install", "installed"]

# FastSystem of every bundle installed in this process, by key.
_INSTALLED = {}


@dataclasses.dataclass(frozen=True)
class ModuleBundle:
    """A generated module as plain data, to install in another process.

    Attributes
    ----------
    key : str
        The cache key: the module's file name without ``.py`` (``closed_loop_<hash>``).
    source : str
        The module's text.
    source_mtime_ns : int
        Its modification time [ns]: numba's cache index records the source's time and
        size, so the source is written with this time for the shipped machine code to
        be valid.
    machine_code : dict of str to bytes
        numba's cache files of the module (``<key>.<function>-<line>.py<ver>.nbi``
        and ``.nbc``) by name; empty when the sending process had none.
    state_labels, output_labels, param_names, watched, choking
        As :class:`~ahv_analysis.simulation.fast.system.FastSystem`.
    """

    key: str
    source: str
    source_mtime_ns: int
    machine_code: dict
    state_labels: tuple
    output_labels: tuple
    param_names: tuple
    watched: tuple
    choking: str

    @property
    def nbytes(self):
        """Size of what is shipped [bytes]."""
        return len(self.source.encode()) + sum(len(v) for v in self.machine_code.values())


def bundle(system, *, machine_code=True):
    """The :class:`ModuleBundle` of a compiled closed loop.

    Parameters
    ----------
    system : FastSystem
        From :func:`~ahv_analysis.simulation.fast.system.compile_closed_loop`.
    machine_code : bool, optional
        Include numba's cache files found beside the module (none if this process's
        cache has not compiled it yet).

    Returns
    -------
    ModuleBundle
    """
    path = Path(system.source)
    code = {}
    if machine_code:
        folder = machine_code_folder(system.module, path)
        if folder.is_dir():
            code = {f.name: f.read_bytes() for f in sorted(folder.glob(f"{path.stem}.*"))
                    if f.suffix in (".nbi", ".nbc")}
    return ModuleBundle(path.stem, path.read_text(), path.stat().st_mtime_ns, code,
                        tuple(system.state_labels), tuple(system.output_labels),
                        tuple(system.param_names), tuple(system.watched), system.choking)


def installed(key):
    """The :class:`FastSystem` of a bundle installed in this process (``None`` if not)."""
    return _INSTALLED.get(key)


def install(shipped):
    """Install a bundle in this process's cache and import it (once per process).

    The source and machine code are written (atomically, file by file) only when the
    cache folder does not hold ``<key>.py``; a cache that holds it keeps its own files.

    Parameters
    ----------
    shipped : ModuleBundle

    Returns
    -------
    FastSystem
    """
    cached = _INSTALLED.get(shipped.key)
    if cached is not None:
        return cached
    folder = cache_dir()
    path = folder / f"{shipped.key}.py"
    wrote = not path.is_file() or not intact(path)
    if wrote:
        folder.mkdir(parents=True, exist_ok=True)
        _write(path, shipped.source.encode(), shipped.source_mtime_ns)
    module = import_module(path)
    if wrote and shipped.machine_code:
        # numba reads its cache at the first call, not at import: the files go where
        # this process's numba looks for them (beside the source, or NUMBA_CACHE_DIR).
        code_folder = machine_code_folder(module, path)
        code_folder.mkdir(parents=True, exist_ok=True)
        for name, data in shipped.machine_code.items():
            if not (code_folder / name).exists():
                _write(code_folder / name, data, None)
    fast = FastSystem(shipped.state_labels, shipped.output_labels, shipped.param_names,
                      shipped.watched, shipped.choking, path, module)
    _INSTALLED[shipped.key] = fast
    return fast


def warm(system, params, x0):
    """Call every compiled entry point once, so that numba loads or compiles them now.

    Parameters
    ----------
    system : FastSystem
    params, x0 : ndarray
        A parameter vector and state at which the functions can be evaluated (the
        study's nominal ones).

    Returns
    -------
    float
        Seconds it took.
    """
    start = time.perf_counter()
    times = np.array([0.0, 1e-3])
    system.rhs(0.0, x0, params)
    system.jacobian(0.0, x0, params)
    system.outputs(0.0, x0, params)
    system.outputs_many(times, np.column_stack([x0, x0]), params)
    system.module.watch(0.0, np.asarray(x0, dtype=float), params,
                        np.empty(len(system.watched)))
    system.integrate(params, x0, times)
    return time.perf_counter() - start


class ShipModule(WorkerPlugin):
    """Worker plugin: install a :class:`ModuleBundle` and warm it on every worker.

    Registered with ``client.register_plugin(ShipModule(bundle, params, x0))``, it runs
    on the workers there and on every worker that joins later.  The work runs in a
    thread of the worker, so its event loop keeps answering the scheduler while numba
    compiles.  Each worker's copy records what it did in its attribute ``timings``
    (``install_s``, ``warm_s`` [s], ``cache_had_key``, ``pid``), read with
    ``client.run(lambda dask_worker: dask_worker.plugins[plugin.name].timings)``.

    Parameters
    ----------
    shipped : ModuleBundle
    params, x0 : array_like
        Parameter vector and state to warm the functions at (:func:`warm`).
    """

    def __init__(self, shipped, params, x0):
        self.shipped = shipped
        self.params = np.asarray(params, dtype=float)
        self.x0 = np.asarray(x0, dtype=float)
        self.name = f"ahv-fast-{shipped.key}"
        self.timings = {}

    async def setup(self, worker):
        loop = asyncio.get_running_loop()
        self.timings = await loop.run_in_executor(None, self._install)

    def _install(self):
        start = time.perf_counter()
        existed = (cache_dir() / f"{self.shipped.key}.py").is_file()
        fast = install(self.shipped)
        installed_s = time.perf_counter() - start
        warm_s = warm(fast, self.params, self.x0)
        # The worker keeps the plugin: the bytes are not needed once installed.
        self.shipped = dataclasses.replace(self.shipped, source="", machine_code={})
        return {"install_s": installed_s, "warm_s": warm_s, "cache_had_key": existed,
                "pid": os.getpid()}


def _write(path, data, mtime_ns):
    atomic_write(path, data, mtime_ns=mtime_ns)
