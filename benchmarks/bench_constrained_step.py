"""Benchmark: per-step time of ConstrainedDMPC.step() from Python (issue 4).

Two closed loops on the exact ZOH plant for each design:

* ``standard``: 0.5 t -> 4 t step at 1 s, back to 0.5 t at 30 s, a 5 kN external force
  from 45 s (60 s; repeated 5x at dt = 0.1 s).
* ``active``: a new reference every 0.5 s, drawn uniformly from 0.3-7.5 t (seed 0), and
  the 5 kN force switched on and off every 7 s (60 s): many samples where a valve limit
  binds, so that the OSQP path is exercised several hundred times.

Designs: the paper's (a = 0.5, N = 5, Np = 120, dt = 0.1 s, r_w = 1) and the aggressive
dt = 0.01 s, r_w = 1e-3 one, both with the 0-24 V limits and window 10.

For the ``active`` loop the script prints the median and p99 of ``step()`` over the samples
where the solver ran ("active steps"; all repeats pooled, and the per-sample minimum over
the repeats, which removes other processes' interruptions), the ADMM iterations, and --
measured in the same run on exactly the QPs of those samples, in the same order --

* plain OSQP: ``osqp.OSQP`` ``update(q, l, u)`` + ``solve()`` on the QP as the
  controller states it (``P``, ``A``), eps 1e-7, no polishing, warm started, otherwise
  OSQP's defaults;
* cold DAQP: ``qpsolvers.solve_qp(P, q, G, h, solver="daqp")``;

with the ratio active step / plain OSQP (also against plain OSQP on all QPs of the
standard loop, the figure quoted in issue 4) and the largest input error of each against
DAQP.  An ablation re-runs the active loop with one lever of the OSQP path undone at a
time.  On the standard loop it prints, as before, the all-steps figures and the
classical DMPC QP (Nc = Np = 120 decision variables, same limits) against the Laguerre QP.

Run: ``python benchmarks/bench_constrained_step.py``
(``--quick``: one repeat, no ablation).
"""

from __future__ import annotations

import argparse
import gc
import time

import numpy as np
import osqp
import qpsolvers
import scipy.sparse as sp

import pavedesign
from pavedesign.dmpc import (
    ConstrainedDMPC,
    OSQPBackend,
    QPSettings,
    QpsolversBackend,
    classical_dmpc,
    design_for_plant,
)
from pavedesign.loop import Measurement


def references(kind: str, T: int, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Reference (t) and external force (N) of each sample."""
    t = np.arange(T) * dt
    if kind == "standard":
        r = np.where((t >= 1.0) & (t < 30.0), 4.0, 0.5)
        fd = np.where(t >= 45.0, 5e3, 0.0)
    else:
        n = int(round(0.5 / dt))
        levels = np.random.default_rng(0).uniform(0.3, 7.5, size=T // n + 1)
        r = np.repeat(levels, n)[:T]
        fd = np.where((t // 7.0) % 2 == 1, 5e3, 0.0)
    return r, fd


def one_pass(plant, sd, ctrl, r, fd, times=None, after=None) -> None:
    """One pass of the closed loop from the 0.5 t steady state (``ctrl`` reset).

    ``times`` (T,): the seconds of each ``step`` are written there (garbage collector off;
    nothing but the plant's update between two steps); ``after(k)``: called after step
    ``k`` (an untimed pass)."""
    u = plant.voltage_for_load(0.5)
    x = plant.steady_state(u)
    ctrl.reset(Measurement(0.0, x, 0.5), u)
    d_nom = plant.nominal_disturbance
    gc.collect()
    gc.disable()
    try:
        for k in range(r.size):
            y = float(sd.C[0] @ x)
            t0 = time.perf_counter()
            u = ctrl.step(x, y, r[k])
            if times is not None:
                times[k] = time.perf_counter() - t0
            if after is not None:
                after(k)
            x = sd.A @ x + sd.B[:, 0] * u + sd.E @ (d_nom + np.array([0.0, fd[k]]))
    finally:
        gc.enable()


def closed_loop(plant, sd, ctrl, r, fd, repeats=1, record=False):
    """The loop ``repeats`` times, timed: times (repeats, T), the solver-ran mask, the
    iterations, and with ``record`` the QP record and parameter vector of every step.

    For a constrained controller an untimed pass first finds the samples where the solver
    ran (telemetry ``qp_skipped``), their iterations and, with ``record``, the
    controller's ``last_qp`` and parameters ``p1 = [x_e; u(k-1); r; 1]`` of each step;
    the timed passes then do nothing between two steps but the plant's update (the
    recording work inside a timed pass made its active steps 2-3 us slower).  The loop is
    deterministic (each pass starts from ``reset``, its first QP cold), so every pass
    solves at the same samples.
    """
    T = r.size
    ran = np.zeros(T, bool)
    iters = np.zeros(T)
    recs: list = []
    p1s: list = []

    def probe(k: int) -> None:
        tele = ctrl.telemetry()
        ran[k] = tele["qp_skipped"] == 0.0
        iters[k] = tele["qp_iterations"]
        if record:
            recs.append(ctrl.last_qp)
            p1s.append(ctrl.last_qp.p1)

    if isinstance(ctrl, ConstrainedDMPC):
        one_pass(plant, sd, ctrl, r, fd, after=probe)
    times = np.empty((repeats, T))
    for k_rep in range(repeats):
        one_pass(plant, sd, ctrl, r, fd, times=times[k_rep])
    return times, ran, iters, recs, p1s


def stats(t):
    return float(np.median(t) * 1e6), float(np.quantile(t, 0.99) * 1e6)


def row(name, t, extra=""):
    med, p99 = stats(t)
    print(f"  {name:<64s} median {med:7.1f} us  p99 {p99:7.1f} us  (n = {t.size}){extra}")
    return med


def plain_osqp(ctrl, recs):
    """Plain OSQP update()+solve() on the recorded QPs, in order; times, iterations, z."""
    P, A = sp.triu(sp.csc_matrix(ctrl.P), format="csc"), sp.csc_matrix(ctrl.A)
    s = osqp.OSQP()
    r0 = recs[0]
    s.setup(
        P,
        r0.q,
        A,
        r0.lb,
        r0.ub,
        verbose=False,
        eps_abs=1e-7,
        eps_rel=1e-7,
        polishing=False,
        warm_starting=True,
    )
    tb, its, zs = [], [], []
    gc.disable()
    for rec in recs:
        t0 = time.perf_counter()
        s.update(q=rec.q, l=rec.lb, u=rec.ub)
        res = s.solve(raise_error=False)
        tb.append(time.perf_counter() - t0)
        its.append(res.info.iter)
        zs.append(res.x)
    gc.enable()
    return np.array(tb), np.array(its), zs


def cold_daqp(ctrl, recs):
    """qpsolvers.solve_qp(..., solver="daqp") on the recorded QPs; times and solutions."""
    up = np.abs(recs[0].ub) < 1e30
    lo = np.abs(recs[0].lb) < 1e30
    G = np.vstack([ctrl.A[up], -ctrl.A[lo]])
    td, zs = [], []
    gc.disable()
    for rec in recs:
        h = np.concatenate([rec.ub[up], -rec.lb[lo]])
        t0 = time.perf_counter()
        z = qpsolvers.solve_qp(np.array(ctrl.P), rec.q, G, h, solver="daqp")
        td.append(time.perf_counter() - t0)
        zs.append(z)
    gc.enable()
    return np.array(td), zs


def u_error(d, recs, zs, zref):
    """Largest |L(0)^T (eta - eta_daqp)| (V) over the QPs."""
    Nt = d.N_total
    return max(abs(float(d.L0 @ (z[:Nt] - zr[:Nt]))) for z, zr in zip(zs, zref, strict=True))


def active_loop(plant, d, sd, key, repeats, ablation, med_plain_all):
    dt = float(d.dt)
    T = int(round(60.0 / dt))
    r, fd = references("active", T, dt)
    print(f"  -- active loop (reference steps every 0.5 s, 0.3-7.5 t), {repeats} repeat(s)")
    c = ConstrainedDMPC(d)
    times, ran, iters, _, _ = closed_loop(plant, sd, c, r, fd, repeats)
    n_act = int(ran.sum())
    if n_act == 0:
        print("  no sample with an active limit")
        return None
    row("step(), all samples", times.ravel())
    med = row("step(), active steps (OSQP called)", times[:, ran].ravel())
    med_min, p99_min = stats(times[:, ran].min(axis=0))
    print(
        f"  {'  same, per-sample minimum over the repeats':<64s} median {med_min:7.1f} us"
        f"  p99 {p99_min:7.1f} us"
    )
    be, passes = c.backend, repeats + 1  # closed_loop's untimed pass, then the timed ones
    print(
        f"  OSQP iterations on active steps: median {np.median(iters[ran]):.0f}, "
        f"p99 {np.quantile(iters[ran], 0.99):.0f}, max {iters[ran].max():.0f}; "
        f"stage 2 on {be.refine_count / passes:.0f}/{n_act}, uncertified "
        f"{be.uncertified_count / passes:.0f}, fallbacks {c.fallback_count / passes:.0f}"
    )
    # the QPs of the active steps (same deterministic loop, recorded)
    cr = ConstrainedDMPC(d)
    _, ran_r, _, recs, _ = closed_loop(plant, sd, cr, r, fd, 1, record=True)
    assert np.array_equal(ran_r, ran)
    act_recs = [rec for rec, a in zip(recs, ran, strict=True) if a]
    certified = np.mean([rec.certified for rec in act_recs])
    tb, its_b, zb = plain_osqp(cr, act_recs)
    td, zd = cold_daqp(cr, act_recs)
    zs = [rec.z for rec in act_recs]
    med_plain = row(
        "baseline: plain OSQP update()+solve(), same QPs",
        tb,
        f"  iterations median {np.median(its_b):.0f}, p99 {np.quantile(its_b, 0.99):.0f}",
    )
    med_daqp = row("baseline: qpsolvers.solve_qp(solver='daqp') cold, same QPs", td)
    err_step, err_plain = u_error(d, act_recs, zs, zd), u_error(d, act_recs, zb, zd)
    print(
        f"  max |u - u_daqp| on active steps: step() {err_step:.1e} V (share certified "
        f"{certified:.3f}), plain OSQP {err_plain:.1e} V"
    )
    ratio = med / med_plain
    print(
        f"  ratio active step() / plain OSQP (medians)           : {ratio:6.2f}  "
        f"(target <= 1.5: {'met' if ratio <= 1.5 else 'MISSED'})"
    )
    ratio_all = med / med_plain_all
    print(
        f"  ratio active step() / plain OSQP on all QPs of the standard loop: {ratio_all:6.2f}  "
        f"(target <= 1.5: {'met' if ratio_all <= 1.5 else 'MISSED'})"
    )
    print(f"  ratio active step() / cold DAQP (medians)            : {med / med_daqp:6.2f}")
    if ablation:
        print("  ablation (active steps, median / p99, one lever undone at a time):")
        variants = [
            ("as shipped", {}, {}),
            ("no preconditioning (OSQP's Ruiz scaling only)", {"precondition": False}, {}),
            ("one stage: eps 1e-7 + polishing", {"eps_abs": 1e-7, "eps_rel": 1e-7}, {}),
            ("stage 1 at eps 1e-4", {"eps_abs": 1e-4, "eps_rel": 1e-4}, {}),
            ("stage 1 at eps 1e-2", {"eps_abs": 1e-2, "eps_rel": 1e-2}, {}),
            ("OSQP's Ruiz scaling on top (scaling = 10)", {"scaling": 10}, {}),
            ("check_termination = 1", {"check_termination": 1}, {}),
            (
                "eps 1e-7, no preconditioning",
                {"eps_abs": 1e-7, "eps_rel": 1e-7, "precondition": False},
                {},
            ),
        ]
        for name, kw, bkw in variants:
            cv = ConstrainedDMPC(d, backend=OSQPBackend(QPSettings(**kw), **bkw))
            tv, ran_v, it_v, _, _ = closed_loop(plant, sd, cv, r, fd, 1)
            m, p = stats(tv[:, ran_v].ravel())
            print(
                f"    {name:<74s} {m:7.1f} / {p:7.1f} us, iterations median "
                f"{np.median(it_v[ran_v]):4.0f} p99 {np.quantile(it_v[ran_v], 0.99):5.0f}, "
                f"uncertified {cv.backend.uncertified_count / 2:.0f}"  # per pass of two
            )
    return med, med_plain


def standard_loop(plant, d, sd, key, repeats):
    dt = float(d.dt)
    T = int(round(60.0 / dt))
    r, fd = references("standard", T, dt)
    rep = repeats * (5 if key == "paper" else 1)
    print(f"  -- standard loop (0.5 -> 4 -> 0.5 t, +5 kN from 45 s), {rep} repeat(s)")
    c = ConstrainedDMPC(d)
    times, ran, _, _, _ = closed_loop(plant, sd, c, r, fd, rep)
    med = row("step(), skip_inactive=True (default)", times.ravel())
    if ran.any():
        row("  of which active steps (OSQP called)", times[:, ran].ravel())
    print(
        f"  share of samples where the unconstrained optimum was admissible: {1 - ran.mean():.3f}"
    )
    cq = ConstrainedDMPC(d, skip_inactive=False)
    t_qp, _, it_qp, recs, p1s = closed_loop(plant, sd, cq, r, fd, 1, record=True)
    row(
        "step(), skip_inactive=False (OSQP every step)",
        t_qp.ravel(),
        f"  iterations median {np.median(it_qp):.0f}",
    )
    cd = ConstrainedDMPC(d, backend=QpsolversBackend("daqp"), skip_inactive=False)
    t_daqp, _, _, _, _ = closed_loop(plant, sd, cd, r, fd, 1)
    row("step(), qpsolvers:daqp back end, every step", t_daqp.ravel())
    tb, its_b, _ = plain_osqp(cq, recs)
    med_plain = row(
        "baseline: plain OSQP update()+solve(), all QPs of the run",
        tb,
        f"  iterations median {np.median(its_b):.0f}",
    )
    td, _ = cold_daqp(cq, recs)
    row("baseline: qpsolvers.solve_qp(solver='daqp') cold, all QPs", td)
    # classical DMPC QP: Nc = Np = 120 increments, the same input window and limits
    cl = classical_dmpc(d.Ae, d.Be, d.Ce, Nc=120, Np=120, r_w=d.r_w)
    w = cq.window
    Acl = sp.csc_matrix(np.tril(np.ones((w, 120))))
    PhiTF = cl.Phi.T @ cl.F
    qs = [PhiTF @ p1[: d.n_e] for p1 in p1s]
    ls = [rec.lb[:w] for rec in recs]
    us_ = [rec.ub[:w] for rec in recs]
    sc = osqp.OSQP()
    sc.setup(
        sp.triu(sp.csc_matrix(cl.H), format="csc"),
        qs[0],
        Acl,
        ls[0],
        us_[0],
        verbose=False,
        eps_abs=1e-7,
        eps_rel=1e-7,
        polishing=False,
        warm_starting=True,
    )
    tc = []
    gc.disable()
    for qv, lv, uv in zip(qs, ls, us_, strict=True):
        t0 = time.perf_counter()
        sc.update(q=qv, l=lv, u=uv)
        sc.solve(raise_error=False)
        tc.append(time.perf_counter() - t0)
    gc.enable()
    med_cls = row("baseline: classical DMPC QP (120 vars), OSQP update()+solve()", np.array(tc))
    print(f"  ratio step() (default) / plain OSQP Laguerre QP      : {med / med_plain:6.3f}")
    print(f"  ratio classical QP (120 vars) / Laguerre QP (OSQP)   : {med_cls / med_plain:6.2f}")
    if key == "paper":
        print(f"  target median step() < 20 us: {'met' if med < 20 else 'MISSED'} ({med:.1f} us)")
    return med, med_plain


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="one repeat, no ablation")
    args = ap.parse_args()
    repeats = 1 if args.quick else 3
    plant = pavedesign.load_model()
    print("Constrained Laguerre DMPC, step() from Python (2-core shared machine)")
    print(f"osqp {osqp.__version__}, qpsolvers {qpsolvers.__version__}, numpy {np.__version__}")
    for key, dt, r_w in (("paper", 0.1, 1.0), ("fast", 0.01, 1e-3)):
        d = design_for_plant(plant, dt=dt, r_w=r_w)
        sd = plant.linearize("load_t").discretize(dt, warn=False)
        print(f"\n{key} design: dt = {dt} s, r_w = {r_w:g}, a = 0.5, N = 5, Np = 120, 0-24 V")
        _, med_plain_all = standard_loop(plant, d, sd, key, repeats)
        ablation = not args.quick and key == "fast"
        active_loop(plant, d, sd, key, repeats, ablation, med_plain_all)


if __name__ == "__main__":
    main()
