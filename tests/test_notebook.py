"""notebooks/reproduce_paper.ipynb runs top to bottom with its small default budget (so plain `pytest` checks it),
and is stored without outputs."""

from __future__ import annotations

from pathlib import Path

import nbclient  # in the [dev] extra, so this test runs everywhere the tests do
import nbformat
import pytest

NOTEBOOK = Path(__file__).resolve().parents[1] / "notebooks" / "reproduce_paper.ipynb"


def test_notebook_is_saved_without_outputs():
    nb = nbformat.read(NOTEBOOK, as_version=4)
    code = [c for c in nb.cells if c.cell_type == "code"]
    assert code and all(c.outputs == [] and c.execution_count is None for c in code)
    parameters = [c for c in code if "parameters" in c.metadata.get("tags", [])]
    assert len(parameters) == 1 and "FULL = False" in parameters[0].source


@pytest.mark.slow  # about 70 s: it trains every case through the library
def test_notebook_runs_and_shows_the_report(tmp_path):
    nb = nbformat.read(NOTEBOOK, as_version=4)
    parameters = next(c for c in nb.cells if "parameters" in c.metadata.get("tags", []))
    assert "SWEEP_DIR = None" in parameters.source
    sweep = tmp_path / "sweep"
    parameters.source = parameters.source.replace("SWEEP_DIR = None", f"SWEEP_DIR = {str(sweep)!r}")
    nbclient.NotebookClient(nb, timeout=300, kernel_name="python3",
                            resources={"metadata": {"path": str(tmp_path)}}).execute()

    report = sweep / "report" / "report.md"
    text = report.read_text()
    for heading in ["### Case 1 (Table II)", "### Case 2 (Table IV)", "## Case 3: both players learn"]:
        assert heading in text
    assert "_No case-" not in text  # every game of the default budget was trained
    for name in ["mfs_case1_qlfis_pursuer.png", "paths_case2_qlfis.png", "learning_curves_case3.png"]:
        assert (report.parent / name).exists()
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs]
    shown = [o for o in outputs if o.output_type == "display_data"]
    assert any("image/png" in o.data for o in shown) and any("text/markdown" in o.data for o in shown)
    printed = "".join(o.get("text", "") for o in outputs if o.output_type == "stream")
    assert "mean squared error" in printed and "x1 \\ x2" in printed  # the TSK fitted outside RL
    mse = float(printed.split("mean squared error ")[1].split()[0])
    assert mse < 0.01
