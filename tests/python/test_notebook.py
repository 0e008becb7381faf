"""The example notebook (docs/notebooks/tour.ipynb), executed headless with nbclient on the
.venv's own kernel (ipykernel's native `python3` is this interpreter): every cell runs, and
its checks (the `assert` cells) hold, so the notebook cannot rot. Its co-simulation is a real
one: SUMO from the pip package, the bridge, Zenoh on loopback."""

from pathlib import Path

import nbclient
import nbformat

ROOT = Path(__file__).resolve().parents[2]
NOTEBOOK = ROOT / "docs" / "notebooks" / "tour.ipynb"


def test_the_notebook_runs_and_its_checks_hold(monkeypatch):
    nb = nbformat.read(NOTEBOOK, as_version=4)
    # Committed without outputs: a user's run writes them, not the repository.
    assert all(not c.get("outputs") for c in nb.cells if c.cell_type == "code")
    monkeypatch.setenv("MPLBACKEND", "module://matplotlib_inline.backend_inline")
    client = nbclient.NotebookClient(
        nb, timeout=600, kernel_name="python3", resources={"metadata": {"path": str(ROOT)}}
    )
    client.execute()  # raises CellExecutionError, with the cell and its traceback, on a failure
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs]
    assert [o for o in outputs if o.output_type == "error"] == []
    figures = [o for o in outputs if "image/png" in o.get("data", {})]
    assert len(figures) == 3, "one figure per section"
