"""Reference model (Eq. 22-23) and second-order fit (Eq. 8) of the MRAC."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg
import scipy.optimize
import scipy.signal
from reference_values import MRAC_FIT_A0, MRAC_FIT_A1, MRAC_FIT_B

from pavedesign.errors import DesignError
from pavedesign.mrac import (
    TABLE_II_RATES,
    fit_second_order,
    fit_step_response,
    reference_model,
    second_order_step,
)


def test_reference_model_from_table_ii():
    m = reference_model()
    assert m.w_n == pytest.approx(4.6 / 20.0)
    assert m.a_1m == pytest.approx(2 * 0.23) and m.a_0m == pytest.approx(0.23**2)
    assert m.b_m == m.a_0m  # unit DC gain
    np.testing.assert_allclose(np.linalg.eigvals(m.A_m), [-0.23, -0.23], atol=1e-6)


def test_reference_model_true_settling_time():
    m = reference_model(20.0, 1.0)
    # Critically damped: (1 + x) e^-x = band, independently solved.
    x2 = scipy.optimize.brentq(lambda x: (1 + x) * math.exp(-x) - 0.02, 1, 20)
    # 25.36 s, not the 20 s of Table II (4.6 / w_n is the underdamped envelope rule).  The
    # method reads a 2 ms grid with interpolation: 1e-7 s from the root today; 1e-5 s bound
    assert m.settling_time() == pytest.approx(x2 / m.w_n, abs=1e-5)
    assert x2 / m.w_n > 1.25 * 20.0
    # An underdamped model settles by the envelope rule 4.6/(rho w_n) within 1 % more closely.
    u = reference_model(20.0, 0.5)
    assert u.settling_time(0.01) < 1.3 * 20.0


@pytest.mark.parametrize("rho", [0.5, 1.0, 2.0])
def test_reference_discretisation_is_exact(rho):
    m = reference_model(10.0, rho)
    Ad, Bd = m.discretize(0.1)
    np.testing.assert_allclose(Ad, scipy.linalg.expm(m.A_m * 0.1), rtol=1e-12)
    x = np.zeros(2)
    ys = []
    for _ in range(200):
        x = Ad @ x + Bd * 1.0
        ys.append(x[0])
    t = 0.1 * np.arange(1, 201)
    np.testing.assert_allclose(ys, m.step_response(t), atol=1e-12)
    # scipy's lsim counts time from T[0]: start the grid at 0.
    _, y_ref = scipy.signal.step(scipy.signal.lti([m.b_m], [1, m.a_1m, m.a_0m]), T=np.r_[0, t])
    np.testing.assert_allclose(m.step_response(t), y_ref[1:], atol=1e-9)


@pytest.mark.parametrize("bad", [{"t_s": 0.0}, {"t_s": -1.0}, {"rho": 0.0}, {"t_s": math.nan}])
def test_reference_model_rejects_bad_settings(bad):
    with pytest.raises(DesignError, match=next(iter(bad))):
        reference_model(**bad)


@pytest.mark.parametrize("a1,a0", [(0.4, 388.0), (20.0, 100.0), (50.0, 100.0)])
def test_second_order_step_matches_scipy(a1, a0):
    t = np.linspace(0, 5, 501)
    _, y = scipy.signal.step(scipy.signal.lti([2.0 * 1.5], [1.0, a1, a0]), T=t)
    np.testing.assert_allclose(second_order_step(a1, a0, 2.0, t, 1.5), y, atol=1e-12)


def test_fit_recovers_a_true_second_order_system():
    t = np.linspace(0, 20, 2001)
    y = second_order_step(1.3, 9.0, 4.5, t, 2.0)
    fit = fit_step_response(t, y, 1.0, 3.0)
    assert (fit.a_1, fit.a_0, fit.b) == pytest.approx((1.3, 9.0, 4.5), rel=1e-6)
    assert fit.rms_error < 1e-8 and fit.r_squared == pytest.approx(1.0)


def test_fit_of_the_plant(plant, plant_load_t):
    fit = fit_second_order(plant)
    # The fit locks onto the dominant lightly damped mode of the full plant ...
    lam = plant_load_t.poles
    dominant = lam[np.argmin(np.abs(lam.real))]  # either of the pair: only |imag| is used
    assert fit.w_n == pytest.approx(abs(dominant.imag), rel=2e-3)
    # ... with the values docs/mrac.md and Table II's gains (gamma_2 = b) quote ...
    assert fit.a_1 == MRAC_FIT_A1.approx()
    assert fit.a_0 == MRAC_FIT_A0.approx()
    assert fit.b == MRAC_FIT_B.approx()
    # ... with the plant's static gain to 1 % ...
    gain = plant.static_load(1.0) - plant.static_load(0.0)
    assert fit.dc_gain == pytest.approx(gain, rel=0.01)
    # ... and a large error: one second-order model cannot hold both resonances.
    assert 0.07 < fit.relative_error < 0.10
    assert 0.45 < fit.r_squared < 0.55
    assert fit.max_error > 3.0
    g1, g2 = fit.paper_gains()
    assert (g1 / fit.b, g2 / fit.b) == pytest.approx(TABLE_II_RATES)


def test_fit_rejects_bad_data():
    t = np.linspace(0, 1, 50)
    with pytest.raises(DesignError, match="v1 = v0"):
        fit_step_response(t, t, 2.0, 2.0)
    with pytest.raises(DesignError, match="finite"):
        fit_step_response(t, np.full(50, np.nan), 0.0, 1.0)
    with pytest.raises(DesignError, match="increase"):
        fit_step_response(t[::-1], t, 0.0, 1.0)
