"""Execute notebooks/02_closed_loop_reproduction.ipynb end to end (shortened horizon)."""

from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

NOTEBOOK = Path(__file__).resolve().parents[1] / "notebooks" / "02_closed_loop_reproduction.ipynb"


@pytest.mark.slow
def test_notebook_02_executes(monkeypatch, tmp_path):
    monkeypatch.setenv("AHV_NOTEBOOK_DURATION", "8")
    monkeypatch.setenv("MPLBACKEND", "Agg")
    nb = nbformat.read(NOTEBOOK, as_version=4)
    NotebookClient(nb, timeout=600, kernel_name="python3",
                   resources={"metadata": {"path": str(tmp_path)}}).execute()
    outputs = [o for cell in nb.cells if cell.cell_type == "code" for o in cell.outputs]
    assert not [o for o in outputs if o.output_type == "error"]
    text = "".join(o.get("text", "") for o in outputs if o.output_type == "stream")
    assert "completed: True" in text
    images = [o for o in outputs if "image/png" in o.get("data", {})]
    assert len(images) >= 9   # Figs. 2-9 and the trade-off plot
