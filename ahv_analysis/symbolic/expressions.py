"""The quantities of the paper's proofs as sympy expressions, derived from the one formulation.

Nothing here writes the model or the laws again: the plant rates come from
:func:`ahv_analysis.model.dynamics.plant_equations` and the errors, virtual controls
and regressors from :mod:`ahv_analysis.controllers.laws`, all evaluated with
:data:`ahv_analysis.ops.SYMBOLIC` on sympy symbols, with the uncertain coefficients
(lift, drag, moment, thrust and generalized-force groups) as symbols too.  The
derivatives are taken by the chain rule along the plant,

    d/dt expr = d expr/dt + sum_x (d expr/dx) x_dot + (d expr/d gamma_ref) gamma_ref_dot,

and every split ``e_nor_dot = f + g u`` is obtained by differentiating with respect
to the loop's input ``u`` (``delta_c``, ``v_Q``, ``delta_e``), with a check that the
rate is affine in it.

==================  ========================================================  ==============
expression          meaning                                                   unit
==================  ========================================================  ==============
f_gamma, g_gamma    eq. (40): e_gamma_nor_dot = f_gamma + g_gamma delta_c     1/s, 1/(s rad)
f_alpha, g_alpha    eq. (47): e_alpha_nor_dot = f_alpha + g_alpha v_Q         1/s, s/rad
v_Q_dot             eq. (49), derived from the law (48) along the plant       rad/s^2
f_Q, g_Q            eq. (55): e_Q_nor_dot = f_Q + g_Q delta_e                 1/s, 1/(s rad)
Psi_V, Psi_Phi      regressors (22), (24)                                     ft/s^2
Theta_V, Theta_Phi  coefficient vectors (21), (23)                            -
Upsilon_V           eq. (26)                                                  s/ft
V_dot_param         Theta_V^T Psi_V + Theta_Phi^T Psi_Phi Phi - g sin(gamma)  ft/s^2
==================  ========================================================  ==============

Symbols (all real): the states ``V`` [ft/s], ``h`` [ft], ``gamma``, ``alpha`` [rad],
``Q`` [rad/s], ``eta1, eta1_dot, eta2, eta2_dot``; the applied FER ``Phi`` [-]
(``Sat(Phi_com)`` of eq. (13) is replaced by its value, so the expressions hold in and
out of saturation); ``delta_c, delta_e`` [rad]; ``thrust_dist`` [-]; the normalized
errors ``e_gamma_nor, e_alpha_nor, e_Q_nor, e_V_nor`` [-]; ``gamma_ref_dot`` [rad/s];
the virtual control ``v_Q`` [rad/s] and its rate ``v_Q_dot`` [rad/s^2]; the elastic
accelerations ``eta1_ddot, eta2_ddot`` of the coupling term ``sum psi_i eta_i_ddot`` of
(55); and one *decay* symbol per decay rate of the performance functions and of the
nominal AoA, ``decay_k = exp(-tau_k t)`` in ``(0, 1]`` for ``t >= 0``, so that every
time-varying term (``beta``, ``beta_dot``, ``alpha_nom``, ``alpha_nom_dot``) is a
polynomial in a bounded variable.

The pitch-rate loop uses the paper's form of (55): ``Iyy Q_dot = M + sum psi_i
eta_i_ddot`` (eq. (5)); the plant resolves the same relation exactly
(``tests/test_symbolic.py`` checks it), so ``f_Q + g_Q delta_e`` equals the
plant's ``e_Q_nor_dot`` when the ``eta_i_ddot`` symbols take the plant's elastic
accelerations.  The bound on ``|f_Q|`` therefore needs a bound on the elastic
accelerations, which the envelope states (Fact 5 of the paper).
"""

import dataclasses
import functools
import math
import types

import sympy as sp

from ahv_analysis.controllers.laws import altitude_law, velocity_law, velocity_regressors
from ahv_analysis.model.dynamics import STATES, flight_condition, plant_equations
from ahv_analysis.model.parameters import PERTURBABLE_GROUPS, load_parameters
from ahv_analysis.model.propulsion import CONSTANT, fer_saturation
from ahv_analysis.ops import SYMBOLIC
from ahv_analysis.symbolic import chain
from ahv_analysis.controllers.scenario import controller_params, paper_scenario

__all__ = [
    "BoundExpressions",
    "derive_expressions",
    "THETA_V_NAMES",
    "THETA_PHI_NAMES",
    "LOOP_INPUTS",
]

# eq. (21) and (23), in the paper's order
THETA_V_NAMES = ("CT_3", "CT_2", "CT_1", "CT_0", "CD_alpha2", "CD_alpha", "CD_0",
                 "CD_dc2", "CD_dc", "CD_de2", "CD_de")
THETA_PHI_NAMES = ("CTPhi_3", "CTPhi_2", "CTPhi_1", "CTPhi_0")
# the input of each altitude-loop split e_nor_dot = f + g u
LOOP_INPUTS = {"gamma": "delta_c", "alpha": "v_Q", "Q": "delta_e"}

_STATE_NAMES = STATES
_OTHER_NAMES = ("Phi", "delta_c", "delta_e", "thrust_dist", "e_gamma_nor", "e_alpha_nor",
                "e_Q_nor", "e_V_nor", "gamma_ref", "gamma_ref_dot", "v_Q", "v_Q_dot",
                "eta1_ddot", "eta2_ddot", "t")


@dataclasses.dataclass(frozen=True)
class BoundExpressions:
    """The derived expressions of one scenario and parameter set.

    Attributes
    ----------
    symbols : mapping of str to sympy.Symbol
        Every symbol by name (states, inputs, errors, coefficients, decay symbols).
    coefficients : tuple of str
        Names of the coefficient symbols (the perturbable groups of the set).
    nominal : mapping of str to float
        Nominal value of every coefficient symbol.
    groups : mapping of str to str
        Perturbation group of every coefficient symbol.
    decay : mapping of str to float
        Decay symbol name to its rate ``tau`` [1/s]: ``decay = exp(-tau t)``.
    loops : mapping of str to tuple
        ``loops[x] = (f_x, g_x)`` for ``x`` in ``gamma``, ``alpha``, ``Q``.
    e_nor_dot : mapping of str to sympy.Expr
        The full rates ``f_x + g_x u_x`` as derived by the chain rule.
    v_Q_dot : sympy.Expr
        Rate of the virtual control (48) along the plant, in the error coordinates.
    Psi_V, Psi_Phi, Theta_V, Theta_Phi : tuple of sympy.Expr
        Regressors (22), (24) and coefficient vectors (21), (23).
    Upsilon_V : sympy.Expr
        eq. (26) as a function of ``e_V_nor`` and the decay symbol of ``beta_V``.
    V_dot : sympy.Expr
        The plant's velocity rate (1) with the disturbance set to zero.
    V_dot_param : sympy.Expr
        Its parameterized form (20): ``Theta_V^T Psi_V + Theta_Phi^T Psi_Phi Phi - g sin(gamma)``.
    constants : mapping of str to float
        Gains and bound-function constants used (``k_gamma``, ``k_alpha``, ``k_Q``,
        ``beta_*`` ``w0``, ``winf``, ``tau``, ``alpha_nom`` constants, ``Iyy``, ...).
    velocity : mapping of str to sympy.Expr
        ``a_V``, ``b_V`` and ``lambda_V`` of (33) with the scenario's gains, in the
        symbols ``Theta`` (``sup ||Theta_V||``), ``Theta_Phi_norm`` and ``L_V0``,
        built by :mod:`ahv_analysis.symbolic.chain` (the one writing of (33)).
    implied : mapping of str to sympy.Expr
        What the error bounds imply, from the laws in the error coordinates:
        ``delta_c`` (41), ``v_Q`` (48), ``delta_e`` (56) as functions of the
        normalized errors; ``alpha`` ``= alpha_nom - beta_gamma e_gamma_nor + beta_alpha
        e_alpha_nor``; ``Q`` ``= v_Q + beta_Q e_Q_nor``; ``gamma_minus_ref`` ``= beta_gamma
        e_gamma_nor``; the generalized forces ``N1``, ``N2`` of the elastic modes;
        ``e_Q_nor_dot_g`` (``g_Q``), ``beta_Q_dot_e`` and ``beta_Q`` (for ``Q_dot``).
    """

    symbols: types.MappingProxyType
    coefficients: tuple
    nominal: types.MappingProxyType
    groups: types.MappingProxyType
    decay: types.MappingProxyType
    loops: types.MappingProxyType
    e_nor_dot: types.MappingProxyType
    v_Q_dot: sp.Expr
    Psi_V: tuple
    Psi_Phi: tuple
    Theta_V: tuple
    Theta_Phi: tuple
    Upsilon_V: sp.Expr
    V_dot: sp.Expr
    V_dot_param: sp.Expr
    constants: types.MappingProxyType
    velocity: types.MappingProxyType = dataclasses.field(
        default_factory=lambda: types.MappingProxyType({}))
    implied: types.MappingProxyType = dataclasses.field(
        default_factory=lambda: types.MappingProxyType({}))

    def f(self, loop: str) -> sp.Expr:
        """``f_x`` of loop ``gamma``, ``alpha`` or ``Q``."""
        return self._loop(loop)[0]

    def g(self, loop: str) -> sp.Expr:
        """``g_x`` of loop ``gamma``, ``alpha`` or ``Q``."""
        return self._loop(loop)[1]

    def _loop(self, loop):
        if loop not in self.loops:
            raise ValueError(f"loop = {loop!r} is not one of {', '.join(self.loops)}")
        return self.loops[loop]

    def decay_symbol(self, tau):
        """The decay symbol of rate ``tau`` [1/s]."""
        for name, value in self.decay.items():
            if value == tau:
                return self.symbols[name]
        raise ValueError(f"tau = {tau!r} 1/s is not a decay rate of these expressions "
                         f"(rates: {sorted(self.decay.values())})")

    def variables(self, expr):
        """Names of the non-coefficient symbols of ``expr``, sorted."""
        coeffs = set(self.coefficients)
        return tuple(sorted(s.name for s in expr.free_symbols if s.name not in coeffs))


@functools.lru_cache(maxsize=8)
def derive_expressions(scenario=None):
    """Derive every expression of the proofs for ``scenario`` (default: the paper's).

    Parameters
    ----------
    scenario : Scenario, optional
        Gains, performance functions and nominal AoA (:func:`paper_scenario` when
        ``None``); its ``params`` names the nominal parameter set.

    Returns
    -------
    BoundExpressions

    Raises
    ------
    ValueError
        When the scenario limits the surfaces (the laws (41), (56) and their analysis
        assume unlimited deflection), or when a rate is not affine in its input.
    """
    s = paper_scenario() if scenario is None else scenario
    if s.limit_surfaces:
        raise ValueError("scenario.limit_surfaces = True: the analysis of (41)-(59) "
                         "assumes unlimited deflections; certify with limit_surfaces = "
                         "False")
    nominal_set = load_parameters(s.params)
    sym = {n: sp.Symbol(n, real=True) for n in _STATE_NAMES + _OTHER_NAMES}
    c = nominal_set.to_params()
    coefficients, nominal, groups = [], {}, {}
    for key, coef in nominal_set.coefficients.items():
        if coef.group in PERTURBABLE_GROUPS:
            sym[key] = sp.Symbol(key, real=True)
            c[key] = sym[key]
            coefficients.append(key)
            nominal[key] = coef.value
            groups[key] = coef.group
    t = sym["t"]
    x = tuple(sym[n] for n in _STATE_NAMES)
    phi_choke = sp.Symbol("Phi_choke", positive=True)
    cond = flight_condition(t, x, dict(c, choke_const=phi_choke), SYMBOLIC, choking=CONSTANT)
    u = (sym["Phi"], sym["delta_c"], sym["delta_e"], sym["thrust_dist"])
    xdot, signals = plant_equations(t, x, u, c, SYMBOLIC, condition=cond)
    # eq. (13): the applied FER is its own symbol, in or out of saturation
    sat = {fer_saturation(sym["Phi"], c["Phi_cool"], phi_choke, SYMBOLIC): sym["Phi"]}
    xdot = tuple(sp.sympify(e).xreplace(sat) for e in xdot)
    moment = sp.sympify(signals["M"]).xreplace(sat)

    ctl = controller_params(s, nominal_set)
    p_alt, p_vel = ctl["altitude"], ctl["velocity"]
    alt = altitude_law(t, sym["gamma"], sym["gamma_ref"], sym["alpha"], sym["Q"], p_alt,
                       SYMBOLIC)
    decay = {}

    def to_decay(expr):
        return _replace_decays(sp.sympify(expr), t, sym, decay)

    def sym_decay(name):
        return sp.Symbol(name, real=True)

    gamma_dot_ph = sp.Symbol("_gamma_dot")
    # alpha_dot = Q - gamma_dot, eq. (4), read from the plant's own expression
    if sp.expand(xdot[3] + xdot[2] - sym["Q"]) != 0:
        raise ValueError("plant_equations: alpha_dot is not Q - gamma_dot (eq. (4))")
    alpha_rate = sym["Q"] - gamma_dot_ph
    rates = {sym["gamma"]: gamma_dot_ph, sym["alpha"]: alpha_rate,
             sym["gamma_ref"]: sym["gamma_ref_dot"]}

    def along_plant(expr):
        # time enters only through decay = exp(-tau t): d decay/dt = -tau decay
        expr = to_decay(expr)
        out = sp.Integer(0)
        for name, tau in decay.items():
            out += sp.diff(expr, sym_decay(name)) * (-tau * sym_decay(name))
        for var, rate in rates.items():
            out += sp.diff(expr, var) * rate
        return out

    b_g, b_a, b_q = (to_decay(alt[k]) for k in ("beta_gamma", "beta_alpha", "beta_Q"))
    # error coordinates, eqs. (34)-(36), (38)
    to_errors = {sym["gamma_ref"]: sym["gamma"] - b_g * sym["e_gamma_nor"]}
    alpha_of_errors = (to_decay(alt["alpha_nom"]) - b_g * sym["e_gamma_nor"]
                       + b_a * sym["e_alpha_nor"])

    # FPA loop, eq. (40)
    eg_dot = along_plant(alt["e_gamma_nor"]).xreplace({gamma_dot_ph: xdot[2]})
    eg_dot = eg_dot.xreplace(to_errors)
    f_gamma, g_gamma = _split(eg_dot, sym["delta_c"], "e_gamma_nor_dot")

    # AoA loop, eqs. (46)-(47), with Q = v_Q + beta_Q e_Q_nor
    def aoa_coordinates(expr, label):
        if sp.expand(sp.diff(expr, gamma_dot_ph)) != 0:
            raise ValueError(f"{label} depends on gamma_dot; eq. (46) expects it to cancel")
        expr = expr.subs(gamma_dot_ph, 0).xreplace(to_errors)
        expr = expr.subs(sym["alpha"], alpha_of_errors)
        return expr.subs(sym["Q"], sym["v_Q"] + b_q * sym["e_Q_nor"])

    ea_dot = aoa_coordinates(along_plant(alt["e_alpha_nor"]), "e_alpha_nor_dot")
    f_alpha, g_alpha = _split(ea_dot, sym["v_Q"], "e_alpha_nor_dot")

    # eq. (49): rate of the virtual control (48) along the plant
    vq_dot = aoa_coordinates(along_plant(alt["v_Q"]), "v_Q_dot")

    # pitch-rate loop, eq. (55), e_Q = Q - v_Q with Iyy Q_dot = M + sum psi_i eta_i_ddot
    zeta = sp.Symbol("_e_Q")
    eq_nor = to_decay(sp.sympify(alt["e_Q_nor"]).subs(sym["Q"], zeta + alt["v_Q"]))
    if eq_nor.free_symbols - {zeta} - {sym_decay(n) for n in decay}:
        raise ValueError("e_Q_nor is not (Q - v_Q) / beta_Q (eqs. (34), (38))")
    q_dot_paper = (moment + c["psi1"] * sym["eta1_ddot"] + c["psi2"] * sym["eta2_ddot"]) \
        / c["Iyy"]
    rates[zeta] = q_dot_paper - sym["v_Q_dot"]
    eq_dot = along_plant(eq_nor).subs(zeta, b_q * sym["e_Q_nor"])
    f_Q, g_Q = _split(eq_dot, sym["delta_e"], "e_Q_nor_dot")

    # velocity loop, eqs. (20)-(26)
    qbar = cond["qbar"]
    psi_v, psi_phi = velocity_regressors(sym["alpha"], sym["delta_c"], sym["delta_e"], qbar,
                                         p_vel["vel_mass"], p_vel["vel_S"], SYMBOLIC)
    theta_v = tuple(sym[k] for k in THETA_V_NAMES)
    theta_phi = tuple(sym[k] for k in THETA_PHI_NAMES)
    v_dot = xdot[0].subs(sym["thrust_dist"], 0)
    v_dot_param = (sum(a * b for a, b in zip(theta_v, psi_v))
                   + sum(a * b for a, b in zip(theta_phi, psi_phi)) * sym["Phi"]
                   - p_vel["vel_g0"] * SYMBOLIC.sin(sym["gamma"]))
    v_ref = sp.Symbol("_V_ref")
    vel = velocity_law(t, sym["V"], v_ref, 0, 0, sym["gamma"], sym["alpha"],
                       sym["delta_c"], sym["delta_e"], qbar, sym["Phi"], 0,
                       (1, 1, 1, 1), p_vel, SYMBOLIC)
    beta_v = vel["beta_V"]
    upsilon = to_decay(sp.sympify(vel["Upsilon_V"]).subs(
        v_ref, sym["V"] - beta_v * sym["e_V_nor"]))

    # what the bounds imply for the states and surfaces (issue 15, the closure): the laws
    # (41), (48), (56) and the error coordinates (34)-(38), in the normalized errors
    q_of_errors = aoa_coordinates(to_decay(alt["v_Q"]), "v_Q") + b_q * sym["e_Q_nor"]
    implied = {
        "delta_c": to_decay(alt["delta_c"]).xreplace(to_errors),
        "v_Q": aoa_coordinates(to_decay(alt["v_Q"]), "v_Q"),
        "delta_e": aoa_coordinates(to_decay(sp.sympify(alt["delta_e"]).subs(
            sym["Q"], alt["v_Q"] + alt["beta_Q"] * sym["e_Q_nor"])), "delta_e"),
        "alpha": alpha_of_errors,
        "Q": q_of_errors,
        "gamma_minus_ref": b_g * sym["e_gamma_nor"],
        "N1": sp.sympify(signals["N1"]),
        "N2": sp.sympify(signals["N2"]),
        "e_Q_nor_dot_g": g_Q,
        "beta_Q_dot_e": along_plant(b_q) * sym["e_Q_nor"],
        "beta_Q": b_q,
    }

    for label, expr in (("f_gamma", f_gamma), ("f_alpha", f_alpha), ("f_Q", f_Q),
                        ("g_gamma", g_gamma), ("g_alpha", g_alpha), ("g_Q", g_Q),
                        ("v_Q_dot", vq_dot), ("Upsilon_V", upsilon)):
        if t in expr.free_symbols:
            raise ValueError(f"{label} still depends on t after the decay substitution")

    constants = {
        "k_gamma": p_alt["alt_k_gamma"], "k_alpha": p_alt["alt_k_alpha"],
        "k_Q": p_alt["alt_k_Q"], "sign_g_gamma": p_alt["alt_sign_g_gamma"],
        "sign_g_Q": p_alt["alt_sign_g_Q"], "Iyy": c["Iyy"],
        "psi1": c["psi1"], "psi2": c["psi2"],
    }
    # the block parameters without their prefix: the scenario fields' names
    for loop in ("gamma", "alpha", "Q"):
        for part in ("w0", "winf", "tau"):
            constants[f"beta_{loop}_{part}"] = p_alt[f"alt_beta_{loop}_{part}"]
    for part in ("alpha_nom_a", "alpha_nom_b", "alpha_nom_rate"):
        constants[part] = p_alt[f"alt_{part}"]
    for key in ("beta_V_w0", "beta_V_winf", "beta_V_tau", "k_V", "rho_V1", "rho_V2",
                "kappa_V1", "kappa_V2", "eps"):
        constants[key] = p_vel[f"vel_{key}"]
    for name in decay:
        sym[name] = sp.Symbol(name, real=True)
    for name in ("Theta", "Theta_Phi_norm", "L_V0"):
        sym[name] = sp.Symbol(name, nonnegative=True)
    a_v, b_v = chain.velocity_constants(
        p_vel["vel_k_V"], p_vel["vel_kappa_V1"], p_vel["vel_rho_V1"],
        p_vel["vel_kappa_V2"], p_vel["vel_rho_V2"], p_vel["vel_eps"], sym["Theta"],
        sym["Theta_Phi_norm"], SYMBOLIC)
    velocity = {"a_V": sp.sympify(a_v), "b_V": b_v,
                "lambda_V": chain.lambda_velocity(sym["L_V0"], a_v, b_v, SYMBOLIC)}
    mp = types.MappingProxyType
    return BoundExpressions(
        symbols=mp(dict(sym)), coefficients=tuple(coefficients), nominal=mp(nominal),
        groups=mp(groups), decay=mp(dict(decay)),
        loops=mp({"gamma": (f_gamma, g_gamma), "alpha": (f_alpha, g_alpha),
                  "Q": (f_Q, g_Q)}),
        e_nor_dot=mp({"gamma": eg_dot, "alpha": ea_dot, "Q": eq_dot}),
        v_Q_dot=vq_dot, Psi_V=tuple(psi_v), Psi_Phi=tuple(psi_phi), Theta_V=theta_v,
        Theta_Phi=theta_phi, Upsilon_V=upsilon, V_dot=v_dot, V_dot_param=v_dot_param,
        constants=mp(constants), velocity=mp(velocity), implied=mp(implied))


def _split(rate, u, label):
    """``rate = f + g u``: ``g = d rate/du``, ``f = rate - g u``; refuses a non-affine rate."""
    g = sp.diff(rate, u)
    if u in g.free_symbols and sp.expand(sp.diff(g, u)) != 0:
        raise ValueError(f"{label} is not affine in {u}: d/d{u} still depends on it")
    # exact for an affine rate, and keeps the formulation's factored form (tighter
    # interval enclosures than an expanded one)
    return rate.subs(u, 0), sp.factor(g)


def _replace_decays(expr, t, sym, decay):
    """Replace every ``exp(-tau t)`` by a decay symbol ``decay_k`` (registered in ``decay``)."""
    mapping = {}
    for atom in expr.atoms(sp.exp):
        if t not in atom.free_symbols:
            continue
        arg = atom.args[0]
        rate = sp.simplify(-arg / t)
        if rate.free_symbols or not rate.is_number or not float(rate) > 0.0:
            raise ValueError(f"time-varying term {atom} is not exp(-tau t) with tau > 0")
        tau = float(rate)
        name = next((k for k, v in decay.items() if math.isclose(v, tau, rel_tol=0,
                                                                 abs_tol=0)), None)
        if name is None:
            name = f"decay_{len(decay)}"
            decay[name] = tau
        mapping[atom] = sp.Symbol(name, real=True)
    return expr.xreplace(mapping)
