"""benchmarks/run.py --quick (issue 9): the table, the answer checks, missing peers.

No assertion here is on a wall-clock time: only that the rows are produced, that
every peer's answer agrees with pavedesign's, and that a missing peer is reported.
"""

from __future__ import annotations

import importlib
import sys
from pathlib import Path

import numpy as np
import pytest

BENCH = Path(__file__).resolve().parents[1] / "benchmarks"


@pytest.fixture(scope="module")
def bench_modules():
    sys.path.insert(0, str(BENCH))
    try:
        yield importlib.import_module("run"), importlib.import_module("suite")
    finally:
        sys.path.remove(str(BENCH))


def _installed(name: str) -> bool:
    try:
        importlib.import_module(name)
    except ImportError:
        return False
    return True


def test_quick_run_table_agreement_and_missing_peer(bench_modules, tmp_path, monkeypatch):
    """One --quick run with do-mpc made unimportable: every row, every answer, the report."""
    run, suite = bench_modules
    monkeypatch.setitem(sys.modules, "do_mpc", None)  # import do_mpc -> ImportError
    rows, points, notes = run.run(quick=True, log=lambda s: None)

    by_peer = {}
    for r in rows:
        by_peer.setdefault((r.task[0], r.case[0] if r.task[0] == "2" else "", r.peer.split(":")[0]),
                           r)  # fmt: skip
    tasks = {r.task[0] for r in rows}
    assert tasks == {"1", "2", "3", "4", "6", "7"}
    expected_2 = {
        ("A", "qpsolvers daqp (cold)"),
        ("A", "qpsolvers osqp (cold)"),
        ("B", "qpsolvers daqp (cold)"),
        ("B", "qpsolvers osqp (cold)"),
        ("B", "cvxpy osqp (classical DMPC)"),
        ("B", "cvxpy clarabel (classical DMPC)"),
        ("B", "not installed"),  # do-mpc, blocked above
        ("C", "python-control optimal (SLSQP)"),
    }
    got_2 = {(c, p) for t, c, p in by_peer if t == "2"}
    missing_optional = (
        {("C", "python-control optimal (SLSQP)")} if not _installed("control") else set()
    )
    if not _installed("cvxpy"):
        missing_optional |= {("B", "cvxpy osqp (classical DMPC)"),
                             ("B", "cvxpy clarabel (classical DMPC)")}  # fmt: skip
    assert expected_2 - missing_optional <= got_2

    # the missing peer: a row that says so, no ratio, no crash
    dompc = [r for r in rows if r.missing and "do-mpc" in r.peer]
    assert len(dompc) == 1
    assert dompc[0].ratio is None and dompc[0].peer == "not installed: do-mpc"
    assert "pip install" in dompc[0].check

    # every comparison that ran compares equal answers (and then has a ratio)
    ran = [r for r in rows if not r.missing]
    assert len(ran) >= 14
    # pavedesign's own variant with OSQP on every step: its accuracy is measured and
    # stated (eps 1e-7 leaves up to ~1e-3 V on this problem); a void ratio says so
    osqp_always = [r for r in ran if "skip_inactive=False" in r.peer]
    assert len(osqp_always) == 2
    for r in osqp_always:
        assert "max |u - u_pd| =" in r.check
        assert (r.ratio is None) == ("ANSWERS DIFFER" in r.check) == (r.agree is False)
    skip = {id(r) for r in osqp_always}
    ran = [r for r in ran if id(r) not in skip]
    for r in ran:
        assert r.agree is True, (r.case, r.peer, r.check)
        assert r.ratio is not None and np.isfinite(r.ratio) and r.ratio > 0, r.peer
    pd_inputs_checked = [r.data["err"] for r in ran if "err" in r.data]
    assert pd_inputs_checked and max(pd_inputs_checked) < 1e-3

    # the same first inputs as pavedesign: case B re-solved by DAQP matches to 1e-6 V
    daqp_b = by_peer[("2", "B", "qpsolvers daqp (cold)")]
    assert daqp_b.data["err"] <= 1e-6

    # step speed (issue 14): both designs, every step, answers checked (ratios not asserted)
    speed = [r for r in rows if r.task.startswith("7")]
    assert {r.case.split(":")[0] for r in speed} == {"paper", "fast"} and len(speed) == 14
    assert all(r.agree and not r.missing for r in speed)
    assert all(r.data["err"] <= 1e-6 for r in speed if "err" in r.data)
    assert sum("err" in r.data for r in speed) == 10  # DMPCController and four per design

    # simulation rows: dlsim and forced_response reproduce the batch runs
    sim = [r for r in rows if r.task.startswith("3")]
    assert any("dlsim" in r.peer for r in sim)
    lti_peers = [r for r in sim if r.peer.startswith(("scipy", "control"))]
    assert len(lti_peers) == 2
    assert all("0 clamped samples" in r.check for r in lti_peers)

    # scale: the reduced set, with finite times, and the figure
    assert [p.Np for p in points] == [60, 120]
    for p in points:
        assert set(p.design_laguerre) == {3, 5}
        assert all(v > 0 for v in p.design_laguerre.values())
        assert p.dompc_pulse is None  # blocked peer: skipped, not crashed
        assert p.max_err <= 1.0  # DAQP within its tolerance at every sample
    png = run.plot_scale(points, tmp_path / "scale.png")
    assert png is not None and png.stat().st_size > 10_000

    text = run.render(rows, points, quick=True, duration=12.3, plot=png, notes=notes)
    assert "| task | case | pavedesign | peer | ratio |" in text
    assert "Duration of this run: 12.3 s" in text
    assert "not installed: do-mpc" in text
    assert "## Goals" in text and "simulation >= 10x faster than a dlsim loop" in text
    assert "constrained step >= 100x faster than do-mpc (case B): not measured" in text
    n_table = sum(1 for ln in text.splitlines() if ln.startswith("| ") and "---" not in ln)
    assert n_table >= len(rows) + 1 + 2 + len(points)  # results + header, scale tables


@pytest.mark.skipif(not _installed("do_mpc"), reason="do-mpc (bench extra) not installed")
def test_dompc_peer_gives_pavedesigns_first_input(bench_modules):
    """do-mpc on the pulse problem (Np = 10) returns pavedesign's u(k) at active samples."""
    from peers.constrained import DoMPC

    import pavedesign

    _, suite = bench_modules
    plant = pavedesign.load_model()
    p = suite.constrained_problem(plant, a=0.0, N=10, Np=10, window=10)
    rec = suite.record_step(plant, p, 14, 1)
    peer = DoMPC(p)
    ks = [10, 11, 12]
    u = np.array([peer.solve(rec.x_e[k], rec.u_prev[k]) for k in ks])
    assert not rec.skipped[10]  # the valve limit binds at the step
    assert np.max(np.abs(u - rec.u[ks])) <= peer.tol
    assert rec.u[10] == pytest.approx(24.0)


def test_missing_peer_error_names_the_package(bench_modules, monkeypatch):
    from peers import PeerMissingError, require

    monkeypatch.setitem(sys.modules, "cvxpy", None)
    with pytest.raises(PeerMissingError, match="'cvxpy' is not installed.*bench"):
        require("cvxpy")


def test_task_rerun_replaces_only_that_tasks_rows(bench_modules):
    """--task N: the rows and goals of task N are replaced, every other line is kept."""
    run, suite = bench_modules

    def row(task, case, goal=""):
        return suite.Row(task, case, "1 µs", "peer: 2 µs", 2.0, "ok", "size", "v", goal=goal)

    old = [row("1 gain design", "a"), row("3 simulation", "b"),
           row("7 step speed", "old speed", goal="<= 5 us: MISSED")]  # fmt: skip
    text = run.render(old, [], quick=False, duration=1.0, plot=None)
    new = [row("7 step speed", "fast: step", goal="<= 5 us: met"),
           row("7 step speed", "paper: step", goal="<= 5 us: met")]  # fmt: skip
    out = run.splice_task(text, 7, new, note="by test")
    again = run.splice_task(out, 7, new, note="by test")
    assert again == out  # a second rerun replaces the first
    table = [ln for ln in out.splitlines() if ln.startswith("| ") and "---" not in ln]
    assert [ln.split(" | ")[1] for ln in table[1:]] == ["a", "b", "fast: step", "paper: step"]
    assert "old speed" not in out and out.count("(issue 14): <= 5 us: met") == 2
    assert out.count("**Task 7 rerun alone by test.**") == 1
    # a task without rows in the file: its rows follow the last row of a lower task
    two = run.splice_task(run.render(old[:1], [], quick=False, duration=1.0, plot=None), 3,
                          [row("3 simulation", "c")], note="x")  # fmt: skip
    cases = [
        ln.split(" | ")[1] for ln in two.splitlines() if ln.startswith("| ") and "---" not in ln
    ]
    assert cases[1:] == ["a", "c"]
    with pytest.raises(ValueError, match="no results table"):
        run.splice_task("# empty", 7, new, note="x")


def test_task_option_reruns_one_task_into_the_file(bench_modules, tmp_path, monkeypatch, capsys):
    """``run.py --task 7``: the task alone (here a stub), spliced into --output."""
    run, suite = bench_modules

    def row(task, case):
        return suite.Row(task, case, "1 µs", "peer: 2 µs", 2.0, "ok", "size", "v")

    out = tmp_path / "results.md"
    out.write_text(run.render([row("1 gain design", "a"), row("7 step speed", "old")], [],
                              quick=False, duration=1.0, plot=None))  # fmt: skip
    monkeypatch.setattr(suite, "task7_step_speed", lambda plant, cfg: [row("7 step speed", "new")])
    assert run.main(["--task", "7", "--output", str(out)]) == 0
    text = out.read_text()
    assert "| 7 step speed | new |" in text and "| old |" not in text
    assert "| 1 gain design | a |" in text and "**Task 7 rerun alone by `python" in text
    capsys.readouterr()
    with pytest.raises(SystemExit, match="task 5 is the scale section"):
        run.main(["--task", "5", "--output", str(out)])
    with pytest.raises(SystemExit, match="does not exist"):
        run.main(["--task", "7", "--output", str(tmp_path / "none.md")])
