"""DaqpBackend: DAQP's own workspace behind the back-end protocol (issue 14).

References: the KKT conditions checked here (with ``P`` positive definite they single
out the optimum) and a cold DAQP solve through qpsolvers (``G z <= h`` form, a new
workspace each call), on the QPs of a closed loop on the exact ZOH plant (reference
steps 0.3-7.5 t that drive the valve to its limits, and samples where no limit binds),
for the input limits alone and with rate limits and a soft load limit; and the closed
loop of ``ConstrainedDMPC(backend="daqp")`` against the OSQP default.  (Plain OSQP or
Clarabel through qpsolvers are no references here: on the soft-limit QP of the fast
design they miss the certified optimum by 2e-6 V (Clarabel, tol 1e-10) and by volts
(OSQP without the preconditioning of ``OSQPBackend``).)
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import qpsolvers

from pavedesign.dmpc.backends.daqp import DAQP_STATUS, DaqpBackend
from pavedesign.dmpc.constrained_design import ConstrainedSettings, design_constrained
from pavedesign.dmpc.qp_problem import OSQP_INFTY, ConstrainedQP, QPBackend, QPStatus
from pavedesign.errors import SettingsError

# Agreement with the references: both solvers stop at the exact optimum up to their
# tolerances (the back end: DAQP at primal 1e-12; the cold reference through qpsolvers:
# DAQP's own 1e-6 on unit rows; both working sets exact), and at the default window the QP
# is well posed (Omega's condition number <= 2.3e4), so 1e-6 in z
# (relative to 1 + |z|) and in u = u(k-1) + L(0)^T eta (V) is what the issue asks for.
TOL = 1e-6

SETTINGS = {
    "valve": ConstrainedSettings(),
    "rate_and_load": ConstrainedSettings(du_min=-2.0, du_max=2.0, y_max=6.0),
}


def loop_inputs(dt, seconds):
    """Reference (t) and external force (N) of each sample: a new reference every 0.5 s
    from 0.3-7.5 t (a fixed generator of numpy's own) and 5 kN switched every 7 s."""
    T = int(round(seconds / dt))
    hold = int(round(0.5 / dt))
    r = np.repeat(np.random.default_rng(0).uniform(0.3, 7.5, T // hold + 1), hold)[:T]
    force = np.where((np.arange(T) * dt // 7.0) % 2 == 1, 5e3, 0.0)
    return r, force


def closed_loop(plant, design, qp, backend, seconds=12.0):
    """The loop with ``u(k) = u(k-1) + du_of_z z`` from ``backend``; its ``p1`` and solutions.

    The inputs of :func:`loop_inputs`: samples where the valve limits bind, and settled
    ones where nothing binds.
    """
    dt = float(design.dt)
    sd = plant.linearize("load_t").discretize(dt, warn=False)
    r, force = loop_inputs(dt, seconds)
    u = plant.voltage_for_load(0.5)
    x = plant.steady_state(u)
    x_prev = x.copy()
    out = []
    for k in range(r.size):
        y = float(sd.C[0] @ x)
        p1 = np.r_[x - x_prev, y - r[k], u, r[k], 1.0]
        sol = backend.solve(p1)
        assert sol.found, (k, sol.status)
        out.append((p1, sol))
        u = float(np.clip(u + qp.du_of_z[0] @ sol.x, 0.0, 24.0))
        d = plant.nominal_disturbance + np.array([0.0, force[k]])
        x_prev, x = x, sd.A @ x + sd.B[:, 0] * u + sd.E @ d
    return out


def cold_daqp(qp, p1):
    """The QP of ``p1`` solved cold by qpsolvers' DAQP (``G z <= h``: finite bounds only)."""
    q, lo, hi = qp.data(p1)
    up, dn = hi < OSQP_INFTY, lo > -OSQP_INFTY
    G = np.vstack([qp.A[up], -qp.A[dn]])
    h = np.r_[hi[up], -lo[dn]]
    P = np.array(qp.P)  # a writable copy (DAQP takes writable buffers only)
    return qpsolvers.solve_qp(P, q, G, h, solver="daqp")


def assert_kkt(qp, p1, z, y, tol):
    """The KKT conditions of the QP at ``(z, y)``: with ``P`` positive definite they make
    ``z`` its one optimum, whatever solver gave it."""
    q, lo, hi = qp.data(p1)
    Az = qp.A @ z
    scale = 1.0 + np.abs(q).max()
    assert np.max(np.abs(qp.P @ z + q + qp.A.T @ y)) <= tol * scale  # stationarity
    assert np.all(Az <= hi + tol) and np.all(Az >= lo - tol)  # feasibility
    upper, lower = y > 0, y < 0  # OSQP's sign convention: the side of the active bound
    assert np.all(np.abs(Az[upper] - hi[upper]) <= tol)  # complementarity
    assert np.all(np.abs(Az[lower] - lo[lower]) <= tol)


def binds(qp, p1):
    """Whether a limit binds: the unconstrained optimum violates a row (min margin < 0)."""
    return float((qp.margin_map @ p1).min()) < 0.0


@pytest.mark.parametrize("which", ["paper", "fast"])
@pytest.mark.parametrize("limits", sorted(SETTINGS))
def test_solutions_are_the_optimum_and_equal_cold_daqp(plant, dmpc_designs, which, limits):
    """Warm-started solves along a closed loop meet the KKT conditions and equal a cold
    DAQP solve, where a limit binds and where none does."""
    design = dmpc_designs[which]
    qp = design_constrained(design, SETTINGS[limits])
    be = DaqpBackend(certify=True)
    be.setup(qp)
    assert isinstance(be, QPBackend) and be.name == "daqp"
    run = closed_loop(plant, design, qp, be, seconds=60.0 if which == "paper" else 12.0)
    bound = [binds(qp, p1) for p1, _ in run]
    assert sum(bound) >= 10 and len(bound) - sum(bound) >= 10  # both kinds are tested
    L0 = qp.du_of_z[0]
    for (p1, sol), b in zip(run[::3], bound[::3], strict=True):
        assert sol.status is QPStatus.SOLVED and sol.certified  # KKT residuals <= 1e-9
        assert_kkt(qp, p1, sol.x, sol.y, 1e-9)
        z_ref = cold_daqp(qp, p1)
        assert np.max(np.abs(sol.x - z_ref)) <= TOL * (1 + np.max(np.abs(z_ref)))
        assert abs(float(L0 @ (sol.x - z_ref))) <= TOL
        if not b:  # nothing binds: the unconstrained optimum [eta*; 0]
            z_free = qp.z_free_map @ p1
            assert np.max(np.abs(sol.x - z_free)) <= TOL * (1 + np.max(np.abs(z_free)))


def test_cold_solve_depends_on_p1_only_and_warm_agrees(plant, dmpc_designs):
    """``cold=True`` gives the bits of a fresh back end; warm starts the same optimum."""
    design = dmpc_designs["fast"]
    qp = design_constrained(design, SETTINGS["rate_and_load"])
    be = DaqpBackend()
    be.setup(qp)
    run = closed_loop(plant, design, qp, be, seconds=3.0)
    for p1, warm in run[::7]:
        fresh = DaqpBackend()
        fresh.setup(qp)
        a, b = be.solve(p1, cold=True), fresh.solve(p1, cold=True)
        assert np.array_equal(a.x, b.x) and np.array_equal(a.y, b.y)
        assert np.max(np.abs(warm.x - a.x)) <= 1e-9 * (1 + np.max(np.abs(a.x)))
        assert not a.certified and math.isnan(a.primal_residual)  # certify=False: unchecked


def _two_rows(l_map, u_map):
    """min |z|^2 / 2 with two rows on z1, l <= [z1; z1] <= u, p1 = [shift; 1]."""
    return ConstrainedQP(
        P=np.eye(2), A=np.array([[1.0, 0.0], [1.0, 0.0]]), q_map=np.zeros((2, 2)),
        l_map=np.array(l_map), u_map=np.array(u_map), z_free_map=np.zeros((2, 2)),
        du_free_map=np.zeros((1, 2)), du_of_z=np.zeros((1, 2)), n_eta=2,
    )  # fmt: skip


def test_infeasible_data_give_primal_infeasible_without_raising():
    """Crossed bounds on one row (rejected by DAQP's update) and a contradiction between
    rows (found by its iterations) are PRIMAL_INFEASIBLE; the next feasible QP solves."""
    crossed = DaqpBackend()  # 2 <= z1 <= 1
    crossed.setup(_two_rows([[0.0, 2.0], [0.0, -OSQP_INFTY]], [[0.0, 1.0], [0.0, OSQP_INFTY]]))
    sol = crossed.solve(np.array([0.0, 1.0]))
    assert (sol.found, sol.status, sol.x) == (False, QPStatus.PRIMAL_INFEASIBLE, None)
    be = DaqpBackend()  # z1 >= 1 (row 1) and z1 <= shift (row 2)
    be.setup(_two_rows([[0.0, 1.0], [0.0, -OSQP_INFTY]], [[0.0, OSQP_INFTY], [1.0, 0.0]]))
    bad = be.solve(np.array([0.0, 1.0]))  # 1 <= z1 <= 0
    assert (bad.found, bad.status) == (False, QPStatus.PRIMAL_INFEASIBLE)
    assert be.last_flag == -1
    ok = be.solve(np.array([2.0, 1.0]))  # 1 <= z1 <= 2: z = [1, 0]
    assert ok.status is QPStatus.SOLVED
    np.testing.assert_allclose(ok.x, [1.0, 0.0], atol=1e-12)


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_parameters_are_not_usable_and_do_not_raise(dmpc_designs, bad):
    """NaN or inf in p1 gives NON_FINITE_INPUT without a solve; the back end recovers."""
    qp = design_constrained(dmpc_designs["paper"], SETTINGS["rate_and_load"])
    be = DaqpBackend(certify=True)
    be.setup(qp)
    p1 = np.r_[np.zeros(qp.n_param - 3), 23.9, 7.0, 1.0]  # r = 7 t > y_max: the load row
    assert binds(qp, p1)
    good = be.solve(p1)
    p_bad = p1.copy()
    p_bad[2] = bad
    sol = be.solve(p_bad)
    assert not sol.found and not sol.status.usable and sol.x is None
    assert sol.status is QPStatus.NON_FINITE_INPUT
    again = be.solve(p1)
    assert again.status is QPStatus.SOLVED and np.array_equal(again.x, good.x)


def test_iteration_limit_maps_to_max_iter(dmpc_designs):
    """DAQP's iteration limit is MAX_ITER, not a usable solution."""
    qp = design_constrained(dmpc_designs["fast"], SETTINGS["valve"])
    be = DaqpBackend(iter_limit=1)
    be.setup(qp)
    n = dmpc_designs["fast"].n_x  # the paper's step 0.5 -> 4 t from rest at 0.5 V
    p1 = np.r_[np.zeros(n), 0.5 - 4.0, 0.5, 4.0, 1.0]
    assert binds(qp, p1)
    sol = be.solve(p1)
    assert sol.status is QPStatus.MAX_ITER and not sol.found
    assert DAQP_STATUS[-4] is QPStatus.MAX_ITER


def test_bad_settings_raise_naming_the_field(dmpc_designs):
    with pytest.raises(SettingsError, match="iter_limt"):
        DaqpBackend(iter_limt=10)
    with pytest.raises(SettingsError, match="iter_limit"):
        DaqpBackend(iter_limit="many")
    with pytest.raises(SettingsError, match="exact_tol"):
        DaqpBackend(exact_tol=0.0)
    qp = design_constrained(dmpc_designs["paper"], SETTINGS["valve"])
    be = DaqpBackend()
    assert be.solve(np.ones(qp.n_param)).status is QPStatus.SOLVER_ERROR  # before setup


@pytest.mark.parametrize("which", ["paper", "fast"])
def test_closed_loop_with_backend_daqp_equals_the_osqp_default(plant, dmpc_designs, which):
    """``ConstrainedDMPC(design, backend="daqp")`` on the exact ZOH plant: the inputs of
    the OSQP default (certified to 1e-9) within 1e-6 V at every sample, 0-24 V."""
    from pavedesign.dmpc import ConstrainedDMPC
    from pavedesign.loop import Measurement

    design = dmpc_designs[which]
    dt = float(design.dt)
    sd = plant.linearize("load_t").discretize(dt, warn=False)
    ctrls = {name: ConstrainedDMPC(design, backend=name) for name in ("osqp", "daqp")}
    assert isinstance(ctrls["daqp"].backend, DaqpBackend)
    r, force = loop_inputs(dt, 60.0 if which == "paper" else 12.0)
    u0 = plant.voltage_for_load(0.5)
    x = plant.steady_state(u0)
    for c in ctrls.values():
        c.reset(Measurement(0.0, x, 0.5), u0)
    solved = 0
    for k in range(r.size):
        y = float(sd.C[0] @ x)
        u = {name: c.step(x, y, r[k]) for name, c in ctrls.items()}
        tele = ctrls["daqp"].telemetry()
        assert tele["fallback_used"] == 0.0 and tele["qp_status"] == QPStatus.SOLVED
        solved += tele["qp_skipped"] == 0.0
        assert abs(u["daqp"] - u["osqp"]) <= TOL, k
        assert 0.0 <= u["daqp"] <= 24.0
        d = plant.nominal_disturbance + np.array([0.0, force[k]])
        x = sd.A @ x + sd.B[:, 0] * u["osqp"] + sd.E @ d
    assert solved >= 10  # the DAQP back end did solve QPs where a limit binds


@pytest.mark.parametrize("window", [20, 40])
def test_long_windows_give_the_optimum_at_the_default_tolerance(plant, dmpc_designs, window):
    """Beyond the default ten samples the window's rows are nearly parallel, and a solution
    within DAQP's own primal tolerance (1e-6) can sit millivolts from the optimum
    (benchmarks/bench_window.py).  The back end's default primal_tol = 1e-12 gives the
    optimum: the KKT conditions hold to 1e-9 (feasibility in absolute terms) on every
    sample of the fast design's closed loop, binding ones included.  (The 14 s hold the
    first such QP of the loop, at 13.49 s: primal_tol = 1e-6 violates a row of it by
    4.5e-7 at window 20, and of later ones by up to 9e-7.)"""
    design = dmpc_designs["fast"]
    qp = design_constrained(design, ConstrainedSettings(window=window))
    be = DaqpBackend()
    be.setup(qp)
    assert be.settings["primal_tol"] == 1e-12
    run = closed_loop(plant, design, qp, be, seconds=14.0)
    checked = 0
    for p1, sol in run:
        assert sol.status is QPStatus.SOLVED
        assert_kkt(qp, p1, sol.x, sol.y, 1e-9)
        checked += binds(qp, p1)
    assert checked >= 10  # samples where a limit binds are among those checked
