"""Execute notebooks/02_closed_loop_reproduction.ipynb end to end (shortened horizon)."""

import pytest


@pytest.mark.slow
def test_notebook_02_executes(run_notebook):
    nb = run_notebook("02_closed_loop_reproduction.ipynb",
                      env={"AHV_NOTEBOOK_DURATION": "8"})
    assert "completed: True" in nb.text
    assert len(nb.images) >= 9   # Figs. 2-9 and the trade-off plot
