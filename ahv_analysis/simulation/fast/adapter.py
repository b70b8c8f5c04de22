"""The fast path's python-control adapter: compiled inputs and one ``NonlinearIOSystem``.

:func:`fast_inputs` turns an assembled
:class:`~ahv_analysis.controllers.result.ClosedLoop` (python-control blocks) into the
compiled system, the parameter vector and the initial state;
:func:`compiled_iosys` wraps the compiled functions as one
``control.NonlinearIOSystem`` for ``control.input_output_response`` (the engine
``compiled-iosys``).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from ahv_analysis.controllers.monitor import bound_event, watched_errors
from ahv_analysis.simulation.fast.index import compile_closed_loop
from ahv_analysis.simulation.fast.system import FastSystem

if TYPE_CHECKING:
    import control as ct

    from ahv_analysis.controllers.result import ClosedLoop
    from ahv_analysis.controllers.start import Start
    from ahv_analysis.model.parameters import ParameterSet

__all__ = ["fast_inputs", "compiled_iosys"]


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


def _interconnection(closed_loop: ClosedLoop) -> ct.InterconnectedSystem:
    """The closed loop's interconnection (refused for a record of a run on arrays)."""
    if closed_loop.system is None:
        raise ValueError("closed_loop: a record without its interconnection (a run flown "
                         "on plain arrays) cannot be compiled; build it with "
                         "build_closed_loop")
    return closed_loop.system


def _compiled_inputs(closed_loop: ClosedLoop, *, monitor: bool,
                     plant_set: ParameterSet | None
                     ) -> tuple[FastSystem, np.ndarray, np.ndarray, Start | None]:
    """:func:`fast_inputs` and the run's start (``Start``, or the closed loop's own)."""
    interconnection = _interconnection(closed_loop)
    system = compile_closed_loop(interconnection, monitor=monitor)
    s = closed_loop.scenario
    values = interconnection.params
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


def compiled_iosys(closed_loop: ClosedLoop, *, monitor: bool = True,
                   name: str | None = None) -> ct.NonlinearIOSystem:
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
    :func:`~ahv_analysis.simulation.reference.simulate` with ``system=`` this (the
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
    current: dict[str, Any] = {"params": None, "vector": vector}
    interconnection = _interconnection(closed_loop)

    def _vector(params: dict[str, Any]) -> np.ndarray:
        # python-control passes the same merged dictionary at every call of one
        # simulation's integration, and equal copies of it when it computes the
        # outputs at the samples: the vector is rebuilt only when the values change.
        if params is not current["params"]:
            if params != current["params"]:
                current["vector"] = fast.params_vector(params)
            current["params"] = params
        return cast(np.ndarray, current["vector"])

    counter = getattr(closed_loop, "counter", None)

    def update(t: float, x: np.ndarray, u: np.ndarray, params: dict[str, Any]) -> np.ndarray:
        if counter is not None:
            counter(t)
        dx = np.empty(n)
        module.rhs(float(t), np.asarray(x, dtype=float), _vector(params), dx)
        return dx

    def output(t: float, x: np.ndarray, u: np.ndarray, params: dict[str, Any]) -> np.ndarray:
        y = np.empty(m)
        module.outputs(float(t), np.asarray(x, dtype=float), _vector(params), y)
        return y

    def jacobian(t: float, x: np.ndarray) -> np.ndarray:
        dx, jac, dt = np.empty(n), np.empty((n, n)), np.empty(n)
        module.jac(float(t), np.asarray(x, dtype=float), current["vector"], dx, jac, dt)
        return jac

    system = ct.nlsys(update, output, inputs=0, outputs=list(fast.output_labels),
                      states=list(fast.state_labels), params=dict(interconnection.params),
                      name=name or interconnection.name)
    system.jacobian = jacobian
    system.fast_system = fast
    labels = list(fast.output_labels)
    watched = watched_errors(labels) if monitor else []

    def outputs_now(t: float, x: np.ndarray) -> np.ndarray:
        # at the parameters of the simulation under way (as the Jacobian)
        y = np.empty(m)
        module.outputs(float(t), np.asarray(x, dtype=float), current["vector"], y)
        return y

    make_event: Callable[[], Callable[..., float]] | None = (
        (lambda: bound_event(outputs_now, labels, watched)) if watched else None)
    system.bound_event = make_event
    return system
