"""The sampled MRAC controllers on the plant (paper Section II.B; docs/mrac.md)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pavedesign.errors import SettingsError
from pavedesign.loop import Measurement
from pavedesign.mrac import DEFAULT_GAMMA, MRAC, StateSpaceMRAC, reference_model
from pavedesign.scenarios import disturbance_scenario, step_scenario
from pavedesign.sim import simulate

STEP = 3.5  # 0.5 t -> 4 t


def _track(res):
    e = np.abs(res.y - res.telemetry["y_m"])
    late = res.t >= res.t[-1] - 10.0
    theta = np.abs(np.concatenate([res.telemetry["theta_1"], res.telemetry["theta_2"]]))
    return e[-1] / STEP, e[late].max() / STEP, theta.max()


@pytest.mark.parametrize("dt", [0.1, 0.01])
@pytest.mark.parametrize("cls", [MRAC, StateSpaceMRAC])
def test_done_means_tracks_reference_model_on_the_step(plant, cls, dt):
    res = simulate(plant, cls(dt=dt), step_scenario())
    e_end, e_late, theta_peak = _track(res)
    assert e_end <= 0.02  # the criterion: within 2 % of the step after 60 s
    assert e_late < 0.002  # measured: 0.03 % (MRAC), 0.13 % (state space) over 50-60 s
    assert theta_peak < 2.5  # bounded, far inside the projection box (10 V/t)
    assert res.u.min() >= 0.0 and res.u.max() <= 24.0
    assert not res.telemetry["saturated"].any()
    # The parameters converge onto the static-gain manifold theta_1 - theta_2 ~ 1/g.
    if cls is MRAC:
        gain = plant.static_load(1.0) - plant.static_load(0.0)
        th = res.telemetry["theta_1"][-1] - res.telemetry["theta_2"][-1]
        assert th == pytest.approx(1.0 / gain - res.telemetry["theta_0"][-1] / STEP, rel=0.02)


def test_reference_model_starts_at_the_measured_load(plant):
    res = simulate(plant, MRAC(), step_scenario())
    y_m = res.telemetry["y_m"]
    assert y_m[0] == pytest.approx(res.y[0])
    # y_m follows Eq. 22 from 0.5 t: exact ZOH step response delayed by the step time.
    m = reference_model()
    expected = 0.5 + STEP * m.step_response(np.maximum(res.t - 1.0, 0.0))
    np.testing.assert_allclose(y_m, expected, atol=1e-9)


def test_table_ii_gains_fail_but_stay_bounded(plant):
    g = MRAC(gamma_1=5.0, gamma_2=1.0, gamma_0=0.0, dt=0.01)
    res = simulate(plant, g, step_scenario())
    e_end, _, theta_peak = _track(res)
    assert e_end > 1.0  # no tracking: the lightly damped modes are excited
    assert res.telemetry["saturated"].mean() > 0.5
    assert theta_peak <= 10.0 + 1e-12  # projection holds them in the box
    assert np.all(np.isfinite(res.u)) and res.u.min() >= 0 and res.u.max() <= 24


def test_without_projection_table_ii_gains_drift(plant):
    # the unmodified law: no projection and no switching sigma-modification
    free = MRAC(gamma_1=5.0, gamma_2=1.0, gamma_0=0.0, dt=0.01, theta_max=1e12, sigma_s=0.0)
    res = simulate(plant, free, step_scenario(duration_s=60.0))
    _, _, theta_peak = _track(res)
    # measured 23.9 V/t at 20 s, 41.9 V/t at 60 s (adaptation frozen while the valve
    # saturates slows the drift; before that freeze: 36.9 and 96.6 V/t): no bound
    assert theta_peak > 30.0
    e = np.abs(res.y - res.telemetry["y_m"])
    assert res.t[np.argmax(e > 1.0)] < 5.0  # 1 t off the model after 3.25 s


def test_bias_rejects_the_pump_disturbance(plant):
    sc = disturbance_scenario()
    with_bias = simulate(plant, MRAC(), sc)
    without = simulate(plant, MRAC(gamma_0=0.0), sc)
    assert abs(with_bias.y[-1] - with_bias.r[-1]) < 0.05  # measured 0.014 t
    assert abs(without.y[-1] - without.r[-1]) > 0.2  # measured 0.35 t


def test_bumpless_start_and_hold_at_equilibrium(plant):
    c = MRAC()
    u0 = plant.voltage_for_load(2.0)
    y0 = plant.static_load(u0)
    c.reset(Measurement(0.0, plant.steady_state(u0), y0), u0)
    us = [c.step(y0, y0) for _ in range(50)]
    assert us == [pytest.approx(u0, abs=1e-12)] * 50
    tele = c.telemetry()
    assert set(tele) >= {"y_m", "theta_1", "theta_2", "saturated"}
    assert all(isinstance(v, float) for v in tele.values())


def test_trapezoidal_adaptation_rule():
    """With y held at y0 the error is -y_m, known in closed form: theta follows the trapezoid."""
    dt, g1, g2, g0 = 0.1, 0.01, 0.003, 0.02
    c = MRAC(dt=dt, gamma_1=g1, gamma_2=g2, gamma_0=g0, u_min=-1e6, u_max=1e6, theta_max=1e6)
    c.reset(Measurement(0.0, np.zeros(5), 1.0), 5.0)
    n, rt = 100, 2.0
    thetas = []
    for _ in range(n + 1):
        c.step(1.0, 1.0 + rt)
        thetas.append([c.telemetry()[k] for k in ("theta_1", "theta_2", "theta_0")])
    t = dt * np.arange(n + 1)
    e = -rt * reference_model().step_response(t)  # e_k = y - y_m(t_k)
    integral = np.trapezoid(e, t)
    np.testing.assert_allclose(thetas[-1], [-g1 * rt * integral, 0.0, -g0 * integral], rtol=1e-10)


def test_anti_windup_freezes_adaptation_at_the_valve_limit(plant):
    c = MRAC(gamma_1=0.05, gamma_2=0.01, gamma_0=0.2, u_max=3.0)
    res = simulate(plant, c, step_scenario(duration_s=40.0))
    assert res.u.max() <= 3.0
    assert res.telemetry["frozen"].any()
    # Without anti-windup theta_1 would keep integrating the persistent error.
    assert res.telemetry["theta_1"].max() < 2.0


@pytest.mark.parametrize("cls", [MRAC, StateSpaceMRAC])
def test_bad_measurements_take_the_fallback(cls):
    c = cls()
    c.reset(Measurement(0.0, np.zeros(5), 0.5), 1.5)
    u1 = c.step(0.5, 4.0)
    for bad_y, bad_r in ((math.nan, 4.0), (math.inf, 4.0), (0.5, math.nan)):
        u = c.step(bad_y, bad_r)
        assert u == u1 and c.telemetry()["fallback"] == 1.0  # exact: u(k-1) held
        assert all(math.isfinite(v) for v in c.telemetry().values())
    u = c.step(0.6, 4.0)
    assert math.isfinite(u) and 0.0 <= u <= 24.0 and c.telemetry()["fallback"] == 0.0


def test_reset_without_measurement_takes_first_sample():
    c = MRAC()
    c.reset(None, 2.0)
    # exact: y = r = y0 gives e = 0 (theta unchanged) and phi = [0, -0, 1] with the bias
    # starting at 0, so u = u0 + theta^T phi = u0 + 0.0
    assert c.step(1.0, 1.0) == 2.0
    assert c.telemetry()["y_m"] == 1.0


@pytest.mark.parametrize(
    "kwargs, field",
    [
        ({"dt": 0.0}, "dt"),
        ({"gamma_1": -1.0}, "gamma_1"),
        ({"gamma_0": math.nan}, "gamma_0"),
        ({"u_min": 24.0, "u_max": 0.0}, "u_min"),
        ({"theta_init": (20.0, 0.0)}, "theta_max"),
        ({"theta_init": (1.0,)}, "theta_init"),
        ({"sigma": -0.1}, "sigma"),
    ],
)
def test_mrac_rejects_bad_settings(kwargs, field):
    with pytest.raises(SettingsError, match=field):
        MRAC(**kwargs)


@pytest.mark.parametrize(
    "kwargs, field",
    [
        ({"tau": 0.0}, "tau"),
        ({"Q": np.array([[1.0, 0.0], [0.0, -1.0]])}, "Q"),
        ({"Q": np.eye(3)}, "Q"),
        ({"sign_b": 0.5}, "sign_b"),
        ({"gamma_x": (-1.0, 0.0)}, "gamma_x"),
        ({"K_init": (11.0, 0.0, 0.0)}, "K_max"),
    ],
)
def test_state_space_rejects_bad_settings(kwargs, field):
    with pytest.raises(SettingsError, match=field):
        StateSpaceMRAC(**kwargs)


def test_state_space_lyapunov_matrix_and_filtered_derivative():
    c = StateSpaceMRAC(dt=0.01, gamma_x=(0.0, 0.0), gamma_r=0.0, gamma_0=0.0)
    Am = c.reference.A_m
    np.testing.assert_allclose(Am.T @ c.P + c.P @ Am, -np.eye(2), atol=1e-10)
    assert np.all(np.linalg.eigvalsh(c.P) > 0)
    # Closed form of the symbolic audit's P (mrac_ss.lyapunov) for Q = I.
    a0, a1 = c.reference.a_0m, c.reference.a_1m
    assert c.P[0, 1] == pytest.approx(1 / (2 * a0))
    assert c.P[1, 1] == pytest.approx((a0 + 1) / (2 * a0 * a1))
    # The filtered derivative of a ramp of slope 0.3 t/s converges to 0.3.
    c.reset(Measurement(0.0, np.zeros(5), 0.0), 1.0)
    for k in range(3000):
        c.step(0.3 * 0.01 * k, 0.0)
    assert c.telemetry()["dy_f"] == pytest.approx(0.3, rel=1e-6)


def test_defaults_are_documented_values():
    assert DEFAULT_GAMMA == (0.05, 0.01, 0.2)
    c = MRAC()
    assert (c.dt, c.name, c.feedback, c.theta_max, c.sigma) == (0.1, "mrac", "output", 10.0, 0.0)
    assert StateSpaceMRAC().name == "mrac_ss"
