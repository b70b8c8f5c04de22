"""Performance functions and error transforms, eqs. (16)-(19), (38), (39), (49)."""

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from ahv_analysis.controllers.performance import (
    PerformanceFunction, design_decay_rate, inverse_tangent_error, normalized_error,
    normalized_error_rate, tangent_error, tangent_error_rate)

finite = dict(allow_nan=False, allow_infinity=False)


@st.composite
def bounds(draw):
    winf = draw(st.floats(1e-4, 1e3, **finite))
    w0 = winf * draw(st.floats(1.0001, 1e3, **finite))
    tau = draw(st.floats(1e-3, 10.0, **finite))
    return PerformanceFunction(w0, winf, tau)


@given(bounds(), st.floats(0.0, 1e3, **finite))
def test_bound_positive_decaying_between_limits(beta, t):
    # eq. (16): beta(0) = w0, beta -> winf, beta' < 0, winf <= beta(t) <= w0.
    value = beta.value(t)
    assert beta.winf <= value <= beta.w0 * (1 + 1e-12)
    assert beta.rate(t) <= 0.0
    assert beta.value(0.0) == pytest.approx(beta.w0, rel=1e-12)


@given(bounds(), st.floats(0.0, 50.0, **finite))
def test_bound_rate_is_derivative(beta, t):
    # Analytic derivative against a central difference (step 1e-6 s, O(h^2) error).
    h = 1e-6
    fd = (beta.value(t + h) - beta.value(t - h)) / (2 * h) if t > h else \
        (beta.value(t + h) - beta.value(t)) / h
    assert beta.rate(t) == pytest.approx(fd, rel=1e-4, abs=1e-7 * beta.w0)


@given(st.floats(-0.999999, 0.999999, **finite))
def test_tangent_transform_invertible_on_open_interval(e_nor):
    # eqs. (18)/(39) and their inverse 2 atan(.)/pi (used in (45), (53), (60)).
    e_tan = tangent_error(e_nor)
    assert math.copysign(1.0, e_tan) == math.copysign(1.0, e_nor) or e_nor == 0.0
    assert inverse_tangent_error(e_tan) == pytest.approx(e_nor, abs=1e-12)


@given(st.floats(-0.99, 0.99, **finite), st.floats(-10.0, 10.0, **finite))
def test_tangent_rate_matches_difference(e_nor, rate):
    # eq. (19)/(49): d tan(pi e/2)/dt = pi e_dot / (2 cos^2(pi e / 2)), against a
    # central difference in e_nor whose step shrinks with the distance to the pole at
    # |e_nor| = 1 (truncation ~ (step / (1 - |e|))^2 = 1e-10, rounding ~ 1e-11
    # relative), times the rate (a fixed step of 1e-7 failed near the pole:
    # e_nor = 0.984375, 0.8 % off).
    delta = 1e-5 * (1.0 - abs(e_nor))
    fd = rate * (tangent_error(e_nor + delta) - tangent_error(e_nor - delta)) / (2 * delta)
    assert tangent_error_rate(e_nor, rate) == pytest.approx(fd, rel=1e-6, abs=1e-12)


def test_tangent_grows_without_bound_near_one():
    # e_tan -> +inf as e_nor -> 1^- (Sect. 3.1).
    assert tangent_error(1 - 1e-9) > 1e8
    assert tangent_error(-1 + 1e-9) < -1e8


def test_normalized_error_and_rate():
    # eq. (38) and d/dt (e/beta) = (e_dot - beta_dot e_nor)/beta, hand-computed.
    assert normalized_error(2.0, 8.0) == 0.25
    assert normalized_error_rate(1.0, 0.25, 8.0, -2.0) == pytest.approx((1.0 + 0.5) / 8.0)


def test_paper_velocity_bound_satisfies_remark_3():
    # Sect. 4 with eq. (17): beta_V = 46 e^{-0.8 t} + 4 needs tau > ln(46)/5 = 0.766.
    tau_min = design_decay_rate(50.0, 4.0, 5.0, 5.0)
    assert tau_min == pytest.approx(math.log(46.0) / 5.0, rel=1e-12)
    assert 0.8 > tau_min
    beta = PerformanceFunction(50.0, 4.0, 0.8)
    assert beta.convergence_time(5.0) == pytest.approx(math.log(46.0) / 0.8, rel=1e-12)
    assert beta.value(beta.convergence_time(5.0)) == pytest.approx(5.0, rel=1e-12)


def test_paper_fpa_bound_convergence_time():
    # Sect. 4 with eq. (16): beta_gamma = 0.2 e^{-0.1 t} + 0.2 deg reaches 0.25 deg at
    # ln(0.2/0.05)/0.1 = 13.9 s < 15 s.
    beta = PerformanceFunction(0.4, 0.2, 0.1)
    assert beta.convergence_time(0.25) == pytest.approx(math.log(4.0) / 0.1, rel=1e-12)
    assert beta.convergence_time(0.25) < 15.0


@pytest.mark.parametrize("args, match", [
    ((50.0, 5.0, 5.0, 5.0), "winf = 5.0 must be < precision"),
    ((50.0, 6.0, 5.0, 5.0), "winf = 6.0 must be < precision"),
    ((5.0, 4.0, 5.0, 5.0), "precision = 5.0 must be < w0"),
    ((50.0, 0.0, 5.0, 5.0), "winf = 0.0 must be > 0"),
    ((50.0, 4.0, 5.0, 0.0), "convergence_time = 0.0 s must be > 0"),
])
def test_design_rule_refuses_wrong_ordering(args, match):
    with pytest.raises(ValueError, match=match):
        design_decay_rate(*args)


@pytest.mark.parametrize("args, match", [
    ((4.0, 4.0, 0.8), "w0 = 4.0 must be > winf"),
    ((50.0, -1.0, 0.8), "winf = -1.0 must be > 0"),
    ((50.0, 4.0, 0.0), "tau = 0.0 must be > 0"),
    ((np.nan, 4.0, 0.8), "w0 = nan must be a finite number"),
])
def test_performance_function_refusals(args, match):
    with pytest.raises(ValueError, match=match):
        PerformanceFunction(*args)
