"""Generated C of the output-feedback DMPC (pave_dmpc_obs, issue 15) against the Python
controllers with an observer (DMPCController / ConstrainedDMPC(observer=...))."""

from __future__ import annotations

import io
import re
import subprocess

import numpy as np
import pytest

from pavedesign.cli import main
from pavedesign.codegen.build import compile_shared
from pavedesign.codegen.ctypes_api import CDmpcObs
from pavedesign.codegen.generate import default_controller, generate_code
from pavedesign.codegen.observer import generate_dmpc_obs, obs_step_function
from pavedesign.dmpc import DMPCController, design_for_plant
from pavedesign.dmpc.constrained import ConstrainedDMPC
from pavedesign.errors import CodegenError
from pavedesign.estimation import default_sensor_noise, design_kalman
from pavedesign.scenarios import Scenario, step_scenario
from pavedesign.sim import simulate

TWO = ("load_t", "piston_stroke")


def saturating_scenario(duration_s: float = 1000.0) -> Scenario:
    """1e4 samples at 0.1 s: steps, an unreachable 9 t (24 V held), -0.5 t (0 V held) and
    a pump-flow drop: the clamp, the QP and the observer's prediction are exercised."""
    t_lv = np.array([0.0, 1.0, 100.0, 250.0, 400.0, 550.0, 700.0])
    r_lv = np.array([0.5, 4.0, 9.0, -0.5, 6.0, 1.0, 7.5])

    def reference(t):
        t = np.asarray(t, dtype=float)
        return r_lv[np.searchsorted(t_lv, t, side="right") - 1].astype(float)

    def disturbance(t):
        t = np.asarray(t, dtype=float)
        out = np.zeros((t.size, 2))
        out[:, 0] = np.where((t >= 600.0) & (t < 650.0), -0.18e-3, 0.0)
        out[:, 1] = np.where((t >= 300.0) & (t < 320.0), 2500.0, 0.0)
        return out

    return Scenario("saturating", duration_s, reference, disturbance, "observer saturation test")


@pytest.fixture(scope="module")
def design(plant):
    return design_for_plant(plant)


@pytest.fixture(scope="module")
def kd(plant, design):
    return design_kalman(plant, design)


def _python(kind, plant, design, kd, kd2=None):
    """A fresh Python controller of the variant (DAQP: the constrained QP's exact optimum)."""
    lim = plant.signal_limits()
    if kind == "dmpc":
        return DMPCController(design, observer=kd, limits=lim)
    if kind == "dmpc2":
        return DMPCController(design, observer=kd2, limits=lim)
    return ConstrainedDMPC(design, 0.0, 24.0, observer=kd, limits=lim, backend="qpsolvers:daqp")


@pytest.fixture(scope="module")
def built(generate_and_compile, tmp_path_factory, plant, design, kd):
    """``get(kind) -> (kind, CodegenResult or None, library, observer)``: each variant
    generated and compiled once -- load-only unconstrained (``dmpc``) and constrained
    (``cdmpc``), and an unconstrained one measuring the load and the piston stroke
    (``dmpc2``, NY = 2, the module alone: the example's plant outputs the load only)."""
    cache: dict[str, tuple] = {}

    def get(kind: str) -> tuple:
        if kind not in cache:
            kd2 = design_kalman(plant, design, measured=TWO) if kind == "dmpc2" else None
            ctrl = _python(kind, plant, design, kd, kd2)
            if kind == "dmpc2":
                out = tmp_path_factory.mktemp("dmpc_obs2")
                module = generate_dmpc_obs(ctrl, out)
                lib = compile_shared([module.source], out / "libpave_dmpc_obs.so")
                cache[kind] = (kind, None, lib, kd2)
            else:
                res, lib = generate_and_compile(ctrl, saturating_scenario(), f"obs_{kind}")
                cache[kind] = (kind, res, lib, kd)
        return cache[kind]

    return get


def _estimate(py, obs) -> np.ndarray:
    """The Python controller's estimate chi(k|k) from its telemetry."""
    tele = py.telemetry()
    n = obs.n_o - obs.n_s
    return np.array(
        [tele[f"dx_hat[{i}]"] for i in range(n)] + [tele[f"z_hat[{m}]"] for m in obs.measured]
    )


def _inputs(rng, plant, n, ns):
    """Measured signals near the plant's range (NaN, inf, garbage), references (NaN,
    unreachable) and restarts from random signals and voltages."""
    c = plant.linearize(TWO).C
    x_0, x_1 = plant.steady_state(0.0), plant.steady_state(1.0)
    for k in range(n):
        x = x_0 + rng.uniform(-2.0, 26.0) * (x_1 - x_0)
        z = c[:ns] @ x + rng.normal(size=ns) * np.array([0.05, 1e-4])[:ns] * rng.choice(
            [0.1, 1.0, 10.0]
        )
        r = float(rng.choice([rng.uniform(0.0, 8.0), 9.0, -1.0, 4.0]))
        kind = rng.random()
        if kind < 0.02:
            z = z.copy()
            z[rng.integers(ns)] = rng.choice([np.nan, np.inf, -np.inf])
        elif kind < 0.03:
            r = float(rng.choice([np.nan, np.inf]))
        elif kind < 0.05:  # finite but implausible load: garbage words and spikes
            z = z.copy()
            z[0] = float(rng.choice([1e308, -1e308, 20.0, -5.0]))
        yield k, z, r


@pytest.mark.parametrize("kind", ["dmpc", "cdmpc", "dmpc2"])
def test_step_matches_python_on_1e4_random_inputs(built, kind, plant, design, kd):
    """Same sequence through both, restarts included: u to 1e-12 relative to max(|u|, 1 V);
    the estimate to 1e-12 of each state's range; the counters and the guard exactly."""
    _, _, lib, obs = built(kind)
    ns = obs.n_s
    c = CDmpcObs(lib, nx=5, ny=ns)
    py = _python(kind, plant, design, kd, obs if kind == "dmpc2" else None)
    rng = np.random.default_rng(15)
    worst_u = 0.0
    diff, size = np.zeros(obs.n_o), np.zeros(obs.n_o)
    n_skip = n_clamp = n_qp = 0
    for k, z, r in _inputs(rng, plant, 10_000, ns):
        if k % 100 == 0:
            z0 = plant.linearize(TWO).C[:ns] @ plant.steady_state(rng.uniform(0.0, 24.0))
            if rng.random() < 0.1:
                z0[0] = np.nan  # no first measurement: the observer starts at zero
            u0 = float(rng.uniform(0.0, 24.0))
            py.reset(z0 if ns > 1 else float(z0[0]), u0)
            c.init(z0, u0)
        u_py = float(py.step(z if ns > 1 else float(z[0]), r))
        u_c = c.step(z, r)
        assert 0.0 <= u_c <= 24.0
        worst_u = max(worst_u, abs(u_c - u_py) / max(abs(u_py), 1.0))
        diff = np.maximum(diff, np.abs(c.chi_hat - _estimate(py, obs)))
        size = np.maximum(size, np.abs(_estimate(py, obs)))
        tele = py.telemetry()
        assert c.state.skipped == tele["skipped_corrections"]
        assert c.state.measurement_ok == tele["measurement_ok"]
        assert c.guard() == py.guard.telemetry()
        assert c.u_prev == u_c
        n_skip += int(not tele["measurement_ok"])
        n_clamp += int(u_c in (0.0, 24.0))
        n_qp += int(tele.get("qp_skipped", 1.0) == 0.0)
    # each estimate state relative to the largest it reached (the states span ten orders
    # of magnitude: m and Pa)
    worst_chi = float(np.max(diff / size))
    print(
        f"{kind}: worst |du|/max(|u|,1) = {worst_u:.3g}, estimate {worst_chi:.3g}, "
        f"{n_skip} skipped corrections, {n_clamp} at a valve limit, {n_qp} QPs solved"
    )
    assert worst_u <= 1e-12, worst_u
    assert worst_chi <= 1e-12, worst_chi
    assert n_skip > 300  # NaN and implausible measurements exercised the prediction-only path
    if kind == "cdmpc":
        assert n_qp > 500  # the QP was solved, not only skipped
    else:
        assert n_clamp > 500  # the valve limits were reached


# the garbage loads (1e308) overflow the unguarded Python estimate to inf, as in the C
@pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning")
@pytest.mark.filterwarnings("ignore:invalid value encountered:RuntimeWarning")
def test_step_function_matches_python_in_casadi(plant, design, kd):
    """The CasADi Function itself (before C) equals the Python step (after its guard).

    An estimate that overflowed (a 1e308 load, no limits: the guard passes it) is garbage
    on both sides: the Python step holds u(k-1) on it, the CasADi rows (which add the
    finite terms of the uncorrected prediction) clamp a finite garbage input; both
    restart from rest after such a sample and the comparison goes on."""
    py = DMPCController(design, observer=kd)  # no limits: the guard passes every sample
    f = obs_step_function(py)
    rng = np.random.default_rng(4)
    rest = (np.array([0.0] * 5 + [1.0]), 3.0)
    py.reset(1.0, 3.0)
    chi, up = rest
    n_cmp = 0
    for _, z, r in _inputs(rng, plant, 500, 1):
        u, chi_next, chi_hat, _, _ = (np.array(v, dtype=float).ravel() for v in f(chi, up, z, r))
        u_py = py.step(float(z[0]), r)
        if not np.all(np.isfinite(py.estimate)):  # the overflow: restart both from rest
            py.reset(1.0, 3.0)
            chi, up = rest
            continue
        n_cmp += 1
        # the Python estimate is ObserverState's (A_o chi_hat + B_o du, then the
        # correction), the CasADi step sums the rows of ObserverDesign.law(), each side
        # carrying its own estimate: equal to rounding, which accumulates to 1e-12 (of u
        # in V, of the estimate's largest component), the tolerance of the C tests above
        assert u[0] == pytest.approx(u_py, rel=1e-12, abs=1e-12)
        tol = 1e-12 * float(np.max(np.abs(chi_hat)))
        np.testing.assert_allclose(chi_hat, py.estimate, rtol=1e-12, atol=tol)
        chi, up = chi_next, float(u[0])
    assert n_cmp >= 480  # a handful of overflows among 500 samples


@pytest.mark.parametrize("kind", ["dmpc", "cdmpc"])
def test_closed_loop_with_sensor_noise_matches_python(built, plant, design, kd, kind):
    """1e4 samples of pavedesign.simulate with the default pressure transducer's noise;
    the C controller fed the same noisy loads: <= 1e-9 V, inside 0-24 V."""
    _, _, lib, _ = built(kind)
    sc = saturating_scenario()
    u0 = float(np.clip(plant.voltage_for_load(0.5), 0.0, 24.0))
    sim = simulate(
        plant,
        _python(kind, plant, design, kd),
        sc,
        u0=u0,
        sensor_noise=default_sensor_noise(plant),
        seed=7,
    )
    assert sim.u.size >= 10_000
    c = CDmpcObs(lib)
    y_meas = sim.y_measured  # the noisy load the Python controller was given
    assert float(np.std(y_meas - sim.y)) > 0.01  # the transducer's 0.0127 t noise
    c.init([y_meas[0]], u0)
    u_c = np.array([c.step([y], r) for y, r in zip(y_meas.tolist(), sim.r.tolist(), strict=True)])
    du = float(np.max(np.abs(u_c - sim.u)))
    print(f"{kind}: closed loop with noise, max |u_C - u_Python| = {du:.3g} V")
    assert du <= 1e-9, du
    assert np.all((u_c >= 0.0) & (u_c <= 24.0))
    assert u_c.max() == 24.0 and u_c.min() == 0.0  # both limits held (9 t and -0.5 t)


@pytest.mark.parametrize("kind", ["dmpc", "cdmpc"])
def test_example_measures_only_the_load_and_matches_simulate(built, kind, plant, design, kd):
    """example_main.c (C controller on the C plant, 1e4 samples) against
    pavedesign.simulate; the controller is passed the load and nothing else."""
    _, res, _, _ = built(kind)
    src = res.example.read_text(encoding="utf-8")
    assert "pave_dmpc_obs_step(&s, &y, r)" in src
    assert "pave_dmpc_obs_init(&s, (const double[1]){pave_plant_output(x)}, u_plant)" in src
    exe = res.build_example()
    out = subprocess.run([str(exe)], capture_output=True, text=True, check=True).stdout
    data = np.loadtxt(io.StringIO(out), delimiter=",", skiprows=1)
    sim = simulate(plant, _python(kind, plant, design, kd), saturating_scenario())
    assert data.shape == (sim.t.size, 4) and data.shape[0] >= 10_000
    du = float(np.max(np.abs(data[:, 3] - sim.u)))
    # unconstrained: the same rows in the same order, 1e-9 V.  Constrained: where the
    # limited 9 t reference drives the loop onto the 24 V bound the QP's input row is
    # weakly active, and DAQP (primal tolerance 1e-6) and the C's dense active set
    # (certified to 1e-10) part by up to ~5e-7 V (measured): the bound of
    # test_codegen_cdmpc's closed loop, 1e-6 V.  With noise (the loop off the bound's
    # degenerate point) the constrained loop agrees to 1e-9 V (the test above).
    print(f"{kind}: example vs simulate, max |du| = {du:.3g} V")
    tol = 1e-9 if kind == "dmpc" else 1e-6
    assert du <= tol, du
    assert float(np.max(np.abs(data[:, 2] - sim.y))) <= tol
    assert np.all((data[:, 3] >= 0.0) & (data[:, 3] <= 24.0))


@pytest.mark.parametrize("kind", ["dmpc", "cdmpc", "dmpc2"])
def test_two_interleaved_instances_are_independent(built, kind, plant):
    """Reentrancy: two states stepped alternately give exactly what each gives alone."""
    _, _, lib, obs = built(kind)
    ns = obs.n_s
    seqs = [list(_inputs(np.random.default_rng(s), plant, 400, ns)) for s in (1, 2)]

    def run(ctrls, order):
        outs = [[], []]
        for ctrl, u0 in zip(ctrls, (3.0, 20.0), strict=True):
            ctrl.init(None, u0)
        for k in range(400):
            for i in order:
                _, z, r = seqs[i][k]
                outs[i].append(ctrls[i].step(z, r))
        return outs

    alone = [run([CDmpcObs(lib, ny=ns), CDmpcObs(lib, ny=ns)], [i])[i] for i in (0, 1)]
    both = run([CDmpcObs(lib, ny=ns), CDmpcObs(lib, ny=ns)], [0, 1])
    assert both == alone  # bitwise


@pytest.mark.parametrize("kind", ["dmpc", "cdmpc"])
def test_header_declares_the_contract(built, kind):
    _, res, _, _ = built(kind)
    h = res.controller.module.header.read_text(encoding="utf-8")
    for line in (
        "#define PAVE_DMPC_OBS_NY 1",
        "} pave_dmpc_obs_state;",
        "void pave_dmpc_obs_init(pave_dmpc_obs_state *s, const double y0[PAVE_DMPC_OBS_NY], "
        "double u0);",
        "double pave_dmpc_obs_step(pave_dmpc_obs_state *s, const double y[PAVE_DMPC_OBS_NY], "
        "double r);",
    ):
        assert line in h
    names = {p.name for p in res.files}
    assert {"pave_dmpc_obs.h", "pave_dmpc_obs.c", "example_main.c"} <= names
    if kind == "cdmpc":  # the constrained step is reused, not rewritten
        assert {"pave_cdmpc.h", "pave_cdmpc.c", "pave_cdmpc_casadi.c"} <= names
        assert '#include "pave_cdmpc.c"' in res.controller.module.source.read_text("utf-8")
    for p in res.files:
        if p.suffix in (".c", ".h"):
            assert not re.search(r"\b(malloc|calloc|realloc|free)\s*\(", p.read_text("utf-8"))
    assert res.build_command.startswith(
        "gcc -std=c99 -Wall -Wextra -Werror -pedantic -ffp-contract=off -O2 example_main.c "
        "pave_dmpc_obs.c pave_plant.c"
    )


@pytest.mark.usefixtures("c_compiler")
@pytest.mark.parametrize("constrained", [False, True])
def test_float_variant_builds_strictly_and_stays_in_range(tmp_path, plant, constrained):
    """--real float: the type follows; the example builds with the strict flags, runs the
    paper's step inside 0-24 V and ends near the double build's voltage."""
    res = generate_code("dmpc", tmp_path, plant=plant, observer=True, constrained=constrained,
                        real="float")  # fmt: skip
    h = res.controller.module.header.read_text(encoding="utf-8")
    assert "float pave_dmpc_obs_step(pave_dmpc_obs_state *s, const float y[PAVE_DMPC_OBS_NY]" in h
    out = subprocess.run([str(res.build_example())], capture_output=True, text=True, check=True)
    data = np.loadtxt(io.StringIO(out.stdout), delimiter=",", skiprows=1)
    assert np.all((data[:, 3] >= 0.0) & (data[:, 3] <= 24.0))
    sim = simulate(plant, default_controller("dmpc", plant, observer=True), step_scenario())
    # single precision: the estimate's pressure state carries float's 6e-8 relative error
    # through the observer's integrator; 1e-3 V is far above it and far below a wrong law
    print(f"float: |u_C - u_Python| at 60 s = {abs(data[-1, 3] - sim.u[-1]):.3g} V")
    assert abs(data[-1, 3] - sim.u[-1]) <= 1e-3


def test_cli_writes_the_observer_module(tmp_path, capsys):
    assert main(["codegen", "--controller", "dmpc", "--observer", "--out", str(tmp_path)]) == 0
    assert (tmp_path / "pave_dmpc_obs.h").is_file()
    text = (tmp_path / "README.md").read_text(encoding="utf-8")
    assert "pavedesign codegen --controller dmpc --observer" in text
    assert main(["codegen", "--controller", "pid", "--observer", "--out", str(tmp_path)]) == 2
    assert "observer=True applies to the dmpc only" in capsys.readouterr().err


def test_unsupported_controllers_are_refused(tmp_path, plant, design, kd):
    with pytest.raises(CodegenError, match="clamp=False"):
        generate_dmpc_obs(DMPCController(design, observer=kd, clamp=False), tmp_path)
    with pytest.raises(CodegenError, match="without one"):
        generate_dmpc_obs(DMPCController(design, clamp=True), tmp_path)
    two = DMPCController(design, observer=design_kalman(plant, design, measured=TWO))
    with pytest.raises(CodegenError, match="outputs the load only"):
        generate_code(two, tmp_path, plant=plant)
