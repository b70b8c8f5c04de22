"""The controllers of the comparison, by name.

===========  ============================================================================  =========
name         controller                                                                    monitored
===========  ============================================================================  =========
``tangent``  the paper's: tangent-error PPC, adaptive FER law (29)-(31), CDA (41) and EDA  yes
             (56) laws (:mod:`ahv_analysis.controllers.blocks`)
``log_ppc``  the same design with the logarithmic transform of Bechlioulis and Rovithakis  yes
             (:mod:`ahv_analysis.baselines.log_ppc`)
``lqr``      decentralised LQR with integral action at the initial trim                    no
             (:mod:`ahv_analysis.baselines.lqr`)
``abs``      adaptive back-stepping (dynamic surface), one update law per uncertain        no
             coefficient (:mod:`ahv_analysis.baselines.backstepping`)
===========  ============================================================================  =========

Beyond the paper (``docs/guide-design.md``), designs for second-order servos:

====================  ===================================================================  =========
name                  controller                                                           monitored
====================  ===================================================================  =========
``tangent_designed``  the paper's blocks with the shipped retuned gains and bounds         yes
                      (:data:`ahv_analysis.baselines.designed.DESIGNS` ``["tangent"]``)
``aux_ppc``           the paper's laws with the servo-aware auxiliary system, gains and    yes
                      bounds as the scenario gives them (:mod:`~ahv_analysis.baselines.
                      auxiliary`)
``tangent_aux``       ``aux_ppc`` with its shipped design (``DESIGNS["aux"]``)             yes
====================  ===================================================================  =========

Each entry gives the replacement blocks for a scenario (``replace=`` of
:func:`~ahv_analysis.controllers.closedloop.build_closed_loop`; the default blocks for
``tangent``), the ops-generic forms its complexity is measured from, and whether its
runs use the bound monitor (:mod:`ahv_analysis.comparison.runs`).  The paper's forms
call :func:`ahv_analysis.controllers.laws.velocity_law` and
:func:`~ahv_analysis.controllers.laws.altitude_law`, the functions its blocks run.
"""

import dataclasses
from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING

from ahv_analysis.baselines.auxiliary import auxiliary_blocks, auxiliary_forms
from ahv_analysis.baselines.backstepping import backstepping_blocks, backstepping_forms
from ahv_analysis.baselines.log_ppc import log_ppc_blocks, log_ppc_forms
from ahv_analysis.baselines.lqr import design_lqr, lqr_blocks, lqr_forms
from ahv_analysis.baselines.designed import designed_scenario
from ahv_analysis.baselines.paper import paper_forms
from ahv_analysis.forms import ControllerForm, block_from_form

if TYPE_CHECKING:
    import control as ct

    from ahv_analysis.controllers.scenario import Scenario

__all__ = ["ControllerSpec", "CONTROLLERS", "COMPARED", "get_controller", "paper_forms"]


@dataclasses.dataclass(frozen=True)
class ControllerSpec:
    """One controller of the comparison.

    Attributes
    ----------
    name : str
    description : str
    blocks : callable
        ``blocks(scenario) -> dict`` of replacement blocks (empty: the defaults).
    forms : callable
        ``forms(scenario) -> dict`` of :class:`ControllerForm` by block name.
    monitored : bool
        Runs use the bound monitor (the law is undefined beyond the bounds).
    """

    name: str
    description: str
    blocks: "Callable[[Scenario], Mapping[str, ct.InputOutputSystem]]"
    forms: "Callable[[Scenario], Mapping[str, ControllerForm]]"
    monitored: bool


def _lqr_blocks(scenario):
    return lqr_blocks(design_lqr(scenario), scenario)


def _lqr_forms(scenario):
    return lqr_forms(design_lqr(scenario), scenario)


def _designed_blocks(scenario):
    # The paper's altitude block on the designed scenario (the velocity law is unchanged).
    altitude = paper_forms(designed_scenario(scenario, "tangent"))["altitude"]
    return {"altitude": block_from_form(altitude)}


def _designed_forms(scenario):
    return paper_forms(designed_scenario(scenario, "tangent"))


def _aux_designed_blocks(scenario):
    return auxiliary_blocks(designed_scenario(scenario, "aux"))


def _aux_designed_forms(scenario):
    return auxiliary_forms(designed_scenario(scenario, "aux"))


CONTROLLERS = {
    "tangent": ControllerSpec(
        "tangent", "An et al. (2020): tangent-error PPC, adaptive FER, CDA + EDA",
        lambda scenario: {}, paper_forms, True),
    "log_ppc": ControllerSpec(
        "log_ppc", "Bechlioulis-Rovithakis logarithmic-error PPC, same design otherwise",
        log_ppc_blocks, log_ppc_forms, True),
    "lqr": ControllerSpec(
        "lqr", "decentralised LQR with integral action at the initial trim",
        _lqr_blocks, _lqr_forms, False),
    "abs": ControllerSpec(
        "abs", "adaptive back-stepping, one update law per uncertain coefficient",
        backstepping_blocks, backstepping_forms, False),
    "tangent_designed": ControllerSpec(
        "tangent_designed", "the paper's laws retuned for second-order servos (design)",
        _designed_blocks, _designed_forms, True),
    "aux_ppc": ControllerSpec(
        "aux_ppc", "the paper's laws with a servo-aware auxiliary system (scenario gains)",
        auxiliary_blocks, auxiliary_forms, True),
    "tangent_aux": ControllerSpec(
        "tangent_aux", "the paper's laws with a servo-aware auxiliary system (design)",
        _aux_designed_blocks, _aux_designed_forms, True),
}


#: The controllers ``compare`` runs by default (the paper's and its three baselines);
#: the designs beyond the paper are named with ``--controllers``.
COMPARED = ("tangent", "log_ppc", "lqr", "abs")


def get_controller(name: str) -> ControllerSpec:
    """The :class:`ControllerSpec` called ``name`` (one of :data:`CONTROLLERS`)."""
    if name not in CONTROLLERS:
        raise ValueError(f"controller {name!r} is unknown; known: {', '.join(CONTROLLERS)}")
    return CONTROLLERS[name]
