"""A saved certificate re-checked in full: tampered fields, witnesses, run input, exit status.

Every number and flag of a certificate that the certificate derives (brackets'
``found``/``certified``/``gap``/``converged``/``leaves``, the whole chain, every
assumption flag) is edited in turn; the re-check must refuse each edit and name the
edited field.  Expected values: the re-check recomputes the same ball arithmetic, so
an untouched certificate reproduces itself to 1e-12 relative, and a 10 % edit is far
outside that.
"""

import copy
import json

import numpy as np
import pytest
import sympy as sp

from ahv_analysis.certify.bounds import Objective, bracket
from ahv_analysis.certify.certificate import Certificate
from ahv_analysis.certify.compute import _boxes, certify
from ahv_analysis.certify.hypothesis import default_envelope
from ahv_analysis.certify.recheck import recheck_certificate
from ahv_analysis.cli import main
from ahv_analysis.commands.certify import RECHECK_FAILED
from ahv_analysis.symbolic.expressions import derive_expressions


@pytest.fixture(scope="module")
def saved():
    """The default certificate as the JSON dictionary ``--out`` writes."""
    cert = certify(default_envelope(), tolerance=0.01)
    return json.loads(cert.to_json())


def _leaves(value, path=()):
    if isinstance(value, dict):
        for k, v in value.items():
            yield from _leaves(v, path + (k,))
    elif isinstance(value, list) and value and not isinstance(value[0], (list, dict)):
        for i, v in enumerate(value):
            yield path + (i,), v
    else:
        yield path, value


def _dotted(path):
    out = ""
    for p in path:
        out += f"[{p}]" if isinstance(p, int) else (f".{p}" if out else p)
    return out


def _edit(value):
    if isinstance(value, bool):
        return not value
    if isinstance(value, (int, float)):
        return value * 0.9 if value != 0 else 1.0
    if isinstance(value, str):
        return value + " (edited)"
    raise TypeError(value)


def _derived_fields():
    """Every leaf of ``chain`` and ``assumptions``, and the derived fields of each bracket."""
    cert = json.loads(certify(default_envelope(), tolerance=0.01).to_json())
    fields = []
    for part in ("chain", "assumptions"):
        for path, value in _leaves(cert[part], (part,)):
            if isinstance(value, (bool, int, float, str)):
                fields.append(path)
    for loop, quantities in cert["brackets"].items():
        for quantity in quantities:
            for key in ("found", "certified", "gap", "converged", "leaves"):
                fields.append(("brackets", loop, quantity, key))
    return fields


_FIELDS = _derived_fields()


def _set(data, path, fn):
    node = data
    for p in path[:-1]:
        node = node[p]
    node[path[-1]] = fn(node[path[-1]])


def test_untouched_certificate_rechecks(saved, tmp_path):
    path = tmp_path / "cert.json"
    path.write_text(json.dumps(saved))
    result = recheck_certificate(path)
    assert result.ok, result.first_difference
    assert result.first_difference is None
    assert len(_FIELDS) > 60        # every lambda, bound, velocity constant, flag


@pytest.mark.parametrize("path", _FIELDS, ids=_dotted)
def test_each_tampered_field_is_named(saved, path):
    data = copy.deepcopy(saved)
    _set(data, path, _edit)
    result = recheck_certificate(Certificate.from_dict(data))
    assert not result.ok
    assert result.first_difference == _dotted(path)


def test_witness_outside_the_envelope_is_refused(saved):
    data = copy.deepcopy(saved)
    data["brackets"]["gamma"]["g_min"]["witness"]["V"] = 9000.0     # box V <= 8200 ft/s
    result = recheck_certificate(Certificate.from_dict(data))
    assert not result.ok
    assert result.first_difference == "brackets.gamma.g_min.witness"
    assert "outside the envelope: V" in result.checks["g_min gamma"]["detail"]


def test_witness_coefficient_outside_its_box_is_refused(saved):
    data = copy.deepcopy(saved)
    witness = data["brackets"]["gamma"]["g_min"]["witness"]
    witness["CL_dc"] *= 2.0                     # +-20 % lift box: 2x nominal is outside
    result = recheck_certificate(Certificate.from_dict(data))
    assert result.first_difference == "brackets.gamma.g_min.witness"


def test_witness_moved_inside_changes_found(saved):
    """A witness moved to another point of the box no longer attains ``found``."""
    data = copy.deepcopy(saved)
    data["brackets"]["Q"]["g_min"]["witness"]["V"] = 7000.0
    result = recheck_certificate(Certificate.from_dict(data))
    assert result.first_difference == "brackets.Q.g_min.found"


def test_truncated_tree_is_refused(saved):
    data = copy.deepcopy(saved)
    tree = data["brackets"]["alpha"]["f_max"]["tree"]
    assert len(tree) > 1
    data["brackets"]["alpha"]["f_max"]["tree"] = tree[:-1]
    result = recheck_certificate(Certificate.from_dict(data))
    assert result.first_difference == "brackets.alpha.f_max.tree"


def test_found_above_certified_is_refused(saved):
    """A certified value edited below the found one (and the tree's) fails both checks."""
    data = copy.deepcopy(saved)
    b = data["brackets"]["gamma"]["f_max"]
    b["certified"] = 0.5 * b["found"]
    result = recheck_certificate(Certificate.from_dict(data))
    assert result.first_difference == "brackets.gamma.f_max.certified"


def test_gain_does_not_vanish_at_80_percent():
    """+-80 % lift and moment: ``|g_gamma|min`` is 0.18 (analytic corner), not 0.

    ``g_gamma = c CL_dc V exp(-k h) / (decay + 1)`` is monotone in each variable, so
    its minimum is at the corner ``CL_dc = 0.2 CL_dc_nom``, ``V = 5800``, ``h = 91000``,
    ``decay = 1`` (evaluated here by substitution in the sympy expression).
    """
    env = default_envelope().replace(uncertainty={"lift": 0.8, "moment": 0.8})
    expr = derive_expressions(env.to_scenario())
    boxes, coefs, fractions = _boxes(expr, env)
    g = expr.g("gamma")
    s = expr.symbols
    corner = {s["CL_dc"]: coefs["CL_dc"][1], s["V"]: boxes["V"][0], s["h"]: boxes["h"][1]}
    decay = [n for n in g.free_symbols if n.name.startswith("decay")]
    corner.update({d: boxes[d.name][1] for d in decay})
    true_min = abs(float(g.xreplace(corner)))
    assert true_min == pytest.approx(0.1827, abs=1e-3)
    obj = Objective(g, "min_abs", boxes, coefs, fractions, split_coefficients=True)
    b = bracket(obj, tolerance=0.01)
    assert b.converged
    assert b.found == pytest.approx(true_min, rel=1e-9)
    assert 0.99 * true_min <= b.certified <= true_min
    assert "CL_dc" in b.variables


def test_certificate_with_the_wide_box_rechecks(tmp_path):
    """The coefficient-split trees are replayed like the state ones."""
    env = default_envelope().replace(uncertainty={"lift": 0.5, "moment": 0.5})
    cert = certify(env, tolerance=0.05, max_boxes=4000)
    assert "CL_dc" in cert.brackets["gamma"]["g_min"]["variables"]
    path = tmp_path / "wide.json"
    cert.to_json(path)
    assert recheck_certificate(path).ok


# --- command line --------------------------------------------------------------------
def test_cli_exit_status_of_a_failed_recheck(saved, tmp_path, capsys):
    data = copy.deepcopy(saved)
    data["chain"]["bound_e_nor"]["Q"]["certified"] *= 0.5
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(data))
    assert RECHECK_FAILED == 3
    assert main(["certify", "--recheck", str(path), "--json"]) == RECHECK_FAILED
    out = json.loads(capsys.readouterr().out)
    assert out["ok"] is False
    assert out["first_difference"] == "chain.bound_e_nor.Q.certified"
    good = tmp_path / "good.json"
    good.write_text(json.dumps(saved))
    assert main(["certify", "--recheck", str(good)]) == 0


def test_cli_refuses_an_unreadable_certificate(tmp_path, capsys):
    path = tmp_path / "junk.json"
    path.write_text("{" + "x" * 2_000_000)
    assert main(["certify", "--recheck", str(path)]) == 2
    err = capsys.readouterr().err
    assert str(path) in err
    assert len(err) < 1000


def _no_certify(*args, **kwargs):
    raise AssertionError("the certificate was computed before the run was validated")


@pytest.mark.parametrize("content, message", [
    ("time,e_V_nor\n0,0\n", "missing column(s) e_gamma_nor"),
    ("", "is not a readable CSV file"),
    ("time,e_V_nor,e_gamma_nor,e_alpha_nor,e_Q_nor,gamma_ref,v_Q\n0,0,0,0,0,0,x\n",
     "column 'v_Q' has a non-numeric or non-finite value in data row 1"),
    ("time,e_V_nor,e_gamma_nor,e_alpha_nor,e_Q_nor,gamma_ref,v_Q\n", "no rows"),
])
def test_from_run_is_validated_before_certifying(tmp_path, capsys, monkeypatch, content,
                                                 message):
    monkeypatch.setattr("ahv_analysis.certify.compute.certify", _no_certify)
    (tmp_path / "timeseries.csv").write_text(content)
    assert main(["certify", "--from-run", str(tmp_path), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert message in err
    assert str(tmp_path / "timeseries.csv") in err


def test_from_run_bad_summary_and_giant_header(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr("ahv_analysis.certify.compute.certify", _no_certify)
    cols = "time,e_V_nor,e_gamma_nor,e_alpha_nor,e_Q_nor,gamma_ref,v_Q"
    (tmp_path / "timeseries.csv").write_text(cols + "\n0,0,0,0,0,0,0\n")
    (tmp_path / "summary.json").write_text("[1, 2]")
    assert main(["certify", "--from-run", str(tmp_path), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "summary.json" in err and "top level must be an object" in err
    (tmp_path / "summary.json").unlink()
    (tmp_path / "timeseries.csv").write_text(",".join(f"c{i}" for i in range(20_000))
                                             + "\n" + ",".join(["0"] * 20_000) + "\n")
    assert main(["certify", "--from-run", str(tmp_path), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "missing column(s)" in err
    assert len(err) < 1000


def test_from_run_study_without_result_columns(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr("ahv_analysis.certify.compute.certify", _no_certify)
    (tmp_path / "study.json").write_text("not json")
    assert main(["certify", "--from-run", str(tmp_path), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "study.json" in err and "is not readable JSON" in err
    (tmp_path / "study.json").write_text(json.dumps({"scenario": {}}))
    assert main(["certify", "--from-run", str(tmp_path), "--no-progress"]) == 2
    assert "needs an object with scenario.params" in capsys.readouterr().err


def test_symbolic_layer_does_not_import_certify():
    """Issue 9: the symbolic expressions build (33) from the chain below both layers."""
    import ast
    import inspect

    import ahv_analysis.symbolic.chain as sym_chain
    import ahv_analysis.symbolic.expressions as expressions

    for module in (expressions, sym_chain):
        tree = ast.parse(inspect.getsource(module))
        names = [n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)]
        names += [a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names]
        assert not any(n and n.startswith("ahv_analysis.certify") for n in names), names
    from ahv_analysis.certify import chain
    assert chain.lambda_loop is sym_chain.lambda_loop
    assert sp.sympify(expressions.derive_expressions().velocity["a_V"]).is_number


@pytest.mark.parametrize("loop", ["gamma", "alpha", "Q"])
def test_found_value_does_not_depend_on_the_batch(loop):
    """The search scores thousands of points at once, the re-check the witness alone:
    both must give the same float, or a valid certificate fails on ``found`` (it did on
    a widened envelope, by one unit in the last place, when the coefficient sum was a
    matrix product).  Expected: bitwise equality, row by row."""
    env = default_envelope()
    expr = derive_expressions(env.to_scenario())
    boxes, coefs, fractions = _boxes(expr, env)
    box = dict(boxes, v_Q_dot=(-1.0, 1.0))
    obj = Objective(expr.f(loop), "max_abs", box, coefs, fractions)
    rng = np.random.default_rng(1)
    pts = obj.lo + (obj.hi - obj.lo) * rng.random((4001, obj.dim))
    batch = obj.values(pts)
    alone = np.array([obj.values(p[None, :])[0] for p in pts[:200]])
    assert np.array_equal(batch[:200], alone)
