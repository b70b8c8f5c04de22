"""Execute notebooks/05_controller_comparison.ipynb end to end (1-s horizon)."""

import pytest


@pytest.mark.slow
def test_notebook_05_executes(run_notebook):
    nb = run_notebook("05_controller_comparison.ipynb",
                      env={"AHV_NOTEBOOK_DURATION": "1", "AHV_NOTEBOOK_RUNS": "0",
                           # compiled timing is measured in test_complexity
                           "AHV_NOTEBOOK_TIMING": "0"})
    markdown = "".join(o.get("data", {}).get("text/markdown", "") for o in nb.outputs)
    for name in ("tangent", "log_ppc", "lqr", "abs"):
        assert f"| {name} |" in markdown
    assert len(nb.images) >= 2   # trajectories, complexity (no perturbed runs here)
