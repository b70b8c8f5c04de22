"""The initial state of a run (:func:`initial_state`), the one place a run's start is set.

Nothing here imports python-control: a Monte Carlo worker that flies compiled runs on
plain arrays calls it per run.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING
import functools
import math
import types

import numpy as np

from ahv_analysis.analysis.trim import find_trim
from ahv_analysis.controllers import blocks
from ahv_analysis.controllers.scenario import (controller_params, initial_references,
                                               parameter_sets)
from ahv_analysis.model.dynamics import STATES
from ahv_analysis.model.plant import plant_params

if TYPE_CHECKING:
    from ahv_analysis.controllers.scenario import Scenario
    from ahv_analysis.model.parameters import ParameterSet

__all__ = ["initial_state"]


def initial_state(scenario: Scenario, plant_set: ParameterSet,
                  state_labels: Sequence[str], *,
                  initial: Mapping[str, float] | None = None) -> np.ndarray:
    """The initial state of a run: the one place a run's start is set.

    Every run starts here, on both paths:
    :func:`~ahv_analysis.controllers.closedloop.build_closed_loop` sets
    ``ClosedLoop.x0`` from it, and a Monte Carlo worker flying on plain arrays calls it
    per run with the compiled system's labels.

    Parameters
    ----------
    scenario : Scenario
    plant_set : ParameterSet
        The simulated plant's coefficients.  (The plant starts at the trim of the
        designer's nominal model, so the start does not depend on them today.)
    state_labels : sequence of str
        The closed loop's states (``"<block>_<state>"``), in order.
    initial : mapping of str to float, optional
        Values over the defaults, by label.

    Returns
    -------
    ndarray
        In the order of ``state_labels``: the plant at its trim, the actuators at the
        trim inputs, the filters at the scenario's start, the velocity estimates as the
        scenario says, any other state 0, then ``initial``.

    Raises
    ------
    ValueError
        A label of ``initial`` that is not a state, or a value that is not finite.
    """
    labels = list(state_labels)
    values = dict(_default_start(scenario))
    for label, value in (initial or {}).items():
        if label not in labels:
            raise ValueError(f"initial: {label!r} is not a state of the closed loop; states "
                             f"are {', '.join(labels)}")
        if not np.isfinite(value):
            raise ValueError(f"initial[{label!r}] = {value!r} must be a finite number")
        values[label] = float(value)
    return np.array([values.get(label, 0.0) for label in labels], dtype=float)


@functools.lru_cache(maxsize=32)
def _nominal_trim(scenario):
    """The trim of the designer's nominal model at the scenario's initial condition."""
    s = scenario
    nominal = parameter_sets(s)[0]
    return find_trim(s.V0, s.h0, math.radians(s.gamma0_deg),
                     alpha=math.radians(s.alpha0_deg),
                     params=plant_params(nominal, choking=s.choking_model))


@functools.lru_cache(maxsize=32)
def _default_start(scenario):
    """Initial values by state label (the defaults of :func:`initial_state`)."""
    trim = _nominal_trim(scenario)
    theta_phi0 = controller_params(scenario, parameter_sets(scenario)[0])["theta_phi0"]
    values = {}
    for name, value in zip(STATES, trim.states):
        values[f"plant_{name}"] = float(value)
    # Actuators start where the trim holds the vehicle, at rest.
    values["canard_actuator_delta_c"] = trim.inputs[1]
    values["elevator_actuator_delta_e"] = trim.inputs[2]
    values["fer_lag_Phi_lag"] = trim.inputs[0]
    # The plant is at its trim; the references start offset by the initial errors.
    V_des0, h_ref0 = initial_references(scenario)
    values["vfilter_V_des"] = V_des0
    values["vfilter_V_des_dot"] = 0.0
    values["hfilter_h_ref"] = h_ref0
    values["hfilter_h_ref_dot"] = 0.0
    values["vgovernor_V_adj"] = 0.0
    values["velocity_theta_hat"] = scenario.theta_hat0
    for label, v in zip(blocks.VELOCITY_STATES[1:], theta_phi0):
        values[f"velocity_{label}"] = v
    return types.MappingProxyType(values)
