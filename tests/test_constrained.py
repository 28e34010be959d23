import dataclasses
import math

import numpy as np
import pytest
import qpsolvers
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pavedesign.dmpc import (
    ConstrainedDMPC,
    ConstrainedQP,
    ConstrainedSettings,
    DMPCController,
    OSQPBackend,
    QPSettings,
    QPSolution,
    QpsolversBackend,
    QPStatus,
    design_for_plant,
)
from pavedesign.dmpc.constrained import INPUT_LIMIT
from pavedesign.dmpc.qp_problem import OSQP_INFTY
from pavedesign.errors import SettingsError
from pavedesign.loop import Measurement, as_loop_controller

HYP = settings(
    max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)


@pytest.fixture(scope="module")
def designs(plant):
    """Paper design (constraints rarely active) and a fast aggressive one (often active)."""
    out = {}
    for key, dt, r_w in (("paper", 0.1, 1.0), ("fast", 0.01, 1e-3)):
        d = design_for_plant(plant, dt=dt, r_w=r_w)
        sd = plant.linearize("load_t").discretize(dt, warn=False)
        out[key] = (d, sd)
    return out


def kkt_residuals(ctrl):
    """Stationarity, primal feasibility, complementarity of the last QP (numpy only)."""
    rec = ctrl.last_qp
    P, A = ctrl.P, ctrl.A
    z, y = rec.z, rec.y
    Az = A @ z
    stat = np.max(np.abs(P @ z + rec.q + A.T @ y))
    prim = max(0.0, np.max(rec.lb - Az), np.max(Az - rec.ub))
    gap_u = np.where(y > 0, y * (rec.ub - Az), 0.0)
    gap_l = np.where(y < 0, -y * (Az - rec.lb), 0.0)
    comp = max(np.max(np.abs(gap_u)), np.max(np.abs(gap_l)))
    return stat, prim, comp


def random_point(plant, sd, u_prev, u_before, dq, fd):
    """x_m(k-1) in equilibrium at u_before, then one sample with u_prev and a disturbance."""
    x_prev = plant.steady_state(u_before)
    d = plant.nominal_disturbance + np.array([dq, fd])
    x = sd.A @ x_prev + sd.B[:, 0] * u_prev + sd.E @ d
    return x_prev, x, float(sd.C[0] @ x)


point = st.fixed_dictionaries(
    {
        "u_prev": st.floats(0.0, 24.0),
        "u_before": st.floats(0.0, 24.0),
        "r": st.floats(0.0, 8.0),
        "dq": st.floats(-2e-5, 2e-5),
        "fd": st.floats(-5e3, 5e3),
        "key": st.sampled_from(["paper", "fast"]),
        "skip": st.booleans(),
    }
)


@HYP
@given(pt=point)
def test_u_in_range_and_kkt_hold(plant, designs, pt):
    d, sd = designs[pt["key"]]
    ctrl = ConstrainedDMPC(d, skip_inactive=pt["skip"])
    x_prev, x, y = random_point(plant, sd, pt["u_prev"], pt["u_before"], pt["dq"], pt["fd"])
    ctrl.reset(Measurement(0.0, x_prev, y), pt["u_prev"])
    u = ctrl.step(x, y, pt["r"])
    assert math.isfinite(u) and 0.0 <= u <= 24.0
    assert ctrl.status in (QPStatus.SOLVED, QPStatus.SOLVED_INACCURATE)
    stat, prim, comp = kkt_residuals(ctrl)
    scale = 1.0 + np.max(np.abs(ctrl.last_qp.q))
    assert stat < 1e-5 * scale and prim < 1e-5 and comp < 1e-5 * scale
    # the applied input is the QP's: u(k-1) + L(0)^T eta, up to the final clamp
    eta = ctrl.last_qp.z[: d.N_total]
    assert u == pytest.approx(np.clip(pt["u_prev"] + d.L0 @ eta, 0.0, 24.0), abs=1e-9)


@HYP
@given(pt=point)
def test_qp_optimum_matches_an_independent_solver(plant, designs, pt):
    d, sd = designs[pt["key"]]
    a = ConstrainedDMPC(d, skip_inactive=False)
    b = ConstrainedDMPC(d, skip_inactive=False, backend=QpsolversBackend("daqp"))
    x_prev, x, y = random_point(plant, sd, pt["u_prev"], pt["u_before"], pt["dq"], pt["fd"])
    for c in (a, b):
        c.reset(Measurement(0.0, x_prev, y), pt["u_prev"])
    ua, ub = a.step(x, y, pt["r"]), b.step(x, y, pt["r"])
    assert b.status == QPStatus.SOLVED
    assert ua == pytest.approx(ub, abs=1e-5)


@HYP
@given(
    u_prev=st.floats(4.0, 20.0),
    dr=st.floats(-0.2, 0.2),
    skip=st.booleans(),
)
def test_inactive_constraints_give_the_unconstrained_law(plant, designs, u_prev, dr, skip):
    d, _ = designs["paper"]
    x = plant.steady_state(u_prev)
    y = plant.output("load_t", x)
    free = DMPCController(d)
    ctrl = ConstrainedDMPC(d, skip_inactive=skip)
    for c in (free, ctrl):
        c.reset(Measurement(0.0, x, y), u_prev)
    u_free = free.step(x, y, y + dr)
    u = ctrl.step(x, y, y + dr)
    assert 0.0 < u_free < 24.0
    assert abs(u - u_free) < 1e-6
    assert ctrl.telemetry()["qp_skipped"] == float(skip)


BAD = [
    QPStatus.MAX_ITER,
    QPStatus.PRIMAL_INFEASIBLE,
    QPStatus.DUAL_INFEASIBLE,
    QPStatus.TIME_LIMIT,
    QPStatus.SOLVER_ERROR,
    "nan_solution",
    "raises",
    "not_a_result",
]


class FakeBackend:
    """Returns a chosen bad outcome; counts the cold starts it is asked for."""

    name = "fake"

    def __init__(self, outcome):
        self.outcome = outcome
        self.colds = []

    def setup(self, qp):
        self.nz, self.nc = qp.n_var, qp.n_con

    def solve(self, p1, *, cold=False):
        self.colds.append(cold)
        if self.outcome == "raises":
            raise RuntimeError("injected")
        if self.outcome == "not_a_result":
            return "garbage"
        if self.outcome == "nan_solution":
            return QPSolution(True, QPStatus.SOLVED, np.full(self.nz, np.nan), np.zeros(self.nc))
        return QPSolution(False, self.outcome, np.zeros(self.nz), np.zeros(self.nc), iterations=7)


@pytest.mark.parametrize("outcome", BAD)
@pytest.mark.parametrize("fallback", ["unconstrained", "hold"])
def test_solver_failure_takes_the_fallback(plant, designs, outcome, fallback):
    d, sd = designs["fast"]
    fake = FakeBackend(outcome)
    ctrl = ConstrainedDMPC(d, backend=fake, fallback=fallback)
    u0 = plant.voltage_for_load(0.5)
    x = plant.steady_state(u0)
    ctrl.reset(Measurement(0.0, x, 0.5), u0)
    u = ctrl.step(x, 0.5, 4.0)  # the unconstrained law asks for > 24 V: QP needed
    tele = ctrl.telemetry()
    assert tele["fallback_used"] == 1.0 and ctrl.fallback_count == 1
    expected_status = outcome if isinstance(outcome, QPStatus) else QPStatus.SOLVER_ERROR
    assert ctrl.status == expected_status and tele["qp_status"] == float(expected_status)
    assert tele["u_unconstrained"] > 24.0
    if fallback == "unconstrained":
        assert u == 24.0 and tele["clamp_used"] == 1.0  # exact: the clamp's literal bound
    else:
        assert u == u0  # exact: "hold" returns the stored u(k-1) itself
    ctrl.step(x, 0.5, 4.0)
    assert fake.colds == [True, True]  # no warm start from a failed solve


@pytest.mark.parametrize(
    "bad",
    [
        "x", "y", "r", "inf", "shape", "text", "huge_x", "huge_y", "huge_r", "above_limit",
        "above_limit_x",
    ],
)  # fmt: skip
def test_non_finite_input_holds_and_does_not_corrupt_warm_start(plant, designs, bad):
    """NaN, inf, garbage, and a huge finite component (beyond INPUT_LIMIT, issue 20: about
    1e265 broke the generated C) are a bad sample: hold, no QP, warm start dropped."""
    d, sd = designs["fast"]
    ctrl = ConstrainedDMPC(d, skip_inactive=False)
    u0 = plant.voltage_for_load(0.5)
    x = plant.steady_state(u0)
    ctrl.reset(Measurement(0.0, x, 0.5), u0)
    for _ in range(5):  # build up a warm start and an adapted rho
        u = ctrl.step(x, 0.5, 4.0)
        y = float(sd.C[0] @ x)
        x = sd.A @ x + sd.B[:, 0] * u + sd.E @ plant.nominal_disturbance
    y = float(sd.C[0] @ x)
    args = [x.copy(), y, 4.0]
    if bad == "x":
        args[0][1] = np.nan
    elif bad == "y":
        args[1] = np.nan
    elif bad == "r":
        args[2] = np.nan
    elif bad == "inf":
        args[0][4] = np.inf
    elif bad == "shape":
        args[0] = x[:2]
    elif bad == "huge_x":
        args[0][4] = 1e265
    elif bad == "huge_y":
        args[1] = -1e300
    elif bad == "huge_r":
        args[2] = 1.7976931348623157e308
    elif bad == "above_limit":
        args[2] = float(np.nextafter(INPUT_LIMIT, np.inf))
    elif bad == "above_limit_x":  # one state component just beyond the limit
        args[0][3] = -float(np.nextafter(INPUT_LIMIT, np.inf))
    else:
        args[1] = "abc"
    u_prev = ctrl.u_prev[0]
    assert ctrl.step(*args) == u_prev  # exact: a bad input holds the stored u(k-1)
    assert ctrl.status == QPStatus.NON_FINITE_INPUT
    assert ctrl.telemetry()["fallback_used"] == 1.0
    fresh = ConstrainedDMPC(d, skip_inactive=False)
    fresh.reset(Measurement(0.0, ctrl.x_prev, y), u_prev)
    # The warm-started solve and the cold one are both certified exact (KKT residuals below
    # 1e-8, see test_osqp_solution_is_certified_exact) but need not share their last bits:
    # 1e-8 V.  A corrupted warm start or x_prev gives NaN or a volt-sized error.
    assert ctrl.step(x, y, 4.0) == pytest.approx(fresh.step(x, y, 4.0), abs=1e-8)


def test_closed_loop_never_leaves_the_valve_range(plant, designs):
    d, sd = designs["fast"]
    free = DMPCController(d)
    ctrl = ConstrainedDMPC(d)
    loop = as_loop_controller(ctrl)
    assert (ctrl.name, ctrl.feedback, loop.dt) == ("dmpc_constrained", "state", 0.01)
    u0 = plant.voltage_for_load(0.5)
    x = plant.steady_state(u0)
    loop.reset(Measurement(0.0, x, 0.5), u0)
    free.reset(Measurement(0.0, x, 0.5), u0)
    assert free.step(x, 0.5, 4.0) > 24.0  # the unconstrained law would saturate
    us, ys = [], []
    for k in range(1500):
        y = float(sd.C[0] @ x)
        r = 4.0 if k < 1000 else 0.5
        u = loop.step(Measurement(k * 0.01, x, y), r)
        us.append(u)
        ys.append(y)
        x = sd.A @ x + sd.B[:, 0] * u + sd.E @ plant.nominal_disturbance
    tele = loop.telemetry()
    assert set(tele) >= {"qp_status", "qp_iterations", "clamp_used", "fallback_used"}
    # The final clamp is exact arithmetic (min/max), so the range holds with no tolerance.
    assert min(us) >= 0.0 and max(us) <= 24.0
    # Reaching the lower limit is a solver answer: OSQP's polished optimum or the clamp can
    # land a few ulps above 0 V (8.2e-16 V was seen on another CPU).  1e-9 V is six orders
    # below the valve's resolution and far above rounding, so "reached" means within 1e-9 V.
    assert max(us) > 20.0 and min(us) <= 1e-9  # the limits were reached and respected
    assert abs(ys[999] - 4.0) < 1e-3 and abs(ys[-1] - 0.5) < 1e-3
    assert ctrl.fallback_count == 0


def test_rate_limit(plant, designs):
    d, sd = designs["fast"]
    ctrl = ConstrainedDMPC(d, du_min=-0.5, du_max=0.5)
    u0 = plant.voltage_for_load(0.5)
    x = plant.steady_state(u0)
    ctrl.reset(Measurement(0.0, x, 0.5), u0)
    u_prev = u0
    for _ in range(200):
        u = ctrl.step(x, float(sd.C[0] @ x), 4.0)
        assert abs(u - u_prev) <= 0.5 + 1e-6 and 0.0 <= u <= 24.0
        u_prev = u
        x = sd.A @ x + sd.B[:, 0] * u + sd.E @ plant.nominal_disturbance
    assert ctrl.fallback_count == 0


def run_soft(plant, sd, ctrl, n=400):
    u0 = plant.voltage_for_load(0.5)
    x = plant.steady_state(u0)
    ctrl.reset(Measurement(0.0, x, 0.5), u0)
    ys, us, slacks = [], [], []
    for _ in range(n):
        y = float(sd.C[0] @ x)
        u = ctrl.step(x, y, 4.0)
        ys.append(y)
        us.append(u)
        slacks.append(ctrl.telemetry()["slack"])
        rec = ctrl.last_qp
        if ctrl.status.usable and not rec.skipped:
            Az = ctrl.A @ rec.z
            assert np.all(Az <= rec.ub + 1e-6) and np.all(Az >= rec.lb - 1e-6)
        x = sd.A @ x + sd.B[:, 0] * u + sd.E @ plant.nominal_disturbance
    return np.array(ys), np.array(us), np.array(slacks)


def test_soft_output_limit_slack_zero_when_feasible(plant, designs):
    """Exact penalty: the hard problem is feasible along the run, so the slack stays 0."""
    d, sd = designs["fast"]
    ys_free, _, _ = run_soft(plant, sd, ConstrainedDMPC(d))
    assert ys_free.max() > 4.3  # without the output limit the aggressive design overshoots
    soft = ConstrainedDMPC(d, y_max=4.05, backend=QpsolversBackend("daqp"))
    ys, us, slacks = run_soft(plant, sd, soft)
    assert soft.fallback_count == 0
    assert slacks.max() < 1e-9
    assert ys.max() <= 4.05 + 1e-6 and abs(ys[-1] - 4.0) < 1e-3
    assert us.min() >= 0.0 and us.max() <= 24.0


def test_soft_output_limit_with_osqp_keeps_the_guarantees(plant, designs):
    """OSQP converges slowly on the soft-output QP (docs/dmpc.md); u stays admissible."""
    d, sd = designs["fast"]
    ctrl = ConstrainedDMPC(d, y_max=4.05)
    ys, us, _ = run_soft(plant, sd, ctrl, n=150)
    assert us.min() >= 0.0 and us.max() <= 24.0 and np.all(np.isfinite(us))
    assert ctrl.telemetry()["fallback_count"] == ctrl.fallback_count


def test_soft_output_limit_infeasible_uses_slack(plant, designs):
    d, sd = designs["fast"]
    u_hi = plant.voltage_for_load(5.0)
    x = plant.steady_state(u_hi)
    # the load cannot drop from 5 t to 3 t within 0.01 s: hard problem infeasible
    ctrl = ConstrainedDMPC(d, y_max=3.0, backend=QpsolversBackend("daqp"))
    ctrl.reset(Measurement(0.0, x, 5.0), u_hi)
    u = ctrl.step(x, 5.0, 2.9)
    assert ctrl.status in (QPStatus.SOLVED, QPStatus.SOLVED_INACCURATE)
    assert ctrl.telemetry()["slack"] > 0.1 and 0.0 <= u <= 24.0


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"u_min": 24.0, "u_max": 0.0}, "u_min"),
        ({"u_min": 5.0, "u_max": 5.0}, "u_min"),
        ({"window": 0}, "window"),
        ({"window": 2.5}, "window"),
        ({"du_min": 0.1}, "du_min"),
        ({"y_min": 3.0, "y_max": 2.0}, "y_min"),
        ({"output_penalty": 0.0}, "output_penalty"),
        ({"backend": "cplex"}, "backend"),
        ({"backend": object()}, "backend"),
        ({"fallback": "panic"}, "fallback"),
    ],
)
def test_bad_settings_raise(designs, kwargs, match):
    with pytest.raises(SettingsError, match=match):
        ConstrainedDMPC(designs["paper"][0], **kwargs)


def test_non_positive_r_w_raises(designs):
    bad = dataclasses.replace(designs["paper"][0], r_w_i=(0.0,))
    with pytest.raises(SettingsError, match="r_w"):
        ConstrainedDMPC(bad)


def test_reset_checks_u0(designs, plant):
    ctrl = ConstrainedDMPC(designs["paper"][0])
    with pytest.raises(SettingsError, match="outside"):
        ctrl.reset(None, 30.0)
    with pytest.raises(SettingsError, match="finite"):
        ctrl.reset(None, math.nan)


# ------------------------------------------------ OSQP path: certificate, preconditioning


def daqp_u(d, ctrl, u_prev):
    """u(k) = u(k-1) + L(0)^T eta of the last step's QP solved by DAQP (from last_qp)."""
    rec = ctrl.last_qp
    up, lo = np.abs(rec.ub) < 1e30, np.abs(rec.lb) < 1e30
    G = np.vstack([ctrl.A[up], -ctrl.A[lo]])
    h = np.concatenate([rec.ub[up], -rec.lb[lo]])
    z = qpsolvers.solve_qp(np.array(ctrl.P), rec.q, G, h, solver="daqp")
    return u_prev + float(d.L0 @ z[: d.N_total])


def active_run(plant, sd, ctrl, n=300, seed=0):
    """Closed loop with a new reference every 0.5 s (0.3-7.5 t): limits often active."""
    rng = np.random.default_rng(seed)
    refs = np.repeat(rng.uniform(0.3, 7.5, size=n // 50 + 1), 50)
    u0 = plant.voltage_for_load(0.5)
    x = plant.steady_state(u0)
    ctrl.reset(Measurement(0.0, x, 0.5), u0)
    out = []
    for k in range(n):
        y = float(sd.C[0] @ x)
        u = ctrl.step(x, y, refs[k])
        out.append((u, ctrl.telemetry(), ctrl.last_qp))
        x = sd.A @ x + sd.B[:, 0] * u + sd.E @ plant.nominal_disturbance
    return out


@HYP
@given(pt=point)
def test_osqp_solution_is_certified_exact(plant, designs, pt):
    """SOLVED from OSQP means the KKT certificate passed: u equals DAQP's to 1e-8 V."""
    d, sd = designs[pt["key"]]
    ctrl = ConstrainedDMPC(d, skip_inactive=pt["skip"])
    x_prev, x, y = random_point(plant, sd, pt["u_prev"], pt["u_before"], pt["dq"], pt["fd"])
    ctrl.reset(Measurement(0.0, x_prev, y), pt["u_prev"])
    u = ctrl.step(x, y, pt["r"])
    rec, tele = ctrl.last_qp, ctrl.telemetry()
    assert rec.certified == (ctrl.status == QPStatus.SOLVED)
    assert tele["qp_certified"] == float(rec.certified)
    if rec.certified:
        stat, prim, comp = kkt_residuals(ctrl)
        scale = 1.0 + np.max(np.abs(rec.q))
        assert stat < 1e-8 * scale and prim < 1e-9 and comp < 1e-8 * scale
        assert abs(np.clip(pt["u_prev"] + d.L0 @ rec.z[: d.N_total], 0, 24) - u) < 1e-12
        assert abs(u - np.clip(daqp_u(d, ctrl, pt["u_prev"]), 0.0, 24.0)) < 1e-8


def test_wrong_polish_is_caught_by_the_certificate(plant, designs):
    """Stage 1 at eps 0.5 stops after 5 ADMM iterations; its polish fails or (OSQP 1.x) is
    reported successful on a wrong active set (residuals ~0.5).  The certificate reads the
    residuals, not OSQP's polish verdict: every loose stage-1 answer goes to stage 2, which
    finds the optimum, and every applied u equals DAQP's."""
    d, sd = designs["fast"]
    ctrl = ConstrainedDMPC(d, settings=QPSettings(eps_abs=0.5, eps_rel=0.5))
    ws, backend = ctrl.backend._osqp, ctrl.backend
    log = []

    class Recording:  # the osqp.OSQP workspace, logging the stage and residual of a solve
        def __getattr__(self, k):
            return getattr(ws, k)

        def solve(self, **kw):
            res = ws.solve(**kw)
            log.append((backend._mode, max(res.info.prim_res, res.info.dual_res)))
            return res

    backend._osqp = Recording()
    n_active = 0
    for _u, tele, rec in active_run(plant, sd, ctrl, n=400):
        if tele["qp_skipped"] == 0.0:
            n_active += 1
            assert rec.certified and tele["qp_status"] == float(QPStatus.SOLVED)
    stage1 = [res for mode, res in log if mode == "fast"]
    loose = [res for res in stage1 if res > 1e-3]  # wrong answers, whatever the polish said
    assert len(loose) >= 1  # the certificate had work to do
    # refined: every loose stage-1 answer, and none that met the unscaled certificate
    exact_tol = QPSettings().exact_tol
    assert len(loose) <= backend.refine_count <= sum(res > exact_tol for res in stage1)
    # (OSQP 1.1 calls 2 of the 10 loose answers of this run "polished": they are refined
    # like the others, since the certificate never reads status_polish)
    assert backend.uncertified_count == 0 and ctrl.fallback_count == 0
    # the same run with default settings gives the same inputs (both exact)
    ref = ConstrainedDMPC(d)
    for (ua, ta, _), (ub, tb, _) in zip(
        active_run(plant, sd, ctrl, n=400), active_run(plant, sd, ref, n=400), strict=True
    ):
        assert abs(ua - ub) < 1e-8 and ta["qp_certified"] == tb["qp_certified"] == 1.0
    assert n_active >= 10


def test_uncertified_solution_is_reported_inaccurate(plant, designs):
    """A solution whose residuals fail the certificate is applied as SOLVED_INACCURATE."""
    d, sd = designs["fast"]
    strict = ConstrainedDMPC(d, settings=QPSettings(exact_tol=1e-300))
    u0 = plant.voltage_for_load(0.5)
    x = plant.steady_state(u0)
    strict.reset(Measurement(0.0, x, 0.5), u0)
    u = strict.step(x, 0.5, 4.0)  # the unconstrained law asks for > 24 V
    tele = strict.telemetry()
    assert strict.status == QPStatus.SOLVED_INACCURATE
    assert tele["qp_status"] == 2.0 and tele["qp_certified"] == 0.0
    assert tele["fallback_used"] == 0.0 and not strict.last_qp.certified
    assert strict.backend.refine_count == 1 and strict.backend.uncertified_count == 1
    assert abs(u - np.clip(daqp_u(d, strict, u0), 0.0, 24.0)) < 1e-5 and 0.0 <= u <= 24.0


def test_osqp_never_prints(plant, designs, capsys):
    """OSQP prints "no active set detected" when it polishes an iterate without one; the
    equality row of the workspace prevents it (skip_inactive=False sends feasible QPs)."""
    d, sd = designs["fast"]
    for skip in (False, True):
        active_run(plant, sd, ConstrainedDMPC(d, skip_inactive=skip), n=300)
    assert capsys.readouterr().out == ""


def test_skip_false_feasible_qp_is_certified_unconstrained_law(plant, designs):
    d, _ = designs["paper"]
    x = plant.steady_state(8.0)
    y = plant.output("load_t", x)
    free = DMPCController(d)
    ctrl = ConstrainedDMPC(d, skip_inactive=False)
    for c in (free, ctrl):
        c.reset(Measurement(0.0, x, y), 8.0)
    u_free, u = free.step(x, y, y + 0.1), ctrl.step(x, y, y + 0.1)
    tele = ctrl.telemetry()
    assert tele["qp_skipped"] == 0.0 and tele["qp_certified"] == 1.0
    assert abs(u - u_free) < 1e-9
    assert np.max(np.abs(ctrl.last_qp.y)) < 1e-9  # no active constraint


class Delegating:
    """A foreign back end that hands every call to an OSQPBackend (the protocol only)."""

    name = "osqp-delegating"

    def __init__(self, **kw):
        self.inner = OSQPBackend(**kw)

    def setup(self, qp):
        self.inner.setup(qp)

    def solve(self, p1, *, cold=False):
        return self.inner.solve(p1, cold=cold)


def test_a_foreign_backend_gives_the_same_inputs(plant, designs):
    """An OSQPBackend behind a foreign object (the protocol alone, no special case in the
    controller) gives the same inputs, statuses and solutions bit for bit."""
    d, sd = designs["fast"]
    own, other = ConstrainedDMPC(d), ConstrainedDMPC(d, backend=Delegating())
    n_active = 0
    for (ua, ta, ra), (ub, tb, rb) in zip(
        active_run(plant, sd, own, n=250), active_run(plant, sd, other, n=250), strict=True
    ):
        assert ua == ub and ta == tb
        if not ra.skipped:
            n_active += 1
            assert np.array_equal(ra.z, rb.z) and np.array_equal(ra.y, rb.y)
    assert n_active >= 10


def test_valve_limits_default_to_the_design(plant):
    """ConstrainedDMPC(design) takes design.valve_range; explicit limits win."""
    d = design_for_plant(plant, dt=0.1, r_w=1.0)
    narrow = dataclasses.replace(d, valve_range=(2.0, 10.0))
    c = ConstrainedDMPC(narrow)
    assert (c.u_min[0], c.u_max[0]) == (2.0, 10.0)
    assert np.max(c.qp.u_map[:10, -1]) == 10.0 and np.min(c.qp.l_map[:10, -1]) == 2.0
    assert ConstrainedDMPC(narrow, 1.0, 12.0).u_max[0] == 12.0
    c.reset(None, 5.0)
    for _ in range(50):  # a reference far above what 10 V reaches: the limit holds
        u = c.step(plant.steady_state(5.0), 0.5, 50.0)
        assert 2.0 <= u <= 10.0
    with pytest.raises(SettingsError, match="outside"):
        c.reset(None, 11.0)


def test_preconditioning_off_gives_the_same_optimum(plant, designs):
    d, sd = designs["fast"]
    a = ConstrainedDMPC(d)
    b = ConstrainedDMPC(d, settings=QPSettings(precondition=False))
    assert np.allclose(b.backend.R, np.eye(d.N_total)) and np.all(b.backend.row_scale == 1)
    n_active = 0
    for (ua, ta, _), (ub, tb, _) in zip(
        active_run(plant, sd, a, n=200), active_run(plant, sd, b, n=200), strict=True
    ):
        assert ta["qp_certified"] == 1.0
        if tb["qp_skipped"] == 0.0:
            n_active += 1
        if tb["qp_certified"] == 1.0:
            assert abs(ua - ub) < 1e-8
        else:  # not certified: ADMM at eps_refine on the unpreconditioned QP
            assert tb["qp_status"] == float(QPStatus.SOLVED_INACCURATE) and abs(ua - ub) < 1e-3
    assert n_active >= 10


def constant_qp(P, A, q, lb, ub):
    """A ConstrainedQP whose data do not depend on the parameters (p1 = [1])."""
    col = lambda v: np.asarray(v, float)[:, None]  # noqa: E731
    n = P.shape[0]
    return ConstrainedQP(
        P=P, A=A, q_map=col(q), l_map=col(lb), u_map=col(ub), z_free_map=np.zeros((n, 1)),
        du_free_map=np.zeros((1, 1)), du_of_z=np.zeros((1, n)), n_eta=n,
    )  # fmt: skip


def test_osqp_backend_known_answer_and_psd_hessian():
    """min x0^2/2 - x0 - x1, x0 <= 0.5, 2 x1 <= 4: x = (0.5, 2), y = (0.5, 0.5, 0).

    P is only semidefinite: no Cholesky factor, the row scaling alone is applied."""
    P = np.diag([1.0, 0.0])
    A = np.array([[1.0, 0.0], [0.0, 2.0], [1.0, 1.0]])
    q = np.array([-1.0, -1.0])
    lb = np.array([-OSQP_INFTY, -OSQP_INFTY, -OSQP_INFTY])
    ub = np.array([0.5, 4.0, OSQP_INFTY])
    be = OSQPBackend()
    be.setup(constant_qp(P, A, q, lb, ub))
    assert np.allclose(be.R, np.eye(2))  # PSD: not factorised
    np.testing.assert_allclose(be.row_scale, [1.0, 0.5, 1 / np.sqrt(2.0)])
    res = be.solve(np.ones(1), cold=True)
    assert res.found and res.status == QPStatus.SOLVED and res.certified
    np.testing.assert_allclose(res.x, [0.5, 2.0], atol=1e-10)
    # KKT: P x + q + A^T y = 0 with y >= 0 on the two active upper bounds
    np.testing.assert_allclose(P @ res.x + q + A.T @ res.y, 0.0, atol=1e-10)
    np.testing.assert_allclose(res.y, [0.5, 0.5, 0.0], atol=1e-10)
    assert res.primal_residual <= 1e-9 and res.dual_residual <= 1e-9  # the certificate's
    for name in ("y", "x", "found"):
        with pytest.raises(dataclasses.FrozenInstanceError):
            setattr(res, name, None)
    # positive definite P: the workspace sees the identity Hessian
    be2 = OSQPBackend()
    P2 = np.array([[4.0, 1.0], [1.0, 3.0]])
    be2.setup(constant_qp(P2, A, q, lb, ub))
    np.testing.assert_allclose(be2.R.T @ be2.R, P2, atol=1e-12)
    res2 = be2.solve(np.ones(1), cold=True)
    ref = qpsolvers.solve_qp(P2, q, A[:2], ub[:2], solver="daqp")
    assert res2.certified
    np.testing.assert_allclose(res2.x, ref, atol=1e-10)
    # the qpsolvers back end on the same QP: same optimum, its residuals computed
    be3 = QpsolversBackend("daqp")
    be3.setup(constant_qp(P2, A, q, lb, ub))
    res3 = be3.solve(np.ones(1), cold=True)
    assert res3.found and res3.status == QPStatus.SOLVED and not res3.certified
    np.testing.assert_allclose(res3.x, ref, atol=1e-10)
    np.testing.assert_allclose(res3.y, res2.y, atol=1e-8)
    assert res3.primal_residual <= 1e-10 and res3.dual_residual <= 1e-10


def test_backend_before_setup_and_unknown_names_fail_cleanly(designs):
    res = OSQPBackend().solve(np.ones(3))  # no workspace: a failed solution, no raise
    assert not res.found and res.status == QPStatus.SOLVER_ERROR and res.x is None
    with pytest.raises(SettingsError, match="qpsolvers solver 'nope'"):
        ConstrainedDMPC(designs["paper"][0], backend="qpsolvers:nope")


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"eps_refine": 0.0}, "eps_refine"),
        ({"exact_tol": -1e-9}, "exact_tol"),
        ({"eps_abs": math.nan}, "eps_abs"),
        ({"max_iter": 0}, "max_iter"),
        ({"check_termination": True}, "check_termination"),
        ({"adaptive_rho_interval": 0}, "adaptive_rho_interval"),
        ({"scaling": -1}, "scaling"),
        ({"scaling": 2.5}, "scaling"),
    ],
)
def test_bad_qp_settings_raise(kwargs, match):
    with pytest.raises(SettingsError, match=match):
        QPSettings(**kwargs)


def test_from_settings_is_the_keyword_controller(plant, designs):
    """ConstrainedDMPC.from_settings(design, ConstrainedSettings(...)) is the same controller
    as the keywords: the same QP arrays, the same inputs bit for bit."""
    d, sd = designs["fast"]
    cs = ConstrainedSettings(window=7, du_min=-0.5, du_max=0.4, fallback="hold")
    a = ConstrainedDMPC.from_settings(d, cs)
    b = ConstrainedDMPC(d, window=7, du_min=-0.5, du_max=0.4, fallback="hold")
    assert a.constraints == b.constraints == cs
    for name in ("P", "A", "q_map", "l_map", "u_map", "z_free_map", "du_free_map", "du_of_z"):
        assert np.array_equal(getattr(a.qp, name), getattr(b.qp, name)), name
    assert (a.window, a.fallback, a.du_max[0], a.u_max[0]) == (7, "hold", 0.4, 24.0)
    for (ua, ta, _), (ub, tb, _) in zip(
        active_run(plant, sd, a, n=150), active_run(plant, sd, b, n=150), strict=True
    ):
        assert ua == ub and ta == tb
    with pytest.raises(SettingsError, match="ConstrainedSettings"):
        ConstrainedDMPC.from_settings(d, {"window": 7})


def test_qp_solution_owns_the_certificate():
    """QPSolution is frozen; is_optimal is the one KKT rule (absolute, then relative to
    1 + |q|_inf; NaN never passes); certified is that rule at the back end's tol; kkt
    gives the residuals of a known answer."""
    sol = QPSolution(True, QPStatus.SOLVED, np.zeros(2), np.zeros(1), 2e-9, 1e-10, 3, 1e-9, 9.0)
    with pytest.raises(dataclasses.FrozenInstanceError):
        sol.found = False  # type: ignore[misc]
    assert not sol.is_optimal(1e-9 / 10.1)  # 2e-9 > 1e-10 * (1 + 9)
    assert sol.is_optimal(1e-9) and sol.certified  # 2e-9 <= 1e-9 * (1 + 9)
    assert not dataclasses.replace(sol, q_norm=0.5).certified  # 2e-9 > 1.5e-9
    assert not dataclasses.replace(sol, tol=math.nan).certified  # no certificate
    assert not dataclasses.replace(sol, found=False).certified
    assert not QPSolution(False, QPStatus.MAX_ITER, None).is_optimal(1.0)  # NaN residuals
    # min x0^2/2 - x0 - x1 s.t. x0 <= 0.5, 2 x1 <= 4: x = (0.5, 2), y = (0.5, 0.5, 0)
    P = np.diag([1.0, 0.0])
    A = np.array([[1.0, 0.0], [0.0, 2.0], [1.0, 1.0]])
    qp = constant_qp(P, A, [-1.0, -1.0], [-OSQP_INFTY] * 3, [0.5, 4.0, OSQP_INFTY])
    one = np.ones(1)
    assert QPSolution.kkt(qp, one, np.array([0.5, 2.0]), np.array([0.5, 0.5, 0.0])) == (
        0.0, 0.0, 1.0,
    )  # fmt: skip
    pr, dr, _ = QPSolution.kkt(qp, one, np.array([0.6, 2.0]), np.array([0.5, 0.5, 0.0]))
    assert pr == pytest.approx(0.1, abs=1e-15) and dr == pytest.approx(0.1, abs=1e-15)
