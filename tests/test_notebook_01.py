"""Execute notebooks/01_trim_and_linearisation.ipynb end to end."""

import pytest


@pytest.mark.slow
def test_notebook_01_executes(run_notebook):
    nb = run_notebook("01_trim_and_linearisation.ipynb", timeout=300)
    assert "non-minimum phase: delta_e->h, delta_e->gamma" in nb.text
    assert "at every trimmed point: True" in nb.text
    assert "Warning" not in nb.text
    assert "paper (reported)" in nb.data
    assert len(nb.images) == 5   # two pole-zero maps, the canard blend, two envelope maps
