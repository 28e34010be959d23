"""Recovery times of the default controllers after the faults of issue 20.

Each controller runs the step 0.5 t -> 4 t at 1 s for ``DURATION_S`` and, in a second
run, sees one fault at ``T_FAULT`` s (the plant is untouched; only the value the
controller receives changes, :func:`pavedesign.loop.with_faults`).  The recovery time
(:func:`pavedesign.metrics.recovery_time`) is the time after the fault until the load
stays within 2 % of the set-point (0.08 t) of the fault-free run; for the MRAC the
second figure is the time until the load stays within 2 % of its reference model.

    python benchmarks/fault_recovery.py            # the default controllers (guarded)
    python benchmarks/fault_recovery.py --no-limits  # without the plausibility limits
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from pavedesign.defaults import CONTROLLERS, default_controller
from pavedesign.loop import with_faults
from pavedesign.metrics import recovery_time
from pavedesign.plant import load_model
from pavedesign.scenarios import step_scenario
from pavedesign.sim import simulate

T_FAULT = 100.0
DURATION_S = 1300.0
R1 = 4.0
BAND = 0.02 * R1

#: fault name -> (signal, value, duration in s)
FAULTS: dict[str, tuple[str, float, float]] = {
    "y = 20 t (1 sample)": ("y", 20.0, 0.0),
    "y = +1e308 (1 sample)": ("y", 1e308, 0.0),
    "y = -1e308 (1 sample)": ("y", -1e308, 0.0),
    "r = 1e308 (1 sample)": ("r", 1e308, 0.0),
    "r = 10 t for 10 s": ("r", 10.0, 10.0),
}


def run_fault(plant, name: str, fault: str, *, limits: bool = True, duration_s: float = DURATION_S):
    """(nominal run, faulted run) of controller ``name`` under ``fault``."""
    signal, value, length = FAULTS[fault]

    def make():
        c = default_controller(name, plant)
        if not limits:
            c.guard = type(c.guard)(None, c.dt)
            if hasattr(c, "_r_lo"):
                c._r_lo, c._r_hi = -math.inf, math.inf
        return c

    sc = step_scenario(0.5, R1, 1.0, duration_s)
    nominal = simulate(plant, make(), sc)
    c = make()
    k0 = int(round(T_FAULT / c.dt))
    ks = range(k0, k0 + max(1, int(round(length / c.dt))))
    faulty = with_faults(c, **{signal: {k: value for k in ks}})
    return nominal, simulate(plant, faulty, sc)


def recovery(nominal, faulty) -> dict[str, float]:
    """Recovery time against the fault-free run, peak deviation, and for the MRAC the
    recovery to its reference model."""
    out = {
        "recovery_s": recovery_time(faulty.t, faulty.y, nominal.y, t_fault=T_FAULT, band=BAND),
        "peak_dev_t": float(np.max(np.abs(faulty.y - nominal.y))),
    }
    if "y_m" in faulty.telemetry:
        ym = faulty.telemetry["y_m"]
        out["model_recovery_s"] = recovery_time(
            faulty.t, faulty.y, ym, t_fault=T_FAULT, band=0.02 * R1
        )
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--no-limits", action="store_true", help="controllers without limits")
    ap.add_argument("--controllers", nargs="*", default=list(CONTROLLERS))
    args = ap.parse_args()
    plant = load_model()
    print(f"{'controller':18s} {'fault':24s} {'recovery s':>10s} {'peak dev t':>10s}  model rec s")
    for name in args.controllers:
        for fault in FAULTS:
            res = recovery(*run_fault(plant, name, fault, limits=not args.no_limits))
            mr = res.get("model_recovery_s")
            print(
                f"{name:18s} {fault:24s} {res['recovery_s']:10.2f} {res['peak_dev_t']:10.3g}"
                + (f"  {mr:.2f}" if mr is not None else ""),
                flush=True,
            )


if __name__ == "__main__":
    main()
