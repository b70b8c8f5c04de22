"""Execute notebooks/04_monte_carlo_robustness.ipynb end to end (a tiny study).

On the fast path, the notebook's default (``auto``): the compiled structure the suite
already uses, so the three runs and the re-flown worst cases cost a fraction of the
reference path's time.
"""

import pytest


@pytest.mark.slow
def test_notebook_04_executes(run_notebook):
    nb = run_notebook("04_monte_carlo_robustness.ipynb",
                      env={"AHV_NOTEBOOK_MC_RUNS": "3", "AHV_NOTEBOOK_MC_DURATION": "0.5",
                           "AHV_NOTEBOOK_MC_ENGINE": "fast"}, timeout=300)
    assert "engine: fast; 3 runs in" in nb.text
    assert len(nb.images) == 3   # histograms, sensitivity, worst cases
