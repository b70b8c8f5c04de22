"""The closure of the certificate: implied boxes, oscillator gains, the fixed point, re-check.

Sources of the expected values: the oscillator's L1 gain against the response to
its worst (bang-bang) input integrated by scipy and against numerical quadrature of
|h|; the command filter against the filter law integrated by scipy; the implied
surface boxes against the identity ``k tan(pi b / 2) = k lambda`` (``b = 2 arctan
(lambda) / pi``) and against sampling; a two-state small-gain system whose fixed
point is known in closed form.
"""

import json
import math

import numpy as np
import pytest
import sympy as sp
from scipy.integrate import quad, solve_ivp

from ahv_analysis.certify import Certificate, certify, recheck_certificate
from ahv_analysis.certify.closure import (close, fixed_point, implied_boxes,
                                          initial_elastic_state)
from ahv_analysis.certify.oscillator import (damped_cosine_l1, filter_ranges,
                                             free_response_bound, oscillator_gains)
from ahv_analysis.certify.hypothesis import default_envelope
from ahv_analysis.cli import main
from ahv_analysis.controllers.laws import command_filter_rates
from ahv_analysis.symbolic.expressions import derive_expressions

MODES = [(0.02, 22.0), (0.3, 2.0), (0.7, 5.0)]


def _oscillator(zeta, omega, w):
    def rhs(t, y):
        return [y[1], w - 2 * zeta * omega * y[1] - omega ** 2 * y[0]]
    return rhs


def _worst_response(zeta, omega, derivative):
    """``x(T)`` (or ``x'(T)``) from rest under ``w(t) = sign(h^(k)(T - t))``, piecewise exact."""
    sigma, wd = zeta * omega, omega * math.sqrt(1 - zeta ** 2)
    T = 16.0 / sigma          # the tail beyond T is exp(-16) = 1e-7 of the gain
    if derivative == 0:
        def kernel(s):
            return math.exp(-sigma * s) * math.sin(wd * s)
        zeros = [k * math.pi / wd for k in range(int(T * wd / math.pi) + 2)]
    else:
        def kernel(s):
            return math.exp(-sigma * s) * (math.cos(wd * s) - sigma / wd * math.sin(wd * s))
        # h' = R exp(-sigma s) cos(wd s - theta), theta = atan2(-sigma / wd, 1) < 0
        first = (math.pi / 2 + math.atan2(-sigma / wd, 1.0)) / wd
        zeros = [0.0] + [first + k * math.pi / wd for k in range(int(T * wd / math.pi) + 2)]
    # switching times in t = T - s, in increasing t
    cuts = sorted({0.0, T} | {T - z for z in zeros if 0.0 < z < T})
    y = [0.0, 0.0]
    for a, b in zip(cuts[:-1], cuts[1:]):
        w = math.copysign(1.0, kernel(T - 0.5 * (a + b)))
        sol = solve_ivp(_oscillator(zeta, omega, w), (a, b), y, rtol=1e-11, atol=1e-14,
                        method="DOP853")
        y = list(sol.y[:, -1])
    return y[derivative]


@pytest.mark.parametrize("zeta, omega", MODES)
def test_oscillator_gain_equals_worst_input_response(zeta, omega):
    gains = oscillator_gains(zeta, omega)
    for k, key in ((0, "position"), (1, "rate")):
        worst = _worst_response(zeta, omega, k)
        assert worst <= float(gains[key].upper()) * (1 + 1e-9)
        assert worst == pytest.approx(float(gains[key].mid()), rel=1e-6)
    # the closed form of the position gain: coth(zeta pi / (2 sqrt(1 - zeta^2))) / omega^2
    coth = 1.0 / math.tanh(zeta * math.pi / (2 * math.sqrt(1 - zeta ** 2))) / omega ** 2
    assert float(gains["position"].mid()) == pytest.approx(coth, rel=1e-13)


@pytest.mark.parametrize("zeta, omega", MODES)
def test_acceleration_gain_against_quadrature(zeta, omega):
    """``1 + int |h''|`` with ``h'' = exp(-s t)((s^2 - wd^2)/wd sin + (-2 s) cos)``."""
    sigma, wd = zeta * omega, omega * math.sqrt(1 - zeta ** 2)

    def h2(t):
        return math.exp(-sigma * t) * (-2 * sigma * math.cos(wd * t)
                                       + (sigma ** 2 - wd ** 2) / wd * math.sin(wd * t))
    T = 40.0 / sigma
    edges = np.linspace(0.0, T, int(T * wd / math.pi) * 4 + 2)
    total = sum(quad(lambda t: abs(h2(t)), a, b, limit=200)[0]
                for a, b in zip(edges[:-1], edges[1:]))
    gain = oscillator_gains(zeta, omega)["acceleration"]
    assert float(gain.mid()) == pytest.approx(1.0 + total, rel=1e-7)


def test_damped_cosine_l1_of_a_pure_decay_and_a_phase():
    """``a = 1, b = 0`` with ``wd -> `` small: against quadrature at an odd phase."""
    sigma, wd, a, b = 0.4, 3.0, -0.7, 1.9
    exact = quad(lambda t: abs(math.exp(-sigma * t) * (a * math.cos(wd * t)
                                                      + b * math.sin(wd * t))),
                 0, 80, limit=2000)[0]
    assert float(damped_cosine_l1(sigma, wd, a, b).mid()) == pytest.approx(exact, rel=1e-8)


@pytest.mark.parametrize("zeta, omega", MODES)
def test_free_response_bound_holds_and_is_reached(zeta, omega):
    x0, v0 = 0.3, -1.1
    sol = solve_ivp(_oscillator(zeta, omega, 0.0), (0, 20 / (zeta * omega)), [x0, v0],
                    rtol=1e-11, atol=1e-13, dense_output=True, method="DOP853")
    t = np.linspace(0, sol.t[-1], 200001)
    x, v = sol.sol(t)
    acc = -2 * zeta * omega * v - omega ** 2 * x
    bounds = free_response_bound(zeta, omega, x0, v0)
    for observed, bound in zip((x, v, acc), bounds):
        peak = float(np.max(np.abs(observed)))
        assert peak <= float(bound.upper())
        if zeta < 0.05:
            # lightly damped: the envelope sqrt(A^2 + B^2) is nearly reached in the first
            # period (a heavier damping decays before the phase lines up)
            assert peak >= 0.9 * float(bound.mid())


def test_filter_ranges_against_the_filter_law():
    x0, r, zeta, omega = 80000.0, 90000.0, 0.9, 0.02

    def rhs(t, y):
        return list(command_filter_rates(y[0], y[1], r, zeta, omega))
    sol = solve_ivp(rhs, (0, 3000), [x0, 0.0], rtol=1e-12, atol=1e-9, dense_output=True,
                    method="DOP853")
    t = np.linspace(0, 3000, 300001)
    x, v = sol.sol(t)
    (lo, hi), (rlo, rhi) = filter_ranges(x0, r, zeta, omega)
    # the integrator's error (~1e-10 relative) on top of the exact extremes
    assert lo <= x.min() and x.max() <= hi
    assert rlo * (1 + 1e-9) <= v.min() and v.max() <= rhi * (1 + 1e-9)
    assert x.max() == pytest.approx(hi, abs=1e-4)
    assert v.max() == pytest.approx(rhi, rel=1e-7)
    assert v.min() == pytest.approx(rlo, rel=1e-4)


@pytest.fixture(scope="module")
def default_implied():
    env = default_envelope()
    cert = certify(env)
    expr = derive_expressions(env.to_scenario())
    boxes, extra = implied_boxes(env, cert, expr, initial_elastic_state(env))
    return env, cert, expr, boxes, extra


def test_implied_surfaces_are_k_lambda(default_implied):
    env, cert, expr, boxes, _ = default_implied
    k = expr.constants
    for name, loop in (("delta_c", "gamma"), ("delta_e", "Q")):
        lam = cert.chain["lambda"][loop]["certified"]
        lo, hi = boxes[name]["box"]
        # the ball [0 +- b] keeps its radius to 30 bits (arb's radius), and tan amplifies
        # that by about (pi/2) lambda (586 for lambda_Q = 373): 1e-5 relative covers it
        assert k[f"k_{loop}"] * lam <= hi <= k[f"k_{loop}"] * lam * (1 + 1e-5)
        assert lo == -hi


def test_implied_boxes_contain_sampled_values(default_implied):
    """Sample the normalized errors within their bounds and the decays in (0, 1]."""
    env, cert, expr, boxes, _ = default_implied
    rng = np.random.default_rng(3)
    b = {x: cert.chain["bound_e_nor"][x]["certified"] for x in ("gamma", "alpha", "Q")}
    for name in ("delta_c", "delta_e", "alpha", "Q"):
        e = expr.implied[name]
        syms = sorted(e.free_symbols, key=lambda s: s.name)
        fn = sp.lambdify(syms, e, "numpy")
        cols = []
        for s in syms:
            if s.name.startswith("e_"):
                bb = b[s.name[2:-4]]
                col = rng.uniform(-bb, bb, 20000)
                col[:2] = (-bb, bb)
            else:
                col = rng.uniform(*env.decay_box(expr.decay[s.name]), 20000)
            cols.append(col)
        values = np.asarray(fn(*cols), dtype=float)
        lo, hi = boxes[name]["box"]
        assert lo <= values.min() and values.max() <= hi
        # the boxes are tight: sampling reaches within 5 % of their width
        assert values.max() - values.min() >= 0.95 * (hi - lo)


def test_small_gain_closure_known_in_closed_form():
    """``|x| <= (D + eps |y|) / a``, ``|y| <= (E + eps |x|) / b``: closes iff eps^2 < a b.

    The fixed point is ``X = (D/a + eps E/(a b)) / (1 - eps^2/(a b))`` (and Y alike).
    """
    a, b, D, E = 2.0, 1.0, 1.0, 0.5

    def implied_for(eps):
        def implied(env):
            x = max(abs(env["x"][0]), abs(env["x"][1]))
            y = max(abs(env["y"][0]), abs(env["y"][1]))
            X, Y = (D + eps * y) / a, (E + eps * x) / b
            return ({"x": {"box": [-X, X], "term": "(D + eps |y|) / a"},
                     "y": {"box": [-Y, Y], "term": "(E + eps |x|) / b"}}, None)
        return implied

    start = {"x": [-0.1, 0.1], "y": [-0.1, 0.1]}
    limits = {"x": (-100.0, 100.0), "y": (-100.0, 100.0)}
    eps = 1.0                                           # eps^2 = 1 < a b = 2
    fp = fixed_point(start, implied_for(eps), limits, max_iterations=200, inflate=0.01)
    assert fp.closed
    X = (D / a + eps * E / (a * b)) / (1 - eps ** 2 / (a * b))
    assert X < fp.envelope["x"][1] <= 1.2 * X
    last = fp.iterations[-1]["implied"]
    assert last["x"]["box"][1] < fp.envelope["x"][1]
    eps = 1.5                                           # eps^2 = 2.25 > a b: no fixed point
    fp = fixed_point(start, implied_for(eps), limits, max_iterations=200, inflate=0.01)
    assert not fp.closed
    assert fp.broken_by["quantity"] in ("x", "y")
    assert fp.broken_by["term"] in ("(D + eps |y|) / a", "(E + eps |x|) / b")
    assert fp.broken_by["box"][1] > 100.0 / 1.02 or fp.envelope[fp.broken_by["quantity"]][1] > 100


@pytest.fixture(scope="module")
def partial_closure():
    """Closing over the errors, alpha, gamma and V (the others stated) closes at once."""
    return close(default_envelope(), quantities=("e_V_nor", "e_gamma_nor", "e_alpha_nor",
                                                 "e_Q_nor", "alpha", "gamma", "V"))


def test_default_closure_breaks_at_the_canard(tmp_path, capsys):
    assert main(["certify", "--close", "--json", "--no-progress",
                 "--out", str(tmp_path / "c.json")]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["closed"] is False
    assert out["invariant_envelope"] is None
    broken = out["broken_by"]
    assert (broken["quantity"], broken["iteration"]) == ("delta_c", 0)
    assert broken["term"].startswith("k_gamma tan(pi b_gamma / 2)")
    # k_gamma lambda_gamma = 0.5 * 11.4 rad against the +-30 deg limit
    assert broken["box"][1] == pytest.approx(0.5 * out["lambda_gamma"], rel=1e-6)
    assert broken["limit"][1] == pytest.approx(math.radians(30.0), rel=1e-12)
    assert "delta_e" in broken["also"]
    assert main(["certify", "--recheck", str(tmp_path / "c.json")]) == 0


def test_closed_certificate_rechecks(partial_closure, tmp_path):
    closure = partial_closure.closure
    assert closure["closed"] is True
    inv = closure["invariant_envelope"]
    assert inv is not None
    implied = closure["iterations"][-1]["implied"]
    # strictly inside: alpha [1.11, 3.88] deg in [1.1, 3.9] deg
    lo, hi = implied["alpha"]["box"]
    assert math.radians(1.1) < lo and hi < math.radians(3.9)
    assert "delta_e" in closure["stated"]
    path = tmp_path / "closed.json"
    partial_closure.to_json(path)
    assert recheck_certificate(path).ok
    data = json.loads(path.read_text())
    data["closure"]["iterations"][0]["implied"]["alpha"]["box"][1] *= 0.99
    bad = recheck_certificate(Certificate.from_dict(data))
    assert bad.first_difference == "closure.iterations[0].implied.alpha.box[1]"
    data = json.loads(path.read_text())
    data["closure"]["closed"] = False
    assert recheck_certificate(Certificate.from_dict(data)).first_difference == \
        "closure.closed"


def test_plain_json_keeps_its_keys(capsys):
    assert main(["certify", "--json", "--no-progress"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out) == {"lambda_gamma", "lambda_alpha", "lambda_Q", "lambda_V", "f_max",
                        "g_min", "bound_e_nor", "assumptions", "wall_time_s"}


def test_search_on_a_small_grid_reports_the_surface_bound():
    """One setting at 20 %: the implied surface bound is the larger k lambda of the loops."""
    from ahv_analysis.certify.search import closure_search, plot_closure

    result = closure_search(default_envelope(), grid={"k_alpha": (8.0,), "beta_scale": (1.0,),
                                                      "uncertainty": (0.2,)},
                            max_iterations=1)
    row = result["best"]
    assert result["closed_any"] is False and row["closed"] is False
    # the default setting: k_Q lambda_Q = 25 * 373.1 rad (README table), in degrees
    assert row["surface_bound_deg"] == pytest.approx(math.degrees(25.0 * row["lambda"]["Q"]),
                                                     rel=1e-5)
    assert result["flown"] == row
    assert result["by_uncertainty"]["0.2"]["closed"] == 0
    fig = plot_closure({k: v for k, v in result.items() if not k.startswith("_")})
    assert fig.axes[0].get_ylabel() == "implied max |surface| [deg]"


@pytest.mark.parametrize("argv, message", [
    (["--search", "--out", "x.json"], "--search needs --close"),
    (["--close", "--search"], "--search needs --out FILE"),
    (["--close", "--surface-limit-deg", "95"], "--surface-limit-deg 95.0: must be in (0, 90)"),
    (["--close", "--max-iterations", "0"], "--max-iterations 0: must be >= 1"),
])
def test_close_options_refused(argv, message, capsys):
    assert main(["certify", "--no-progress"] + argv) == 2
    assert message in capsys.readouterr().err


def test_representable_boxes_read_back_exactly_and_only_grow():
    import random

    from ahv_analysis.certify.closure import representable
    from ahv_analysis.certify.hypothesis import Envelope, default_envelope

    env = default_envelope()
    rng = random.Random(5)
    for _ in range(500):
        lo = rng.uniform(-0.02, 0.02)
        hi = lo + rng.uniform(0.0, 0.02)
        boxes = representable({"gamma_ref_dot": (lo, hi), "alpha": (lo + 0.03, hi + 0.03),
                               "h": (80000.0 + lo, 80001.0 + hi)})
        # outward, by a few ulps at most, and idempotent
        assert boxes["gamma_ref_dot"][0] <= lo and hi <= boxes["gamma_ref_dot"][1]
        assert math.isclose(boxes["gamma_ref_dot"][0], lo, rel_tol=1e-14, abs_tol=1e-300)
        assert representable(boxes) == boxes
        assert boxes["h"] == [80000.0 + lo, 80001.0 + hi]     # a factor of 1: unchanged
        # the saved envelope (degrees in the file) reads back as the same floats
        e = env.replace(boxes={k: tuple(v) for k, v in boxes.items()})
        back = Envelope.from_dict(e.to_dict())
        for name in boxes:
            assert back.boxes[name] == e.boxes[name]
