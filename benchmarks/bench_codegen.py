"""Benchmark and agreement figures of the generated C controllers.

Run:  /work/venv/bin/python benchmarks/bench_codegen.py [--quick]

1. Agreement with the Python controllers, measured in this run:
   - max relative error of the C step over 10^4 random inputs (state carried,
     saturations and bad samples included), relative to max(|u|, 1 V);
   - max |u_C - u_Python| (V) over a 10^4-step closed loop (the generated
     example_main.c against pavedesign.simulate), saturating at 0 and 24 V.
2. Per-step time of the generated C step (a generated timing harness, clock()),
   next to the Python step on the same inputs (time.perf_counter_ns), and the ratio.
   For the constrained DMPC: a closed-loop mix (most steps need no QP: the
   unconstrained optimum is feasible); the same loop timed step by step (each step
   repeated from its stored state, bench_steps_main.c), median and p99 of the steps
   that solve a QP and median of the skipped ones, next to the Python controller's
   steps of the same kind (perf_counter_ns per step); and steps whose QP has an
   active constraint started cold (the controller re-initialised before each step,
   init included).  Instruction counts of the QP steps:
   valgrind --tool=callgrind <harness> 1 (functions bench_qp_step, bench_other_step).

Targets (issue 7): unconstrained DMPC under 100 ns/step; constrained a few us.
Everything is compiled with -std=c99 -Wall -Wextra -Werror -pedantic
-ffp-contract=off -O2.
"""

from __future__ import annotations

import argparse
import io
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import pavedesign
from pavedesign.codegen.build import compile_executable, compile_shared
from pavedesign.codegen.ctypes_api import CDmpc, CMrac, CPid
from pavedesign.codegen.generate import generate_code
from pavedesign.codegen.source import c_array
from pavedesign.defaults import CODEGEN_CLAMP, default_controller, default_design
from pavedesign.dmpc import DMPCController
from pavedesign.dmpc.constrained import ConstrainedDMPC
from pavedesign.loop import Measurement
from pavedesign.scenarios import Scenario
from pavedesign.sim import simulate

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # the checkout's tools/ (not in the wheel), for its C mains
    sys.path.insert(0, str(ROOT))


def saturating_scenario(dt: float, n: int = 10_000) -> Scenario:
    """n samples: steps, an unreachable 9 t (24 V), -0.5 t (0 V), a force and a pump drop."""
    T = n * dt
    t_lv = np.array([0.0, 0.001, 0.1, 0.25, 0.4, 0.55, 0.7]) * T
    t_lv[1] = 1.0 if T > 100 else 10 * dt
    r_lv = np.array([0.5, 4.0, 9.0, -0.5, 6.0, 1.0, 3.0])

    def reference(t):
        t = np.asarray(t, dtype=float)
        return r_lv[np.searchsorted(t_lv, t, side="right") - 1].astype(float)

    def disturbance(t):
        t = np.asarray(t, dtype=float)
        out = np.zeros((t.size, 2))
        out[:, 0] = np.where((t >= 0.6 * T) & (t < 0.65 * T), -0.18e-3, 0.0)
        out[:, 1] = np.where((t >= 0.3 * T) & (t < 0.32 * T), 2500.0, 0.0)
        return out

    return Scenario("saturating", T, reference, disturbance, "benchmark closed loop")


def random_inputs(rng, plant, n):
    """Measurements around the plant's range: saturating references, 2 % bad samples."""
    x_0, x_1 = plant.steady_state(0.0), plant.steady_state(1.0)
    c = plant.linearize("load_t").C[0]
    out = []
    for _ in range(n):
        x = (x_0 + rng.uniform(-2.0, 26.0) * (x_1 - x_0)) * (1 + rng.normal(size=5) * 0.05)
        y = float(c @ x) + rng.normal() * 0.02
        r = float(rng.choice([rng.uniform(0.0, 8.0), 9.0, -1.0]))
        if rng.random() < 0.01:
            x = x.copy()
            x[rng.integers(5)] = np.nan
        elif rng.random() < 0.01:
            y = float("nan")
        out.append((x, y, r))
    return out


def rel(a: float, b: float) -> float:
    return abs(a - b) / max(abs(b), 1.0)


def agreement(name, py, cstep, creset, inputs, plant, state_feedback, resync=None):
    """Max relative error over the inputs (both stepped in lock-step, reset every 500)."""
    rng = np.random.default_rng(1)
    worst = 0.0
    for k, (x, y, r) in enumerate(inputs):
        if k % 500 == 0:
            v = rng.uniform(0.0, 24.0)
            x0 = plant.steady_state(v)
            y0 = float(plant.output("load_t", x0))
            py.reset(Measurement(0.0, x0, y0), v)
            creset(x0, y0, v)
        u_py = py.step(x, y, r) if state_feedback else py.step(y, r)
        u_c = cstep(x, y, r)
        if resync is not None and resync():
            creset(x, float(plant.output("load_t", x)), u_c)
            py.reset(Measurement(0.0, x, 0.0), u_c)
            continue
        worst = max(worst, rel(u_c, u_py))
    return worst


def closed_loop(res, plant, py) -> float:
    exe = res.build_example()
    out = subprocess.run([str(exe)], capture_output=True, text=True, check=True).stdout
    data = np.loadtxt(io.StringIO(out), delimiter=",", skiprows=1)
    sim = simulate(plant, py, saturating_scenario(py.dt))
    return float(np.max(np.abs(data[:, 3] - sim.u))), data.shape[0]


def bench_harness(out: Path, binding, rows, refs, init_x, init_u, reset, n_steps, label):
    """Write, compile and run the timing harness; return ns/step."""
    nx_init = len(init_x[0])
    fb_state = binding.feedback == "state"
    n_meas = len(rows[0])
    from tools.cmain import render_main

    text = render_main(
        "bench_reset_main.c.tmpl",
        STEP_NAME=f"{binding.module.name}_step ({label})",
        VERSION=pavedesign.__version__,
        CONTROLLER_HEADER=binding.header,
        N_INPUTS=len(rows),
        N_MEAS=n_meas,
        NX_INIT=nx_init,
        RESET=1 if reset else 0,
        MEASUREMENTS="{" + ",\n".join(c_array(r) for r in rows) + "}",
        REFERENCES=c_array(refs),
        INIT_X="{" + ",\n".join(c_array(r) for r in init_x) + "}",
        INIT_U=c_array(init_u),
        N_STEPS=n_steps,
        STATE_TYPE=binding.state_type,
        INIT_CALL=binding.init_call("x0", "x0[0]", "u0"),
        STEP_CALL=binding.step_call("m", f"m[{n_meas - 1}]" if fb_state else "m[0]", "r"),
    )
    return harness_ns(out, binding, out / f"bench_{binding.module.name}_{label}.c", text)


def harness_ns(out: Path, binding, src: Path, text: str) -> float:
    """Write the timing harness ``text`` to ``src``, compile it with the controller in
    ``out`` and run it three times; the best ns/step it prints (also bench_mcu.py's)."""
    src.write_text(text, encoding="utf-8")
    exe = compile_executable([src, binding.module.source], out / src.stem, include_dirs=[out])
    best = np.inf
    for _ in range(3):
        line = subprocess.run([str(exe)], capture_output=True, text=True, check=True).stdout
        best = min(best, float(line.split()[1]))
    return best


def step_times(out: Path, binding, rows, refs, x0, u0, reps: int):
    """Time every step of a closed loop of the generated constrained DMPC on its own.

    Returns ``(stage, ns, exe)``: the QP stage of each step (0: no QP) and its time in
    ns (best of three runs of ``reps`` repetitions from the stored state), and the
    harness (``exe 1`` under ``valgrind --tool=callgrind`` counts the instructions of
    the QP steps, function ``bench_qp_step``, and of the others, ``bench_other_step``).
    """
    from tools.cmain import render_main

    text = render_main(
        "bench_steps_main.c.tmpl",
        VERSION=pavedesign.__version__,
        N_INPUTS=len(rows),
        N_MEAS=len(rows[0]),
        MEASUREMENTS="{" + ",\n".join(c_array(r) for r in rows) + "}",
        REFERENCES=c_array(refs),
        INIT_X=c_array(x0),
        INIT_U=repr(float(u0)),
        REPS=reps,
    )
    src = out / "bench_steps_cdmpc.c"
    src.write_text(text, encoding="utf-8")
    exe = compile_executable([src, binding.module.source], out / src.stem, include_dirs=[out])
    best = None
    for _ in range(3):
        lines = subprocess.run([str(exe)], capture_output=True, text=True, check=True).stdout
        data = np.array([[float(v) for v in ln.split()[1:]] for ln in lines.splitlines()
                         if ln.startswith("step ")])  # fmt: skip
        best = data if best is None else np.minimum(best, data)
    return best[:, 1].astype(int), best[:, 3], exe


def python_ns(py, steps, state_feedback, reset_rows=None) -> float:
    best = np.inf
    for _ in range(3):
        t0 = time.perf_counter_ns()
        for i, (x, y, r) in enumerate(steps):
            if reset_rows is not None:
                xp, up = reset_rows[i]
                py.reset(Measurement(0.0, xp, 0.0), up)
            if state_feedback:
                py.step(x, y, r)
            else:
                py.step(y, r)
        best = min(best, (time.perf_counter_ns() - t0) / len(steps))
    return best


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer timing steps")
    args = ap.parse_args()
    scale = 0.1 if args.quick else 1.0
    plant = pavedesign.load_model()
    design = default_design(plant)
    ctrls = {
        "dmpc": default_controller("dmpc", plant, clamp=CODEGEN_CLAMP),
        "cdmpc": default_controller("dmpc_constrained", plant),
        "mrac": default_controller("mrac", plant),
        "pid": default_controller("pid", plant),
    }
    rng = np.random.default_rng(0)
    inputs = random_inputs(rng, plant, 10_000)
    tmp = Path(tempfile.mkdtemp(prefix="bench_codegen_"))
    print(f"pavedesign {pavedesign.__version__}; generated code and harnesses in {tmp}")
    print("\n== agreement with the Python controllers ==")
    print(f"{'controller':<8} {'max rel err (1e4 random)':>26} {'closed-loop max|du| V':>22}")
    gens = {}
    for name, py in ctrls.items():
        out = tmp / name
        res = generate_code(py, out, plant=plant, scenario=saturating_scenario(py.dt))
        lib = compile_shared([res.controller.module.source], out / f"lib{name}.so")
        gens[name] = res
        if name in ("dmpc", "cdmpc"):
            c = CDmpc(lib, prefix=res.controller.module.name)
            resync = (lambda c=c: c.state.status == 8) if name == "cdmpc" else None
            worst = agreement(
                name, py, lambda x, y, r, c=c: c.step(x, y, r),
                lambda x0, y0, u0, c=c: c.init(x0, u0), inputs, plant, True, resync,
            )  # fmt: skip
        else:
            c = (CMrac if name == "mrac" else CPid)(lib)
            worst = agreement(
                name, py, lambda x, y, r, c=c: c.step(y, r),
                lambda x0, y0, u0, c=c: c.init(y0, u0), inputs, plant, False,
            )  # fmt: skip
        du, n = closed_loop(res, plant, type(py)(design, 0.0, 24.0) if name == "cdmpc" else py)
        print(f"{name:<8} {worst:>26.3e} {du:>22.3e}   ({n} samples at dt = {py.dt:g} s)")

    print("\n== per-step time (ns), C vs Python in this run ==")
    print(f"{'step':<36} {'C ns':>10} {'Python ns':>12} {'ratio':>8}")
    sim = simulate(plant, DMPCController(design, clamp=True), saturating_scenario(0.1, 2000))
    c = plant.linearize("load_t").C[0]
    idx = np.linspace(0, sim.t.size - 1, 1024).astype(int)
    loop_rows = [list(sim.x[i]) + [float(c @ sim.x[i])] for i in idx]
    loop_refs = [float(sim.r[i]) for i in idx]
    x0 = [list(sim.x[0])]
    u0 = [float(sim.u[0])]
    steps = [(np.array(r[:5]), r[5], ref) for r, ref in zip(loop_rows, loop_refs, strict=True)]

    def report(label, c_ns, py_ns):
        print(f"{label:<36} {c_ns:>10.1f} {py_ns:>12.0f} {py_ns / c_ns:>7.0f}x")

    n_fast = int(2e7 * scale)
    py = ctrls["dmpc"]
    py.reset(Measurement(0.0, sim.x[0], 0.0), float(sim.u[0]))
    report(
        "dmpc (unconstrained)",
        bench_harness(tmp / "dmpc", gens["dmpc"].controller, loop_rows, loop_refs,
                      x0 * 1024, u0 * 1024, False, n_fast, "loop"),
        python_ns(py, steps, True),
    )  # fmt: skip
    # the constrained controller's own closed loop: a mix of skipped and QP steps
    csim = simulate(plant, ConstrainedDMPC(design, 0.0, 24.0), saturating_scenario(0.1, 2000))
    c_rows = [list(csim.x[i]) + [float(c @ csim.x[i])] for i in range(csim.t.size)]
    c_refs = [float(v) for v in csim.r]
    c_steps = [(np.array(r[:5]), r[5], ref) for r, ref in zip(c_rows, c_refs, strict=True)]
    qp_share = float(np.mean(csim.telemetry["qp_skipped"] == 0.0))
    py = ConstrainedDMPC(design, 0.0, 24.0)
    py.reset(Measurement(0.0, csim.x[0], 0.0), float(csim.u[0]))
    report(
        f"cdmpc closed loop ({100 * qp_share:.0f} % QP steps)",
        bench_harness(tmp / "cdmpc", gens["cdmpc"].controller, c_rows, c_refs,
                      [list(csim.x[0])] * len(c_rows), [float(csim.u[0])] * len(c_rows),
                      False, int(2e6 * scale), "loop"),
        python_ns(py, c_steps, True),
    )  # fmt: skip
    # the same closed loop step by step: QP steps and skipped steps apart, C and Python
    reps = max(int(200 * scale), 20)
    stage, c_ns, _ = step_times(tmp / "cdmpc", gens["cdmpc"].controller, c_rows, c_refs,
                                list(csim.x[0]), float(csim.u[0]), reps)  # fmt: skip
    py.reset(Measurement(0.0, csim.x[0], 0.0), float(csim.u[0]))
    py_ns, py_qp = [], []
    for x, y, r in c_steps:
        t0 = time.perf_counter_ns()
        py.step(x, y, r)
        py_ns.append(time.perf_counter_ns() - t0)
        py_qp.append(py.last_qp is not None and not py.last_qp.skipped)
    py_ns, py_qp, qp = np.array(py_ns, float), np.array(py_qp), stage != 0
    for label, cm, pm in (
        (f"cdmpc loop QP steps ({qp.sum()}) median", np.median(c_ns[qp]), np.median(py_ns[py_qp])),
        ("cdmpc loop QP steps p99", np.percentile(c_ns[qp], 99), np.percentile(py_ns[py_qp], 99)),
        (f"cdmpc loop skipped ({(~qp).sum()}) median", np.median(c_ns[~qp]),
         np.median(py_ns[~py_qp])),
    ):  # fmt: skip
        report(label, cm, pm)
    print(f"  (stages of the C loop's QP steps, 1 dense / 2 qrqp / 3 recovery / 4 fallback: "
          f"{np.bincount(stage[qp], minlength=5)[1:].tolist()})")  # fmt: skip
    # steps whose QP has an active constraint (from the random inputs)
    chk = ConstrainedDMPC(design, 0.0, 24.0)
    qrng = np.random.default_rng(5)
    act_rows, act_refs, act_x, act_u, act_steps, act_reset = [], [], [], [], [], []
    while len(act_rows) < 256:
        xp = plant.steady_state(qrng.uniform(0.0, 24.0))
        up = qrng.uniform(0.0, 24.0)
        x, y, r = random_inputs(qrng, plant, 1)[0]
        if not (np.all(np.isfinite(x)) and np.isfinite(y)):
            continue
        chk.reset(Measurement(0.0, xp, 0.0), up)
        chk.step(x, y, r)
        if chk.last_qp is None or chk.last_qp.skipped:
            continue
        act_rows.append(list(x) + [y])
        act_refs.append(r)
        act_x.append(list(xp))
        act_u.append(up)
        act_steps.append((x, y, r))
        act_reset.append((xp, up))
    report(
        "cdmpc QP with active constraint",
        bench_harness(tmp / "cdmpc", gens["cdmpc"].controller, act_rows, act_refs,
                      act_x, act_u, True, int(2e5 * scale), "active"),
        python_ns(ConstrainedDMPC(design, 0.0, 24.0), act_steps, True, act_reset),
    )  # fmt: skip
    for name in ("mrac", "pid"):
        py = ctrls[name]
        py.reset(Measurement(0.0, sim.x[0], loop_rows[0][5]), float(sim.u[0]))
        rows = [[r[5]] for r in loop_rows]
        report(
            name,
            bench_harness(tmp / name, gens[name].controller, rows, loop_refs,
                          [[loop_rows[0][5]]] * 1024, u0 * 1024, False, n_fast, "loop"),
            python_ns(py, steps, False),
        )  # fmt: skip
    print("\ntargets: dmpc < 100 ns/step; constrained dmpc a few us/step")
    return 0


if __name__ == "__main__":
    sys.exit(main())
