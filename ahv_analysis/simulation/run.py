"""Flying one closed-loop run: the one entry point every caller goes through.

:func:`fly` takes a scenario and says which controller flies it (a name of the
controller registry, :data:`~ahv_analysis.baselines.registry.CONTROLLERS`; the paper's
``tangent`` is an entry like the baselines), on which engine (a name of the one
table, :data:`ahv_analysis.simulation.engines.ENGINES`), and
optionally the plant's coefficients (``plant_set=``), blocks replaced or added and
initial values.  The closed loop is assembled by
:func:`~ahv_analysis.controllers.closedloop.build_closed_loop` and integrated by the
engine; its initial state comes from one place, :mod:`ahv_analysis.controllers.start`
(``run_start`` on the python-control outputs, ``compiled_start`` on the compiled ones,
one rule); the result is a :class:`~ahv_analysis.controllers.closedloop.RunResult` on
every engine.  :func:`fly_compiled` is the same run on plain arrays, for a Monte Carlo
worker that has the compiled system and builds no python-control object.

Callers: the Monte Carlo worker and :func:`~ahv_analysis.simulation.montecarlo.simulator`,
the robustness map's worst-corner search, the comparison's runs, the robustness
report's reruns, the sensitivity study and (through it) the calibration.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING
import functools

import numpy as np

from ahv_analysis.controllers.result import ClosedLoop, RunResult

from ahv_analysis.simulation.engines import resolve_engine, simulate_with

# python-control and the controller registry are imported by the functions that build
# a closed loop: fly_compiled (a Monte Carlo worker) needs neither.

if TYPE_CHECKING:
    import control as ct

    from ahv_analysis.controllers.scenario import Scenario
    from ahv_analysis.model.parameters import ParameterSet
    from ahv_analysis.simulation.fast import FastSystem

__all__ = ["fly", "fly_compiled", "run_loop", "run_scenario"]


@functools.lru_cache(maxsize=16)
def _controller_blocks(controller: str,
                       scenario: Scenario) -> dict[str, ct.InputOutputSystem]:
    # A controller's blocks depend on the scenario alone (an LQR design takes 0.1 s):
    # made once per scenario, shared read-only by the closed loops built from them.
    from ahv_analysis.baselines.registry import get_controller

    return dict(get_controller(controller).blocks(scenario))


def run_loop(scenario: Scenario, *, controller: str = "tangent",
             plant_set: ParameterSet | None = None,
             replace: Mapping[str, ct.InputOutputSystem] | None = None,
             add: Mapping[str, ct.InputOutputSystem] | None = None,
             initial: Mapping[str, float] | None = None,
             progress: bool = False) -> ClosedLoop:
    """The closed loop :func:`fly` flies (parameters as :func:`fly`'s)."""
    from ahv_analysis.controllers.closedloop import build_closed_loop

    blocks = dict(_controller_blocks(controller, scenario))
    blocks.update(replace or {})
    return build_closed_loop(scenario, replace=blocks, add=add, initial=initial,
                             progress=progress, plant_set=plant_set)


def fly(scenario: Scenario, *, controller: str = "tangent", engine: str = "auto",
        plant_set: ParameterSet | None = None,
        replace: Mapping[str, ct.InputOutputSystem] | None = None,
        add: Mapping[str, ct.InputOutputSystem] | None = None,
        initial: Mapping[str, float] | None = None, monitor: bool | None = None,
        progress: bool = False) -> RunResult:
    """Fly one run of ``scenario``.

    Parameters
    ----------
    scenario : Scenario
    controller : str, optional
        A name of :data:`~ahv_analysis.baselines.registry.CONTROLLERS` (default the
        paper's ``tangent``); its blocks replace the defaults.
    engine : str, optional
        A name of :data:`ahv_analysis.simulation.engines.ENGINES` (``fast``,
        ``compiled-iosys``, ``reference``, or ``auto``: fast when it imports).
    plant_set : ParameterSet, optional
        The plant's coefficients (default: the scenario's draw).  This is how a run
        flies given coefficients (a worst-corner draw, a Monte Carlo run).
    replace, add, initial : mapping, optional
        Blocks over the controller's, more blocks, initial values by state label
        (:func:`~ahv_analysis.controllers.closedloop.build_closed_loop`).
    monitor : bool, optional
        Use the bound monitor (default: the controller's setting, ``monitored``).
    progress : bool, optional
        A progress bar on the reference engine.

    Returns
    -------
    RunResult

    Raises
    ------
    ValueError
        An unknown controller or engine.
    ScenarioError
        An initial error outside its bound (a monitored run).
    FastPathError
        A block the fast engine cannot compile.
    """
    from ahv_analysis.baselines.registry import get_controller

    spec = get_controller(controller)
    name = resolve_engine(engine)
    monitor = spec.monitored if monitor is None else bool(monitor)
    if name == "fast" and plant_set is not None and not (replace or add or initial):
        # Given coefficients on the compiled path: the scenario's closed loop, built
        # once, flies them through its parameter vector (a worst-corner search flies
        # thousands); nothing of it is changed.
        from ahv_analysis.simulation.fast import simulate_fast

        return simulate_fast(_template_loop(scenario, controller), monitor=monitor,
                             plant_set=plant_set)
    cl = run_loop(scenario, controller=controller, plant_set=plant_set, replace=replace,
                  add=add, initial=initial, progress=progress)
    return simulate_with(cl, name, monitor=monitor)


@functools.lru_cache(maxsize=8)
def _template_loop(scenario: Scenario, controller: str) -> ClosedLoop:
    return run_loop(scenario, controller=controller)


def fly_compiled(fast: FastSystem, scenario: Scenario, plant_set: ParameterSet, *,
                 base_params: Mapping[str, object], template: np.ndarray,
                 times: np.ndarray, monitor: bool,
                 sample_outputs: bool = False) -> RunResult:
    """One fast-path run on plain arrays: no python-control object is built.

    The run :func:`fly` makes on the ``fast`` engine, for a process that holds the
    compiled system already (a Monte Carlo worker): the parameter vector is
    ``base_params`` with the plant's entries of ``plant_set``, the initial state is
    :func:`~ahv_analysis.controllers.start.compiled_start` of ``plant_set``.

    Parameters
    ----------
    fast : FastSystem
    scenario : Scenario
    plant_set : ParameterSet
    base_params : mapping
        Every parameter of the compiled closed loop (``closed_loop.system.params``).
    template : ndarray
        The initial state of the scenario's own closed loop (``closed_loop.x0``): the
        values of the controller's states every run shares.
    times : ndarray
        Sample times [s].
    monitor : bool
    sample_outputs : bool, optional
        See :func:`ahv_analysis.simulation.fast.fast_run`.

    Returns
    -------
    RunResult
        Without ``response`` (``None``): the metrics read its ``trajectory``; its
        ``closed_loop`` holds the scenario, the plant set and the initial state, no
        system.
    """
    from ahv_analysis.controllers.start import compiled_start
    from ahv_analysis.model.plant import plant_params
    from ahv_analysis.simulation.fast import fast_run

    values = dict(base_params)
    values.update(plant_params(plant_set, choking=scenario.choking_model))
    params = fast.params_vector(values)
    start = compiled_start(scenario, fast, params, plant_set, template=template,
                           choking=scenario.choking_model)
    x0 = start.x0
    run = fast_run(fast, params, x0, times, rtol=scenario.rtol, atol=scenario.atol,
                   monitor=monitor, sample_outputs=sample_outputs)
    record = ClosedLoop(system=None, blocks={}, x0=x0, scenario=scenario, trim=None,
                        nominal_set=None, plant_set=plant_set, counter=None, start=start)
    return RunResult(None, run.completed, run.diagnostic, run.wall_time_s, run.nfev,
                     record, run.trajectory)


def run_scenario(scenario: Scenario, *,
                 replace: Mapping[str, ct.InputOutputSystem] | None = None,
                 progress: bool = False, duration: float | None = None) -> RunResult:
    """Build and simulate ``scenario`` on the reference engine, with the default blocks.

    :func:`~ahv_analysis.controllers.closedloop.build_closed_loop` then
    :func:`~ahv_analysis.simulation.reference.simulate`: :func:`fly` with
    ``engine="reference"`` and the closed loop's default blocks.

    Parameters
    ----------
    scenario : Scenario
        The scenario to fly.
    replace : mapping of str to control.InputOutputSystem, optional
        Blocks to use instead of the default ones, by block name (as
        :func:`~ahv_analysis.controllers.closedloop.build_closed_loop`).
    progress : bool, optional
        Show a progress bar over simulated time while it runs.
    duration : float, optional
        Simulated time [s] (default the scenario's).

    Returns
    -------
    RunResult
        The run, as :func:`~ahv_analysis.simulation.reference.simulate` returns it.

    Examples
    --------
    >>> from ahv_analysis import paper_scenario, run_scenario
    >>> run = run_scenario(paper_scenario(duration=1.0, n_points=11))
    >>> bool(run.completed), run.diagnostic
    (True, None)
    """
    from ahv_analysis.controllers.closedloop import build_closed_loop
    from ahv_analysis.simulation.reference import simulate

    cl = build_closed_loop(scenario, replace=replace, progress=progress)
    return simulate(cl, duration=duration)
