"""The symbolic expressions of the proofs against the numeric model and laws.

Every expected value is an independent numeric evaluation: the plant's rates from
``plant_equations`` (floats), the laws from ``altitude_law`` / ``velocity_law``
(floats) and the normalized-error rate of ``performance.normalized_error_rate``, at
seeded random points (states, coefficients within +-20 %, times).
"""

import math

import numpy as np
import pytest
import sympy as sp

from ahv_analysis.controllers.laws import alpha_nominal, altitude_law, velocity_law
from ahv_analysis.controllers.performance import bound, bound_rate, normalized_error_rate
from ahv_analysis.model.dynamics import plant_equations
from ahv_analysis.model.propulsion import CONSTANT
from ahv_analysis.model.parameters import load_parameters
from ahv_analysis.model.plant import plant_params
from ahv_analysis.controllers.scenario import controller_params, paper_scenario
from ahv_analysis.symbolic.expressions import derive_expressions

RTOL = 1e-9
N_POINTS = 25


@pytest.fixture(scope="module")
def setup():
    scenario = paper_scenario()
    expr = derive_expressions(scenario)
    nominal = load_parameters(scenario.params)
    ctl = controller_params(scenario, nominal)
    return expr, nominal, ctl["altitude"], ctl["velocity"]


def _bound(p_alt, loop):
    """``(w0, winf, tau)`` of the bound of ``loop`` (the altitude block's parameters)."""
    return tuple(p_alt[f"alt_beta_{loop}_{part}"] for part in ("w0", "winf", "tau"))


def _points(expr, nominal, seed):
    """Random states, inputs, errors, times and coefficient draws."""
    rng = np.random.default_rng(seed)
    for _ in range(N_POINTS):
        coef = {k: expr.nominal[k] * (1.0 + rng.uniform(-0.2, 0.2)) for k in expr.coefficients}
        c = plant_params(nominal, choking=1e9)
        c.update(coef)
        yield rng, c, coef


def _evaluate(e, values):
    symbols = sorted(e.free_symbols, key=lambda s: s.name)
    fn = sp.lambdify(symbols, e, modules="math")
    return fn(*(values[s.name] for s in symbols))


def _decays(expr, t):
    return {name: math.exp(-tau * t) for name, tau in expr.decay.items()}


def _state(rng):
    return {"V": rng.uniform(5800, 8200), "h": rng.uniform(79000, 91000),
            "gamma": math.radians(rng.uniform(-1, 2)),
            "eta1": rng.uniform(0.3, 0.9), "eta1_dot": rng.uniform(-0.2, 0.2),
            "eta2": rng.uniform(0.04, 0.14), "eta2_dot": rng.uniform(-0.1, 0.1),
            "Phi": rng.uniform(0.05, 1.4), "delta_c": math.radians(rng.uniform(-8, 2)),
            "delta_e": math.radians(rng.uniform(-2, 25)),
            "thrust_dist": rng.uniform(-0.05, 0.05), "t": rng.uniform(0, 300)}


def _plant(s, c, alpha, Q):
    x = (s["V"], s["h"], s["gamma"], alpha, Q, s["eta1"], s["eta1_dot"], s["eta2"],
         s["eta2_dot"])
    u = (s["Phi"], s["delta_c"], s["delta_e"], s["thrust_dist"])
    return plant_equations(s["t"], x, u, dict(c, choke_const=1e9), choking=CONSTANT)


def test_fpa_split_equals_plant_rate(setup):
    """eq. (40): f_gamma + g_gamma delta_c is the plant's e_gamma_nor_dot."""
    expr, nominal, p_alt, _ = setup
    f, g = expr.loops["gamma"]
    for rng, c, coef in _points(expr, nominal, 1):
        s = _state(rng)
        alpha = math.radians(rng.uniform(1.1, 3.9))
        e_nor = rng.uniform(-0.95, 0.95)
        gref_dot = math.radians(rng.uniform(-0.1, 0.1))
        xdot, _ = _plant(s, c, alpha, 0.0)
        beta = bound(s["t"], *_bound(p_alt, "gamma"))
        beta_dot = bound_rate(s["t"], *_bound(p_alt, "gamma"))
        expected = normalized_error_rate(xdot[2] - gref_dot, e_nor, beta, beta_dot)
        values = {**s, **coef, **_decays(expr, s["t"]), "alpha": alpha, "e_gamma_nor": e_nor,
                  "gamma_ref_dot": gref_dot}
        got = _evaluate(f, values) + _evaluate(g, values) * s["delta_c"]
        np.testing.assert_allclose(got, expected, rtol=RTOL)
        # g is the slope in delta_c: two plant evaluations, affine, so exact to rounding
        s2 = dict(s, delta_c=s["delta_c"] + 0.01)
        xdot2, _ = _plant(s2, c, alpha, 0.0)
        slope = (xdot2[2] - xdot[2]) / 0.01 / beta
        np.testing.assert_allclose(_evaluate(g, values), slope, rtol=1e-7)  # difference of
        # two rates ~1e-3 apart in ~1e-2: cancellation leaves ~1e-9 of relative rounding


def _aoa_point(rng, p_alt, spread=0.95):
    t = rng.uniform(0, 300)
    e = {k: rng.uniform(-spread, spread) for k in ("e_gamma_nor", "e_alpha_nor", "e_Q_nor")}
    gamma = math.radians(rng.uniform(-1, 2))
    b_g = bound(t, *_bound(p_alt, "gamma"))
    b_a = bound(t, *_bound(p_alt, "alpha"))
    b_q = bound(t, *_bound(p_alt, "Q"))
    a_nom, a_nom_dot = alpha_nominal(t, p_alt)
    gamma_ref = gamma - b_g * e["e_gamma_nor"]                             # (34), (38)
    alpha = a_nom - b_g * e["e_gamma_nor"] + b_a * e["e_alpha_nor"]        # (36)
    law = altitude_law(t, gamma, gamma_ref, alpha, 0.0, p_alt)
    Q = law["v_Q"] + b_q * e["e_Q_nor"]
    law = altitude_law(t, gamma, gamma_ref, alpha, Q, p_alt)
    np.testing.assert_allclose(law["e_Q_nor"], e["e_Q_nor"], rtol=1e-12, atol=1e-12)
    return t, e, gamma, gamma_ref, alpha, Q, law, a_nom_dot, (b_a, b_q)


def test_aoa_split_equals_law_rate(setup):
    """eq. (47): f_alpha + g_alpha v_Q is e_alpha_nor_dot of the law (48) along the plant."""
    expr, nominal, p_alt, _ = setup
    f, g = expr.loops["alpha"]
    for rng, c, _coef in _points(expr, nominal, 2):
        s = _state(rng)
        t, e, gamma, gamma_ref, alpha, Q, law, a_nom_dot, (b_a, _) = _aoa_point(rng, p_alt)
        s.update(t=t, gamma=gamma)
        gref_dot = math.radians(rng.uniform(-0.1, 0.1))
        xdot, _ = _plant(s, c, alpha, Q)
        e_alpha_dot = xdot[3] + xdot[2] - a_nom_dot - gref_dot             # (34)-(36)
        b_a_dot = bound_rate(t, *_bound(p_alt, "alpha"))
        expected = normalized_error_rate(e_alpha_dot, e["e_alpha_nor"], b_a, b_a_dot)
        values = {**e, **_decays(expr, t), "gamma_ref_dot": gref_dot, "v_Q": law["v_Q"]}
        got = _evaluate(f, values) + _evaluate(g, values) * law["v_Q"]
        np.testing.assert_allclose(got, expected, rtol=RTOL)


def test_v_Q_rate_is_eq_49(setup):
    """v_Q_dot derived from (48) along the plant equals (49) with e_alpha_nor_dot of (47)."""
    expr, nominal, p_alt, _ = setup
    f, g = expr.loops["alpha"]
    k_alpha = p_alt["alt_k_alpha"]
    for rng, _c, _coef in _points(expr, nominal, 3):
        t, e, gamma, gamma_ref, alpha, Q, law, a_nom_dot, _ = _aoa_point(rng, p_alt)
        values = {**e, **_decays(expr, t), "gamma_ref_dot": rng.uniform(-1e-3, 1e-3),
                  "v_Q": law["v_Q"]}
        rate = _evaluate(f, values) + _evaluate(g, values) * law["v_Q"]
        expected = -k_alpha * math.pi * rate / (2 * math.cos(math.pi * e["e_alpha_nor"] / 2) ** 2)
        np.testing.assert_allclose(_evaluate(expr.v_Q_dot, values), expected, rtol=RTOL)


def test_v_Q_rate_by_finite_difference(setup):
    """v_Q_dot against a central difference of the law (48) along the plant's rates."""
    expr, nominal, p_alt, _ = setup
    for rng, c, _coef in _points(expr, nominal, 4):
        s = _state(rng)
        # moderate errors: near |e_nor| = 1 the law (tan) is too steep for a difference
        t, e, gamma, gamma_ref, alpha, Q, law, _, _ = _aoa_point(rng, p_alt, spread=0.5)
        s.update(t=t, gamma=gamma)
        gref_dot = math.radians(rng.uniform(-0.1, 0.1))
        xdot, _ = _plant(s, c, alpha, Q)
        step = 1e-8  # e_alpha_nor moves at up to ~1e3 /s here

        v_Q = [altitude_law(t + dt, gamma + dt * xdot[2], gamma_ref + dt * gref_dot,
                            alpha + dt * xdot[3], Q, p_alt)["v_Q"] for dt in (step, -step)]
        fd = (v_Q[0] - v_Q[1]) / (2 * step)
        values = {**e, **_decays(expr, t), "gamma_ref_dot": gref_dot, "v_Q": law["v_Q"]}
        # central difference: truncation O(step^2) plus rounding O(eps |v_Q| / step)
        np.testing.assert_allclose(_evaluate(expr.v_Q_dot, values), fd, rtol=1e-5, atol=1e-12)


def test_pitch_split_equals_plant_rate(setup):
    """eq. (55): f_Q + g_Q delta_e with the plant's eta_ddot is the plant's e_Q_nor_dot."""
    expr, nominal, p_alt, _ = setup
    f, g = expr.loops["Q"]
    for rng, c, coef in _points(expr, nominal, 5):
        s = _state(rng)
        alpha = math.radians(rng.uniform(1.1, 3.9))
        e_nor = rng.uniform(-0.95, 0.95)
        v_q_dot = rng.uniform(-1.0, 1.0)
        xdot, sig = _plant(s, c, alpha, 0.0)
        b_q = bound(s["t"], *_bound(p_alt, "Q"))
        b_q_dot = bound_rate(s["t"], *_bound(p_alt, "Q"))
        expected = normalized_error_rate(xdot[4] - v_q_dot, e_nor, b_q, b_q_dot)
        values = {**s, **coef, **_decays(expr, s["t"]), "alpha": alpha, "e_Q_nor": e_nor,
                  "v_Q_dot": v_q_dot, "eta1_ddot": sig["eta1_ddot"],
                  "eta2_ddot": sig["eta2_ddot"]}
        got = _evaluate(f, values) + _evaluate(g, values) * s["delta_e"]
        np.testing.assert_allclose(got, expected, rtol=RTOL)


def test_plant_satisfies_eq_5(setup):
    """Iyy Q_dot = M + sum psi_i eta_i_ddot (eq. (5)), which the paper's form of (55) uses."""
    expr, nominal, _, _ = setup
    for rng, c, _coef in _points(expr, nominal, 6):
        s = _state(rng)
        _, sig = _plant(s, c, math.radians(rng.uniform(1, 4)), rng.uniform(-0.01, 0.01))
        rhs = sig["M"] + c["psi1"] * sig["eta1_ddot"] + c["psi2"] * sig["eta2_ddot"]
        np.testing.assert_allclose(c["Iyy"] * sig["Q_dot"], rhs, rtol=1e-11)


def test_velocity_parameterization_equals_plant(setup):
    """eq. (20)-(24): Theta_V^T Psi_V + Theta_Phi^T Psi_Phi Phi - g sin(gamma) = V_dot (d = 0)."""
    expr, nominal, _, _ = setup
    for rng, c, coef in _points(expr, nominal, 7):
        s = dict(_state(rng), thrust_dist=0.0)
        alpha = math.radians(rng.uniform(1.1, 3.9))
        xdot, _ = _plant(s, c, alpha, 0.0)
        values = {**s, **coef, "alpha": alpha}
        np.testing.assert_allclose(_evaluate(expr.V_dot_param, values), xdot[0], rtol=RTOL)


def test_upsilon_equals_velocity_law(setup):
    """eq. (26): Upsilon_V of the expressions is the velocity law's Upsilon_V."""
    expr, nominal, _, p_vel = setup
    rng = np.random.default_rng(8)
    for _ in range(N_POINTS):
        t, V = rng.uniform(0, 30), rng.uniform(5800, 8200)
        e_nor = rng.uniform(-0.95, 0.95)
        beta = bound(t, p_vel["vel_beta_V_w0"], p_vel["vel_beta_V_winf"],
                     p_vel["vel_beta_V_tau"])
        out = velocity_law(t, V, V - e_nor * beta, 0.0, 0.0, 0.0, 0.05, 0.0, 0.2, 1500.0, 0.3,
                           0.0, (-11.0, 0.8, 1.0, 0.19), p_vel)
        got = _evaluate(expr.Upsilon_V, {"e_V_nor": e_nor, **_decays(expr, t)})
        np.testing.assert_allclose(got, out["Upsilon_V"], rtol=RTOL)


def test_split_inputs_are_absent_from_f(setup):
    """f_x does not depend on its loop's input (the split of (40), (47), (55))."""
    expr = setup[0]
    for loop, u in (("gamma", "delta_c"), ("alpha", "v_Q"), ("Q", "delta_e")):
        f, g = expr.loops[loop]
        assert u not in {s.name for s in f.free_symbols | g.free_symbols}


def test_limited_surfaces_refused():
    with pytest.raises(ValueError, match="limit_surfaces = True"):
        derive_expressions(paper_scenario(limit_surfaces=True))


def test_velocity_constants_of_eq_33(setup):
    """a_V, b_V, lambda_V with the scenario's gains (Sect. 4 and scenario.py), by hand."""
    expr = setup[0]
    v = expr.velocity
    # a_V = min{2 k_V, kappa_V1/rho_V1, kappa_V2/rho_V2} = min{10, 5/0.5, 0.5/0.05}:
    # the scenario's Remark-5 rule rho_Vi = kappa_Vi / (2 k_V) gives a_V = 2 k_V.
    assert float(v["a_V"]) == pytest.approx(10.0, rel=1e-15)
    theta, phi, L0 = (expr.symbols[n] for n in ("Theta", "Theta_Phi_norm", "L_V0"))
    # b_V = eps + kappa_V1 Theta^2 / 2 + kappa_V2 ||Theta_Phi||^2 / 2 = 0.1 + 10 + 4
    assert float(v["b_V"].subs({theta: 2.0, phi: 4.0})) == pytest.approx(14.1, rel=1e-14)
    lam = float(v["lambda_V"].subs({theta: 2.0, phi: 4.0, L0: 1.0}))
    assert lam == pytest.approx(math.sqrt(2 * 14.1 / 10.0), rel=1e-14)
