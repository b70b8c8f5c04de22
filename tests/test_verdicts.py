"""Verdicts on the paper's headline claims (reporting/verdicts.py).

Expected values: the paper's own numbers (An et al. 2020, Sect. 4: 0.71 s, 0.15 ft/s,
113 s, normalized errors below 1, AoA inside its band) and margins computed by hand from
the summaries below (analytic cases).  Bounds are met or missed; reported values are
reproduced within +-20 % or not; what a run cannot exercise is said so
(tests/test_start.py has the rules on each kind in more cases).
"""

import pytest

from ahv_analysis.controllers.scenario import PAPER_REPORTED
from ahv_analysis.reporting.verdicts import VERDICT_KEYS, attach_attribution, claim_verdicts


def _summary(**changes):
    base = {"t_precision_V_s": 0.0, "final_abs_eV_ftps": 0.302,
            "fer_saturated": True, "fer_saturation_end_s": 240.1,
            "max_ratio_eV_betaV": 0.138, "max_ratio_egamma_betagamma": 0.107,
            "max_ratio_ealpha_betaalpha": 1.2e-4, "max_ratio_eQ_betaQ": 8.2e-3,
            "alpha_band_margin_deg": 0.388, "completed": True,
            "paper": dict(PAPER_REPORTED)}
    base.update(changes)
    return base


def test_keys_and_the_papers_values():
    v = claim_verdicts(_summary())
    assert tuple(v) == VERDICT_KEYS
    assert v["precision_time_V"]["paper"] == 0.71
    assert v["final_abs_eV"]["paper"] == 0.15
    assert v["fer_saturation_end"]["paper"] == 113.0
    assert v["normalized_errors"]["paper"] == 1.0
    assert v["alpha_band"]["paper"] == 0.0
    assert v["mission"]["paper"] is True
    for verdict in v.values():
        assert set(verdict) == {"claim", "figure", "unit", "kind", "status", "paper", "run",
                                "rule", "met", "margin", "deviation", "tolerance", "note",
                                "attribution"}
        assert verdict["attribution"] is None
    assert {k: v[k]["kind"] for k in v} == {
        "precision_time_V": "reported_value", "final_abs_eV": "bound",
        "fer_saturation_end": "reported_value", "normalized_errors": "bound",
        "alpha_band": "bound", "mission": "bound"}


def test_met_and_missed_by_how_much():
    v = claim_verdicts(_summary())
    # a time of 0 s: |e_V| never reached 5 ft/s, the claim is not exercised
    assert v["precision_time_V"]["status"] == "not_exercised"
    assert v["precision_time_V"]["met"] is None and v["precision_time_V"]["margin"] is None
    assert v["final_abs_eV"]["met"] is False and v["final_abs_eV"]["status"] == "missed"
    assert v["final_abs_eV"]["margin"] == pytest.approx(0.15 - 0.302, abs=1e-12)
    # 240.1 s against 113 s: +112 %, outside +-20 % by 127.1 - 22.6 s
    assert v["fer_saturation_end"]["met"] is False
    assert v["fer_saturation_end"]["status"] == "not_reproduced"
    assert v["fer_saturation_end"]["margin"] == pytest.approx(0.2 * 113.0 - 127.1, abs=1e-9)
    assert v["fer_saturation_end"]["deviation"] == pytest.approx(127.1 / 113.0, rel=1e-12)
    assert v["normalized_errors"]["run"] == 0.138          # the largest of the four
    assert v["normalized_errors"]["margin"] == pytest.approx(0.862, abs=1e-12)
    assert v["alpha_band"]["met"] is True
    assert v["alpha_band"]["margin"] == pytest.approx(0.388, abs=1e-12)


def test_edges_of_the_rules():
    # A reported value equal to the paper's is reproduced; "below" and "above" exclude
    # the bound itself.
    v = claim_verdicts(_summary(t_precision_V_s=0.71, final_abs_eV_ftps=0.15,
                                alpha_band_margin_deg=0.0, max_ratio_eV_betaV=1.0))
    assert v["precision_time_V"]["met"] is True
    assert v["precision_time_V"]["status"] == "reproduced"
    assert v["precision_time_V"]["deviation"] == 0.0
    assert v["final_abs_eV"]["met"] is False
    assert v["alpha_band"]["met"] is False
    assert v["normalized_errors"]["met"] is False


def test_never_saturated_and_stopped_runs():
    # A run that never saturates cannot exercise the end of saturation.
    v = claim_verdicts(_summary(fer_saturated=False, fer_saturation_end_s=None))
    assert v["fer_saturation_end"]["run"] is None
    assert v["fer_saturation_end"]["status"] == "not_exercised"
    assert v["fer_saturation_end"]["met"] is None
    # A run stopped at the bound (numerically 0.999) did not keep it.
    v = claim_verdicts(_summary(completed=False, max_ratio_egamma_betagamma=0.999))
    assert v["normalized_errors"]["met"] is False
    assert v["normalized_errors"]["run"] == 1.0


def test_missing_value_is_not_judged():
    v = claim_verdicts(_summary(t_precision_V_s=None, alpha_band_margin_deg=None))
    assert v["precision_time_V"]["met"] is None and v["precision_time_V"]["margin"] is None
    assert v["alpha_band"]["met"] is None


def test_summary_without_paper_is_refused():
    summary = _summary()
    del summary["paper"]
    with pytest.raises(ValueError, match="summary: has no 'paper' object"):
        claim_verdicts(summary)


def test_sensitivity_attribution_explains_the_verdicts():
    # A sensitivity study's attribution (the shape ahv_analysis.simulation.sensitivity
    # writes) fills the three headline verdicts, and nothing else.
    study = {"attribution": {
        "fer_saturation_end_s": {"text": "end of FER saturation: baseline 240 s",
                                 "ranking": [{"factor": "choke_scale", "swing": 70.0}] * 4},
        "final_abs_eV_ftps": {"text": "final |e_V|: baseline 0.06 ft/s", "ranking": []}}}
    v = attach_attribution(claim_verdicts(_summary()), study, source="s.json")
    assert v["fer_saturation_end"]["attribution"]["summary"].startswith("end of FER")
    assert len(v["fer_saturation_end"]["attribution"]["ranking"]) == 3
    assert v["final_abs_eV"]["attribution"]["source"] == "s.json"
    assert v["precision_time_V"]["attribution"] is None      # not in this study
    assert v["alpha_band"]["attribution"] is None
    with pytest.raises(ValueError, match="has no 'attribution' object"):
        attach_attribution(claim_verdicts(_summary()), {}, source="x.json")
