from types import SimpleNamespace

import numpy as np
import pytest

from pavedesign.audit import audit_equations
from pavedesign.equations import DISTURBANCE_NAMES, EQUATIONS, STATE_NAMES


def test_printed_units_flag_exactly_the_three_known_terms(plant_printed):
    bad = [a.term for a in audit_equations(plant_printed.spec) if not a.consistent]
    assert bad == ["(beta_e K_Q/V_b) x", "-(beta_e K_l/V_b) p", "-(beta_e k_c1/V_b) p"]


def test_corrected_units_consistent_everywhere(plant):
    audits = audit_equations(plant.spec)
    assert len(audits) == sum(len(eq.terms) for eq in EQUATIONS) == 15
    assert all(a.consistent for a in audits)
    p_terms = [a for a in audits if a.equation.startswith("Eq. 6.5")]
    assert {a.expected for a in p_terms} == {"[mass] / [length] / [time] ** 3"}  # Pa/s


def test_printed_terms_have_the_dimension_of_a_pressure(plant_printed):
    found = {a.term: a.found for a in audit_equations(plant_printed.spec)}
    assert found["(beta_e K_Q/V_b) x"] == "[mass] / [length] / [time] ** 2"  # Pa, not Pa/s


def test_audited_terms_are_the_ones_the_plant_integrates(plant):
    """The term tables summed with floats equal the CasADi right-hand side."""
    rng = np.random.default_rng(0)
    x = rng.normal(size=5) * np.array([1e-2, 1e-1, 1e-4, 1e-3, 1e7])
    u, d = 7.5, np.array([3.6e-4, 120.0])
    values = dict(plant.params)
    values.update(zip(STATE_NAMES, x, strict=True))
    values.update(zip(DISTURBANCE_NAMES, d, strict=True))  # Q_B: the disturbance input
    ns = SimpleNamespace(**values, v=u)
    by_terms = np.array([sum(t.expr(ns) for t in eq.terms) for eq in EQUATIONS])
    casadi_rhs = np.array(plant.f(x, u, d)).ravel()
    np.testing.assert_allclose(by_terms, casadi_rhs, rtol=1e-13)
    assert casadi_rhs[4] == pytest.approx(by_terms[4])
