"""The certificate's hypothesis checked on a flight's trajectory, and on a study's runs.

One 12 s flight of the paper's scenario on the fast path (the compiled structure the
suite already uses) from the zero-error start, whose boxes the default envelope states:
the check locates every box's extremes between the solver steps and the first exit.
Expected values: the located ranges contain the sampled ones (the samples are points of
the same trajectory); the FER saturates by choking during the climb (``Phi_com`` above
``Phi``), and the located first time of saturation is bracketed by the trajectory
itself (inside at ``t - 1 ms``, saturated at ``t + 1 ms``).  The study summary is
checked on rows written as a worker writes them.
"""

import json

import numpy as np
import pytest

from ahv_analysis.certify.hypothesis import default_envelope
from ahv_analysis.certify.hypothesis_trace import FER_TOLERANCE, StudyCheck, trace


@pytest.fixture(scope="module")
def flight():
    from ahv_analysis.controllers.scenario import paper_scenario
    from ahv_analysis.simulation.run import fly

    return fly(paper_scenario(duration=12.0, n_points=121, start="zero-error"), engine="fast")


@pytest.fixture(scope="module")
def traced(flight):
    return trace(default_envelope(), flight)


def test_located_ranges_contain_the_samples(flight, traced):
    resp = flight.response
    labels = list(resp.output_labels)
    for name in ("V", "alpha", "Q", "eta1_dot", "delta_e", "delta_c", "e_gamma_nor"):
        samples = np.asarray(resp.outputs[labels.index(name)], dtype=float)
        lo, hi = traced["items"][name]["observed"]
        assert lo <= samples.min() + 1e-12 and samples.max() <= hi + 1e-12, name
    # eta_ddot and gamma_ref_dot are located too (recomputed / differenced on the run)
    for name in ("eta1_ddot", "eta2_ddot", "gamma_ref_dot"):
        assert traced["items"][name]["observed"] is not None


def test_a_choked_flight_is_outside_and_says_when(flight, traced):
    from ahv_analysis.metrics import RunView

    item = traced["items"]["fer_not_saturated"]
    assert item["respected"] is False
    assert "fer_not_saturated" in traced["broken"]
    # from the zero-error start the law commands Phi_com(0) = 0 below the FER's lower
    # limit 0.01 (saturated at t = 0); the climb then chokes (Phi_com above Phi)
    assert item["first_exit_s"] == 0.0
    assert item["observed"][0] == pytest.approx(-0.01, abs=1e-12)
    assert item["observed"][1] > 0.1
    view = RunView(flight)
    labels = list(flight.trajectory.output_labels)

    def excess(t, y):
        return y("Phi_com") - y("Phi")
    t = view.first_reach(excess, FER_TOLERANCE)
    out = flight.trajectory.outputs(np.array([t - 1e-3, t + 1e-3]))
    gap = out[labels.index("Phi_com")] - out[labels.index("Phi")]
    assert gap[0] <= FER_TOLERANCE < gap[1]
    assert 5.0 < t < 12.0                           # choked during the climb
    # the earliest exit is first_exit, and the list is ordered by exit time
    times = [traced["items"][n]["first_exit_s"] for n in traced["broken"]]
    assert times == sorted(times)
    assert traced["first_exit"]["box"] == traced["broken"][0]
    assert traced["first_exit"]["time_s"] == times[0]
    # the zero-error start meets the stated zero initial errors
    assert traced["items"]["initial_e_gamma_nor"]["respected"] is True


def test_study_columns_repeat_the_trace(flight, traced):
    row = StudyCheck.of(default_envelope())(flight)
    assert row["hypothesis_held"] is False
    assert row["hypothesis_first_exit_box"] == traced["first_exit"]["box"]
    assert row["hypothesis_first_exit_s"] == traced["first_exit"]["time_s"]
    assert row["hypothesis_broken"].split(",") == traced["broken"]
    assert json.loads(row["hypothesis_observed"])["V"] == traced["items"]["V"]["observed"]


def test_study_reports_the_fraction_held(tmp_path):
    """Two checked runs of three, one held: fraction 1/2 over the runs checked."""
    import pyarrow as pa

    from ahv_analysis.certify import certify, compare_with_run
    from ahv_analysis.simulation.montecarlo import result_columns, write_chunk

    (tmp_path / "study.json").write_text(json.dumps({"scenario": {"params":
                                                                   "an2020-substitute"}}))
    (tmp_path / "chunks").mkdir()
    schema = result_columns("an2020-substitute")
    base = {n: 0.0 for n in schema.names if n.startswith(("d_", "tv_"))}
    base.update(status="completed", max_ratio_eV_betaV=0.1, max_ratio_egamma_betagamma=0.1,
                max_ratio_ealpha_betaalpha=1e-4, max_ratio_eQ_betaQ=0.01)
    observed = json.dumps({"V": [6000.0, 8000.0], "eta1_dot": [-0.25, 0.1]})
    rows = [dict(base, run=0, hypothesis_envelope="paper-default", hypothesis_held=True,
                 hypothesis_observed=json.dumps({"V": [5990.0, 7990.0]})),
            dict(base, run=1, hypothesis_envelope="paper-default", hypothesis_held=False,
                 hypothesis_broken="eta1_dot,fer_not_saturated",
                 hypothesis_first_exit_s=0.05, hypothesis_first_exit_box="eta1_dot",
                 hypothesis_first_exit_value=-0.25, hypothesis_first_exit_limit=-0.2,
                 hypothesis_observed=observed),
            dict(base, run=2)]                           # a run without the check
    write_chunk(tmp_path / "chunks", pa.Table.from_pylist(rows, schema=schema))
    cert = certify(default_envelope(), tolerance=0.05, max_boxes=200)
    cmp = compare_with_run(cert, tmp_path)
    assert cmp["fraction_hypothesis_held"] == 0.5
    assert cmp["fraction_boxes_held"] == 0.5             # run 1 broke eta1_dot too
    assert cmp["runs_checked"] == 2
    assert cmp["fraction_held_by_condition"] == {"eta1_dot": 0.5, "fer_not_saturated": 0.5}
    assert cmp["first_exit"] == {"run": 1, "time_s": 0.05, "box": "eta1_dot",
                                 "value": -0.25, "limit": -0.2}
    assert cmp["hypothesis_matches_certificate"] is True
    assert cmp["hypothesis_items"]["V"]["observed"] == [5990.0, 8000.0]
    assert cmp["assumptions_respected"] is False
    assert "eta1_dot" in cmp["broken"]


def test_montecarlo_checks_the_hypothesis_only_when_given_an_envelope(tmp_path):
    """``montecarlo --envelope paper`` fills the hypothesis columns; without it they are null.

    Expected: the 1-s run from the zero-error start (at which the law commands
    ``Phi_com(0) = 0``, below the FER's lower limit 0.01) is outside the default
    envelope's hypothesis from t = 0 (the condition ``fer_not_saturated``, as
    ``test_against_a_simulation`` of ``tests/test_certify.py`` finds on a longer run).
    """
    from ahv_analysis.cli import main
    from ahv_analysis.simulation.montecarlo import read_results

    base = ["montecarlo", "--runs", "1", "--duration", "1", "--workers", "1",
            "--engine", "fast", "--no-progress", "--no-rerun", "--set", "start=zero-error"]
    assert main(base + ["--out", str(tmp_path / "off")]) == 0
    assert main(base + ["--envelope", "paper", "--out", str(tmp_path / "on")]) == 0
    off = read_results(tmp_path / "off")
    on = read_results(tmp_path / "on")
    assert off["hypothesis_held"].isna().all()
    assert on["hypothesis_envelope"].tolist() == ["paper-default"]
    assert on["hypothesis_held"].tolist() == [False]
    assert on["hypothesis_first_exit_box"].tolist() == ["fer_not_saturated"]
    assert on["hypothesis_first_exit_s"].tolist() == [0.0]
