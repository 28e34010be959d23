"""Compiled closed-loop runs of the constrained DMPC (pavedesign.sim.compiled) against the
Python loop (pavedesign.sim.simulate with ConstrainedDMPC)."""

from __future__ import annotations

import logging

import numpy as np
import pytest

from pavedesign.dmpc import ConstrainedDMPC, design_for_plant
from pavedesign.errors import CodegenError
from pavedesign.metrics import qp_failures
from pavedesign.scenarios import Scenario, step_scenario
from pavedesign.sim import compiled, run, simulate
from pavedesign.tuning import StudyConfig, make_evaluator

# The C step solves each QP exactly (a dense dual active set with a KKT certificate), as
# does the Python loop with the DAQP back end (an exact active-set solver): measured
# 3.4e-12 V apart at most, so 1e-9 V has two orders of margin.
TOL_V = 1e-9
# The Python loop's default back end, OSQP, is exact to rounding on certified samples, but
# on the up-and-down case two degenerate QPs stay uncertified (SOLVED_INACCURATE: ADMM to
# eps_refine = 1e-7) and the closed loop carries their difference into the next samples:
# measured 1.6e-8 V at stage-1 eps_rel = 1e-3 and 1.1e-7 V at 3e-3 (the default) against
# both DAQP and the C; 1e-12 V on the paper and fast steps.  1e-6 V is the bound on an
# answer against an exact solve (docs/dmpc.md).
TOL_OSQP_V = 1e-6


def up_and_down(duration_s: float = 6.0) -> Scenario:
    """0.5 t -> 8 t at 1 s -> 0.2 t at 3 s: with the fast design the unconstrained law asks
    for far more than 24 V on the way up and far less than 0 V on the way down."""

    def reference(t):
        t = np.asarray(t, dtype=float)
        return np.where(t < 1.0, 0.5, np.where(t < 3.0, 8.0, 0.2))

    def disturbance(t):
        return np.zeros((np.asarray(t).size, 2))

    return Scenario("up_and_down", duration_s, reference, disturbance, "limits bind both ways")


def bad_reference(duration_s: float = 6.0) -> Scenario:
    """The 0.5 t -> 4 t step with an absurd reference (1e200 t over 2-2.05 s, 1e101 t at
    4 s: beyond INPUT_LIMIT, as a corrupted set-point; a scenario refuses NaN): bad
    samples, on which the controller holds its input (status NON_FINITE_INPUT)."""

    def reference(t):
        t = np.asarray(t, dtype=float)
        r = np.where(t < 1.0, 0.5, 4.0)
        r = np.where((t >= 2.0) & (t < 2.045), 1e200, r)
        return np.where(np.isclose(t, 4.0), 1e101, r)

    def disturbance(t):
        return np.zeros((np.asarray(t).size, 2))

    return Scenario("bad_reference", duration_s, reference, disturbance, "faulty reference")


CASES = {
    # the paper's design (dt = 0.1 s, 60 s step, 600 steps): the QP is never active
    "paper": ({}, {}, lambda: step_scenario()),
    # the fast design (dt = 0.01 s, r_w = 1e-3) on the 6 s step: 52 V and -19 V asked
    "fast": ({"dt": 0.01, "r_w": 1e-3}, {}, lambda: step_scenario(duration_s=6.0)),
    # the fast design up and down: the input limits bind both ways
    "fast_both_ways": ({"dt": 0.01, "r_w": 1e-3}, {}, up_and_down),
    # the fast design with bad samples in the reference: hold, never raise
    "fast_bad_reference": ({"dt": 0.01, "r_w": 1e-3}, {}, bad_reference),
    # fast, with rate limits, the 'hold' fallback, a short window and the plant's guard
    "fast_rate_hold": (
        {"dt": 0.01, "r_w": 1e-3},
        {"du_min": -3.0, "du_max": 2.0, "fallback": "hold", "window": 5, "limits": "plant"},
        up_and_down,
    ),
}


def _controller(plant, design_kw, ctrl_kw):
    kw = dict(ctrl_kw)
    if kw.get("limits") == "plant":
        kw["limits"] = plant.signal_limits()
    design = design_for_plant(plant, **design_kw)
    return lambda: ConstrainedDMPC(design, 0.0, 24.0, **kw)


@pytest.mark.parametrize("case", list(CASES))
def test_compiled_runs_equal_python_on_every_sample(case, plant, c_compiler):
    """Every sample of u, y (and x, the unconstrained law's input, the QP statuses) of the
    compiled run equals the Python loop (pavedesign.simulate with ConstrainedDMPC)."""
    design_kw, ctrl_kw, scenario = CASES[case]
    make = _controller(plant, design_kw, ctrl_kw)
    sc = scenario()
    assert compiled.compiled_loop(make()) is not None  # the compiled path is taken
    res_c = run(make, sc, plants=plant)
    assert res_c.engine == "compiled"
    exact = _controller(plant, design_kw, {**ctrl_kw, "backend": "daqp"})
    res_d = simulate(plant, exact(), sc)  # the Python loop, exact QP solver
    res_o = simulate(plant, make(), sc)  # the Python loop, default back end (OSQP)
    assert res_c.t.size == res_d.t.size == res_o.t.size >= 600
    np.testing.assert_array_equal(res_c.t, res_d.t)
    for res_p, tol in ((res_d, TOL_V), (res_o, TOL_OSQP_V)):
        assert float(np.max(np.abs(res_c.u - res_p.u))) <= tol
        assert float(np.max(np.abs(res_c.y - res_p.y))) <= tol
        u_unc_p = res_p.telemetry["u_unconstrained"]
        assert float(np.max(np.abs(res_c.telemetry["u_unconstrained"] - u_unc_p))) <= tol
        for key in ("qp_skipped", "fallback_used"):
            np.testing.assert_array_equal(res_c.telemetry[key], res_p.telemetry[key])
        if res_p is res_d:
            np.testing.assert_array_equal(
                res_c.telemetry["qp_status"], res_d.telemetry["qp_status"]
            )
        else:  # OSQP reports SOLVED_INACCURATE (2, usable) on 2 samples of up and down
            st_c, st_o = res_c.telemetry["qp_status"], res_o.telemetry["qp_status"]
            np.testing.assert_array_equal(st_c >= 3, st_o >= 3)
            assert set(st_o[st_c == 1.0]) <= {1.0, 2.0}
        # the failures counted as the Python loop counts them: only the bad samples
        bad = 6 if sc.name == "bad_reference" else 0
        assert qp_failures(res_c.telemetry) == qp_failures(res_p.telemetry) == bad
    # the plant states (SI: the pressure is of order 1e6 Pa) to the same relative accuracy
    np.testing.assert_allclose(res_c.x, res_d.x, rtol=1e-9, atol=1e-9)
    assert np.all((res_c.u >= 0.0) & (res_c.u <= 24.0))
    active = int(np.sum(res_d.telemetry["qp_skipped"] == 0.0))
    if case == "paper":
        assert active == 0
        return
    if case in ("paper", "fast"):  # here OSQP happens to be as exact as the C
        assert float(np.max(np.abs(res_c.u - res_o.u))) <= TOL_V
    # the QP was solved where the unconstrained law left the valve range (both ways on
    # the way up and down)
    qp = res_d.telemetry["qp_skipped"] == 0.0
    u_unc = res_d.telemetry["u_unconstrained"]
    assert np.any(qp & (u_unc > 24.0))
    if sc.name == "up_and_down":
        assert np.any(qp & (u_unc < 0.0))


@pytest.fixture
def fresh(tmp_path, monkeypatch):
    """An empty build cache and a process that has loaded no build yet."""
    monkeypatch.setenv("PAVEDESIGN_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.delenv("PAVEDESIGN_NO_COMPILE", raising=False)
    monkeypatch.setattr(compiled, "CACHE", compiled._Cache())
    assert compiled.cache_dir() == tmp_path / "cache" / "cdmpc_loop"
    return compiled.cache_dir()


def _fallback_records(caplog) -> list[logging.LogRecord]:
    return [r for r in caplog.records if "use the Python loop" in r.getMessage()]


@pytest.mark.parametrize("broken", ["compiler", "build"])
def test_without_compiler_the_python_loop_runs_and_says_so_once(
    broken, plant, fresh, monkeypatch, caplog
):
    """No compiler (the lookup fails) or a failed build: the same runs as the Python loop
    (they are the Python loop), and one message per process."""

    def no_compiler(cc=None):
        raise CodegenError("no C compiler found on PATH (looked for gcc, cc, clang)")

    def failed_build(*args, **kwargs):
        raise CodegenError("compilation failed (exit 1)")

    if broken == "compiler":
        monkeypatch.setattr(compiled, "find_compiler", no_compiler)
    else:
        monkeypatch.setattr(compiled, "compile_shared", failed_build)
    builds = compiled.build_count()
    sc = step_scenario(duration_s=3.0)
    caplog.set_level(logging.WARNING, logger="pavedesign.sim.compiled")
    for r_w in (1e-3, 1e-2):  # two designs, two calls: one message
        make = _controller(plant, {"dt": 0.01, "r_w": r_w}, {})
        assert compiled.compiled_loop(make()) is None
        res = run(make, sc, plants=[plant, plant], engine="compiled")
        assert res.engines == ("python", "python")
        ref = simulate(plant, make(), sc)
        # the fallback is that same Python loop on the same inputs: equal bit for bit
        for i in range(2):
            np.testing.assert_array_equal(res.u[i], ref.u)
            np.testing.assert_array_equal(res.y[i], ref.y)
            np.testing.assert_array_equal(res.telemetry["qp_status"][i], ref.telemetry["qp_status"])
    records = _fallback_records(caplog)
    assert len(records) == 1 and records[0].levelno == logging.WARNING
    reason = "no C compiler" if broken == "compiler" else "the build failed"
    assert reason in records[0].getMessage()
    assert compiled.build_count() == builds
    assert not list(fresh.glob("*/libpave_cdmpc_run.so"))


def test_one_build_serves_every_trial_of_one_shape(plant, fresh, monkeypatch, c_compiler):
    """Two tuning trials with different designs of one shape (same N and window; a, Np,
    r_w differ): one build.  Another N is another shape.  A new process loads the cached
    library.  The evaluations equal those of the Python loop."""
    ev = make_evaluator(StudyConfig("dmpc_constrained", duration_s=6.0, window_s=2.0))
    trials = [
        {"a": 0.5, "N": 5, "Np": 120, "r_w": 1e-3, "dt": 0.01, "window": 10},
        {"a": 0.3, "N": 5, "Np": 60, "r_w": 3e-3, "dt": 0.01, "window": 10},
    ]
    builds = compiled.build_count()
    evals = [ev.evaluate(p) for p in trials]
    assert compiled.build_count() - builds == 1
    assert len(list(fresh.glob("*/libpave_cdmpc_run.so"))) == 1
    assert evals[0].objectives != evals[1].objectives  # two different designs ran
    ev.evaluate({**trials[0], "N": 3})
    assert compiled.build_count() - builds == 2

    compiled.CACHE.loops.clear()  # as a new process: load from the cache
    compiled.CACHE.memo.clear()
    again = ev.evaluate(trials[1])
    assert compiled.build_count() - builds == 2
    assert dict(again.objectives) == dict(evals[1].objectives)

    monkeypatch.setenv("PAVEDESIGN_NO_COMPILE", "1")  # the Python loop
    for p, c in zip(trials, evals, strict=True):
        py = ev.evaluate(p)
        for name, value in c.objectives.items():
            # the Python loop solves with DAQP (exact): runs equal to about 3e-12 V (test
            # above), so the integrals agree far within 1e-9 relative
            assert value == pytest.approx(py.objectives[name], rel=1e-9, abs=1e-12)
        assert c.constraints == pytest.approx(dict(py.constraints), rel=1e-9, abs=1e-12)
        assert c.info["qp_active_share"] == py.info["qp_active_share"] > 0
    assert compiled.build_count() - builds == 2


@pytest.mark.parametrize(("case", "substeps"), [("paper", 10), ("fast_both_ways", 4)])
def test_compiled_runs_record_between_samples_as_python(case, substeps, plant, c_compiler):
    """With substeps the compiled run is recorded between its samples (pavedesign.sim.record)
    as the Python loop records it with the exact QP solver: every record of x, y, u and the
    QP telemetry held over the sample.  Tolerance: TOL_V, as on the samples (the QP answers
    agree to 3.4e-12 V; the plant models at dt and dt/substeps to rounding, 8e-12 t)."""
    design_kw, ctrl_kw, scenario = CASES[case]
    make = _controller(plant, design_kw, ctrl_kw)
    exact = _controller(plant, design_kw, {**ctrl_kw, "backend": "daqp"})
    sc = scenario()
    res_c = run(make, sc, plants=plant, substeps=substeps)
    res_d = simulate(plant, exact(), sc, substeps=substeps)
    assert res_c.engine == "compiled" and res_c.substeps == res_d.substeps == substeps
    np.testing.assert_array_equal(res_c.t, res_d.t)
    np.testing.assert_array_equal(res_c.r, res_d.r)
    np.testing.assert_array_equal(res_c.d, res_d.d)
    assert float(np.max(np.abs(res_c.u - res_d.u))) <= TOL_V
    assert float(np.max(np.abs(res_c.y - res_d.y))) <= TOL_V
    np.testing.assert_allclose(res_c.x, res_d.x, rtol=1e-9, atol=1e-9)
    for key in ("qp_skipped", "fallback_used", "qp_status"):
        np.testing.assert_array_equal(res_c.telemetry[key], res_d.telemetry[key])
    # between the samples the load moves: the record is not the samples held
    held = np.repeat(res_c.y[::substeps][:-1], substeps)
    assert float(np.max(np.abs(res_c.y[:-1] - held))) > 1e-3
