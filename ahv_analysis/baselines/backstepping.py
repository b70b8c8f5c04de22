"""Adaptive back-stepping with one update law per uncertain coefficient.

The high-order kind of design the paper compares itself against: certainty-equivalence
laws on the rigid-body model with an estimate of every aerodynamic and propulsive
coefficient, the derivative of the virtual pitch-rate command supplied by a first-order
filter (dynamic surface control) and the derivative of ``gamma_ref`` by another.

Velocity (``velocity`` block, inputs of the paper's): with the regressors ``Psi_V``
(22) and ``Psi_Phi`` (24) of :func:`ahv_analysis.controllers.laws.velocity_regressors`,
``V_dot = Theta_V^T Psi_V + Theta_Phi^T Psi_Phi Phi - g sin(gamma)``, and::

    Phi_com = (-k_V e_V + V_des_dot - k_V V_adj + g sin(gamma) - Theta_V_hat^T Psi_V)
              / (Theta_Phi_hat^T Psi_Phi)
    Theta_V_hat_dot   = G_V e_V Psi_V       - kappa (Theta_V_hat - Theta_V0)    (11 laws)
    Theta_Phi_hat_dot = G_Phi e_V Psi_Phi Phi - kappa (Theta_Phi_hat - Theta_Phi0)  (4)

(``e_V = V - V_ref``; ``V_des_dot - k_V V_adj`` is the reference rate the paper's law
(29) uses with its governor (14)).

Altitude (``altitude`` block; it needs ``V``, ``qbar`` and the thrust ``T`` besides
the paper's four inputs, all plant outputs, so the swap still needs no scenario
change).  The thrust enters through the filter ``T_f_dot = (T - T_f) / tau_T``: ``T``
depends on ``Phi_com`` at once, and ``Phi_com`` on the surfaces, so using ``T``
directly would close an algebraic loop.  With ``bL = qbar S / (m V)``,
``bM = qbar S cbar``, the lift and moment regressors
``phi_L = (alpha, 1, delta_c, delta_e)`` and
``phi_M = (alpha^2, alpha, 1, delta_c, delta_e)`` of eqs. (7), (9), and the elastic
coupling of (5)-(6) neglected:

* FPA (``T`` below is ``T_f``): ``e_gamma = gamma - gamma_ref``, wanted
  ``gamma_dot = gamma_ref_dot - k_gamma e_gamma``; ``gamma_ref_dot`` from the filter
  ``gamma_f_dot = (gamma_ref - gamma_f) / tau_gamma``.
* AoA: ``e_alpha = alpha - (alpha_nom - e_gamma)`` (the paper's ``v_alpha`` (35)),
  which is the pitch-attitude error ``theta - (alpha_nom + gamma_ref)``, so
  ``e_alpha_dot = Q - alpha_nom_dot - gamma_ref_dot`` exactly, and
  ``Q_c = -k_alpha e_alpha + alpha_nom_dot + gamma_ref_dot``.
* Pitch rate: ``Q_f_dot = (Q_c - Q_f) / tau_Q``, ``e_Q = Q - Q_f``, wanted
  ``Q_dot = -k_Q e_Q + Q_f_dot - e_alpha``.
* The two wanted rates are linear in ``(delta_c, delta_e)``; the 2x2 system
  ``bL (L_dc delta_c + L_de delta_e) = r_gamma``, ``bM (M_dc delta_c + M_de delta_e) =
  r_Q`` is solved exactly (Cramer), with the determinant
  ``L_dc M_de - L_de M_dc`` kept away from zero by the projection.
* ``Theta_L_hat_dot = G_L e_gamma bL phi_L - kappa (...)`` (4 laws),
  ``Theta_M_hat_dot = G_M e_Q (bM / I) phi_M - kappa (...)`` (5 laws),
  ``I = Iyy - psi1 psi1' - psi2 psi2'``.

Every estimate is projected onto ``nominal ± box`` (``box_fraction`` of its nominal
magnitude), the paper's projection rule for (31).  The states are the estimates'
*deviations from the nominal model* (they start at zero, which is what the closed
loop sets for states it does not know) and the three filter states (``T_f`` as its
deviation from the thrust at the initial trim).  The law is defined
everywhere, so its runs are not bound-monitored; it reports ``e_V``, ``e_gamma`` with
the scenario's bounds for the comparison.

The two simulation paths agree on this law less closely than on the others, and only
in the estimates that sit on a projection edge.  The projection switches an
estimate's rate off once it is beyond its edge, so where it stops is the overshoot of
the step that crossed the edge: a few ``atol`` under each solver's error control, and
not the same for Radau and Rodas5P.  The estimate then stays there until its rate
turns inward.  Most boxes are wide against ``atol = 1e-6``, but ``CD_de`` and ``CD_dc``
(nominal 2.77e-4) have half-widths of 1.385e-4, so the same overshoot is a percent of
the box.  On the seed-2020 draw over 20 s at ``rtol = atol = 1e-6`` the three states
that differ most between the paths are the three on an edge: ``d_CD_de`` by 2.2 % of
its largest value (the fast path ended at 1.417e-4, 2.3 % beyond the edge, Radau at
1.387e-4), ``d_CD_dc`` 0.6 %, ``d_CT_0`` 0.4 %; every other state agrees within 5e-4.
At ``rtol = atol = 1e-9`` the ``d_CD_de`` difference falls to 0.045 %, so it is
tolerance, not a difference in the formulation; a longer run comes back to the edges
and the difference grows with it.  Both results are within the tolerance
of the switched dynamics; compare this law's estimates across the paths at tight
tolerances.  Measured on 2026-12-24: ``simulate`` and ``simulate_fast`` with
``monitor=False`` on ``build_closed_loop(paper_scenario(duration=20.0, n_points=201,
rtol=tol, atol=tol), replace=backstepping_blocks(...))``, the largest difference of
each state over the samples relative to its largest value.
"""

import dataclasses
import math

from ahv_analysis.analysis.trim import find_trim
from ahv_analysis.forms import ControllerForm, block_from_form
from ahv_analysis.controllers import laws
from ahv_analysis.controllers.blocks import VELOCITY_INPUTS
from ahv_analysis.controllers.performance import bound
from ahv_analysis.model.parameters import load_parameters
from ahv_analysis.model.plant import plant_params

__all__ = ["BacksteppingGains", "backstepping_params", "backstepping_forms",
           "backstepping_blocks", "THETA_V_KEYS", "THETA_PHI_KEYS", "THETA_L_KEYS",
           "THETA_M_KEYS"]

THETA_V_KEYS = ("CT_3", "CT_2", "CT_1", "CT_0", "CD_alpha2", "CD_alpha", "CD_0",
                "CD_dc2", "CD_dc", "CD_de2", "CD_de")
THETA_PHI_KEYS = ("CTPhi_3", "CTPhi_2", "CTPhi_1", "CTPhi_0")
THETA_L_KEYS = ("CL_alpha", "CL_0", "CL_dc", "CL_de")
THETA_M_KEYS = ("CM_alpha2", "CM_alpha", "CM_0", "CM_dc", "CM_de")
_ALTITUDE_INPUTS = ("gamma", "gamma_ref", "alpha", "Q", "V", "qbar", "T")
_FILTER_STATES = ("gamma_f", "Q_f", "T_f")
_VELOCITY_OUTPUTS = ("Phi_com", "thetaphi_psi", "e_V", "beta_V", "e_V_nor")
_ALTITUDE_OUTPUTS = ("delta_c", "delta_e", "e_gamma", "e_gamma_nor", "beta_gamma",
                     "alpha_nom", "alpha_lo", "alpha_hi", "e_alpha", "e_Q")


@dataclasses.dataclass(frozen=True)
class BacksteppingGains:
    """Gains of the adaptive back-stepping baseline.

    Parameters
    ----------
    k_gamma, k_alpha, k_Q : float
        Error decay rates of the FPA, AoA and pitch-rate loops [1/s].
    tau_gamma, tau_Q, tau_T : float
        Time constants of the ``gamma_ref``, ``Q_c`` and thrust filters [s].
    G_V, G_Phi : float
        Adaptation gains of the thrust/drag and thrust-per-FER estimates [s^2/ft^2]
        (estimate rate [1/s] per velocity error [ft/s] times regressor [ft/s^2]).
    G_L : float
        Adaptation gain of the lift estimates [1/rad] (rate [1/s] per FPA error [rad]
        times ``bL`` [1/s]).
    G_M : float
        Adaptation gain of the moment estimates [s^2/rad] (rate [1/s] per pitch-rate
        error [rad/s] times ``bM / I`` [1/s^2]).
    kappa : float
        Leakage towards the nominal model [1/s].
    box_fraction : float
        Half-width of each estimate's projection box, a fraction of its nominal
        magnitude, in (0, 1).
    """

    k_gamma: float = 1.0
    k_alpha: float = 2.0
    k_Q: float = 5.0
    tau_gamma: float = 0.05
    tau_Q: float = 0.05
    tau_T: float = 0.1
    G_V: float = 1e-5
    G_Phi: float = 1e-5
    G_L: float = 500.0
    G_M: float = 0.5
    kappa: float = 0.05
    box_fraction: float = 0.5

    def __post_init__(self):
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) \
                    or not math.isfinite(value) or not value > 0.0:
                raise ValueError(f"BacksteppingGains {f.name} = {value!r} must be a "
                                 "finite number > 0")
        if not self.box_fraction < 1.0:
            raise ValueError(f"BacksteppingGains box_fraction = {self.box_fraction!r} "
                             "must be < 1 (the estimates keep their nominal sign)")


def backstepping_params(scenario, gains=None):
    """Parameters of the two blocks: ``{"velocity": {...}, "altitude": {...}}``."""
    gains = BacksteppingGains() if gains is None else gains
    if not isinstance(gains, BacksteppingGains):
        raise TypeError(f"gains must be a BacksteppingGains, got {type(gains).__name__}")
    n = load_parameters(scenario.params)
    s = scenario
    choking = s.choking_model
    trim = find_trim(s.V0, s.h0, math.radians(s.gamma0_deg),
                     alpha=math.radians(s.alpha0_deg),
                     params=plant_params(n, choking=choking))
    vel = {"abv_k_V": s.k_V, "abv_mass": n["mass"], "abv_S": n["S"], "abv_g0": n["g0"],
           "abv_G_V": gains.G_V, "abv_G_Phi": gains.G_Phi, "abv_kappa": gains.kappa,
           "abv_beta_V_w0": s.beta_V_w0, "abv_beta_V_winf": s.beta_V_winf,
           "abv_beta_V_tau": s.beta_V_tau}
    for key in THETA_V_KEYS + THETA_PHI_KEYS:
        vel[f"abv_{key}"] = n[key]
        vel[f"abv_box_{key}"] = gains.box_fraction * abs(n[key])
    bg, ba = s.beta_gamma, s.beta_alpha
    alt = {"aba_k_gamma": gains.k_gamma, "aba_k_alpha": gains.k_alpha,
           "aba_k_Q": gains.k_Q, "aba_tau_gamma": gains.tau_gamma,
           "aba_tau_Q": gains.tau_Q, "aba_tau_T": gains.tau_T,
           "aba_T0": trim.signals["T"], "aba_G_L": gains.G_L, "aba_G_M": gains.G_M,
           "aba_kappa": gains.kappa, "aba_mass": n["mass"], "aba_S": n["S"],
           "aba_cbar": n["cbar"], "aba_g0": n["g0"], "aba_zT": n["zT"],
           "aba_I": n["Iyy"] - n["psi1"] * n["psi1p"] - n["psi2"] * n["psi2p"],
           "aba_beta_gamma_w0": bg.w0, "aba_beta_gamma_winf": bg.winf,
           "aba_beta_gamma_tau": bg.tau, "aba_beta_alpha_w0": ba.w0,
           "aba_beta_alpha_winf": ba.winf, "aba_beta_alpha_tau": ba.tau,
           "aba_alpha_nom_a": math.radians(s.alpha_nom_a_deg),
           "aba_alpha_nom_b": math.radians(s.alpha_nom_b_deg),
           "aba_alpha_nom_rate": s.alpha_nom_rate}
    for key in THETA_L_KEYS + THETA_M_KEYS:
        alt[f"aba_{key}"] = n[key]
        alt[f"aba_box_{key}"] = gains.box_fraction * abs(n[key])
    return {"velocity": vel, "altitude": alt}


def backstepping_forms(scenario, gains=None):
    """The two blocks in ops-generic form (:class:`ControllerForm`)."""
    params = backstepping_params(scenario, gains)
    v_states = tuple(f"d_{k}" for k in THETA_V_KEYS + THETA_PHI_KEYS)
    a_states = _FILTER_STATES + tuple(f"d_{k}" for k in THETA_L_KEYS + THETA_M_KEYS)
    point = {"t": 1.0, "V": scenario.V0, "V_ref": scenario.V0 - 1.0, "V_des_dot": 1.0,
             "V_adj": 0.0, "gamma": 1e-4, "gamma_ref": 0.0,
             "alpha": scenario.alpha_nom(1.0), "delta_c": -0.08, "delta_e": 0.21,
             "qbar": 1500.0, "Phi": 0.32, "Q": 0.0, "T": 8000.0,
             **{k: 0.0 for k in v_states + a_states}}
    velocity = ControllerForm(
        name="velocity", inputs=VELOCITY_INPUTS, states=v_states,
        outputs=_VELOCITY_OUTPUTS, control_outputs=("Phi_com", "thetaphi_psi"),
        evaluate=_velocity_evaluate, params=params["velocity"], estimates=v_states,
        derivatives_needed=("V_des_dot",),
        model_knowledge=("mass, S, g", "structure of the thrust and drag model",
                         "nominal value of every thrust and drag coefficient"),
        positive_inputs=("qbar",), sample_point=point)
    altitude = ControllerForm(
        name="altitude", inputs=_ALTITUDE_INPUTS, states=a_states,
        outputs=_ALTITUDE_OUTPUTS, control_outputs=("delta_c", "delta_e"),
        evaluate=_altitude_evaluate, params=params["altitude"],
        estimates=a_states[len(_FILTER_STATES):],
        model_knowledge=("mass, S, cbar, g, zT, pitch inertia with elastic coupling",
                         "structure of the lift and moment model",
                         "nominal value of every lift and moment coefficient",
                         "thrust T"),
        positive_inputs=("V", "qbar"), sample_point=point)
    return {"velocity": velocity, "altitude": altitude}


def backstepping_blocks(scenario, gains=None):
    """The back-stepping ``velocity`` and ``altitude`` blocks for ``replace=``."""
    return {name: block_from_form(form)
            for name, form in backstepping_forms(scenario, gains).items()}


def _projected(rate, deviation, half_width, ops):
    """The paper's projection: no motion outward at the box edge."""
    outward = ops.or_(ops.and_(ops.le(deviation, -half_width), ops.lt(rate, 0.0)),
                      ops.and_(ops.ge(deviation, half_width), ops.gt(rate, 0.0)))
    return ops.where(outward, 0.0, rate)


def _velocity_evaluate(t, x, u, p, ops):
    V, V_ref, V_des_dot, V_adj, gamma, alpha, dc, de, qbar, Phi = u
    keys_v, keys_phi = THETA_V_KEYS, THETA_PHI_KEYS
    est_v = [p[f"abv_{k}"] + d for k, d in zip(keys_v, x[:len(keys_v)])]
    est_phi = [p[f"abv_{k}"] + d for k, d in zip(keys_phi, x[len(keys_v):])]
    psi_v, psi_phi = laws.velocity_regressors(alpha, dc, de, qbar, p["abv_mass"],
                                              p["abv_S"], ops)
    e_V = V - V_ref
    thetaphi_psi = sum(a * b for a, b in zip(est_phi, psi_phi))
    k_V = p["abv_k_V"]
    Phi_com = (-k_V * e_V + V_des_dot - k_V * V_adj + p["abv_g0"] * ops.sin(gamma)
               - sum(a * b for a, b in zip(est_v, psi_v))) / thetaphi_psi
    rates = []
    for k, d, reg in zip(keys_v, x[:len(keys_v)], psi_v):
        raw = p["abv_G_V"] * e_V * reg - p["abv_kappa"] * d
        rates.append(_projected(raw, d, p[f"abv_box_{k}"], ops))
    for k, d, reg in zip(keys_phi, x[len(keys_v):], psi_phi):
        raw = p["abv_G_Phi"] * e_V * reg * Phi - p["abv_kappa"] * d
        rates.append(_projected(raw, d, p[f"abv_box_{k}"], ops))
    beta = bound(t, p["abv_beta_V_w0"], p["abv_beta_V_winf"], p["abv_beta_V_tau"], ops)
    return tuple(rates), {"Phi_com": Phi_com, "thetaphi_psi": thetaphi_psi, "e_V": e_V,
                          "beta_V": beta, "e_V_nor": e_V / beta}


def _altitude_evaluate(t, x, u, p, ops):
    gamma, gamma_ref, alpha, Q, V, qbar, T = u
    gamma_f, Q_f, T_f_dev = x[0], x[1], x[2]
    nF, nL = len(_FILTER_STATES), len(THETA_L_KEYS)
    dev_L, dev_M = x[nF:nF + nL], x[nF + nL:]
    T_f = p["aba_T0"] + T_f_dev
    L_a, L_0, L_dc, L_de = [p[f"aba_{k}"] + d for k, d in zip(THETA_L_KEYS, dev_L)]
    M_a2, M_a, M_0, M_dc, M_de = [p[f"aba_{k}"] + d for k, d in zip(THETA_M_KEYS, dev_M)]
    m, inertia = p["aba_mass"], p["aba_I"]
    bL = qbar * p["aba_S"] / (m * V)
    bM = qbar * p["aba_S"] * p["aba_cbar"]

    e_g = gamma - gamma_ref
    gamma_ref_dot = (gamma_ref - gamma_f) / p["aba_tau_gamma"]
    a_nom, a_nom_dot = laws.alpha_nominal(t, p, ops, prefix="aba_")
    e_a = alpha - (a_nom - e_g)
    Q_c = -p["aba_k_alpha"] * e_a + a_nom_dot + gamma_ref_dot
    Q_f_dot = (Q_c - Q_f) / p["aba_tau_Q"]
    e_q = Q - Q_f

    r_gamma = (gamma_ref_dot - p["aba_k_gamma"] * e_g - T_f * ops.sin(alpha) / (m * V)
               + p["aba_g0"] * ops.cos(gamma) / V - bL * (L_a * alpha + L_0)) / bL
    r_Q = (inertia * (-p["aba_k_Q"] * e_q + Q_f_dot - e_a) - p["aba_zT"] * T_f
           - bM * (M_a2 * alpha * alpha + M_a * alpha + M_0)) / bM
    det = L_dc * M_de - L_de * M_dc
    delta_c = (r_gamma * M_de - r_Q * L_de) / det
    delta_e = (L_dc * r_Q - M_dc * r_gamma) / det

    gL = p["aba_G_L"] * e_g * bL
    gM = p["aba_G_M"] * e_q * bM / inertia
    rates = [gamma_ref_dot, Q_f_dot, (T - T_f) / p["aba_tau_T"]]
    for k, d, reg in zip(THETA_L_KEYS, dev_L, (alpha, 1.0, delta_c, delta_e)):
        rates.append(_projected(gL * reg - p["aba_kappa"] * d, d, p[f"aba_box_{k}"], ops))
    for k, d, reg in zip(THETA_M_KEYS, dev_M,
                         (alpha * alpha, alpha, 1.0, delta_c, delta_e)):
        rates.append(_projected(gM * reg - p["aba_kappa"] * d, d, p[f"aba_box_{k}"], ops))
    b_g, b_a = (bound(t, p[f"aba_beta_{loop}_w0"], p[f"aba_beta_{loop}_winf"],
                      p[f"aba_beta_{loop}_tau"], ops) for loop in ("gamma", "alpha"))
    return tuple(rates), {
        "delta_c": delta_c, "delta_e": delta_e, "e_gamma": e_g,
        "e_gamma_nor": e_g / b_g, "beta_gamma": b_g, "alpha_nom": a_nom,
        "alpha_lo": a_nom - b_g - b_a, "alpha_hi": a_nom + b_g + b_a,
        "e_alpha": e_a, "e_Q": e_q}
