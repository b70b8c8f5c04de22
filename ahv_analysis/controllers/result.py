"""The record of a run: its closed loop (:class:`ClosedLoop`) and outcome (:class:`RunResult`).

Both simulation paths return a :class:`RunResult`.  Nothing here imports
python-control, so a Monte Carlo worker flying compiled runs on plain arrays builds
real results without it.
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

if TYPE_CHECKING:
    import control as ct

    from ahv_analysis.analysis.trim import TrimResult
    from ahv_analysis.controllers.scenario import Scenario
    from ahv_analysis.controllers.start import Start
    from ahv_analysis.controllers.trajectory import Trajectory
    from ahv_analysis.model.parameters import ParameterSet

__all__ = ["ClosedLoop", "RunResult", "RunCounter"]


class RunCounter(Protocol):
    """What a closed loop's evaluation counter does for a python-control run.

    The default plant calls it at each right-hand-side evaluation; it holds the run's
    budget (``max_evaluations``, ``max_wall_s``) and drives the progress bar
    (:func:`~ahv_analysis.controllers.closedloop.build_closed_loop` makes one).
    """

    nfev: int
    last_t: float

    def __call__(self, t: float) -> None:
        """Count one evaluation at time ``t`` [s] (raises past the budget)."""

    def reset(self, duration: float, *, max_evaluations: int | None = None,
              max_wall_s: float | None = None) -> None:
        """Start counting a run of ``duration`` [s] under the given budget."""

    def check_wall(self) -> None:
        """Raise once the run has used its wall-clock budget."""

    def close(self) -> None:
        """Close the progress bar."""


@dataclasses.dataclass
class ClosedLoop:
    """An assembled closed loop ready to simulate.

    Attributes
    ----------
    system : control.InterconnectedSystem or None
        The interconnection (no external inputs); ``None`` in the record of a run
        flown on plain arrays (:func:`ahv_analysis.simulation.run.fly_compiled`).
    blocks : dict of str to control.NonlinearIOSystem
        The blocks by name.
    x0 : ndarray
        Initial state, in the order of ``system.state_labels``.
    scenario : Scenario
    trim : TrimResult or None
        The trim the plant starts at: of the plant it flies (``start = "consistent"``)
        or of the nominal model (``"zero-error"``); ``None`` on plain arrays.
    nominal_set, plant_set : ParameterSet
        The designer's nominal set (``None`` on plain arrays) and the (perturbed) set
        of the simulated plant.
    counter : RunCounter or None
        Right-hand-side evaluation counter (and progress bar); ``None`` on plain arrays.
    start : Start or None
        How ``x0`` was found (:mod:`ahv_analysis.controllers.start`): the mode, the
        offsets from the trim, the commands at ``t = 0`` against the trim's inputs.
    """

    system: ct.InterconnectedSystem | None
    blocks: dict[str, ct.InputOutputSystem]
    x0: np.ndarray
    scenario: Scenario
    trim: TrimResult | None
    nominal_set: ParameterSet | None
    plant_set: ParameterSet
    counter: RunCounter | None
    start: Start | None = None


@dataclasses.dataclass
class RunResult:
    """Outcome of one closed-loop run.

    Attributes
    ----------
    response : control.TimeResponseData or None
        Every signal by name; ends at the stop time when a run stopped early.
        ``None`` for a run flown on plain arrays
        (:func:`ahv_analysis.simulation.run.fly_compiled`): read its ``trajectory``.
    completed : bool
        True when the run reached the scenario's duration.
    diagnostic : dict or None
        Why the run stopped early: ``time``, ``loop``, ``signal``, ``value``,
        ``bound``, ``message``.
    wall_time_s : float
        Wall time of the integration.
    nfev : int
        Right-hand-side evaluations of the closed loop.
    closed_loop : ClosedLoop
    trajectory : Trajectory or None
        Every accepted solver step and the interpolant between them
        (:mod:`ahv_analysis.controllers.trajectory`): what the run metrics read, so
        they do not depend on the output grid.  ``None`` when the run has no step
        record (the metrics then use the samples of ``response``).
    """

    response: ct.TimeResponseData | None
    completed: bool
    diagnostic: dict[str, Any] | None
    wall_time_s: float
    nfev: int
    closed_loop: ClosedLoop
    trajectory: Trajectory | None = None
