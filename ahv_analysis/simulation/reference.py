"""The python-control engines' run: :func:`simulate`, ``input_output_response`` with the stop rule.

The engines ``reference`` (the interconnection of the Python blocks) and
``compiled-iosys`` (the compiled closed loop as one ``NonlinearIOSystem``) of
:mod:`ahv_analysis.simulation.engines` fly here, beside the fast engine's run
(:mod:`ahv_analysis.simulation.fast.engine`): the same keywords (``duration``,
``rtol``, ``atol``, ``n_points``, ``monitor``), the same stop rule and diagnostics
(:mod:`ahv_analysis.controllers.monitor`), the same record
(:class:`~ahv_analysis.controllers.result.RunResult` with its
:class:`~ahv_analysis.controllers.trajectory.Trajectory`).  Every caller flies a run
through :func:`ahv_analysis.simulation.run.fly`.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import control as ct
import numpy as np

from ahv_analysis.controllers.closedloop import BudgetExceeded, build_closed_loop
from ahv_analysis.controllers.monitor import (bound_event, check_initial_errors,
                                              failure_diagnostic, stop_diagnostic,
                                              watched_errors)
from ahv_analysis.controllers.result import ClosedLoop, RunResult
from ahv_analysis.controllers.trajectory import Trajectory, hermite_trajectory
from ahv_analysis.model.domain import explain_domain_error

if TYPE_CHECKING:
    from ahv_analysis.controllers.scenario import Scenario

__all__ = ["simulate"]


def simulate(closed_loop: ClosedLoop | Scenario, *,
             replace: Mapping[str, ct.InputOutputSystem] | None = None,
             duration: float | None = None, rtol: float | None = None,
             atol: float | None = None, n_points: int | None = None, monitor: bool = True,
             system: ct.InputOutputSystem | None = None) -> RunResult:
    """Integrate a closed loop with ``control.input_output_response``.

    The run stops early, keeping what it computed, when a normalized error reaches
    ``BOUND_THRESHOLD`` (the laws are undefined at ``|e_nor| = 1``) or when the
    integration fails; :attr:`RunResult.diagnostic` then says when, in which loop and
    with which values.  Only the normalized errors the blocks output are watched: a
    closed loop whose blocks output none, or ``monitor=False`` (for laws defined
    everywhere, such as a linear baseline), runs unmonitored: no initial-error refusal
    and no stop at a bound.

    The run also stops, with a failure diagnostic and the accepted steps kept, after
    the scenario's ``max_evaluations`` right-hand-side evaluations (counted by the
    default plant) or ``max_wall_s`` seconds: the budget that ends a loop too stiff
    for the solver, as the fast path's step-size floor does.

    Parameters
    ----------
    closed_loop : ClosedLoop or Scenario
        The assembled closed loop, or a scenario whose closed loop is built here
        (:func:`~ahv_analysis.controllers.closedloop.build_closed_loop`), as
        :func:`~ahv_analysis.simulation.fast.simulate_fast` takes either.
    replace : mapping of str to control.InputOutputSystem, optional
        With a scenario: blocks to use instead of the defaults, by name.
    duration, n_points : optional
        Simulated time [s] and number of samples (default the scenario's).
    rtol, atol : float, optional
        Tolerances of the solver (default the scenario's), as
        :func:`~ahv_analysis.simulation.fast.simulate_fast` takes them.
    monitor : bool, optional
        Watch the normalized errors (see above).
    system : control.NonlinearIOSystem, optional
        A system with the closed loop's states and outputs to integrate instead of the
        interconnection of Python blocks, with its ``jacobian`` if it has one: the
        compiled closed loop (:func:`~ahv_analysis.simulation.fast.compiled_iosys`,
        the engine ``compiled-iosys`` of :mod:`ahv_analysis.simulation.engines`,
        ``docs/commands.md``).  The solver, tolerances, samples and stop rule are the
        same.

    Raises
    ------
    ScenarioError
        Before integrating, when an initial error is outside its bound
        (``|e(0)| >= beta(0)``) in any loop.
    ValueError
        ``system`` does not have the closed loop's states, ``closed_loop`` is the
        record of a run on plain arrays (no interconnection), or ``replace`` is given
        with an assembled closed loop.

    Returns
    -------
    RunResult
        The sampled run, with its diagnostic when it stopped early.
    """
    if isinstance(closed_loop, ClosedLoop):
        if replace:
            raise ValueError("replace: give the replacement blocks to build_closed_loop, "
                             "not with an assembled ClosedLoop")
        cl = closed_loop
    else:
        cl = build_closed_loop(closed_loop, replace=replace)
    if cl.system is None or cl.counter is None:
        raise ValueError("closed_loop: a record without its interconnection (a run flown "
                         "on plain arrays) cannot be simulated; build it with "
                         "build_closed_loop")
    counter = cl.counter
    s = cl.scenario
    duration = s.duration if duration is None else float(duration)
    n_points = s.n_points if n_points is None else int(n_points)
    kwargs: dict[str, Any] = {"rtol": s.rtol if rtol is None else float(rtol),
                              "atol": s.atol if atol is None else float(atol)}
    if system is None:
        system = cl.system
    else:
        if list(system.state_labels) != list(cl.system.state_labels):
            raise ValueError(f"system = {system.name!r}: its states are not the closed "
                             "loop's (give a system built from this closed loop)")
        if getattr(system, "jacobian", None) is not None:
            kwargs["jac"] = system.jacobian
    labels = list(system.output_labels)
    watched = watched_errors(labels) if monitor else []
    check_initial_errors(labels, system.output(0.0, cl.x0, np.zeros(0)), watched)
    u0 = np.zeros(0)
    bound = bound_event(lambda t, x: system.output(t, x, u0), labels, watched) \
        if watched else None
    crossing = bound.crossing if bound is not None else {}

    steps: dict[str, list[Any]] = {"t": [], "x": []}

    def record_step(t: float, x: np.ndarray) -> float:
        # solve_ivp evaluates events once per accepted step (and at the start), in
        # increasing time; root finding revisits earlier times, which are skipped.
        # The record lets a failed run keep the states it reached.  The wall-clock
        # budget is checked here too (a replaced plant may not count evaluations).
        counter.check_wall()
        if not steps["t"] or t > steps["t"][-1]:
            steps["t"].append(float(t))
            steps["x"].append(np.array(x))
        return 1.0

    events = [record_step] + ([bound] if bound is not None else [])
    timepts = np.linspace(0.0, duration, n_points)
    counter.reset(duration, max_evaluations=s.max_evaluations, max_wall_s=s.max_wall_s)
    start = time.perf_counter()
    diagnostic = None
    try:
        resp = ct.input_output_response(
            system, timepts, 0.0, cl.x0, solve_ivp_method=s.method, ignore_errors=True,
            solve_ivp_kwargs={**kwargs, "events": events})
        if not resp.success:
            # A solver failure keeps the samples computed before it.
            diagnostic = failure_diagnostic(
                counter.last_t, f"integration failed at t = {counter.last_t:.4f} s "
                f"(last sample kept: t = {resp.time[-1]:.4f} s): {resp.message}")
    except BudgetExceeded as exc:
        # The budget ends the run as the fast path's step-size floor does: a failure
        # diagnostic, the accepted steps kept.
        resp = None
        if not steps["t"]:
            steps["t"].append(0.0)
            steps["x"].append(np.array(cl.x0, dtype=float))
        t_last = steps["t"][-1]
        diagnostic = failure_diagnostic(
            t_last, f"integration failed at t = {t_last:.4f} s: {exc}")
    except (ValueError, RuntimeError, ArithmeticError) as exc:
        resp = None
        diagnostic = failure_diagnostic(
            counter.last_t, f"integration failed at t = {counter.last_t:.4f} s: "
            f"{_domain_detail(exc, system, cl, steps)}")
    wall = time.perf_counter() - start
    counter.close()
    if diagnostic is not None:
        resp = _with_recorded_steps(system, resp, steps)
    completed = diagnostic is None and resp.time[-1] >= duration - 1e-9
    if diagnostic is None and not completed and not watched:
        diagnostic = failure_diagnostic(
            float(resp.time[-1]), f"integration ended at t = {resp.time[-1]:.4f} s before "
            f"the duration {duration} s")
    if diagnostic is None and not completed:
        if crossing and crossing["t"] > resp.time[-1]:
            resp = _append_sample(resp, crossing["t"], np.array(crossing["x"]),
                                  crossing["y"])
        diagnostic = stop_diagnostic(labels, float(resp.time[-1]), resp.outputs[:, -1],
                                     watched)
    trajectory = _recorded_trajectory(system, resp, steps)
    return RunResult(resp, completed, diagnostic, wall, counter.nfev, cl, trajectory)


def _domain_detail(exc: Exception, system: ct.InputOutputSystem, cl: ClosedLoop,
                   steps: dict[str, list[Any]]) -> str:
    """``exc``, or the model quantity that left its domain near the last accepted step."""
    plant = cl.blocks.get("plant")
    labels = list(system.state_labels)
    if not steps["x"] or plant is None or not all(
            f"plant_{k}" in labels for k in ("V", "h", "gamma", "alpha")):
        return str(exc)
    x = steps["x"][-1]
    state = [x[labels.index(f"plant_{k}")] for k in ("V", "h", "gamma", "alpha")]
    return explain_domain_error(exc, state, plant.params,
                                where=f"last accepted step, t = {steps['t'][-1]:.4f} s")


def _append_sample(resp: ct.TimeResponseData, t: float, x: np.ndarray,
                   y: np.ndarray) -> ct.TimeResponseData:
    """``resp`` with one more sample (the state at which a run stopped)."""
    return ct.TimeResponseData(
        np.append(resp.time, t), np.column_stack([resp.outputs, y]),
        np.column_stack([resp.states, x]), np.zeros((0, resp.time.size + 1)),
        output_labels=resp.output_labels, state_labels=resp.state_labels,
        input_labels=[], sysname=resp.sysname, issiso=False)


def _with_recorded_steps(system: ct.InputOutputSystem, resp: ct.TimeResponseData | None,
                         steps: dict[str, list[Any]]) -> ct.TimeResponseData:
    """A failed run's response: its samples, then the solver steps recorded after them."""
    t_last = resp.time[-1] if resp is not None and resp.time.size else -np.inf
    later = [i for i, t in enumerate(steps["t"]) if t > t_last]
    if resp is not None and resp.time.size and not later:
        return resp
    t_new = [steps["t"][i] for i in later]
    x_new = [steps["x"][i] for i in later]
    y_new = [system.output(t, x, np.zeros(0)) for t, x in zip(t_new, x_new)]
    if resp is not None and resp.time.size:
        times = np.concatenate([resp.time, t_new])
        states = np.column_stack([resp.states] + [x[:, None] for x in x_new])
        outputs = np.column_stack([resp.outputs] + [y[:, None] for y in y_new])
    else:
        times = np.asarray(t_new)
        states = np.column_stack(x_new)
        outputs = np.column_stack(y_new)
    return ct.TimeResponseData(
        times, outputs, states, np.zeros((0, len(times))),
        output_labels=system.output_labels, state_labels=system.state_labels,
        input_labels=[], sysname=system.name, issiso=False)


def _recorded_trajectory(system: ct.InputOutputSystem, resp: ct.TimeResponseData,
                         steps: dict[str, list[Any]]) -> Trajectory:
    """The run's :class:`Trajectory`: the recorded steps up to its last sample.

    ``solve_ivp`` records the full step in which a terminal event fired; the steps
    after the run's end (its located stop) are dropped and the end is the last node.
    """
    t_end = float(resp.time[-1])
    keep = [i for i, t in enumerate(steps["t"]) if t < t_end - 1e-12 * max(1.0, abs(t_end))]
    times = [steps["t"][i] for i in keep]
    states = [steps["x"][i] for i in keep]
    times.append(t_end)
    states.append(np.asarray(resp.states[:, -1], dtype=float))
    u = np.zeros(0)

    def outputs_at(ts: np.ndarray, xs: np.ndarray) -> np.ndarray:
        return np.column_stack([system.output(t, xs[:, i], u) for i, t in enumerate(ts)])

    return hermite_trajectory(times, np.column_stack(states),
                              lambda t, x: system.dynamics(t, x, u), outputs_at,
                              system.state_labels, system.output_labels)
