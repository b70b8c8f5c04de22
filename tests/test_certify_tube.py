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
    from ahv_analysis.certify.hypothesis import default_envelope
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
    # the overestimate shrinks with the step (measured 1.12/1.14 of the exact width at
    # 200 steps, 1.022/1.027 at 1000)
    ratio_fine = (fine.hi - fine.lo) / (2 * radius)
    ratio_coarse = (coarse.hi - coarse.lo) / (2 * radius)
    assert np.all(ratio_fine < ratio_coarse)
    assert np.all(ratio_fine < 1.05)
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


def test_filter_range_over_a_window_matches_the_integrated_filter():
    from scipy.integrate import solve_ivp

    from ahv_analysis.certify.oscillator import filter_ranges
    from ahv_analysis.controllers.laws import command_filter_rates

    zeta, omega = 0.9, 0.02            # the paper scenario's filter
    sol = solve_ivp(lambda t, y: command_filter_rates(y[0], y[1], 90000.0, zeta, omega),
                    (0.0, 600.0), [80000.0, 0.0], rtol=1e-11, atol=1e-9, dense_output=True)
    for window in ((0.0, 1.0), (10.0, 60.0), (60.0, 250.0), (250.0, 600.0)):
        (lo, hi), (rlo, rhi) = filter_ranges(80000.0, 90000.0, zeta, omega, window=window)
        y = sol.sol(np.linspace(*window, 20001))
        # the closed form against the integrated law: it holds every sample (to the
        # integration's error, 1e-7 ft here) and is reached by them (to the sampling
        # grid's miss of an interior peak, below 1e-6)
        assert lo - 1e-7 <= y[0].min() <= lo + 1e-6 and hi - 1e-6 <= y[0].max() <= hi + 1e-7
        assert rlo - 1e-9 <= y[1].min() <= rlo + 1e-6 and rhi - 1e-6 <= y[1].max() <= rhi + 1e-9
    whole = filter_ranges(80000.0, 90000.0, zeta, omega)
    unbounded = filter_ranges(80000.0, 90000.0, zeta, omega, window=(0.0, math.inf))
    assert np.allclose(np.ravel(unbounded), np.ravel(whole), rtol=1e-12, atol=0)


@pytest.mark.parametrize("method", ["flow", "euler"])
def test_pitch_reach_holds_simulated_trajectories(method):
    from ahv_analysis.certify.hypothesis import default_envelope
    from ahv_analysis.certify.reach import pitch_reach, pitch_simulator

    env = default_envelope()
    phi = (0.3179, 0.3179)            # the trim's FER (consistent start), held
    horizon = 5e-4
    res = pitch_reach(env, horizon=horizon, steps=50, inputs={"Phi": phi}, record_every=1,
                      method=method)
    assert res.error is None and res.reached == horizon
    assert res.settings["method"] == method
    info, fly = pitch_simulator(env, horizon=horizon, inputs={"Phi": phi})
    rng = np.random.default_rng(1)
    lo, hi = res.bounds["delta_e"]
    for _ in range(4):
        p = {n: info["nominal"][n] + info["halfwidth"][n] * rng.choice([-1.0, 1.0])
             for n in info["nominal"]}
        values = fly(p, (phi[0], 0.0), np.linspace(0.0, horizon, 11))
        assert np.all((lo <= values) & (values <= hi))
    # the measured enclosure over the first 0.5 ms (docs/certificate-tube.md)
    assert math.degrees(hi) < 30.0


def test_a_tube_slice_breaks_by_the_canard_and_keeps_V_and_alpha():
    from ahv_analysis.certify.hypothesis import default_envelope
    from ahv_analysis.certify.tube import tube

    # the first second of the paper's flight at +-20 % as one slice: the base envelope's
    # delta_e box (-2..25 deg) holds over it, and the canard's ratio bound (43) stays
    # over the 30 deg limit (about 39 deg, docs/certificate-tube.md, 2026-12-24), and
    # one second is too long for the growth bound; the whole closure breaks by delta_c,
    # with the FPA and pitch loops set aside the V and AoA loops close
    result = tube(default_envelope(), slices=[0.0], end=1.0)
    (first,) = result["slices"]
    assert not first["closed"]
    assert first["broken_by"]["quantity"] == "delta_c"
    assert first["closed_loops"] == ["V", "alpha"]
    ratio = first["surface_ratio"]["delta_c"]
    assert 30.0 < ratio["surface_bound_deg"] < ratio["quotient_bound_deg"]
    assert ratio["ratio"]["found"] <= ratio["ratio"]["certified"]


def test_closure_reports_the_ratio_and_its_recheck_recomputes_it():
    import copy

    from ahv_analysis.certify.certificate import Certificate
    from ahv_analysis.certify.recheck import recheck_certificate
    from ahv_analysis.certify.closure import close
    from ahv_analysis.certify.hypothesis import default_envelope

    cert = close(default_envelope(), max_iterations=1)
    ratio = cert.closure["surface_ratio"]["delta_c"]
    # the default box (docs/certificate-tube.md): sup |f/g| found 84.18 deg, certified
    # 87.85 deg at 20,000 boxes, against the chain's quotient 326.9 deg
    assert ratio["quotient_bound_deg"] == pytest.approx(326.9, abs=0.1)
    assert ratio["surface_bound_deg"] == pytest.approx(87.85, abs=0.05)
    assert math.degrees(ratio["ratio"]["found"]) == pytest.approx(84.18, abs=0.01)
    assert cert.closure["surface_bound"] == "quotient"
    # the broken closure's verdict is the quotient's (the default): delta_c at 5.71 rad
    assert cert.closure["broken_by"]["quantity"] == "delta_c"
    assert recheck_certificate(cert).ok
    data = copy.deepcopy(cert.to_dict())
    data["closure"]["surface_ratio"]["delta_c"]["ratio"]["found"] *= 1.001
    result = recheck_certificate(Certificate.from_dict(data))
    assert not result.ok
    assert result.first_difference.startswith("closure.surface_ratio")


def test_filter_acceleration_range_matches_the_integrated_filter():
    from scipy.integrate import solve_ivp

    from ahv_analysis.certify.oscillator import filter_acceleration_range
    from ahv_analysis.controllers.laws import command_filter_rates

    zeta, omega = 0.9, 0.02            # the paper scenario's filter
    sol = solve_ivp(lambda t, y: command_filter_rates(y[0], y[1], 90000.0, zeta, omega),
                    (0.0, 600.0), [80000.0, 0.0], rtol=1e-11, atol=1e-9, dense_output=True)
    for window in ((0.0, 0.05), (0.0, 1.0), (10.0, 60.0), (60.0, 250.0), (250.0, 600.0)):
        lo, hi = filter_acceleration_range(80000.0, 90000.0, zeta, omega, window)
        t = np.linspace(*window, 20001)
        y = sol.sol(t)
        # x'' from the integrated state by the filter's own law: the closed form holds
        # every sample and is reached by them (to the grid's miss of an interior peak)
        acc = np.array([command_filter_rates(a, b, 90000.0, zeta, omega)[1]
                        for a, b in zip(y[0], y[1])])
        assert lo - 1e-9 <= acc.min() <= lo + 1e-6 and hi - 1e-6 <= acc.max() <= hi + 1e-9


def test_a_short_first_slice_closes_the_canard_and_holds_the_flight():
    from ahv_analysis.certify.hypothesis import default_envelope
    from ahv_analysis.certify.ratio import envelope_boxes
    from ahv_analysis.certify.tube import tube
    from ahv_analysis.controllers.scenario import paper_scenario
    from ahv_analysis.extremes import RunView
    from ahv_analysis.simulation.run import fly
    from ahv_analysis.symbolic.expressions import derive_expressions

    # the nominal run (the paper's +-20 % draw, seed 2020) from the consistent start:
    # its e_gamma_nor(0) is the slice's stated initial error
    run = fly(paper_scenario(duration=0.05), engine="fast")
    view = RunView(run)

    def out(name):
        return view.at_steps(lambda t, get: get(name))

    e0 = abs(float(out("e_gamma_nor")[0]))
    base = default_envelope()
    base = base.replace(initial={**base.initial, "e_gamma_nor": e0 * (1 + 1e-9)})
    result = tube(base, slices=[0.0], end=0.05)
    (first,) = result["slices"]
    # measured 2026-12-24 (docs/certificate-tube.md): the growth bound over 0.05 s
    # closes the FPA loop; the pitch loop breaks by delta_e as everywhere
    assert {"V", "gamma", "alpha"} <= set(first["closed_loops"])
    assert first["canard_within_limit"]
    lo, hi = (math.radians(v) for v in first["delta_c_implied_deg"])
    assert -math.radians(30.0) <= lo and hi <= math.radians(30.0)
    # the flight itself (every solver step): delta_c and gamma_ref_dot in the slice's
    # implied / derived boxes
    dc = out("delta_c")
    assert np.all((lo <= dc) & (dc <= hi))
    t = view.t
    grd = np.gradient(out("gamma_ref"), t)
    g_lo, g_hi = (math.radians(v) for v in first["gamma_ref_dot_deg_s"])
    assert np.all((g_lo <= grd[1:-1]) & (grd[1:-1] <= g_hi))
    # the certified sup |f/g| (43) of the slice's last envelope against a dense sampling
    # of the ratio over that box (coefficients in theirs): none exceeds it
    cert = result["certificates"][0]
    from ahv_analysis.certify.hypothesis import Envelope

    env = Envelope.from_dict(cert.envelope)
    expr = derive_expressions(env.to_scenario())
    boxes, coefs, _ = envelope_boxes(expr, env)
    f, g = expr.f("gamma"), expr.g("gamma")
    names = sorted({s.name for s in (f.free_symbols | g.free_symbols)})
    ratio = sp.lambdify([sp.Symbol(n) for n in names], sp.Abs(f / g), "numpy")
    rng = np.random.default_rng(11)
    cols = []
    for n in names:
        a, b = (coefs[n][1], coefs[n][2]) if n in coefs else boxes[n]
        cols.append(a + (b - a) * rng.random(50000))
    certified = cert.closure["surface_ratio"]["delta_c"]["ratio"]["certified"]
    assert np.all(ratio(*cols) <= certified)
    # the decay (43) handed to the next slice against the slowest admissible error: the
    # comparison ODE e' = g_min (R - k tan(pi e / 2)) (|f| = R g, g = g_min) integrated
    # by scipy from e = 0.9 over 2 s ends at or below the bound _decayed gives
    from scipy.integrate import solve_ivp

    from ahv_analysis.certify.tube import _decayed

    k = float(expr.constants["k_gamma"])
    g_min = float(cert.brackets["gamma"]["g_min"]["certified"])
    sol = solve_ivp(lambda t, y: [g_min * (certified - k * math.tan(math.pi * y[0] / 2))],
                    (0.0, 2.0), [0.9], rtol=1e-10, atol=1e-12)
    end = _decayed(cert, 0.9, 0.999, 2.0)
    e_star = 2 * math.atan(certified / k) / math.pi
    assert e_star < sol.y[0, -1] <= end < 0.9


def _tube_pieces():
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "studies" / "tube_pieces.py"
    spec = importlib.util.spec_from_file_location("tube_pieces", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_coefficient_pieces_cover_the_box():
    # the certificate over the box is the union over its pieces only if the pieces'
    # rigorous coefficient balls (what the ratio's objective builds in arb from the
    # centre and the fraction) cover nom (1 +- 0.2) without a gap
    from flint import arb

    tp = _tube_pieces()
    coefs = {"CD_de2": (0.81993, 0.81993 * 0.8, 0.81993 * 1.2),
             "CM_de": (-1.2897, -1.2897 * 1.2, -1.2897 * 0.8)}
    fractions = {"CD_de2": 0.2, "CM_de": 0.2}
    for key in coefs:
        nom = arb(coefs[key][0])
        # the box's ends as the unpartitioned objective builds them (arb(0.2) is the
        # float 0.2); a union's radius is rounded up, so compare with the ends
        ends = sorted((nom * (1 - arb(0.2)), nom * (1 + arb(0.2))), key=lambda x: float(x.mid()))
        balls = []
        for piece in tp.pieces([key], 8):
            c, f = tp.piece_coefficients(coefs, fractions, piece)
            centre, frac = arb(c[key][0]), arb(f[key])
            balls.append((centre * (1 - frac)).union(centre * (1 + frac)))
            # the piece's float box is its own part of the whole box
            a, b = piece[key]
            lo, hi = sorted((coefs[key][0] * (1 + a), coefs[key][0] * (1 + b)))
            assert c[key][1] == pytest.approx(lo, rel=1e-11)
            assert c[key][2] == pytest.approx(hi, rel=1e-11)
        balls.sort(key=lambda x: float(x.mid()))
        assert balls[0].lower() <= ends[0].lower() and balls[-1].upper() >= ends[1].upper()
        for left, right in zip(balls, balls[1:]):
            assert left.upper() >= right.lower()  # neighbours overlap: no gap


def test_a_draw_of_the_box_flies_the_elevator_past_its_limit():
    # studies/tube_pieces.py, 2026-12-24 (docs/certificate-tube.md, "Partitioning the
    # coefficient box"): seed 8's +-20 % draw with C_D,de2 mapped into +10..+20 % and
    # C_M,de into -20..-10 % flies delta_e to 49.7 deg at 250 s (past 30 deg at 168 s)
    # and chokes to V_adj = -3,422 ft/s; the 21 flights behind STATED_WINDOWS reach
    # 32.2 deg at most on 240-250 s
    from ahv_analysis.certify.tube import STATED_WINDOWS
    from ahv_analysis.controllers.scenario import paper_scenario, parameter_sets
    from ahv_analysis.simulation.run import fly

    tp = _tube_pieces()
    nominal = parameter_sets(paper_scenario())[0]
    piece = {"CD_de2": (0.1, 0.2), "CM_de": (-0.2, -0.1)}
    pset = tp.draw(nominal, 8, piece)
    assert all(abs(d) <= 0.2 for d in pset.perturbation.values())
    assert 0.1 <= pset.perturbation["CD_de2"] <= 0.2
    assert -0.2 <= pset.perturbation["CM_de"] <= -0.1
    resp = fly(paper_scenario(seed=8), engine="fast", plant_set=pset).response
    labels = list(resp.output_labels)
    y, t = np.asarray(resp.outputs), np.asarray(resp.t)
    de = np.degrees(y[labels.index("delta_e")])
    assert de.max() == pytest.approx(49.7, abs=0.5)
    assert t[np.argmax(de > 30.0)] == pytest.approx(168.0, abs=1.0)
    assert y[labels.index("V_adj")].min() == pytest.approx(-3422.0, rel=0.01)
    last = [r for r in STATED_WINDOWS if r[0] == 240.0][0]
    assert de[t >= 240.0].max() > last[2][1]
