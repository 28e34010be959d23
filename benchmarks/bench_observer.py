"""Benchmark and figures of the output-feedback DMPC (issue 15).

1. Python step time: ``DMPCController.step`` with the load-only Kalman filter
   (``dmpc_observer``, ``step(y, r)``) next to the full-state step (``dmpc``,
   ``step(x_m, y, r)``), and the same for ``ConstrainedDMPC``; the median over the samples
   of a 0.5 t -> 4 t step (60 s at dt = 0.1 s) closed on the exact ZOH plant, each sample
   the minimum over the repeats (which removes other processes' interruptions), and the
   ratio observer / full state measured in the same run.
2. The Monte Carlo of issue 15: the step on the 100 seeded +-10 % Table I plants
   (:func:`pavedesign.scenarios.perturbed_plants`, seed 0), every loop designed on the
   nominal plant (:func:`pavedesign.review.observer_monte_carlo`): worst spectral radius,
   worst steady-state error (mean load over the last 5 s of 60 s), IAE against full-state
   feedback, voltage range; and the robust-stability margin for several process noises
   (why the default is 1e-4, :mod:`pavedesign.defaults`).

Run: ``python benchmarks/bench_observer.py [--quick]`` (``--quick``: 20 plants, 3 repeats).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import pavedesign
from pavedesign.defaults import default_controller
from pavedesign.dmpc import ConstrainedDMPC
from pavedesign.estimation import design_kalman
from pavedesign.loop import Measurement
from pavedesign.review import observer_monte_carlo
from pavedesign.scenarios import perturbed_plants


def step_times(plant, ctrl, repeats: int) -> np.ndarray:
    """Per-sample step times (s) of ``ctrl`` in the closed loop, min over the repeats."""
    sd = plant.linearize("load_t").discretize(0.1, warn=False)
    E = sd.E @ plant.nominal_disturbance
    T = 601
    r = np.where(np.arange(T) * 0.1 >= 1.0, 4.0, 0.5)
    u0 = plant.voltage_for_load(0.5)
    out = np.full(T, np.inf)
    state = ctrl.feedback == "state"
    c = sd.C[0]
    for _ in range(repeats):
        x = plant.steady_state(u0)
        y = float(c @ x)
        ctrl.reset(Measurement(0.0, x, y) if state else y, u0)
        for k in range(T):
            y = float(c @ x)
            t0 = time.perf_counter()
            u = ctrl.step(x, y, r[k]) if state else ctrl.step(y, r[k])
            dt = time.perf_counter() - t0
            out[k] = min(out[k], dt)
            x = sd.A @ x + sd.B[:, 0] * min(max(u, 0.0), 24.0) + E
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    repeats, n_plants = (3, 20) if args.quick else (20, 100)
    plant = pavedesign.load_model()
    full = default_controller("dmpc", plant)
    obs = default_controller("dmpc_observer", plant)
    cfull = default_controller("dmpc_constrained", plant)
    cobs = ConstrainedDMPC(obs.design, 0.0, 24.0, observer=obs.observer)
    print("Python step time (median over 601 samples, min over repeats), us:")
    rows = []
    for label, a, b in (("DMPCController", obs, full), ("ConstrainedDMPC", cobs, cfull)):
        ta = np.median(step_times(plant, a, repeats)) * 1e6
        tb = np.median(step_times(plant, b, repeats)) * 1e6
        rows.append((label, ta, tb))
        print(f"  {label:16s} observer {ta:7.2f}  full state {tb:7.2f}  ratio {ta / tb:.2f}")
    plants = perturbed_plants(plant, n_plants, seed=0)
    mc = observer_monte_carlo(plants, obs.observer)
    print(f"Monte Carlo (load only, default Kalman filter): {mc.summary()}")
    print("robust stability against the process noise q (V^2) of the filter:")
    for q in (1e-2, 1e-3, 1e-4, 1e-5):
        kd = design_kalman(plant, obs.design, process_noise=q)
        rev = kd.review(plants)
        print(
            f"  q = {q:g}: worst spectral radius {rev['worst_spectral_radius']:.5f}, "
            f"unstable {int(rev['n_unstable'])} of {int(rev['n_plants'])}, nominal "
            f"{rev['nominal_spectral_radius']:.5f}"
        )


if __name__ == "__main__":
    main()
