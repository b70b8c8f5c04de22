"""Execute notebooks/03_certified_bounds.ipynb end to end (a short simulation)."""

import time
from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

NOTEBOOK = Path(__file__).resolve().parents[1] / "notebooks" / "03_certified_bounds.ipynb"


@pytest.mark.slow
def test_notebook_03_executes(monkeypatch, tmp_path):
    monkeypatch.setenv("AHV_NOTEBOOK_CERT_DURATION", "5")
    monkeypatch.setenv("MPLBACKEND", "Agg")
    nb = nbformat.read(NOTEBOOK, as_version=4)
    assert not any(cell.get("outputs") for cell in nb.cells if cell.cell_type == "code"), \
        "the notebook is committed without outputs"
    start = time.perf_counter()
    NotebookClient(nb, timeout=120, kernel_name="python3",
                   resources={"metadata": {"path": str(tmp_path)}}).execute()
    assert time.perf_counter() - start < 60.0
    outputs = [o for cell in nb.cells if cell.cell_type == "code" for o in cell.outputs]
    assert not [o for o in outputs if o.output_type == "error"]
    text = "".join(o.get("text", "") for o in outputs if o.output_type == "stream")
    assert "re-check ok: True" in text
    assert "v_Q_dot assumption respected by the run: True" in text
    assert "dominates True" in text and "dominates False" not in text
    images = [o for o in outputs if "image/png" in o.get("data", {})]
    assert len(images) == 2   # refinement, certified against observed
    maths = [o for o in outputs if "text/latex" in o.get("data", {})]
    assert len(maths) >= 6
