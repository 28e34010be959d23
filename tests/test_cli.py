import csv
import json
import subprocess
import sys

import pytest
from reference_values import STATIC_LOAD_24V_T

import pavedesign
from pavedesign.cli import main


def test_audit_command_tables(capsys):
    # exit 1: the units are consistent, but Table I's steady states leave the machine's
    # physical ranges (the operating-point audit)
    assert main(["audit"]) == 1
    out = capsys.readouterr().out
    assert out.count("INCONSISTENT") == 3
    assert "Corrected: every term consistent." in out
    assert "spool_travel = 0.383 m at 4 t (12.2 V) is above its range (max 0.003 m)" in out
    # the load map's last row, 24 V, printed to 4 decimals (7.8687 t)
    assert f"{STATIC_LOAD_24V_T.value:12.4f}" in out


def test_audit_of_the_physical_model_passes(capsys):
    assert main(["audit", "--model", "apt_physical"]) == 0
    out = capsys.readouterr().out
    assert "Operating points: every value within its physical range." in out


def test_audit_json(capsys):
    assert main(["audit", "--json"]) == 1
    data = json.loads(capsys.readouterr().out)
    assert any("355 x Q_B) at 4 t" in f for f in data["findings"])
    assert sum(not t["consistent"] for t in data["printed"]) == 3
    assert all(t["consistent"] for t in data["corrected"])
    assert data["load_map"]["corrected_t"][-1] == STATIC_LOAD_24V_T.approx()  # at 24 V


def test_bad_model_file_gives_error_exit(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text("[parameters]\n", encoding="utf-8")
    assert main(["audit", "--model", str(bad)]) == 2
    assert "missing" in capsys.readouterr().err


def test_the_upper_limits_are_stated_in_the_messages():
    from pavedesign.argtypes import monte_carlo_runs, noise_std_t, run_duration_s, trial_count

    for parse, text, limit in [(monte_carlo_runs, "10001", "from 0 to 10000"),
                               (noise_std_t, "1.01", r"from 0 to 1 \(t\)"),
                               (trial_count, "100001", "from 1 to 100000"),
                               (run_duration_s, "3601", "at most 3600")]:  # fmt: skip
        with pytest.raises(Exception, match=limit):
            parse(text)
    # the limits themselves are accepted
    assert (monte_carlo_runs("10000"), noise_std_t("1"), trial_count("100000")) == (
        10000, 1.0, 100000,
    )  # fmt: skip
    assert run_duration_s("3600") == 3600.0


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
    assert res.returncode == 1, res.stderr  # Table I fails the operating-point audit
    assert "every term consistent" in res.stdout


# ----------------------------------------------------------------- the CLI as a tool (issue 18)
def run_cli(*args: str, cwd=None) -> subprocess.CompletedProcess:
    """``pavedesign ARGS`` in a fresh interpreter, as a user runs it."""
    return subprocess.run(
        [sys.executable, "-m", "pavedesign.cli", *args],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=300,
    )


def assert_clean_error(res: subprocess.CompletedProcess, *needles: str) -> None:
    """Exit 2, the message on stderr, no traceback, and the message names what is wrong."""
    assert res.returncode == 2, (res.stdout, res.stderr)
    assert "Traceback" not in res.stderr and "Traceback" not in res.stdout
    for needle in needles:
        assert needle in res.stderr, res.stderr


def test_version_prints_the_package_version():
    from importlib.metadata import version

    res = run_cli("--version")
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip() == f"pavedesign {version('pavedesign')}"
    assert pavedesign.__version__ == version("pavedesign")


def test_every_option_states_its_default():
    import argparse

    from pavedesign.cli import build_parser

    parser = build_parser()
    subparsers = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    checked = 0
    for name, sub in subparsers.choices.items():
        formatter = sub._get_formatter()
        for action in sub._actions:
            if not action.option_strings or action.help == argparse.SUPPRESS:
                continue
            if action.dest == "help":
                continue
            assert action.help, f"{name} {action.option_strings[0]} has no help text"
            text = formatter._get_help_string(action)
            if not action.required:
                assert "default" in text, f"{name} {action.option_strings[0]}: {text!r}"
            checked += 1
    assert checked >= 30  # audit, verify, tune, reproduce and codegen all have options


def test_codegen_help_describes_the_constrained_solver_as_it_is():
    res = run_cli("codegen", "--help")
    assert res.returncode == 0
    text = " ".join(res.stdout.split())
    assert "dense dual active set" in text and "qrqp as the recovery" in text
    assert "generated qrqp) instead" not in text
    assert "(default: pave_codegen)" in text


@pytest.mark.parametrize(
    ("args", "flag", "value"),
    [
        (("tune", "dmpc", "--trials", "-1"), "--trials", "-1"),
        (("tune", "dmpc", "--trials", "two"), "--trials", "two"),
        (("tune", "dmpc", "--trials", "2", "--jobs", "0"), "--jobs", "0"),
        (("reproduce", "--monte-carlo", "-5"), "--monte-carlo", "-5"),
        (("reproduce", "--noise", "-0.1"), "--noise", "-0.1"),
        (("reproduce", "--noise", "nan"), "--noise", "nan"),
        # the upper limits (issue 28, item 9): refused before any work or allocation
        (("reproduce", "--noise", "1e308"), "--noise", "1e308"),
        (("reproduce", "--noise", "1.5"), "--noise", "1.5"),
        (("reproduce", "--monte-carlo", "1000000000000"), "--monte-carlo", "1000000000000"),
        (("tune", "dmpc", "--trials", str(2**70)), "--trials", str(2**70)),
        (("tune", "dmpc", "--trials", "2", "--duration", "1e12"), "--duration", "1e12"),
        (("tune", "dmpc", "--trials", "2", "--duration", "0"), "--duration", "0"),
        (("tune", "dmpc", "--trials", "2", "--study", ""), "--study", "''"),
        (("tune", "dmpc", "--trials", "2", "--study", "  "), "--study", "'  '"),
    ],
)
def test_errors_name_the_flag_the_user_typed(tmp_path, args, flag, value):
    res = run_cli(*args, cwd=tmp_path)
    assert_clean_error(res, f"argument {flag}: must be", f"got {value}\n")
    assert list(tmp_path.iterdir()) == []  # refused before anything was written


@pytest.mark.parametrize(
    "args",
    [
        ("codegen", "--controller", "dmpc", "--out", "/proc/x"),
        ("codegen", "--controller", "dmpc", "--out", "afile"),
        ("tune", "dmpc", "--trials", "1", "--out", "/proc/x", "--no-progress"),
        ("reproduce", "--out", "afile/sub", "--no-progress"),
    ],
)
def test_a_bad_output_directory_is_one_line_and_exit_2(tmp_path, args):
    (tmp_path / "afile").write_text("not a directory", encoding="utf-8")
    res = run_cli(*args, cwd=tmp_path)
    assert_clean_error(res, "--out")
    assert len(res.stderr.strip().splitlines()) == 1
    # tune refused before its study started: no storage was created
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile"]


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (("codegen", "--controller", "mrac", "--constrained", "--out", "X/deep"), "constrained"),
        (("reproduce", "--model", "/nope.toml", "--out", "Y/deep", "--no-progress"), "nope.toml"),
    ],
)
def test_a_failed_command_leaves_no_directory_behind(tmp_path, args, needle):
    res = run_cli(*args, cwd=tmp_path)
    assert_clean_error(res, needle)
    assert list(tmp_path.iterdir()) == []


def test_output_dir_removes_only_what_it_created(tmp_path):
    from pavedesign.outdir import output_dir

    kept = tmp_path / "kept"
    kept.mkdir()
    with pytest.raises(RuntimeError), output_dir(kept / "a" / "b") as out:
        (out / "partial.txt").write_text("x", encoding="utf-8")
        raise RuntimeError("the command failed")
    assert kept.is_dir() and list(kept.iterdir()) == []  # kept stays, a/b is gone
    with output_dir(kept / "c") as out:
        (out / "f.txt").write_text("x", encoding="utf-8")
    assert (kept / "c" / "f.txt").is_file()  # a successful command keeps its files


TUNE = ("tune", "dmpc", "--storage", "sqlite:///s.db", "--no-progress", "--duration", "15",
        "--space", "dt=0.1", "--space", "Np=40:120:20")  # fmt: skip


def test_tune_refuses_a_different_search_on_an_existing_study(tmp_path, monkeypatch, capsys):
    first = run_cli(*TUNE, "--trials", "2", "--json", cwd=tmp_path)
    assert first.returncode == 0, first.stderr
    summary = json.loads(first.stdout)
    assert (summary["study"], summary["trials_run"], summary["trials_done"]) == ("dmpc", 2, 2)
    assert summary["target"] == 2 and (tmp_path / summary["files"]["trials"]).is_file()
    res = run_cli(*TUNE, "--trials", "1", "--sampler", "random", cwd=tmp_path)
    assert_clean_error(res, "sampler: stored 'tpe', now 'random'", "--study NAME")
    monkeypatch.chdir(tmp_path)  # the other two changes in-process: the same main()
    for change, differs in [(("--objectives", "iae,energy"), "objectives: stored ['iae', 'tv']"),
                            (("--space", "a=0.2:0.8"), "space: stored")]:  # fmt: skip
        assert main([*TUNE, "--trials", "1", *change]) == 2
        err = capsys.readouterr().err
        assert differs in err and "--study NAME" in err
    # the refused runs added nothing; the same settings with a larger target (--trials is
    # the study's total) still extend the study
    again = run_cli(*TUNE, "--trials", "3", cwd=tmp_path)
    assert again.returncode == 0, again.stderr
    assert "ran 1 trials" in again.stdout and "3 of 3 done" in again.stdout
    assert "wrote" in again.stdout and "feasible Pareto front" in again.stdout


def test_reproduce_ends_with_a_summary_and_json(tmp_path):
    res = run_cli(
        "reproduce", "--out", "r", "--monte-carlo", "0", "--no-wheel-pass", "--no-progress",
        "--json", cwd=tmp_path,
    )  # fmt: skip
    assert res.returncode == 0, res.stderr
    data = json.loads(res.stdout)
    assert data["out"] == "r" and (tmp_path / "r" / "report.md").is_file()
    assert set(data["step"]) >= {"pid", "mrac", "dmpc", "dmpc_constrained"}
    rows = list(csv.DictReader((tmp_path / "r" / "metrics.csv").open(encoding="utf-8")))
    step = {row["controller"]: row for row in rows if row["scenario"] == "step"}
    for name, headline in data["step"].items():  # the summary is metrics.csv's step rows
        assert headline["iae"] == pytest.approx(float(step[name]["iae"]), rel=1e-5)  # 6 digits
    assert data["claims_held"] == sum(c["holds"] for c in data["claims"])


# ------------------------------------------------- tracebacks and leftovers (issue 28, item 8)
def test_a_non_utf8_model_file_is_a_named_one_line_error(tmp_path, model_file):
    from pavedesign.errors import ModelFileError
    from pavedesign.modelfile import read_model_file

    path = model_file(("Rod-piston mass", "Rod-piston mass"))
    path.write_bytes(path.read_bytes().replace(b"Rod-piston", b"Rod-piston \xe9"))  # Latin-1
    with pytest.raises(ModelFileError, match=r"model\.toml: is not UTF-8 text.*save it as UTF-8"):
        read_model_file(path)
    res = run_cli("audit", "--model", str(path))
    assert_clean_error(res, "model.toml: is not UTF-8 text")
    assert len(res.stderr.strip().splitlines()) == 1


@pytest.mark.parametrize(
    ("error", "needle"),
    [
        (MemoryError(), "out of memory"),
        (OSError(28, "No space left on device", "results/fig05_step.png"),
         "results/fig05_step.png: No space left on device"),
        (UnicodeDecodeError("utf-8", b"\xe9", 0, 1, "invalid continuation byte"),
         "is not UTF-8 text (invalid continuation byte at byte 0)"),
    ],
)  # fmt: skip
def test_machine_errors_of_any_command_are_one_line_and_exit_2(monkeypatch, capsys, error, needle):
    import pavedesign.cli as cli

    def fail(args):
        raise error

    for name in ("_cmd_audit", "_cmd_verify", "_cmd_tune", "_cmd_reproduce", "_cmd_codegen"):
        monkeypatch.setattr(cli, name, fail)
    for argv in (["audit"], ["verify"], ["tune", "pid", "--trials", "1"], ["reproduce"],
                 ["codegen", "--controller", "pid"]):  # fmt: skip
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert err.startswith(f"pavedesign {argv[0]}: error: ") and needle in err, err
        assert len(err.strip().splitlines()) == 1


def _interrupt_reproduce(cwd, signum):
    """Start ``reproduce --out r``, send ``signum`` once its first figure is written (in the
    staging folder), and return the finished process."""
    import time

    proc = subprocess.Popen(
        [sys.executable, "-m", "pavedesign.cli", "reproduce", "--out", "r", "--monte-carlo", "2",
         "--no-wheel-pass", "--no-progress"],
        cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    deadline = time.monotonic() + 120
    while not list(cwd.glob(".r.partial-*/*.png")):  # mid-run: figures being written
        assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
        time.sleep(0.05)
    proc.send_signal(signum)
    out, err = proc.communicate(timeout=120)
    return proc.returncode, out, err


@pytest.mark.parametrize(("signame", "code"), [("SIGINT", 130), ("SIGTERM", 143)])
def test_a_signal_during_reproduce_leaves_no_new_output(tmp_path, signame, code):
    import signal

    rc, out, err = _interrupt_reproduce(tmp_path, getattr(signal, signame))
    assert rc == code, err
    assert (
        err.strip() == f"pavedesign reproduce: interrupted by {signame}; no unfinished output kept"
    )
    assert list(tmp_path.iterdir()) == []  # neither r nor its staging folder


def test_a_signal_into_an_existing_out_leaves_it_as_it_was(tmp_path):
    import signal

    old = tmp_path / "r"
    old.mkdir()
    (old / "report.md").write_text("the previous run", encoding="utf-8")
    (old / "metrics.csv").write_text("old", encoding="utf-8")
    rc, _, err = _interrupt_reproduce(tmp_path, signal.SIGINT)
    assert rc == 130, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r"]
    assert sorted(p.name for p in old.iterdir()) == ["metrics.csv", "report.md"]
    assert (old / "report.md").read_text(encoding="utf-8") == "the previous run"
