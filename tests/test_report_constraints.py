"""The constraint study of ``pavedesign reproduce`` (pavedesign.report.constraints)."""

import math

import numpy as np
import pytest
from reference_values import FAST_DMPC_LINEAR_U_LOW_V, FAST_DMPC_LINEAR_U_PEAK_V

from pavedesign.dmpc import ConstrainedDMPC, QPStatus
from pavedesign.errors import SettingsError
from pavedesign.report import (
    CONSTRAINT_COLUMNS,
    CONSTRAINT_VARIANTS,
    METRIC_COLUMNS,
    ConstraintStudySettings,
    ReproduceSettings,
    controller_factories,
    qp_counts,
    run_constraint_study,
)
from pavedesign.report.constraints import paper_design_difference
from pavedesign.report.writer import constraints_table
from pavedesign.scenarios import step_scenario
from pavedesign.sim import simulate


@pytest.fixture(scope="module")
def study(plant):
    return run_constraint_study(plant)


def test_the_three_variants_run_the_default_fast_design(study):
    assert tuple(study.results) == CONSTRAINT_VARIANTS == tuple(study.metrics)
    s = study.settings
    assert (s.dt, s.r_w, s.a, s.N, s.Np) == (0.01, 1e-3, 0.5, 5, 120)
    for name, res in study.results.items():
        assert res.controller == name and res.scenario == "step" and res.dt == 0.01


def test_the_linear_law_asks_for_more_than_the_valve_gives(study):
    # docs/dmpc.md: 52.2 V peak and -18.7 V minimum on the linear model
    assert study.linear.u.max() == FAST_DMPC_LINEAR_U_PEAK_V.approx()
    assert study.linear.u.min() == FAST_DMPC_LINEAR_U_LOW_V.approx()


def test_constrained_run_keeps_u_in_the_valve_range_and_reaches_4_t(study):
    res = study.results["dmpc_fast_constrained"]
    assert res.u.min() >= 0.0 and res.u.max() <= 24.0
    # exact: inside the range the valve's clip returns the command itself: never clipped
    np.testing.assert_array_equal(res.u, res.u_applied)
    final = res.y[res.t >= res.t[-1] - 5.0]
    assert np.all(np.abs(final - 4.0) <= 0.02 * 4.0)
    m = study.metrics["dmpc_fast_constrained"]
    assert m["settled"] == 1 and m["settling_time_s"] < 2.0
    assert m["qp_failures"] == 0 and m["fallback_uses"] == 0
    # the QP is needed on a few samples: it is what keeps u inside 0-24 V here
    assert 0 < m["qp_solver_calls"] < m["samples"]
    assert m["qp_solver_calls"] + m["qp_skipped"] == m["samples"]


def test_unconstrained_command_leaves_the_range_and_the_valve_clips_it(study):
    res = study.results["dmpc_fast"]
    assert res.u.max() > 24.0 and res.u.min() < 0.0
    assert res.u_applied.min() >= 0.0 and res.u_applied.max() <= 24.0
    outside = (res.u > 24.0) | (res.u < 0.0)
    np.testing.assert_array_equal(res.u_applied[outside], np.clip(res.u[outside], 0.0, 24.0))
    m = study.metrics["dmpc_fast"]
    assert m["valve_clipped_samples"] == np.count_nonzero(outside)
    assert m["settled"] == 0  # the law winds up
    assert m["u_max_V"] > 52.2  # more than the linear law: wind-up, not just the step


def test_clamped_law_stays_in_range_and_counts_its_clamps(study):
    res = study.results["dmpc_fast_clamped"]
    assert res.u.min() >= 0.0 and res.u.max() <= 24.0
    raw = res.telemetry["u_unclamped"]
    m = study.metrics["dmpc_fast_clamped"]
    assert m["clamp_uses"] == np.count_nonzero((raw > 24.0) | (raw < 0.0)) > 0
    assert m["valve_clipped_samples"] == 0 and m["qp_solver_calls"] == 0
    assert abs(res.y[-1] - 4.0) < 0.02 * 4.0


def test_qp_counts_of_a_controller_that_always_solves(plant):
    design = ConstraintStudySettings().design(plant)
    ctrl = ConstrainedDMPC(design, 0.0, 24.0, skip_inactive=False)
    res = simulate(plant, ctrl, step_scenario(duration_s=1.5))
    c = qp_counts(res)
    assert c["samples"] == 151
    assert c["qp_solver_calls"] == 151 and c["qp_skipped"] == 0
    assert sum(c[f"qp_{s.name.lower()}"] for s in QPStatus) == 151
    assert c["qp_iterations"] >= 151


def test_qp_counts_of_a_controller_without_qp_are_zero(plant):
    from pavedesign.pid import PID

    c = qp_counts(simulate(plant, PID(), step_scenario(duration_s=2.0)))
    assert c["qp_solver_calls"] == c["qp_skipped"] == c["clamp_uses"] == 0
    assert all(c[f"qp_{s.name.lower()}"] == 0 for s in QPStatus)


def test_constraints_table_rows_have_the_metrics_columns(study):
    rows = constraints_table(study)
    assert CONSTRAINT_COLUMNS[: len(METRIC_COLUMNS)] == METRIC_COLUMNS
    assert [r["controller"] for r in rows] == list(CONSTRAINT_VARIANTS)
    for r in rows:
        assert tuple(r) == CONSTRAINT_COLUMNS
        for col in CONSTRAINT_COLUMNS[2:]:
            v = float(r[col])
            if col == "max_deviation":  # no disturbance in the step: not applicable
                assert math.isnan(v), r["controller"]
            elif col == "settling_time_s":  # inf when not settled, never a lower bound
                assert math.isfinite(v) == (r["settled"] == 1.0), r["controller"]
            else:
                assert math.isfinite(v), (r["controller"], col)


def test_paper_design_constrained_equals_unconstrained(plant):
    factories, _ = controller_factories(plant)
    sc = step_scenario()
    results = {
        (c, "step"): simulate(plant, factories[c](), sc) for c in ("dmpc", "dmpc_constrained")
    }
    du, calls, samples = paper_design_difference(results, ("step",))
    assert du < 1e-9 and calls == 0 and samples == 601


def test_bad_constraint_settings_raise():
    for field, value in (("dt", 0.0), ("r_w", -1.0), ("a", 1.0), ("N", 0), ("Np", 2.5)):
        with pytest.raises(SettingsError, match=field):
            ConstraintStudySettings(**{field: value})
    with pytest.raises(SettingsError, match="constraint_study"):
        ReproduceSettings(constraint_study="fast")
    assert ReproduceSettings(constraint_study=None).constraint_study is None


def test_constraint_plot_is_labelled_and_shows_the_band(study):
    import matplotlib.pyplot as plt

    from pavedesign.plots import plot_constraint_study

    fig = plot_constraint_study(study.results.values(), title="c", window=(0.9, 2.0))
    assert len(fig.axes) == 4
    for ax in fig.axes:
        assert ax.get_ylabel().endswith(")") and "(" in ax.get_ylabel()
    assert fig.axes[2].get_xlabel() == "time (s)" == fig.axes[3].get_xlabel()
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert "valve range 0-24 V" in labels
    assert any(lab.startswith("(a) commanded") for lab in labels)  # commanded vs applied
    lo, hi = fig.axes[2].get_ylim()
    assert lo < 0 and hi > 24
    plt.close(fig)
    with pytest.raises(ValueError, match="window"):
        plot_constraint_study(study.results.values(), title="c", window=(2.0, 1.0))
