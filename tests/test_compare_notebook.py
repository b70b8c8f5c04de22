"""Execute notebooks/05_controller_comparison.ipynb end to end (1-s horizon)."""

from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

NOTEBOOK = Path(__file__).resolve().parents[1] / "notebooks" / "05_controller_comparison.ipynb"


@pytest.mark.slow
def test_notebook_05_executes(monkeypatch, tmp_path):
    monkeypatch.setenv("AHV_NOTEBOOK_DURATION", "1")
    monkeypatch.setenv("AHV_NOTEBOOK_RUNS", "0")
    monkeypatch.setenv("AHV_NOTEBOOK_TIMING", "0")   # compiled timing: test_complexity
    monkeypatch.setenv("MPLBACKEND", "Agg")
    nb = nbformat.read(NOTEBOOK, as_version=4)
    # Committed without outputs (thin notebook; outputs are regenerated here).
    assert all(not cell.get("outputs") for cell in nb.cells if cell.cell_type == "code")
    NotebookClient(nb, timeout=600, kernel_name="python3",
                   resources={"metadata": {"path": str(tmp_path)}}).execute()
    outputs = [o for cell in nb.cells if cell.cell_type == "code" for o in cell.outputs]
    assert not [o for o in outputs if o.output_type == "error"]
    markdown = "".join(o.get("data", {}).get("text/markdown", "") for o in outputs)
    for name in ("tangent", "log_ppc", "lqr", "abs"):
        assert f"| {name} |" in markdown
    images = [o for o in outputs if "image/png" in o.get("data", {})]
    assert len(images) >= 2   # trajectories, complexity (no perturbed runs here)
