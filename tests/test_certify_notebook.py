"""Execute notebooks/03_certified_bounds.ipynb end to end (a short simulation).

No timing here: the cell timeout (120 s) only guards against a hang; the notebook's
speed is not a test's business (benchmarks/).
"""

import pytest


@pytest.mark.slow
def test_notebook_03_executes(run_notebook):
    nb = run_notebook("03_certified_bounds.ipynb",
                      env={"AHV_NOTEBOOK_CERT_DURATION": "5"}, timeout=120)
    assert "re-check ok: True" in nb.text
    # located on the trajectory, |v_Q_dot| reaches about 0.54 rad/s^2 in the first
    # instants of the consistent start (reference path, 2026-12-24): above the 0.1 stated
    assert "v_Q_dot assumption respected by the run: False" in nb.text
    assert "dominates True" in nb.text and "dominates False" not in nb.text
    assert len(nb.images) == 2   # refinement, certified against observed
    # the closure of the default envelope breaks at the canard, at once
    assert "closed: False" in nb.text
    assert "broken by delta_c at iteration 0" in nb.text
    maths = [o for o in nb.outputs if "text/latex" in o.get("data", {})]
    assert len(maths) >= 8     # ... and a_V, b_V of the re-derived (33)
