"""Benchmark: time to design the Laguerre DMPC gain vs. the classical DMPC (issue 3).

Prints the median and p99 of ``design_dmpc`` on the paper's settings (a = 0.5,
N = 5, Np = 120, dt = 0.1 s, 6-state augmented plant) and, measured in the same run,
the classical DMPC of Wang ch. 1 with Nc = Np = 120 (the paper's claim that Laguerre
functions lower the computational cost) and a plain numpy recursion of Eq. 35-38
(accumulating phi Q phi^T each step).  Also prints the equivalence errors of the
limits a = 0 (classical DMPC) and N = Np = 300 (discrete LQR).

Run: ``/work/venv/bin/python benchmarks/bench_dmpc_design.py``
"""

from __future__ import annotations

import time

import numpy as np
import scipy.linalg

import pavedesign
from pavedesign.defaults import default_design
from pavedesign.dmpc import DEFAULT_R_W, classical_dmpc, design_dmpc
from pavedesign.laguerre import laguerre_network
from pavedesign.review import design_review


def timeit(fn, repeat: int) -> np.ndarray:
    for _ in range(min(20, repeat)):
        fn()
    out = np.empty(repeat)
    for i in range(repeat):
        t0 = time.perf_counter()
        fn()
        out[i] = time.perf_counter() - t0
    return out


def plain_recursion(Ae, Be, Ce, a, N, Np, r_w):
    """Eq. 35-38 with the full Q = Ce^T Ce accumulated every step (no rank-one trick)."""
    A_l, L0 = laguerre_network(a, N)
    Q = Ce.T @ Ce
    phiT = Be @ L0[None, :]
    L = L0.copy()
    Am = Ae.copy()
    Omega = np.zeros((N, N))
    Psi = np.zeros((N, Ae.shape[0]))
    for _ in range(Np):
        Omega += phiT.T @ Q @ phiT
        Psi += phiT.T @ Q @ Am
        L = A_l @ L
        phiT = Ae @ phiT + Be @ L[None, :]
        Am = Ae @ Am
    Omega += r_w * np.eye(N)
    return L0[None, :] @ np.linalg.solve(Omega, Psi)


def main() -> None:
    plant = pavedesign.load_model()
    sd = plant.linearize("load_t").discretize(0.1, warn=False)
    A, B, C = sd.A, sd.B, sd.C
    r_w = DEFAULT_R_W
    d = design_dmpc(A, B, C, a=0.5, N=5, Np=120, r_w=r_w, dt=0.1)
    Ae, Be, Ce = d.Ae, d.Be, d.Ce

    t_lag = timeit(lambda: design_dmpc(A, B, C, a=0.5, N=5, Np=120, r_w=r_w, dt=0.1), 1000)
    t_plain = timeit(lambda: plain_recursion(Ae, Be, Ce, 0.5, 5, 120, r_w), 300)
    t_cls = timeit(lambda: classical_dmpc(Ae, Be, Ce, Nc=120, Np=120, r_w=r_w), 300)

    def row(name, t):
        med, p99 = np.median(t) * 1e6, np.quantile(t, 0.99) * 1e6
        print(f"{name:<48s} median {med:8.1f} us   p99 {p99:8.1f} us")

    print("Design time, paper settings (a = 0.5, N = 5, Np = 120, dt = 0.1 s, n_e = 6)")
    row("design_dmpc (Laguerre, full design object)", t_lag)
    row("plain numpy recursion of Eq. 35-38 (gain only)", t_plain)
    row("classical DMPC, Nc = Np = 120 (gain only)", t_cls)
    lag = np.median(t_lag)
    print(f"ratio classical(Nc=120) / Laguerre design_dmpc : {np.median(t_cls) / lag:6.2f}")
    print(f"ratio plain recursion / Laguerre design_dmpc   : {np.median(t_plain) / lag:6.2f}")
    print(f"target design_dmpc < 1 ms: {'met' if np.median(t_lag) < 1e-3 else 'MISSED'}")
    k_plain = plain_recursion(Ae, Be, Ce, 0.5, 5, 120, r_w)
    print(f"|K - K_plain| / |K| = {np.max(np.abs(d.K - k_plain)) / np.max(np.abs(k_plain)):.2e}")

    print("\nEquivalences")
    for Nc in (5, 20):
        d0 = design_dmpc(A, B, C, a=0.0, N=Nc, Np=120, r_w=r_w)
        kc = classical_dmpc(Ae, Be, Ce, Nc=Nc, Np=120, r_w=r_w).K
        err = np.max(np.abs(d0.K - kc)) / np.max(np.abs(kc))
        print(f"a = 0, N = Nc = {Nc:<3d} vs classical DMPC: rel. error {err:.2e}")
    for rw in (r_w, 0.1):
        dl = design_dmpc(A, B, C, a=0.0, N=300, Np=300, r_w=rw)
        P = scipy.linalg.solve_discrete_are(Ae, Be, Ce.T @ Ce, np.array([[rw]]))
        klqr = np.linalg.solve(rw + Be.T @ P @ Be, Be.T @ P @ Ae)
        err = np.max(np.abs(dl.K - klqr)) / np.max(np.abs(klqr))
        print(f"a = 0, N = Np = 300, r_w = {rw:g} vs DARE LQR: rel. error {err:.2e}")

    print(f"\nPaper design (a = 0.5, N = 5, Np = 120, dt = 0.1 s, r_w = {r_w:g})")
    print("closed-loop eigenvalues:", np.array2string(np.sort_complex(d.eigenvalues), precision=5))
    print(design_review(default_design(plant), 0.5, 4.0))


if __name__ == "__main__":
    main()
