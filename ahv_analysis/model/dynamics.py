"""The flexible AHV model, eqs. (1)-(13): the one formulation of the equations.

Everything that evaluates the vehicle (the python-control plant, trim, linearisation,
the sympy expressions of the proofs and the compiled fast path) calls
:func:`plant_equations`; nothing else writes the equations again.

Signals (all in the model's native units):

============  ==========================================  ==========
name          meaning                                     unit
============  ==========================================  ==========
V             velocity                                    ft/s
h             altitude                                    ft
gamma         flight-path angle                           rad
alpha         angle of attack                             rad
Q             pitch rate                                  rad/s
eta1, eta2    generalized elastic coordinates             ft*slug^0.5/ft
eta1_dot, …   their rates                                 (same)/s
Phi_com       commanded fuel-to-air equivalence ratio     -
delta_c       canard deflection                           rad
delta_e       elevator deflection                         rad
thrust_dist   relative thrust disturbance (T·(1+d))        -
Phi           applied FER, Sat(Phi_com), eq. (13)         -
Phi_choke     thermal-choking FER limit                   -
Mach          free-stream Mach number                     -
qbar          dynamic pressure                            lbf/ft^2
T, L, D       thrust, lift, drag per unit span            lbf/ft
M             pitching moment per unit span, eq. (9)      lbf*ft/ft
============  ==========================================  ==========

The pitch and elastic equations (5)-(6) are coupled through ``Q_dot`` and
``eta_ddot``.  With ``A_i = -2 xi_i w_i eta_i_dot - w_i^2 eta_i + N_i`` they read
``Iyy Q_dot = M + sum psi_i (A_i + psi'_i Q_dot)``, whose exact solution is
``Q_dot = (M + sum psi_i A_i) / (Iyy - sum psi_i psi'_i)`` and then
``eta_i_ddot = A_i + psi'_i Q_dot``.
"""

from collections.abc import Mapping
from typing import Any

from ahv_analysis.model.aliases import ChokingLike
from ahv_analysis.model.atmosphere import density, speed_of_sound, temperature
from ahv_analysis.model.propulsion import as_choking_model, fer_saturation, thrust
from ahv_analysis.ops import NUMERIC

__all__ = [
    "STATES",
    "INPUTS",
    "OUTPUTS",
    "AERO_COEFFICIENTS",
    "aero_coefficients",
    "aerodynamics",
    "generalized_forces",
    "flight_condition",
    "plant_equations",
]

STATES = ("V", "h", "gamma", "alpha", "Q", "eta1", "eta1_dot", "eta2", "eta2_dot")
INPUTS = ("Phi_com", "delta_c", "delta_e", "thrust_dist")
OUTPUTS = STATES + ("Phi", "Phi_choke", "Mach", "qbar", "T", "L", "D", "M")
AERO_COEFFICIENTS = (
    "CL_alpha", "CL_0", "CL_de", "CL_dc",
    "CD_alpha2", "CD_alpha", "CD_0", "CD_de2", "CD_de", "CD_dc2", "CD_dc",
    "CM_alpha2", "CM_alpha", "CM_0", "CM_de", "CM_dc",
)


def aero_coefficients(t, c, ops=NUMERIC):
    """Aerodynamic coefficients at time ``t`` [s] (Assumption 1: time-varying).

    Each ``k`` of :data:`AERO_COEFFICIENTS` is ``c[k] * (1 + a sin(w t + phi))`` with
    ``a, w, phi = c[k + '_tv_amp'], c[k + '_tv_freq'], c[k + '_tv_phase']`` (absent
    entries mean a constant coefficient).
    """
    out = {}
    for key in AERO_COEFFICIENTS:
        amp = c.get(f"{key}_tv_amp", 0.0)
        if isinstance(amp, (int, float)) and amp == 0.0:
            out[key] = c[key]
        else:
            out[key] = c[key] * (1.0 + amp * ops.sin(c[f"{key}_tv_freq"] * t
                                                     + c[f"{key}_tv_phase"]))
    return out


def aerodynamics(alpha, delta_c, delta_e, qbar, k, c):
    """Lift, drag and aerodynamic pitching moment, eqs. (7)-(9) (thrust moment apart).

    Parameters
    ----------
    alpha, delta_c, delta_e : float
        Angle of attack and surface deflections [rad].
    qbar : float
        Dynamic pressure [lbf/ft^2].
    k : mapping
        Aerodynamic coefficients at the current time (:func:`aero_coefficients`).
    c : mapping
        Geometry ``S`` [ft^2/ft], ``cbar`` [ft].

    Returns
    -------
    tuple of float
        ``(L, D, M_aero)`` [lbf/ft, lbf/ft, lbf*ft/ft].
    """
    qs = qbar * c["S"]
    lift = qs * (k["CL_alpha"] * alpha + k["CL_0"] + k["CL_dc"] * delta_c
                 + k["CL_de"] * delta_e)
    drag = qs * (k["CD_alpha2"] * alpha * alpha + k["CD_alpha"] * alpha + k["CD_0"]
                 + k["CD_dc2"] * delta_c * delta_c + k["CD_dc"] * delta_c
                 + k["CD_de2"] * delta_e * delta_e + k["CD_de"] * delta_e)
    moment = qs * c["cbar"] * (k["CM_alpha2"] * alpha * alpha + k["CM_alpha"] * alpha
                               + k["CM_0"] + k["CM_dc"] * delta_c + k["CM_de"] * delta_e)
    return lift, drag, moment


def generalized_forces(alpha, delta_c, delta_e, c):
    """Generalized elastic forces ``(N1, N2)``, eqs. (11)-(12)."""
    n1 = c["N1_alpha2"] * alpha * alpha + c["N1_alpha"] * alpha + c["N1_0"]
    n2 = (c["N2_alpha2"] * alpha * alpha + c["N2_alpha"] * alpha + c["N2_0"]
          + c["N2_dc"] * delta_c + c["N2_de"] * delta_e)
    return n1, n2


def flight_condition(t: Any, x: Any, c: Mapping[str, Any], ops: Any = NUMERIC, *,
                     choking: ChokingLike | None = None) -> dict[str, Any]:
    """The part of the model that depends on time and state only.

    Returns a dict with ``rho`` [slug/ft^3], ``qbar`` [psf], ``temperature`` [K],
    ``Mach``, ``Phi_choke`` and ``coefficients`` (the aerodynamic coefficients at
    ``t``).  :func:`plant_equations` computes it unless it is handed one for the same
    ``(t, x)``, which lets a caller that evaluates the plant several times per state
    (the python-control interconnection does) compute it once.

    ``choking`` is the thermal-choking model
    (:class:`~ahv_analysis.model.propulsion.ChokingModel`); by default the one the
    coefficients carry, ``c["choking"]``.  Each result is named with ``ops.signal``.
    """
    model = as_choking_model(c["choking"] if choking is None else choking)
    V, h, alpha = x[0], x[1], x[3]
    rho = ops.signal("rho", density(h, c, ops))
    temp = ops.signal("temperature", temperature(h, ops))
    mach = ops.signal("Mach", V / speed_of_sound(h, ops))
    qbar = ops.signal("qbar", 0.5 * rho * V * V)
    phi_choke = ops.signal("Phi_choke", model.limit(mach, alpha, temp, c, ops))
    coefficients = {k: ops.signal(f"k_{k}", v)
                    for k, v in aero_coefficients(t, c, ops).items()}
    return {"rho": rho, "qbar": qbar, "temperature": temp, "Mach": mach,
            "Phi_choke": phi_choke, "coefficients": coefficients}


def plant_equations(t: Any, x: Any, u: Any, c: Mapping[str, Any], ops: Any = NUMERIC, *,
                    choking: ChokingLike | None = None,
                    condition: Mapping[str, Any] | None = None
                    ) -> tuple[tuple[Any, ...], dict[str, Any]]:
    """State derivatives and named signals of the flexible AHV, eqs. (1)-(13).

    Parameters
    ----------
    t : float
        Time [s] (time-varying coefficients only).
    x : sequence
        States in the order of :data:`STATES`.
    u : sequence
        Inputs in the order of :data:`INPUTS`.
    c : mapping
        Coefficients (:meth:`ParameterSet.to_params`).
    ops : namespace, optional
        :data:`ahv_analysis.ops.NUMERIC` or :data:`~ahv_analysis.ops.SYMBOLIC`.
    choking : ChokingModel, optional
        The thermal-choking model (default ``c["choking"]``): the assumed Rayleigh /
        oblique-shock model, a constant ``c["choke_const"]`` or a user table (numeric
        only); see :mod:`ahv_analysis.model.propulsion`.
    condition : dict, optional
        :func:`flight_condition` of the same ``(t, x)``, if already computed.

    Returns
    -------
    xdot : tuple
        Derivatives in the order of :data:`STATES`.
    signals : dict
        The outputs of :data:`OUTPUTS` beyond the states, plus ``Q_dot``,
        ``eta1_ddot``, ``eta2_ddot``, ``gamma_dot``, ``N1``, ``N2`` and ``rho``.
    """
    V, h, gamma, alpha, Q, eta1, eta1_dot, eta2, eta2_dot = x
    Phi_com, delta_c, delta_e, thrust_dist = u

    if condition is None:
        condition = flight_condition(t, x, c, ops, choking=choking)
    rho, qbar, mach = condition["rho"], condition["qbar"], condition["Mach"]
    phi_choke = condition["Phi_choke"]
    phi = ops.signal("Phi", fer_saturation(Phi_com, c["Phi_cool"], phi_choke, ops))

    k = condition["coefficients"]
    thrust_force = ops.signal("T", thrust(alpha, phi, qbar, c, ops) * (1.0 + thrust_dist))
    lift, drag, moment_aero = aerodynamics(alpha, delta_c, delta_e, qbar, k, c)
    lift, drag = ops.signal("L", lift), ops.signal("D", drag)
    moment = ops.signal("M", c["zT"] * thrust_force + moment_aero)
    n1, n2 = generalized_forces(alpha, delta_c, delta_e, c)

    m, g = c["mass"], c["g0"]
    sin_a, cos_a = ops.sin(alpha), ops.cos(alpha)
    V_dot = (thrust_force * cos_a - drag) / m - g * ops.sin(gamma)           # (1)
    h_dot = V * ops.sin(gamma)                                               # (2)
    gamma_dot = (thrust_force * sin_a + lift) / (m * V) - g * ops.cos(gamma) / V  # (3)
    alpha_dot = Q - gamma_dot                                                # (4)
    a1 = -2.0 * c["xi1"] * c["omega1"] * eta1_dot - c["omega1"] ** 2 * eta1 + n1
    a2 = -2.0 * c["xi2"] * c["omega2"] * eta2_dot - c["omega2"] ** 2 * eta2 + n2
    Q_dot = (moment + c["psi1"] * a1 + c["psi2"] * a2) \
        / (c["Iyy"] - c["psi1"] * c["psi1p"] - c["psi2"] * c["psi2p"])      # (5)-(6)
    eta1_ddot = a1 + c["psi1p"] * Q_dot
    eta2_ddot = a2 + c["psi2p"] * Q_dot

    xdot = (V_dot, h_dot, gamma_dot, alpha_dot, Q_dot, eta1_dot, eta1_ddot,
            eta2_dot, eta2_ddot)
    signals = {
        "Phi": phi, "Phi_choke": phi_choke, "Mach": mach, "qbar": qbar,
        "T": thrust_force, "L": lift, "D": drag, "M": moment,
        "Q_dot": Q_dot, "eta1_ddot": eta1_ddot, "eta2_ddot": eta2_ddot,
        "gamma_dot": gamma_dot, "N1": n1, "N2": n2, "rho": rho,
    }
    return xdot, signals
