"""Closed-loop runs per second of the vectorised batch path (pavedesign.sim.batch).

600-step runs (dt = 0.1 s, 60 s step 0.5 t -> 4 t) of the unconstrained Laguerre DMPC
(paper's Table II design) on the 5-state plant, each run with its own gain (the gains
scaled by factors in [0.5, 1.5], as a tuning study would), clamped to 0-24 V.
Baseline measured in the same run: the same law stepped by pavedesign.simulate one run
at a time.

    /work/venv/bin/python benchmarks/bench_batch.py [R]
"""

from __future__ import annotations

import sys
import time

import numpy as np

import pavedesign
from pavedesign.defaults import default_design
from pavedesign.dmpc import DMPCController
from pavedesign.scenarios import step_scenario
from pavedesign.sim import simulate
from pavedesign.sim.batch import simulate_batch_scenario


def main(R: int = 10_000) -> None:
    plant = pavedesign.load_model()
    design = default_design(plant)
    K0 = np.hstack([np.asarray(design.Kx)[0], np.asarray(design.Ky)[0]])
    sc = step_scenario(duration_s=59.9)  # 600 samples at 0.1 s
    Ks = K0[None, :] * np.linspace(0.5, 1.5, R)[:, None]
    simulate_batch_scenario(plant, Ks[:10], sc, 0.1)  # warm up
    times = []
    for _ in range(3):
        t0 = time.perf_counter()
        b = simulate_batch_scenario(plant, Ks, sc, 0.1)
        times.append(time.perf_counter() - t0)
    best = min(times)
    n_single = 20
    t0 = time.perf_counter()
    for _ in range(n_single):
        simulate(plant, DMPCController(design, clamp=True), sc)
    single = (time.perf_counter() - t0) / n_single
    print(f"batch: R = {R} runs of {b.y.shape[1]} steps in {best:.3f} s (best of 3)")
    print(f"batch: {R / best:,.0f} runs/s   (target >= 10,000 runs/s)")
    print(f"baseline simulate(), one run at a time: {1 / single:,.1f} runs/s")
    print(f"ratio batch / baseline: {R / best * single:,.0f}x")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 10_000)
