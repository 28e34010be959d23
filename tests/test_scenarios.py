import numpy as np
import pytest

from pavedesign.errors import SettingsError
from pavedesign.scenarios import (
    LoopStart,
    Scenario,
    block_scenario,
    disturbance_scenario,
    paper_scenarios,
    step_scenario,
    wheel_pass_scenario,
)


def test_step_values_and_shapes():
    s = step_scenario(0.5, 4.0, t_step=1.0, duration_s=60.0)
    t = np.array([0.0, 0.99, 1.0, 59.0])
    r, d = s.signals(t)
    np.testing.assert_array_equal(r, [0.5, 0.5, 4.0, 4.0])
    assert d.shape == (4, 2) and not d.any()
    assert s.name == "step" and s.duration_s == 60.0


def test_block_rises_and_falls():
    s = block_scenario(0.5, 4.0, t_on=1.0, t_off=41.0, duration_s=80.0)
    r, _ = s.signals(np.array([0.0, 1.0, 40.9, 41.0, 79.0]))
    np.testing.assert_array_equal(r, [0.5, 4.0, 4.0, 0.5, 0.5])


def test_disturbance_steps_in_pump_flow_and_force():
    s = disturbance_scenario(4.0, t_pump=5.0, dQ_B=-1e-4, t_force=30.0, F_d=2500.0)
    r, d = s.signals(np.array([0.0, 5.0, 29.9, 30.0]))
    np.testing.assert_array_equal(r, 4.0)
    np.testing.assert_array_equal(d[:, 0], [0.0, -1e-4, -1e-4, -1e-4])
    np.testing.assert_array_equal(d[:, 1], [0.0, 0.0, 0.0, 2500.0])


def test_wheel_pass_haversine():
    s = wheel_pass_scenario(0.5, 4.0, period_s=10.0, width_s=5.0, t_first=1.0)
    # peaks at the middle of each pulse, base between pulses, periodic
    r, _ = s.signals(np.array([0.0, 1.0, 3.5, 6.0, 8.0, 13.5, 2.25]))
    np.testing.assert_allclose(r[:6], [0.5, 0.5, 4.0, 0.5, 0.5, 4.0], atol=1e-12)
    assert r[6] == pytest.approx(0.5 + 3.5 * np.sin(np.pi * 1.25 / 5.0) ** 2)
    t = np.linspace(0, 60, 6001)
    rr, _ = s.signals(t)
    assert rr.min() >= 0.5 - 1e-12 and rr.max() <= 4.0 + 1e-12


def test_paper_scenarios_names():
    assert list(paper_scenarios()) == ["step", "block", "disturbance"]


@pytest.mark.parametrize(
    ("factory", "kwargs", "match"),
    [
        (step_scenario, {"t_step": 70.0}, "t_step"),
        (step_scenario, {"r1": float("nan")}, "r1"),
        (block_scenario, {"t_on": 50.0, "t_off": 40.0}, "t_on < t_off"),
        (disturbance_scenario, {"F_d": float("inf")}, "F_d"),
        (wheel_pass_scenario, {"width_s": 12.0}, "width_s"),
    ],
)
def test_bad_settings_raise(factory, kwargs, match):
    with pytest.raises(SettingsError, match=match):
        factory(**kwargs)


def test_bad_signal_shapes_raise():
    s = Scenario("bad", 1.0, lambda t: np.zeros(3))
    with pytest.raises(SettingsError, match="reference"):
        s.signals(np.zeros(4))
    s = Scenario("bad", 1.0, lambda t: np.zeros_like(t), lambda t: np.zeros((len(t), 3)))
    with pytest.raises(SettingsError, match="disturbance"):
        s.signals(np.zeros(4))
    with pytest.raises(SettingsError, match="duration_s"):
        Scenario("x", -1.0, lambda t: t)


def test_loop_start_is_the_equilibrium_at_the_first_reference(plant):
    sc = disturbance_scenario(t_pump=2.0, t_force=5.0, duration_s=8.0)
    start = LoopStart.of(plant, sc, 0.1)
    assert start.t.size == 81 and start.n_steps == 80 and start.dt == 0.1
    np.testing.assert_allclose(start.t, np.arange(81) * 0.1, rtol=0, atol=0)
    r, d_dev = sc.signals(start.t)
    np.testing.assert_array_equal(start.r, r)
    np.testing.assert_array_equal(start.d, plant.nominal_disturbance + d_dev)
    # the static load of u0 is r(0) (to rounding of the affine map), x0 its equilibrium
    assert plant.static_load(start.u0) == pytest.approx(float(r[0]), rel=1e-12)
    np.testing.assert_array_equal(start.x0, plant.steady_state(start.u0, start.d[0]))
    assert start.valve_range == (0.0, 24.0)
    with pytest.raises(ValueError, match="read-only"):
        start.x0[0] = 1.0


def test_loop_start_clips_u0_and_checks_what_it_is_given(plant):
    beyond = step_scenario(50.0, 60.0, duration_s=2.0)  # 50 t needs far more than 24 V
    assert LoopStart.of(plant, beyond, 0.1).u0 == 24.0
    given = LoopStart.of(plant, step_scenario(duration_s=2.0), 0.1, u0=3.0, x0=np.ones(5))
    assert given.u0 == 3.0 and given.x0.tolist() == [1.0] * 5
    sc = step_scenario(duration_s=2.0)
    for kwargs, match in (
        ({"u0": 25.0}, "u0 = 25.0 V must lie in the valve range"),
        ({"x0": np.ones(4)}, "x0 must be a finite vector of 5 states"),
        ({"x0": np.full(5, np.nan)}, "x0 must be a finite vector"),
    ):
        with pytest.raises(SettingsError, match=match):
            LoopStart.of(plant, sc, 0.1, **kwargs)
    with pytest.raises(SettingsError, match="dt = 0"):
        LoopStart.of(plant, sc, 0)
    with pytest.raises(SettingsError, match="shorter than dt = 5.0 s"):
        LoopStart.of(plant, sc, 5.0)
