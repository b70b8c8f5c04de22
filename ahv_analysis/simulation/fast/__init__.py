"""The compiled fast path: one generated closed-loop right-hand side and a Rosenbrock solver.

The closed loop of :mod:`ahv_analysis.controllers.closedloop` is flattened into straight-line
code generated from the one formulation of the model and the laws: the formulation
functions (:func:`~ahv_analysis.model.dynamics.flight_condition`,
:func:`~ahv_analysis.model.dynamics.plant_equations`, the laws of
:mod:`ahv_analysis.controllers.laws`) are evaluated with
:data:`~ahv_analysis.ops.SYMBOLIC` on sympy symbols, wired as the blocks of
:mod:`ahv_analysis.controllers.blocks` wire them.  Nothing here writes an equation of
the model or of a law again.

How the code is generated
    Every signal of the block diagram (``qbar``, ``Phi_choke``, ``gamma_ref``,
    ``delta_c``, ``Phi_com``, ``Phi``, ...) is one sympy symbol defined by one
    assignment in terms of earlier symbols, so no expression is ever substituted into
    another (sympy's ``Min``/``Max`` simplification is quadratic in the size of its
    arguments; on inlined expressions the generation took minutes).  The Jacobian and
    the time derivative ``df/dt`` are exact: the chain rule applied assignment by
    assignment (forward mode), each partial derivative by ``sympy.diff``, with
    ``Min``/``Max`` rewritten as ``Piecewise`` first.  A signal whose expression
    another signal already has is that signal; the assignments each generated function
    needs are reduced together by one ``sympy.cse`` (a subexpression shared by signals,
    gradients and outputs is computed once), structural zeros of the Jacobian are one
    fill, and the code is printed by sympy's ``PythonCodePrinter``
    (``math`` functions; ``Piecewise`` becomes a conditional expression, ``Min``/``Max``
    the built-ins ``min``/``max``), compiled by numba ``njit`` with
    ``error_model="numpy"`` (a division by zero gives ``inf``/``nan``, which the
    solver treats as a failed step).

Parameters as data
    Every numeric parameter of the closed loop (plant coefficients with their
    time-variation entries ``<k>_tv_amp/_freq/_phase``, controller and filter
    settings) is an entry of one flat vector ``params`` (:attr:`FastSystem.param_names`),
    so one compiled module serves every Monte Carlo draw.  A missing surface limit
    (``alt_limit_dc = None``) is ``inf``.  The choking model is structural: the Rayleigh
    model and a constant limit give two modules; a user
    :class:`~ahv_analysis.model.propulsion.ChokingTable` is refused.

Cache
    The generated source is written to ``<cache>/fast/closed_loop_<hash>.py``, where
    the hash covers every assignment (``sympy.srepr``), the labels, the parameter
    names, the solver's source and the versions of sympy and numba; numba's
    ``cache=True`` keeps the machine code beside it.  Every function is compiled
    where the closed loop is built, the long functions' parts in parallel child
    processes (:mod:`ahv_analysis.simulation.fast.compiler`), with a progress line;
    ``docs/compile-cache.md`` gives the measured times (the default closed loop about
    13 s cold on two cores; a second process loads it in under a second).  ``<cache>``
    is ``$AHV_ANALYSIS_CACHE``, else ``$XDG_CACHE_HOME/ahv_analysis``, else
    ``~/.cache/ahv_analysis``.

Solver
    Rodas5P (Steinebach 2023, *Construction of Rosenbrock-Wanner method Rodas5P and
    numerical benchmarks within the Julia Differential Equations package*, BIT Numer.
    Math. 63:27): an L-stable, stiffly accurate Rosenbrock-Wanner method of order 5
    with an embedded order-4 error estimate and an order-4 dense output, with the
    exact Jacobian and ``df/dt`` above, a 19x19 LU with partial pivoting per step, and
    an integral step-size controller on the RMS norm of the error scaled by
    ``atol + rtol max(|y_n|, |y_n+1|)`` (scipy's norm).  The closed loop is stiff
    (eigenvalues near ``-300 +- 1270j`` and down to ``-2.3e4`` as the bounds tighten),
    which rules out explicit methods.  The run stops as the reference path does
    (:data:`~ahv_analysis.controllers.monitor.BOUND_THRESHOLD`): the crossing is
    located on the dense output by bisection, the samples up to it are kept and the
    crossing is the response's last point, as ``solve_ivp`` does with a terminal
    event.

Cache index
    Generating the equations takes seconds of sympy even when the module is cached.
    For a closed loop made only of the toolkit's own formulations, the cache also keeps
    ``index_<hash>.json`` (the module's name, labels and parameter names), keyed by the
    interconnection's structure and a digest of this package's source files, so a later
    process finds its module without generating anything.

Other processes
    :mod:`ahv_analysis.simulation.fast.shipping` carries a module to other processes
    (its source, cache key and numba's machine code) and installs it there; its
    ``ShipModule`` worker plugin does so on every Dask worker of a study.  A process
    that flies installed modules only (:func:`fast_run`) imports neither python-control
    nor sympy: the functions that build systems or generate code import them.

Modules, one idea each: :mod:`~ahv_analysis.simulation.fast.system` (the compiled
system, :class:`FastSystem`), :mod:`~ahv_analysis.simulation.fast.index` (compile once
per structure, the cache index), :mod:`~ahv_analysis.simulation.fast.adapter` (a
python-control closed loop in, its compiled inputs and ``NonlinearIOSystem`` out),
:mod:`~ahv_analysis.simulation.fast.engine` (the engine's run), beside the code
generator, the compiler, the solver and the cache.

Public interface: :func:`simulate_fast` (a scenario in, a
:class:`~ahv_analysis.controllers.closedloop.RunResult` out, as
:func:`~ahv_analysis.simulation.reference.simulate` gives), :func:`fast_system`,
:class:`FastSystem` and :func:`fast_run` (plain arrays in and out, the fast engine's
integration of one run that :func:`ahv_analysis.simulation.run.fly_compiled` makes for
workers doing thousands of runs), :func:`compiled_iosys` (the compiled closed loop as
one ``control.NonlinearIOSystem``, for ``control.input_output_response``).
"""


from ahv_analysis.simulation.errors import FastPathError
from ahv_analysis.simulation.fast.adapter import compiled_iosys, fast_inputs
from ahv_analysis.simulation.fast.cache import cache_dir
from ahv_analysis.simulation.fast.engine import FastRun, fast_run, simulate_fast
from ahv_analysis.simulation.fast.index import compile_closed_loop, fast_system
from ahv_analysis.simulation.fast.system import (STATUS_COMPLETED, STATUS_FAILED,
                                                 STATUS_STOPPED, FastSolution, FastSystem)

__all__ = ["FastSystem", "FastSolution", "FastRun", "FastPathError", "fast_system",
           "fast_inputs", "compile_closed_loop", "compiled_iosys", "simulate_fast",
           "fast_run", "cache_dir", "STATUS_COMPLETED", "STATUS_STOPPED", "STATUS_FAILED"]
