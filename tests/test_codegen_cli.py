"""`pavedesign codegen`: the files, the printed one-line build command, errors."""

from __future__ import annotations

import shlex
import subprocess

import numpy as np
import pytest

from pavedesign.cli import main


@pytest.mark.parametrize(
    ("args", "module"),
    [(["--controller", "mrac"], "pave_mrac"), (["--controller", "dmpc"], "pave_dmpc")],
)
@pytest.mark.usefixtures("c_compiler")
def test_codegen_writes_files_and_the_printed_command_builds(tmp_path, capsys, args, module):
    """The command the CLI prints (and the README holds) builds and runs as is."""
    out = tmp_path / "gen"
    assert main(["codegen", *args, "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    for name in (f"{module}.h", f"{module}.c", f"{module}_casadi.c", "pave_plant.h",
                 "example_main.c", "README.md"):  # fmt: skip
        assert (out / name).is_file() and name in printed
    command = next(line.strip() for line in printed.splitlines() if line.strip().startswith("gcc"))
    assert command in (out / "README.md").read_text(encoding="utf-8")
    subprocess.run(shlex.split(command), cwd=out, check=True, capture_output=True)
    csv = subprocess.run(["./example"], cwd=out, check=True, capture_output=True, text=True)
    rows = np.array([[float(v) for v in line.split(",")] for line in csv.stdout.split()[1:]])
    assert rows.shape == (601, 4)
    assert np.all((rows[:, 3] >= 0) & (rows[:, 3] <= 24))
    assert abs(rows[-1, 2] - 4.0) < 0.05  # the 0.5 t -> 4 t step is followed


@pytest.mark.usefixtures("c_compiler")
def test_codegen_build_flag_compiles(tmp_path, capsys):
    args = ["--controller", "dmpc", "--constrained", "--out", str(tmp_path), "--build"]
    assert main(["codegen", *args]) == 0
    assert "built" in capsys.readouterr().out
    assert (tmp_path / "example").is_file() and (tmp_path / "pave_cdmpc.h").is_file()


def test_constrained_with_another_controller_is_an_error(tmp_path, capsys):
    assert main(["codegen", "--controller", "pid", "--constrained", "--out", str(tmp_path)]) == 2
    assert "constrained=True applies to the dmpc only" in capsys.readouterr().err


def test_unknown_controller_is_rejected_by_argparse(tmp_path):
    with pytest.raises(SystemExit):
        main(["codegen", "--controller", "lqr", "--out", str(tmp_path)])
