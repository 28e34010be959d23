"""Benchmark: per-step time of ConstrainedDMPC.step() from Python (issue 4).

Closed loop on the exact ZOH plant: 0.5 t -> 4 t step at 1 s, back to 0.5 t at 30 s,
a 5 kN external force from 45 s (60 s at dt = 0.1 s, repeated).  Prints median and
p99 of ``step()`` on the paper's design (a = 0.5, N = 5, Np = 120, dt = 0.1 s,
r_w = 1, limits 0-24 V, window 10), with and without skipping the solver when the
unconstrained optimum is admissible, and on the aggressive dt = 0.01 s, r_w = 1e-3
design whose limits are active.  Baselines measured in the same run on the recorded QPs:
a plain OSQP ``update()`` + ``solve()``, qpsolvers with DAQP, and the classical DMPC QP
(Nc = Np = 120 decision variables, same limits) with OSQP.

Run: ``/work/venv/bin/python benchmarks/bench_constrained_step.py``
"""

from __future__ import annotations

import time
import warnings

import numpy as np
import osqp
import qpsolvers
import scipy.sparse as sp

import pavedesign
from pavedesign.control import Measurement
from pavedesign.dmpc import ConstrainedDMPC, QpsolversBackend, classical_dmpc, design_for_plant
from pavedesign.lti import DiscretizationWarning


def closed_loop(plant, sd, ctrl, T, dt, repeats=1, record=False):
    times, recs, xes = [], [], []
    for _ in range(repeats):
        u = plant.voltage_for_load(0.5)
        x = plant.steady_state(u)
        ctrl.reset(Measurement(0.0, x, 0.5), u)
        for k in range(T):
            t = k * dt
            r = 4.0 if 1.0 <= t < 30.0 else 0.5
            d = plant.nominal_disturbance + (np.array([0.0, 5e3]) if t >= 45.0 else 0.0)
            y = float(sd.C[0] @ x)
            t0 = time.perf_counter()
            u = ctrl.step(x, y, r)
            times.append(time.perf_counter() - t0)
            if record:
                recs.append(ctrl.last_qp)
                xes.append(ctrl._p[: ctrl.design.n_e].copy())
            x = sd.A @ x + sd.B[:, 0] * u + sd.E @ d
    return np.array(times), recs, xes


def stats(t):
    return np.median(t) * 1e6, np.quantile(t, 0.99) * 1e6


def row(name, t):
    med, p99 = stats(t)
    print(f"  {name:<58s} median {med:8.1f} us  p99 {p99:8.1f} us  (n = {t.size})")
    return med


def main() -> None:
    plant = pavedesign.load_model()
    print("Constrained Laguerre DMPC, step() from Python (2-core shared machine)")
    out = {}
    for key, dt, r_w in (("paper", 0.1, 1.0), ("fast", 0.01, 1e-3)):
        d = design_for_plant(plant, dt=dt, r_w=r_w)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", DiscretizationWarning)
            sd = plant.linearize("load_t").discretize(dt)
        T = int(round(60.0 / dt))
        rep = 5 if key == "paper" else 1
        print(f"\n{key} design: dt = {dt} s, r_w = {r_w:g}, a = 0.5, N = 5, Np = 120, 0-24 V")
        c = ConstrainedDMPC(d)
        t_skip, _, _ = closed_loop(plant, sd, c, T, dt, rep)
        skipped_share = None
        c2 = ConstrainedDMPC(d)
        _, recs2, _ = closed_loop(plant, sd, c2, T, dt, 1, record=True)
        skipped_share = np.mean([r.skipped for r in recs2])
        active = np.array([not r.skipped for r in recs2] * rep)
        med = row("step(), skip_inactive=True (default)", t_skip)
        if active.any():
            row("  of which steps with an active constraint (OSQP called)", t_skip[active])
        print(
            f"  share of steps where the unconstrained optimum was admissible: {skipped_share:.3f}"
        )
        cq = ConstrainedDMPC(d, skip_inactive=False)
        t_qp, recs, xes = closed_loop(plant, sd, cq, T, dt, 1, record=True)
        row("step(), skip_inactive=False (OSQP every step)", t_qp)
        cd = ConstrainedDMPC(d, backend=QpsolversBackend("daqp"), skip_inactive=False)
        t_daqp, _, _ = closed_loop(plant, sd, cd, T, dt, 1)
        row("step(), qpsolvers:daqp back end, every step", t_daqp)
        its = [r.iterations for r in recs]
        print(f"  OSQP iterations per step: median {np.median(its):.0f}, max {max(its)}")
        out[key] = (d, cq, recs, xes, med)

        # ---- baselines on the recorded QPs of the skip_inactive=False run
        P, A = sp.triu(sp.csc_matrix(cq.P), format="csc"), sp.csc_matrix(cq.A)
        s = osqp.OSQP()
        r0 = recs[0]
        s.setup(P, r0.q, A, r0.lb, r0.ub, verbose=False, eps_abs=1e-7, eps_rel=1e-7,
                polishing=False, warm_starting=True)  # fmt: skip
        tb = []
        for rec in recs:
            t0 = time.perf_counter()
            s.update(q=rec.q, l=rec.lb, u=rec.ub)
            s.solve(raise_error=False)
            tb.append(time.perf_counter() - t0)
        tb = np.array(tb)
        med_plain = row("baseline: plain OSQP update()+solve(), Laguerre QP (5 vars)", tb)
        Pd = cq.P
        td = []
        up = np.abs(recs[0].ub) < 1e30
        lo = np.abs(recs[0].lb) < 1e30
        G = np.vstack([cq.A[up], -cq.A[lo]])
        for rec in recs:
            h = np.concatenate([rec.ub[up], -rec.lb[lo]])
            t0 = time.perf_counter()
            qpsolvers.solve_qp(Pd, rec.q, G, h, solver="daqp")
            td.append(time.perf_counter() - t0)
        row("baseline: qpsolvers.solve_qp(solver='daqp'), Laguerre QP", np.array(td))
        # classical DMPC QP: Nc = Np = 120 increments, the same input window and limits
        cl = classical_dmpc(d.Ae, d.Be, d.Ce, Nc=120, Np=120, r_w=r_w)
        w = cq.window
        Acl = sp.csc_matrix(np.tril(np.ones((w, 120))))
        PhiTF = cl.Phi.T @ cl.F
        qs = [PhiTF @ xe for xe in xes]
        ls = [rec.lb[:w] for rec in recs]
        us_ = [rec.ub[:w] for rec in recs]
        sc = osqp.OSQP()
        sc.setup(sp.triu(sp.csc_matrix(cl.H), format="csc"), qs[0], Acl, ls[0], us_[0],
                 verbose=False, eps_abs=1e-7, eps_rel=1e-7, polishing=False,
                 warm_starting=True)  # fmt: skip
        tc = []
        for qv, lv, uv in zip(qs, ls, us_, strict=True):
            t0 = time.perf_counter()
            sc.update(q=qv, l=lv, u=uv)
            sc.solve(raise_error=False)
            tc.append(time.perf_counter() - t0)
        tc = np.array(tc)
        med_cls = row("baseline: classical DMPC QP (120 vars), OSQP update()+solve()", tc)
        print(f"  ratio step() (default) / plain OSQP Laguerre QP     : {med / med_plain:6.3f}")
        print(f"  ratio classical QP (120 vars) / Laguerre QP (OSQP)  : {med_cls / med_plain:6.2f}")
        if key == "paper":
            print(
                f"  target median step() < 20 us: {'met' if med < 20 else 'MISSED'} ({med:.1f} us)"
            )


if __name__ == "__main__":
    main()
