"""sup |f/g| at one point (43), the relational reach set of the pitch loop, the tube.

Sources of the expected values: the ratio of two hand-written functions whose
supremum is known in closed form; random samples of the project's own ``f_gamma``,
``g_gamma`` over the default box (the certified bound must hold them all); a linear
system whose exact reach set is the image of the initial box under ``exp(A t)``.
"""

import math

import numpy as np
import pytest
import sympy as sp

from ahv_analysis.certify.ratio import envelope_boxes, ratio_bracket


def test_ratio_bracket_against_a_known_supremum():
    # f = c1 x, g = c2 (x + 1/2) on x in [0, 1], c1 in [0.8, 1.2], c2 in [1, 3]:
    # |f/g| = c1 x / (c2 (x + 1/2)) increases in x and c1, decreases in c2, so
    # sup = 1.2 / (1 * 1.5) = 0.8 exactly; the two-corner quotient is 1.2 / 0.5 = 2.4
    x, c1, c2 = sp.symbols("x c1 c2")
    coefs = {"c1": (1.0, 0.8, 1.2), "c2": (2.0, 1.0, 3.0)}
    fractions = {"c1": 0.2, "c2": 0.5}
    br = ratio_bracket(c1 * x, c2 * (x + sp.Rational(1, 2)), {"x": (0.0, 1.0)}, coefs,
                       fractions, tolerance=1e-3)
    assert br["found"] == pytest.approx(0.8, rel=1e-12)
    assert 0.8 <= br["certified"] <= 0.8 * (1 + 1e-3)
    assert br["converged"]
    assert br["witness"]["c1"] == pytest.approx(1.2, rel=1e-6)
    assert br["witness"]["c2"] == pytest.approx(1.0, rel=1e-6)


def test_ratio_rejects_shared_coefficients():
    x, c = sp.symbols("x c")
    with pytest.raises(ValueError, match="share coefficient"):
        ratio_bracket(c * x, c + x, {"x": (0.0, 1.0)}, {"c": (1.0, 0.5, 1.5)}, {"c": 0.5})


def test_canard_ratio_holds_samples_on_the_default_box():
    from ahv_analysis.certify.envelope import default_envelope
    from ahv_analysis.symbolic.expressions import derive_expressions

    env = default_envelope()
    expr = derive_expressions(env.to_scenario())
    boxes, coefs, fractions = envelope_boxes(expr, env)
    f, g = expr.f("gamma"), expr.g("gamma")
    br = ratio_bracket(f, g, boxes, coefs, fractions, max_boxes=20000)
    # the numeric estimate of sup |f/g| on this box is about 84 deg (1.47 rad),
    # against 321 deg for the two-corner quotient
    assert math.degrees(br["found"]) == pytest.approx(84.0, abs=1.0)
    # measured gap 4.4 % at 20,000 boxes (docs/certificate-tube.md)
    assert br["found"] <= br["certified"] <= 1.05 * br["found"]
    names = sorted({s.name for s in (f.free_symbols | g.free_symbols)})
    syms = [sp.Symbol(n) for n in names]
    ratio = sp.lambdify(syms, sp.Abs(f / g), "numpy")
    rng = np.random.default_rng(7)
    cols = []
    for n in names:
        lo, hi = (coefs[n][1], coefs[n][2]) if n in coefs else boxes[n]
        cols.append(lo + (hi - lo) * rng.random(20000))
    values = ratio(*cols)
    assert np.all(values <= br["certified"])
    assert values.max() <= br["found"]   # sampling does not beat the search either


def test_zonotope_reach_of_a_linear_system_contains_the_exact_set():
    import scipy.linalg

    from ahv_analysis.certify.reach import Zonotope, reach_linear

    # x' = A x from the zonotope x0: the exact reach set at T is exp(A T) x0, a
    # zonotope with centre exp(A T) c and generators exp(A T) G (scipy.linalg.expm)
    a = np.array([[0.0, 1.0], [-4.0, -0.4]])
    x0 = Zonotope(np.array([1.0, 0.0]), np.array([[0.1, 0.02], [0.0, 0.1]]))
    exact = scipy.linalg.expm(a * 2.0)
    centre, radius = exact @ x0.center, np.abs(exact @ x0.generators).sum(axis=1)
    coarse = reach_linear(a, x0, 2.0, 200)
    fine = reach_linear(a, x0, 2.0, 1000)
    for r in (coarse, fine):
        assert np.all(r.lo <= centre - radius) and np.all(centre + radius <= r.hi)
    # first order: the overestimate shrinks with the step (measured 1.86/2.24 at 200
    # steps, 1.16/1.23 at 1000)
    ratio_fine = (fine.hi - fine.lo) / (2 * radius)
    ratio_coarse = (coarse.hi - coarse.lo) / (2 * radius)
    assert np.all(ratio_fine < ratio_coarse)
    assert np.all(ratio_fine < 1.3)
    # every generator direction is kept: the end zonotope holds the exact image of
    # each vertex of x0 (its support in the direction of each exact generator)
    z = fine.zonotope
    for signs in ((1, 1), (1, -1), (-1, 1), (-1, -1)):
        point = exact @ (x0.center + x0.generators @ np.array(signs, dtype=float))
        for d in (np.array([1.0, 0.0]), np.array([0.0, 1.0]), np.array([1.0, 1.0])):
            support = d @ z.center + np.abs(d @ z.generators).sum()
            assert d @ point <= support
            assert -d @ point <= -d @ z.center + np.abs(d @ z.generators).sum()


def test_zonotope_reduction_keeps_the_set_inside():
    from ahv_analysis.certify.reach import Zonotope

    rng = np.random.default_rng(3)
    z = Zonotope(np.zeros(3), rng.normal(size=(3, 40)), keep=2)
    r = z.reduce(10)
    assert r.generators.shape[1] <= 10
    assert np.allclose(r.generators[:, :2], z.generators[:, :2])   # kept generators
    # Girard's reduction over-approximates: the hull can only grow
    assert np.all(r.radius >= z.radius * (1 - 1e-12))
    # random points of z lie in r: check by the support function in random directions
    pts = z.generators @ rng.uniform(-1, 1, size=(40, 200))
    for d in rng.normal(size=(20, 3)):
        assert np.all(d @ pts <= np.abs(d @ r.generators).sum() + 1e-12)
