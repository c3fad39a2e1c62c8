"""examples/tutorial.ipynb runs end to end on a real Jupyter kernel (nbclient + ipykernel).

The notebook's parameters cell is given this session's cached hoist_over plans (``PLANS``),
so it simulates, plots, builds the Meshcat replay and exports without re-planning; any cell
that raises fails the test (``CellExecutionError``).
"""

from __future__ import annotations

from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient
from nbclient.exceptions import CellExecutionError

from drake_crane.files import save_plan

NOTEBOOK = Path(__file__).resolve().parents[1] / "examples" / "tutorial.ipynb"


def _execute(nb, folder: Path):
    NotebookClient(nb, timeout=600, kernel_name="python3",
                   resources={"metadata": {"path": str(folder)}}).execute()
    return nb


def _text(cell) -> str:
    parts = []
    for out in cell.get("outputs", []):
        parts.append(out.get("text", ""))
        parts.extend(str(v) for v in out.get("data", {}).values())
    return "".join(parts)


def test_the_tutorial_runs_end_to_end_on_a_real_kernel(tmp_path, planned):
    for model in ("CM", "NFM"):
        save_plan(tmp_path / f"hoist_over_{model}.npz", planned("hoist_over", model))
    nb = nbformat.read(NOTEBOOK, as_version=4)
    (params,) = [c for c in nb.cells if "parameters" in c.metadata.get("tags", [])]
    params.source += f"\nPLANS = {str(tmp_path)!r}\n"
    _execute(nb, tmp_path)
    text = "\n".join(_text(c) for c in nb.cells if c.cell_type == "code")
    assert "CM: verdict: PASS: collision-free; at rest" in text
    assert '<iframe srcdoc="' in text and "image/png" in str([c.get("outputs") for c in nb.cells])
    assert "steps 1.000..1.000 ms" in text or "steps 0." in text
    assert "-4.9050 N with the plan's 0.5 kg, -5.8860 N with 0.6 kg" in text


def test_a_failing_cell_fails_the_run(tmp_path):
    """The harness above does fail on an error (not only on a dead kernel)."""
    nb = nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell("x = 1"),
                                         nbformat.v4.new_code_cell("raise ValueError('cell 2 fails')")])
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
    with pytest.raises(CellExecutionError, match="cell 2 fails"):
        _execute(nb, tmp_path)
