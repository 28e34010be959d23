import json
import subprocess
import sys

from reference_values import STATIC_LOAD_24V_T

from pavedesign.cli import main


def test_audit_command_tables(capsys):
    assert main(["audit"]) == 0
    out = capsys.readouterr().out
    assert out.count("INCONSISTENT") == 3
    assert "Corrected: every term consistent." in out
    # the load map's last row, 24 V, printed to 4 decimals (7.8687 t)
    assert f"{STATIC_LOAD_24V_T.value:12.4f}" in out


def test_audit_json(capsys):
    assert main(["audit", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert sum(not t["consistent"] for t in data["printed"]) == 3
    assert all(t["consistent"] for t in data["corrected"])
    assert data["load_map"]["corrected_t"][-1] == STATIC_LOAD_24V_T.approx()  # at 24 V


def test_bad_model_file_gives_error_exit(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text("[parameters]\n", encoding="utf-8")
    assert main(["audit", "--model", str(bad)]) == 2
    assert "missing" in capsys.readouterr().err


def test_help_lists_commands():
    out = subprocess.run(
        [sys.executable, "-m", "pavedesign.cli", "--help"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    assert "audit" in out


def test_audit_from_an_empty_directory(tmp_path):
    res = subprocess.run(
        [sys.executable, "-m", "pavedesign.cli", "audit"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
    )
    assert res.returncode == 0, res.stderr
    assert "every term consistent" in res.stdout
