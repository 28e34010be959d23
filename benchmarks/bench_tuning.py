"""Closed-loop evaluations per second of the tuning studies (issue 8).

Unconstrained Laguerre DMPC, 600-step runs (dt = 0.1 s, the paper's 60 s step
0.5 t -> 4 t), every run with its own design (a, N, r_w drawn at random, Np = 120), on
the nominal plant, unclamped (the study's voltage constraint needs the unclamped law):

1. the vectorised tuning path, :meth:`pavedesign.tuning.DMPCEvaluator.evaluate_gains`
   (pavedesign.sim.batch.simulate_batch plus the metrics: IAE, TV, peak voltage, tracking),
   in one process and on 2 cores (two processes, half the runs each);
2. a plain numpy batch loop of the same law (states as (n, R) arrays, no checks, no
   metrics) -- the "about 3.6e4 runs/s" reference of the issue;
3. the per-run Python loop: :func:`pavedesign.simulate.simulate` with a
   :class:`~pavedesign.dmpc.DMPCController`, one run at a time, plus the same metrics.

Constrained DMPC (:class:`~pavedesign.dmpc.ConstrainedDMPC`, OSQP), 600-step runs at
dt = 0.01 s with r_w = 1e-3 (the unconstrained law would ask for 52 V, so the QP is
active on the step): runs/s of the evaluation alone, and of a whole tuning study
(``run_study(..., jobs=K)``, i.e. ``pavedesign tune dmpc_constrained --jobs K``) for
each K, from the first trial start to the last trial end (worker start-up excluded)
and wall-clock.

    /work/venv/bin/python benchmarks/bench_tuning.py [--runs 8192] [--trials 24] [--jobs 1,2]
"""

from __future__ import annotations

import argparse
import multiprocessing
import os
import tempfile
import time
from pathlib import Path

import numpy as np

_EVALUATOR = None


def _dmpc_evaluator():
    from pavedesign.tuning import StudyConfig, make_evaluator

    return make_evaluator(StudyConfig("dmpc"))  # the paper's 60 s step: 600 steps at 0.1 s


def _designs(ev, R: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    a = rng.uniform(0.0, 0.9, R)
    N = rng.integers(2, 8, R)
    r_w = 10 ** rng.uniform(-2, 1, R)
    cache: dict[tuple, np.ndarray] = {}
    K = np.empty((R, 6))
    for i in range(R):
        key = (round(a[i], 2), int(N[i]), round(float(np.log10(r_w[i])), 1))
        if key not in cache:
            d = ev.design({"a": key[0], "N": key[1], "Np": 120, "r_w": 10 ** key[2], "dt": 0.1})
            cache[key] = d.K[0]
        K[i] = cache[key]
    return K


def _init_worker() -> None:
    global _EVALUATOR
    _EVALUATOR = _dmpc_evaluator()
    _EVALUATOR.evaluate_gains(np.zeros((2, 6)), 0.1)  # warm the model cache


def _chunk(K: np.ndarray) -> float:
    return float(np.sum(_EVALUATOR.evaluate_gains(K, 0.1)["iae"]))


def plain_numpy_loop(Ad, Bd, Cd, K, r, x0, u0, w):
    """The incremental law on (n, R) arrays, nothing else (the issue's reference loop)."""
    n, R = Ad.shape[0], K.shape[0]
    Kx = np.ascontiguousarray(K[:, :n].T)
    Ky = K[:, n].copy()
    X = np.repeat(x0[:, None], R, axis=1)
    Xp = X.copy()
    u = np.full(R, u0)
    Y = np.empty((r.size, R))
    U = np.empty((r.size, R))
    B = Bd[:, None]
    for k in range(r.size):
        y = Cd @ X
        u = u - np.einsum("ij,ij->j", Kx, X - Xp) - Ky * (y - r[k])
        Y[k], U[k] = y, u
        Xp = X
        X = Ad @ X + B * u + w[k][:, None]
    return Y, U


def best_of(repeat: int, fn):
    """Smallest wall-clock time of ``repeat`` calls (the machine is shared) and a result."""
    best, out = float("inf"), None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def bench_unconstrained(R: int, single: int, repeat: int = 3) -> dict[str, float]:
    from pavedesign.dmpc import DMPCController
    from pavedesign.metrics import iae, total_variation
    from pavedesign.sim import simulate

    ev = _dmpc_evaluator()
    K = _designs(ev, R)
    m = ev.models(0.1)
    T = m["t"].size
    print(f"unconstrained DMPC, {T - 1}-step runs (dt = 0.1 s), {R} runs, each its own design")
    ev.evaluate_gains(K[:8], 0.1)  # warm up

    t_vec, res = best_of(repeat, lambda: ev.evaluate_gains(K, 0.1))
    assert np.all(np.isfinite(res["iae"]))

    with multiprocessing.get_context("spawn").Pool(2, initializer=_init_worker) as pool:
        pool.map(_chunk, [K[:4], K[4:8]])  # start-up and warm-up outside the timing
        t_two, parts = best_of(repeat, lambda: pool.map(_chunk, np.array_split(K, 2)))
    total = sum(parts)
    assert abs(total - float(np.sum(res["iae"]))) <= 1e-9 * abs(total)

    w = m["d"][0] @ m["Ed"][0].T
    args = (m["Ad"][0], m["Bd"][0], m["Cd"][0], K, m["r"], ev.x0[0], ev.u0[0], w)
    t_plain, (Y, U) = best_of(repeat, lambda: plain_numpy_loop(*args))
    iae_plain = np.trapezoid(np.abs(Y.T - m["r"]), m["t"], axis=1)
    assert np.allclose(iae_plain, res["iae"], rtol=1e-9, atol=1e-12)

    design = ev.design({"a": 0.5, "N": 5, "Np": 120, "r_w": 1.0, "dt": 0.1})
    simulate(ev.plants[0], DMPCController(design), ev.scenario)  # warm up
    t0 = time.perf_counter()
    for _ in range(single):
        s = simulate(ev.plants[0], DMPCController(design), ev.scenario)
        iae(s.t, s.y - s.r), total_variation(s.u)
    t_single = (time.perf_counter() - t0) / single
    one = ev.evaluate_gains(design.K[0], 0.1)
    assert abs(one["iae"][0] - iae(s.t, s.y - s.r)) < 1e-9 * one["iae"][0]

    rates = {
        "vectorised, 1 process": R / t_vec,
        "vectorised, 2 processes (2 cores)": R / t_two,
        "plain numpy batch loop, 1 process": R / t_plain,
        "per-run simulate() loop": 1.0 / t_single,
    }
    base = rates["per-run simulate() loop"]
    for name, rate in rates.items():
        print(f"  {name:36s} {rate:10.4g} runs/s   x{rate / base:8.1f} vs per-run loop")
    two = rates["vectorised, 2 processes (2 cores)"]
    print(f"  vectorised (2 cores) / plain numpy loop: {two / rates[list(rates)[2]]:.2f}")
    print(f"  target >= 1e4 runs/s on 2 cores: {'met' if two >= 1e4 else 'NOT met'}")
    return rates


def _constrained_config():
    from pavedesign.tuning import FloatRange, StudyConfig
    from pavedesign.tuning.spaces import ConstrainedDMPCSpace

    space = ConstrainedDMPCSpace(a=0.5, N=5, Np=120, dt=0.01, r_w=FloatRange(1e-3, 1e-1, log=True))
    return StudyConfig("dmpc_constrained", space=space, duration_s=6.0, window_s=2.0)


def _init_constrained() -> None:
    global _EVALUATOR
    from pavedesign.tuning import make_evaluator

    _EVALUATOR = make_evaluator(_constrained_config())
    _EVALUATOR.evaluate(_params(1e-3))


def _params(r_w: float) -> dict[str, float]:
    return {"a": 0.5, "N": 5, "Np": 120, "dt": 0.01, "r_w": float(r_w), "window": 10}


def _constrained_run(r_w: float) -> float:
    return float(_EVALUATOR.evaluate(_params(r_w)).objectives["iae"])


def bench_constrained(trials: int, jobs: list[int], runs_per_job: int) -> None:
    import optuna

    from pavedesign.tuning import make_evaluator, run_study

    cfg = _constrained_config()
    out = make_evaluator(cfg).evaluate(_params(1e-3))
    print(
        f"\nconstrained DMPC (OSQP), 600-step runs at dt = 0.01 s (r_w = 1e-3: QP active at "
        f"{100 * out.info['qp_active_share']:.1f} % of the samples, unconstrained peak "
        f"{out.info['u_unconstrained_peak_V']:.1f} V, applied peak {out.info['u_peak_V']:.2f} V)"
    )
    ctx = multiprocessing.get_context("spawn")
    base = None
    for k in jobs:  # evaluation only: design + simulate + metrics, r_w in [1e-3, 1e-1]
        r_ws = np.geomspace(1e-3, 1e-1, runs_per_job * k)
        with ctx.Pool(k, initializer=_init_constrained) as pool:
            pool.map(_constrained_run, [1e-3] * k)
            t0 = time.perf_counter()
            pool.map(_constrained_run, r_ws, chunksize=1)
            rate = r_ws.size / (time.perf_counter() - t0)
        base = base or rate
        print(f"  evaluation, {k} process(es): {rate:8.3g} runs/s   (x{rate / base:.2f})")
    base = None
    with tempfile.TemporaryDirectory() as tmp:
        for k in jobs:  # the whole study: Optuna + SQLite + evaluation
            url = f"sqlite:///{Path(tmp) / f'jobs{k}.db'}"
            t0 = time.perf_counter()
            run_study(cfg, trials, storage=url, jobs=k, progress=False)
            wall = time.perf_counter() - t0
            study = optuna.load_study(study_name=cfg.controller, storage=url)
            done = study.get_trials(states=(optuna.trial.TrialState.COMPLETE,))
            rate = 0.0  # sum over workers of their own trials / their own busy span
            for w in {t.user_attrs["worker"] for t in done}:
                mine = [t for t in done if t.user_attrs["worker"] == w]
                span = max(t.datetime_complete for t in mine) - min(t.datetime_start for t in mine)
                rate += len(mine) / span.total_seconds()
            base = base or rate
            print(
                f"  pavedesign tune --jobs {k}: {len(done)} trials, {rate:.3g} trials/s while "
                f"the workers run (x{rate / base:.2f}), wall {wall:.1f} s incl. start-up"
            )


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", type=int, default=8192, help="runs of the vectorised path")
    p.add_argument("--single", type=int, default=20, help="runs of the per-run loop")
    p.add_argument("--repeat", type=int, default=3, help="repeats (the best is reported)")
    p.add_argument("--trials", type=int, default=24, help="trials of the constrained study")
    p.add_argument("--jobs", default="1,2", help="worker counts of the constrained study")
    p.add_argument("--runs-per-job", type=int, default=12, help="constrained runs per process")
    args = p.parse_args()
    print(f"{os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.2f}")
    bench_unconstrained(args.runs, args.single, args.repeat)
    bench_constrained(args.trials, [int(j) for j in args.jobs.split(",")], args.runs_per_job)


if __name__ == "__main__":
    main()
