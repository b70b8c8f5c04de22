"""The compiled closed loop as Python objects: :class:`FastSystem` and :func:`simulate_fast`."""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING
import dataclasses
import functools
import hashlib
import json
import math
import re
import time
import types
from pathlib import Path

import numpy as np

from ahv_analysis.controllers.monitor import (
    BOUND_THRESHOLD, NORMALIZED_ERRORS, bound_event, check_initial_errors,
    failure_diagnostic, stop_diagnostic, watched_errors)
from ahv_analysis.controllers.scenario import paper_scenario
from ahv_analysis.controllers.trajectory import Trajectory
from ahv_analysis.model.propulsion import ChokingModel
from ahv_analysis.simulation.fast.cache import DamagedModule, cache_dir, import_module
from ahv_analysis.simulation.fast.rodas import CODE_COMPLETED, CODE_EVENT, CODE_MESSAGES

from ahv_analysis.model.aliases import ChokingLike

# python-control, sympy and the code generator are imported by the functions that use
# them: fly on a module compiled elsewhere (a Monte Carlo worker) needs none of them.

if TYPE_CHECKING:
    import control as ct

    from ahv_analysis.controllers.closedloop import ClosedLoop, RunResult
    from ahv_analysis.controllers.scenario import Scenario
    from ahv_analysis.model.parameters import ParameterSet

STATUS_COMPLETED = "completed"
STATUS_STOPPED = "stopped"
STATUS_FAILED = "failed"

@dataclasses.dataclass(frozen=True)
class FastSolution:
    """Raw result of :meth:`FastSystem.integrate` (plain arrays).

    Attributes
    ----------
    time : ndarray, shape (m,)
        The requested times reached [s] (``m`` < the number requested when the run
        stopped early).
    states : ndarray, shape (n_states, m)
        States at ``time``, in the order of :attr:`FastSystem.state_labels`.
    status : str
        :data:`STATUS_COMPLETED`, :data:`STATUS_STOPPED` (a normalized error reached
        the threshold) or :data:`STATUS_FAILED` (see ``message``).
    t_stop : float
        Where the integration ended [s]: the last requested time, the located
        threshold crossing, or the last accepted step of a failed run.
    state_stop : ndarray, shape (n_states,)
        The state at ``t_stop``.
    message : str
        Empty, or why the run failed.
    nfev, njev, nsteps, nrejected : int
        Right-hand-side evaluations (Jacobian evaluations included, each also gives
        ``f``), Jacobian evaluations, accepted and rejected steps.
    steps : ndarray, shape (nsteps, 2 + 5 n_states)
        Every accepted step, one row ``[t, h, x(t), x(t + h), K]`` with the three rows
        ``K`` of its dense output (:meth:`FastSystem.trajectory` evaluates it).
    """

    time: np.ndarray
    states: np.ndarray
    status: str
    t_stop: float
    state_stop: np.ndarray
    message: str
    nfev: int
    njev: int
    nsteps: int
    nrejected: int
    steps: np.ndarray = None


@dataclasses.dataclass(frozen=True)
class FastSystem:
    """The generated, compiled closed loop.

    Attributes
    ----------
    state_labels : tuple of str
        States, as ``build_closed_loop(...).system.state_labels``.
    output_labels : tuple of str
        Outputs, as ``build_closed_loop(...).system.output_labels``.
    param_names : tuple of str
        The entries of the parameter vector, in order.
    watched : tuple of int
        Output indices of the normalized errors the stop rule watches.
    choking : str
        The plant's choking model (``"rayleigh"``, ``"constant"``), ``"none"`` without one.
    source : pathlib.Path
        The generated module.
    module : module
        Its compiled functions ``rhs``, ``jac``, ``outputs``, ``outputs_many``,
        ``watch`` and ``integrate``.
    """

    state_labels: tuple
    output_labels: tuple
    param_names: tuple
    watched: tuple
    choking: str
    source: Path
    module: object

    def params_vector(self, params):
        """The parameter vector of a merged parameter dictionary.

        Parameters
        ----------
        params : mapping
            Parameter values by name (``closed_loop.system.params``); ``None`` (a
            surface limit left open) means no limit, ``inf``.

        Returns
        -------
        ndarray of float

        Raises
        ------
        ValueError
            A name of :attr:`param_names` is missing, or a value is not a number.
        """
        missing = [k for k in self.param_names if k not in params]
        if missing:
            raise ValueError(f"params: missing {', '.join(missing)} (the fast path needs "
                             "every parameter of the closed loop it was compiled from)")
        out = np.empty(len(self.param_names))
        for i, key in enumerate(self.param_names):
            value = params[key]
            if value is None:
                value = math.inf
            try:
                out[i] = float(value)
            except (TypeError, ValueError):
                raise ValueError(f"params[{key!r}] = {value!r} is not a number") from None
        return out

    def rhs(self, t, x, params):
        """State derivative ``dx/dt`` at time ``t`` [s], state ``x``, parameters ``params``.

        Parameters
        ----------
        t : float
            Time [s].
        x : array_like
            State, in the order of :attr:`state_labels`.
        params : ndarray
            The parameter vector of the run.

        Returns
        -------
        ndarray
            ``dx/dt``, of the shape of ``x``.
        """
        dx = np.empty(len(self.state_labels))
        self.module.rhs(float(t), np.asarray(x, dtype=float), params, dx)
        return dx

    def jacobian(self, t, x, params):
        """Exact ``(df/dx, df/dt)``: an ``(n, n)`` and an ``(n,)`` array.

        Parameters
        ----------
        t : float
            Time [s].
        x : array_like
            State, in the order of :attr:`state_labels`.
        params : ndarray
            The parameter vector of the run.

        Returns
        -------
        jac : ndarray
            ``df/dx``, shape ``(n, n)``.
        dt : ndarray
            ``df/dt``, shape ``(n,)``.
        """
        n = len(self.state_labels)
        dx, jac, dt = np.empty(n), np.empty((n, n)), np.empty(n)
        self.module.jac(float(t), np.asarray(x, dtype=float), params, dx, jac, dt)
        return jac, dt

    def outputs(self, t, x, params):
        """Every output of :attr:`output_labels` at one time and state.

        Parameters
        ----------
        t : float
            Time [s].
        x : array_like
            State, in the order of :attr:`state_labels`.
        params : ndarray
            The parameter vector of the run.

        Returns
        -------
        ndarray
            The outputs, in the order of :attr:`output_labels`.
        """
        y = np.empty(len(self.output_labels))
        self.module.outputs(float(t), np.asarray(x, dtype=float), params, y)
        return y

    def outputs_many(self, times, states, params):
        """Outputs at many times: ``states`` of shape ``(n_states, m)`` -> ``(n_outputs, m)``.

        Parameters
        ----------
        times : array_like
            The ``m`` times [s].
        states : array_like
            The states at those times, shape ``(n_states, m)``.
        params : ndarray
            The parameter vector of the run.

        Returns
        -------
        ndarray
            The outputs, shape ``(n_outputs, m)``.
        """
        times = np.ascontiguousarray(times, dtype=float)
        states = np.ascontiguousarray(np.asarray(states, dtype=float).T)
        y = np.empty((times.size, len(self.output_labels)))
        self.module.outputs_many(times, states, params, y)
        return y.T

    def integrate(self, params, x0, times, *, rtol=1e-6, atol=1e-6, first_step=None,
                  max_steps=1_000_000, threshold=BOUND_THRESHOLD):
        """Integrate from ``x0`` at ``times[0]`` to ``times[-1]`` with Rodas5P.

        Parameters
        ----------
        params : ndarray
            Parameter vector (:meth:`params_vector`).
        x0 : array_like
            Initial state (order of :attr:`state_labels`).
        times : array_like
            Increasing sample times [s]; the solution is given there (dense output).
        rtol, atol : float, optional
            Relative and absolute tolerances of the error control (> 0).
        first_step : float, optional
            Initial step [s]; by default estimated from ``f(t0, x0)``.
        max_steps : int, optional
            Limit on accepted plus rejected steps.
        threshold : float, optional
            Stop when a watched normalized error reaches this magnitude.

        Returns
        -------
        FastSolution

        Raises
        ------
        ValueError
            Bad shapes, tolerances, times or step settings (the message names them).
        """
        times = np.ascontiguousarray(times, dtype=float)
        x0 = np.ascontiguousarray(x0, dtype=float)
        params = np.ascontiguousarray(params, dtype=float)
        n = len(self.state_labels)
        if x0.shape != (n,):
            raise ValueError(f"x0 has shape {x0.shape}; expected ({n},)")
        if params.shape != (len(self.param_names),):
            raise ValueError(f"params has shape {params.shape}; expected "
                             f"({len(self.param_names)},)")
        if times.ndim != 1 or times.size < 2 or np.any(np.diff(times) <= 0.0):
            raise ValueError("times must be a strictly increasing 1-D array of at least "
                             f"2 values, got shape {times.shape}")
        for label, value in (("rtol", rtol), ("atol", atol)):
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"{label} = {value!r} must be a finite number > 0")
        if first_step is not None and not (math.isfinite(first_step) and first_step > 0):
            raise ValueError(f"first_step = {first_step!r} s must be a finite number > 0")
        if not (isinstance(max_steps, int) and max_steps > 0):
            raise ValueError(f"max_steps = {max_steps!r} must be an integer > 0")
        code, kept, t_stop, x_stop, counts, xs, steps = self.module.integrate(
            times, x0, params, float(rtol), float(atol),
            0.0 if first_step is None else float(first_step), int(max_steps),
            float(threshold), np.array(self.watched, dtype=np.int64))
        if code == CODE_COMPLETED:
            status, message = STATUS_COMPLETED, ""
        elif code == CODE_EVENT:
            status, message = STATUS_STOPPED, ""
        else:
            status = STATUS_FAILED
            message = (f"integration failed at t = {t_stop:.4f} s: "
                       f"{CODE_MESSAGES[code]}")
        return FastSolution(times[:kept].copy(), xs[:kept].T.copy(), status, float(t_stop),
                            x_stop.copy(), message, int(counts[0]), int(counts[1]),
                            int(counts[2]), int(counts[3]), steps)

    def trajectory(self, sol, params, x0):
        """The :class:`~ahv_analysis.controllers.trajectory.Trajectory` of a solution.

        Its steps are the accepted Rodas5P steps up to ``sol.t_stop``; between them the
        states are the solver's order-4 dense output, the outputs are computed from them.

        Parameters
        ----------
        sol : FastSolution
        params : ndarray
            The parameter vector of the run.
        x0 : ndarray
            Its initial state (the trajectory of a run without an accepted step).

        Returns
        -------
        Trajectory
            States and outputs at any time of the run.
        """
        n = len(self.state_labels)
        rec = np.ascontiguousarray(sol.steps)
        t_stop = float(sol.t_stop)
        inside = rec[:, 0] < t_stop - 1e-12 * max(1.0, abs(t_stop))
        times = np.append(rec[inside, 0], t_stop)
        states = np.column_stack([rec[inside, 2:2 + n].T, sol.state_stop])
        if rec.shape[0] == 0:
            times, states = np.array([t_stop]), np.asarray(x0, dtype=float)[:, None]

        def states_at(t):
            if rec.shape[0] == 0:
                return np.repeat(states, t.size, axis=1)
            out = np.empty((t.size, n))
            self.module.dense_many(rec, np.ascontiguousarray(t, dtype=float), out)
            return out.T

        return Trajectory(times, states, states_at,
                          lambda t, x: self.outputs_many(t, x, params),
                          self.state_labels, self.output_labels,
                          "Rodas5P dense output on the accepted steps, order 4")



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


_COMPILED = {}


def compile_closed_loop(system, *, monitor=True, progress=True, processes=None):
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


def _compile(system, key, monitor, *, progress=True, processes=None, timings=None):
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


def _index_path(system, key):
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
def _package_digest():
    """Digest of every source file of ahv_analysis and of the code generator's versions."""
    import numba
    import sympy

    root = Path(__file__).resolve().parents[2]
    digest = hashlib.sha256(f"{sympy.__version__} {numba.__version__}".encode())
    for path in sorted(root.rglob("*.py")):
        digest.update(str(path.relative_to(root)).encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()


def _read_index(index):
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


def _from_entry(entry, path, module):
    return FastSystem(tuple(entry["state_labels"]), tuple(entry["output_labels"]),
                      tuple(entry["param_names"]), tuple(entry["watched"]),
                      entry["choking"], path, module)


def _write_index(index, fast):
    from ahv_analysis.simulation.fast.cache import atomic_write

    entry = {"module": Path(fast.source).stem, "state_labels": list(fast.state_labels),
             "output_labels": list(fast.output_labels),
             "param_names": list(fast.param_names), "watched": list(fast.watched),
             "choking": fast.choking}
    atomic_write(index, json.dumps(entry))


def fast_inputs(closed_loop: ClosedLoop, *, monitor: bool = True,
                plant_set: ParameterSet | None = None
                ) -> tuple[FastSystem, np.ndarray, np.ndarray]:
    """The :class:`FastSystem`, parameter vector and initial state of a closed loop.

    Parameters
    ----------
    closed_loop : ClosedLoop
        Built by :func:`~ahv_analysis.controllers.closedloop.build_closed_loop`, with the
        default blocks or any replacement the fast path can compile.
    monitor : bool, optional
        Watch the normalized errors (see :func:`compile_closed_loop`).
    plant_set : ParameterSet, optional
        Fly these plant coefficients instead of ``closed_loop.plant_set``: the vector
        takes the plant's entries from it and the start is solved for it; nothing of
        ``closed_loop`` is changed.

    Returns
    -------
    tuple
        ``(FastSystem, params, x0)``.

    Raises
    ------
    FastPathError
        A block that cannot be compiled (a user ``ChokingTable``, a NumPy function that
        does not run on symbols): the message names the block.

    Examples
    --------
    >>> from ahv_analysis import build_closed_loop, fast_inputs, paper_scenario
    >>> fs, params, x0 = fast_inputs(build_closed_loop(paper_scenario(duration=1.0)))
    >>> x0.shape == (len(fs.state_labels),)
    True
    """
    return _compiled_inputs(closed_loop, monitor=monitor, plant_set=plant_set)[:3]


def _compiled_inputs(closed_loop, *, monitor, plant_set):
    """:func:`fast_inputs` and the run's start (``Start``, or the closed loop's own)."""
    system = compile_closed_loop(closed_loop.system, monitor=monitor)
    s = closed_loop.scenario
    values = closed_loop.system.params
    if plant_set is not None:
        from ahv_analysis.model.plant import plant_params

        values = {**values, **plant_params(plant_set, choking=s.choking_model)}
    params = system.params_vector(values)
    x0 = np.array(closed_loop.x0, dtype=float)
    start = getattr(closed_loop, "start", None)
    if start is not None and start.mode == "consistent" \
            and (start.offsets or plant_set is not None):
        # The fast path solves the consistent start on its own outputs (the same rule
        # and the same result to 1e-12): a Monte Carlo worker's run of a draw starts
        # from the same bits as this one.
        from ahv_analysis.controllers.start import compiled_start

        start = compiled_start(s, system, params,
                               closed_loop.plant_set if plant_set is None else plant_set,
                               template=x0, choking=s.choking_model, initial=start.initial)
        x0 = start.x0
    return system, params, x0, start


def compiled_iosys(closed_loop, *, monitor=True, name=None):
    """The closed loop as one ``control.NonlinearIOSystem`` running the compiled code.

    Its update and output functions are the generated ones (:meth:`FastSystem.rhs`,
    :meth:`FastSystem.outputs`), so ``control.input_output_response`` integrates it
    with any ``solve_ivp`` method at compiled speed, with the states, outputs and name
    of ``closed_loop.system`` (the same ``TimeResponseData`` labels as the block-by-block
    interconnection).  Its ``params`` are the closed loop's; parameters given to
    ``input_output_response`` (``params=``) are merged in as python-control does, and
    turned into the parameter vector once per simulation.

    The exact Jacobian ``df/dx`` is its attribute ``jacobian(t, x)`` (at the closed
    loop's parameters), for ``solve_ivp_kwargs={"jac": sys.jacobian}`` with the implicit
    methods (``Radau``, ``BDF``, ``LSODA``); without it they difference ``f``.

    The bound monitor is its attribute ``bound_event()``: a new terminal ``solve_ivp``
    event per call (:func:`~ahv_analysis.controllers.monitor.bound_event` on the
    compiled outputs), so ``solve_ivp_kwargs={"events": [sys.bound_event()]}`` stops
    the run where a normalized error reaches
    :data:`~ahv_analysis.controllers.monitor.BOUND_THRESHOLD`, as the other engines do;
    ``None`` with ``monitor=False``.
    :func:`~ahv_analysis.controllers.closedloop.simulate` with ``system=`` this (the
    engine ``compiled-iosys``) flies it with that event, the Jacobian and the
    reference path's diagnostics.  Each evaluation of the update is counted by the
    closed loop's ``counter`` (its ``nfev`` and progress bar), as the plant block
    counts them on the reference path.

    Parameters
    ----------
    closed_loop : ClosedLoop
        Built by :func:`~ahv_analysis.controllers.closedloop.build_closed_loop` (any
        blocks the fast path can compile).
    monitor : bool, optional
        Compile the watch of the normalized errors (see :func:`compile_closed_loop`)
        and give the system its ``bound_event``.
    name : str, optional
        System name (default: the closed loop's, ``closed_loop``).

    Returns
    -------
    control.NonlinearIOSystem
        No inputs; states and outputs labelled as ``closed_loop.system``; attributes
        ``jacobian``, ``bound_event`` and ``fast_system``.

    Raises
    ------
    FastPathError
        A block that cannot be compiled (see :func:`fast_inputs`).
    """
    import control as ct

    fast, vector, _ = fast_inputs(closed_loop, monitor=monitor)
    n, m = len(fast.state_labels), len(fast.output_labels)
    module = fast.module
    current = {"params": None, "vector": vector}

    def _vector(params):
        # python-control passes the same merged dictionary at every call of one
        # simulation's integration, and equal copies of it when it computes the
        # outputs at the samples: the vector is rebuilt only when the values change.
        if params is not current["params"]:
            if params != current["params"]:
                current["vector"] = fast.params_vector(params)
            current["params"] = params
        return current["vector"]

    counter = getattr(closed_loop, "counter", None)

    def update(t, x, u, params):
        if counter is not None:
            counter(t)
        dx = np.empty(n)
        module.rhs(float(t), np.asarray(x, dtype=float), _vector(params), dx)
        return dx

    def output(t, x, u, params):
        y = np.empty(m)
        module.outputs(float(t), np.asarray(x, dtype=float), _vector(params), y)
        return y

    def jacobian(t, x):
        dx, jac, dt = np.empty(n), np.empty((n, n)), np.empty(n)
        module.jac(float(t), np.asarray(x, dtype=float), current["vector"], dx, jac, dt)
        return jac

    system = ct.nlsys(update, output, inputs=0, outputs=list(fast.output_labels),
                      states=list(fast.state_labels), params=dict(closed_loop.system.params),
                      name=name or closed_loop.system.name)
    system.jacobian = jacobian
    system.fast_system = fast
    labels = list(fast.output_labels)
    watched = watched_errors(labels) if monitor else []

    def outputs_now(t, x):
        # at the parameters of the simulation under way (as the Jacobian)
        y = np.empty(m)
        module.outputs(float(t), np.asarray(x, dtype=float), current["vector"], y)
        return y

    system.bound_event = (lambda: bound_event(outputs_now, labels, watched)) \
        if watched else None
    return system


def simulate_fast(scenario: Scenario | ClosedLoop, *,
                  replace: Mapping[str, ct.InputOutputSystem] | None = None,
                  duration: float | None = None, rtol: float | None = None,
                  atol: float | None = None, n_points: int | None = None,
                  monitor: bool = True, plant_set: ParameterSet | None = None) -> RunResult:
    """Simulate a scenario (or an assembled closed loop) on the compiled fast path.

    Parameters
    ----------
    scenario : Scenario or ClosedLoop
        The run; a :class:`~ahv_analysis.controllers.closedloop.ClosedLoop` flies as
        assembled.  The scenario's ``rtol``, ``atol`` [-, state units], ``duration`` [s]
        and ``n_points`` apply unless given here.  Its ``method`` names the reference
        path's solver and is not used: the fast path always integrates with Rodas5P.
    replace : dict of str to control.NonlinearIOSystem, optional
        Blocks to use instead of the defaults, by name (as
        :func:`~ahv_analysis.controllers.closedloop.build_closed_loop`); each must be
        compilable (:func:`compile_closed_loop`).
    duration : float, optional
        Simulated time [s].
    rtol, atol : float, optional
        Tolerances of the Rodas5P error control.
    n_points : int, optional
        Number of evenly spaced samples on ``[0, duration]``.
    monitor : bool, optional
        Watch the normalized errors and stop at the bound (as
        :func:`~ahv_analysis.controllers.closedloop.simulate`); ``False`` for laws defined
        everywhere (a linear baseline): no initial-error refusal, no stop.
    plant_set : ParameterSet, optional
        Fly these plant coefficients on the compiled closed loop (see
        :func:`fast_inputs`); the result's ``closed_loop`` is a copy of the given one
        with this ``plant_set``, the run's ``x0`` and start (its ``system`` is the
        given interconnection, whose parameters are not changed).

    Returns
    -------
    RunResult
        As :func:`~ahv_analysis.controllers.closedloop.simulate` returns it: a
        ``control.TimeResponseData`` with the same state and output labels, the same
        stop rule and diagnostic.

    Raises
    ------
    ScenarioError
        When an initial error is outside its bound (as the reference path).
    FastPathError
        A block that cannot be compiled (see :func:`fast_inputs`).

    Examples
    --------
    >>> from ahv_analysis import paper_scenario, simulate_fast
    >>> run = simulate_fast(paper_scenario(duration=1.0, n_points=11))
    >>> bool(run.completed), run.diagnostic
    (True, None)
    """
    import control as ct

    from ahv_analysis.controllers.closedloop import ClosedLoop, RunResult, build_closed_loop

    if isinstance(scenario, ClosedLoop):
        if replace:
            raise ValueError("replace: give the replacement blocks to build_closed_loop, "
                             "not with an assembled ClosedLoop")
        cl = scenario
    else:
        cl = build_closed_loop(scenario, replace=replace)
    system, params, x0, start = _compiled_inputs(cl, monitor=monitor, plant_set=plant_set)
    if plant_set is not None:
        cl = dataclasses.replace(cl, plant_set=plant_set, x0=x0, start=start)
    s = cl.scenario
    duration = s.duration if duration is None else float(duration)
    n_points = s.n_points if n_points is None else int(n_points)
    run = fly(system, params, x0, np.linspace(0.0, duration, n_points),
              rtol=s.rtol if rtol is None else rtol, atol=s.atol if atol is None else atol,
              monitor=monitor)
    resp = ct.TimeResponseData(
        run.time, run.outputs, run.states, np.zeros((0, run.time.size)),
        issiso=cl.system.issiso(), output_labels=list(system.output_labels),
        state_labels=list(system.state_labels), input_labels=[], sysname=cl.system.name,
        title=f"Input/output response for {cl.system.name} (fast path)",
        success=run.status != STATUS_FAILED, message=run.message or None)
    return RunResult(resp, run.completed, run.diagnostic, run.wall_time_s, run.nfev, cl,
                     run.trajectory)


@dataclasses.dataclass(frozen=True)
class FastRun:
    """One run of :func:`fly`: plain arrays and the run's outcome.

    Attributes
    ----------
    time : ndarray, shape (m,)
        Sample times reached [s]; a stopped run ends with the located crossing.
    states : ndarray, shape (n_states, m)
    outputs : ndarray, shape (n_outputs, m)
        Every output of :attr:`FastSystem.output_labels` at ``time``.
    status : str
        :data:`STATUS_COMPLETED`, :data:`STATUS_STOPPED` or :data:`STATUS_FAILED`.
    completed : bool
    diagnostic : dict or None
        Why the run stopped early, worded as the reference path's.
    message : str
        Empty, or why the solver failed.
    wall_time_s : float
        Wall time of the integration and the outputs [s].
    nfev : int
        Right-hand-side evaluations (Jacobian evaluations included).
    trajectory : Trajectory
        Every accepted step and the dense output between them (what the run metrics
        of :mod:`ahv_analysis.metrics` read).
    """

    time: np.ndarray
    states: np.ndarray
    outputs: np.ndarray
    status: str
    completed: bool
    diagnostic: object
    message: str
    wall_time_s: float
    nfev: int
    trajectory: object = None


def fly(system, params, x0, times, *, rtol, atol, monitor=True, sample_outputs=True):
    """One run on plain arrays: no python-control object is built (Monte Carlo workers).

    :func:`simulate_fast` is this with a ``TimeResponseData`` around it, so both give
    the same numbers for the same parameter vector and initial state.

    Parameters
    ----------
    system : FastSystem
    params : ndarray
        Parameter vector (:meth:`FastSystem.params_vector`).
    x0 : ndarray
        Initial state.
    times : ndarray
        Sample times [s].
    rtol, atol : float
        Tolerances of the Rodas5P error control.
    monitor : bool, optional
        Refuse initial errors outside their bounds, stop at the bound.
    sample_outputs : bool, optional
        Compute the outputs at every sample time (``FastRun.outputs``).  ``False``
        computes them at the last sample only, shape ``(n_outputs, 1)``: a Monte Carlo
        row reads its metrics from the trajectory, not from the samples.

    Returns
    -------
    FastRun

    Raises
    ------
    ScenarioError
        An initial error outside its bound (``monitor`` only).
    """
    labels = list(system.output_labels)
    check_initial_errors(labels, system.outputs(0.0, x0, params),
                         watched_errors(labels) if monitor else [])
    start = time.perf_counter()
    sol = system.integrate(params, x0, times, rtol=rtol, atol=atol,
                           threshold=BOUND_THRESHOLD if monitor else math.inf)
    t_out, x_out = sol.time, sol.states
    if sol.status == STATUS_STOPPED and sol.t_stop > t_out[-1]:
        # as solve_ivp does with a terminal event: the crossing is the last point
        t_out = np.append(t_out, sol.t_stop)
        x_out = np.column_stack([x_out, sol.state_stop])
    outputs = system.outputs_many(t_out if sample_outputs else t_out[-1:],
                                  x_out if sample_outputs else x_out[:, -1:], params)
    wall = time.perf_counter() - start
    diagnostic = None
    if sol.status == STATUS_FAILED:
        diagnostic = failure_diagnostic(
            sol.t_stop, sol.message + _domain_note(system, params, sol.state_stop))
    elif sol.status == STATUS_STOPPED:
        diagnostic = stop_diagnostic(labels, t_out[-1], outputs[:, -1])
    return FastRun(t_out, x_out, outputs, sol.status, sol.status == STATUS_COMPLETED,
                   diagnostic, sol.message, wall, sol.nfev,
                   system.trajectory(sol, params, x0))


def _domain_note(system, params, x):
    """Which model quantity left its domain at the failed run's last state ("" if none).

    The compiled equations give NaN where the ``math`` functions would raise; the state
    the solver reached is checked against the model's domain
    (:func:`~ahv_analysis.model.domain.domain_violation`).
    """
    from ahv_analysis.model.domain import domain_violation

    labels = list(system.state_labels)
    names = ("plant_V", "plant_h", "plant_alpha")
    if not all(n in labels for n in names):
        return ""
    V, h, alpha = (float(x[labels.index(n)]) for n in names)
    c = dict(zip(system.param_names, (float(v) for v in params)))
    c["choking"] = types.SimpleNamespace(kind=system.choking)
    try:
        found = domain_violation(V, h, alpha, c)
    except (ValueError, ArithmeticError):
        found = None
    if found is None:
        return ""
    return (f"; {found} at V = {V:g} ft/s, h = {h:g} ft, alpha = "
            f"{math.degrees(alpha):.3g} deg (the last accepted step)")


def _template_scenario(choking):
    """A scenario whose closed loop has the labels and parameter names of every run."""
    return paper_scenario() if choking == "rayleigh" else paper_scenario(choking="2.0")
