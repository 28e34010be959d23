"""Static typing: ``mypy pavedesign`` with the configuration of pyproject.toml reports nothing.

mypy, scipy-stubs and types-tqdm are in the test extra, so in CI this test always runs;
the skip below only covers a checkout installed without the extra.
"""

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def test_mypy_reports_no_issues():
    """``python -m mypy pavedesign`` from the repository root (``[tool.mypy]`` applies)."""
    pytest.importorskip("mypy")
    proc = subprocess.run(
        [sys.executable, "-m", "mypy", "pavedesign"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=600,
    )
    report = proc.stdout + proc.stderr
    assert proc.returncode == 0, f"mypy found issues:\n{report}"
    assert "Success: no issues found" in proc.stdout, report
