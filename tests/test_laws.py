"""Each control law against hand-computed values at chosen states (eqs. (14)-(56))."""

import math

import numpy as np
import pytest

from ahv_analysis.controllers import laws
from ahv_analysis.model.parameters import load_parameters
from ahv_analysis.controllers.scenario import (
    ScenarioError, controller_params, paper_scenario)


@pytest.fixture(scope="module")
def ctl():
    return controller_params(paper_scenario(), load_parameters())


def test_command_filter_rates():
    # x'' = wn^2 (r - x) - 2 zeta wn x': r = 8000, x = 6000, x' = 1, zeta 0.9, wn 0.02.
    x_dot, x_ddot = laws.command_filter_rates(6000.0, 1.0, 8000.0, 0.9, 0.02)
    assert x_dot == 1.0
    assert x_ddot == pytest.approx(0.0004 * 2000.0 - 2 * 0.9 * 0.02 * 1.0, rel=1e-14)


def test_fpa_reference_value_and_refusal():
    # eq. (15) by hand: asin((-0.02 (80000 - 80500) + 5) / 6000) = asin(15/6000).
    g = laws.fpa_reference(80000.0, 80500.0, 5.0, 6000.0, 0.02)
    assert g == pytest.approx(math.asin(15.0 / 6000.0), rel=1e-14)
    with pytest.raises(ValueError, match=r"arcsin argument .* = 1\.5 is outside \[-1, 1\]"):
        laws.fpa_reference(0.0, 0.0, 9000.0, 6000.0, 0.02)


def test_velocity_governor_rate():
    # eq. (14): 16 (0.69 - 0.9) - 5 (-3) = -3.36 + 15.
    assert laws.velocity_governor_rate(-3.0, 0.9, 0.69, 16.0, 5.0) == pytest.approx(
        16.0 * (0.69 - 0.9) + 15.0, rel=1e-14)


def test_velocity_regressors_by_hand():
    # eqs. (22), (24) with qbar S / m = 1500 * 17 / 300 = 85.
    a, dc, de = 0.05, -0.08, 0.2
    psi_v, psi_phi = laws.velocity_regressors(a, dc, de, 1500.0, 300.0, 17.0)
    k = 85.0
    ca = math.cos(a)
    expected_v = [k * a**3 * ca, k * a**2 * ca, k * a * ca, k * ca, -k * a**2, -k * a, -k,
                  -k * dc**2, -k * dc, -k * de**2, -k * de]
    np.testing.assert_allclose(psi_v, expected_v, rtol=1e-14)
    np.testing.assert_allclose(psi_phi, [k * ca * a**3, k * ca * a**2, k * ca * a, k * ca],
                               rtol=1e-14)


def test_velocity_law_by_hand(ctl):
    # eq. (29)-(31) typed out independently with numpy at one state.
    p = ctl["velocity"]
    t, V, V_ref, V_des_dot, V_adj = 2.0, 6010.0, 6004.0, 3.0, -1.5
    gamma, alpha, dc, de, qbar, Phi = 0.01, 0.06, -0.07, 0.2, 1530.0, 0.6
    th, thphi = 0.02, np.array(ctl["theta_phi0"])
    r = laws.velocity_law(t, V, V_ref, V_des_dot, V_adj, gamma, alpha, dc, de, qbar, Phi,
                          th, tuple(thphi), p)
    beta = 46.0 * math.exp(-0.8 * t) + 4.0
    beta_dot = -0.8 * 46.0 * math.exp(-0.8 * t)
    e = V - V_ref
    e_tan = math.tan(math.pi * e / (2 * beta))
    ups = math.pi * (1 + e_tan**2) / (2 * beta)
    k = qbar * 17.0 / 300.0
    psi_v = k * np.array([alpha**3 * math.cos(alpha), alpha**2 * math.cos(alpha),
                          alpha * math.cos(alpha), math.cos(alpha), -alpha**2, -alpha, -1,
                          -dc**2, -dc, -de**2, -de])
    psi_phi = k * math.cos(alpha) * np.array([alpha**3, alpha**2, alpha, 1.0])
    n = np.linalg.norm(psi_v)
    tp = thphi @ psi_phi
    phi_com = (-5.0 * e_tan / ups + beta_dot * e / beta + 32.174 * math.sin(gamma)
               + V_des_dot - 5.0 * V_adj
               - n * th * math.tanh(0.2785 * ups * e_tan * n * th / 0.1)) / tp
    assert r["Phi_com"] == pytest.approx(phi_com, rel=1e-12)
    # kappa_V1 = 5, rho_V1 = 0.5, kappa_V2 = 0.5, rho_V2 = 0.05: the scenario's
    # defaults (Remark-5 rule rho_Vi = kappa_Vi / (2 k_V)).
    assert r["theta_hat_dot"] == pytest.approx((ups * abs(e_tan) * n - 5.0 * th) / 0.5,
                                               rel=1e-12)
    raw = (ups * e_tan * psi_phi * Phi - 0.5 * thphi) / 0.05
    np.testing.assert_allclose(r["theta_phi_hat_dot"], raw, rtol=1e-12)


def test_projection_stops_outward_motion_only(ctl):
    # Proj of (31): at the lower edge of the box a negative (outward) raw rate is
    # zeroed and a positive (inward) one passes unchanged; inside the box nothing
    # is changed.  The raw rate is (31) typed out by hand.
    p = dict(ctl["velocity"])
    lo = np.array([p[f"vel_box_lo_{i}"] for i in range(4)])
    for e_V in (-10.0, 40.0):
        args = (0.0, 6000.0 + e_V, 6000.0, 0.0, 0.0, 0.0, 0.06, 0.0, 0.0, 1500.0, 0.5, 0.0)
        r = laws.velocity_law(*args, tuple(lo), p)
        beta = 50.0
        e_tan = math.tan(math.pi * e_V / (2 * beta))
        ups = math.pi * (1 + e_tan**2) / (2 * beta)
        psi = 1500.0 * 17.0 / 300.0 * math.cos(0.06) * 0.06 ** np.arange(3, -1, -1)
        raw = (ups * e_tan * psi * 0.5 - 0.5 * lo) / 0.05  # kappa_V2, rho_V2 defaults
        np.testing.assert_allclose(r["theta_phi_hat_dot"], np.where(raw < 0, 0.0, raw),
                                   rtol=1e-12, atol=0.0)
        assert np.any(raw < 0) and (e_V < 0 or np.any(raw > 0))
        inside = laws.velocity_law(*args, tuple(ctl["theta_phi0"]), p)
        raw_in = (ups * e_tan * psi * 0.5 - 0.5 * np.array(ctl["theta_phi0"])) / 0.05
        np.testing.assert_allclose(inside["theta_phi_hat_dot"], raw_in, rtol=1e-12)


def test_altitude_law_by_hand(ctl):
    # eqs. (34)-(56) typed out at one state (rad, rad/s).
    p = ctl["altitude"]
    t, gamma, gamma_ref, alpha, Q = 3.0, 0.002, 0.001, 0.0605, 0.003
    r = laws.altitude_law(t, gamma, gamma_ref, alpha, Q, p)
    d = math.pi / 180.0
    bg = (0.2 * math.exp(-0.3) + 0.2) * d
    bq = (10.0 * math.exp(-0.3) + 4.0) * d
    anom = (2.0 * math.exp(-0.03) + 1.5) * d
    eg = gamma - gamma_ref
    dc = -1.0 * 0.5 * math.tan(math.pi * eg / (2 * bg))        # sign(C_L^dc) = +1
    ea = alpha - (anom - eg)
    vq = -8.0 * math.tan(math.pi * ea / (2 * bg))              # beta_alpha = beta_gamma
    de = +1.0 * 25.0 * math.tan(math.pi * (Q - vq) / (2 * bq))  # sign(C_M^de) = -1
    assert r["delta_c"] == pytest.approx(dc, rel=1e-12)
    assert r["v_Q"] == pytest.approx(vq, rel=1e-12)
    assert r["delta_e"] == pytest.approx(de, rel=1e-12)
    # Asymmetric band of Sect. 4: alpha_nom +/- (beta_gamma + beta_alpha).
    assert r["alpha_hi"] - r["alpha_nom"] == pytest.approx(2 * bg, rel=1e-12)
    assert r["alpha_nom"] - r["alpha_lo"] == pytest.approx(2 * bg, rel=1e-12)


def test_surface_limits_clip_when_enabled():
    ctl = controller_params(paper_scenario(limit_surfaces=True, surface_limit_deg=30.0),
                            load_parameters())
    r = laws.altitude_law(0.0, 0.0, 0.0, 0.0, 0.5, ctl["altitude"])
    assert r["delta_e"] == pytest.approx(-math.radians(30.0), rel=1e-14) or \
        r["delta_e"] == pytest.approx(math.radians(30.0), rel=1e-14)


def test_signs_from_coefficients():
    # sign(g_gamma) = sign(C_L^dc) = +1, sign(g_Q) = sign(C_M^de) = -1 (docs/model.md).
    ctl = controller_params(paper_scenario(), load_parameters())
    assert ctl["altitude"]["alt_sign_g_gamma"] == 1.0
    assert ctl["altitude"]["alt_sign_g_Q"] == -1.0
    rigid = load_parameters("parker2007-rigid")
    with pytest.raises(ScenarioError, match="C_L\\^dc = 0"):
        controller_params(paper_scenario(), rigid)


def test_thrust_disturbance():
    p = {"dist_disturbance_amplitude": 0.05, "dist_disturbance_frequency": 1.0,
         "dist_disturbance_phase": 0.0}
    assert laws.thrust_disturbance(math.pi / 2, p) == pytest.approx(0.05, rel=1e-14)
