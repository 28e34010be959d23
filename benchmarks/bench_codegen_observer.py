"""Step time of the generated output-feedback DMPC (issue 15) next to the full-state C step.

Run:  python benchmarks/bench_codegen_observer.py [--quick]

The four generated DMPC steps of the defaults -- ``pave_dmpc`` (full state),
``pave_dmpc_obs`` (load only, steady-state Kalman filter), ``pave_cdmpc`` (full state,
constrained) and ``pave_dmpc_obs`` with ``--constrained`` -- each timed in its own closed
loop (``saturating_scenario`` of ``bench_codegen.py``: 2000 samples at 0.1 s with the 24 V
and 0 V limits reached; the observer loops with the default pressure transducer's noise),
the measurements replayed by the timing harness of ``bench_codegen.py``
(``bench_reset_main.c.tmpl``, clock(), best of three), next to the Python step on the
same inputs (perf_counter_ns) and the ratio observer / full state of the same run.
Compiled with -std=c99 -Wall -Wextra -Werror -pedantic -ffp-contract=off -O2.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np
from bench_codegen import bench_harness, python_ns, saturating_scenario

import pavedesign
from pavedesign.codegen.generate import default_controller, generate_code
from pavedesign.estimation import default_sensor_noise
from pavedesign.loop import Measurement
from pavedesign.sim import simulate


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer timing steps")
    args = ap.parse_args()
    scale = 0.1 if args.quick else 1.0
    plant = pavedesign.load_model()
    tmp = Path(tempfile.mkdtemp(prefix="bench_codegen_observer_"))
    print(f"pavedesign {pavedesign.__version__}; generated code and harnesses in {tmp}")
    c_load = plant.linearize("load_t").C[0]
    sc = saturating_scenario(0.1, 2000)
    rows_out = {}
    for constrained in (False, True):
        full = default_controller("dmpc", plant, constrained=constrained)
        obs = default_controller("dmpc", plant, constrained=constrained, observer=True)
        tag = "cdmpc" if constrained else "dmpc"
        n_steps = int((2e6 if constrained else 2e7) * scale)
        # full state: its own closed loop, (x, y) per sample
        res = generate_code(full, tmp / tag, plant=plant, scenario=sc)
        sim = simulate(plant, full, sc)
        rows = [list(sim.x[i]) + [float(c_load @ sim.x[i])] for i in range(sim.t.size)]
        refs = [float(v) for v in sim.r]
        c_ns = bench_harness(tmp / tag, res.controller, rows, refs,
                             [list(sim.x[0])] * len(rows), [float(sim.u[0])] * len(rows),
                             False, n_steps, "loop")  # fmt: skip
        steps = [(np.array(r[:5]), r[5], ref) for r, ref in zip(rows, refs, strict=True)]
        full.reset(Measurement(0.0, sim.x[0], rows[0][5]), float(sim.u[0]))
        rows_out[f"{tag} full state"] = (c_ns, python_ns(full, steps, True))
        # load only: its own closed loop with sensor noise, the noisy load per sample
        res = generate_code(obs, tmp / f"{tag}_obs", plant=plant, scenario=sc)
        sim = simulate(plant, obs, sc, sensor_noise=default_sensor_noise(plant), seed=0)
        y = [float(v) for v in sim.y_measured]
        refs = [float(v) for v in sim.r]
        c_ns = bench_harness(tmp / f"{tag}_obs", res.controller, [[v] for v in y], refs,
                             [[y[0]]] * len(y), [float(sim.u[0])] * len(y), False, n_steps,
                             "loop")  # fmt: skip
        obs.reset(y[0], float(sim.u[0]))
        steps = [(None, v, ref) for v, ref in zip(y, refs, strict=True)]
        rows_out[f"{tag} observer (load only)"] = (c_ns, python_ns(obs, steps, False))
    print("\n== per-step time (ns) in closed loop, C and Python in this run ==")
    print(f"{'step':<30} {'C ns':>9} {'Python ns':>11} {'Py/C':>7} {'C vs full state':>16}")
    for label, (c_ns, py_ns) in rows_out.items():
        base = rows_out[label.split()[0] + " full state"][0]
        print(f"{label:<30} {c_ns:>9.1f} {py_ns:>11.0f} {py_ns / c_ns:>6.0f}x "
              f"{c_ns / base:>15.2f}x")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
