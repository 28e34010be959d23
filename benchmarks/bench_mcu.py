"""Microcontroller figures of every generated variant, in double and float.

Run:  python benchmarks/bench_mcu.py [--quick]

Prints the table of ``docs/codegen.md``: per variant and C type, the text size of the
controller's object and the worst-case stack of its step on x86-64 (host gcc) and on a
Cortex-M4F (``arm-none-eabi-gcc`` with ``tools.mcu.CORTEX_M4_FLAGS``), both
with the strict ``CFLAGS`` (``tools.mcu.object_report``), the software-double
calls left in the M4 object, and the time per step on x86 (the generated timing harness
``bench_main.c`` cycling 1024 measurements of a closed loop; best of 3, clock()).
The float/double time ratio is measured in the same run.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np
from bench_codegen import harness_ns  # the sibling script; it puts tools/ on sys.path

import pavedesign
from pavedesign.codegen.generate import default_controller, generate_code
from pavedesign.codegen.source import c_array, c_double
from pavedesign.dmpc import design_for_plant
from pavedesign.dmpc.constrained import ConstrainedDMPC
from pavedesign.scenarios import step_scenario
from pavedesign.sim import simulate
from tools.cmain import render_main
from tools.mcu import CORTEX_M4_FLAGS, find_arm_compiler, object_report

VARIANTS = ("dmpc", "cdmpc", "cdmpc_rate_hold", "mrac", "pid")
RATE_HOLD = {"du_min": -3.0, "du_max": 2.0, "fallback": "hold"}


def controller(variant: str, plant):
    """The Python controller of a variant (the codegen defaults; the rate-limited one as
    tests/conftest.py's ``cdmpc_rate_hold``)."""
    if variant == "cdmpc":
        return default_controller("dmpc", plant, constrained=True)
    if variant == "cdmpc_rate_hold":
        return ConstrainedDMPC(design_for_plant(plant), 0.0, 24.0, **RATE_HOLD)
    return default_controller(variant, plant)


def ns_per_step(res, py, plant, real: str, out: Path, n_steps: int) -> float:
    """Best of 3 runs of the generated bench harness on 1024 closed-loop measurements."""
    binding = res.controller
    sim = simulate(plant, py, step_scenario(0.5, 6.0, duration_s=2000 * py.dt))
    c = plant.linearize("load_t").C[0]
    idx = np.linspace(0, sim.t.size - 1, 1024).astype(int)
    y = np.array([float(c @ sim.x[i]) for i in idx])
    state = binding.feedback == "state"
    meas = np.column_stack([sim.x[idx], y]) if state else y[:, None]
    ny = meas.shape[1] - 1
    text = render_main(
        "bench_main.c.tmpl",
        VERSION=pavedesign.__version__,
        REAL=real,
        STEP_NAME=f"{binding.module.name}_step ({real})",
        CONTROLLER_HEADER=binding.header,
        N_INPUTS=meas.shape[0],
        N_MEAS=meas.shape[1],
        MEASUREMENTS="{" + ",\n".join(c_array(m, real) for m in meas) + "}",
        REFERENCES=c_array(sim.r[idx], real),
        N_STEPS=n_steps,
        STATE_TYPE=binding.state_type,
        INIT_CALL=binding.init_call("meas[0]", f"meas[0][{ny}]", c_double(sim.u[0], real)),
        STEP_CALL=binding.step_call("m", f"m[{ny}]", "r"),
    )
    return harness_ns(out, binding, out / f"bench_main_{real}.c", text)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer timing steps")
    args = ap.parse_args()
    n_steps = 200_000 if args.quick else 2_000_000
    plant = pavedesign.load_model()
    arm = find_arm_compiler()
    tmp = Path(tempfile.mkdtemp(prefix="bench_mcu_"))
    head = (
        "| variant | C type | x86-64 text (B) | x86-64 stack (B) | Cortex-M4F text (B) "
        "| Cortex-M4F stack (B) | M4 soft-double symbols | x86-64 ns/step |"
    )
    lines = [head, "|" + "---|" * 8]
    ns: dict[tuple[str, str], float] = {}
    for variant in VARIANTS:
        py = controller(variant, plant)
        for real in ("double", "float"):
            out = tmp / f"{variant}_{real}"
            res = generate_code(py, out, plant=plant, real=real)
            module = res.controller.module
            entry = f"{module.name}_step"
            x86 = object_report(module.source, entry, target="x86-64")
            m4 = object_report(
                module.source, entry, target="cortex-m4", cc=arm, extra_flags=CORTEX_M4_FLAGS
            )
            ns[variant, real] = ns_per_step(res, py, plant, real, out, n_steps)
            soft = len(m4.soft_double)
            lines.append(
                f"| {variant} | {real} | {x86.text} | {x86.stack.bytes} | {m4.text} "
                f"| {m4.stack.bytes} | {soft} | {ns[variant, real]:.0f} |"
            )
    print(f"pavedesign {pavedesign.__version__}; generated code in {tmp}\n")
    print("\n".join(lines))
    print("\nfloat / double time per step on x86-64 (same run):")
    for variant in VARIANTS:
        print(f"  {variant}: {ns[variant, 'float'] / ns[variant, 'double']:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
