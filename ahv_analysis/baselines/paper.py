"""The paper's controller as ops-generic forms: the blocks its complexity is counted from.

:func:`paper_forms` gives the ``velocity`` and ``altitude`` forms of the laws (29) and
(30)-(33) with the scenario's parameters and a sample point, for the complexity measure
(:mod:`ahv_analysis.comparison.complexity`) and for the variants built on the paper's
laws (:mod:`ahv_analysis.baselines.auxiliary`); the controller registry lists it as
``tangent``'s forms.
"""

import dataclasses

from ahv_analysis.baselines.log_ppc import sample_point
from ahv_analysis.controllers.blocks import altitude_form, velocity_form
from ahv_analysis.controllers.scenario import controller_params
from ahv_analysis.model.parameters import load_parameters

__all__ = ["paper_forms"]


def paper_forms(scenario):
    """The paper's ``velocity`` and ``altitude`` blocks in ops-generic form.

    Parameters
    ----------
    scenario : Scenario
        Gains, bounds and trim of the laws.

    Returns
    -------
    dict
        ``{"velocity": ControllerForm, "altitude": ControllerForm}``, each with the
        sample point of the scenario's trim.
    """
    ctl = controller_params(scenario, load_parameters(scenario.params))
    point = sample_point(scenario, ctl["theta_phi0"])
    return {"velocity": dataclasses.replace(velocity_form(ctl["velocity"]), sample_point=point),
            "altitude": dataclasses.replace(altitude_form(ctl["altitude"]), sample_point=point)}
