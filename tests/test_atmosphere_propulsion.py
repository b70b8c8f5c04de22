"""Atmosphere, thrust, oblique shock, Rayleigh choking and the FER limits.

The checks against the independent gas-dynamics solvers of pygasflow are in
``tests/test_gasflow_oracle.py`` (the ``oracle`` extra).
"""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ahv_analysis.model.atmosphere import (
    FT_TO_M, MAX_ALTITUDE_FT, density, speed_of_sound, standard_atmosphere, temperature)
from ahv_analysis.model.plant import plant_params
from ahv_analysis.model.propulsion import (
    ChokingTable, choking_fer, fer_saturation, thrust)


@pytest.fixture(scope="module")
def coeffs():
    return plant_params()


# ---- atmosphere ---------------------------------------------------------------------

@pytest.mark.parametrize("h_ft, temp_k, sound_ftps, atol_t, atol_a", [
    # 1976 U.S. Standard Atmosphere tables, rounded to the digits given: sea level
    # 288.15 K / 1116.45 ft/s; 80,000 ft 220.9 K / 977.6 ft/s (docs/model.md).
    (0.0, 288.15, 1116.45, 1e-9, 5e-3),
    (80000.0, 220.9, 977.6, 0.05, 0.05),
])
def test_standard_table_values(h_ft, temp_k, sound_ftps, atol_t, atol_a):
    assert temperature(h_ft) == pytest.approx(temp_k, abs=atol_t)
    assert speed_of_sound(h_ft) == pytest.approx(sound_ftps, abs=atol_a)


def test_isothermal_layer_and_mach_of_the_paper():
    # 11-20 km geopotential is isothermal at 216.65 K (1976 standard); 65,000 ft is in it.
    assert temperature(65000.0) == pytest.approx(216.65, abs=1e-9)
    # 6000 ft/s at 80,000 ft is Mach 6.14 (docs/model.md).
    assert 6000.0 / speed_of_sound(80000.0) == pytest.approx(6.14, abs=5e-3)


def test_closed_form_matches_ambiance():
    # Independent implementation: ambiance (ICAO 1993 = 1976 standard below 80 km).
    rng = np.random.default_rng(7)
    h = np.concatenate([rng.uniform(0.0, 80000.0 / FT_TO_M, 40),
                        [36089.0, 65617.0, 104987.0, 154199.0, 167323.0, 232940.0]])
    ref_t, ref_a = standard_atmosphere(h)
    np.testing.assert_allclose([temperature(x) for x in h], ref_t, rtol=1e-10)
    np.testing.assert_allclose([speed_of_sound(x) for x in h], ref_a, rtol=1e-10)


def test_standard_atmosphere_refuses_out_of_range():
    with pytest.raises(ValueError, match="outside ambiance's range 0..262467 ft"):
        standard_atmosphere(270000.0)
    with pytest.raises(ValueError, match="outside ambiance's range"):
        standard_atmosphere(-10.0)


def test_density_fit(coeffs):
    # Exponential fit: rho(h0) = rho0, and a factor e per scale height (analytic).
    assert density(coeffs["h0"], coeffs) == pytest.approx(coeffs["rho0"], rel=1e-15)
    assert density(coeffs["h0"] + coeffs["hs"], coeffs) == pytest.approx(
        coeffs["rho0"] / math.e, rel=1e-14)


@given(st.floats(0.0, MAX_ALTITUDE_FT - 1.0), st.floats(1.0, 20000.0))
@settings(max_examples=60, deadline=None)
def test_density_falls_with_altitude(h, dh):
    c = {"rho0": 6.7429e-5, "h0": 85000.0, "hs": 21358.8}    # docs/model.md
    assert density(h + dh, c) < density(h, c)


# ---- thrust, eq. (10) --------------------------------------------------------------

def test_thrust_matches_parker_form_at_reference_qbar(coeffs):
    # Independent formulation: Parker's T = sum (beta_i Phi + beta_j) alpha^k, fitted at
    # qbar0 = 2000 psf, beta from docs/model.md.  The paper's coefficients are
    # beta / 34,000 rounded to six digits, hence rtol 1e-4.
    beta = (-3.7693e5, -3.7225e4, 2.6814e4, -1.7277e4, 3.5542e4, -2.4216e3, 6.3785e3,
            -1.0090e2)
    rng = np.random.default_rng(3)
    for alpha, phi in zip(rng.uniform(-0.05, 0.1, 8), rng.uniform(0.05, 1.0, 8)):
        parker = ((beta[0] * phi + beta[1]) * alpha ** 3 + (beta[2] * phi + beta[3]) * alpha ** 2
                  + (beta[4] * phi + beta[5]) * alpha + beta[6] * phi + beta[7])
        assert thrust(alpha, phi, 2000.0, coeffs) == pytest.approx(parker, rel=1e-4, abs=1.0)


def test_thrust_rises_with_fer_and_dynamic_pressure(coeffs):
    alpha = math.radians(3.5)
    values = [thrust(alpha, phi, 1500.0, coeffs) for phi in np.linspace(0.1, 1.0, 10)]
    assert np.all(np.diff(values) > 0)
    assert thrust(alpha, 0.3, 2000.0, coeffs) > thrust(alpha, 0.3, 1000.0, coeffs)


# ---- oblique shock and Rayleigh choking ---------------------------------------------

@pytest.mark.parametrize("mach, alpha_deg, h_ft, expected, atol", [
    # docs/model.md: about 0.69 at Mach 6.14, alpha 3.5 deg; about 1.0 near Mach 7 and
    # 1.35 near Mach 8.1 (alpha 1.5 deg).  "About": the page rounds, hence atol.
    (6.14, 3.5, 80000.0, 0.69, 0.01),
    (7.0, 2.5, 85000.0, 1.0, 0.06),
    (8.1, 1.5, 90000.0, 1.35, 0.02),
])
def test_choking_fer_reported_values(coeffs, mach, alpha_deg, h_ft, expected, atol):
    value = choking_fer(mach, math.radians(alpha_deg), temperature(h_ft), coeffs)
    assert value == pytest.approx(expected, abs=atol)


@given(st.floats(4.5, 9.5), st.floats(0.05, 1.0), st.floats(-1.0, 5.0),
       st.floats(65000.0, 100000.0))
@settings(max_examples=60, deadline=None)
def test_choking_fer_rises_with_mach(mach, dmach, alpha_deg, h_ft):
    c = plant_params()
    alpha, t_inf = math.radians(alpha_deg), temperature(h_ft)
    assert choking_fer(mach + dmach, alpha, t_inf, c) > choking_fer(mach, alpha, t_inf, c)


# ---- FER saturation (13) and user tables ---------------------------------------------

def test_fer_saturation():
    # eq. (13): Phi = Phi_com inside [Phi_cool, Phi_choke], the nearest limit outside.
    assert fer_saturation(0.4, 0.01, 0.7) == 0.4
    assert fer_saturation(0.001, 0.01, 0.7) == 0.01
    assert fer_saturation(1.3, 0.01, 0.7) == 0.7


def test_choking_table():
    table = ChokingTable(mach=(5.0, 7.0, 9.0), alpha=(0.0, 0.1),
                         values=((0.5, 0.6), (1.0, 1.1), (1.5, 1.6)))
    # Bilinear inside (analytic midpoint), nodes exact, clamped outside (documented).
    assert table(7.0, 0.1) == pytest.approx(1.1, rel=1e-15)
    assert table(6.0, 0.05) == pytest.approx(0.8, rel=1e-12)
    assert table(12.0, -1.0) == pytest.approx(1.5, rel=1e-15)


def test_choking_table_refusals():
    with pytest.raises(ValueError, match=r"ChokingTable mach = \[7.0, 5.0\] must be a "
                                         "strictly increasing"):
        ChokingTable(mach=(7.0, 5.0), alpha=(0.0, 0.1), values=((1, 1), (1, 1)))
    with pytest.raises(ValueError, match=r"values have shape \(2, 3\); expected"):
        ChokingTable(mach=(5.0, 7.0), alpha=(0.0, 0.1), values=((1, 1, 1), (1, 1, 1)))
    with pytest.raises(ValueError, match="values must be finite and > 0"):
        ChokingTable(mach=(5.0, 7.0), alpha=(0.0, 0.1), values=((1, 0), (1, 1)))
