"""Benchmark: the controllers' step() from Python against the solvers' own speed.

One run, for the paper's design (dt = 0.1 s, r_w = 1) and the fast one (dt = 0.01 s,
r_w = 1e-3), both a = 0.5, N = 5, Np = 120, 0-24 V, window 10, on the exact ZOH plant:

* ``DMPCController.step`` over the standard loop (0.5 -> 4 -> 0.5 t, +5 kN from 45 s);
* ``ConstrainedDMPC.step`` over all samples of the standard loop, OSQP (the default)
  and ``backend="daqp"`` (the direct DAQP back end,
  :class:`pavedesign.dmpc.backends.daqp.DaqpBackend`);
* ``ConstrainedDMPC.step`` on the samples where a limit binds (the solver ran) of the
  active loop of ``bench_constrained_step.py`` (a new reference every 0.5 s, the force
  switched every 7 s), OSQP and ``backend="daqp"``;

median and p99 per step (garbage collector off, all repeats pooled), each against its
ceiling (the Python steps are the readable reference; speed is the generated C's job),
and -- measured in the same run, on exactly the QPs of the binding samples --
the baselines ``daqp.solve`` (DAQP's Python call, cold), ``qpsolvers.solve_qp(...,
solver="daqp")`` (cold), and ``DaqpBackend.solve`` and ``OSQPBackend.solve`` alone (the
back ends' share of a binding step), with the ratios of the steps to
the cold ``daqp.solve``.  Every constrained answer is checked against a cold DAQP solve
of the same QP: the largest ``|u - u_daqp|`` is printed and must be at most 1e-6 V.

``DMPCController.step`` is compared with one ``numpy.dot`` of its 13 law terms (the
floor of any step that calls numpy once), and its inputs with the law of
``DMPCDesign.law()`` evaluated by ``pavedesign.lti.apply_rows`` on the same samples.

Run: ``python benchmarks/bench_step_speed.py`` (``--quick``: one repeat).
"""

from __future__ import annotations

import argparse
import gc
import importlib.metadata
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import daqp
import numpy as np
import qpsolvers
from bench_constrained_step import closed_loop, references

import pavedesign
from pavedesign.dmpc import ConstrainedDMPC, DMPCController, design_for_plant
from pavedesign.dmpc.backends import DaqpBackend, OSQPBackend
from pavedesign.dmpc.constrained_design import ConstrainedSettings, design_constrained
from pavedesign.errors import SettingsError
from pavedesign.loop import Measurement
from pavedesign.lti import apply_rows, law_rows

__all__ = ["DESIGNS", "TARGETS_US", "U_TOL", "Timing", "main", "measure"]

#: The two designs: (name, dt, r_w).
DESIGNS = (("paper", 0.1, 1.0), ("fast", 0.01, 1e-3))
#: Ceilings of the Python steps (us): (median, p99 or None).
TARGETS_US = {
    "unconstrained": (10.0, None),
    "binding_osqp": (60.0, None),
    "binding_daqp": (60.0, None),
}
#: Largest admissible |u - u_daqp| (V) of a constrained answer against a cold DAQP solve.
U_TOL = 1e-6


@dataclass(frozen=True)
class Timing:
    """Per-call times of one row (s) and, for constrained steps, the answer check."""

    times: np.ndarray
    max_du: float = float("nan")  # max |u - u_ref| (V): cold DAQP, or the law
    pass_medians: tuple[float, ...] = ()  # closed-loop rows: the median of each timed pass (s)

    @property
    def median_us(self) -> float:
        return float(np.median(self.times) * 1e6)

    @property
    def p99_us(self) -> float:
        return float(np.quantile(self.times, 0.99) * 1e6)


def run_loop(plant, sd, ctrl, r, fd, repeats, record=False):
    """:func:`bench_constrained_step.closed_loop` (the timed passes do nothing between
    two steps but the plant's update): step times (repeats, T), solver-ran mask, and with
    ``record`` the QPs and parameters ``p1 = [x_e; u(k-1); r; 1]`` of those samples."""
    times, ran, _, recs, p1s = closed_loop(plant, sd, ctrl, r, fd, repeats, record=record)
    keep = np.flatnonzero(ran) if record else []
    return times, ran, [recs[k] for k in keep], [p1s[k] for k in keep]


def per_pass(times: np.ndarray) -> tuple[float, ...]:
    """The median of each timed pass (rows of ``times``)."""
    return tuple(float(v) for v in np.median(times, axis=1))


def passes_text(res: dict[str, dict[str, Timing]]) -> str:
    """One line per closed-loop row: the lowest, middle and highest of its passes'
    medians -- a pass that other processes disturbed shows as a high one."""
    lines = ["per-pass medians of the closed-loop rows (lowest / middle / highest, us):"]
    for design, rows in res.items():
        for name, t in rows.items():
            if t.pass_medians:
                v = np.array(t.pass_medians) * 1e6
                lines.append(f"  {design}: {LABELS[name]}: {v.min():.2f} / {np.median(v):.2f} / "
                             f"{v.max():.2f} ({v.size} passes)")  # fmt: skip
    return "\n".join(lines)


def timed(fns: Sequence[Callable[[int], object]], n: int, repeats: int) -> list[np.ndarray]:
    """Seconds of ``fn(i)`` for ``i < n``, ``repeats`` passes, the functions in turn on
    each ``i`` (so that load changes hit all alike; garbage collector off)."""
    out = np.empty((len(fns), repeats, n))
    gc.collect()
    gc.disable()
    for j in range(repeats):
        for i in range(n):
            for f, fn in enumerate(fns):
                t0 = time.perf_counter()
                fn(i)
                out[f, j, i] = time.perf_counter() - t0
    gc.enable()
    return [t.ravel() for t in out]


def cold_daqp(P, A, rec):
    """``daqp.solve`` of the recorded QP, cold; the primal solution."""
    x, _, flag, _ = daqp.solve(P, rec.q, A, rec.ub, rec.lb)
    if flag < 1:
        raise RuntimeError(f"cold DAQP failed on a recorded QP (exit flag {flag})")
    return x


def u_error(L0, P, A, recs) -> float:
    """Largest ``|L(0)^T (eta - eta_daqp)|`` (V) of the recorded solutions."""
    Nt = L0.size
    return max(
        (abs(float(L0 @ (rec.z[:Nt] - cold_daqp(P, A, rec)[:Nt]))) for rec in recs),
        default=float("nan"),
    )


def daqp_controller(d) -> ConstrainedDMPC | None:
    """``ConstrainedDMPC(d, backend="daqp")``, or ``None`` when this checkout lacks it."""
    try:
        return ConstrainedDMPC(d, backend="daqp")
    except SettingsError:
        return None


def constrained_rows(plant, d, sd, repeats: int) -> dict[str, Timing]:
    """The constrained rows of one design (OSQP and, if available, DAQP) and baselines."""
    dt = float(d.dt)
    T = int(round(60.0 / dt))
    out: dict[str, Timing] = {}
    L0 = np.asarray(d.L0, float).ravel()
    r_std, fd_std = references("standard", T, dt)
    r_act, fd_act = references("active", T, dt)
    for key in ("osqp", "daqp"):
        c = ConstrainedDMPC(d) if key == "osqp" else daqp_controller(d)
        if c is None:
            continue
        t_all, _, _, _ = run_loop(plant, sd, c, r_std, fd_std, repeats)
        out[f"all_{key}"] = Timing(t_all.ravel(), pass_medians=per_pass(t_all))
        t_act, ran, recs, p1s = run_loop(plant, sd, c, r_act, fd_act, repeats, record=True)
        P, A = np.array(c.P), np.array(c.A)
        out[f"binding_{key}"] = Timing(t_act[:, ran].ravel(), u_error(L0, P, A, recs),
                                       per_pass(t_act[:, ran]))  # fmt: skip
        if key == "osqp":  # on the QPs of the binding samples of the OSQP run, in order
            out |= baselines(d, P, A, recs, p1s, repeats)
    return out


def baselines(d, P, A, recs, p1s, repeats: int) -> dict[str, Timing]:
    """Cold ``daqp.solve``, qpsolvers' DAQP, ``DaqpBackend.solve`` and ``OSQPBackend.solve``
    (each warm from its last solve, as in the loop) on the recorded QPs."""
    L0 = np.asarray(d.L0, float).ravel()
    Nt = L0.size
    up, lo = np.abs(recs[0].ub) < 1e30, np.abs(recs[0].lb) < 1e30
    G = np.vstack([A[up], -A[lo]])
    hs = [np.r_[rec.ub[up], -rec.lb[lo]] for rec in recs]
    qp = design_constrained(d, ConstrainedSettings())
    be, ob = DaqpBackend(), OSQPBackend()
    be.setup(qp)
    ob.setup(qp)

    def err(backend) -> float:  # the back end alone, in the order of the closed loop
        return max(
            abs(float(L0 @ (backend.solve(p1).x[:Nt] - cold_daqp(P, A, rec)[:Nt])))
            for p1, rec in zip(p1s, recs, strict=True)
        )

    errs = (err(be), err(ob))
    t_cold, t_qps, t_be, t_ob = timed(
        [
            lambda i: cold_daqp(P, A, recs[i]),
            lambda i: qpsolvers.solve_qp(P, recs[i].q, G, hs[i], solver="daqp"),
            lambda i: be.solve(p1s[i]),
            lambda i: ob.solve(p1s[i]),
        ],
        len(recs),
        repeats,
    )
    out = {"daqp_solve": Timing(t_cold), "qpsolvers_daqp": Timing(t_qps)}
    out["backend_alone"] = Timing(t_be, errs[0])
    out["osqp_alone"] = Timing(t_ob, errs[1])
    return out


def unconstrained_rows(plant, d, sd, repeats: int) -> dict[str, Timing]:
    """``DMPCController.step`` on the standard loop, its answer check, its numpy floor."""
    T = int(round(60.0 / float(d.dt)))
    r, fd = references("standard", T, float(d.dt))
    t, _, _, _ = run_loop(plant, sd, DMPCController(d), r, fd, repeats)
    row = np.random.default_rng(0).standard_normal(13)
    v = np.random.default_rng(1).standard_normal(13)
    (floor,) = timed([lambda _: float(row @ v)], T, repeats)
    return {
        "unconstrained": Timing(t.ravel(), law_error(plant, d, sd, r, fd), per_pass(t)),
        "numpy_dot": Timing(floor),
    }


def law_error(plant, d, sd, r, fd) -> float:
    """Largest ``|u - u_law|`` (V) of ``DMPCController.step`` over the loop, ``u_law`` the
    law of :meth:`~pavedesign.dmpc.DMPCDesign.law` by :func:`pavedesign.lti.apply_rows`
    (the evaluator the generated C mirrors)."""
    u_rows, _ = law_rows(d.law())
    ctrl = DMPCController(d)
    u = plant.voltage_for_load(0.5)
    x = x_prev = plant.steady_state(u)
    ctrl.reset(Measurement(0.0, x, 0.5), u)
    worst = 0.0
    for k in range(r.size):
        y = float(sd.C[0] @ x)
        u_law = apply_rows(u_rows, [*x_prev.tolist(), u, *x.tolist(), y, float(r[k])])[0]
        u_new = ctrl.step(x, y, r[k])
        worst = max(worst, abs(u_new - u_law))
        u, x_prev = u_new, x
        x = sd.A @ x + sd.B[:, 0] * u + sd.E @ (plant.nominal_disturbance + np.array([0.0, fd[k]]))
    return worst


def measure(quick: bool = False) -> dict[str, dict[str, Timing]]:
    """All rows of both designs: ``{design: {row: Timing}}``."""
    plant = pavedesign.load_model()
    res = {}
    for key, dt, r_w in DESIGNS:
        d = design_for_plant(plant, dt=dt, r_w=r_w)
        sd = plant.linearize("load_t").discretize(dt, warn=False)
        repeats = 1 if quick else (10 if key == "paper" else 3)
        res[key] = unconstrained_rows(plant, d, sd, repeats) | constrained_rows(
            plant, d, sd, repeats
        )
    return res


LABELS = {
    "unconstrained": "DMPCController.step",
    "all_osqp": "ConstrainedDMPC.step, all samples (OSQP)",
    "all_daqp": "ConstrainedDMPC.step, all samples (backend='daqp')",
    "binding_osqp": "ConstrainedDMPC.step, a limit binds (OSQP)",
    "binding_daqp": "ConstrainedDMPC.step, a limit binds (backend='daqp')",
    "backend_alone": "  DaqpBackend.solve alone, same QPs",
    "osqp_alone": "  OSQPBackend.solve alone, same QPs",
    "daqp_solve": "  baseline: daqp.solve cold, same QPs",
    "qpsolvers_daqp": "  baseline: qpsolvers.solve_qp(solver='daqp'), same QPs",
    "numpy_dot": "  baseline: one numpy.dot of the 13 law terms",
}
TARGET_OF = {"unconstrained": "unconstrained", "binding_osqp": "binding_osqp",
             "binding_daqp": "binding_daqp"}  # fmt: skip


def verdict(name: str, t: Timing) -> str:
    """``<= ceiling: met`` / ``MISSED`` of a row (empty for baselines)."""
    key = TARGET_OF.get(name)
    if key is None:
        return ""
    med, p99 = TARGETS_US[key]
    ok = t.median_us <= med and (p99 is None or t.p99_us <= p99)
    want = f"<= {med:g} us" + ("" if p99 is None else f", p99 <= {p99:g} us")
    return f"{want}: {'met' if ok else 'MISSED'}"


def check_text(name: str, t: Timing) -> str:
    """The answer check of a row: against the law (unconstrained) or a cold DAQP solve."""
    if np.isnan(t.max_du):
        return ""
    ref = "the law by apply_rows" if name == "unconstrained" else "a cold DAQP solve"
    return f"max abs(u - u_ref) = {t.max_du:.1e} V, u_ref {ref}"


def table(res: dict[str, dict[str, Timing]]) -> str:
    """The results as a markdown table (one row per design and step)."""
    head = "| design | step | median | p99 | n | ratio | ceiling | answer check |"
    lines = [head, "|---|---|---|---|---|---|---|---|"]
    missing = "n/a | n/a | 0 | | not in this checkout: ConstrainedDMPC(backend='daqp') |"
    for design, rows in res.items():
        base = rows["daqp_solve"].median_us
        for name in LABELS:
            if name not in rows:
                lines.append(f"| {design} | {LABELS[name]} | {missing} |")
                continue
            t = rows[name]
            if name == "unconstrained":
                ratio = f"{t.median_us / rows['numpy_dot'].median_us:.2f}x numpy.dot"
            else:
                ratio = "" if name == "numpy_dot" else f"{t.median_us / base:.2f}x daqp.solve"
            err = check_text(name, t)
            cells = (design, LABELS[name], f"{t.median_us:.2f} us", f"{t.p99_us:.2f} us",
                     str(t.times.size), ratio, verdict(name, t), err)  # fmt: skip
            lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="one repeat")
    args = ap.parse_args()
    print("Controller steps from Python against the solvers (2-core shared machine)")
    versions = {k: importlib.metadata.version(k) for k in ("daqp", "osqp", "qpsolvers", "numpy")}
    shown = ", ".join(f"{k} {v}" for k, v in versions.items())
    print(f"pavedesign {pavedesign.__version__}, {shown}")
    res = measure(args.quick)
    print(table(res))
    print()
    print(passes_text(res))
    errs = [t.max_du for rows in res.values() for t in rows.values() if not np.isnan(t.max_du)]
    worst = max(errs)
    print(
        f"\nlargest |u - u_daqp| of a constrained answer: {worst:.1e} V "
        f"(<= {U_TOL:g} V: {'ok' if worst <= U_TOL else 'FAILED'})"
    )


if __name__ == "__main__":
    main()
