"""Execute notebooks/01_trim_and_linearisation.ipynb end to end."""

from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

NOTEBOOK = Path(__file__).resolve().parents[1] / "notebooks" / "01_trim_and_linearisation.ipynb"


@pytest.mark.slow
def test_notebook_01_executes(monkeypatch, tmp_path):
    monkeypatch.setenv("MPLBACKEND", "Agg")
    nb = nbformat.read(NOTEBOOK, as_version=4)
    # Committed without outputs (the notebook is data for the reader, not a result).
    assert all(not cell.get("outputs") for cell in nb.cells if cell.cell_type == "code")
    NotebookClient(nb, timeout=300, kernel_name="python3",
                   resources={"metadata": {"path": str(tmp_path)}}).execute()
    outputs = [o for cell in nb.cells if cell.cell_type == "code" for o in cell.outputs]
    assert not [o for o in outputs if o.output_type == "error"]
    text = "".join(o.get("text", "") for o in outputs if o.output_type == "stream")
    assert "non-minimum phase: delta_e->h, delta_e->gamma" in text
    assert "at every trimmed point: True" in text
    assert "Warning" not in text
    tables = "".join(o.get("data", {}).get("text/plain", "") for o in outputs)
    assert "paper (reported)" in tables
    images = [o for o in outputs if "image/png" in o.get("data", {})]
    assert len(images) == 5   # two pole-zero maps, the canard blend, two envelope maps
