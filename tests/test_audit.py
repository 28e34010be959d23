from types import SimpleNamespace

import numpy as np
import pytest

from pavedesign.audit import audit_equations, format_audit, run_audit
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


def test_eq4_5_taken_literally_are_unstable(plant, eq6_by_hand):
    """Eq. 4-5 literally put +beta_e k_c1/V_b on p where Eq. 6 prints -beta_e(K_l+k_c1)/V_b:
    an eigenvalue near +beta_e k_c1/V_b (about +4535 1/s)."""
    from pavedesign.audit import literal_eq45_pressure_term, model_checks

    P = plant.params
    A, _, _ = eq6_by_hand(P)  # Eq. 6 typed in by hand
    A[4, 4] = P["beta_e"] * (P["k_c1"] - P["K_l"]) / P["V_b"]
    lam = np.linalg.eigvals(A).real.max()
    c = literal_eq45_pressure_term(plant)
    assert c.name == "eq4_5.literal_sign" and c.defect
    assert f"{lam:+.0f} 1/s" in c.detail and lam > 4000
    assert c in model_checks(plant)
    report = run_audit()
    assert "eq4_5.literal_sign" in format_audit(report)


def test_leakage_sensitivity_does_not_pin_K_l(plant, static_output_by_hand, eq6_by_hand):
    from pavedesign.audit import LEAKAGE_VALUES, leakage_sensitivity

    rows = leakage_sensitivity(plant)
    assert [r.K_l for r in rows] == list(LEAKAGE_VALUES)
    for row in rows:
        P = {**plant.params, "K_l": row.K_l}
        # independent: the equilibrium and the eigenvalues of Eq. 6 by hand (numpy)
        # rel 1e-9: the same linear equations solved in double precision by two routes
        assert row.load_max_t == pytest.approx(static_output_by_hand(P, 24.0), rel=1e-9)
        ev = np.linalg.eigvals(eq6_by_hand(P)[0])
        assert row.pressure_pole == pytest.approx(ev[np.abs(ev.imag) < 1e-9].real.min(), rel=1e-9)
    # K_l = 0 and 100 x the value used give loads within 1.1 %: the load does not pin K_l
    assert abs(rows[2].load_max_t - rows[0].load_max_t) / rows[0].load_max_t < 0.011


# --------------------------------------------------------------------------- operating points
def test_table_i_fails_the_operating_point_audit_where_the_issue_says(plant):
    from pavedesign.audit import operating_points

    audit = operating_points(plant, loads_t=())
    by = {pt.label: {c.quantity: c for c in pt.checks} for pt in audit.points}
    assert [pt.label for pt in audit.points] == ["0 V", "0.5 t", "4 t", "24 V"]
    at4 = by["4 t"]
    # the corrected Table I model at 4 t (12.2 V): a 20 m stroke, a 0.38 m spool travel
    # and a relief flow of 355 times the pump's 0.36 L/s (Eq. 5: k_q y + k_c1 p)
    assert at4["piston_stroke"].value == pytest.approx(20.14, abs=0.01)
    assert at4["spool_travel"].value == pytest.approx(0.383, abs=0.001)
    assert at4["relief_flow"].value / plant.params["Q_B"] == pytest.approx(355, abs=0.5)
    assert at4["pressure"].value == pytest.approx(12.57e6, rel=1e-3)  # 4 t on 2 x A_2
    assert {at4[q].verdict for q in ("piston_stroke", "spool_travel", "relief_flow")} == {"above"}
    assert at4["pressure"].verdict == "ok"
    assert by["0 V"]["pressure"].verdict == "below"  # Eq. 6's -beta_e Q_B/V_b: p < 0
    assert by["24 V"]["piston_stroke"].value == pytest.approx(39.6, abs=0.05)
    assert not audit.passed
    assert any(f.startswith("relief_flow = 0.128 m^3/s (355 x Q_B) at 4 t") for f in audit.findings)
    # the report's list: one sentence per quantity, with the point farthest outside
    # (4 points here: 0 V, 0.5 t, 4 t, 24 V; the stroke is out at all four, p at 0 V only)
    summary = {s.split()[0]: s for s in audit.summary}
    assert set(summary) == {c.quantity for pt in audit.points for c in pt.checks
                            if c.verdict != "ok"} - {"no range"}  # fmt: skip
    assert summary["piston_stroke"].startswith("piston_stroke leaves its range at 4 of 4 points")
    assert "39.6 m at 24 V, above max 0.3 m" in summary["piston_stroke"]
    assert (
        "at 1 of 4 points" in summary["pressure"]
        and "at 0 V, below min 0 Pa" in summary["pressure"]
    )


def test_physical_model_passes_the_operating_point_audit_from_half_a_tonne_to_seven():
    import pavedesign
    from pavedesign.audit import AUDIT_LOADS_T, operating_points

    plant = pavedesign.load_model("apt_physical")
    audit = operating_points(plant)
    assert audit.passed and audit.findings == ()
    loads = sorted(pt.load_t for pt in audit.points)
    assert {round(x, 6) for x in loads} >= {0.5, 4.0, *AUDIT_LOADS_T}
    for pt in audit.points:
        by = {c.quantity: c for c in pt.checks}
        assert all(c.verdict == "ok" for c in pt.checks)
        # pump = relief + leakage in every steady state (Newton's residual, 1e-9)
        q = {k: by[k].value for k in ("pump_flow", "relief_flow", "leakage_flow")}
        assert q["pump_flow"] == pytest.approx(q["relief_flow"] + q["leakage_flow"], rel=1e-9)
        assert 0 < by["spool_travel"].value <= plant.params["y_max"]


def test_operating_point_tables_print_and_render_markdown(plant):
    from pavedesign.audit import (
        format_operating_points,
        operating_points,
        operating_points_markdown,
    )

    audit = operating_points(plant, loads_t=())
    text = format_operating_points(audit)
    assert "20.14 !" in text and "Findings:" in text
    md = operating_points_markdown(audit)
    assert (
        md.startswith("| point | v (V) | load (t) |")
        and "- piston_stroke leaves its range at 4 of 4" in md
    )


def test_the_report_opens_with_the_model_validity_of_the_model_it_ran(plant):
    from pavedesign.report import ReproduceSettings
    from pavedesign.report.study import Study
    from pavedesign.report.text import read_template
    from pavedesign.report.writer import REPORT_SECTIONS, validity_section

    template = read_template("report.md")
    assert template.index("## Model validity") < template.index("## Claims of the paper")
    assert validity_section in REPORT_SECTIONS
    study = Study(plant, ReproduceSettings(), None, {}, {})
    text = validity_section(study, [])["model_validity"]
    assert "Every verdict below is on this model." in text
    assert "outside the machine's physical ranges" in text
    # one line per quantity, its farthest point: the relief flow 698 x Q_B at 24 V
    assert (
        "- relief_flow leaves its range at 10 of 10 points; "
        "farthest: 0.251 m^3/s (698 x Q_B) at 24 V" in text
    )
