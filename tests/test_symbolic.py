"""Exact residuals of the sympy audit of the paper's MRAC derivation (Section II.B)."""

from __future__ import annotations

import json

import pytest
import sympy as sp

from pavedesign import symbolic
from pavedesign.cli import main

e, y, eddot, theta_2 = sp.symbols("e y eddot theta_2")
a, a_m, b, b_m, gamma = sp.symbols("a a_m b b_m gamma")
a_0m, a_1m, theta_1, r = sp.symbols("a_0m a_1m theta_1 r")


@pytest.fixture(scope="module")
def results():
    return {res.name: res for res in symbolic.run_audit()}


def test_named_cases(results):
    assert list(results) == [
        "mrac1.consistent",
        "mrac1.paper_sign",
        "mrac1.eq9_plus.consistent",
        "mrac1.eq20_gamma_over_b",
        "mrac2.paper",
        "mrac2.ideal_trivial",
        "mrac2.eq17_a_m",
        "mrac_ss.lyapunov",
    ]
    assert [res.holds for res in results.values()] == [
        True, False, True, False, False, True, False, True
    ]  # fmt: skip
    # every defect the report lists is a case here
    assert set(symbolic.PAPER_DEFECTS) <= set(results)


def test_keeping_eq9_plus_with_a_flipped_eq19_also_closes(results):
    """The sign fix of Eq. 9 is not unique: u = theta_1 r + theta_2 y with
    dtheta_2/dt = -gamma y e closes as well; its ideal theta_2* is minus the other's."""
    res = results["mrac1.eq9_plus.consistent"]
    assert res.residual == 0
    assert sp.simplify(res.derivative + a_m * e**2) == 0
    other = dict(results["mrac1.consistent"].steps)["theta_2*"]
    assert sp.simplify(dict(res.steps)["theta_2*"] + other) == 0


def test_eq20_rates_gamma_over_b_leave_a_residual_unless_b_is_one(results):
    res = results["mrac1.eq20_gamma_over_b"]
    assert res.residual != 0
    assert sp.simplify(res.residual.subs(b, 1)) == 0  # gamma/b = gamma only for b = 1
    # the residual is (1 - b)/b times the cross terms that cancel for the rates gamma
    assert sp.simplify(res.residual.subs({b: 2, theta_1: 0, theta_2: 0}) - (
        -e * (a * y - a_m * y + b_m * r) / 2
    )) == 0  # fmt: skip


def test_matching_assumption_makes_the_ideal_parameters_trivial(results):
    steps = dict(results["mrac2.ideal_trivial"].steps)
    assert steps["theta_1*"] == 1 and steps["theta_2*"] == 0
    assert results["mrac2.ideal_trivial"].holds


def test_eq17_writes_a_m_for_a_0m(results):
    res = results["mrac2.eq17_a_m"]
    assert sp.simplify(res.residual - (a_m - a_0m) * e**2) == 0
    assert sp.simplify(res.residual.subs(a_m, a_0m)) == 0  # closes once a_m reads a_0m


def test_consistent_first_order_law_closes(results):
    res = results["mrac1.consistent"]
    assert res.residual == 0
    assert sp.simplify(res.derivative + a_m * e**2) == 0
    steps = dict(res.steps)
    assert sp.simplify(steps["theta_2*"] - (a_m - a) / b) == 0
    assert sp.simplify(steps["theta_1*"] - b_m / b) == 0


def test_paper_sign_leaves_a_y_e_residual(results):
    res = results["mrac1.paper_sign"]
    assert sp.expand(res.residual - 2 * (b * theta_2 + a_m - a) * y * e) == 0
    # V's ideal theta_2 for the printed sign is (a - a_m)/b.
    assert sp.simplify(dict(res.steps)["theta_2*"] - (a - a_m) / b) == 0
    # The residual vanishes only at the ideal parameter: it is not sign-definite.
    assert res.residual.subs(theta_2, (a - a_m) / b) == 0
    assert res.residual.subs({theta_2: 0, a: 2, a_m: 1, y: 1, e: 1}) == -2
    assert res.residual.subs({theta_2: 0, a: 2, a_m: 1, y: 1, e: -1}) == 2


def test_paper_second_order_drops_e_eddot(results):
    res = results["mrac2.paper"]
    assert sp.expand(res.residual + e * eddot) == 0
    assert sp.expand(res.derivative - (-a_0m * e**2 - e * eddot)) == 0
    # The derived error equation is the paper's Eq. 13.
    eq13 = -eddot / a_1m - a_0m / a_1m * e + (b_m * theta_1 - b_m) / a_1m * r
    eq13 -= b_m * theta_2 / a_1m * y
    assert sp.simplify(dict(res.steps)["de/dt (Eq. 13)"] - eq13) == 0


def test_state_space_lyapunov_closes(results):
    res = results["mrac_ss.lyapunov"]
    assert res.residual == 0
    e1, e2, q1, q2 = sp.symbols("e_1 e_2 q_1 q_2")
    assert sp.simplify(res.derivative + q1 * e1**2 + q2 * e2**2) == 0
    steps = dict(res.steps)
    P, Am = steps["P"], steps["A_m"]
    # P solves the Lyapunov equation and is positive definite for a Hurwitz A_m, Q > 0.
    assert sp.simplify(Am.T * P + P * Am + sp.diag(q1, q2)) == sp.zeros(2, 2)
    num = {sp.Symbol("a_0m"): 0.053, sp.Symbol("a_1m"): 0.46, q1: 1.0, q2: 1.0}
    assert all(ev > 0 for ev in sp.Matrix(P.subs(num)).eigenvals())


def test_latex_and_dict(results):
    res = results["mrac2.paper"]
    assert r"\ddot{e}" in res.latex()
    assert res._repr_latex_().startswith("$")
    assert res.as_dict() == {"name": "mrac2.paper", "holds": False, "residual": "-e*eddot"}


def test_first_order_rejects_unknown_sign():
    with pytest.raises(ValueError, match="sign"):
        symbolic.first_order_mrac("minus")


def test_verify_cli_table_and_json(capsys):
    assert main(["verify"]) == 0
    out = capsys.readouterr().out
    assert "mrac2.paper" in out and "-e*eddot" in out
    assert main(["verify", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    by_name = {d["name"]: d for d in data}
    assert set(by_name) >= {"mrac1.consistent", "mrac1.paper_sign", "mrac2.paper"}
    assert by_name["mrac1.consistent"] == {
        "name": "mrac1.consistent",
        "holds": True,
        "residual": "0",
    }
    assert by_name["mrac1.paper_sign"]["holds"] is False
    assert (
        sp.expand(
            sp.sympify(by_name["mrac1.paper_sign"]["residual"])
            - 2 * (b * theta_2 + a_m - a) * y * e
        )
        == 0
    )
    assert by_name["mrac2.paper"]["holds"] is False
    assert "eddot" in by_name["mrac2.paper"]["residual"]
    assert by_name["mrac_ss.lyapunov"]["holds"] is True
