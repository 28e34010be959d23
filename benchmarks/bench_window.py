"""Benchmark: the constraint window of ConstrainedDMPC against the accuracy and speed of
its back ends.

For each window (10, the default, to 60 samples) and each design (the paper's, dt = 0.1 s,
r_w = 1, and the fast one, dt = 0.01 s, r_w = 1e-3; both a = 0.5, N = 5, Np = 120,
0-24 V), the active loop of ``bench_constrained_step.py`` (a new reference every 0.5 s,
the force switched every 7 s, 60 s) runs once untimed with each back end (OSQP, the
default; ``backend="daqp"``, whose primal tolerance is 1e-12; and DAQP at its own
primal tolerance, 1e-6) to record the QP of every sample where the solver ran,
and once timed.  Every recorded QP is then solved by a cold ``daqp.solve`` at primal and
dual tolerances of 1e-12 and that solution certified on its own (:func:`exact`: its KKT
residual, printed): the exact optimum, against which the first input ``u0`` of the
controller's solution and of a cold ``daqp.solve`` at DAQP's default tolerances (primal
1e-6) are compared.  Printed per window: the binding steps, the median
and p99 of those steps, the largest ``|u0 - u0_exact|`` of the controller and of cold
DAQP, the largest constraint violation of the controller's solutions, and (OSQP) the
uncertified solutions.

The point: the window's rows are the Laguerre input over neighbouring samples, nearly
parallel, so beyond the default window the QP is ill-conditioned: a violation within a
solver's feasibility tolerance (about 1e-6) moves ``u0`` by up to millivolts, and OSQP's
polishing meets singular active sets (uncertified solutions, long tails).

Run: ``python benchmarks/bench_window.py`` (``--quick``: windows 10 and 20 only).
"""

from __future__ import annotations

import argparse

import daqp
import numpy as np
import scipy.optimize
from bench_constrained_step import closed_loop, references

import pavedesign
from pavedesign.dmpc import ConstrainedDMPC, design_for_plant
from pavedesign.dmpc.backends.daqp import DaqpBackend

WINDOWS = (10, 20, 30, 40, 60)
DESIGNS = (("paper", 0.1, 1.0), ("fast", 0.01, 1e-3))
#: DAQP's primal and dual tolerances of the reference solve.
EXACT_TOL = 1e-12


def exact(P, A, rec) -> tuple[np.ndarray, float]:
    """The exact optimum of the recorded QP (``lb <= A z <= ub``) and its KKT certificate.

    A cold ``daqp.solve`` at primal and dual tolerances of 1e-12, then checked on its own:
    with the rows within 1e-9 of a bound as the active set, the multipliers of least
    residual with the right signs (``scipy.optimize.nnls``) leave a stationarity residual
    ``|P z + q + A_act^T lambda| / (1 + |q|)``; the larger of it and the violation of the
    constraints is returned with ``z`` (rounding level: ``z`` is the optimum, unique
    since ``P`` is positive definite)."""
    z, _, flag, _ = daqp.solve(P, rec.q, A, rec.ub, rec.lb, primal_tol=EXACT_TOL,
                               dual_tol=EXACT_TOL)  # fmt: skip
    if flag < 1:
        raise RuntimeError(f"the reference DAQP solve failed (exit flag {flag})")
    Az = A @ z
    up = rec.ub - Az <= 1e-9 * (1.0 + np.abs(rec.ub))
    lo = Az - rec.lb <= 1e-9 * (1.0 + np.abs(rec.lb))
    G = np.vstack([A[up], -A[lo]]).T  # P z + q = -A_up^T l_up + A_lo^T l_lo, l >= 0
    g = -(P @ z + rec.q)
    res = np.linalg.norm(g) if G.shape[1] == 0 else scipy.optimize.nnls(G, g)[1]
    return z, max(float(res / (1.0 + np.linalg.norm(rec.q))), violation(A, rec, z))


def violation(A, rec, z) -> float:
    """Largest violation of ``lb <= A z <= ub``."""
    Az = A @ z
    return max(0.0, float(np.max(Az - rec.ub)), float(np.max(rec.lb - Az)))


#: The back ends compared: the OSQP default, DaqpBackend (primal_tol 1e-12 by default),
#: and DaqpBackend at DAQP's own primal tolerance.
BACKENDS = ("osqp", "daqp", "daqp, primal_tol 1e-6")


def make_backend(name: str):
    """The back end of one of :data:`BACKENDS` (a name, or a DaqpBackend)."""
    return DaqpBackend(primal_tol=1e-6) if name == BACKENDS[2] else name


def row(plant, d, sd, r, fd, window: int, backend: str) -> dict[str, float]:
    """The figures of one window and back end (see the module docstring)."""
    c = ConstrainedDMPC(d, window=window, backend=make_backend(backend))
    times, ran, _, recs, _ = closed_loop(plant, sd, c, r, fd, 1, record=True)
    P, A = np.array(c.P), np.array(c.A)
    L0 = np.asarray(d.L0, float).ravel()
    nt = L0.size
    err_c = err_d = viol = cert = 0.0
    for rec in (recs[k] for k in np.flatnonzero(ran)):
        z_ex, res = exact(P, A, rec)
        u_ex, cert = float(L0 @ z_ex[:nt]), max(cert, res)
        x_d, _, flag, _ = daqp.solve(P, rec.q, A, rec.ub, rec.lb)
        if flag < 1:
            raise RuntimeError(f"cold DAQP failed on a recorded QP (exit flag {flag})")
        err_c = max(err_c, abs(float(L0 @ rec.z[:nt]) - u_ex))
        err_d = max(err_d, abs(float(L0 @ x_d[:nt]) - u_ex))
        viol = max(viol, violation(A, rec, rec.z))
    t = times[0, ran] * 1e6
    uncert = c.backend.uncertified_count / 2 if backend == "osqp" else float("nan")
    return {"active": float(ran.sum()), "median_us": float(np.median(t)),
            "p99_us": float(np.quantile(t, 0.99)), "err_V": err_c, "err_daqp_V": err_d,
            "violation": viol, "uncertified": uncert, "certificate": cert}  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="windows 10 and 20 only")
    args = ap.parse_args()
    plant = pavedesign.load_model()
    windows = WINDOWS[:2] if args.quick else WINDOWS
    print("Constraint window against the back ends' accuracy and speed (active loop, 60 s)")
    print("| design | window | back end | binding steps | median | p99 | max abs(u0 - u0_exact) "
          "| cold daqp.solve: max abs(u0 - u0_exact) | max violation | uncertified "
          "| reference's KKT residual |")  # fmt: skip
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for name, dt, r_w in DESIGNS:
        d = design_for_plant(plant, dt=dt, r_w=r_w)
        sd = plant.linearize("load_t").discretize(dt, warn=False)
        r, fd = references("active", int(round(60.0 / dt)), dt)
        for w in windows:
            for be in BACKENDS:
                f = row(plant, d, sd, r, fd, w, be)
                unc = f"{f['uncertified']:.0f}" if be == "osqp" else ""
                print(f"| {name} | {w} | {be} | {f['active']:.0f} | {f['median_us']:.1f} us | "
                      f"{f['p99_us']:.0f} us | {f['err_V']:.1e} V | {f['err_daqp_V']:.1e} V | "
                      f"{f['violation']:.1e} | {unc} | {f['certificate']:.1e} |",
                      flush=True)  # fmt: skip


if __name__ == "__main__":
    main()
