"""Open-loop run of the physical nonlinear plant: CasADi's cvodes against scipy's Radau.

A 60 s valve-voltage profile (a staircase 0 -> 24 V and back, 5 s per level, held over
samples of 0.1 s) on ``models/apt_physical.toml``:

1. ``Plant.integrator(0.1)`` (CasADi cvodes, states scaled by the model's ``[ranges]``),
   one call per sample;
2. ``scipy.integrate.solve_ivp(method="Radau")`` on the same right-hand side
   (``plant.f``) with its CasADi Jacobian, one call per sample;

both at the same relative tolerance.  Prints each wall time, the ratio scipy / CasADi
measured in the same run, and the largest difference of each state relative to its
peak over the run.

Then a 60 s closed loop on the nonlinear plant (target 0.5 s): the default
``dmpc_observer`` designed on the physical plant's linearisation at 4 t, a step
0.5 t -> 7 t at 1 s, run by ``pavedesign.simulate`` (its nonlinear path: cvodes at
``NONLINEAR_RTOL``), beside the same loop with each sample integrated by scipy's Radau
at the same tolerance, with the ratio and the largest load difference.

Run: ``python benchmarks/bench_nonlinear.py [--quick] [--rtol 1e-8]`` (``--quick``: 10 s).
"""

from __future__ import annotations

import argparse
import time

import casadi as ca
import numpy as np
import scipy.integrate

import pavedesign

DT = 0.1


def profile(duration_s: float) -> np.ndarray:
    """The voltage of each sample: 0, 4, 8 ... 24 V and back down, 5 s per level."""
    levels = np.concatenate([np.arange(0.0, 25.0, 4.0), np.arange(20.0, -1.0, -4.0)])
    k = np.arange(int(round(duration_s / DT)))
    return levels[(k * DT // 5.0).astype(int) % levels.size]


def run_casadi(plant: pavedesign.Plant, volts: np.ndarray, rtol: float) -> np.ndarray:
    F = plant.integrator(DT, reltol=rtol, abstol=rtol * 1e-2)
    d, x = plant.nominal_disturbance, plant.steady_state(0.0)
    out = [x]
    for v in volts:
        x = np.array(F(x, v, d)).ravel()
        out.append(x)
    return np.array(out)


def run_scipy(plant: pavedesign.Plant, volts: np.ndarray, rtol: float) -> np.ndarray:
    d, x = plant.nominal_disturbance, plant.steady_state(0.0)
    jac = ca.Function("J", [plant.x, plant.u], [ca.jacobian(plant.f(plant.x, plant.u, d), plant.x)])
    atol = rtol * 1e-2 * plant.state_scale()
    out = [x]
    for v in volts:
        sol = scipy.integrate.solve_ivp(
            lambda t, z, v=v: np.array(plant.f(z, v, d)).ravel(), (0.0, DT), x,
            method="Radau", rtol=rtol, atol=atol, jac=lambda t, z, v=v: np.array(jac(z, v)),
        )  # fmt: skip
        x = sol.y[:, -1]
        out.append(x)
    return np.array(out)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="a 10 s profile instead of 60 s")
    ap.add_argument("--rtol", type=float, default=1e-8, help="relative tolerance of both")
    args = ap.parse_args()
    plant = pavedesign.load_model("apt_physical")
    volts = profile(10.0 if args.quick else 60.0)
    plant.steady_state(0.0)  # solved once, outside the timings
    t0 = time.perf_counter()
    xc = run_casadi(plant, volts, args.rtol)
    t_casadi = time.perf_counter() - t0
    t0 = time.perf_counter()
    xs = run_scipy(plant, volts, args.rtol)
    t_scipy = time.perf_counter() - t0
    err = (np.abs(xc - xs) / np.abs(xs).max(axis=0)).max(axis=0)
    print(f"open loop, {volts.size * DT:g} s in {volts.size} samples of {DT} s, rtol {args.rtol:g}")
    print(f"  CasADi cvodes     {t_casadi:8.2f} s")
    print(f"  scipy Radau       {t_scipy:8.2f} s")
    print(f"  ratio scipy/CasADi {t_scipy / t_casadi:7.1f}")
    names = plant.state_names
    print("  largest difference / peak: " + ", ".join(
        f"{n} {e:.1e}" for n, e in zip(names, err, strict=True)))  # fmt: skip
    closed_loop(10.0 if args.quick else 60.0)


def closed_loop_scipy(plant: pavedesign.Plant, ctrl, scenario, rtol: float) -> np.ndarray:
    """The loads of the closed loop of ``simulate``, each sample integrated by Radau."""
    from pavedesign.loop import Measurement, as_loop_controller
    from pavedesign.scenarios import LoopStart

    loop = as_loop_controller(ctrl)
    start = LoopStart.of(plant, scenario, loop.dt)
    c = plant.linearize().C[0]
    d, x = plant.nominal_disturbance, np.array(start.x0)
    jac = ca.Function("J", [plant.x, plant.u], [ca.jacobian(plant.f(plant.x, plant.u, d), plant.x)])
    atol = rtol * 1e-2 * plant.state_scale()
    loop.reset(Measurement(0.0, x.copy(), float(c @ x), np.array([c @ x])), start.u0)
    ys = []
    for k, (tk, rk) in enumerate(zip(start.t, start.r, strict=True)):
        y = float(c @ x)
        ys.append(y)
        u = loop.step(Measurement(tk, x.copy(), y, np.array([y])), rk)
        u = min(max(u, 0.0), 24.0)
        if k < start.n_steps:
            x = scipy.integrate.solve_ivp(
                lambda t, z, u=u: np.array(plant.f(z, u, d)).ravel(), (0.0, loop.dt), x,
                method="Radau", rtol=rtol, atol=atol, jac=lambda t, z, u=u: np.array(jac(z, u)),
            ).y[:, -1]  # fmt: skip
    return np.array(ys)


def closed_loop(duration_s: float) -> None:
    from pavedesign.defaults import default_controller
    from pavedesign.scenarios import step_scenario
    from pavedesign.sim.python import NONLINEAR_RTOL

    plant = pavedesign.load_model("apt_physical").at_load(4.0)
    ctrl = default_controller("dmpc_observer", plant)
    sc = step_scenario(0.5, 7.0, t_step=1.0, duration_s=duration_s)
    pavedesign.simulate(plant, ctrl, step_scenario(0.5, 0.6, t_step=0.1, duration_s=0.2))
    t0 = time.perf_counter()
    res = pavedesign.simulate(plant, ctrl, sc)
    t_casadi = time.perf_counter() - t0
    t0 = time.perf_counter()
    ys = closed_loop_scipy(plant, ctrl, sc, NONLINEAR_RTOL)
    t_scipy = time.perf_counter() - t0
    print(
        f"closed loop, dmpc_observer, {duration_s:g} s at dt {ctrl.dt} s, rtol {NONLINEAR_RTOL:g}"
    )
    print(f"  pavedesign.simulate (cvodes) {t_casadi:8.2f} s   (target 0.5 s for 60 s)")
    print(f"  same loop, scipy Radau       {t_scipy:8.2f} s")
    print(f"  ratio scipy/simulate         {t_scipy / t_casadi:8.1f}")
    print(f"  largest load difference      {np.max(np.abs(res.y - ys)):.1e} t")


if __name__ == "__main__":
    main()
