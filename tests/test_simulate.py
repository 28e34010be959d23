import dataclasses
import math

import numpy as np
import pytest
import scipy.linalg

from pavedesign.errors import SettingsError
from pavedesign.scenarios import Scenario, disturbance_scenario, step_scenario
from pavedesign.sim import simulate


class Scripted:
    """Output-feedback controller that replays a list of voltages and records its inputs."""

    feedback = "output"
    name = "scripted"

    def __init__(self, voltages, dt=0.1, telemetry=None):
        self.voltages = list(voltages)
        self.dt = dt
        self.tele = telemetry
        self.seen = []
        self.reset_with = None

    def reset(self, measurement=None, u0=0.0):
        self.reset_with = (measurement, u0)
        self.k = 0

    def step(self, y, r):
        self.seen.append((y, r))
        v = self.voltages[min(self.k, len(self.voltages) - 1)]
        self.k += 1
        return v

    def telemetry(self):
        return {} if self.tele is None else self.tele(self)


class StateRecorder(Scripted):
    feedback = "state"

    def step(self, x_m, y, r):
        self.seen.append((x_m.copy(), y, r))
        return self.voltages[0]


def zoh(plant, dt):
    """ZOH matrices computed here, independently of pavedesign.lti."""
    sys = plant.linearize("load_t")
    n = sys.A.shape[0]
    big = np.zeros((n + 3, n + 3))
    big[:n, :n], big[:n, n : n + 1], big[:n, n + 1 :] = sys.A, sys.B, sys.E
    phi = scipy.linalg.expm(big * dt)
    return phi[:n, :n], phi[:n, n], phi[:n, n + 1 :], sys.C[0]


def test_constant_voltage_matches_the_continuous_solution(plant):
    """Open loop, u = 12 V from t = 0: x(t) = x_ss + e^{At}(x0 - x_ss), sampled."""
    sc = step_scenario(0.5, 4.0, t_step=1.0, duration_s=5.0)
    res = simulate(plant, Scripted([12.0]), sc)
    sys = plant.linearize("load_t")
    x0 = plant.steady_state(plant.voltage_for_load(0.5))
    xss = plant.steady_state(12.0)
    y_exact = np.array(
        [sys.C[0] @ (xss + scipy.linalg.expm(sys.A * t) @ (x0 - xss)) for t in res.t]
    )
    np.testing.assert_allclose(res.y, y_exact, rtol=1e-9, atol=1e-9)
    assert res.t[-1] == pytest.approx(5.0) and res.t.size == 51


def test_closed_loop_equals_exact_discrete_recursion(plant, incremental_controller):
    """Feedback law and plant stepped by hand (ZOH from expm here); disturbance held per sample."""
    sc = disturbance_scenario(4.0, t_pump=2.0, dQ_B=-1e-4, t_force=5.0, F_d=2500.0, duration_s=12)
    ctrl = incremental_controller()
    res = simulate(plant, ctrl, sc)
    Ad, Bd, Ed, c = zoh(plant, 0.1)
    K = ctrl.K
    t = np.arange(121) * 0.1
    r, dd = sc.signals(t)
    d = plant.nominal_disturbance + dd
    u_prev = plant.voltage_for_load(4.0)
    x = plant.steady_state(u_prev)
    x_prev = x.copy()
    ys, us = [], []
    for k in range(t.size):
        y = c @ x
        u = np.clip(u_prev - K[:5] @ (x - x_prev) - K[5] * (y - r[k]), 0, 24)
        ys.append(y)
        us.append(u)
        x_prev, u_prev = x, u
        x = Ad @ x + Bd * u + Ed @ d[k]
    np.testing.assert_allclose(res.y, ys, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(res.u, us, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(res.d, d)
    # the force step is rejected: back within 1 % of 4 t by the end, u inside the valve range
    assert abs(res.y[-1] - 4.0) < 0.04 and res.y.min() < 3.9
    assert res.u.min() >= 0 and res.u.max() <= 24
    assert res.telemetry["steps"][-1] == 121


def test_starts_bumpless_in_equilibrium(plant):
    u0 = plant.voltage_for_load(2.0)
    ctrl = Scripted([u0])
    res = simulate(plant, ctrl, step_scenario(2.0, 2.0, duration_s=3.0))
    m, u_reset = ctrl.reset_with
    assert u_reset == pytest.approx(u0)
    np.testing.assert_allclose(m.x, plant.steady_state(u0))
    assert m.y == pytest.approx(2.0, abs=1e-12) and m.t == 0.0
    np.testing.assert_allclose(res.y, 2.0, atol=1e-12)


def test_integrator_path_agrees_with_zoh(plant, incremental_controller):
    sc = step_scenario(duration_s=6.0)
    a = simulate(plant, incremental_controller(), sc)
    b = simulate(plant, incremental_controller(), sc, method="integrator")
    np.testing.assert_allclose(b.y, a.y, rtol=1e-7, atol=1e-7)


def test_substeps_record_between_samples(plant, incremental_controller):
    sc = step_scenario(duration_s=6.0)
    a = simulate(plant, incremental_controller(), sc)
    b = simulate(plant, incremental_controller(), sc, substeps=10)
    assert b.t.size == 10 * (a.t.size - 1) + 1
    np.testing.assert_allclose(b.y[::10], a.y, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(b.u[::10], a.u)
    # inside the first sample the plant moves under the held u(0): exact continuous solution
    sys = plant.linearize("load_t")
    xss = plant.steady_state(a.u[0])
    x0 = a.x[0]
    for j in range(1, 10):
        xj = xss + scipy.linalg.expm(sys.A * 0.01 * j) @ (x0 - xss)
        assert b.y[j] == pytest.approx(sys.C[0] @ xj, rel=1e-9)


def test_measurement_noise_on_the_load_sensor(plant):
    ctrl = StateRecorder([plant.voltage_for_load(1.0)])
    sc = step_scenario(1.0, 1.0, duration_s=200.0)
    res = simulate(plant, ctrl, sc, noise_std=0.01, seed=3)
    noise = res.y_measured - res.y
    # 2001 seeded samples: the sample std has a spread of 1/sqrt(2 n) = 1.6 %, the mean one
    # of 0.01/sqrt(n) = 2.2e-4 t: the bounds are 6 and 13 of those
    assert np.std(noise) == pytest.approx(0.01, rel=0.1)
    assert abs(np.mean(noise)) < 0.003
    np.testing.assert_allclose(res.y, 1.0, atol=1e-12)  # noise does not reach the plant
    c_p = plant.linearize("load_t").C[0, 4]
    xm = np.array([s[0] for s in ctrl.seen])
    np.testing.assert_allclose((xm[:, 4] - res.x[:, 4]) * c_p, noise, atol=1e-9)
    np.testing.assert_allclose(xm[:, :4], res.x[:, :4])
    again = simulate(plant, StateRecorder(ctrl.voltages), sc, noise_std=0.01, seed=3)
    # bit for bit: the same seed draws the same noise and the loop repeats the same arithmetic
    np.testing.assert_array_equal(again.y_measured, res.y_measured)
    other = simulate(plant, StateRecorder(ctrl.voltages), sc, noise_std=0.01, seed=4)
    assert not np.array_equal(other.y_measured, res.y_measured)


def test_valve_clips_and_holds_on_nan(plant):
    ctrl = Scripted([30.0, np.nan, -5.0, 10.0])
    res = simulate(plant, ctrl, step_scenario(t_step=0.1, duration_s=0.5))
    np.testing.assert_array_equal(res.u[:4], [30.0, np.nan, -5.0, 10.0])
    np.testing.assert_array_equal(res.u_applied[:4], [24.0, 24.0, 0.0, 10.0])
    assert res.u_applied.min() >= 0 and res.u_applied.max() <= 24


def test_telemetry_and_reference_model(plant):
    ctrl = Scripted([5.0], telemetry=lambda c: {"y_m": c.seen[-1][1], "k": c.k})
    res = simulate(plant, ctrl, step_scenario(duration_s=3.0))
    np.testing.assert_array_equal(res.y_model, res.r)  # exact: the telemetry copies r
    np.testing.assert_array_equal(res.telemetry["k"], np.arange(1, 32))
    assert (
        simulate(plant, Scripted([5.0]), step_scenario(t_step=0.5, duration_s=1.0)).y_model is None
    )
    assert res.controller == "scripted" and res.scenario == "step" and res.dt == 0.1


def test_result_is_frozen(plant):
    res = simulate(plant, Scripted([5.0]), step_scenario(t_step=0.5, duration_s=1.0))
    with pytest.raises(dataclasses.FrozenInstanceError):
        res.y = None
    with pytest.raises(ValueError):
        res.y[0] = 1.0


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"noise_std": -1.0}, "noise_std"),
        ({"method": "euler"}, "method"),
        ({"substeps": 0}, "substeps"),
        ({"u0": 30.0}, "u0"),
        ({"x0": np.zeros(3)}, "x0"),
    ],
)
def test_bad_options_raise(plant, kwargs, match):
    with pytest.raises(SettingsError, match=match):
        simulate(plant, Scripted([1.0]), step_scenario(t_step=0.5, duration_s=1.0), **kwargs)


def test_controller_without_protocol_raises(plant):
    class NoFeedback:
        dt = 0.1

    with pytest.raises(SettingsError, match="feedback"):
        simulate(plant, NoFeedback(), step_scenario())
    with pytest.raises(SettingsError, match="shorter than dt"):
        simulate(plant, Scripted([1.0], dt=2.0), Scenario("s", 1.0, lambda t: np.ones_like(t)))


# --------------------------------------------------------------------------- nonlinear plant
@pytest.fixture(scope="module")
def phys():
    import pavedesign

    return pavedesign.load_model("apt_physical")


def test_nonlinear_plant_runs_on_its_own_equations_by_default(phys):
    """Open-loop voltages held over each 0.1 s sample, the spool driven onto its stop at
    0 V: the default run equals the plant's integrator at its tight default tolerances
    (checked against scipy's Radau in test_physical_plant.py), stepped by hand."""
    volts = [8.0, 20.0, 0.0, 0.0, 4.0]
    sc = step_scenario(0.5, 0.5, t_step=0.1, duration_s=0.1 * len(volts))
    res = simulate(phys, Scripted(volts), sc)
    F, d = phys.integrator(0.1), phys.nominal_disturbance
    x = phys.steady_state(phys.voltage_for_load(0.5))
    xs = [x]
    for v in volts:
        x = np.array(F(x, v, d)).ravel()
        xs.append(x)
    # cvodes at rtol 1e-8 (NONLINEAR_RTOL) against 1e-12: 1e-6 of each state's peak
    xs = np.array(xs)
    err = np.abs(res.x - xs).max(axis=0) / np.abs(xs).max(axis=0)
    assert err.max() < 1e-6, err
    np.testing.assert_allclose(res.u_applied[:-1], volts)
    assert res.x[3:, 2].min() < 0.0 < res.x[:, 4].min()  # on the spool's seat, p > 0


def test_zoh_on_a_nonlinear_plant_runs_its_linearisation_from_its_own_equilibrium(phys):
    p4 = phys.at_load(4.0)
    x_op, u_op = p4.operating_point()
    assert p4.output("load_t", x_op) == pytest.approx(4.0, rel=1e-9)  # Newton's tolerance
    np.testing.assert_array_equal(p4.linearize().A, p4.linearize(x0=x_op, u0=[u_op]).A)
    held = simulate(p4, Scripted([u_op]), step_scenario(4.0, 4.0, duration_s=2.0), method="zoh")
    np.testing.assert_allclose(held.x, np.tile(x_op, (held.t.size, 1)), rtol=1e-9, atol=1e-12)
    assert held.u_applied[0] == pytest.approx(u_op, rel=1e-12)
    # at 0.5 t the linear model's equilibrium is its own, not the nonlinear plant's
    sc = step_scenario(0.5, 0.5, t_step=0.1, duration_s=0.2)
    a, b = Scripted([0.0]), Scripted([0.0])
    lin, non = simulate(p4, a, sc, method="zoh"), simulate(p4, b, sc)
    assert lin.y[0] == pytest.approx(0.5, abs=1e-9) and non.y[0] == pytest.approx(0.5, abs=1e-9)
    sys = p4.linearize()
    gain = -float(sys.C[0] @ np.linalg.solve(sys.A, sys.B[:, 0]))
    assert a.reset_with[1] == pytest.approx(u_op + (0.5 - 4.0) / gain, rel=1e-9)
    assert abs(lin.x[0, 2] - non.x[0, 2]) > 1e-4  # the spool: 0.24 mm against 0.49 mm


def test_a_small_step_agrees_with_the_linearisation(phys):
    """4 t -> 4.05 t about the design point: the nonlinear loop and the linear model's loop
    agree to 2 % of the step (what is left is second order in the deviation)."""
    from pavedesign.defaults import default_controller

    p4 = phys.at_load(4.0)
    sc = step_scenario(4.0, 4.05, t_step=0.5, duration_s=4.0)
    ctrl = default_controller("dmpc_observer", p4)
    lin = simulate(p4, ctrl, sc, method="zoh")
    non = simulate(p4, ctrl, sc)
    assert np.max(np.abs(non.y - lin.y)) < 0.02 * 0.05
    assert non.y[-1] == pytest.approx(4.05, abs=1e-4)


@pytest.mark.parametrize("name", ["pid", "mrac", "dmpc", "dmpc_constrained", "dmpc_observer"])
def test_every_controller_stays_in_the_valve_range_on_the_nonlinear_plant(phys, name):
    """Noise on the load sensor and NaN samples, on a 0.5 t -> 7 t step: the command stays
    inside 0-24 V (the DMPC with its law clamped, as codegen generates it), the spool and
    the piston inside their stops (the seat's regularised penetration is at most 10.5 um,
    docs/physical_plant.md) and the pressure >= 0."""
    from pavedesign.defaults import default_controller
    from pavedesign.loop import with_faults

    p4 = phys.at_load(4.0)
    ctrl = default_controller(name, p4, clamp=name == "dmpc")
    steps = int(round(0.5 / ctrl.dt))
    faulty = with_faults(ctrl, y={steps + 2 * k: math.nan for k in range(5)})
    sc = step_scenario(0.5, 7.0, t_step=0.5, duration_s=6.0)
    res = simulate(p4, faulty, sc, noise_std=0.02, seed=1)
    assert np.all(np.isfinite(res.u)), name
    assert res.u.min() >= 0.0 and res.u.max() <= 24.0, (name, res.u.min(), res.u.max())
    P = phys.params
    pen = 10.5e-6
    assert -pen <= res.x[:, 2].min() and res.x[:, 2].max() <= P["y_max"] + pen
    assert 0.0 <= res.x[:, 0].min() and res.x[:, 0].max() <= P["x_max"]
    assert res.x[:, 4].min() >= 0.0
    assert res.y[-1] > 2.0  # on its way to 7 t despite the faults (the MRAC follows its 20 s model)
