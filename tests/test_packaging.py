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


def test_wheel_ships_no_test_tools(wheel_names):
    """The fuzz harness, the cross-compile helpers and the timing mains stay in tools/."""
    tool_names = {p.name for p in (ROOT / "tools").rglob("*.*")
                  if p.suffix != ".pyc" and p.name != "__init__.py"}  # fmt: skip
    assert {"fuzz.py", "mcu.py", "fuzz_main.c", "bench_main.c.tmpl"} <= tool_names
    leaked = {n for n in wheel_names if n.rsplit("/", 1)[-1] in tool_names or "tools/" in n}
    assert not leaked
    assert not {n for n in wheel_names if "bench" in n or "fuzz" in n or n.endswith("/mcu.py")}
    # what stays: the generator's own templates and the stack measurement of its headers
    assert "pavedesign/codegen/templates/pave_cdmpc.c.tmpl" in wheel_names
    assert "pavedesign/codegen/stack.py" in wheel_names
