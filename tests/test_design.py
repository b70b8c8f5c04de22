"""The actuator-aware variants (issue 23): both paths, a held nominal run, the search.

Each variant's structure is compiled once (cached): ``tangent_designed`` shares the
paper's compiled closed loop (only numbers change), ``tangent_aux`` has its own.
"""

import json
import math

import numpy as np
import pytest

from ahv_analysis.baselines.designed import DESIGNS, designed_scenario, parameters_from_vector
from ahv_analysis.controllers.scenario import paper_scenario
from ahv_analysis.metrics import run_metrics
from ahv_analysis.simulation.run import fly

SERVOS = paper_scenario(actuators="second-order", limit_surfaces=True, nominal=True)


def _scaled_difference(a, b):
    """Largest ``|a - b|`` of each signal relative to the signal's largest ``|b|``."""
    scale = np.max(np.abs(b), axis=1)
    scale[scale == 0.0] = 1.0
    return np.max(np.abs(a - b), axis=1) / scale


@pytest.mark.parametrize("controller, variant", [("tangent_designed", "tangent"),
                                                 ("tangent_aux", "aux")])
def test_variant_flies_the_same_on_both_paths(controller, variant):
    # Tight matched tolerances so that the agreement is the formulation's, not the
    # integrators' (as the fast-path tests do); 1e-5 of each signal's scale is the
    # issue's requirement.
    s = designed_scenario(SERVOS, variant).replace(duration=0.5, n_points=51, rtol=1e-9,
                                                  atol=1e-9)
    ref = fly(s, controller=controller, engine="reference")
    fast = fly(s, controller=controller, engine="fast")
    assert ref.completed and fast.completed
    np.testing.assert_array_equal(fast.response.time, ref.response.time)
    assert list(fast.response.output_labels) == list(ref.response.output_labels)
    assert np.max(_scaled_difference(fast.response.states, ref.response.states)) < 1e-5
    assert np.max(_scaled_difference(fast.response.outputs, ref.response.outputs)) < 1e-5


def test_designed_controller_holds_on_the_nominal_plant_with_servos():
    # The shipped design judged against its own bounds (the scenario carries them, as
    # the design search flies it): the whole 250-s mission, every bound held, never at
    # a position or rate limit of the 40 rad/s, 60 deg/s servos.
    s = designed_scenario(SERVOS, "tangent")
    m = run_metrics(fly(s, controller="tangent_designed", engine="fast"))
    assert m["completed"] and m["mission_completed"] and m["all_bounds_held"]
    for key in ("time_at_position_limit_delta_e_s", "time_at_rate_limit_delta_e_s",
                "time_at_position_limit_delta_c_s", "time_at_rate_limit_delta_c_s"):
        assert m[key] == 0.0, key
    assert m["max_abs_delta_e_rate_deg_s"] < s.surface_rate_limit_deg_s
    # The paper's gains behind the same servos stop at a bound within a second
    # (docs/guide-actuators-map.md): the design is what makes the difference.
    paper = run_metrics(fly(SERVOS.replace(duration=1.0, n_points=11), engine="fast"),
                        ["completed"])
    assert not paper["completed"]


def test_design_parameters_stay_within_the_theorem_conditions():
    # winf follows w0 at the paper's ratios, so 0 < winf < w0 (eq. (16)) at every corner
    # of the box; the gains are positive by the log scale.
    for variant in DESIGNS:
        for corner in (0.0, 1.0):
            p = parameters_from_vector(variant, [corner] * len(DESIGNS[variant]))
            s = designed_scenario(SERVOS, variant, p)
            assert 0.0 < s.beta_alpha_winf_deg < s.beta_alpha_w0_deg
            assert 0.0 < s.beta_Q_winf_deg < s.beta_Q_w0_deg
            assert all(v > 0 for v in p.values())
    with pytest.raises(ValueError, match="not free parameters of variant 'tangent'"):
        designed_scenario(SERVOS, "tangent", {"k_V": 1.0})


@pytest.fixture(scope="module")
def scheduler():
    # One loopback cluster for the three searches (a cluster's start is most of a tiny
    # search's time).
    import logging

    from distributed import LocalCluster

    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address=None, silence_logs=logging.ERROR) as cluster:
        yield cluster.scheduler_address


def test_design_search_is_reproducible_and_resumes_to_the_same_design(tmp_path, scheduler):
    from ahv_analysis.comparison.design import DesignSettings, run_design

    base = paper_scenario(duration=2.0, n_points=21)
    settings = DesignSettings(runs_per_evaluation=2, popsize=1, maxiter=1, final_runs=2,
                              seed=7, certify=False)

    def search(folder, the_settings=settings, resume=False):
        return run_design(base, the_settings, out_dir=tmp_path / folder,
                          scheduler=scheduler, resume=resume, progress=False)

    a = search("a")
    b = search("b")
    assert a == b
    text = (tmp_path / "a" / "design.json").read_text()
    assert (tmp_path / "b" / "design.json").read_text() == text
    # An interrupted search: half of its evaluations on disk, the last line cut.
    lines = (tmp_path / "a" / "evaluations.jsonl").read_text().splitlines()
    assert len(lines) == a["evaluations"] >= 4
    cut = "\n".join(lines[: len(lines) // 2]) + "\n" + lines[len(lines) // 2][:10]
    (tmp_path / "a" / "evaluations.jsonl").write_text(cut)
    (tmp_path / "a" / "design.json").unlink()
    c = search("a", resume=True)
    assert (tmp_path / "a" / "design.json").read_text() == text
    assert c == a
    design = json.loads(text)
    for key in ("variant", "parameters", "objective", "fraction_held", "ops",
                "peak_abs_delta_e_deg", "certified"):
        assert key in design
    assert design["certified"]["value"] is None
    assert math.isfinite(design["peak_abs_delta_e_deg"])
    assert (tmp_path / "a" / "pareto.png").stat().st_size > 0
    assert (tmp_path / "a" / "index.html").is_file()
    with pytest.raises(ValueError, match="other settings"):
        search("a", DesignSettings(runs_per_evaluation=3, popsize=1, maxiter=1,
                                   final_runs=2, seed=7, certify=False), resume=True)


@pytest.mark.parametrize("flags, match", [
    (["--cells", "20"], "each cell is PCT:DEG"),
    (["--variant", "pid"], "variant = 'pid' is unknown"),
    (["--popsize", "0"], "popsize = 0 must be an integer >= 1"),
    (["--cells", "120:30"], "cell uncertainty 120.0 % must lie in"),
])
def test_design_refuses_bad_flags_before_any_work(tmp_path, capsys, flags, match):
    from ahv_analysis.cli import main

    out = tmp_path / "d"
    assert main(["design", "--out", str(out)] + flags) == 2
    assert match in capsys.readouterr().err
    assert not out.exists()
