"""The control laws of An et al. (2020): the one formulation, eqs. (14)-(56).

Each function is a plain function of scalars, a parameter mapping ``p`` and an ``ops``
namespace (:mod:`ahv_analysis.ops`).  The python-control blocks
(:mod:`ahv_analysis.controllers.blocks`), the sympy expressions of the proofs and the
compiled fast path all call these functions; nothing else writes the laws again.

Parameter names carry the prefix of their block (``vfilt_``, ``hfilt_``, ``fpag_``,
``vgov_``, ``vel_``, ``alt_``, ``dist_``), because ``control.interconnect`` merges the
parameters of all blocks into one dictionary; after the prefix comes the name of the
scenario field the value comes from (``vel_kappa_V1`` is ``kappa_V1``,
``alt_beta_gamma_w0`` is ``beta_gamma_w0_deg`` in radians), so one quantity has one
name from the scenario to the law (``docs/controllers.md``).

Angles are in rad and rates in rad/s throughout; the gains act on radians
(``delta_c = -k_gamma e_gamma_tan`` gives rad), as the paper's laws are written.
"""

from collections.abc import Mapping
from typing import Any

from ahv_analysis.controllers.performance import TANGENT, ErrorTransform, bound, bound_rate
from ahv_analysis.ops import NUMERIC

__all__ = [
    "command_filter_rates",
    "fpa_governor_argument",
    "fpa_reference",
    "velocity_reference",
    "velocity_governor_rate",
    "velocity_regressors",
    "velocity_law",
    "altitude_law",
    "thrust_disturbance",
    "THETA_PHI_STATES",
]

THETA_PHI_STATES = ("ThetaPhi_hat_3", "ThetaPhi_hat_2", "ThetaPhi_hat_1", "ThetaPhi_hat_0")


def command_filter_rates(x, x_dot, command, zeta, omega_n):
    """Second-order command filter: ``x'' = wn^2 (r - x) - 2 zeta wn x'``.

    Returns ``(x_dot, x_ddot)``; the filter gives ``V_des, V_des_dot`` or
    ``h_ref, h_ref_dot``.
    """
    return x_dot, omega_n * omega_n * (command - x) - 2.0 * zeta * omega_n * x_dot


def fpa_governor_argument(h: Any, h_ref: Any, h_ref_dot: Any, V: Any, k_h: Any) -> Any:
    """Argument of the arcsine of the FPA reference governor (15)."""
    return (-k_h * (h - h_ref) + h_ref_dot) / V


def fpa_reference(h: Any, h_ref: Any, h_ref_dot: Any, V: Any, k_h: Any, ops: Any = NUMERIC) -> Any:
    """FPA reference ``gamma_ref = asin((-k_h (h - h_ref) + h_ref_dot) / V)``, eq. (15).

    Raises
    ------
    ValueError
        (numeric evaluation) when the argument leaves [-1, 1], instead of a NaN.
    """
    arg = fpa_governor_argument(h, h_ref, h_ref_dot, V, k_h)
    if ops is NUMERIC and not -1.0 <= arg <= 1.0:
        raise ValueError(
            f"FPA reference governor (15): arcsin argument (-k_h (h - h_ref) + "
            f"h_ref_dot)/V = {arg:.6g} is outside [-1, 1] (h = {h:.6g} ft, h_ref = "
            f"{h_ref:.6g} ft, h_ref_dot = {h_ref_dot:.6g} ft/s, V = {V:.6g} ft/s, "
            f"k_h = {k_h:.6g} 1/s)")
    return ops.asin(arg)


def velocity_reference(V_des, V_adj):
    """Governed velocity reference ``V_ref = V_des + V_adj``, eq. (14)."""
    return V_des + V_adj


def velocity_governor_rate(V_adj, Phi_com, Phi, thetaphi_psi, k_V):
    """``V_adj_dot = Theta_Phi_hat^T Psi_Phi (Sat(Phi_com) - Phi_com) - k_V V_adj`` (14)."""
    return thetaphi_psi * (Phi - Phi_com) - k_V * V_adj


def velocity_regressors(alpha, delta_c, delta_e, qbar, mass, S, ops=NUMERIC):
    """Regressors ``Psi_V`` (22) and ``Psi_Phi`` (24) of the velocity dynamics.

    Returns
    -------
    tuple
        ``(Psi_V, Psi_Phi)``: an 11-tuple and a 4-tuple [ft/s^2 per coefficient].
    """
    k = qbar * S / mass
    ca = ops.cos(alpha)
    a2 = alpha * alpha
    a3 = a2 * alpha
    psi_v = (k * a3 * ca, k * a2 * ca, k * alpha * ca, k * ca, -k * a2, -k * alpha, -k,
             -k * delta_c * delta_c, -k * delta_c, -k * delta_e * delta_e, -k * delta_e)
    kc = k * ca
    psi_phi = (kc * a3, kc * a2, kc * alpha, kc)
    return psi_v, psi_phi


def velocity_law(t, V, V_ref, V_des_dot, V_adj, gamma, alpha, delta_c, delta_e, qbar,
                 Phi, theta_hat, theta_phi_hat, p, ops=NUMERIC, *, transform=TANGENT,
                 prefix="vel_"):
    """Adaptive FER law (29) with the update laws (30), (31) and its projection.

    With ``transform`` another error transformation (for instance the logarithm of
    Bechlioulis and Rovithakis) takes the place of ``e_tan`` and its gain
    ``Upsilon_V = d e_tan / d e_V`` (26); the rest of the design is unchanged.

    Parameters
    ----------
    t : float
        Time [s].
    V, V_ref : float
        Velocity and its (governed) reference [ft/s].
    V_des_dot : float
        Rate of the filtered command [ft/s^2].
    V_adj : float
        Governor state of eq. (14) [ft/s].
    gamma, alpha, delta_c, delta_e : float
        Flight-path angle, angle of attack, surface deflections [rad].
    qbar : float
        Dynamic pressure [lbf/ft^2].
    Phi : float
        Applied (saturated) FER [-].
    theta_hat : float
        Estimate of the norm bound ``Theta`` of ``Theta_V`` [-].
    theta_phi_hat : sequence of 4 float
        Estimate of ``Theta_Phi = (C_T,Phi^3, ^2, ^1, ^0)`` [-].
    p : mapping
        ``vel_*`` parameters (see :func:`ahv_analysis.controllers.blocks.velocity_controller`).
    transform : ErrorTransform, optional
        The error transformation (default: the tangent of eq. (18)).
    prefix : str, optional
        Prefix of the parameter names (default ``"vel_"``).

    Returns
    -------
    dict
        ``Phi_com``, ``theta_hat_dot``, ``theta_phi_hat_dot`` (4-tuple), ``e_V``,
        ``beta_V``, ``e_V_nor``, ``e_V_<transform.name>`` (``e_V_tan``),
        ``Upsilon_V``, ``thetaphi_psi``, ``norm_psi_V``.
    """
    def q(key):
        return p[prefix + key]

    beta = bound(t, q("beta_V_w0"), q("beta_V_winf"), q("beta_V_tau"), ops)
    beta_dot = bound_rate(t, q("beta_V_w0"), q("beta_V_winf"), q("beta_V_tau"), ops)
    e_V = V - V_ref
    e_nor = e_V / beta
    e_tan = transform.value(e_nor, ops)                                     # (18)
    upsilon = transform.gain(e_nor, beta, ops)                               # (26)
    psi_v, psi_phi = velocity_regressors(alpha, delta_c, delta_e, qbar, q("mass"),
                                         q("S"), ops)
    norm_psi_v = ops.sqrt(sum(v * v for v in psi_v))
    thetaphi_psi = sum(a * b for a, b in zip(theta_phi_hat, psi_phi))
    robust = norm_psi_v * theta_hat * ops.tanh(
        q("c_tanh") * upsilon * e_tan * norm_psi_v * theta_hat / q("eps"))
    k_V = q("k_V")
    Phi_com = (-k_V * e_tan / upsilon + beta_dot * e_V / beta
               + q("g0") * ops.sin(gamma) + V_des_dot - k_V * V_adj
               - robust) / thetaphi_psi                                       # (29)
    theta_hat_dot = (upsilon * ops.abs(e_tan) * norm_psi_v
                     - q("kappa_V1") * theta_hat) / q("rho_V1")       # (30)
    rates = []
    for i, (est, reg) in enumerate(zip(theta_phi_hat, psi_phi)):
        raw = (upsilon * e_tan * reg * Phi - q("kappa_V2") * est) / q("rho_V2")  # (31)
        lo, hi = q(f"box_lo_{i}"), q(f"box_hi_{i}")
        outward = ops.or_(ops.and_(ops.le(est, lo), ops.lt(raw, 0.0)),
                          ops.and_(ops.ge(est, hi), ops.gt(raw, 0.0)))
        rates.append(ops.where(outward, 0.0, raw))                            # Proj
    return {
        "Phi_com": Phi_com, "theta_hat_dot": theta_hat_dot,
        "theta_phi_hat_dot": tuple(rates), "e_V": e_V, "beta_V": beta,
        "e_V_nor": e_nor, f"e_V_{transform.name}": e_tan, "Upsilon_V": upsilon,
        "thetaphi_psi": thetaphi_psi, "norm_psi_V": norm_psi_v,
    }


def alpha_nominal(t: Any, p: Mapping[str, Any], ops: Any = NUMERIC, *,
                  prefix: str = "alt_") -> tuple[Any, Any]:
    """Nominal AoA ``alpha_nom(t) = a exp(-r t) + b`` [rad] and its rate (Sect. 4)."""
    a, b = p[prefix + "alpha_nom_a"], p[prefix + "alpha_nom_b"]
    r = p[prefix + "alpha_nom_rate"]
    e = ops.exp(-r * t)
    return a * e + b, -r * a * e


def altitude_law(t: Any, gamma: Any, gamma_ref: Any, alpha: Any, Q: Any, p: Mapping[str, Any],
                 ops: Any = NUMERIC, *, transform: ErrorTransform = TANGENT,
                 prefix: str = "alt_") -> dict[str, Any]:
    """CDA law (41), virtual controls (35), (48) and the EDA law (56).

    With ``transform`` another error transformation takes the place of the tangent
    errors (39); the loop structure is unchanged.

    Parameters
    ----------
    t : float
        Time [s].
    gamma, gamma_ref : float
        Flight-path angle and its reference [rad].
    alpha : float
        Angle of attack [rad].
    Q : float
        Pitch rate [rad/s].
    p : mapping
        ``alt_*`` parameters (see :func:`ahv_analysis.controllers.blocks.altitude_controller`).
    transform, prefix : optional
        The error transformation (an ``ErrorTransform``, default: the tangent of eq.
        (39)) and the prefix of the parameter names (default ``"alt_"``).

    Returns
    -------
    dict
        ``delta_c``, ``delta_e`` [rad] and every intermediate: errors ``e_gamma``,
        ``e_alpha``, ``e_Q``, their normalized and transformed forms
        (``e_gamma_tan`` ...; the suffix is ``transform.name``), the bounds
        ``beta_gamma``, ``beta_alpha``, ``beta_Q``, the virtual controls ``v_alpha``,
        ``v_Q``, ``alpha_nom`` and the AoA band ``alpha_lo``, ``alpha_hi``.
    """
    def q(key):
        return p[prefix + key]

    b_g, b_a, b_q = (bound(t, q(f"beta_{loop}_w0"), q(f"beta_{loop}_winf"),
                           q(f"beta_{loop}_tau"), ops) for loop in ("gamma", "alpha", "Q"))
    a_nom, _ = alpha_nominal(t, p, ops, prefix=prefix)

    e_g = gamma - gamma_ref                                                  # (34)
    eg_nor = e_g / b_g                                                       # (38)
    eg_tan = transform.value(eg_nor, ops)                                    # (39)
    delta_c = -q("sign_g_gamma") * q("k_gamma") * eg_tan                     # (41)

    v_alpha = a_nom - e_g                                                    # (35)
    e_a = alpha - v_alpha
    ea_nor = e_a / b_a
    ea_tan = transform.value(ea_nor, ops)
    v_Q = -q("k_alpha") * ea_tan                                             # (48)

    e_q = Q - v_Q
    eq_nor = e_q / b_q
    eq_tan = transform.value(eq_nor, ops)
    delta_e = -q("sign_g_Q") * q("k_Q") * eq_tan                             # (56)

    limit_c, limit_e = q("limit_dc"), q("limit_de")
    if limit_c is not None:
        delta_c = ops.clip(delta_c, -limit_c, limit_c)
    if limit_e is not None:
        delta_e = ops.clip(delta_e, -limit_e, limit_e)
    band = b_g + b_a
    return {
        "delta_c": delta_c, "delta_e": delta_e,
        "e_gamma": e_g, "e_gamma_nor": eg_nor, f"e_gamma_{transform.name}": eg_tan,
        "e_alpha": e_a, "e_alpha_nor": ea_nor, f"e_alpha_{transform.name}": ea_tan,
        "e_Q": e_q, "e_Q_nor": eq_nor, f"e_Q_{transform.name}": eq_tan,
        "beta_gamma": b_g, "beta_alpha": b_a, "beta_Q": b_q,
        "v_alpha": v_alpha, "v_Q": v_Q, "alpha_nom": a_nom,
        "alpha_lo": a_nom - band, "alpha_hi": a_nom + band,
    }


def thrust_disturbance(t: Any, p: Mapping[str, Any], ops: Any = NUMERIC) -> Any:
    """Relative thrust disturbance ``d(t) = amp sin(w t + phi)`` (Sect. 4: 5 %)."""
    return p["dist_disturbance_amplitude"] * ops.sin(
        p["dist_disturbance_frequency"] * t + p["dist_disturbance_phase"])
