"""Constrained DMPC closed-loop runs per second: compiled against Python (issue 16).

600-step runs (the 0.5 t -> 4 t step over 6 s at dt = 0.01 s) of
:class:`~pavedesign.dmpc.ConstrainedDMPC` with the fast design (r_w = 1e-3, Table II
otherwise: the unconstrained law asks for 52 V, so the QP is solved where a limit is
active), on the nominal plant, measured in the same run:

1. compiled: :func:`pavedesign.codegen.cdmpc_loop.simulate_constrained` (the generated C
   step and the plant's ZOH step looping in C, one call per run, a full
   :class:`~pavedesign.simulate.SimResult` back);
2. Python: :func:`pavedesign.simulate.simulate` with the same controller (OSQP), the
   per-sample loop that tuning used before;
3. the tuning evaluation itself: :meth:`ConstrainedDMPCEvaluator.evaluate` of trials
   with a new design each (a, r_w, Np drawn; N = 5 and the window fixed: one shape, one
   build), compiled and with ``PAVEDESIGN_NO_COMPILE=1`` (the Python loop), runs/s
   counting one run per trial (one plant).

Runs per second are given on the wall clock and on the process's CPU time (the machine is
shared: other jobs take cores, and the CPU-time figure is what one process would do on a
core of its own); the answers of 1 and 2 are compared (largest |u_C - u_py|).  The first
call's build (or load of the cached build) is timed apart and not counted.

    /work/venv/bin/python benchmarks/bench_constrained_runs.py [--quick] [--seconds 5]
"""

from __future__ import annotations

import argparse
import os
import time

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402

from pavedesign.codegen import cdmpc_loop  # noqa: E402
from pavedesign.dmpc import ConstrainedDMPC, design_for_plant  # noqa: E402
from pavedesign.plant import load_model  # noqa: E402
from pavedesign.scenarios import step_scenario  # noqa: E402
from pavedesign.simulate import simulate  # noqa: E402
from pavedesign.tuning import StudyConfig, make_evaluator  # noqa: E402


def rate(fn, seconds: float, min_calls: int = 3) -> tuple[float, float, int]:
    """``(calls/s wall, calls/s CPU, calls)`` of ``fn()`` repeated for ``seconds``."""
    fn()  # warm-up
    n = 0
    w0, c0 = time.perf_counter(), time.process_time()
    while n < min_calls or time.perf_counter() - w0 < seconds:
        fn()
        n += 1
    wall, cpu = time.perf_counter() - w0, time.process_time() - c0
    return n / wall, n / max(cpu, 1e-9), n


def main(argv: list[str] | None = None) -> dict[str, float]:
    """Run the benchmark and print its table; return the figures."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="about 1 s per figure")
    ap.add_argument("--seconds", type=float, default=5.0, help="time per figure (s)")
    args = ap.parse_args(argv)
    seconds = 1.0 if args.quick else args.seconds
    plant = load_model()
    sc = step_scenario(duration_s=6.0)
    design = design_for_plant(plant, dt=0.01, r_w=1e-3)
    ctrl = ConstrainedDMPC(design, 0.0, 24.0)

    t0 = time.perf_counter()
    builds = cdmpc_loop.build_count()
    loop = cdmpc_loop.compiled_loop(ctrl)
    t_build = time.perf_counter() - t0
    if loop is None:
        print("no compiled loop (no C compiler or a failed build): nothing to compare")
        return {}
    how = "built" if cdmpc_loop.build_count() > builds else "loaded from the cache"
    res_c = cdmpc_loop.simulate_constrained(plant, ctrl, sc)
    res_p = simulate(plant, ConstrainedDMPC(design, 0.0, 24.0), sc)
    du = float(np.max(np.abs(res_c.u - res_p.u)))
    active = int(np.sum(res_c.telemetry["qp_skipped"] == 0.0))

    c_wall, c_cpu, c_n = rate(lambda: cdmpc_loop.simulate_constrained(plant, ctrl, sc), seconds)
    py_ctrl = ConstrainedDMPC(design, 0.0, 24.0)
    p_wall, p_cpu, p_n = rate(lambda: simulate(plant, py_ctrl, sc), seconds)

    ev = make_evaluator(StudyConfig("dmpc_constrained", duration_s=6.0, window_s=2.0))
    rng = np.random.default_rng(0)

    def trial() -> None:
        ev.evaluate({"a": float(rng.uniform(0.1, 0.8)), "N": 5,
                     "Np": int(rng.integers(40, 160)), "r_w": float(10 ** rng.uniform(-3, -1)),
                     "dt": 0.01, "window": 10})  # fmt: skip

    e_wall, e_cpu, e_n = rate(trial, seconds)
    os.environ["PAVEDESIGN_NO_COMPILE"] = "1"
    try:
        ep_wall, ep_cpu, ep_n = rate(trial, seconds)
    finally:
        del os.environ["PAVEDESIGN_NO_COMPILE"]

    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"constrained DMPC, 600-step runs (dt = 0.01 s, r_w = 1e-3, QP solved on "
          f"{active} of {res_c.t.size} samples); load average {load:.1f} on "
          f"{os.cpu_count()} CPUs")  # fmt: skip
    print(f"compiled loop {how} in {t_build:.2f} s; max |u_C - u_py| = {du:.1e} V")
    print("| path | runs/s (wall) | runs/s (CPU time) | runs timed |")
    print("|---|---|---|---|")
    rows = [
        ("compiled: simulate_constrained (C loop, one call per run)", c_wall, c_cpu, c_n),
        ("Python: simulate() with ConstrainedDMPC (OSQP)", p_wall, p_cpu, p_n),
        ("tuning evaluate(), a new design per trial, compiled", e_wall, e_cpu, e_n),
        ("tuning evaluate(), a new design per trial, Python loop", ep_wall, ep_cpu, ep_n),
    ]
    for name, w, c, n in rows:
        print(f"| {name} | {w:,.0f} | {c:,.0f} | {n} |")
    print(f"ratio compiled / Python: runs {c_wall / p_wall:,.0f}x (wall), "
          f"{c_cpu / p_cpu:,.0f}x (CPU); tuning evaluations {e_wall / ep_wall:,.0f}x (wall), "
          f"{e_cpu / ep_cpu:,.0f}x (CPU)")  # fmt: skip
    print(f"target 2,000 runs/s per process: {'met' if c_wall >= 2000 else 'MISSED'} on the "
          f"wall clock, {'met' if c_cpu >= 2000 else 'MISSED'} on CPU time")  # fmt: skip
    return {
        "compiled_runs_per_s": c_wall, "compiled_runs_per_cpu_s": c_cpu,
        "python_runs_per_s": p_wall, "python_runs_per_cpu_s": p_cpu,
        "eval_compiled_per_s": e_wall, "eval_python_per_s": ep_wall, "max_du_V": du,
    }  # fmt: skip


if __name__ == "__main__":
    main()
