"""The verified LP relaxation: sound against sampling, its dual bound against its own value.

Expected values: analytic optima of small relaxations (McCormick of ``x y`` on the unit
square has maximum 1; a convex square's relaxation has minimum 0 on an interval
through 0), dense sampling of the model's ``f_gamma`` and ``g_Q`` (with the
coefficients) on sub-boxes of the default envelope, and weak duality (the verified
dual bound is at or above the LP's optimum, up to the solver's tolerance).
"""

import json
import warnings

import numpy as np
import pytest
import sympy as sp

from ahv_analysis.certify.bounds import Objective, bracket
from ahv_analysis.certify import Certificate, certify, recheck_certificate
from ahv_analysis.certify.compute import _boxes
from ahv_analysis.certify.hypothesis import default_envelope
from ahv_analysis.certify.interval import interval
from ahv_analysis.certify.relaxation import Relaxation, relaxation_bound
from ahv_analysis.symbolic.expressions import derive_expressions

pytestmark = pytest.mark.filterwarnings("ignore:Solution may be inaccurate")


def test_mccormick_of_a_product_on_the_unit_square():
    x, y = sp.symbols("x y", real=True)
    relax = Relaxation(x * y - x, {x: interval(0, 1), y: interval(0, 1)})
    up, value, point = relax.maximize(1)
    # max of x y - x over the McCormick set: w <= y (x = 1 edge), so w - x <= 0 at best
    assert value == pytest.approx(0.0, abs=1e-7)
    assert 0.0 <= up <= 1e-6
    down, value, _ = relax.maximize(-1)
    # min x y - x = -1 at (1, 0); McCormick is exact at the vertices
    assert value == pytest.approx(1.0, abs=1e-7)
    assert 1.0 <= down <= 1.0 + 1e-6


def test_convex_square_relaxed_by_tangents_and_secant():
    x = sp.Symbol("x", real=True)
    relax = Relaxation(x ** 2, {x: interval(-1.0, 2.0)})
    up, value, _ = relax.maximize(1)
    assert value == pytest.approx(4.0, rel=1e-7)            # the secant's top, at x = 2
    assert 4.0 <= up <= 4.0 * (1 + 1e-6)
    down, value, _ = relax.maximize(-1)
    assert -value == pytest.approx(0.0, abs=1e-7)           # the node's lower bound 0
    assert -1e-6 <= down


@pytest.fixture(scope="module")
def model():
    env = default_envelope()
    expr = derive_expressions(env.to_scenario())
    boxes, coefs, fractions = _boxes(expr, env)
    return env, expr, boxes, coefs, fractions


@pytest.mark.parametrize("loop, kind", [("gamma", "f"), ("Q", "g"), ("alpha", "f")])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_relaxation_bound_never_below_sampled_values(model, loop, kind, seed):
    env, expr, boxes, coefs, fractions = model
    e = expr.f(loop) if kind == "f" else expr.g(loop)
    obj = Objective(e, "max_abs", boxes, coefs, fractions)
    rng = np.random.default_rng(seed)
    # a random sub-box (a quarter of each side) somewhere in the envelope
    start = obj.lo + (obj.hi - obj.lo) * rng.uniform(0.0, 0.75, obj.dim)
    lo, hi = start, start + 0.25 * (obj.hi - obj.lo)
    fn = sp.lambdify([sp.Symbol(n, real=True) for n in obj.var_names + obj.coef_names], e,
                     "numpy")
    n = 20000
    states = [rng.uniform(a, b, n) for a, b in zip(lo, hi)]
    cs = [rng.uniform(a, b, n) for a, b in zip(obj.c_lo, obj.c_hi)]
    values = np.asarray(fn(*states, *cs), dtype=float)
    for sense in (1, -1):
        up, lp_value, point = relaxation_bound(e, obj.var_names, obj.coef_names, lo, hi,
                                               obj._coef_balls, sense)
        assert up >= float(np.max(sense * values))
        # the verified dual bound is never below the relaxation's own optimum (the
        # solver's value, to its tolerance) -- and close to it: the dual is a good one
        assert up >= lp_value - 1e-7 * max(1.0, abs(lp_value))
        assert up <= lp_value + 1e-4 * max(1.0, abs(lp_value))
        assert point is not None and np.all(point >= lo - 1e-6 * (hi - lo + 1)) \
            and np.all(point <= hi + 1e-6 * (hi - lo + 1))


def test_relaxation_tightens_the_root_bound(model):
    """On the whole default box the relaxation beats interval arithmetic for f_gamma."""
    env, expr, boxes, coefs, fractions = model
    obj = Objective(expr.f("gamma"), "max_abs", boxes, coefs, fractions)
    interval_score = obj.enclosure_score(obj.lo, obj.hi)
    relaxed = Objective(expr.f("gamma"), "max_abs", boxes, coefs, fractions,
                        bounding="relaxation")
    relaxed_score = relaxed.enclosure_score(relaxed.lo, relaxed.hi)
    found = bracket(obj, tolerance=0.01).found      # 4.09 1/s (README table)
    assert found <= relaxed_score < interval_score
    assert relaxed_score < 1.1 * found < interval_score   # 4.32 against 6.15
    assert relaxed.candidates                            # the LP maximisers, for the found side


def test_relaxation_certificate_rechecks(tmp_path):
    cert = certify(default_envelope(), tolerance=0.05, max_boxes=400, bounding="both")
    assert {b["bounding"] for d in cert.brackets.values() for b in d.values()} == {"both"}
    path = tmp_path / "relaxed.json"
    cert.to_json(path)
    assert recheck_certificate(path).ok
    data = json.loads(path.read_text())
    data["brackets"]["gamma"]["f_max"]["certified"] = data["brackets"]["gamma"]["f_max"][
        "found"] * 0.999
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        bad = recheck_certificate(Certificate.from_dict(data))
    assert bad.first_difference == "brackets.gamma.f_max.certified"
