"""The shock, Rayleigh and choking relations against an independent solver: pygasflow.

pygasflow brings a web stack (panel, bokeh: about 166 MB), so it is not in the ``test``
extra but in ``oracle`` (``pip install -e ".[test,oracle]"``; CI installs it).  Without
it this module is skipped, with the reason; the relations are still checked against
reported values in ``tests/test_atmosphere_propulsion.py``.
"""

import math

import numpy as np
import pytest

pytest.importorskip("pygasflow", reason="pygasflow is not installed (the 'oracle' extra)")

from pygasflow.shockwave import max_theta_from_mach  # noqa: E402
from pygasflow.solvers import oblique_shockwave_solver, rayleigh_solver  # noqa: E402

from ahv_analysis.model.atmosphere import temperature  # noqa: E402
from ahv_analysis.model.plant import plant_params  # noqa: E402
from ahv_analysis.model.propulsion import (  # noqa: E402
    choking_fer, oblique_shock_angle, post_shock_mach, rayleigh_choking_ratio,
    shock_detached)


@pytest.fixture(scope="module")
def coeffs():
    return plant_params()


def test_oblique_shock_matches_pygasflow():
    # Independent solver: pygasflow's oblique_shockwave_solver (weak branch).
    rng = np.random.default_rng(11)
    for mach, theta_deg in zip(rng.uniform(3.0, 10.0, 12), rng.uniform(2.0, 20.0, 12)):
        ref = oblique_shockwave_solver("mu", mach, "theta", theta_deg, gamma=1.4,
                                       to_dict=True)
        theta = math.radians(theta_deg)
        assert math.degrees(oblique_shock_angle(mach, theta, 1.4)) == pytest.approx(
            float(ref["beta"]), rel=1e-9)
        assert post_shock_mach(mach, theta, 1.4) == pytest.approx(float(ref["md"]),
                                                                  rel=1e-9)


@pytest.mark.parametrize("mach", [1.5, 2.0, 3.0, 6.14, 10.0])
def test_shock_detachment_matches_pygasflow(mach):
    # Independent: pygasflow's maximum deflection (22.97 deg at Mach 2, the charts' value).
    theta_max = math.radians(float(max_theta_from_mach(mach, 1.4)))
    assert not shock_detached(mach, theta_max - 1e-4, 1.4)
    assert shock_detached(mach, theta_max + 1e-4, 1.4)


@pytest.mark.parametrize("gamma", [1.3, 1.4])
def test_rayleigh_ratio_matches_pygasflow(gamma):
    # pygasflow's rayleigh_solver gives T0/T0*; the choking ratio is its inverse.
    for mach in (0.3, 1.2, 2.0, 3.5, 5.0):
        ref = rayleigh_solver("m", mach, gamma=gamma, to_dict=True)
        assert rayleigh_choking_ratio(mach, gamma) == pytest.approx(1.0 / float(ref["ttrs"]),
                                                                    rel=1e-12)
    assert rayleigh_choking_ratio(1.0, gamma) == pytest.approx(1.0, rel=1e-15)


def test_choking_fer_matches_pygasflow_chain(coeffs):
    # The whole chain rebuilt from pygasflow: shock -> M2, adiabatic inlet -> Tt,
    # Rayleigh -> Tt*, heat release -> Phi (docs/model.md, "Choking limit").
    mach, alpha, h = 6.14, math.radians(3.5), 80000.0
    t_inf = temperature(h)
    shock = oblique_shockwave_solver("mu", mach, "theta",
                                     math.degrees(coeffs["ramp_angle"] + alpha), gamma=1.4,
                                     to_dict=True)
    ray = rayleigh_solver("m", float(shock["md"]), gamma=coeffs["gamma_burn"], to_dict=True)
    t_t = t_inf * (1.0 + 0.2 * mach ** 2)
    expected = coeffs["cp_burn"] * t_t * (1.0 / float(ray["ttrs"]) - 1.0) \
        / (coeffs["f_st"] * coeffs["H_f"] * coeffs["eta_c"])
    assert choking_fer(mach, alpha, t_inf, coeffs) == pytest.approx(expected, rel=1e-9)
