"""Reference and control blocks as named python-control ``NonlinearIOSystem`` objects.

Each factory wraps one law of :mod:`ahv_analysis.controllers.laws` (the one
formulation).  Signals are in native units (ft, ft/s, rad, rad/s); parameter names
carry the block's prefix so that ``control.interconnect`` can merge them safely.

=====================  ===================================  ==============================
block (default name)   inputs                               outputs
=====================  ===================================  ==============================
``vfilter``            --                                   V_des, V_des_dot
``hfilter``            --                                   h_ref, h_ref_dot
``fpa_governor``       h, V, h_ref, h_ref_dot               gamma_ref
``vgovernor``          V_des, Phi_com, Phi, thetaphi_psi    V_ref, V_adj
``velocity``           V, V_ref, V_des_dot, V_adj, gamma,   Phi_com, thetaphi_psi, e_V,
                       alpha, delta_c, delta_e, qbar, Phi   beta_V, e_V_nor, theta_hat
``altitude``           gamma, gamma_ref, alpha, Q           delta_c, delta_e, errors,
                                                            bounds, band (see below)
``disturbance``        --                                   thrust_dist
=====================  ===================================  ==============================

Every block is built from its :class:`~ahv_analysis.forms.ControllerForm` by
:func:`~ahv_analysis.forms.block_from_form` and carries it (``block.form``): the
python-control block runs the form's ``evaluate`` with numeric ops, the compiled fast
path evaluates the very same function on symbols.

``control.interconnect`` resolves the static signals by evaluating every block's
output function repeatedly, the first time with all inputs zero.  A velocity
``V <= 0`` or a dynamic pressure ``qbar <= 0`` can only come from that first,
unresolved pass, so the FPA governor and the velocity law return zeros for it instead
of dividing by zero (the form's ``positive_inputs``); every later pass sees the real
signals.
"""

import functools

import numpy as np

from ahv_analysis.controllers import laws
from ahv_analysis.controllers.performance import TANGENT
from ahv_analysis.forms import ControllerForm, block_from_form
from ahv_analysis.ops import NUMERIC

__all__ = [
    "command_filter",
    "fpa_governor",
    "velocity_governor",
    "velocity_controller",
    "velocity_evaluate",
    "altitude_evaluate",
    "velocity_form",
    "altitude_form",
    "altitude_controller",
    "disturbance_source",
    "ALTITUDE_OUTPUTS",
    "VELOCITY_OUTPUTS",
    "VELOCITY_INPUTS",
    "ALTITUDE_INPUTS",
    "VELOCITY_STATES",
]

VELOCITY_INPUTS = ("V", "V_ref", "V_des_dot", "V_adj", "gamma", "alpha", "delta_c",
                   "delta_e", "qbar", "Phi")
VELOCITY_STATES = ("theta_hat",) + laws.THETA_PHI_STATES
ALTITUDE_INPUTS = ("gamma", "gamma_ref", "alpha", "Q")
VELOCITY_OUTPUTS = ("Phi_com", "thetaphi_psi", "e_V", "beta_V", "e_V_nor", "theta_hat")
ALTITUDE_OUTPUTS = (
    "delta_c", "delta_e", "e_gamma", "e_gamma_nor", "e_alpha", "e_alpha_nor", "e_Q",
    "e_Q_nor", "beta_gamma", "beta_alpha", "beta_Q", "v_alpha", "v_Q", "alpha_nom",
    "alpha_lo", "alpha_hi",
)


def _command_name(signal):
    """The scenario field of ``signal``'s step command: ``V_des`` -> ``V_cmd``."""
    return signal.split("_", 1)[0] + "_cmd"


def _filter_evaluate(t, x, u, p, ops=NUMERIC, *, signal, prefix):
    rates = laws.command_filter_rates(x[0], x[1], p[prefix + _command_name(signal)],
                                      p[f"{prefix}filter_zeta"],
                                      p[f"{prefix}filter_omega_n"])
    return rates, {signal: x[0], f"{signal}_dot": x[1]}


def command_filter(signal, *, command, initial, zeta, omega_n, prefix, name):
    """Second-order command filter giving ``<signal>`` and ``<signal>_dot``.

    Parameters
    ----------
    signal : str
        Output name (``"V_des"`` or ``"h_ref"``).
    command : float
        Step command [unit of the signal].
    initial : float
        Initial value of the filter state (stored in ``<prefix>initial``; the
        simulation's initial state sets it).
    zeta : float
        Damping ratio [-], > 0.
    omega_n : float
        Natural frequency [rad/s], > 0.
    prefix : str
        Parameter prefix (``"vfilt_"``, ``"hfilt_"``): the parameters are
        ``<prefix>V_cmd`` (the command of ``V_des``; ``h_cmd`` of ``h_ref``),
        ``<prefix>filter_zeta``, ``<prefix>filter_omega_n``, ``<prefix>initial``.
    name : str
        Block name.
    """
    _positive(zeta, f"{prefix}filter_zeta")
    _positive(omega_n, f"{prefix}filter_omega_n")
    names = (signal, f"{signal}_dot")
    return block_from_form(ControllerForm(
        name=name, inputs=(), states=names, outputs=names, control_outputs=names,
        evaluate=functools.partial(_filter_evaluate, signal=signal, prefix=prefix),
        params={prefix + _command_name(signal): float(command),
                f"{prefix}filter_zeta": float(zeta),
                f"{prefix}filter_omega_n": float(omega_n),
                f"{prefix}initial": float(initial)}))


def _fpa_evaluate(t, x, u, p, ops=NUMERIC):
    h, V, h_ref, h_ref_dot = u
    return (), {"gamma_ref": laws.fpa_reference(h, h_ref, h_ref_dot, V, p["fpag_k_h"], ops)}


def fpa_governor(*, k_h, name="fpa_governor"):
    """FPA reference governor (15): ``gamma_ref`` from ``h, V, h_ref, h_ref_dot``.

    Parameters
    ----------
    k_h : float
        Altitude gain [1/s], > 0 (parameter ``fpag_k_h``).
    """
    _positive(k_h, "k_h")
    return block_from_form(ControllerForm(
        name=name, inputs=("h", "V", "h_ref", "h_ref_dot"), states=(),
        outputs=("gamma_ref",), control_outputs=("gamma_ref",), evaluate=_fpa_evaluate,
        params={"fpag_k_h": float(k_h)}, positive_inputs=("V",)))


def _vgovernor_evaluate(t, x, u, p, ops=NUMERIC):
    V_des, Phi_com, Phi, thetaphi_psi = u
    rate = laws.velocity_governor_rate(x[0], Phi_com, Phi, thetaphi_psi, p["vgov_k_V"])
    return (rate,), {"V_ref": laws.velocity_reference(V_des, x[0]), "V_adj": x[0]}


def velocity_governor(*, k_V, name="vgovernor"):
    """Velocity reference governor (14) with its state ``V_adj`` (``V_adj(0) = 0``).

    Parameters
    ----------
    k_V : float
        Governor gain [1/s], > 0 (parameter ``vgov_k_V``).
    """
    _positive(k_V, "k_V")
    return block_from_form(ControllerForm(
        name=name, inputs=("V_des", "Phi_com", "Phi", "thetaphi_psi"), states=("V_adj",),
        outputs=("V_ref", "V_adj"), control_outputs=("V_ref",), evaluate=_vgovernor_evaluate,
        params={"vgov_k_V": float(k_V)}))


def velocity_evaluate(t, x, u, p, ops=NUMERIC, *, transform=TANGENT, prefix="vel_"):
    """The velocity law on the block's signals: ``(state rates, named outputs)``.

    ``x`` holds :data:`VELOCITY_STATES`, ``u`` :data:`VELOCITY_INPUTS`; the outputs are
    :data:`VELOCITY_OUTPUTS`.  With ``transform`` and ``prefix``, the same wiring serves
    another error transformation (:func:`ahv_analysis.controllers.laws.velocity_law`).
    """
    V, V_ref, V_des_dot, V_adj, gamma, alpha, dc, de, qbar, Phi = u
    r = laws.velocity_law(t, V, V_ref, V_des_dot, V_adj, gamma, alpha, dc, de, qbar, Phi,
                          x[0], x[1:5], p, ops, transform=transform, prefix=prefix)
    rates = (r["theta_hat_dot"],) + tuple(r["theta_phi_hat_dot"])
    return rates, {"Phi_com": r["Phi_com"], "thetaphi_psi": r["thetaphi_psi"],
                   "e_V": r["e_V"], "beta_V": r["beta_V"], "e_V_nor": r["e_V_nor"],
                   "theta_hat": x[0]}


def altitude_evaluate(t, x, u, p, ops=NUMERIC, *, transform=TANGENT, prefix="alt_"):
    """The altitude law on the block's signals: ``((), outputs)`` (a static block)."""
    gamma, gamma_ref, alpha, Q = u
    return (), laws.altitude_law(t, gamma, gamma_ref, alpha, Q, p, ops,
                                 transform=transform, prefix=prefix)


def velocity_form(params, *, name="velocity", evaluate=velocity_evaluate):
    """The velocity block's :class:`~ahv_analysis.forms.ControllerForm` (its one formulation).

    ``evaluate`` may be another error transformation's wiring of the same law
    (:mod:`ahv_analysis.baselines.log_ppc`).
    """
    return ControllerForm(
        name=name, inputs=VELOCITY_INPUTS, states=VELOCITY_STATES, outputs=VELOCITY_OUTPUTS,
        control_outputs=("Phi_com", "thetaphi_psi"), evaluate=evaluate, params=dict(params),
        estimates=VELOCITY_STATES, derivatives_needed=("V_des_dot",),
        model_knowledge=("mass, S, g (regressors Psi_V, Psi_Phi)",
                         "structure of the thrust and drag model (regressors)",
                         "projection box of Theta_Phi"),
        positive_inputs=("qbar",))


def altitude_form(params, *, name="altitude", evaluate=altitude_evaluate):
    """The altitude block's :class:`~ahv_analysis.forms.ControllerForm`."""
    return ControllerForm(
        name=name, inputs=ALTITUDE_INPUTS, states=(), outputs=ALTITUDE_OUTPUTS,
        control_outputs=("delta_c", "delta_e"), evaluate=evaluate, params=dict(params),
        model_knowledge=("sign of C_L^dc and C_M^de",))


def velocity_controller(params, *, name="velocity"):
    """Adaptive FER law (29) with the update laws (30), (31) and projection.

    Parameters
    ----------
    params : mapping
        ``vel_`` plus the scenario field: ``vel_k_V`` [1/s]; bound
        ``vel_beta_V_w0``, ``vel_beta_V_winf`` [ft/s], ``vel_beta_V_tau`` [1/s];
        ``vel_rho_V1``, ``vel_rho_V2``, ``vel_kappa_V1``, ``vel_kappa_V2``,
        ``vel_eps``, ``vel_c_tanh``; model knowledge ``vel_mass`` [slug/ft],
        ``vel_S`` [ft^2/ft], ``vel_g0`` [ft/s^2]; projection box ``vel_box_lo_i``,
        ``vel_box_hi_i`` (i = 0..3 in the order of ``Theta_Phi``).
        Build them with :func:`ahv_analysis.controllers.scenario.controller_params`.
    """
    return block_from_form(velocity_form(params, name=name))


def altitude_controller(params, *, name="altitude"):
    """CDA law (41) and EDA law (56) with the virtual controls (35), (48).

    Parameters
    ----------
    params : mapping
        ``alt_`` plus the scenario field (radians where the field is in degrees):
        gains ``alt_k_gamma``, ``alt_k_alpha`` [1/s], ``alt_k_Q``; bounds
        ``alt_beta_gamma_*`` [rad], ``alt_beta_alpha_*`` [rad], ``alt_beta_Q_*``
        [rad/s] (``w0``, ``winf``, ``tau``); nominal AoA ``alt_alpha_nom_a``,
        ``alt_alpha_nom_b`` [rad], ``alt_alpha_nom_rate`` [1/s]; derived
        ``alt_sign_g_gamma``, ``alt_sign_g_Q``; ``alt_limit_dc``, ``alt_limit_de``
        [rad] or ``None``.

    Returns
    -------
    control.NonlinearIOSystem
        The block; its outputs are :data:`ALTITUDE_OUTPUTS`.
    """
    return block_from_form(altitude_form(params, name=name))


def _disturbance_evaluate(t, x, u, p, ops=NUMERIC):
    return (), {"thrust_dist": laws.thrust_disturbance(t, p, ops)}


def disturbance_source(*, amplitude, frequency, phase=0.0, name="disturbance"):
    """Relative thrust disturbance ``amp sin(w t + phi)`` (``dist_disturbance_*``).

    Parameters
    ----------
    amplitude : float
        Relative amplitude [-] (Sect. 4: 0.05), >= 0.
    frequency : float
        Angular frequency [rad/s], >= 0.
    phase : float, optional
        Phase [rad].
    """
    if not amplitude >= 0.0:
        raise ValueError(f"disturbance amplitude = {amplitude!r} must be >= 0")
    if not frequency >= 0.0:
        raise ValueError(f"disturbance frequency = {frequency!r} rad/s must be >= 0")
    return block_from_form(ControllerForm(
        name=name, inputs=(), states=(), outputs=("thrust_dist",),
        control_outputs=("thrust_dist",), evaluate=_disturbance_evaluate,
        params={"dist_disturbance_amplitude": float(amplitude),
                "dist_disturbance_frequency": float(frequency),
                "dist_disturbance_phase": float(phase)}))


def _positive(value, label):
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating)) \
            or not np.isfinite(value) or not value > 0.0:
        raise ValueError(f"{label} = {value!r} must be a finite number > 0")
