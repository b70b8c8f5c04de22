"""Actuator-aware designs within the paper's structure: free parameters and shipped designs.

A *variant* is a controller of the registry whose gains and bound functions are free
choices, each a field of :class:`~ahv_analysis.controllers.scenario.Scenario` (never a
block parameter): the design search (``ahv-analysis design``,
:mod:`ahv_analysis.commands.design`) looks for the values that let the most runs hold
every bound, complete the mission and stay off every actuator limit.

===========  ========================================================================
variant      free parameters (Scenario fields)
===========  ========================================================================
``tangent``  the paper's laws retuned: ``k_Q``, ``k_alpha``, ``beta_alpha_w0_deg``,
             ``beta_Q_w0_deg`` (the final bounds follow at the paper's ratios
             ``winf / w0``: 1/2 for the AoA bound, 4/14 for the pitch-rate bound)
``aux``      the same with the servo-aware auxiliary system
             (:mod:`ahv_analysis.baselines.auxiliary`), its ``aux_decay`` and
             ``aux_gain_scale``
===========  ========================================================================

Every value of the box keeps the conditions of the paper's theorem: positive gains,
``0 < winf < w0``, ``tau > 0`` (eq. (16)) and the initial errors inside the bounds
(checked by the scenario and by the closed loop's start).  The shipped designs
(:data:`DESIGNS`) are the results of the search recorded in ``docs/guide-design.md``;
:func:`designed_scenario` applies one to any scenario, which is how the registry's
``tangent_designed`` and ``tangent_aux`` build their blocks.
"""

import dataclasses
import math

__all__ = ["FreeParameter", "VARIANTS", "DESIGNS", "TIED", "SEARCHED", "designed_scenario",
           "parameters_from_vector", "variant_controller"]


@dataclasses.dataclass(frozen=True)
class FreeParameter:
    """One searched Scenario field, on a logarithmic scale between ``low`` and ``high``."""

    field: str
    low: float
    high: float

    def value(self, u):
        """The field's value at ``u`` in [0, 1] (log-uniform)."""
        return float(math.exp(math.log(self.low) + u * (math.log(self.high)
                                                        - math.log(self.low))))


_RETUNED = (FreeParameter("k_Q", 0.5, 25.0), FreeParameter("k_alpha", 0.01, 8.0),
            FreeParameter("beta_alpha_w0_deg", 0.4, 8.0),
            FreeParameter("beta_Q_w0_deg", 14.0, 280.0))

#: Free parameters of each variant.
VARIANTS = {
    "tangent": _RETUNED,
    "aux": _RETUNED + (FreeParameter("aux_decay", 0.1, 10.0),
                       FreeParameter("aux_gain_scale", 0.1, 10.0)),
}

#: Fields set from a free one: ``field: (source, factor)`` (the paper's ``winf / w0``).
TIED = {"beta_alpha_winf_deg": ("beta_alpha_w0_deg", 0.2 / 0.4),
        "beta_Q_winf_deg": ("beta_Q_w0_deg", 4.0 / 14.0)}

#: The registry controller that flies each variant's design.
_CONTROLLER = {"tangent": "tangent_designed", "aux": "tangent_aux"}
#: The registry controller a search flies (the candidate in the scenario's fields).
SEARCHED = {"tangent": "tangent", "aux": "aux_ppc"}

#: Shipped designs (Scenario fields), from ``ahv-analysis design`` (docs/guide-design.md).
DESIGNS = {
    "tangent": {"k_Q": 7.71735, "k_alpha": 0.0940833, "beta_alpha_w0_deg": 2.0243,
                "beta_Q_w0_deg": 202.21},
    "aux": {"k_Q": 2.59152, "k_alpha": 0.196607, "beta_alpha_w0_deg": 2.37023,
            "beta_Q_w0_deg": 68.1937, "aux_decay": 0.859225, "aux_gain_scale": 0.221105},
}


def parameters_from_vector(variant, u):
    """The Scenario fields of ``variant`` at the unit-cube point ``u`` (rounded to 6 digits)."""
    free = _free(variant)
    if len(u) != len(free):
        raise ValueError(f"u has {len(u)} entries; variant {variant!r} has {len(free)} "
                         "free parameters")
    return {p.field: float(f"{p.value(float(x)):.6g}") for p, x in zip(free, u)}


def designed_scenario(scenario, variant, parameters=None):
    """``scenario`` with a design of ``variant`` applied (default: the shipped one).

    Parameters
    ----------
    scenario : Scenario
    variant : str
        A key of :data:`VARIANTS`.
    parameters : mapping, optional
        Values of the variant's free fields (default :data:`DESIGNS`); the tied final
        bounds (:data:`TIED`) follow.

    Raises
    ------
    ValueError
        An unknown variant or a field that is not one of the variant's.
    """
    free = {p.field for p in _free(variant)}
    values = dict(DESIGNS[variant] if parameters is None else parameters)
    unknown = sorted(set(values) - free)
    if unknown:
        raise ValueError(f"parameters {unknown} are not free parameters of variant "
                         f"{variant!r} ({', '.join(sorted(free))})")
    for field, (source, factor) in TIED.items():
        if source in values:
            values[field] = values[source] * factor
    return scenario.replace(**values)


def variant_controller(variant):
    """The registry name of the controller that flies ``variant``'s designs."""
    _free(variant)
    return _CONTROLLER[variant]


def _free(variant):
    if variant not in VARIANTS:
        raise ValueError(f"variant {variant!r} is unknown; known: {', '.join(VARIANTS)}")
    return VARIANTS[variant]
