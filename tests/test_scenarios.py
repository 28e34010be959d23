import numpy as np
import pytest

from pavedesign.errors import SettingsError
from pavedesign.scenarios import (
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
