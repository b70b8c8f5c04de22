"""Every field of a certificate is re-derived or declared informational: tampers exit 3.

One plain certificate and one genuinely closed certificate (the closure over the errors,
alpha, gamma and V, the other boxes stated) are computed once per module; each test
edits one field of the saved JSON and asks the re-check.  Expected values: the re-check
repeats the same deterministic ball computations and compares exactly, so an untouched
certificate re-checks (exit 0) and any edit, down to one unit in the last place, is a
difference (exit 3, ``RECHECK_FAILED``); a file that is not a certificate is refused
(exit 2).  The fields are the ones an earlier re-check let pass (issue 24).
"""

import copy
import json
import math
from pathlib import Path

import pytest
import sympy as sp

from ahv_analysis.certify import closure as closure_mod
from ahv_analysis.certify.certificate import Certificate
from ahv_analysis.certify.compute import certify
from ahv_analysis.certify.hypothesis import Envelope, default_envelope
from ahv_analysis.certify.interval import interval
from ahv_analysis.certify.recheck import INFORMATIONAL, recheck_certificate
from ahv_analysis.certify.relaxation import Relaxation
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


@pytest.mark.parametrize("name", list(PLAIN))
def test_plain_tamper_is_refused(plain, name):
    edit, field = PLAIN[name]
    data = copy.deepcopy(plain)
    edit(data)
    result = recheck_certificate(data)
    assert not result.ok
    if field is not None:
        assert result.first_difference == field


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


def test_bounding_switched_everywhere_is_refused(plain):
    """The root's enclosure is recomputed by the named bounding (interval -> relaxation)."""
    data = copy.deepcopy(plain)
    for d in data["brackets"].values():
        for b in d.values():
            b["bounding"] = "relaxation"
    result = recheck_certificate(data)
    assert not result.ok
    assert result.first_difference.endswith("history[0][2]")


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
    data = copy.deepcopy(closed)
    edit(data)
    result = recheck_certificate(data)
    assert not result.ok
    assert result.first_difference == field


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
