"""The fast engine's run: :func:`fast_run` on plain arrays, :func:`simulate_fast` its RunResult.

:func:`fast_run` is the engine's integration of one run (the initial-error refusal,
Rodas5P to the stop rule, the outputs and the diagnostic worded as the reference
path's); :func:`simulate_fast` is the same run with a ``control.TimeResponseData``
around it, and :func:`ahv_analysis.simulation.run.fly_compiled` the one a Monte Carlo
worker makes.  Every caller flies a run through :func:`ahv_analysis.simulation.run.fly`.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Any
import dataclasses
import math
import time
import types

import numpy as np

from ahv_analysis.controllers.monitor import (BOUND_THRESHOLD, check_initial_errors,
                                              failure_diagnostic, stop_diagnostic,
                                              watched_errors)
from ahv_analysis.controllers.trajectory import Trajectory
from ahv_analysis.simulation.fast.adapter import _compiled_inputs, _interconnection
from ahv_analysis.simulation.fast.system import (STATUS_COMPLETED, STATUS_FAILED,
                                                 STATUS_STOPPED, FastSystem)

if TYPE_CHECKING:
    import control as ct

    from ahv_analysis.controllers.result import ClosedLoop, RunResult
    from ahv_analysis.controllers.scenario import Scenario
    from ahv_analysis.model.parameters import ParameterSet

__all__ = ["FastRun", "fast_run", "simulate_fast"]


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
        :func:`~ahv_analysis.simulation.reference.simulate`); ``False`` for laws defined
        everywhere (a linear baseline): no initial-error refusal, no stop.
    plant_set : ParameterSet, optional
        Fly these plant coefficients on the compiled closed loop (see
        :func:`fast_inputs`); the result's ``closed_loop`` is a copy of the given one
        with this ``plant_set``, the run's ``x0`` and start (its ``system`` is the
        given interconnection, whose parameters are not changed).

    Returns
    -------
    RunResult
        As :func:`~ahv_analysis.simulation.reference.simulate` returns it: a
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

    from ahv_analysis.controllers.closedloop import build_closed_loop
    from ahv_analysis.controllers.result import ClosedLoop, RunResult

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
    interconnection = _interconnection(cl)
    duration = s.duration if duration is None else float(duration)
    n_points = s.n_points if n_points is None else int(n_points)
    run = fast_run(system, params, x0, np.linspace(0.0, duration, n_points),
                   rtol=s.rtol if rtol is None else rtol,
                   atol=s.atol if atol is None else atol, monitor=monitor)
    resp = ct.TimeResponseData(
        run.time, run.outputs, run.states, np.zeros((0, run.time.size)),
        issiso=interconnection.issiso(), output_labels=list(system.output_labels),
        state_labels=list(system.state_labels), input_labels=[],
        sysname=interconnection.name,
        title=f"Input/output response for {interconnection.name} (fast path)",
        success=run.status != STATUS_FAILED, message=run.message or None)
    return RunResult(resp, run.completed, run.diagnostic, run.wall_time_s, run.nfev, cl,
                     run.trajectory)


@dataclasses.dataclass(frozen=True)
class FastRun:
    """One run of :func:`fast_run`: plain arrays and the run's outcome.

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
    diagnostic: dict[str, Any] | None
    message: str
    wall_time_s: float
    nfev: int
    trajectory: Trajectory | None = None


def fast_run(system: FastSystem, params: np.ndarray, x0: np.ndarray, times: np.ndarray, *,
             rtol: float, atol: float, monitor: bool = True,
             sample_outputs: bool = True) -> FastRun:
    """The fast engine's integration of one run on plain arrays (no python-control object).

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


def _domain_note(system: FastSystem, params: np.ndarray, x: np.ndarray) -> str:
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
    c: dict[str, Any] = dict(zip(system.param_names, (float(v) for v in params)))
    c["choking"] = types.SimpleNamespace(kind=system.choking)
    try:
        found = domain_violation(V, h, alpha, c)
    except (ValueError, ArithmeticError):
        found = None
    if found is None:
        return ""
    return (f"; {found} at V = {V:g} ft/s, h = {h:g} ft, alpha = "
            f"{math.degrees(alpha):.3g} deg (the last accepted step)")
