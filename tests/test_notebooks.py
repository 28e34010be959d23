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
    "07_output_feedback",
    "08_controller_comparison",
    "09_physical_plant",
]


def _read(name: str):
    path = NOTEBOOKS / f"{name}.ipynb"
    assert path.exists(), f"notebook {path.name} is missing"
    return nbformat.read(path, as_version=4)


def test_the_notebooks_and_nothing_else():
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


def _imports(book) -> list[tuple[str, str]]:
    """``(module, name)`` of every ``from M import name`` and ``(M, "")`` of every
    ``import M`` in the code cells (IPython magics left out)."""
    import ast

    found = []
    for cell in book.cells:
        if cell.cell_type != "code":
            continue
        src = "\n".join(
            line for line in cell.source.splitlines() if not line.lstrip().startswith(("%", "!"))
        )
        for node in ast.walk(ast.parse(src)):
            if isinstance(node, ast.ImportFrom):
                found += [(node.module or "", a.name) for a in node.names]
            elif isinstance(node, ast.Import):
                found += [(a.name, "") for a in node.names]
    return found


def _public_module(module: str) -> bool:
    """``pavedesign``, one of its layers (``pavedesign.x``), or a module a public package
    exports (listed in the package's ``__all__``); no part private."""
    import importlib

    parts = module.split(".")
    if any(p.startswith("_") for p in parts):
        return False
    if len(parts) <= 2:
        return True
    parent = importlib.import_module(".".join(parts[:-1]))
    return _public_module(".".join(parts[:-1])) and parts[-1] in getattr(parent, "__all__", ())


@pytest.mark.parametrize("name", NAMES)
def test_notebook_uses_the_public_api_only(name):
    """Every pavedesign import of a notebook names an exported module and, from it, only
    names of its ``__all__`` (no underscore, no module-internal helper)."""
    import importlib

    bad = []
    for module, item in _imports(_read(name)):
        if module.split(".")[0] != "pavedesign":
            continue
        if not _public_module(module):
            bad.append(f"{module} (not an exported module)")
            continue
        if item:
            exported = getattr(importlib.import_module(module), "__all__", ())
            if item.startswith("_") or item not in exported:
                bad.append(f"{module}.{item} (not in {module}.__all__)")
    assert bad == [], f"{name} imports outside the public API: {bad}"


def test_public_api_rule_catches_a_private_import():
    """The rule of test_notebook_uses_the_public_api_only on the imports it must refuse."""
    assert not _public_module("pavedesign.codegen.ctypes_api")  # not in codegen.__all__
    assert not _public_module("pavedesign.mrac._common")
    assert _public_module("pavedesign.analysis") and _public_module("pavedesign.dmpc")
    book = nbformat.v4.new_notebook(
        cells=[nbformat.v4.new_code_cell("%matplotlib inline\nfrom pavedesign.pid import _law_ss")]
    )
    assert _imports(book) == [("pavedesign.pid", "_law_ss")]
