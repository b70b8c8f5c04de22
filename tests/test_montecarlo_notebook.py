"""Execute notebooks/04_monte_carlo_robustness.ipynb end to end (a tiny study)."""

from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

NOTEBOOK = Path(__file__).resolve().parents[1] / "notebooks" / "04_monte_carlo_robustness.ipynb"


@pytest.mark.slow
def test_notebook_04_executes(monkeypatch, tmp_path):
    monkeypatch.setenv("AHV_NOTEBOOK_MC_RUNS", "3")
    monkeypatch.setenv("AHV_NOTEBOOK_MC_DURATION", "0.5")
    monkeypatch.setenv("MPLBACKEND", "Agg")
    nb = nbformat.read(NOTEBOOK, as_version=4)
    assert not any(cell.get("outputs") for cell in nb.cells if cell.cell_type == "code"), \
        "the notebook is committed without outputs"
    NotebookClient(nb, timeout=300, kernel_name="python3",
                   resources={"metadata": {"path": str(tmp_path)}}).execute()
    outputs = [o for cell in nb.cells if cell.cell_type == "code" for o in cell.outputs]
    assert not [o for o in outputs if o.output_type == "error"]
    text = "".join(o.get("text", "") for o in outputs if o.output_type == "stream")
    assert "3 runs in" in text
    images = [o for o in outputs if "image/png" in o.get("data", {})]
    assert len(images) == 3   # histograms, sensitivity, worst cases
