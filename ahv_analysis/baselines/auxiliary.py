"""The paper's altitude law with an auxiliary system for the elevator servo (``tangent_aux``).

A structural remedy of the prescribed-performance literature for input dynamics and
saturation: an auxiliary (anti-windup) system driven by the difference between what
the law commands and what the input can deliver, whose state is subtracted from the
tracking errors before the error transformation (Chen, Ge and Ren, *Automatica* 47(3),
2011, for input saturation; the compensated tracking errors of command-filtered
back-stepping, Farrell, Polycarpou, Sharma and Dong, *IEEE TAC* 54(6), 2009).  Here
the input's dynamics are the elevator servo itself, carried by the law as a model:

=========================  ==================================================================
state                      rate
=========================  ==================================================================
``de_model``,              the servo model driven by the law's command ``delta_e0``:
``de_model_rate``          :func:`~ahv_analysis.controllers.actuators.surface_actuator_rates`
                           with the scenario's ``surface_omega_n``, ``surface_zeta``,
                           ``surface_limit_deg``, ``surface_rate_limit_deg_s``
``chi_Q``                  ``-c chi_Q + g_Q_hat (de_model - delta_e0)``: the pitch rate
                           the servo's lag and limits take from the ideal response
``chi_alpha``              ``-c chi_alpha + chi_Q``: the AoA that pitch rate integrates to
=========================  ==================================================================

``c`` is ``aux_decay`` [1/s] and ``g_Q_hat`` the elevator's pitch effectiveness
``dQ'/d delta_e`` of the nominal model at the scenario's trim
(:func:`~ahv_analysis.analysis.linearize.linearize_at_trim`) times ``aux_gain_scale``.
The paper's law (:func:`~ahv_analysis.controllers.laws.altitude_law`, the one
formulation) is evaluated on the compensated signals ``alpha - chi_alpha`` and
``Q - chi_Q``, i.e. on the compensated errors ``e_alpha - chi_alpha`` and ``e_Q -
chi_Q``; its command ``delta_e0`` goes to the real servo.  The block's outputs
``e_alpha``, ``e_Q`` and their normalized forms are the *real* errors (the paper's
bounds are monitored and scored on them), ``chi_Q`` and ``chi_alpha`` are outputs too.

What it adds to the proof, and what it keeps (``docs/guide-design.md``): the paper's
argument applies to the compensated errors, which stay within the bounds; the real
errors stay within the bounds relaxed by the auxiliary states, ``|e_Q| < beta_Q +
|chi_Q|``, ``|e_alpha| < beta_alpha + |chi_alpha|``, and ``chi`` is bounded (a stable
linear filter of the bounded deviation ``de_model - delta_e0``) and decays at ``c``
once the servo delivers the command.  The paper's bounds on the real errors are then
kept only when the servo follows the law, which is what the runs measure; the
velocity loop and the FPA loop are the paper's, unchanged.
"""

import dataclasses
import functools
import math

from ahv_analysis.controllers import laws
from ahv_analysis.controllers.actuators import surface_actuator_rates
from ahv_analysis.controllers.blocks import ALTITUDE_INPUTS, ALTITUDE_OUTPUTS, altitude_form
from ahv_analysis.forms import block_from_form
from ahv_analysis.model.parameters import load_parameters
from ahv_analysis.ops import NUMERIC
from ahv_analysis.controllers.scenario import controller_params

__all__ = ["AUX_STATES", "AUX_OUTPUTS", "auxiliary_altitude_law", "auxiliary_params",
           "auxiliary_forms", "auxiliary_blocks", "elevator_effectiveness"]

AUX_STATES = ("de_model", "de_model_rate", "chi_Q", "chi_alpha")
AUX_OUTPUTS = ALTITUDE_OUTPUTS + ("chi_Q", "chi_alpha", "delta_e_model")
_PREFIX = "xalt_"


def auxiliary_altitude_law(t, x, gamma, gamma_ref, alpha, Q, p, ops=NUMERIC):
    """The compensated altitude law and its auxiliary system: ``(rates, outputs)``.

    Parameters
    ----------
    t : float
        Time [s].
    x : sequence of 4 float
        :data:`AUX_STATES`: servo model position [rad] and rate [rad/s], ``chi_Q``
        [rad/s], ``chi_alpha`` [rad].
    gamma, gamma_ref, alpha, Q : float
        As :func:`~ahv_analysis.controllers.laws.altitude_law` [rad, rad/s].
    p : mapping
        The ``xalt_*`` parameters (:func:`auxiliary_params`).

    Returns
    -------
    tuple
        ``(state rates, outputs)``; the outputs are :data:`AUX_OUTPUTS` with the real
        errors in ``e_alpha``, ``e_Q`` and their normalized forms.
    """
    de_model, de_rate, chi_q, chi_a = x
    r = laws.altitude_law(t, gamma, gamma_ref, alpha - chi_a, Q - chi_q, p, ops,
                          prefix=_PREFIX)
    command = r["delta_e"]
    servo = surface_actuator_rates(de_model, de_rate, command, p[_PREFIX + "aux_wn"],
                                   p[_PREFIX + "aux_zeta"], p[_PREFIX + "aux_pos_limit"],
                                   p[_PREFIX + "aux_rate_limit"], ops)
    decay = p[_PREFIX + "aux_decay"]
    chi_q_dot = -decay * chi_q + p[_PREFIX + "aux_gain"] * (servo["position"] - command)
    chi_a_dot = -decay * chi_a + chi_q
    out = {k: r[k] for k in ALTITUDE_OUTPUTS}
    e_a = r["e_alpha"] + chi_a
    e_q = r["e_Q"] + chi_q
    out.update(e_alpha=e_a, e_alpha_nor=e_a / r["beta_alpha"], e_Q=e_q,
               e_Q_nor=e_q / r["beta_Q"], chi_Q=chi_q, chi_alpha=chi_a,
               delta_e_model=servo["position"])
    return (servo["delta_dot"], servo["rate_dot"], chi_q_dot, chi_a_dot), out


def elevator_effectiveness(scenario):
    """``dQ'/d delta_e`` [1/s^2] of the nominal model at the scenario's trim."""
    return _effectiveness(scenario.params, scenario.choking_model, scenario.V0,
                          scenario.h0, scenario.gamma0_deg, scenario.alpha0_deg)


@functools.lru_cache(maxsize=8)
def _effectiveness(params, choking, V0, h0, gamma0_deg, alpha0_deg):
    from ahv_analysis.analysis.linearize import linearize_at_trim
    from ahv_analysis.analysis.trim import find_trim
    from ahv_analysis.model.plant import plant_params

    trim = find_trim(V0, h0, math.radians(gamma0_deg), alpha=math.radians(alpha0_deg),
                     params=plant_params(load_parameters(params)))
    sys = linearize_at_trim(trim).sys
    row = list(sys.state_labels).index("Q") if "Q" in sys.state_labels \
        else list(sys.output_labels).index("Q")
    col = list(sys.input_labels).index("delta_e")
    return float(sys.B[row, col])


def auxiliary_params(scenario):
    """The ``xalt_*`` parameters: the paper's altitude parameters and the auxiliary system's.

    The paper's ``alt_*`` (:func:`~ahv_analysis.controllers.scenario.controller_params`
    of ``scenario``) renamed, and ``aux_wn``, ``aux_zeta`` [rad/s, -], ``aux_pos_limit``
    [rad], ``aux_rate_limit`` [rad/s] (the scenario's servo), ``aux_decay`` [1/s],
    ``aux_gain`` [1/s^2].
    """
    ctl = controller_params(scenario, load_parameters(scenario.params))
    p = {"x" + k: v for k, v in ctl["altitude"].items()}
    p.update({_PREFIX + "aux_wn": float(scenario.surface_omega_n),
              _PREFIX + "aux_zeta": float(scenario.surface_zeta),
              _PREFIX + "aux_pos_limit": math.radians(scenario.surface_limit_deg),
              _PREFIX + "aux_rate_limit": math.radians(scenario.surface_rate_limit_deg_s),
              _PREFIX + "aux_decay": float(scenario.aux_decay),
              _PREFIX + "aux_gain": float(scenario.aux_gain_scale)
              * elevator_effectiveness(scenario)})
    return p


def _evaluate(t, x, u, p, ops=NUMERIC):
    gamma, gamma_ref, alpha, Q = u
    return auxiliary_altitude_law(t, x, gamma, gamma_ref, alpha, Q, p, ops)


def auxiliary_forms(scenario):
    """The variant's ``velocity`` (the paper's) and ``altitude`` blocks in ops-generic form."""
    from ahv_analysis.baselines.paper import paper_forms

    forms = paper_forms(scenario)
    altitude = dataclasses.replace(
        altitude_form(auxiliary_params(scenario), evaluate=_evaluate),
        states=AUX_STATES, outputs=AUX_OUTPUTS, inputs=ALTITUDE_INPUTS,
        sample_point=dict(forms["altitude"].sample_point, de_model=0.21,
                          de_model_rate=0.0, chi_Q=0.0, chi_alpha=0.0),
        model_knowledge=("sign of C_L^dc and C_M^de",
                         "elevator pitch effectiveness at the trim (g_Q_hat)",
                         "servo natural frequency, damping and limits"))
    return {"velocity": forms["velocity"], "altitude": altitude}


def auxiliary_blocks(scenario):
    """The variant's ``altitude`` block for ``replace=`` (the velocity law is the paper's)."""
    return {"altitude": block_from_form(auxiliary_forms(scenario)["altitude"])}
