"""Constrained DMPC closed-loop runs per second: compiled against Python (issue 16).

600-step runs (the 0.5 t -> 4 t step over 6 s at dt = 0.01 s) of
:class:`~pavedesign.dmpc.ConstrainedDMPC` with the fast design (r_w = 1e-3, Table II
otherwise: the unconstrained law asks for 52 V, so the QP is solved where a limit is
active), on the nominal plant, measured in the same run:

1. compiled: ``pavedesign.sim.run(ctrl, sc, plants=plant, engine="compiled")`` (the
   generated C step and the plant's ZOH step looping in C, one call per run, a full
   :class:`~pavedesign.sim.SimResult` back);
2. Python: :func:`pavedesign.sim.simulate` with the same controller (OSQP), the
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

from pavedesign.dmpc import ConstrainedDMPC, design_for_plant  # noqa: E402
from pavedesign.plant import load_model  # noqa: E402
from pavedesign.scenarios import step_scenario  # noqa: E402
from pavedesign.sim import compiled, run, simulate  # noqa: E402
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


def measure(seconds: float, *, trials: bool = True) -> dict[str, float]:
    """The figures of the module docstring (``trials``: also 3), each timed ``seconds``;
    empty when there is no compiled loop (no C compiler or a failed build)."""
    plant = load_model()
    sc = step_scenario(duration_s=6.0)
    design = design_for_plant(plant, dt=0.01, r_w=1e-3)
    ctrl = ConstrainedDMPC(design, 0.0, 24.0)
    t0 = time.perf_counter()
    builds = compiled.build_count()
    loop = compiled.compiled_loop(ctrl)
    out: dict[str, float] = {"build_s": time.perf_counter() - t0}
    if loop is None:
        return {}
    out["built"] = float(compiled.build_count() > builds)
    res_c = run(ctrl, sc, plants=plant, engine="compiled")
    res_p = simulate(plant, ConstrainedDMPC(design, 0.0, 24.0), sc)
    out["max_du_V"] = float(np.max(np.abs(res_c.u - res_p.u)))
    out["active"] = float(np.sum(res_c.telemetry["qp_skipped"] == 0.0))
    out["samples"] = float(res_c.t.size)
    c = rate(lambda: run(ctrl, sc, plants=plant, engine="compiled"), seconds)
    py_ctrl = ConstrainedDMPC(design, 0.0, 24.0)
    p = rate(lambda: simulate(plant, py_ctrl, sc), seconds)
    out.update(compiled_wall=c[0], compiled_cpu=c[1], compiled_n=c[2],
               python_wall=p[0], python_cpu=p[1], python_n=p[2])  # fmt: skip
    if trials:
        ev = make_evaluator(StudyConfig("dmpc_constrained", duration_s=6.0, window_s=2.0))
        rng = np.random.default_rng(0)

        def trial() -> None:
            a, Np, r_w = rng.uniform(0.1, 0.8), rng.integers(40, 160), 10 ** rng.uniform(-3, -1)
            params = {"a": a, "N": 5, "Np": int(Np), "r_w": r_w, "dt": 0.01, "window": 10}
            ev.evaluate(params)

        e = rate(trial, seconds)
        os.environ["PAVEDESIGN_NO_COMPILE"] = "1"
        try:
            ep = rate(trial, seconds)
        finally:
            del os.environ["PAVEDESIGN_NO_COMPILE"]
        out.update(eval_wall=e[0], eval_cpu=e[1], eval_n=e[2],
                   eval_py_wall=ep[0], eval_py_cpu=ep[1], eval_py_n=ep[2])  # fmt: skip
    out["load"] = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    return out


def main(argv: list[str] | None = None) -> dict[str, float]:
    """Run the benchmark and print its table; return the figures."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="about 1 s per figure")
    ap.add_argument("--seconds", type=float, default=5.0, help="time per figure (s)")
    args = ap.parse_args(argv)
    m = measure(1.0 if args.quick else args.seconds)
    if not m:
        print("no compiled loop (no C compiler or a failed build): nothing to compare")
        return m
    how = "built" if m["built"] else "loaded from the cache"
    print(f"constrained DMPC, 600-step runs (dt = 0.01 s, r_w = 1e-3, QP solved on "
          f"{m['active']:.0f} of {m['samples']:.0f} samples); load average {m['load']:.1f} "
          f"on {os.cpu_count()} CPUs")  # fmt: skip
    print(f"compiled loop {how} in {m['build_s']:.2f} s; max |u_C - u_py| = "
          f"{m['max_du_V']:.1e} V")  # fmt: skip
    print("| path | runs/s (wall) | runs/s (CPU time) | runs timed |")
    print("|---|---|---|---|")
    rows = [
        ("compiled: sim.run(engine='compiled') (C loop, one call per run)", "compiled"),
        ("Python: simulate() with ConstrainedDMPC (OSQP)", "python"),
        ("tuning evaluate(), a new design per trial, compiled", "eval"),
        ("tuning evaluate(), a new design per trial, Python loop (DAQP)", "eval_py"),
    ]
    for name, key in rows:
        print(f"| {name} | {m[key + '_wall']:,.0f} | {m[key + '_cpu']:,.0f} | "
              f"{m[key + '_n']:.0f} |")  # fmt: skip
    print(f"ratio compiled / Python: runs {m['compiled_wall'] / m['python_wall']:,.0f}x (wall), "
          f"{m['compiled_cpu'] / m['python_cpu']:,.0f}x (CPU); tuning evaluations "
          f"{m['eval_wall'] / m['eval_py_wall']:,.1f}x (wall), "
          f"{m['eval_cpu'] / m['eval_py_cpu']:,.1f}x (CPU)")  # fmt: skip
    print(f"target 2,000 runs/s per process: "
          f"{'met' if m['compiled_wall'] >= 2000 else 'MISSED'} on the wall clock, "
          f"{'met' if m['compiled_cpu'] >= 2000 else 'MISSED'} on CPU time")  # fmt: skip
    return m


if __name__ == "__main__":
    main()
