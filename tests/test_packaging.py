import subprocess
import sys
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def test_wheel_ships_the_model_files(tmp_path):
    """`pip install .` must carry models/ inside the package (hatchling force-include)."""
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            str(ROOT),
            "--no-deps",
            "--no-build-isolation",
            "-q",
            "-w",
            str(tmp_path),
        ],
        check=True,
        capture_output=True,
    )
    (wheel,) = tmp_path.glob("pavedesign-*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    assert "pavedesign/models/apt_load_system.toml" in names
    assert "pavedesign/py.typed" in names
