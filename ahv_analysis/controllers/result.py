"""The record of a run: its closed loop (:class:`ClosedLoop`) and outcome (:class:`RunResult`).

Both simulation paths return a :class:`RunResult`.  Nothing here imports
python-control, so a Monte Carlo worker flying compiled runs on plain arrays builds
real results without it.
"""

from __future__ import annotations

import dataclasses

import numpy as np

__all__ = ["ClosedLoop", "RunResult"]


@dataclasses.dataclass
class ClosedLoop:
    """An assembled closed loop ready to simulate.

    Attributes
    ----------
    system : control.InterconnectedSystem
        The interconnection (no external inputs).
    blocks : dict of str to control.NonlinearIOSystem
        The blocks by name.
    x0 : ndarray
        Initial state, in the order of ``system.state_labels``.
    scenario : Scenario
    trim : TrimResult
        The trim the plant starts at: of the plant it flies (``start = "consistent"``)
        or of the nominal model (``"zero-error"``).
    nominal_set, plant_set : ParameterSet
        The designer's nominal set and the (perturbed) set of the simulated plant.
    counter : _Progress
        Right-hand-side evaluation counter (and progress bar).
    start : Start
        How ``x0`` was found (:mod:`ahv_analysis.controllers.start`): the mode, the
        offsets from the trim, the commands at ``t = 0`` against the trim's inputs.
    """

    system: object
    blocks: dict
    x0: np.ndarray
    scenario: object
    trim: object
    nominal_set: object
    plant_set: object
    counter: object
    start: object = None


@dataclasses.dataclass
class RunResult:
    """Outcome of one closed-loop run.

    Attributes
    ----------
    response : control.TimeResponseData
        Every signal by name; ends at the stop time when a run stopped early.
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

    response: object
    completed: bool
    diagnostic: dict | None
    wall_time_s: float
    nfev: int
    closed_loop: ClosedLoop
    trajectory: object = None
