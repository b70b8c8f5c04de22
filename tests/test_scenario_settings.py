"""The scenario's settings, grouped by component, keep every key.

The scenario's fields are defined by groups (vehicle and start, command filters,
velocity loop, altitude loops, actuators, uncertainty, run; see
docs/controllers.md); a scenario is all of them at once.  Every field keeps its flat
name as a ``--set`` key, a scenario-file key (TOML and JSON) and a JSON key of
``summary.json``'s ``scenario``.
"""

import argparse
import dataclasses
import json
import math

import pytest

from ahv_analysis.commands.reproduce import add_scenario_arguments, scenario_from_args
from ahv_analysis.controllers import scenario_settings
from ahv_analysis.controllers.scenario import (FIELD_RULES, Scenario, ScenarioError,
                                               load_scenario, paper_scenario)

# The scenario's keys as they were before the settings were grouped (the field list of
# controllers/scenario.py on 2026-12-24, in its order): the public keys of --set, of a
# scenario file and of summary.json's "scenario".
KEYS = (
    "params", "choking", "V0", "h0", "gamma0_deg", "alpha0_deg", "V_cmd", "h_cmd",
    "filter_zeta", "filter_omega_n", "beta_V_w0", "beta_V_winf", "beta_V_tau", "k_V",
    "k_V_governor", "rho_V1", "rho_V2", "kappa_V1", "kappa_V2", "eps", "c_tanh",
    "theta_hat0", "projection_halfwidth", "proj_alpha_min_deg", "proj_alpha_max_deg",
    "k_h", "k_gamma", "k_alpha", "k_Q", "alpha_nom_a_deg", "alpha_nom_b_deg",
    "alpha_nom_rate", "beta_gamma_w0_deg", "beta_gamma_winf_deg", "beta_gamma_tau",
    "beta_alpha_w0_deg", "beta_alpha_winf_deg", "beta_alpha_tau", "beta_Q_w0_deg",
    "beta_Q_winf_deg", "beta_Q_tau", "alpha_min_deg", "alpha_max_deg", "limit_surfaces",
    "surface_limit_deg", "start", "e_V0", "e_h0", "choke_scale", "theta_phi_hat0_scale",
    "actuators", "surface_omega_n", "surface_zeta", "surface_rate_limit_deg_s",
    "fer_time_constant_s", "aux_decay", "aux_gain_scale", "nominal", "uncertainty",
    "uncertainty_lift",
    "uncertainty_drag", "uncertainty_moment", "uncertainty_thrust",
    "uncertainty_generalized_force", "seed", "time_varying", "disturbance_amplitude",
    "disturbance_frequency", "duration", "n_points", "method", "rtol", "atol",
    "max_evaluations", "max_wall_s",
)

# A value other than the default for one field of every group (each valid on its own,
# from the ranges in FIELD_RULES and the studies of docs/controllers.md).
CHANGES = {"V0": 6100.0, "start": "zero-error", "choke_scale": 0.9, "h_cmd": 85000.0,
           "filter_zeta": 0.8, "kappa_V1": 1.0, "rho_V1": 0.1, "k_V_governor": 5.0,
           "k_alpha": 6.0, "beta_Q_tau": 0.2, "alpha_min_deg": -5.0,
           "limit_surfaces": True, "actuators": "second-order", "surface_omega_n": 30.0,
           "nominal": True, "uncertainty_lift": 0.1, "seed": 7, "n_points": 101,
           "method": "BDF", "max_wall_s": 60.0}


def _text(value):
    """``value`` as a ``--set`` writes it."""
    if value is None:
        return "none"
    if isinstance(value, bool):
        return "true" if value else "false"
    return repr(value) if isinstance(value, float) else str(value)


def _from_flags(*items):
    parser = argparse.ArgumentParser()
    add_scenario_arguments(parser)
    return scenario_from_args(parser.parse_args([x for i in items for x in ("--set", i)]))


def _toml(value):
    if isinstance(value, bool):
        return "true" if value else "false"
    return json.dumps(value)          # numbers and strings are written alike in TOML


def test_every_key_is_still_a_field_and_the_groups_hold_each_once():
    assert sorted(f.name for f in dataclasses.fields(Scenario)) == sorted(KEYS)
    assert set(paper_scenario().to_dict()) == set(KEYS)
    grouped = [f.name for g in scenario_settings.GROUPS for f in dataclasses.fields(g)]
    assert sorted(grouped) == sorted(KEYS)          # each field in exactly one group
    assert set(FIELD_RULES) <= set(KEYS)


def test_every_key_through_set_gives_the_paper_scenario():
    paper = paper_scenario()
    items = [f"{k}={_text(v)}" for k, v in paper.to_dict().items()]
    assert _from_flags(*items) == paper
    for key, value in CHANGES.items():
        got = getattr(_from_flags(f"{key}={_text(value)}"), key)
        assert got == value, key


def test_every_key_through_a_scenario_file_gives_the_paper_scenario(tmp_path):
    paper = paper_scenario()
    fields = paper.to_dict()
    path = tmp_path / "all.json"
    path.write_text(json.dumps(fields))
    assert load_scenario(path) == paper
    toml = tmp_path / "all.toml"        # TOML has no null: None fields stay at None
    toml.write_text("[scenario]\n" + "".join(f"{k} = {_toml(v)}\n" for k, v in
                                            fields.items() if v is not None))
    assert load_scenario(toml) == paper
    for key, value in CHANGES.items():
        one = tmp_path / f"{key}.toml"
        one.write_text(f"{key} = {_toml(value)}\n")
        assert getattr(load_scenario(one), key) == value, key


def test_a_group_checks_its_own_conditions():
    # beta_Q's w0 = 14 deg > winf (eq. (16)): winf above it is refused by the altitude loops
    with pytest.raises(ScenarioError, match=r"beta_Q: need 0 < winf < w0"):
        paper_scenario(beta_Q_winf_deg=15.0)
    with pytest.raises(ScenarioError, match=r"k_V_governor = 4.0 must equal k_V = 5.0"):
        paper_scenario(k_V_governor=4.0)
    with pytest.raises(ScenarioError, match=r"choking = 'x'"):
        paper_scenario(choking="x")
    # the derived values are the groups' too: beta_gamma(0) = 0.4 deg in radians
    assert paper_scenario().beta_gamma.w0 == pytest.approx(math.radians(0.4), rel=1e-15)
