"""Generated C of the unconstrained DMPC against pavedesign.dmpc.DMPCController(clamp=True)."""

from __future__ import annotations

import io
import re
import subprocess

import numpy as np
import pytest
from conftest import saturating_steps  # tests/ is on sys.path under pytest

from pavedesign.codegen.ctypes_api import CDmpc
from pavedesign.codegen.dmpc import dmpc_step_function
from pavedesign.codegen.generate import default_controller, generate_code
from pavedesign.dmpc import DMPCController, design_for_plant
from pavedesign.errors import CodegenError
from pavedesign.loop import Measurement
from pavedesign.scenarios import Scenario, step_scenario
from pavedesign.sim import simulate


def saturating_scenario(duration_s: float = 1000.0) -> Scenario:
    """1e4 samples at 0.1 s: steps, an unreachable 9 t (24 V held), -0.5 t (0 V held),
    a ramp and a pump-flow drop -- the clamp and its anti-windup are exercised."""
    return saturating_steps(
        [
            (0.0, 0.5),
            (1.0, 4.0),
            (100.0, 9.0),
            (250.0, -0.5),
            (400.0, 6.0),
            (550.0, 1.0),
            (700.0, 3.0),
        ],
        pump=(600.0, 650.0),
        force=(300.0, 320.0),
        ramp=(850.0, 950.0, 3.0, 0.05),
        duration_s=duration_s,
        description="steps with saturation",
    )


@pytest.fixture(scope="module")
def controller(plant):
    # the plant's signal limits, so that the plausibility guard is exercised (issue 20)
    return DMPCController(design_for_plant(plant), clamp=True, limits=plant.signal_limits())


@pytest.fixture(scope="module")
def generated(generate_and_compile, controller):
    """Generate once, compile once: a ctypes library and the 1e4-step example."""
    res, lib = generate_and_compile(controller, saturating_scenario(), "dmpc")
    exe = res.build_example()
    return res, lib, exe


def test_header_declares_the_contract(generated):
    res, _, _ = generated
    h = res.controller.module.header.read_text(encoding="utf-8")
    for line in (
        "#define PAVE_DMPC_NX 5",
        "typedef struct { double xm_prev[PAVE_DMPC_NX]; double u_prev; pave_dmpc_guard guard; } "
        "pave_dmpc_state;",
        "void pave_dmpc_init(pave_dmpc_state *s, const double xm0[PAVE_DMPC_NX], double u0);",
        "double pave_dmpc_step(pave_dmpc_state *s, const double xm[PAVE_DMPC_NX], double y, "
        "double r);",
    ):
        assert line in h
    names = {p.name for p in res.files}
    assert {"pave_dmpc.h", "pave_dmpc.c", "pave_dmpc_casadi.c", "example_main.c"} <= names
    for p in res.files:
        if p.suffix in (".c", ".h"):
            assert not re.search(r"\b(malloc|calloc|realloc|free)\s*\(", p.read_text("utf-8"))


def test_readme_gives_the_one_line_build(generated):
    res, _, _ = generated
    text = res.readme.read_text(encoding="utf-8")
    assert res.build_command in text
    assert res.build_command.startswith(
        "gcc -std=c99 -Wall -Wextra -Werror -pedantic -ffp-contract=off -O2 example_main.c"
    )


def test_gains_are_baked_in(generated, controller):
    res, _, _ = generated
    h = res.controller.module.header.read_text(encoding="utf-8")
    assert f"{float(controller.design.Ky[0, 0]):.17g}" in h
    src = res.controller.module.casadi_source.read_text(encoding="utf-8")
    assert f"{float(controller.design.Kx[0, 0]):.16e}" in src


def _random_walk(rng, plant, n):
    """Measurements near the plant's range with saturating jumps and bad samples."""
    x_0, x_1 = plant.steady_state(0.0), plant.steady_state(1.0)  # x_ss(v) is affine in v
    c = plant.linearize("load_t").C[0]
    scale = np.abs(plant.steady_state(24.0)) / 24.0
    for k in range(n):
        v = rng.uniform(-4.0, 28.0)
        x = x_0 + v * (x_1 - x_0) + rng.normal(size=5) * scale * rng.choice([0.01, 0.3, 3.0])
        y = float(c @ x) + rng.normal() * 0.05
        r = rng.choice([rng.uniform(0.0, 8.0), 9.5, -1.0, 0.5])
        kind = rng.random()
        if kind < 0.01:
            x = x.copy()
            x[rng.integers(5)] = rng.choice([np.nan, np.inf, -np.inf])
        elif kind < 0.015:
            y = float(rng.choice([np.nan, np.inf]))
        elif kind < 0.02:
            r = float("nan")
        elif kind < 0.022:
            x = x * 1e300  # finite measurement whose increment overflows
        elif kind < 0.04:  # finite but implausible load: garbage words and spikes
            y = float(rng.choice([1e308, -1e308, 20.0, -5.0]))
        yield k, x, y, float(r)


def test_step_matches_python_on_1e4_random_inputs(generated, controller, plant):
    """Same sequence through both (state carried), resets included: <= 1e-12 relative."""
    _, lib, _ = generated
    c = CDmpc(lib)
    py = controller
    rng = np.random.default_rng(2024)
    u0 = 5.0
    py.reset(None, u0)
    c.init(None, u0)
    worst, n_sat, n_bad, n_garbage = 0.0, 0, 0, 0
    for k, x, y, r in _random_walk(rng, plant, 10_000):
        if k % 997 == 0:
            u0 = rng.uniform(-3.0, 27.0)
            x0 = plant.steady_state(rng.uniform(0, 24))
            py.reset(Measurement(0.0, x0, 0.0), u0)
            c.init(x0, u0)
        u_py = py.step(x, y, r)
        u_c = c.step(x, y, r)
        tele = py.telemetry()
        n_sat += int(tele["clamped"])
        n_bad += int(not tele["input_ok"])
        assert 0.0 <= u_c <= 24.0
        worst = max(worst, abs(u_c - u_py) / max(abs(u_py), 1e-300) if u_py else abs(u_c))
        if py.x_prev is not None:
            np.testing.assert_array_equal(c.xm_prev, py.x_prev)
        else:
            assert np.all(np.isnan(c.xm_prev))
        assert c.u_prev == u_c
        assert c.guard() == py.guard.telemetry()
        n_garbage += int(np.isfinite(y) and abs(y) > 10.0)
    assert worst <= 1e-12, worst
    assert n_garbage > 100  # finite implausible loads were exercised
    assert n_sat > 1000 and n_bad > 100  # both paths were exercised


def test_step_function_matches_python_in_casadi(controller, plant):
    """The CasADi Function itself (before C) equals the Python step."""
    f = dmpc_step_function(controller)
    rng = np.random.default_rng(3)
    controller.reset(None, 3.0)
    xp, up = np.full(5, np.nan), 3.0
    r_lo, r_hi = controller.guard.reference_range()
    for _, x, y, r in _random_walk(rng, plant, 500):
        # the C wrapper's guard runs before the CasADi step: limited r, NaN for a bad y
        rc = float(np.clip(r, r_lo, r_hi)) if np.isfinite(r) else r
        yc = y if controller.guard.plausible(y) else np.nan
        u, xp_next, up_next = (np.array(v, dtype=float).ravel() for v in f(xp, up, x, yc, rc))
        assert u[0] == pytest.approx(controller.step(x, y, r), rel=1e-13, abs=0.0)
        xp, up = xp_next, float(up_next[0])


def test_closed_loop_example_matches_simulate(generated, controller, plant):
    """The C example (1e4 samples, saturating both ends) against pavedesign.simulate."""
    _, _, exe = generated
    out = subprocess.run([str(exe)], capture_output=True, text=True, check=True).stdout
    assert out.startswith("t,r,y,u\n")
    data = np.loadtxt(io.StringIO(out), delimiter=",", skiprows=1)
    sim = simulate(plant, controller, saturating_scenario())
    assert data.shape == (sim.t.size, 4) and data.shape[0] >= 10_000
    # exact: both compute t = k * dt by one IEEE multiply, and r is a copied literal
    np.testing.assert_array_equal(data[:, 0], sim.t)
    np.testing.assert_array_equal(data[:, 1], sim.r)
    du = float(np.max(np.abs(data[:, 3] - sim.u)))
    assert du <= 1e-9, du
    assert float(np.max(np.abs(data[:, 2] - sim.y))) <= 1e-9
    # exact: the C clamp returns the literal bound, printed with %.17g (round-trips)
    # the unreachable references are limited to the reachable range (issue 20), so the
    # loop runs close to both valve limits; print for the measured values
    print(
        f"u range {data[:, 3].min():.4g}..{data[:, 3].max():.4g} V, "
        f"{np.sum(data[:, 3] == 24.0)} at 24 V, {np.sum(data[:, 3] == 0.0)} at 0 V"
    )
    assert data[:, 3].max() >= 23.0 and data[:, 3].min() <= 1.0
    assert np.all((data[:, 3] >= 0.0) & (data[:, 3] <= 24.0))


@pytest.mark.usefixtures("c_compiler")
def test_default_example_runs_the_paper_step(tmp_path, plant):
    """`generate_code("dmpc")` with the defaults: the paper's 0.5 t -> 4 t step settles."""
    res = generate_code("dmpc", tmp_path, plant=plant)
    exe = res.build_example()
    out = subprocess.run([str(exe)], capture_output=True, text=True, check=True).stdout
    data = np.loadtxt(io.StringIO(out), delimiter=",", skiprows=1)
    assert data.shape == (601, 4)
    assert data[0, 2] == pytest.approx(0.5, abs=1e-9)
    assert data[-1, 2] == pytest.approx(4.0, abs=1e-6)
    sim = simulate(plant, default_controller("dmpc", plant), step_scenario())
    assert float(np.max(np.abs(data[:, 3] - sim.u))) <= 1e-9


def test_init_and_step_guard_bad_arguments(generated):
    """Non-finite u0 starts at U_MIN; a NULL measurement holds u; output stays in range.

    Exact comparisons: each value is a literal bound of the clamp or a held copy."""
    _, lib, _ = generated
    c = CDmpc(lib)
    c.init(np.zeros(5), float("nan"))
    assert c.u_prev == 0.0
    c.init(np.zeros(5), 30.0)
    assert c.u_prev == 24.0
    assert c.step(None, 1.0, 2.0) == 24.0
    np.testing.assert_array_equal(c.xm_prev, np.zeros(5))
    c.state.u_prev = float("nan")  # a caller that corrupted its struct
    assert c.step(np.zeros(5), 0.0, 0.0) == 0.0


def test_two_instances_do_not_share_state(generated, plant):
    """Reentrancy: interleaved instances give the same answers as separate runs."""
    _, lib, _ = generated
    a, b, solo = CDmpc(lib), CDmpc(lib), CDmpc(lib)
    xa, xb = plant.steady_state(3.0), plant.steady_state(15.0)
    a.init(xa, 3.0)
    b.init(xb, 15.0)
    solo.init(xa, 3.0)
    rng = np.random.default_rng(5)
    for _ in range(200):
        xa = xa * (1 + 1e-3 * rng.normal(size=5))
        xb = xb * (1 + 1e-3 * rng.normal(size=5))
        ua = a.step(xa, float(plant.output("load_t", xa)), 4.0)
        b.step(xb, float(plant.output("load_t", xb)), 1.0)
        assert ua == solo.step(xa, float(plant.output("load_t", xa)), 4.0)


def test_unclamped_controller_is_refused(plant, tmp_path):
    ctrl = DMPCController(design_for_plant(plant), clamp=False)
    with pytest.raises(CodegenError, match="clamp=True"):
        generate_code(ctrl, tmp_path, plant=plant)
