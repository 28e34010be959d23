import math

import numpy as np
import pytest

from pavedesign.analysis import loop
from pavedesign.errors import SettingsError
from pavedesign.loop import Measurement
from pavedesign.metrics import overshoot_pct, settling_time
from pavedesign.pid import (
    DEFAULT_GAINS,
    PID,
    PIDGains,
    max_sensitivity,
    pid_loop,
    tune_pid,
)
from pavedesign.scenarios import paper_scenarios, step_scenario
from pavedesign.sim import simulate


def m(y):
    return Measurement(0.0, np.zeros(5), y)


def test_integral_action_known_answer():
    pid = PID(PIDGains(0.0, 2.0, 0.0), dt=0.1, Tt=math.inf)
    pid.reset(m(1.0), 5.0)
    us = [pid.step(1.0, 1.5) for _ in range(4)]  # constant error 0.5
    np.testing.assert_allclose(us, [5.0, 5.1, 5.2, 5.3])


def test_proportional_and_filtered_derivative_known_answer():
    g = PIDGains(Kp=2.0, Ki=0.0, Kd=0.3, Tf=0.2)
    pid = PID(g, dt=0.1)
    pid.reset(m(1.0), 6.0)
    assert pid.step(1.0, 1.0) == pytest.approx(6.0)  # bumpless
    u1 = pid.step(1.5, 1.0)  # y jumps by 0.5: P = -1, D = -0.3*0.5/0.3 = -0.5
    assert u1 == pytest.approx(6.0 - 1.0 - 0.5)
    u2 = pid.step(1.5, 1.0)  # D decays by Tf/(Tf+h) = 2/3
    assert u2 == pytest.approx(6.0 - 1.0 - 0.5 * 2 / 3)
    # a set-point step gives no derivative kick
    pid.reset(m(1.0), 6.0)
    assert pid.step(1.0, 2.0) == pytest.approx(6.0 + 2.0)


def test_back_calculation_bounds_the_integrator():
    wind = PID(PIDGains(0.0, 1.0, 0.0), dt=0.1, Tt=math.inf)
    anti = PID(PIDGains(0.0, 1.0, 0.0), dt=0.1, Tt=0.5)
    for c in (wind, anti):
        c.reset(m(0.0), 20.0)
        for _ in range(300):  # 30 s of an error of +5 t the loop cannot remove
            assert 0.0 <= c.step(0.0, 5.0) <= 24.0
    assert wind.telemetry()["I"] > 150.0
    # equilibrium of I: Ki e + (u_max - I)/Tt = 0  ->  I = 24 + Tt Ki e = 26.5
    assert anti.telemetry()["I"] == pytest.approx(26.5, abs=1e-6)
    # when the error reverses, the anti-windup PID leaves saturation at once
    u_anti = [anti.step(0.0, -1.0) for _ in range(30)]
    u_wind = [wind.step(0.0, -1.0) for _ in range(30)]
    assert u_anti[-1] < 24.0 and u_wind[-1] == 24.0  # exact: the clamp's literal bound


def test_bad_measurement_holds_the_voltage():
    pid = PID()
    pid.reset(m(2.0), 7.0)
    pid.step(2.0, 2.5)
    u = pid.step(float("nan"), 2.5)
    assert u == pid._u and 0 <= u <= 24
    assert pid.step(2.0, float("inf")) == u
    assert pid.telemetry()["bad_inputs"] == 2.0


def test_overflowing_inputs_hold_the_voltage():
    """Finite but huge inputs overflow the law (0 * inf with the default Kp = 0)."""
    pid = PID()
    pid.reset(m(2.0), 7.0)
    u = pid.step(2.0, 2.5)
    assert pid.step(1e308, -1e308) == u and 0 <= u <= 24
    assert pid.telemetry()["bad_inputs"] == 1.0
    assert pid.step(2.0, 2.5) == pytest.approx(u + pid.gains.Ki * pid.dt * 0.5, rel=1e-9)


def test_default_gains_are_the_migo_tuning(plant):
    tu = tune_pid(plant)
    # DEFAULT_GAINS are this tuning rounded (Kp at its bound 0, Ki = 0.63 and Kd = 0.0044 to
    # 2 digits): the tolerances are half a unit of the last digit kept (8e-3, 1.1e-2)
    assert tu.gains.Kp == pytest.approx(DEFAULT_GAINS.Kp, abs=1e-6)
    assert tu.gains.Ki == pytest.approx(DEFAULT_GAINS.Ki, rel=8e-3)
    assert tu.gains.Kd == pytest.approx(DEFAULT_GAINS.Kd, rel=1.1e-2)
    # MIGO's constraint Ms <= 1.4 is active at the optimum: the search holds it on the
    # frequency grid, the reported Ms is the refined peak between grid points (1e-4)
    assert tu.ms == pytest.approx(1.4, abs=1e-4) and tu.spectral_radius < 1
    # one loop: the tuning's Ms is the Ms of the loop the PID runs (analysis.loop on
    # PID.law()); the same computation on the same matrices, so only rounding (1e-9)
    pid = PID(tu.gains, dt=tu.dt)
    assert tu.ms == pytest.approx(loop(plant, pid).margins.Ms, abs=1e-9)
    sd = plant.linearize("load_t").discretize(0.01, warn=False)
    args = (sd.A, sd.B[:, 0], sd.C[0], 0.01)
    assert max_sensitivity(DEFAULT_GAINS, *args) <= 1.4 + 1e-3
    # the constraint is active: 10 % more integral gain breaks it
    more = PIDGains(DEFAULT_GAINS.Kp, 1.1 * DEFAULT_GAINS.Ki, DEFAULT_GAINS.Kd)
    assert max_sensitivity(more, *args) > 1.4
    # a proportional gain that looks small excites the 19.7 rad/s resonance
    kp = PIDGains(0.3, DEFAULT_GAINS.Ki, DEFAULT_GAINS.Kd)
    rho = np.abs(np.linalg.eigvals(pid_loop(kp, *args))).max()
    assert rho > 1 or max_sensitivity(kp, *args) > 2


def test_loop_matrix_matches_the_simulation(plant):
    """The linear loop matrix of the tuning reproduces a small unsaturated closed-loop run."""
    dt = 0.01
    pid = PID(PIDGains(0.0, 0.5, 0.004), dt=dt)
    res = simulate(plant, pid, step_scenario(2.0, 2.2, t_step=dt, duration_s=3.0))
    sd = plant.linearize("load_t").discretize(dt, warn=False)
    M = pid_loop(pid.gains, sd.A, sd.B[:, 0], sd.C[0], dt)
    # deviation variables around the 2 t equilibrium, reference deviation 0.2 t
    n = 5
    x_eq = res.x[0]
    s = np.zeros(n + 3)
    ys = []
    for k in range(res.t.size):
        ys.append(sd.C[0] @ s[:n])
        s = M @ s
        s[n] += 0.5 * dt * (res.r[k] - 2.0)  # integral of the reference deviation
    np.testing.assert_allclose(res.y - sd.C[0] @ x_eq, ys, atol=1e-9)


def test_closed_loop_on_the_plant_keeps_u_in_the_valve_range(plant):
    for name, sc in paper_scenarios().items():
        res = simulate(plant, PID(), sc)
        assert res.u.min() >= 0.0 and res.u.max() <= 24.0, name
        assert np.all(np.isfinite(res.y))
    res = simulate(plant, PID(), step_scenario())
    i = res.t >= 1.0
    ts = settling_time(res.t[i], res.y[i], y_final=4.0, y_initial=0.5)
    assert 15.0 < ts < 30.0  # integral-dominated: about 23 s
    assert overshoot_pct(res.y, y_final=4.0, y_initial=0.5) < 1.0
    # an unreachable set-point saturates at 24 V and recovers without windup
    big = simulate(plant, PID(), step_scenario(0.5, 9.0, duration_s=60.0))
    assert big.u.max() == 24.0 and big.u.min() >= 0.0  # exact: the clamp's literal bound


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"dt": 0.0}, "dt"),
        ({"u_min": 5.0, "u_max": 1.0}, "u_min < u_max"),
        ({"Tt": 0.0}, "Tt"),
        ({"gains": (1, 2, 3)}, "PIDGains"),
    ],
)
def test_bad_settings_raise(kwargs, match):
    with pytest.raises(SettingsError, match=match):
        PID(**kwargs)


def test_bad_gains_raise():
    with pytest.raises(SettingsError, match="Ki"):
        PIDGains(0.0, -1.0, 0.0)
    with pytest.raises(SettingsError, match="Tf"):
        PIDGains(0.0, 1.0, 0.0, Tf=0.0)
    with pytest.raises(SettingsError, match="finite"):
        PIDGains(float("nan"), 1.0, 0.0)


def test_closed_loop_of_the_pid_and_its_anti_windup(plant):
    """PID.closed_loop(plant_d): the anti-windup term c (u_a - v) cancels while nothing
    saturates, so Tt = 0.5 s and Tt = inf give the same loop (1e-15: c*C added back,
    rounding only), equal to pid_loop; a plant sampled at another dt is refused."""
    dt = 0.01
    sd = plant.linearize("load_t").discretize(dt, warn=False)
    g = PIDGains(0.05, 0.5, 0.004)
    a = PID(g, dt, Tt=0.5).closed_loop(sd)
    b = PID(g, dt, Tt=math.inf).closed_loop(sd)
    np.testing.assert_allclose(a.A, b.A, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(b.A, pid_loop(g, sd.A, sd.B[:, 0], sd.C[0], dt))
    assert a.state_names[-3:] == ("I", "D", "y_prev")
    # D row of the loop (states x, I, D, y_prev): D(k) = a D(k-1) - bd (y(k) - y(k-1))
    al, bd = g.Tf / (g.Tf + dt), g.Kd / (g.Tf + dt)
    np.testing.assert_allclose(b.A[6, :5], -bd * sd.C[0], rtol=1e-15)
    assert (b.A[6, 6], b.A[6, 7]) == pytest.approx((al, bd), rel=1e-15)
    with pytest.raises(SettingsError, match="dt"):
        PID(g, 0.02).closed_loop(sd)
