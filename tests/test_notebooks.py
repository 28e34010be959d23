"""The design notebooks: stored without outputs, and every one runs headless (nbclient)."""

from __future__ import annotations

from pathlib import Path

import nbclient
import nbformat
import pytest

NOTEBOOKS = Path(__file__).resolve().parents[1] / "notebooks"
NAMES = [
    "01_plant_and_units",
    "02_laguerre_dmpc",
    "03_constrained_dmpc",
    "04_mrac_lyapunov",
    "05_codegen",
    "06_tuning_study",
]


def _read(name: str):
    path = NOTEBOOKS / f"{name}.ipynb"
    assert path.exists(), f"notebook {path.name} is missing"
    return nbformat.read(path, as_version=4)


def test_the_six_notebooks_and_nothing_else():
    assert sorted(p.stem for p in NOTEBOOKS.glob("*.ipynb")) == NAMES


@pytest.mark.parametrize("name", NAMES)
def test_notebook_is_stored_without_outputs(name):
    book = _read(name)
    nbformat.validate(book)
    code = [c for c in book.cells if c.cell_type == "code"]
    assert code and book.cells[0].cell_type == "markdown"
    for cell in code:
        assert cell.outputs == [] and cell.execution_count is None, cell.source[:60]


@pytest.mark.parametrize("name", NAMES)
def test_notebook_runs_headless(name, tmp_path, monkeypatch):
    book = _read(name)
    if name == "05_codegen":
        from pavedesign.codegen import find_compiler
        from pavedesign.errors import CodegenError

        try:
            find_compiler()
        except CodegenError as e:  # like tests/test_codegen_*.py
            pytest.skip(f"no C compiler: {e}")
    monkeypatch.setenv("MPLBACKEND", "Agg")
    monkeypatch.setenv("PYDEVD_DISABLE_FILE_VALIDATION", "1")
    client = nbclient.NotebookClient(
        book,
        timeout=120,
        kernel_name="python3",
        resources={"metadata": {"path": str(tmp_path)}},  # files land in tmp_path
    )
    client.execute()
    errors = [
        out
        for cell in book.cells
        if cell.cell_type == "code"
        for out in cell.outputs
        if out.output_type == "error"
    ]
    assert not errors
    # notebooks write files only into temporary directories of their own
    assert list(tmp_path.iterdir()) == []
