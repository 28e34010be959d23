import math

import numpy as np
import pytest
from reference_values import OPEN_LOOP_SETTLING_TIME_S

from pavedesign.errors import SettingsError
from pavedesign.metrics import iae, overshoot_pct, settling_time
from pavedesign.openloop import open_loop_step, static_load_map


def test_first_order_settling_time_known_answer():
    tau = 2.0
    t = np.linspace(0, 30, 30001)
    y = 1 - np.exp(-t / tau)
    ts = settling_time(t, y, y_final=1.0, y_initial=0.0)
    assert ts == pytest.approx(tau * math.log(50), abs=1e-5)


def test_unsettled_response_is_inf():
    t = np.linspace(0, 1, 11)
    assert settling_time(t, t, y_final=10.0, y_initial=0.0) == math.inf


def test_metrics_reject_nan():
    t = np.linspace(0, 1, 5)
    with pytest.raises(SettingsError, match="finite"):
        iae(t, np.array([0, 1, np.nan, 1, 1]))


def test_overshoot_and_iae():
    t = np.linspace(0, 1, 101)
    assert overshoot_pct(np.array([0.0, 1.2, 1.0]), y_final=1.0, y_initial=0.0) == pytest.approx(20)
    assert iae(t, np.ones_like(t)) == pytest.approx(1.0)


def test_open_loop_step_of_the_model(plant, static_output_by_hand):
    r = open_loop_step(plant)
    # the paper quotes about 12 s; the lightly damped 19.7 rad/s mode (zeta 0.0037) rings longer
    assert r.settling_time_s == OPEN_LOOP_SETTLING_TIME_S.approx()
    # independent: the static map from the equilibrium of Eq. 6 by hand (numpy); one 5x5
    # solve each, so equal to rounding (~1e-13 relative): 1e-12
    P = plant.params
    y0, y1, y12 = (static_output_by_hand(P, v) for v in (0.0, 1.0, 12.0))
    assert r.dc_gain == pytest.approx(y1 - y0, rel=1e-12)
    assert r.offset == pytest.approx(y0, rel=1e-12) and r.offset < 0  # the pump term
    assert r.final_value == pytest.approx(y12, rel=1e-12)
    assert r.y.max() > 1.6 * r.final_value  # strong ringing overshoot
    # independent: the slowest mode from numpy's eigenvalues (rounding ~1e-14 relative)
    slowest = np.min(np.abs(np.linalg.eigvals(plant.linearize().A).real))
    assert r.slowest_time_constant_s == pytest.approx(1 / slowest, rel=1e-9)
    # after 120 s (8.8 time constants of the slowest mode) the ringing's envelope is below
    # the step times exp(-120 s / tau) = 5.9e-4 t (2.7e-4 t left today)
    envelope = (y12 - y0) * math.exp(-r.t[-1] * slowest)
    assert r.y[-1] == pytest.approx(r.final_value, abs=envelope)


def test_static_load_map_is_affine(plant):
    v, load = static_load_map(plant)
    np.testing.assert_allclose(v, [0, 4, 8, 12, 16, 20, 24])
    np.testing.assert_allclose(np.diff(load, 2), 0, atol=1e-12)


def test_open_loop_rejects_voltage_outside_valve(plant):
    with pytest.raises(SettingsError, match="v1 = 30.*valve range"):
        open_loop_step(plant, v1=30.0)
