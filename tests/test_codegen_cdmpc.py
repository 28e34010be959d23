"""Generated C of the constrained DMPC (qrqp) against pavedesign.dmpc.ConstrainedDMPC."""

from __future__ import annotations

import io
import subprocess

import numpy as np
import pytest
from conftest import saturating_steps  # tests/ is on sys.path under pytest

from pavedesign.codegen.cdmpc import cdmpc_functions
from pavedesign.codegen.ctypes_api import CDmpc
from pavedesign.codegen.generate import generate_code
from pavedesign.dmpc import design_for_plant
from pavedesign.dmpc.constrained import ConstrainedDMPC
from pavedesign.dmpc.qp_problem import QPSolution, QPStatus
from pavedesign.errors import CodegenError
from pavedesign.loop import Measurement
from pavedesign.scenarios import Scenario
from pavedesign.sim import simulate

SOLVED, NON_FINITE, SOLVER_ERROR = 1, 7, 8


class FailingBackend:
    """A QP back end that always fails: ConstrainedDMPC then takes its fallback."""

    name = "failing"

    def setup(self, qp):
        pass

    def solve(self, p1, *, cold=False):
        return QPSolution(False, QPStatus.MAX_ITER, None)


def saturating_scenario(duration_s: float = 1000.0) -> Scenario:
    return saturating_steps(
        [
            (0.0, 0.5),
            (1.0, 4.0),
            (100.0, 9.0),
            (250.0, -0.5),
            (400.0, 6.0),
            (550.0, 1.0),
            (700.0, 7.5),
        ],
        pump=(600.0, 650.0),
        force=(300.0, 320.0),
        duration_s=duration_s,
        description="cdmpc saturation test",
    )


@pytest.fixture(scope="module")
def design(plant):
    return design_for_plant(plant)


@pytest.fixture(scope="module", params=["plain", "rate_hold"])
def case(request, generate_and_compile, design, plant):
    """Two configurations, each generated and compiled once: the default controller, and
    one with rate limits and the 'hold' fallback."""
    # both with the plant's signal limits: the plausibility guard (issue 20)
    if request.param == "plain":
        kw = {"limits": plant.signal_limits()}
    else:
        kw = {"du_min": -3.0, "du_max": 2.0, "fallback": "hold", "limits": plant.signal_limits()}
    ctrl = ConstrainedDMPC(design, 0.0, 24.0, **kw)
    res, lib = generate_and_compile(ctrl, saturating_scenario(), f"cdmpc_{request.param}")
    return request.param, kw, res, lib


def _inputs(rng, plant, n, garbage=False):
    x_0, x_1 = plant.steady_state(0.0), plant.steady_state(1.0)
    c = plant.linearize("load_t").C[0]
    for k in range(n):
        x = (x_0 + rng.uniform(-2.0, 26.0) * (x_1 - x_0)) * (1 + rng.normal(size=5) * 0.05)
        y = float(c @ x)
        r = float(rng.choice([rng.uniform(0.0, 8.0), 9.0, -1.0]))
        if rng.random() < 0.01:
            x = x.copy()
            x[rng.integers(5)] = np.nan
        elif rng.random() < 0.005:
            r = float("inf")
        elif garbage and rng.random() < 0.02:  # finite but implausible load (issue 20)
            y = float(rng.choice([1e308, -1e308, 20.0, -5.0]))
        yield k, x, y, r


def test_step_matches_python_on_1e4_random_inputs(case, plant, design):
    """C vs the Python controller with DAQP (exact active set) and with OSQP (default).

    Every step where the C solved: <= 1e-12 relative to max(|u|, 1 V) against DAQP (an
    exact active-set solver), and within OSQP's own accuracy (eps 1e-7; polishing makes
    it about 1e-10 V on most steps, not all) against the default OSQP back end.  Where
    every QP stage failed (status 8) the C took the fallback: it equals the Python
    controller whose solver failed.
    """
    name, kw, _, lib = case
    c = CDmpc(lib, prefix="pave_cdmpc", nc=ConstrainedDMPC(design, **kw).A.shape[0])
    daqp = ConstrainedDMPC(design, 0.0, 24.0, backend="qpsolvers:daqp", **kw)
    # OSQP (the Python default back end) is compared on the default configuration only
    osqp = ConstrainedDMPC(design, 0.0, 24.0, **kw) if name == "plain" else None
    failing = ConstrainedDMPC(design, 0.0, 24.0, backend=FailingBackend(), **kw)
    rng = np.random.default_rng(23)
    worst_daqp = worst_osqp = 0.0
    n_qp = n_fail = n_bad = 0

    def restart(x_prev, u_prev):
        m = None if x_prev is None else Measurement(0.0, x_prev, 0.0)
        for ctrl in (daqp, osqp):
            if ctrl is not None:
                ctrl.reset(m, u_prev)
        c.init(x_prev, u_prev)

    for k, x, y, r in _inputs(rng, plant, 10_000, garbage=True):
        if k % 100 == 0:
            restart(plant.steady_state(rng.uniform(0.0, 24.0)), rng.uniform(0.0, 24.0))
        x_prev, u_prev = daqp.x_prev, float(daqp.u_prev[0])
        u_d = daqp.step(x, y, r)
        u_o = osqp.step(x, y, r) if osqp is not None else u_d
        u_c = c.step(x, y, r)
        assert 0.0 <= u_c <= 24.0
        status = c.state.status
        assert c.guard()["bad_samples"] == daqp.guard.bad_samples
        if status == NON_FINITE:
            n_bad += 1
            assert daqp.status == QPStatus.NON_FINITE_INPUT and u_d == u_prev
            assert u_c == pytest.approx(u_d, rel=1e-12)  # held: the previous step's value
            continue
        if not c.state.skipped:
            n_qp += 1
        if status == SOLVER_ERROR:
            n_fail += 1
            # the Python controller whose solver fails, from the same state
            failing.reset(None if x_prev is None else Measurement(0.0, x_prev, 0.0), u_prev)
            assert u_c == pytest.approx(failing.step(x, y, r), rel=1e-13, abs=1e-13)
            restart(x, u_c)  # the Python controllers solved; resynchronise
            continue
        assert status == SOLVED
        worst_daqp = max(worst_daqp, abs(u_c - u_d) / max(abs(u_d), 1.0))
        worst_osqp = max(worst_osqp, abs(u_c - u_o))
        np.testing.assert_array_equal(c.xm_prev, x)
    assert worst_daqp <= 1e-12, worst_daqp
    assert worst_osqp <= 1e-6, worst_osqp
    assert n_qp > 2000 and n_bad > 50
    assert n_fail <= 0.005 * n_qp, (n_fail, n_qp)  # qrqp's measured failure rate ~0.1 %


def test_closed_loop_example_matches_simulate(case, plant, design):
    """The C example over 1e4 samples (24 V and 0 V held) against pavedesign.simulate."""
    name, kw, res, _ = case
    exe = res.build_example()
    out = subprocess.run([str(exe)], capture_output=True, text=True, check=True).stdout
    data = np.loadtxt(io.StringIO(out), delimiter=",", skiprows=1)
    sim = simulate(plant, ConstrainedDMPC(design, 0.0, 24.0, **kw), saturating_scenario())
    assert data.shape == (sim.t.size, 4) and data.shape[0] >= 10_000
    du = float(np.max(np.abs(data[:, 3] - sim.u)))
    # The Python loop solves with OSQP (eps 1e-7, polished): the bound of the random-input
    # test.  The limited references (issue 20) put the steady state at 24 V exactly, on
    # the valve bound, where the two solvers' weakly active row differs by ~1e-8 V.
    assert du <= 1e-6, du
    assert float(np.max(np.abs(data[:, 2] - sim.y))) <= 1e-6
    # exact: the C clamp returns the literal bound, printed with %.17g (round-trips)
    # the unreachable references are limited to the reachable range (issue 20), so the
    # loop runs close to both valve limits; print for the measured values
    print(
        f"u range {data[:, 3].min():.4g}..{data[:, 3].max():.4g} V, "
        f"{np.sum(data[:, 3] == 24.0)} at 24 V, {np.sum(data[:, 3] == 0.0)} at 0 V"
    )
    assert data[:, 3].max() >= 23.0 and data[:, 3].min() <= 1.0
    assert np.sum(sim.telemetry["qp_skipped"] == 0) > 20  # the QP really was solved


@pytest.mark.parametrize("kw", [{}, {"du_min": -3.0, "du_max": 2.0}, {"fallback": "hold"}])
def test_fallback_candidate_is_the_python_fallback(plant, design, kw):
    """What the C applies when every QP stage fails equals the Python controller whose
    solver failed (the unconstrained law, rate-limited; or hold)."""
    failing = ConstrainedDMPC(design, 0.0, 24.0, backend=FailingBackend(), **kw)
    pre = cdmpc_functions(ConstrainedDMPC(design, 0.0, 24.0, **kw))[0]
    rng = np.random.default_rng(8)
    n = 0
    for _, x, y, r in _inputs(rng, plant, 300):
        if not (np.all(np.isfinite(x)) and np.isfinite(r)):
            continue
        xp, up = plant.steady_state(rng.uniform(0, 24)), rng.uniform(0, 24)
        failing.reset(Measurement(0.0, xp, 0.0), up)
        u_py = failing.step(x, y, r)
        outs = [np.array(v, float).ravel() for v in pre(xp, up, x, y, r)]
        if outs[1][0] or failing.telemetry()["fallback_used"] == 0.0:
            continue  # the unconstrained optimum was feasible: no QP, no fallback
        n += 1
        u_fb = outs[3][0]
        assert min(max(u_fb, 0.0), 24.0) == pytest.approx(u_py, rel=1e-13, abs=1e-13)
    assert n > 50


def test_qp_functions_in_python_match_daqp(plant, design):
    """The CasADi pre/qp Functions themselves (before C) give the QP's optimum."""
    ctrl = ConstrainedDMPC(design, 0.0, 24.0, backend="qpsolvers:daqp")
    pre, qp, _, _ = cdmpc_functions(ctrl)
    rng = np.random.default_rng(4)
    checked = 0
    for _, x, y, r in _inputs(rng, plant, 400):
        if not (np.all(np.isfinite(x)) and np.isfinite(r)):
            continue
        xp, up = plant.steady_state(rng.uniform(0, 24)), rng.uniform(0, 24)
        ctrl.reset(Measurement(0.0, xp, 0.0), up)
        u_ref = ctrl.step(x, y, r)
        ok, feas, u_unc, _, g, lb, ub, _ = (
            np.array(v, float).ravel() for v in pre(xp, up, x, y, r)
        )
        assert ok[0] == 1.0
        if feas[0]:
            assert u_unc[0] == pytest.approx(u_ref, rel=1e-12, abs=1e-12)
            continue
        u_qp = float(qp(g, lb, ub, up, np.zeros(lb.size))[0])
        if qp.stats()["success"]:
            checked += 1
            assert min(max(u_qp, 0.0), 24.0) == pytest.approx(u_ref, rel=1e-12, abs=1e-12)
    assert checked > 100


def test_header_declares_status_and_api(case):
    _, _, res, lib = case
    with pytest.raises(CodegenError, match="pave_cdmpc_state has"):
        CDmpc(lib, prefix="pave_cdmpc", nc=3)
    h = res.controller.module.header.read_text(encoding="utf-8")
    assert "double pave_cdmpc_step(pave_cdmpc_state *s, const double xm[PAVE_CDMPC_NX]" in h
    assert "#define PAVE_CDMPC_SOLVER_ERROR 8" in h and "qrqp" in h
    assert "--constrained" in res.readme.read_text(encoding="utf-8")


def test_unsupported_settings_are_refused(plant, design, tmp_path):
    ctrl = ConstrainedDMPC(design, 0.0, 24.0, skip_inactive=False)
    with pytest.raises(CodegenError, match="skip_inactive"):
        generate_code(ctrl, tmp_path, plant=plant)
    ctrl = ConstrainedDMPC(design, 0.0, 24.0, y_max=7.0)
    with pytest.raises(CodegenError, match="soft output limits"):
        generate_code(ctrl, tmp_path, plant=plant)


def test_dense_active_set_solves_the_qp_steps_from_any_warm_start(case, plant, design):
    """The primary QP solver of the C step (the dense dual active set, stage 1) solves
    nearly every QP step on its own, exactly (<= 1e-12 against DAQP), also when the
    warm start in ``lam_prev`` is garbage (random signs and sizes on every other step:
    a wrong active set must only cost iterations, never the optimum)."""
    name, kw, _, lib = case
    nc = ConstrainedDMPC(design, **kw).A.shape[0]
    c = CDmpc(lib, prefix="pave_cdmpc", nc=nc)
    daqp = ConstrainedDMPC(design, 0.0, 24.0, backend="qpsolvers:daqp", **kw)
    rng = np.random.default_rng(31)
    worst, stages = 0.0, np.zeros(5, int)
    for k, x, y, r in _inputs(rng, plant, 3000):
        if k % 100 == 0:
            xp, up = plant.steady_state(rng.uniform(0.0, 24.0)), rng.uniform(0.0, 24.0)
            daqp.reset(Measurement(0.0, xp, 0.0), up)
            c.init(xp, up)
        if k % 2:
            for i in range(nc):
                c.state.lam_prev[i] = float(rng.choice([-1.0, 0.0, 1.0]) * rng.uniform(0, 5))
        u_d = daqp.step(x, y, r)
        u_c = c.step(x, y, r)
        assert 0.0 <= u_c <= 24.0
        if c.state.status != SOLVED or c.state.skipped:
            if c.state.status == SOLVER_ERROR:  # resynchronise after the fallback
                daqp.reset(Measurement(0.0, x, 0.0), u_c)
            continue
        stages[c.state.stage] += 1
        worst = max(worst, abs(u_c - u_d) / max(abs(u_d), 1.0))
        lam = np.array(c.state.lam_prev[:])
        assert np.count_nonzero(lam) <= design.N_total  # at most nz rows active
    assert worst <= 1e-12, worst
    assert stages[1] >= 1000, stages
    assert stages[1] >= 0.99 * stages.sum(), stages  # measured: 100 % / 99.99 %


def test_huge_finite_input_is_a_bad_sample_under_sanitizers(
    case, plant, design, sanitized_harness, cdmpc_variant_kw
):
    """Issue 20, Found 1: an input component of about 1e265 or more overflowed the QP data,
    the dense active set's multipliers became NaN, no row was dropped and idx[-1] was
    written (ASan: stack-buffer-underflow).  Now, built with ASan and UBSan (the first
    report aborts): such a sample is a bad sample, held like NaN, with the status and
    the output of the Python controller (the one rule INPUT_LIMIT), and the next normal
    sample is solved again.  The stream holds an input on which the C before the fix
    wrote idx[-1] (found by a random search under UBSan: r = 2.0064754552565756e306
    after an init at the 0 V equilibrium; this test failed there with "index -1 out of
    bounds") and one huge component (1e265 ... 1.8e308, or just above INPUT_LIMIT) in
    random places."""
    from pavedesign.dmpc.constrained import INPUT_LIMIT

    name, kw, _, _ = case
    variant = {"plain": "cdmpc", "rate_hold": "cdmpc_rate_hold"}[name]
    assert {**cdmpc_variant_kw[variant], "limits": plant.signal_limits()} == kw
    _, exe = sanitized_harness(variant)  # the fuzz harness of tools/, replay mode
    py = ConstrainedDMPC(design, 0.0, 24.0, backend="qpsolvers:daqp", **kw)
    x_0, x_24 = plant.steady_state(0.0), plant.steady_state(24.0)
    c = plant.linearize("load_t").C[0]
    rng = np.random.default_rng(20)
    lines, expected = [], []
    just_above = float(np.nextafter(INPUT_LIMIT, np.inf))
    huge = [1e265, -1e265, 1e300, 1.7976931348623157e308, just_above, INPUT_LIMIT]
    for u0 in (0.0, 6.0, 13.154904923956007, 24.0):  # the input that broke the old C
        lines.append(f"i {u0!r} nan 1 " + " ".join(repr(float(v)) for v in x_0))
        py.reset(Measurement(0.0, x_0, 0.0), u0)
        for x, y, r in ((x_0, 1.0, 2.0064754552565756e306), (x_0, c @ x_0, 4.0)):
            prev = float(u0) if lines[-1].startswith("i") else None  # None: the last step's u
            expected.append((py.step(x, y, r), int(py.status), prev))
            lines.append("s 1 " + " ".join(repr(float(v)) for v in (*x, y, r)))
    for _ in range(60):
        u0 = float(rng.uniform(0.0, 24.0))
        lines.append(f"i {u0!r} nan 0")
        py.reset(None, u0)
        for k in range(6):
            x = x_0 + rng.uniform(-0.5, 1.5) * (x_24 - x_0)
            y, r = float(c @ x), float(rng.choice([4.0, 9.0, -1.0]))
            if k in (2, 3):  # one huge component: a state, y (so y - r) or r
                v = float(rng.choice(huge)) * float(rng.choice([-1.0, 1.0]))
                where = int(rng.integers(x.size + 2))
                if where < x.size:
                    x = x.copy()
                    x[where] = v
                elif where == x.size:
                    y = v
                else:
                    r = v
            prev = float(u0) if lines[-1].startswith("i") else None  # None: the last step's u
            expected.append((py.step(x, y, r), int(py.status), prev))
            lines.append("s 1 " + " ".join(repr(float(v)) for v in (*x, y, r)))
    run = subprocess.run(
        [str(exe), "replay"],
        input="\n".join(lines) + "\n",
        capture_output=True,
        text=True,
        check=False,
    )
    assert run.returncode == 0 and run.stderr == "", run.stderr[-3000:]
    out = np.loadtxt(io.StringIO(run.stdout)).reshape(-1, 2)
    assert out.shape[0] == len(expected)
    u_py = np.array([e[0] for e in expected])
    st_py = np.array([e[1] for e in expected])
    assert np.all(np.isfinite(out[:, 0])) and np.all((out[:, 0] >= 0.0) & (out[:, 0] <= 24.0))
    np.testing.assert_array_equal(out[:, 1], st_py)  # same bad samples on both sides
    bad = st_py == NON_FINITE
    # exactly INPUT_LIMIT is accepted (abs(v) <= limit) by the overflow guard; the huge
    # ones above it are bad, and so is every load outside the sensor's plausible range
    # (the plausibility guard, issue 20): at least the 104 huge injections, at most the
    # whole stream
    assert 104 <= bad.sum() < len(expected), bad.sum()
    # a bad sample holds u(k-1) exactly (the clamped u0 after an init); elsewhere
    # the exact QP optimum: 1e-12 relative, the tolerance of the random-input test above
    held = [out[i - 1, 0] if e[2] is None else e[2] for i, e in enumerate(expected)]
    np.testing.assert_array_equal(out[bad, 0], np.array(held)[bad])
    assert float(np.max(np.abs(out[:, 0] - u_py) / np.maximum(np.abs(u_py), 1.0))) <= 1e-12
