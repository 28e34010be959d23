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
