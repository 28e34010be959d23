"""The README's tour runs as written, and reads clean (issue 17: no unused import, no ``sys``)."""

from __future__ import annotations

import ast
import re
import subprocess
import sys
from pathlib import Path

import pytest

README = Path(__file__).resolve().parent.parent / "README.md"


def tour() -> str:
    """The README's one python block (the tour of the API)."""
    blocks = re.findall(r"```python\n(.*?)```", README.read_text(encoding="utf-8"), re.S)
    assert len(blocks) == 1, "the README has one python block, the tour"
    return blocks[0]


def test_the_tour_imports_only_what_it_uses_and_shadows_nothing():
    tree = ast.parse(tour())
    imported = {
        (alias.asname or alias.name).split(".")[0]
        for node in ast.walk(tree)
        if isinstance(node, ast.Import | ast.ImportFrom)
        for alias in node.names
    }
    used = {node.id for node in ast.walk(tree) if isinstance(node, ast.Name)}
    assert imported <= used, f"unused imports in the README tour: {imported - used}"
    assigned = {
        t.id for node in ast.walk(tree) if isinstance(node, ast.Assign) for t in node.targets
        if isinstance(t, ast.Name)
    }  # fmt: skip
    shadowed = assigned & {"sys", "os", "math", "np", "time", "control", "pavedesign"}
    assert not shadowed, f"the tour shadows a module name: {shadowed}"


def test_the_tour_runs_and_keeps_the_valve_range(tmp_path):
    script = tmp_path / "tour.py"
    script.write_text(tour(), encoding="utf-8")
    res = subprocess.run(
        [sys.executable, "-W", "ignore", str(script)],
        cwd=tmp_path, capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert res.returncode == 0, res.stderr
    lines = res.stdout.strip().splitlines()
    assert "Laguerre DMPC design review" in lines[0]
    # the constrained QP of the tour's design: N = 5 Laguerre coefficients, and the
    # default window of 10 samples gives 10 rows of input limits
    assert lines[-3] == "(5, 5) (10, 5)"
    u_min, u_max = (float(v) for v in lines[-2].split())
    assert 0.0 <= u_min <= u_max <= 24.0  # the constrained DMPC never leaves the valve range
    settling = float(lines[-1])  # a number or inf: never a NaN, never a lower bound
    assert settling == settling
    # the tour's MRAC settling, from the step, is the one the README's text quotes
    quoted = re.search(r"reference model and settles in ([\d.]+) s", README.read_text())
    assert quoted is not None
    assert settling == pytest.approx(float(quoted.group(1)), abs=0.05)  # the text: 0.1 s
