"""What `pip install .` ships: the package data every stage reads at run time."""

import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def wheel_names(tmp_path_factory) -> set[str]:
    """File names inside a wheel built from this checkout (built once per module)."""
    out = tmp_path_factory.mktemp("wheel")
    cmd = [sys.executable, "-m", "pip", "wheel", str(ROOT), "--no-deps",
           "--no-build-isolation", "-q", "-w", str(out)]  # fmt: skip
    subprocess.run(cmd, check=True, capture_output=True)
    (wheel,) = out.glob("pavedesign-*.whl")
    return set(zipfile.ZipFile(wheel).namelist())


def test_wheel_ships_the_model_files(wheel_names):
    """models/ goes inside the package (hatchling force-include)."""
    assert "pavedesign/models/apt_load_system.toml" in wheel_names
    assert "pavedesign/py.typed" in wheel_names


def test_wheel_ships_the_codegen_templates(wheel_names):
    """The C templates are package data read with importlib.resources."""
    shipped = {p.name for p in (ROOT / "pavedesign/codegen/templates").iterdir()}
    assert shipped and {f"pavedesign/codegen/templates/{n}" for n in shipped} <= wheel_names


def _readme_tour() -> str:
    from pathlib import Path

    text = (Path(__file__).resolve().parents[1] / "README.md").read_text(encoding="utf-8")
    blocks = text.split("```python\n")
    assert len(blocks) == 2, "the README has one python block, the tour"
    return blocks[1].split("```", 1)[0]


def test_readme_tour_runs_clean():
    """The README's tour executes as is, imports nothing it does not use, and names no
    variable ``sys`` (it would shadow the module)."""
    import ast
    import warnings

    from pavedesign.lti import DiscretizationWarning

    code = _readme_tour()
    tree = ast.parse(code)
    imported = {
        (a.asname or a.name).split(".")[0]
        for node in ast.walk(tree)
        if isinstance(node, ast.Import | ast.ImportFrom)
        for a in node.names
    }
    used = {n.id for n in ast.walk(tree) if isinstance(n, ast.Name)}
    assert imported - used == set(), "unused imports in the README's tour"
    assigned = {
        t.id
        for node in ast.walk(tree)
        if isinstance(node, ast.Assign)
        for t in node.targets
        if isinstance(t, ast.Name)
    }
    assert "sys" not in assigned
    ns: dict = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DiscretizationWarning)  # the tour says it warns
        exec(compile(tree, "README.md", "exec"), ns)  # noqa: S102 - the README's own code
    assert 0.0 <= ns["res"].u.min() <= ns["res"].u.max() <= 24.0
