"""Every notebook in notebooks/ runs top to bottom without error (nbclient, fresh kernel), and
is committed with its outputs (`scripts/execute_notebooks.py` writes them)."""

import pathlib
import re

import nbformat
import pytest
from nbclient import NotebookClient

ROOT = pathlib.Path(__file__).resolve().parent.parent
NOTEBOOKS = sorted((ROOT / "notebooks").glob("*.ipynb"))
MACHINE_PATH = re.compile(r"(?<![\w.~])/(?:tmp|work|home|root|Users|private|var/folders|opt)/")
"""An absolute path of the machine a notebook ran on (a temporary folder, a checkout, a venv)."""
WARNING = re.compile(r"\b\w*Warning: ")


def _code_cells(nb):
    return [cell for cell in nb.cells if cell.cell_type == "code" and cell.source.strip()]


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.name for p in NOTEBOOKS])
def test_notebook_committed_with_outputs(path):
    nb = nbformat.read(path, as_version=4)
    cells = _code_cells(nb)
    assert cells, f"{path.name}: no code cells"
    bare = [i for i, cell in enumerate(nb.cells) if cell in cells and cell.get("execution_count") is None]
    assert not bare, (f"{path.name}: code cell(s) {bare} never executed; "
                      f"run python scripts/execute_notebooks.py notebooks/{path.name}")
    counts = [cell.execution_count for cell in cells]
    assert counts == list(range(1, len(cells) + 1)), f"{path.name}: cells not run top to bottom in one kernel ({counts})"
    assert any(cell.get("outputs") for cell in cells), f"{path.name}: committed without outputs"
    errors = [out for cell in cells for out in cell.get("outputs", []) if out.get("output_type") == "error"]
    assert not errors, f"{path.name}: committed with an error output ({errors[0]['ename']})"
    for i, cell in enumerate(cells, 1):
        for out in cell.get("outputs", []):
            text = "".join(out.get("text", "")) + "".join(out.get("data", {}).get("text/plain", ""))
            text += "".join(out.get("data", {}).get("text/html", ""))
            assert not MACHINE_PATH.search(text), f"{path.name}: cell [{i}] shows a path of this machine: {text[:200]!r}"
            assert not WARNING.search(text), f"{path.name}: cell [{i}] was saved with a warning: {text[:200]!r}"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.name for p in NOTEBOOKS])
def test_notebook_executes(path, tmp_path, monkeypatch):
    monkeypatch.setenv("JAX_PLATFORMS", "cpu")
    monkeypatch.setenv("JAXCILIA_CACHE_DIR", str(ROOT / ".jax_cache"))
    monkeypatch.setenv("MPLBACKEND", "Agg")
    nb = nbformat.read(path, as_version=4)
    client = NotebookClient(
        nb, timeout=600, kernel_name="python3", resources={"metadata": {"path": str(path.parent)}}
    )
    client.execute()
    errors = [
        out
        for cell in nb.cells
        if cell.cell_type == "code"
        for out in cell.get("outputs", [])
        if out.get("output_type") == "error"
    ]
    assert not errors, f"{path.name}: {errors[0]['ename']}: {errors[0]['evalue']}"
    assert any(cell.cell_type == "code" for cell in nb.cells)
