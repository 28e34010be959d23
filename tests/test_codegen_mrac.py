"""Generated C of the paper's MRAC against pavedesign.mrac.MRAC."""

from __future__ import annotations

import io
import subprocess

import numpy as np
import pytest
from conftest import saturating_steps  # tests/ is on sys.path under pytest

from pavedesign.codegen.ctypes_api import CMrac
from pavedesign.codegen.generate import generate_code
from pavedesign.codegen.mrac import mrac_step_function
from pavedesign.errors import CodegenError
from pavedesign.loop import Measurement
from pavedesign.mrac import MRAC, StateSpaceMRAC
from pavedesign.scenarios import Scenario
from pavedesign.sim import simulate


def saturating_scenario(duration_s: float = 1000.0) -> Scenario:
    """1e4 samples at 0.1 s: steps, an unreachable 9 t (24 V) and -0.5 t (0 V), each for
    20 s (limited to the reachable range, issue 20), a ramp, a 2500 N force and a
    pump-flow drop.  (Held for long at a reachable extreme, the MRAC enters a limit
    cycle between the valve limits, in which rounding differences grow: see
    docs/mrac.md.)"""
    return saturating_steps(
        [
            (0.0, 0.5),
            (1.0, 4.0),
            (150.0, 9.0),
            (170.0, 4.0),
            (300.0, -0.5),
            (320.0, 3.0),
            (450.0, 6.0),
            (600.0, 2.0),
        ],
        pump=(650.0, 700.0),
        force=(100.0, 120.0),
        ramp=(800.0, 900.0, 2.0, 0.04),
        duration_s=duration_s,
        description="MRAC saturation test",
    )


@pytest.fixture(scope="module")
def mrac(plant):
    # sigma > 0 so the sigma-modification term is exercised as well; theta_2(0) below the
    # 0.08 V/t at which static load feedback destabilises the sampled loop; the plant's signal
    # limits so that the plausibility guard and the reference limit are (issue 20).
    return MRAC(sigma=0.01, theta_init=(1.0, 0.05), theta_max=6.0, limits=plant.signal_limits())


@pytest.fixture(scope="module")
def generated(generate_and_compile, mrac):
    res, lib = generate_and_compile(mrac, saturating_scenario(), "mrac")
    return res, lib, res.build_example()


def _python_state(m: MRAC) -> dict:
    return {
        "u0": m.u0,
        "y0": m.y0,
        "x_m": m.x_m.copy(),
        "theta": m.theta.copy(),
        "g_prev": None if m._g_prev is None else np.array(m._g_prev),
        "r_prev": m._r_prev,
        "u": m._u,
    }


def _assert_same_state(c: CMrac, m: MRAC) -> None:
    s, p = c.state, _python_state(m)
    assert s.u0 == p["u0"] and s.u == pytest.approx(p["u"], rel=1e-12)
    assert bool(s.has_y0) == (p["y0"] is not None)
    if p["y0"] is not None:
        assert s.y0 == p["y0"]
    # numpy's 2x2 matrix-vector product (BLAS) may use fused multiply-adds, so the
    # reference-model state can differ by a rounding of the terms summed (~1e-16 t).
    np.testing.assert_allclose(s.x_m[:], p["x_m"], rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(s.theta[:], p["theta"], rtol=1e-12, atol=1e-13)
    assert bool(s.has_g_prev) == (p["g_prev"] is not None)
    if p["g_prev"] is not None:
        np.testing.assert_allclose(s.g_prev[:], p["g_prev"], rtol=1e-12, atol=1e-13)
    assert bool(s.has_r_prev) == (p["r_prev"] is not None)
    if p["r_prev"] is not None:
        assert s.r_prev == p["r_prev"]


def test_header_and_files(generated):
    res, _, _ = generated
    h = res.controller.module.header.read_text(encoding="utf-8")
    assert "void pave_mrac_init(pave_mrac_state *s, double y0, double u0);" in h
    assert "double pave_mrac_step(pave_mrac_state *s, double y, double r);" in h
    assert res.build_command.endswith("example_main.c pave_mrac.c pave_plant.c -o example -lm")


def test_step_matches_python_on_1e4_random_inputs(generated, mrac):
    """Random loads, references and bad samples; resets with and without a measurement."""
    _, lib, _ = generated
    c = CMrac(lib)
    rng = np.random.default_rng(17)
    worst, n_sat, n_frozen, n_fallback, n_limited = 0.0, 0, 0, 0, 0
    y = 0.5
    for k in range(10_000):
        if k % 500 == 0:
            y0 = float(rng.choice([rng.uniform(0.0, 8.0), np.nan]))
            u0 = rng.uniform(-2.0, 26.0)
            mrac.reset(None if np.isnan(y0) else Measurement(0.0, np.zeros(5), y0), u0)
            c.init(y0, u0)
            _assert_same_state(c, mrac)
        y = float(np.clip(y + rng.normal() * 0.3, -0.5, 8.5))
        r = float(rng.choice([rng.uniform(0.0, 8.0), 9.5, -1.0], p=[0.8, 0.1, 0.1]))
        y_in, r_in = y, r
        if rng.random() < 0.02:
            y_in = float(rng.choice([np.nan, np.inf, -np.inf]))
        elif rng.random() < 0.03:  # finite but implausible: garbage words and spikes
            y_in = float(rng.choice([1e308, -1e308, 20.0, -5.0]))
        if rng.random() < 0.02:
            r_in = float(rng.choice([np.nan, -np.inf, 1e308, 10.0]))
        u_py = mrac.step(y_in, r_in)
        u_c = c.step(y_in, r_in)
        tele = mrac.telemetry()
        n_sat += int(tele["saturated"])
        n_frozen += int(tele["frozen"])
        n_fallback += int(tele["fallback"])
        assert 0.0 <= u_c <= 24.0
        # relative to max(|u|, 1 V): near 0 V one rounding of the summed terms (~1e-15 V)
        # is not small relative to u itself
        worst = max(worst, abs(u_c - u_py) / max(abs(u_py), 1.0))
        _assert_same_state(c, mrac)
        assert c.guard() == mrac.guard.telemetry()
        n_limited += int(tele["r_limited"])
    assert worst <= 1e-12, worst
    assert n_sat > 500 and n_frozen > 100 and n_fallback > 300 and n_limited > 500


def test_closed_loop_example_matches_simulate(generated, mrac, plant):
    _, _, exe = generated
    out = subprocess.run([str(exe)], capture_output=True, text=True, check=True).stdout
    data = np.loadtxt(io.StringIO(out), delimiter=",", skiprows=1)
    sim = simulate(plant, mrac, saturating_scenario())
    assert data.shape == (sim.t.size, 4) and data.shape[0] >= 10_000
    du = float(np.max(np.abs(data[:, 3] - sim.u)))
    assert du <= 1e-9, du
    assert float(np.max(np.abs(data[:, 2] - sim.y))) <= 1e-9
    # the unreachable references are limited to the reachable range (issue 20): the
    # model goes to 7.87 t and the loop close to 24 V (measured 23.1 V); the clamp
    # itself is exercised by the random-input test (n_sat)
    assert sim.telemetry["r_limited"].sum() > 300 and data[:, 3].max() >= 22.0


def test_casadi_function_is_the_python_step(mrac):
    """Before C: the CasADi Function equals the Python step on a short run."""
    f = mrac_step_function(mrac)
    mrac.reset(Measurement(0.0, np.zeros(5), 1.0), 5.0)
    st = [5.0, 1.0, np.zeros(2), np.array(mrac.theta_init), np.zeros(3), 0.0, 5.0,
          np.array([1.0, 0.0, 0.0])]  # fmt: skip
    for k in range(300):
        y, r = 1.0 + 0.01 * k, 3.0 if k < 150 else 9.0
        # the C wrapper's guard clips r to the reachable range before the CasADi step
        out = f(*st, y, float(np.clip(r, *mrac.guard.reference_range())))
        assert float(out[0]) == pytest.approx(mrac.step(y, r), rel=1e-13)
        st = [5.0] + [np.array(v, dtype=float).ravel() for v in out[1:]]
        st = [st[0], float(st[1][0]), st[2], st[3], st[4], float(st[5][0]), float(st[6][0]),
              st[7]]  # fmt: skip


def test_state_space_mrac_is_refused(tmp_path, plant):
    with pytest.raises(CodegenError, match="no C generator"):
        generate_code(StateSpaceMRAC(), tmp_path, plant=plant)
