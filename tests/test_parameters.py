"""Parameter sets as data: values and provenance, loading, validation, perturbation."""

import math
import re
from pathlib import Path

import numpy as np
import pytest

from ahv_analysis.model.dynamics import aero_coefficients
from ahv_analysis.model.parameters import (
    AERO_GROUPS, ParameterError, ParameterSet, available_parameter_sets, load_parameters,
    perturb_parameters)

# Parker et al. (2007) published values (tabulated in docs/model.md, "Rigid vehicle").
PUBLISHED = {
    "mass": 300.0, "Iyy": 5.0e5, "S": 17.0, "cbar": 17.0, "zT": 8.36, "g0": 32.174,
    "rho0": 6.7429e-5, "h0": 85000.0, "hs": 21358.8,
    "CL_alpha": 4.6773, "CL_0": -0.018714, "CL_de": 0.76224,
    "CD_alpha2": 5.8224, "CD_alpha": -0.045315, "CD_0": 0.010131,
    "CD_de2": 0.81993, "CD_de": 2.7699e-4,
    "CM_alpha2": 6.2926, "CM_alpha": 2.1335, "CM_0": 0.18979, "CM_de": -1.2897,
}
# Parker et al. (2007) thrust fit at qbar0 = 2000 psf (docs/model.md, "Thrust");
# eq. (10) uses beta/(qbar0 S).
BETA = (-3.7693e5, -3.7225e4, 2.6814e4, -1.7277e4, 3.5542e4, -2.4216e3, 6.3785e3, -1.0090e2)
THRUST_KEYS = ("CTPhi_3", "CT_3", "CTPhi_2", "CT_2", "CTPhi_1", "CT_1", "CTPhi_0", "CT_0")


@pytest.fixture(scope="module")
def default():
    return load_parameters()


def _write(tmp_path, text, name="set.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_shipped_sets():
    assert available_parameter_sets() == ["an2020-substitute", "parker2007-rigid"]


def test_published_values_and_provenance(default):
    assert isinstance(default, ParameterSet) and default.name == "an2020-substitute"
    for key, value in PUBLISHED.items():
        assert default[key] == pytest.approx(value, rel=1e-12), key
        assert default.provenance(key) == "published", key


def test_derived_thrust_coefficients(default):
    # Derived: beta_i / 34,000 rounded to six significant digits (hence rtol 1e-5).
    for key, beta in zip(THRUST_KEYS, BETA):
        assert default[key] == pytest.approx(beta / 34000.0, rel=1e-5), key
        assert default.provenance(key) == "derived"


def test_assumed_and_calibrated_values(default):
    # docs/model.md: canard with the elevator's effectiveness 30 ft ahead of the c.g.;
    # elastic modes; N_alpha calibrated to the paper's static eta.
    assert default["CL_dc"] == pytest.approx(0.76224, rel=1e-12)
    assert default["CM_dc"] == pytest.approx(0.76224 * 30.0 / 17.0, rel=1e-3)
    assert default.provenance("CL_dc") == "assumed"
    assert (default["omega1"], default["omega2"]) == (21.17, 53.92)
    assert default.provenance("N1_alpha") == "calibrated"
    # Static deflection N_alpha alpha / omega^2 at alpha = 3.5 deg is the paper's
    # eta1 = 0.832, eta2 = 0.121 (rounded to three digits, hence atol 5e-4).
    alpha = math.radians(3.5)
    assert default["N1_alpha"] * alpha / default["omega1"] ** 2 == pytest.approx(0.832, abs=5e-4)
    assert default["N2_alpha"] * alpha / default["omega2"] ** 2 == pytest.approx(0.121, abs=5e-4)
    assert default["Phi_cool"] == 0.01 and default.provenance("Phi_cool") == "published"


def test_rigid_set_removes_canard_and_elastic_coupling(default):
    rigid = load_parameters("parker2007-rigid")
    for key in ("CL_dc", "CD_dc2", "CD_dc", "CM_dc", "N1_alpha", "N2_alpha", "psi1",
                "psi2", "psi1p", "psi2p"):
        assert rigid[key] == 0.0, key
    for key in PUBLISHED:
        assert rigid[key] == default[key]
    assert set(rigid.keys()) == set(default.keys())


def test_overrides_and_tables(default):
    heavy = load_parameters(overrides={"mass": 320.0})
    assert heavy["mass"] == 320.0 and heavy.provenance("mass") == "assumed"
    assert heavy["Iyy"] == default["Iyy"]
    assert default["mass"] == 300.0                      # the original is untouched
    rows = default.to_table()
    assert {"name", "value", "unit", "provenance", "source", "group"} <= set(rows[0])
    params = default.to_params()
    assert params["CL_alpha_tv_amp"] == 0.0 and "mass_tv_amp" not in params


def test_user_file_extends_a_set(tmp_path, default):
    path = _write(tmp_path, '[meta]\nname = "mine"\nextends = "an2020-substitute"\n\n'
                            '[coefficients.CL_alpha]\nvalue = 5.0\nsource = "wind tunnel"\n')
    mine = load_parameters(path)
    assert mine.name == "mine" and mine["CL_alpha"] == 5.0
    assert mine.coefficients["CL_alpha"].source == "wind tunnel"
    assert mine.coefficients["CL_alpha"].group == "lift"       # inherited
    assert mine["mass"] == default["mass"]
    # A file can extend another file by relative path.
    child = _write(tmp_path, '[meta]\nextends = "set.toml"\n\n[coefficients.mass]\n'
                             "value = 310.0\n", name="child.toml")
    assert load_parameters(child)["CL_alpha"] == 5.0
    assert load_parameters(child)["mass"] == 310.0


def test_shipped_sets_are_read_once_and_files_every_time(tmp_path):
    # A shipped set is package data: read and validated once per process (Monte Carlo
    # workers ask for it every run); the set is immutable, so sharing it is safe.
    # A file is read again at every call: an edited file gives its new values.
    assert load_parameters("an2020-substitute") is load_parameters("an2020-substitute")
    with pytest.raises(TypeError):
        load_parameters("an2020-substitute").coefficients["mass"] = None
    path = _write(tmp_path, '[meta]\nextends = "an2020-substitute"\n\n'
                            "[coefficients.mass]\nvalue = 310.0\n")
    assert load_parameters(path)["mass"] == 310.0
    path.write_text('[meta]\nextends = "an2020-substitute"\n\n'
                    "[coefficients.mass]\nvalue = 320.0\n")
    assert load_parameters(path)["mass"] == 320.0


@pytest.mark.parametrize("body, message", [
    ("[coefficients.mass]\nvalue = 300.0\n", r"missing coefficient\(s\) CD_0"),
    ('[meta]\nextends = "an2020-substitute"\n[coefficients.wingspan]\nvalue = 1.0\n',
     r"unknown coefficient\(s\) wingspan"),
    ('[meta]\nextends = "an2020-substitute"\n[coefficients.mass]\nvalue = "heavy"\n',
     r"coefficient 'mass' = 'heavy' is not a number"),
    ('[meta]\nextends = "an2020-substitute"\n[coefficients.CL_0]\nvalue = nan\n',
     r"coefficient 'CL_0' = nan is not finite"),
    ('[meta]\nextends = "an2020-substitute"\n[coefficients.mass]\nvalue = -300.0\n',
     r"coefficient 'mass' = -300.0 must be > 0"),
    ('[meta]\nextends = "an2020-substitute"\n[coefficients.xi1]\nvalue = -0.1\n',
     r"coefficient 'xi1' = -0.1 must be >= 0"),
    ('[meta]\nextends = "an2020-substitute"\n[coefficients.gamma_burn]\nvalue = 0.9\n',
     r"'gamma_burn' = 0.9 must be > 1"),
    ('[meta]\nextends = "an2020-substitute"\n[coefficients.psi1]\nvalue = 800.0\n'
     "[coefficients.psi1p]\nvalue = 800.0\n", r"Iyy - \(psi1\*psi1p \+ psi2\*psi2p\)"),
    ('[meta]\nextends = "an2020-substitute"\n[coefficients.mass]\nvalue = 1.0\n'
     'provenance = "rumour"\n', r"provenance 'rumour'; allowed: published"),
    ('[meta]\nextends = "an2020-substitute"\n[coefficients.mass]\nvalue = 1.0\n'
     'group = "misc"\n', r"group 'misc'; allowed"),
    ('[meta]\nextends = "an2020-substitute"\n[coefficients.mass]\nvalue = 1.0\n'
     "colour = 3\n", r"unknown field\(s\) colour"),
    ('[meta]\nextends = "an2020-substitute"\n[coefficients.mass]\nunit = "slug"\n',
     r"coefficient 'mass' has no value"),
    ('[meta]\nname = "x"\n', r"no \[coefficients.<name>\] tables"),
    ("[coefficients\nmass = 1", "cannot read parameter file"),
    ('[meta]\nextends = "set.toml"\n[coefficients.mass]\nvalue = 1.0\n', "extends itself"),
])
def test_bad_files_are_refused_naming_file_key_value(tmp_path, body, message):
    path = _write(tmp_path, body)
    with pytest.raises(ParameterError, match=message) as exc:
        load_parameters(path)
    assert "set.toml" in str(exc.value)                     # the file is named


def test_unknown_names_are_refused(tmp_path):
    with pytest.raises(ParameterError, match="unknown parameter set 'nope'; shipped sets"):
        load_parameters("nope")
    with pytest.raises(ParameterError, match="parameter file .*missing.toml' does not exist"):
        load_parameters(tmp_path / "missing.toml")
    with pytest.raises(ParameterError, match="override key 'wingspan' is not a coefficient"):
        load_parameters(overrides={"wingspan": 3.0})
    with pytest.raises(ParameterError, match=r"'mass' = inf is not finite"):
        load_parameters(overrides={"mass": math.inf})
    with pytest.raises(ParameterError, match=r"'S' = 0.0 must be > 0"):
        load_parameters(overrides={"S": 0.0})


def test_perturbation_is_seeded_bounded_and_keeps_nominal(default):
    a = perturb_parameters(default, uncertainty=0.2, seed=5)
    b = perturb_parameters(default, uncertainty=0.2, seed=5)
    c = perturb_parameters(default, uncertainty=0.2, seed=6)
    assert a.values == b.values and a.values != c.values
    assert a.nominal is default
    for key, coef in default.coefficients.items():
        ratio = a[key] / coef.value - 1.0 if coef.value else 0.0
        if coef.group in AERO_GROUPS:
            assert abs(ratio) <= 0.2 + 1e-15, key
            assert a.perturbation[key] == pytest.approx(ratio, rel=1e-9, abs=1e-15)
        else:
            assert a[key] == coef.value, key               # thrust etc. not asked for
    # Perturbing a perturbed set starts again from its nominal.
    assert perturb_parameters(a, seed=5).values == a.values


def test_perturbation_per_group_and_seed_layout(default):
    # One seed gives the same draw for a coefficient whichever groups are perturbed.
    only_lift = perturb_parameters(default, uncertainty={"lift": 0.1}, seed=9)
    both = perturb_parameters(default, uncertainty={"lift": 0.1, "thrust": 0.05}, seed=9)
    assert only_lift["CL_alpha"] == both["CL_alpha"]
    assert only_lift["CT_0"] == default["CT_0"] and both["CT_0"] != default["CT_0"]
    assert abs(both["CT_0"] / default["CT_0"] - 1.0) <= 0.05 + 1e-15
    assert only_lift["CD_0"] == default["CD_0"]


def test_time_varying_perturbation_stays_within_bounds(default):
    pset = perturb_parameters(default, uncertainty=0.2, seed=3, time_varying=True)
    params = pset.to_params()
    times = np.linspace(0.0, 300.0, 601)
    for key, coef in default.coefficients.items():
        if coef.group not in AERO_GROUPS or coef.value == 0.0:
            continue
        amp, freq, _ = pset.variation[key]
        assert 0.0 <= amp <= 0.1 and 0.05 <= freq <= 0.5
        values = np.array([aero_coefficients(t, params)[key] for t in times])
        # Assumption 1: |c(t)/c_nom - 1| <= 20 % at every time (documented draw rule).
        assert np.max(np.abs(values / coef.value - 1.0)) <= 0.2 + 1e-12, key
        assert np.ptp(values) > 0.0, key
    # Thrust and generalized forces stay constant (Assumption 1).
    assert "CT_0" not in pset.variation


def test_perturbation_refusals(default):
    with pytest.raises(ParameterError, match="uncertainty group 'wings' is not one of"):
        perturb_parameters(default, uncertainty={"wings": 0.1})
    with pytest.raises(ParameterError, match=r"uncertainty for group 'lift' is 1.5; it must"):
        perturb_parameters(default, uncertainty=1.5)
    with pytest.raises(ParameterError, match="seed must be a non-negative integer, got -1"):
        perturb_parameters(default, seed=-1)
    with pytest.raises(TypeError, match="uncertainty must be a number or a dict"):
        perturb_parameters(default, uncertainty="20%")


@pytest.mark.parametrize("name", available_parameter_sets())
def test_every_source_names_the_paper_parker_or_the_docs(name):
    # Provenance rule of the model page (docs/model.md): a coefficient's source is the
    # paper, Parker et al. 2007, a rigid-model convention, or a page of the project's
    # own documentation; no file outside the repository.
    allowed = ("Parker et al. 2007", "An et al. 2020", "docs/model.md", "rigid model")
    docs = Path(__file__).resolve().parents[1] / "docs"
    for key, coef in load_parameters(name).coefficients.items():
        assert any(a in coef.source for a in allowed), (key, coef.source)
        for page in re.findall(r"docs/([\w-]+\.md)", coef.source):
            assert (docs / page).is_file(), (key, page)
