"""Every field of a certificate is re-derived or declared informational: tampers exit 3.

One plain certificate and one genuinely closed certificate (the closure over the errors,
alpha, gamma and V, the other boxes stated) are computed once per module; each test
edits one field of the saved JSON and asks the re-check.  Expected values: the re-check
repeats the same deterministic ball computations and compares exactly, so an untouched
certificate re-checks (exit 0) and any edit, down to one unit in the last place, is a
difference (exit 3, ``RECHECK_FAILED``); a file that is not a certificate is refused
(exit 2).  The fields are the ones an earlier re-check let pass (issue 24).

A third certificate is bounded by the LP relaxation (``bounding="both"``): it stores the
LP duals of every node of every split tree, and its re-check evaluates the
Neumaier--Shcherbina bounds from them in balls with no LP solver (the tests make the
solver raise).  Expected values there: the same exactness (each node's stored
``bound`` is the float the stored duals give), and the bound's validity for any
multipliers ``y >= 0``, ``z`` (weak duality), checked against the found value, a value
``f_gamma`` takes in the box.
"""

import copy
import json
import math
from pathlib import Path

import cvxpy as cp
import numpy as np
import pytest
import sympy as sp

from ahv_analysis.certify import closure as closure_mod
from ahv_analysis.certify.bounds import Objective
from ahv_analysis.certify.certificate import Certificate
from ahv_analysis.certify.compute import _boxes, certify
from ahv_analysis.certify.hypothesis import Envelope, default_envelope
from ahv_analysis.certify.interval import interval
from ahv_analysis.certify.recheck import INFORMATIONAL, TOLERANCES, recheck_certificate
from ahv_analysis.certify.relaxation import Relaxation, build_relaxation
from ahv_analysis.cli import main
from ahv_analysis.commands.certify import RECHECK_FAILED
from ahv_analysis.symbolic.expressions import derive_expressions


@pytest.fixture(scope="module")
def plain():
    """The default certificate's JSON (small budget: the re-check does not need more)."""
    return json.loads(certify(default_envelope(), tolerance=0.01, max_boxes=400).to_json())


@pytest.fixture(scope="module")
def closed():
    """A closed certificate's JSON: the errors, alpha, gamma and V implied, others stated."""
    cert = closure_mod.close(default_envelope(), max_boxes=400, quantities=(
        "e_V_nor", "e_gamma_nor", "e_alpha_nor", "e_Q_nor", "alpha", "gamma", "V"))
    data = json.loads(cert.to_json())
    assert data["closure"]["closed"] is True
    return data


@pytest.fixture(scope="module")
def relaxed():
    """A certificate bounded by the relaxation too (``both``), with its LP duals."""
    data = json.loads(certify(default_envelope(), tolerance=0.05, max_boxes=400,
                              bounding="both").to_json())
    assert all(len(b["duals"]) == len(b["tree"]) for d in data["brackets"].values()
               for b in d.values())
    return data


@pytest.fixture
def no_lp_solver(monkeypatch):
    """Every LP solve raises: a re-check must not need one."""
    def refuse(*args, **kwargs):
        raise AssertionError("the re-check called an LP solver")
    monkeypatch.setattr(cp.Problem, "solve", refuse)


def _recheck(data):
    return recheck_certificate(copy.deepcopy(data))


def test_untouched_certificates_recheck(plain, closed, tmp_path):
    for data in (plain, closed):
        result = _recheck(data)
        assert result.ok, result.first_difference
        path = tmp_path / "cert.json"
        path.write_text(json.dumps(data))
        assert main(["certify", "--recheck", str(path)]) == 0


def _up(x):
    return math.nextafter(x, math.inf)


# (edit of the plain certificate, first field named)
PLAIN = {
    "key in a bracket": (lambda d: d["brackets"]["gamma"]["g_min"].update(note=1),
                         "brackets.gamma.g_min.note"),
    "key at the top": (lambda d: d.update(comment="trust me"), "comment"),
    "whole brackets.V": (lambda d: d["brackets"].update(V=d["brackets"]["gamma"]),
                         "brackets.V"),
    "history count": (lambda d: d["brackets"]["gamma"]["f_max"]["history"][1].__setitem__(
        0, 2), "brackets.gamma.f_max.history[1][0]"),
    "history last": (lambda d: d["brackets"]["gamma"]["f_max"]["history"][-1].__setitem__(
        2, 1.0), None),
    "boxes": (lambda d: d["brackets"]["alpha"]["g_max"].__setitem__(
        "boxes", d["brackets"]["alpha"]["g_max"]["boxes"] + 2), "brackets.alpha.g_max.boxes"),
    "lp_value": (lambda d: d["brackets"]["gamma"]["f_max"].__setitem__(
        "lp_value", d["brackets"]["gamma"]["f_max"]["lp_value"] * 1.01),
        "brackets.gamma.f_max.lp_value"),
    # the vertex is recomputed exactly: one ulp of lp_value or of a witness coefficient
    "lp_value by one ulp": (lambda d: d["brackets"]["gamma"]["f_max"].__setitem__(
        "lp_value", math.nextafter(d["brackets"]["gamma"]["f_max"]["lp_value"], math.inf)),
        "brackets.gamma.f_max.lp_value"),
    "witness coefficient by one ulp": (lambda d: d["brackets"]["gamma"]["f_max"][
        "witness"].__setitem__("CL_alpha", math.nextafter(
            d["brackets"]["gamma"]["f_max"]["witness"]["CL_alpha"], 0.0)), None),
    "solver.status": (lambda d: d["solver"]["status"].__setitem__("g_min gamma", "infeasible"),
                      "solver.status.g_min gamma"),
    "quantity label": (lambda d: d["brackets"]["alpha"]["g_max"].__setitem__(
        "quantity", "g_max"), "brackets.alpha.g_max.quantity"),
    "tolerance outside (0, 1)": (lambda d: d.__setitem__("tolerance", 1.5), "tolerance"),
    "tolerance of one bracket": (lambda d: d["brackets"]["Q"]["f_max"].__setitem__(
        "tolerance", 0.02), "brackets.Q.f_max.tolerance"),
    "max_boxes": (lambda d: d.__setitem__("max_boxes", 0), "max_boxes"),
    "max_boxes below the boxes evaluated": (lambda d: d.__setitem__("max_boxes", 3), None),
    "bounding of one bracket": (lambda d: d["brackets"]["gamma"]["f_max"].__setitem__(
        "bounding", "both"), "brackets.gamma.f_max.bounding"),
    "lambda 1 ulp": (lambda d: d["chain"]["lambda"]["gamma"].__setitem__(
        "certified", _up(d["chain"]["lambda"]["gamma"]["certified"])),
        "chain.lambda.gamma.certified"),
    "certified bound 1 ulp": (lambda d: d["brackets"]["gamma"]["f_max"].__setitem__(
        "certified", _up(d["brackets"]["gamma"]["f_max"]["certified"])),
        "brackets.gamma.f_max.certified"),
    "method": (lambda d: d.__setitem__("method", "trust"), "method"),
    "envelope key": (lambda d: d["envelope"]["boxes"].__setitem__("speed", [0, 1]),
                     "envelope.boxes.speed"),
}


def _assert_tamper_refused(certificate, edit, field):
    """``edit`` a copy of ``certificate``: the re-check fails, first at ``field``
    (``None``: any field)."""
    data = copy.deepcopy(certificate)
    edit(data)
    result = recheck_certificate(data)
    assert not result.ok
    if field is not None:
        assert result.first_difference == field


@pytest.mark.parametrize("name", list(PLAIN))
def test_plain_tamper_is_refused(plain, name):
    _assert_tamper_refused(plain, *PLAIN[name])


def test_old_interval_certificate_without_duals_rechecks(plain):
    """Interval brackets have no LP bound: written before ``duals`` existed, they pass."""
    data = copy.deepcopy(plain)
    for d in data["brackets"].values():
        for b in d.values():
            assert b.pop("duals") is None
    assert recheck_certificate(data).ok


def test_tolerance_switched_everywhere_is_refused(plain):
    """A tolerance the refinement contradicts (it went on below a gap of 0.5)."""
    data = copy.deepcopy(plain)
    data["tolerance"] = 0.5
    for d in data["brackets"].values():
        for b in d.values():
            b["tolerance"] = 0.5
    result = recheck_certificate(data)
    assert not result.ok
    assert ".history[" in result.first_difference


def test_bounding_switched_everywhere_is_refused(plain, relaxed):
    """A switched bounding shows: interval -> relaxation has no duals to evaluate,
    both -> relaxation re-derives other bounds (the root's enclosure of the g brackets
    loses the interval part), both -> interval stores duals no interval bracket has."""
    for data, new, field in ((plain, "relaxation", "brackets.gamma.g_min.duals"),
                             (relaxed, "relaxation", "brackets.alpha.g_min.certified"),
                             (relaxed, "interval", "brackets.gamma.g_min.duals")):
        data = copy.deepcopy(data)
        for d in data["brackets"].values():
            for b in d.values():
                b["bounding"] = new
        result = recheck_certificate(data)
        assert not result.ok
        assert result.first_difference == field


def _implied_again(data, eta0):
    """Forge: recompute every iteration's implied boxes from a forged initial state."""
    for it in data["closure"]["iterations"]:
        sub = Certificate.from_dict(it["certificate"])
        env = Envelope.from_dict(sub.envelope, origin="test")
        boxes, extra = closure_mod.implied_boxes(env, sub,
                                                 derive_expressions(env.to_scenario()), eta0)
        quantities = data["closure"]["quantities"]
        it["implied"] = json.loads(json.dumps(closure_mod._jsonable(
            {k: v for k, v in boxes.items() if k in quantities})))
        it["extra"] = json.loads(json.dumps(closure_mod._jsonable(extra)))


def _initial_eta(d):
    eta0 = dict(d["closure"]["initial_eta"], eta1=d["closure"]["initial_eta"]["eta1"] * 1.001)
    d["closure"]["initial_eta"] = eta0
    _implied_again(d, eta0)


def _surfaces_200(d):
    d["closure"]["surface_limit_deg"] = 200.0
    for k in ("delta_c", "delta_e"):
        d["closure"]["limits"][k] = [-math.radians(200.0), math.radians(200.0)]


CLOSED = {
    "invariant_envelope": (lambda d: d["closure"]["invariant_envelope"]["boxes"][
        "alpha_deg"].__setitem__(1, 4.5), "closure.invariant_envelope.boxes.alpha_deg[1]"),
    "stated": (lambda d: d["closure"]["stated"].remove("delta_e"), "closure.stated"),
    "conditional": (lambda d: d["closure"]["conditional"].append("nothing"),
                    "closure.conditional"),
    "initial_eta forged with its implied boxes": (_initial_eta, "closure.initial_eta.eta1"),
    "extra": (lambda d: d["closure"]["iterations"][0].__setitem__("extra", {"note": 1}),
              "closure.iterations[0].extra.Q_dot"),
    "surface_limit_deg and the limits at 200 deg": (_surfaces_200,
                                                    "closure.surface_limit_deg"),
    "limits widened": (lambda d: d["closure"]["limits"].__setitem__("V", [0.0, 1e6]),
                       "closure.limits.V[0]"),
    "limit_factor": (lambda d: d["closure"].__setitem__("limit_factor", 8.0),
                     "closure.limit_factor"),
    "key in the closure": (lambda d: d["closure"].update(verified=True), "closure.verified"),
    # the tube's settings (closure keys of the ratio bound and of a given start)
    "surface_bound": (lambda d: d["closure"].__setitem__("surface_bound", "guess"),
                      "closure.surface_bound"),
    "ratio_max_boxes": (lambda d: d["closure"].__setitem__("ratio_max_boxes", 0),
                        "closure.ratio_max_boxes"),
    "initial_e_h": (lambda d: d["closure"].__setitem__("initial_e_h", math.inf),
                    "closure.initial_e_h"),
    # a forged start declared as given must also say so in what the closure states
    "initial_eta given without stating it": (
        lambda d: (_initial_eta(d), d["closure"].__setitem__("initial_eta_given", True)),
        "closure.stated"),
    "key in an iteration's certificate": (
        lambda d: d["closure"]["iterations"][0]["certificate"].update(note=1),
        "closure.iterations[0].certificate.note"),
}


@pytest.mark.parametrize("name", list(CLOSED))
def test_closure_tamper_is_refused(closed, name):
    edit, field = CLOSED[name]
    assert field is not None
    _assert_tamper_refused(closed, edit, field)


def test_cli_statuses(plain, tmp_path, capsys):
    """Unknown key: exit 3 naming it; a file that is not a certificate: exit 2."""
    data = copy.deepcopy(plain)
    data["brackets"]["gamma"]["g_min"]["extra_key"] = 0
    path = tmp_path / "cert.json"
    path.write_text(json.dumps(data))
    assert main(["certify", "--recheck", str(path)]) == RECHECK_FAILED
    assert "brackets.gamma.g_min.extra_key" in capsys.readouterr().out
    path.write_text(json.dumps({"envelope": {}}))
    assert main(["certify", "--recheck", str(path)]) == 2


def test_informational_list_is_documented():
    text = (Path(__file__).resolve().parents[1] / "docs" / "guide-certify.md").read_text()
    for key in INFORMATIONAL:
        assert f"`{key}`" in text


@pytest.mark.parametrize("lo, hi, top", [(-1.0, 2.0, 4.0), (0.5, 3.0, 9.0)])
def test_relaxation_of_a_square_of_one_variable(lo, hi, top):
    """``x * x`` (both factors one LP variable): the verified max is at or above max x^2."""
    x = sp.Symbol("x", real=True)
    bound, value, _ = Relaxation(sp.Mul(x, x, evaluate=False),
                                 {x: interval(lo, hi)}).maximize(1)
    assert bound >= top
    assert bound == pytest.approx(top, rel=1e-6)      # McCormick is exact at the vertices


# --- the stored LP duals: a re-check in ball arithmetic alone ---------------------------

def test_relaxed_certificate_rechecks_without_an_lp_solver(relaxed, no_lp_solver, tmp_path):
    result = _recheck(relaxed)
    assert result.ok, result.first_difference
    path = tmp_path / "relaxed.json"
    path.write_text(json.dumps(relaxed))
    assert main(["certify", "--recheck", str(path)]) == 0


def _root_relaxation(data, loop="gamma", quantity="f_max"):
    """The relaxation of a bracket's root box, rebuilt as the re-check does."""
    env = Envelope.from_dict(data["envelope"], origin="test")
    expr = derive_expressions(env.to_scenario())
    boxes, coefs, fractions = _boxes(expr, env)
    e = expr.f(loop) if quantity == "f_max" else expr.g(loop)
    obj = Objective(e, "max_abs", boxes, coefs, fractions, bounding="both")
    relax, _ = build_relaxation(e, obj.var_names, obj.coef_names, obj.lo, obj.hi,
                                obj._coef_balls)
    return relax


def _y(node):
    return lambda d: d["brackets"]["gamma"]["f_max"]["duals"][node]["max"]["y"]


def _scale(get, factor):
    def edit(d):
        v = get(d)
        v[:] = [factor * x for x in v]
    return edit


# (edit of the relaxed certificate, first field named); gamma f_max has a 3-node tree
RELAXED = {
    "y doubled": (_scale(_y(1), 2.0), "brackets.gamma.f_max.duals[1].max.bound"),
    "z doubled": (_scale(lambda d: d["brackets"]["gamma"]["f_max"]["duals"][1]["max"]["z"],
                         2.0), "brackets.gamma.f_max.duals[1].max.bound"),
    "y of the min side doubled": (_scale(
        lambda d: d["brackets"]["gamma"]["f_max"]["duals"][0]["min"]["y"], 2.0),
        "brackets.gamma.f_max.duals[0].min.bound"),
    "bound 1 ulp": (lambda d: d["brackets"]["alpha"]["f_max"]["duals"][2]["max"].__setitem__(
        "bound", _up(d["brackets"]["alpha"]["f_max"]["duals"][2]["max"]["bound"])),
        "brackets.alpha.f_max.duals[2].max.bound"),
    "y negative": (lambda d: _y(0)(d).__setitem__(3, -1.0),
                   "brackets.gamma.f_max.duals[0].max.y[3]"),
    "y not a number": (lambda d: _y(0)(d).__setitem__(3, "0.5"),
                       "brackets.gamma.f_max.duals[0].max.y[3]"),
    "y one entry short": (lambda d: _y(0)(d).pop(), "brackets.gamma.f_max.duals[0].max.y"),
    "y null, z kept": (lambda d: d["brackets"]["gamma"]["f_max"]["duals"][0]["max"]
                       .__setitem__("y", None), "brackets.gamma.f_max.duals[0].max.y"),
    "duals of one node dropped": (lambda d: d["brackets"]["gamma"]["f_max"]["duals"].pop(),
                                  "brackets.gamma.f_max.duals"),
    "duals null": (lambda d: d["brackets"]["Q"]["g_min"].__setitem__("duals", None),
                   "brackets.Q.g_min.duals"),
    # a certificate written before the duals were stored: refused, not re-solved
    "duals missing": (lambda d: d["brackets"]["Q"]["g_min"].pop("duals"),
                      "brackets.Q.g_min.duals"),
    "key in a duals entry": (lambda d: d["brackets"]["gamma"]["f_max"]["duals"][0]["max"]
                             .update(note=1), "brackets.gamma.f_max.duals[0].max.note"),
    "key in a node's entry": (lambda d: d["brackets"]["gamma"]["f_max"]["duals"][0]
                              .update(note=1), "brackets.gamma.f_max.duals[0].note"),
    "max side not an object": (lambda d: d["brackets"]["gamma"]["f_max"]["duals"][0]
                               .__setitem__("max", [1.0]), "brackets.gamma.f_max.duals[0].max"),
    "node entry not an object": (lambda d: d["brackets"]["gamma"]["f_max"]["duals"]
                                 .__setitem__(0, 1.0), "brackets.gamma.f_max.duals[0]"),
    "key in a bracket": (lambda d: d["brackets"]["gamma"]["f_max"].update(note=1),
                         "brackets.gamma.f_max.note"),
}


@pytest.mark.parametrize("name", list(RELAXED))
def test_relaxed_tamper_is_refused(relaxed, no_lp_solver, name):
    edit, field = RELAXED[name]
    assert field is not None
    _assert_tamper_refused(relaxed, edit, field)


def test_duals_missing_says_why(relaxed):
    data = copy.deepcopy(relaxed)
    del data["brackets"]["gamma"]["f_max"]["duals"]
    check = recheck_certificate(data).checks["f_max gamma"]
    assert not check["ok"] and "written before" in check["detail"]


def test_duals_on_an_interval_bracket_are_refused(plain):
    data = copy.deepcopy(plain)
    data["brackets"]["gamma"]["f_max"]["duals"] = []
    assert recheck_certificate(data).first_difference == "brackets.gamma.f_max.duals"


def test_cli_names_a_tampered_dual(relaxed, no_lp_solver, tmp_path, capsys):
    data = copy.deepcopy(relaxed)
    _scale(_y(1), 2.0)(data)
    path = tmp_path / "cert.json"
    path.write_text(json.dumps(data))
    assert main(["certify", "--recheck", str(path)]) == RECHECK_FAILED
    assert "brackets.gamma.f_max.duals[1].max.bound" in capsys.readouterr().out


def test_a_1e12_perturbation_of_a_stored_dual(relaxed, no_lp_solver):
    """A stored multiplier times (1 + 1e-12): the bound it gives is still valid (any
    y >= 0), so the re-check passes exactly when that bound is bitwise the stored one,
    and otherwise names the node's ``bound``.  Which one happens is decided here by an
    independent evaluation of the root node's bound: the bound is piecewise linear in
    ``y`` with slope ``b_j - A_j x`` at the box vertex ``x`` it picks, about 0 for a row
    the LP holds active, so a relative 1e-12 there can stay below one unit in the last
    place, and elsewhere it does not (with Clarabel 2026-12-24: 5 of the 8 picks keep
    the bound, 3 change it, by -2e-16 to 4e-10 relative)."""
    relax = _root_relaxation(relaxed)
    stored = relaxed["brackets"]["gamma"]["f_max"]["duals"][0]["max"]
    for key in ("y", "z"):
        values = stored[key]
        picks = {int(np.argmax(np.abs(values))), 0, len(values) // 2, len(values) - 1}
        for j in sorted(picks):
            data = copy.deepcopy(relaxed)
            entry = data["brackets"]["gamma"]["f_max"]["duals"][0]["max"]
            entry[key][j] *= 1.0 + 1e-12
            again = relax.bound_from_duals(1, entry)["bound"]
            assert again >= relaxed["brackets"]["gamma"]["f_max"]["found"]   # still valid
            result = recheck_certificate(data)
            if again == stored["bound"]:
                assert result.ok, (key, j, result.first_difference)
            else:
                assert result.first_difference == "brackets.gamma.f_max.duals[0].max.bound"


def test_any_dual_gives_a_valid_bound(relaxed):
    """Neumaier--Shcherbina holds for every ``y >= 0`` and ``z``: random multipliers
    never give a bound below a value ``f_gamma`` takes in the box (the found value)."""
    relax = _root_relaxation(relaxed)
    found = relaxed["brackets"]["gamma"]["f_max"]["found"]
    stored = relaxed["brackets"]["gamma"]["f_max"]["duals"][0]["max"]
    assert relax.bound_from_duals(1, stored)["bound"] == stored["bound"]   # bit for bit
    rng = np.random.default_rng(0)
    for scale in (1e-3, 1.0, 1e3):
        y = list(scale * rng.exponential(size=len(relax.rows)))
        z = list(scale * rng.normal(size=len(relax.eqs)))
        assert relax.bound_from_duals(1, {"y": y, "z": z})["bound"] >= found
    zero = relax.bound_from_duals(1, {"y": [0.0] * len(relax.rows),
                                      "z": [0.0] * len(relax.eqs)})["bound"]
    assert found <= stored["bound"] < zero    # the LP's dual is the tight one


def test_forged_valid_duals_are_caught_by_the_exact_comparison(relaxed, no_lp_solver):
    """Duals replaced by valid ones (y = 0, z = 0) with the bound they really give: the
    forgery is sound but not what was certified -- the root's enclosure changes
    (the interval bound is then the smaller), and the history's first step names it."""
    relax = _root_relaxation(relaxed)
    data = copy.deepcopy(relaxed)
    b = data["brackets"]["gamma"]["f_max"]
    forged = relax.bound_from_duals(1, {"y": [0.0] * len(relax.rows),
                                        "z": [0.0] * len(relax.eqs)})
    assert forged["bound"] >= b["found"]
    b["duals"][0]["max"] = forged
    result = recheck_certificate(data)
    assert not result.ok
    assert result.first_difference == "brackets.gamma.f_max.history[0][2]"


def test_tolerances_are_documented():
    text = (Path(__file__).resolve().parents[1] / "docs" / "guide-certify.md").read_text()
    for key in TOLERANCES:
        assert f"`{key}`" in text
    assert "duals" in text


def test_ratio_closure_rechecks_without_an_lp_solver(tmp_path, monkeypatch):
    """A closure bounded by sup |f/g| (43) re-checks with every LP solve refused.

    The ratio's witness coefficients are the vertex of the affine worst case, in closed
    form (``ratio._vertex``), so the re-check replays the closure, ratio included, in
    floats and balls alone; expected: exit 0, as for the untouched certificates above.
    """
    cert = closure_mod.close(default_envelope(), max_boxes=400, surface_bound="ratio",
                             ratio_max_boxes=400, quantities=(
                                 "e_V_nor", "e_gamma_nor", "e_alpha_nor", "e_Q_nor",
                                 "alpha", "gamma", "V"))
    data = json.loads(cert.to_json())
    ratio = data["closure"]["surface_ratio"]
    assert ratio, "the closure records its ratio bound"

    def refuse(*args, **kwargs):
        raise AssertionError("the re-check called an LP solver")
    monkeypatch.setattr(cp.Problem, "solve", refuse)
    result = _recheck(data)
    assert result.ok, result.first_difference
    path = tmp_path / "ratio.json"
    path.write_text(json.dumps(data))
    assert main(["certify", "--recheck", str(path)]) == 0


def test_plain_certificate_rechecks_without_an_lp_solver(plain, monkeypatch):
    """The plain brackets' witness coefficients are the closed-form vertex, not an LP.

    Expected: the default certificate re-checks (exit 0) with every LP solve refused,
    and a certificate is also computed without one (the found side's vertex).
    """
    def refuse(*args, **kwargs):
        raise AssertionError("an LP solver was called")
    monkeypatch.setattr(cp.Problem, "solve", refuse)
    result = _recheck(json.loads(json.dumps(plain)))
    assert result.ok, result.first_difference
    cert = certify(default_envelope(), tolerance=0.05, max_boxes=100)
    assert cert.brackets["gamma"]["f_max"]["lp_status"] == "optimal"


def test_ratio_witness_vertex_gives_the_worst_case():
    """``_vertex`` against the closed form of an affine worst case over a box.

    ``f = 2 c1 - 3 c2 + 1`` with ``c1 in [0, 1]``, ``c2 in [-1, 1]`` (analytic):
    ``sup |f| = 6`` at ``(1, -1)``; ``inf |f| = 0`` (the box holds ``f = 0``);
    ``g = c1 + 5`` on ``c1 in [0, 1]``: ``inf |g| = 5`` at ``c1 = 0``.
    """
    import sympy as sp

    from ahv_analysis.certify.bounds import Objective
    from ahv_analysis.certify.ratio import _vertex

    x, c1, c2 = sp.symbols("x c1 c2")
    box = {"x": (0.0, 2.0)}
    coefs = {"c1": (0.5, 0.0, 1.0), "c2": (0.0, -1.0, 1.0)}
    fractions = {"c1": 1.0, "c2": 1.0}
    f = 2 * c1 - 3 * c2 + x                     # at x = 1: 2 c1 - 3 c2 + 1
    top = Objective(f, "max_abs", box, coefs, fractions)
    assert _vertex(top, [1.0]) == {"c1": 1.0, "c2": -1.0}
    assert float(top.values([[1.0]])[0]) == 6.0
    low = Objective(f, "min_abs", box, coefs, fractions)
    v = _vertex(low, [1.0])
    assert abs(2 * v["c1"] - 3 * v["c2"] + 1) < 1e-15
    assert 0.0 <= v["c1"] <= 1.0 and -1.0 <= v["c2"] <= 1.0
    g = Objective(c1 + 4 + x, "min_abs", box, {"c1": (0.5, 0.0, 1.0)}, {"c1": 1.0})
    assert _vertex(g, [1.0]) == {"c1": 0.0}
    assert float(g.values([[1.0]])[0]) == 5.0
