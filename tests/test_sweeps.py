"""Gain sweep of the altitude loop (the paper's closing trade-off)."""

import pandas as pd
import pytest

from ahv_analysis.simulation.run import run_scenario
from ahv_analysis.controllers.scenario import paper_scenario
from ahv_analysis.simulation.sweeps import gain_sweep, plot_gain_tradeoff


@pytest.fixture(scope="module")
def base():
    # Initial FPA error 0.2 deg with e_alpha(0) = 0 (alpha0 = alpha_nom(0) - e_gamma).
    # (the zero-error start: the initial errors are the ones stated here)
    return paper_scenario(nominal=True, duration=1.5, n_points=16, gamma0_deg=0.2,
                          alpha0_deg=3.3, start="zero-error")


def test_gains_trade_tracking_for_deflection(base, tmp_path):
    out = tmp_path / "runs.csv"
    table = gain_sweep(base, [0.5, 2.0], out_csv=out, progress=False, settle_time=0.5)
    small, large = table.iloc[0], table.iloc[1]
    assert large["k_Q"] == pytest.approx(4 * small["k_Q"], rel=1e-12)
    # The CDA law (41) at t = 0: delta_c = -k_gamma tan(pi/2 * 0.2/0.4) = -k_gamma,
    # so the peak canard grows with k_gamma at least that much (analytic lower bound).
    assert small["max_abs_delta_c_deg"] >= 0.25 * 57.29 * 0.999
    assert large["max_abs_delta_c_deg"] >= 1.0 * 57.29 * 0.999
    assert large["settled_max_e_nor"] < small["settled_max_e_nor"]
    assert len(pd.read_csv(out)) == 2

    calls = []

    def counted(scenario):
        calls.append(scenario)
        return run_scenario(scenario)

    # Resume: the two finished runs are read back, only the new factor runs.
    again = gain_sweep(base, [0.5, 2.0, 1.0], out_csv=out, progress=False,
                       simulate=counted)
    assert len(calls) == 1 and calls[0].k_gamma == pytest.approx(0.5)
    assert sorted(again["factor"]) == [0.5, 1.0, 2.0]
    fig = plot_gain_tradeoff(again)
    assert len(fig.axes) == 2


@pytest.mark.parametrize("kwargs, match", [
    ({"factors": []}, "need at least one finite factor > 0"),
    ({"factors": [1.0, -2.0]}, "need at least one finite factor > 0"),
    ({"factors": [1.0], "gains": ["k_V"]}, "'k_V' is not 'joint'"),
])
def test_refusals(base, kwargs, match):
    with pytest.raises(ValueError, match=match):
        gain_sweep(base, progress=False, **kwargs)
