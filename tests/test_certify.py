"""Certified bounds: soundness, refinement, the lambda chain, the certificate, the envelope."""

import json
import math

import numpy as np
import pandas as pd
import pytest
import sympy as sp
from hypothesis import given, settings
from hypothesis import strategies as st
from flint import arb

from ahv_analysis.certify import chain
from ahv_analysis.certify.bounds import Objective, bracket
from ahv_analysis.certify.worst_case import coefficient_worst_case_lp
from ahv_analysis.certify.certificate import Certificate
from ahv_analysis.certify.compute import _boxes, certify
from ahv_analysis.certify.flight_check import check_run, compare_with_run
from ahv_analysis.certify.hypothesis import (Envelope, EnvelopeError, default_envelope,
                                             load_envelope)
from ahv_analysis.certify.recheck import recheck_certificate
from ahv_analysis.certify.interval import compile_arb, interval, ipow, lower_float, upper_float
from ahv_analysis.cli import main
from ahv_analysis.ops import NUMERIC, SYMBOLIC
from ahv_analysis.symbolic.expressions import derive_expressions


@pytest.fixture(scope="module")
def certificate():
    return certify(default_envelope(), tolerance=0.01)


# --- interval arithmetic ------------------------------------------------------------
@pytest.mark.parametrize("n", [2, 3, 4, 5])
@pytest.mark.parametrize("lo, hi", [(-1.0, 2.0), (0.0, 1.0), (0.5, 3.0), (-3.0, -0.25)])
def test_ipow_encloses_and_is_finite(lo, hi, n):
    """x**n over [lo, hi]: the ball contains every sampled power (expected: numpy powers)."""
    ball = ipow(interval(lo, hi), n)
    assert ball.is_finite()
    xs = np.linspace(lo, hi, 1001) ** n
    assert lower_float(ball) <= xs.min() and xs.max() <= upper_float(ball)
    # tight: the extremes of x**n on the interval are its endpoint or zero values; arb
    # stores radii with 30 bits, so a union of balls is wider by up to ~1e-8 relative
    exact = max(abs(lo) ** n, abs(hi) ** n)
    assert upper_float(ball) <= exact * (1 + 1e-7)


def test_compiled_balls_enclose_model_expressions():
    """f_gamma in ball arithmetic over random sub-boxes contains its sampled values."""
    expr = derive_expressions()
    f = expr.f("gamma")
    env = default_envelope()
    boxes, coefs, _ = _boxes(expr, env)
    names = sorted(s.name for s in f.free_symbols)
    syms = sorted(f.free_symbols, key=lambda s: s.name)
    fn_ball = compile_arb([f], syms)
    fn = sp.lambdify(syms, f, modules="numpy")
    rng = np.random.default_rng(11)
    full = {**boxes, **{k: (v[1], v[2]) for k, v in coefs.items()}}
    for _ in range(20):
        sub = {}
        for n in names:
            lo, hi = full[n]
            a, b = np.sort(rng.uniform(lo, hi, 2))
            sub[n] = (a, b)
        (ball,) = fn_ball(*(interval(*sub[n]) for n in names))
        samples = fn(*(rng.uniform(sub[n][0], sub[n][1], 2000) for n in names))
        assert lower_float(ball) <= samples.min() and samples.max() <= upper_float(ball)


# --- branch and bound on functions with known extrema ---------------------------------
def _objective(expr_text, sense, box, coefficients=None, fractions=None):
    e = sp.sympify(expr_text)
    return Objective(e, sense, box, coefficients or {}, fractions or {})


def test_known_maximum_bracketed():
    """max |x (1 - x) + y/10| on [0,1] x [-1, 1] is 0.35 at x = 1/2, y = 1 (analytic)."""
    obj = _objective("x*(1 - x) + y/10", "max_abs", {"x": (0.0, 1.0), "y": (-1.0, 1.0)})
    b = bracket(obj, tolerance=1e-4)
    assert b.found <= 0.35 + 1e-12 <= b.certified + 1e-12
    assert b.gap <= 1e-4
    assert b.converged


def test_known_minimum_bracketed_with_coefficient():
    """min |c (1 + x^2)| over x in [-1, 2], c in 2 [0.8, 1.2] is 1.6 (analytic)."""
    obj = _objective("c*(1 + x**2)", "min_abs", {"x": (-1.0, 2.0)},
                     {"c": (2.0, 1.6, 2.4)}, {"c": 0.2})
    b = bracket(obj, tolerance=1e-4)
    assert b.certified <= 1.6 + 1e-12 <= b.found + 1e-12
    assert b.gap <= 1e-4


def test_certified_never_below_dense_sampling():
    """A bumpy function: the certified max is above every one of 200,000 seeded samples."""
    text = "sin(3*x)*cos(2*y) + x*y**2 - (x - 0.3)**2*c"
    box = {"x": (-2.0, 1.5), "y": (-1.0, 1.2)}
    obj = _objective(text, "max_abs", box, {"c": (1.0, 0.8, 1.2)}, {"c": 0.2})
    b = bracket(obj, tolerance=1e-3)
    rng = np.random.default_rng(5)
    x, y = rng.uniform(-2, 1.5, 200000), rng.uniform(-1, 1.2, 200000)
    c = rng.choice([0.8, 1.2], 200000)
    values = np.abs(np.sin(3 * x) * np.cos(2 * y) + x * y ** 2 - (x - 0.3) ** 2 * c)
    assert values.max() <= b.certified
    assert b.found <= b.certified


def test_refinement_tightens():
    """The certified bound never rises as boxes are refined, and a finer tolerance is tighter."""
    text = "exp(x)*sin(4*y) + x**3*y"
    box = {"x": (-1.0, 1.0), "y": (-1.0, 1.0)}
    coarse = bracket(_objective(text, "max_abs", box), tolerance=0.2)
    fine = bracket(_objective(text, "max_abs", box), tolerance=1e-4)
    certified = [h[2] for h in fine.history]
    assert all(b <= a for a, b in zip(certified, certified[1:]))
    assert fine.certified <= coarse.certified
    assert fine.gap < coarse.gap
    assert fine.boxes > coarse.boxes


def test_model_bracket_tightens_with_refinement():
    """|f_gamma|max over the default envelope: a finer tolerance gives a tighter bracket."""
    expr = derive_expressions()
    boxes, coefs, fractions = _boxes(expr, default_envelope())
    results = [bracket(Objective(expr.f("gamma"), "max_abs", boxes, coefs, fractions),
                       tolerance=tol) for tol in (0.1, 0.01, 0.001)]
    for coarse, fine in zip(results, results[1:]):
        assert fine.certified <= coarse.certified
        assert fine.found >= coarse.found
        assert fine.gap < coarse.gap
    assert results[-1].gap <= 0.001


@settings(max_examples=40, deadline=None)
@given(st.lists(st.tuples(st.floats(0, 1), st.floats(0, 1)), min_size=5, max_size=5))
def test_ball_enclosure_of_f_alpha_on_any_sub_box(fractions):
    """f_alpha in ball arithmetic contains its values on any sub-box (seeded samples)."""
    expr = derive_expressions()
    f = expr.f("alpha")
    syms = sorted(f.free_symbols, key=lambda s: s.name)
    boxes, _, _ = _boxes(expr, default_envelope())
    sub = []
    for s, (a, b) in zip(syms, fractions):
        lo, hi = boxes[s.name]
        x, y = sorted((lo + a * (hi - lo), lo + b * (hi - lo)))
        sub.append((x, y))
    (ball,) = compile_arb([f], syms)(*(interval(*b) for b in sub))
    fn = sp.lambdify(syms, f, modules="numpy")
    rng = np.random.default_rng(0)
    values = fn(*(rng.uniform(lo, hi, 500) for lo, hi in sub))
    assert lower_float(ball) <= np.min(values) and np.max(values) <= upper_float(ball)


def test_box_budget_keeps_the_bound_sound():
    """Stopped by max_boxes: not converged, yet certified is still above dense sampling."""
    text = "sin(5*x)*cos(7*y) + x*y"
    obj = _objective(text, "max_abs", {"x": (-2.0, 2.0), "y": (-2.0, 2.0)})
    b = bracket(obj, tolerance=1e-9, max_boxes=50)
    assert not b.converged
    rng = np.random.default_rng(9)
    x, y = rng.uniform(-2, 2, 100000), rng.uniform(-2, 2, 100000)
    assert np.abs(np.sin(5 * x) * np.cos(7 * y) + x * y).max() <= b.certified


@pytest.mark.parametrize("loop, sense", [("gamma", "max_abs"), ("gamma", "min_abs"),
                                         ("Q", "max_abs"), ("Q", "min_abs")])
def test_coefficient_vertex_matches_the_lp(loop, sense):
    """The closed-form vertex of the coefficient worst case against the cvxpy LP.

    Two formulations of one problem, ``max`` (or ``min``) of ``|a^T c + b|`` over the
    coefficient box at fixed states: the vertex of :func:`coefficient_vertex` and
    Clarabel's optimum (an interior-point solver: accurate to about 1e-8 relative);
    the vertex also equals the objective's own closed form ``|a^T c_mid + b| +- |a|^T r``
    to float rounding, and lies in the box.
    """
    from ahv_analysis.certify.worst_case import coefficient_vertex

    expr = derive_expressions()
    boxes, coefs, fractions = _boxes(expr, default_envelope())
    e = expr.f(loop) if sense == "max_abs" else expr.g(loop)
    # f_Q carries v_Q_dot (49); any stated box will do for this comparison
    obj = Objective(e, sense, dict(boxes, v_Q_dot=(-1.0, 1.0)), coefs, fractions)
    rng = np.random.default_rng(5)
    for _ in range(3):
        point = obj.lo + (obj.hi - obj.lo) * rng.random(obj.dim)
        value, coef, status = coefficient_vertex(obj, point)
        lp_value, lp_coef, lp_status = coefficient_worst_case_lp(obj, point)
        assert status == lp_status == "optimal"
        np.testing.assert_allclose(value, lp_value, rtol=1e-6, atol=1e-12)
        np.testing.assert_allclose(value, obj.values(point[None, :])[0], rtol=1e-12,
                                   atol=1e-15)
        c = np.array([coef[n] for n in obj.coef_names])
        assert np.all((obj.c_lo <= c) & (c <= obj.c_hi))


# --- model brackets and the chain --------------------------------------------------------
def test_model_brackets_sound_and_tight(certificate):
    """Every bracket: dense seeded sampling (coefficient worst case) stays inside it, gap < 5 %."""
    expr = derive_expressions()
    env = default_envelope()
    boxes, coefs, fractions = _boxes(expr, env)
    vq = certificate.chain["v_Q_dot_max"]["certified"]
    rng = np.random.default_rng(3)
    for loop, quantities in certificate.brackets.items():
        for quantity, b in quantities.items():
            e = expr.g(loop) if quantity.startswith("g") else expr.f(loop)
            box = dict(boxes, v_Q_dot=(-vq, vq))
            obj = Objective(e, "min_abs" if quantity == "g_min" else "max_abs", box, coefs,
                            fractions)
            pts = obj.lo + (obj.hi - obj.lo) * rng.random((20000, obj.dim))
            values = obj.values(pts)
            if quantity == "g_min":
                assert values.min() >= b["certified"]
            else:
                assert values.max() <= b["certified"]
            assert b["gap"] < 0.05, (loop, quantity, b["gap"])


def test_lambda_formulas_hand_worked():
    """(44): max{0, 2 / (0.5 * 4)} = 1; (45): 2 atan(1) / pi = 1/2; (49), (54), (33) by hand."""
    assert chain.lambda_loop(0.0, 2.0, 4.0, 0.5) == 1.0
    assert chain.lambda_loop(3.0, 2.0, 4.0, 0.5) == 3.0     # the initial error dominates
    assert chain.normalized_bound(1.0) == pytest.approx(0.5, rel=1e-15)
    # k pi/2 (1 + lam^2)(f + g k lam) = 4 pi/2 * 2 * (2 + 3*4*1) = 56 pi
    assert chain.v_Q_rate_bound(1.0, 2.0, 3.0, 4.0) == pytest.approx(56 * math.pi, rel=1e-15)
    a, b = chain.velocity_constants(5.0, 200.0, 1.0, 0.5, 50.0, 0.1, 2.0, 4.0)
    assert a == pytest.approx(0.01, rel=1e-15)              # min{10, 200, 0.01}
    assert b == pytest.approx(404.1, rel=1e-15)             # 0.1 + 200*4/2 + 0.5*16/2
    assert chain.lambda_velocity(1.0, a, b) == pytest.approx(math.sqrt(80820.0), rel=1e-12)
    ball = chain.lambda_velocity(1.0, a, b, chain.BALL)
    assert ball.contains(arb(math.sqrt(80820.0))) or \
        lower_float(ball) <= math.sqrt(80820.0) <= upper_float(ball)
    k, f, g = sp.symbols("k f g", positive=True)
    assert chain.lambda_loop(0, f, g, k, SYMBOLIC) == sp.Max(0, f / (k * g))
    assert chain.normalized_bound(1.0, NUMERIC) < 1.0


def test_chain_uses_certified_brackets(certificate):
    """lambda_gamma of the certificate is f_max / (k_gamma g_min) of its brackets (eq. (44))."""
    b = certificate.brackets["gamma"]
    expected = b["f_max"]["certified"] / (0.5 * b["g_min"]["certified"])
    np.testing.assert_allclose(certificate.chain["lambda"]["gamma"]["certified"], expected,
                               rtol=1e-12)
    lam = certificate.chain["lambda"]
    for loop in ("gamma", "alpha", "Q", "V"):
        assert lam[loop]["found"] <= lam[loop]["certified"]
        bound = certificate.chain["bound_e_nor"][loop]["certified"]
        assert 0.0 < bound < 1.0


def test_saved_certificate_rechecks(certificate, tmp_path):
    path = tmp_path / "cert.json"
    certificate.to_json(path)
    loaded = Certificate.load(path)
    assert json.loads(path.read_text())["chain"]["lambda"]["Q"]["certified"] == \
        certificate.chain["lambda"]["Q"]["certified"]
    result = recheck_certificate(path)
    assert result.ok, result.checks
    assert loaded.solver["lp"] == "CLARABEL"
    assert loaded.solver["versions"]["python-flint"] is not None
    # a tampered certificate: claim a tighter |f_gamma|max than the tree supports
    data = loaded.to_dict()
    data["brackets"]["gamma"]["f_max"]["certified"] *= 0.9
    bad = recheck_certificate(Certificate.from_dict(data))
    assert not bad.ok
    assert not bad.checks["f_max gamma"]["ok"]
    # the tree gives the saved chain's value back, so the bracket is the field that differs
    assert bad.first_difference == "brackets.gamma.f_max.certified"


def test_certify_refuses_bad_options():
    with pytest.raises(ValueError, match=r"tolerance = 0 must be a number in \(0, 1\)"):
        certify(default_envelope(), tolerance=0)
    with pytest.raises(ValueError, match="max_boxes = 0 must be a positive integer"):
        certify(default_envelope(), max_boxes=0)


# --- envelopes -------------------------------------------------------------------------
def test_default_envelope_round_trip(tmp_path):
    env = default_envelope()
    assert env.boxes["alpha"] == pytest.approx((math.radians(1.1), math.radians(3.9)))
    assert env.time == (0.0, math.inf)
    path = tmp_path / "env.json"
    path.write_text(json.dumps(env.to_dict()))
    again = load_envelope(path)
    assert again.boxes == env.boxes and again.time == env.time


@pytest.mark.parametrize("box, message", [
    ([2.0, 1.0], r"box V = \[2.0, 1.0\] is empty: the lower bound is above the upper"),
    ([float("nan"), 1.0], r"lower bound nan must be finite"),
    ([1.0, float("inf")], r"upper bound inf must be finite"),
    ([1.0], r"must be a pair \[lower, upper\]"),
    ([], r"box V = \[\] is empty: give it as \[lower, upper\]"),
])
def test_refused_boxes(box, message):
    data = default_envelope().to_dict()
    data["boxes"]["V"] = box
    with pytest.raises(EnvelopeError, match=message):
        Envelope.from_dict(data)


def test_refused_envelopes():
    data = default_envelope().to_dict()
    with pytest.raises(EnvelopeError, match="leaves \\[-1, 1\\]"):
        Envelope.from_dict({**data, "boxes": {**data["boxes"], "e_Q_nor": [-1.5, 1.0]}})
    with pytest.raises(EnvelopeError, match="uncertainty lift = 1.0 must be a finite fraction"):
        Envelope.from_dict({**data, "uncertainty": {"lift": 1.0}})
    with pytest.raises(EnvelopeError, match="time_s = \\[5.0, 1.0\\]"):
        Envelope.from_dict({**data, "time_s": [5.0, 1.0]})
    with pytest.raises(EnvelopeError, match="unknown box 'speed'"):
        Envelope.from_dict({**data, "boxes": {**data["boxes"], "speed": [1, 2]}})
    boxes = dict(data["boxes"])
    del boxes["h"]
    with pytest.raises(EnvelopeError, match="no box for h"):
        Envelope.from_dict({**data, "boxes": boxes})
    with pytest.raises(EnvelopeError, match="does not exist"):
        load_envelope("/nonexistent/envelope.toml")


def test_check_run_reports_broken_assumptions(tmp_path):
    """A synthetic run with alpha above its box and a large e_gamma_nor breaks exactly those."""
    t = np.linspace(0.0, 10.0, 101)
    env = default_envelope()
    frame = {"time": t}
    for name, (lo, hi) in env.boxes.items():
        if name not in ("eta1_ddot", "eta2_ddot", "gamma_ref_dot"):   # derived by the check
            frame[name] = np.full_like(t, 0.5 * (lo + hi))
    frame["alpha"] = np.linspace(0.03, 0.08, 101)          # box is 0.0192..0.0681 rad
    frame["e_gamma_nor"] = np.linspace(0.0, 0.5, 101)
    frame["gamma_ref"] = np.zeros_like(t)
    frame["v_Q"] = np.zeros_like(t)
    for key in ("e_V_nor", "e_alpha_nor", "e_Q_nor"):
        frame[key] = np.zeros_like(t)
    pd.DataFrame(frame).to_csv(tmp_path / "timeseries.csv", index=False)
    result = check_run(env, tmp_path)
    assert result.broken == ["alpha"]
    # the first sample above 0.0681 rad: 0.03 + 0.0005 k > 0.0681 at k = 77, t = 7.7 s
    assert result.first_exit["box"] == "alpha"
    assert result.first_exit["time_s"] == pytest.approx(7.7, abs=1e-9)
    assert result.first_exit["value"] == pytest.approx(0.08, abs=1e-12)
    assert result.first_exit["limit"] == env.boxes["alpha"][1]
    assert not result.respected
    assert result.observed_e_nor["gamma"] == pytest.approx(0.5, rel=1e-12)
    assert result.items["eta1_ddot"]["observed"] is None     # no summary.json: no plant set
    assert result.items["gamma_ref_dot"]["observed"] == [0.0, 0.0]   # from gamma_ref


def test_check_run_needs_a_timeseries(tmp_path):
    with pytest.raises(FileNotFoundError, match="has no timeseries.csv"):
        check_run(default_envelope(), tmp_path)


# --- command line --------------------------------------------------------------------------
def test_cli_json_keys(capsys):
    assert main(["certify", "--json", "--no-progress"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out) == {"lambda_gamma", "lambda_alpha", "lambda_Q", "lambda_V", "f_max",
                        "g_min", "bound_e_nor", "assumptions", "wall_time_s"}   # issue 4
    for loop in ("gamma", "alpha", "Q"):
        assert set(out["f_max"][loop]) == {"found", "certified"}
        assert set(out["g_min"][loop]) == {"found", "certified"}
    assert set(out["bound_e_nor"]) == {"gamma", "alpha", "Q", "V"}


def test_cli_refuses_bad_envelope(tmp_path, capsys):
    path = tmp_path / "env.toml"
    path.write_text('[envelope]\nname = "x"\n[envelope.boxes]\nV = [9000.0, 100.0]\n')
    assert main(["certify", "--envelope", str(path), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "box V = [9000.0, 100.0] is empty" in err


def test_cli_refuses_a_folder_without_a_run(tmp_path, capsys):
    assert main(["certify", "--from-run", str(tmp_path), "--no-progress"]) == 2
    assert "no timeseries.csv (a `reproduce` folder) or study.json" in capsys.readouterr().err


@pytest.mark.slow
def test_against_a_simulation(certificate, tmp_path):
    """30 s runs of the paper's scenario: the bounds dominate; the hypothesis is left.

    Checked on each run's trajectory (located between the solver steps).  Expected
    (measured on the fast path, 2026-12-24, the same on the reference path): from the
    zero-error start the law commands Phi_com(0) = 0 below the FER's lower limit 0.01
    (saturated at t = 0) and the climb chokes from about 8.8 s; the surfaces' jump at
    t = 0 drives eta1_ddot to -42.6 against [-10, 80], eta2_ddot to 22.1 against
    [-40, 10] and delta_e to 26.5 deg against 25 deg within 5 ms.  From the
    consistent start: e_gamma_nor(0) = 0.1208 against the stated 0, eta1_ddot -22.1 at
    5.8 ms, eta1_dot -0.240 against +-0.2, choked from 8.83 s.

    The runs fly on the fast path, where those values were measured (the compiled
    structure the suite already uses; a tenth of the reference path's time).
    """
    from ahv_analysis.simulation.run import fly
    from ahv_analysis.controllers.scenario import paper_scenario

    run = fly(paper_scenario(duration=30.0, n_points=301, start="zero-error"),
              engine="fast")
    cmp = compare_with_run(certificate, run)
    assert all(cmp["dominates_observed"].values())
    assert all(r >= 1.0 for r in cmp["ratio"].values())
    assert not cmp["assumptions_respected"]
    # the saturated FER is reported, not a condition (the governor (14) keeps (33))
    assert set(cmp["broken"]) == {"eta1_ddot", "eta2_ddot", "delta_e"}
    assert cmp["choked"] == {"saturated": True, "first_s": 0.0}
    assert cmp["first_exit"]["box"] == "eta1_ddot"
    assert cmp["items"]["eta1_ddot"]["first_exit_s"] < 0.01
    assert cmp["items"]["eta1_ddot"]["observed"][0] == pytest.approx(-42.6, abs=0.5)
    run = fly(paper_scenario(duration=30.0, n_points=301), engine="fast")
    cmp = compare_with_run(certificate, run)
    assert not cmp["assumptions_respected"]
    assert set(cmp["broken"]) == {"eta1_dot", "eta1_ddot",
                                  "initial_e_gamma_nor", "initial_e_alpha_nor",
                                  "initial_e_Q_nor"}
    assert cmp["items"]["initial_e_gamma_nor"]["observed"][0] == pytest.approx(0.1208,
                                                                               abs=1e-4)
    assert cmp["first_exit"] == {"time_s": 0.0, "box": "initial_e_gamma_nor",
                                 "value": cmp["items"]["initial_e_gamma_nor"]["observed"][0],
                                 "limit": 0.0}
    assert cmp["items"]["fer_not_saturated"]["first_exit_s"] == pytest.approx(8.83, abs=0.05)
    assert cmp["choked"]["first_s"] == cmp["items"]["fer_not_saturated"]["first_exit_s"]


def _fake_study(tmp_path):
    import pyarrow as pa

    from ahv_analysis.simulation.montecarlo import result_columns, write_chunk

    (tmp_path / "study.json").write_text(json.dumps({"scenario": {"params": "an2020-substitute"}}))
    (tmp_path / "chunks").mkdir()
    columns = {
        "run": [0, 1], "status": ["completed", "completed"],
        "max_ratio_eV_betaV": [0.1, 0.2], "max_ratio_egamma_betagamma": [0.05, 0.3],
        "max_ratio_ealpha_betaalpha": [1e-4, 2e-4], "max_ratio_eQ_betaQ": [0.01, 0.02],
        "d_CL_alpha": [0.1, -0.25], "tv_amp_CL_alpha": [0.0, 0.0],
        "d_CD_0": [0.05, 0.0], "tv_amp_CD_0": [0.1, 0.0],
    }
    # A chunk as a study writes it (every column, its schema version and checksum):
    # the other coefficients undrawn (0), the other columns null.
    schema = result_columns("an2020-substitute")
    undrawn = {n: 0.0 for n in schema.names if n.startswith(("d_", "tv_"))}
    rows = [dict(undrawn, **{k: v[i] for k, v in columns.items()}) for i in range(2)]
    write_chunk(tmp_path / "chunks", pa.Table.from_pylist(rows, schema=schema))
    return tmp_path


def test_compare_with_a_monte_carlo_study(certificate, tmp_path):
    """A study folder: maxima over its runs; a draw outside +-20 % is reported broken."""
    cmp = compare_with_run(certificate, _fake_study(tmp_path))
    assert cmp["runs"] == 2
    assert cmp["observed_e_nor"]["gamma"] == 0.3                  # max over the runs
    assert all(cmp["dominates_observed"].values())
    assert cmp["broken"] == ["coefficient_CL_alpha"]              # -25 % outside +-20 %
    assert cmp["items"]["coefficient_CD_0"]["observed"] == pytest.approx([-0.05, 0.15])
    assert "V" in cmp["unchecked"]


def test_cli_from_run_adds_observed_keys(tmp_path, capsys):
    """--from-run adds exactly observed_e_nor and dominates_observed (issue 4, item 6)."""
    assert main(["certify", "--from-run", str(_fake_study(tmp_path)), "--json",
                 "--no-progress"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out) == {"lambda_gamma", "lambda_alpha", "lambda_Q", "lambda_V", "f_max",
                        "g_min", "bound_e_nor", "observed_e_nor", "dominates_observed",
                        "assumptions", "wall_time_s"}
    assert out["observed_e_nor"]["gamma"] == 0.3
    assert out["assumptions"]["run"]["broken"] == ["coefficient_CL_alpha"]
