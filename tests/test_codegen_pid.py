"""Generated C of the PID baseline against pavedesign.pid.PID."""

from __future__ import annotations

import io
import subprocess

import numpy as np
import pytest
from conftest import saturating_steps  # tests/ is on sys.path under pytest

from pavedesign.codegen.ctypes_api import CPid
from pavedesign.codegen.generate import generate_code
from pavedesign.loop import Measurement
from pavedesign.pid import PID, PIDGains
from pavedesign.scenarios import Scenario
from pavedesign.sim import simulate


def saturating_scenario(duration_s: float = 100.0) -> Scenario:
    """1e4 samples at 0.01 s: 0.5 -> 4 t, an unreachable 9 t (24 V), -0.5 t (0 V), 3 t,
    with a 2500 N force and a pump-flow drop."""
    return saturating_steps(
        [(0.0, 0.5), (1.0, 4.0), (20.0, 9.0), (45.0, -0.5), (70.0, 3.0)],
        pump=(80.0, 90.0),
        force=(10.0, 15.0),
        duration_s=duration_s,
        description="PID saturation test",
    )


@pytest.fixture(scope="module")
def pid(plant):
    # Kp and b != 1 so that every term of the law is exercised (the default Kp is 0);
    # the plant's signal limits so that the plausibility guard is exercised (issue 20).
    return PID(PIDGains(Kp=0.4, Ki=0.525, Kd=0.0038, Tf=0.05), b=0.8, limits=plant.signal_limits())


@pytest.fixture(scope="module")
def generated(generate_and_compile, pid):
    res, lib = generate_and_compile(pid, saturating_scenario(), "pid")
    return res, lib, res.build_example()


def test_header_and_files(generated, pid):
    res, _, _ = generated
    h = res.controller.module.header.read_text(encoding="utf-8")
    assert "void pave_pid_init(pave_pid_state *s, double y0, double u0);" in h
    assert "double pave_pid_step(pave_pid_state *s, double y, double r);" in h
    assert f"Ki = {pid.gains.Ki:.17g}" in h
    assert res.build_command.endswith("example_main.c pave_pid.c pave_plant.c -o example -lm")


def test_step_matches_python_on_1e4_random_inputs(generated, pid):
    _, lib, _ = generated
    c = CPid(lib)
    rng = np.random.default_rng(11)
    worst, n_sat, n_bad, n_implausible = 0.0, 0, 0, 0
    for k in range(10_000):
        if k % 1000 == 0:
            y0, u0 = rng.uniform(-0.1, 8.0), rng.uniform(-2.0, 26.0)
            pid.reset(Measurement(0.0, np.zeros(5), y0), u0)
            c.init(y0, u0)
        y = rng.uniform(-0.2, 8.2)
        r = float(rng.choice([rng.uniform(0.0, 8.0), 12.0, -3.0]))
        if rng.random() < 0.02:
            y = float(rng.choice([np.nan, np.inf, -np.inf]))
        elif rng.random() < 0.03:  # finite but implausible: garbage words and spikes
            y = float(rng.choice([1e308, -1e308, 20.0, -5.0, 15.0]))
        elif rng.random() < 0.01:
            r = float("nan")
        u_py = pid.step(y, r)
        u_c = c.step(y, r)
        tele = pid.telemetry()
        n_sat += int(tele["saturated"])
        n_bad += int(not (np.isfinite(y) and np.isfinite(r)))
        n_implausible += int(np.isfinite(y) and abs(y) > 10.0)
        assert c.guard() == pid.guard.telemetry()
        assert 0.0 <= u_c <= 24.0
        worst = max(worst, abs(u_c - u_py) / abs(u_py) if u_py else abs(u_c))
        s = c.state
        assert (s.I, s.D, s.y_prev, s.u) == pytest.approx(
            (pid._I, pid._D, pid._y_prev, pid._u), rel=1e-12, abs=1e-300
        )
    assert worst <= 1e-12, worst
    assert n_sat > 300 and n_bad > 100 and n_implausible > 100  # every path was exercised


def test_overflowing_inputs_hold_like_python(generated, pid):
    _, lib, _ = generated
    c = CPid(lib)
    pid.reset(Measurement(0.0, np.zeros(5), 2.0), 7.0)
    c.init(2.0, 7.0)
    assert c.step(2.0, 2.5) == pid.step(2.0, 2.5)
    for y, r in [(1e308, -1e308), (-1e308, 1e308), (1e300, 1e300)]:
        u_py, u_c = pid.step(y, r), c.step(y, r)
        assert u_c == u_py and 0.0 <= u_c <= 24.0
        s = c.state
        assert (s.I, s.D, s.y_prev, s.u) == (pid._I, pid._D, pid._y_prev, pid._u)


def test_init_matches_reset(generated, pid):
    _, lib, _ = generated
    c = CPid(lib)
    for y0, u0 in [(2.0, 7.0), (float("nan"), 30.0), (1.0, float("inf")), (3.0, -1.0)]:
        pid.reset(Measurement(0.0, np.zeros(5), y0), u0)
        c.init(y0, u0)
        s = c.state
        assert (s.I, s.D, s.y_prev, s.u) == (pid._I, pid._D, pid._y_prev, pid._u)


def test_closed_loop_example_matches_simulate(generated, pid, plant):
    _, _, exe = generated
    out = subprocess.run([str(exe)], capture_output=True, text=True, check=True).stdout
    data = np.loadtxt(io.StringIO(out), delimiter=",", skiprows=1)
    sim = simulate(plant, pid, saturating_scenario())
    assert data.shape == (sim.t.size, 4) and data.shape[0] >= 10_000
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


@pytest.mark.usefixtures("c_compiler")
def test_default_pid_generates_and_runs(tmp_path, plant):
    """`pavedesign codegen --controller pid` defaults: the paper's step reaches 4 t."""
    res = generate_code("pid", tmp_path, plant=plant)
    out = subprocess.run([str(res.build_example())], capture_output=True, text=True).stdout
    data = np.loadtxt(io.StringIO(out), delimiter=",", skiprows=1)
    assert data[-1, 2] == pytest.approx(4.0, abs=1e-3)
