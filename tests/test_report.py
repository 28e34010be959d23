import csv
import math

import numpy as np
import pytest
from reference_values import OPEN_LOOP_SETTLING_TIME_S

from pavedesign.cli import main
from pavedesign.errors import SettingsError
from pavedesign.report import (
    BEYOND_FIGURES,
    CONTROLLERS,
    FIGURES,
    METRIC_COLUMNS,
    SCENARIOS,
    ReproduceSettings,
    controller_factories,
    reference_model_output,
    static_power_function,
)
from pavedesign.scenarios import paper_scenarios
from pavedesign.simulate import simulate


@pytest.fixture(scope="module")
def reproduced(tmp_path_factory):
    out = tmp_path_factory.mktemp("results")
    rc = main(["reproduce", "--out", str(out), "--monte-carlo", "4", "--no-progress"])
    assert rc == 0
    return out


def test_every_figure_and_table_is_written(reproduced):
    for name in FIGURES + BEYOND_FIGURES:
        path = reproduced / name
        assert path.exists(), name
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert path.stat().st_size > 20_000, name  # a real plot, not an empty canvas
    for name in ("metrics.csv", "report.md", "metrics_beyond.csv", "monte_carlo.csv"):
        assert (reproduced / name).exists(), name


def _csv_number(cell):
    """A metrics CSV cell: a float, ``inf`` for an unsettled run, ``n/a`` -> None."""
    return None if cell == "n/a" else float(cell)


def test_metrics_csv_has_every_row_with_numbers_inf_or_n_a(reproduced):
    with (reproduced / "metrics.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert tuple(rows[0]) == METRIC_COLUMNS
    assert {(r["controller"], r["scenario"]) for r in rows} == {
        (c, s) for c in CONTROLLERS for s in SCENARIOS
    }
    assert len(rows) == 12
    for r in rows:
        key = (r["controller"], r["scenario"])
        assert "nan" not in r.values(), key  # a metric that does not apply reads n/a
        # every paper scenario has a constant-reference window: these always apply
        always = [c for c in METRIC_COLUMNS[2:] if c not in ("overshoot_pct", "rise_time_s",
                                                             "max_deviation")]  # fmt: skip
        for col in always:
            v = _csv_number(r[col])
            assert v is not None, (key, col)
            assert math.isfinite(v) or col == "settling_time_s", (key, col)
        # settled = 1 exactly when the settling time is a number
        assert float(r["settled"]) == float(math.isfinite(float(r["settling_time_s"]))), key
        # overshoot and rise time apply to set-point steps, max_deviation to disturbances
        step = r["scenario"] != "disturbance"
        assert (r["overshoot_pct"] != "n/a") == step and (r["rise_time_s"] != "n/a") == step
        assert (r["max_deviation"] != "n/a") == (not step), key
        # every controller keeps the commanded voltage in the valve range
        assert 0.0 <= float(r["u_min_V"]) <= float(r["u_max_V"]) <= 24.0
        assert float(r["energy_kJ"]) > 0
    step = {r["controller"]: r for r in rows if r["scenario"] == "step"}
    # a 4 t load needs 12.22 V in steady state: every controller reaches it
    for r in step.values():
        assert float(r["u_max_V"]) >= 12.2
        assert abs(float(r["steady_state_error"])) < 0.01
    assert float(step["dmpc_constrained"]["qp_failures"]) == 0


def test_metrics_beyond_csv_has_tracking_metrics_and_n_a_step_metrics(reproduced):
    from pavedesign.report import BEYOND_COLUMNS

    with (reproduced / "metrics_beyond.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert {r["controller"] for r in rows} == set(CONTROLLERS)
    for r in rows:
        assert tuple(r) == BEYOND_COLUMNS and "nan" not in r.values()
        for col in ("settling_time_s", "overshoot_pct", "rise_time_s", "steady_state_error",
                    "max_deviation", "settled"):  # fmt: skip
            assert r[col] == "n/a", (r["controller"], col)  # a periodic reference
        assert 0 < float(r["rms_error"]) <= float(r["peak_error"])
        assert abs(float(r["lag_s"])) < 5.0  # within half the 10 s period of the passes


def test_monte_carlo_distribution_reads_the_step_from_the_reference():
    """No step size in the code: a 1 t -> 3 t step at 2 s, first-order runs, known answers."""
    from pavedesign.report.monte_carlo import step_distribution

    t = np.arange(0.0, 40.0 + 0.005, 0.01)
    r = np.where(t >= 2.0, 3.0, 1.0)
    taus = np.array([1.0, 2.0])
    Y = 1.0 + 2.0 * np.where(t >= 2.0, 1 - np.exp(-(t - 2.0)[None, :] / taus[:, None]), 0.0)
    Y = np.vstack([Y, np.full(t.size, np.nan)])  # a diverged run is left out
    U = np.tile(np.linspace(1.0, 5.0, t.size), (3, 1))
    row = step_distribution(t, list(Y), list(U), full=0, r=r)
    assert row["finite_runs"] == 2 and row["settled_runs"] == 2
    # settling tau ln 50 (band entry interpolated between 0.01 s samples: 1e-3 s)
    assert row["settling_median_s"] == pytest.approx(1.5 * math.log(50), abs=1e-3)
    assert row["overshoot_max_pct"] == 0.0 and row["u_max_V"] == 5.0
    # mean of r - y over the last 5 s: 2 tau e^{-(T - 2)/tau}(e^{5/tau} - 1) / 5, tau = 2
    sse = 2 * 2 * math.exp(-38 / 2) * (math.exp(5 / 2) - 1) / 5
    assert row["steady_state_error_max_t"] == pytest.approx(sse, rel=1e-3)  # trapezoid, 0.01 s
    with pytest.raises(SettingsError, match="set-point step"):
        step_distribution(t, list(Y), list(U), full=0, r=np.full(t.size, 3.0))


def test_report_holds_the_claims_table_and_the_figures(reproduced):
    text = (reproduced / "report.md").read_text()
    assert "| paper's claim | measured here | holds? |" in text
    for key in ("settles in about 12 s", "18 s", "24 V", "disturbance", "smoothly", "power"):
        assert key in text, key
    for name in FIGURES:
        assert f"]({name})" in text, name
    assert "Monte Carlo" in text and "Wheel passes" in text
    # the open-loop claim is measured and found not to hold (42 s on the model)
    line = next(ln for ln in text.splitlines() if ln.startswith("| Open loop"))
    measured = f"2 % settling {OPEN_LOOP_SETTLING_TIME_S.value:.1f} s"  # 42.4 s
    assert measured in line and line.endswith("**no** |")


def test_monte_carlo_csv(reproduced):
    with (reproduced / "monte_carlo.csv").open() as fh:
        rows = {r["controller"]: r for r in csv.DictReader(fh)}
    assert set(rows) == set(CONTROLLERS)
    for r in rows.values():
        assert float(r["runs"]) == 4
        assert 0 <= float(r["u_min_V"]) and float(r["u_max_V"]) <= 24


def test_every_controller_keeps_u_in_the_valve_range_in_every_scenario(plant):
    factories, notes = controller_factories(plant)
    assert set(factories) == set(CONTROLLERS) == set(notes)
    for name, make in factories.items():
        for sc in paper_scenarios().values():
            res = simulate(plant, make(), sc)
            assert res.controller == name
            assert res.u.min() >= 0.0 and res.u.max() <= 24.0, (name, sc.name)
            assert np.all(np.isfinite(res.y))


def test_reference_model_output_is_the_table_ii_model():
    from pavedesign.mrac import reference_model

    t = np.arange(0, 60.0001, 0.01)
    r = np.where(t >= 1.0, 4.0, 0.5)
    ym = reference_model_output(t, r)
    # exact ZOH of the model with r held over each record step: the continuous step response
    expected = 0.5 + 3.5 * reference_model().step_response(np.maximum(t - 1.0, 0.0))
    np.testing.assert_allclose(ym, expected, atol=1e-9)


def test_static_power_matches_the_equilibrium(plant):
    power = static_power_function(plant)
    v = plant.voltage_for_load(4.0)
    x = plant.steady_state(v)
    k_q, k_c1 = plant.params["k_q"], plant.params["k_c1"]
    assert power(np.array([4.0]))[0] == pytest.approx(x[4] * (k_q * x[2] + k_c1 * x[4]))


def test_bad_settings_raise():
    with pytest.raises(SettingsError, match="monte_carlo_runs"):
        ReproduceSettings(monte_carlo_runs=-1)
    with pytest.raises(SettingsError, match="monte_carlo_spread"):
        ReproduceSettings(monte_carlo_spread=1.5)


def test_cli_reports_a_bad_output_directory(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    rc = main(["reproduce", "--out", str(blocker / "sub"), "--monte-carlo", "0", "--no-progress"])
    assert rc == 2
    assert "is not a directory" in capsys.readouterr().err  # names --out and the blocker


def test_closed_loop_plots_are_labelled_and_show_the_valve_band(plant):
    import matplotlib.pyplot as plt

    from pavedesign.pid import PID
    from pavedesign.plots import plot_controls, plot_envelope, plot_errors, plot_responses
    from pavedesign.scenarios import step_scenario

    res = simulate(plant, PID(), step_scenario(duration_s=5.0))
    for fig in (
        plot_responses([res], title="r"),
        plot_controls([res], title="u"),
        plot_errors([res], title="e"),
        plot_envelope(res.t, np.stack([res.y, res.y]), res.r, title="mc", label="PID"),
    ):
        ax = fig.axes[0]
        assert "time (s)" == ax.get_xlabel()
        assert "(" in ax.get_ylabel() and ax.get_ylabel().endswith(")")  # unit given
        assert ax.get_legend() is not None and ax.get_title()
        plt.close(fig)
    fig = plot_controls([res], title="u")
    ax = fig.axes[0]
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert "valve range 0-24 V" in labels and "PID (baseline)" in labels
    lo, hi = ax.get_ylim()
    assert lo < 0 and hi > 24  # the whole band is visible
    plt.close(fig)
    with pytest.raises(ValueError, match="against"):
        plot_errors([res], title="e", against="nothing")


def test_markdown_tables_have_a_constant_number_of_columns(reproduced):
    text = (reproduced / "report.md").read_text()
    rows = [ln for ln in text.splitlines() if ln.startswith("|")]
    blocks, current = [], []
    for ln in text.splitlines():
        if ln.startswith("|"):
            current.append(ln)
        elif current:
            blocks.append(current)
            current = []
    assert rows and blocks
    for block in blocks:
        widths = {len(ln.replace("\\|", "").split("|")) for ln in block}
        assert len(widths) == 1, block[0]


def test_constraint_study_files(reproduced):
    from pavedesign.report import CONSTRAINT_COLUMNS, CONSTRAINT_FIGURE, CONSTRAINT_VARIANTS

    assert CONSTRAINT_FIGURE in BEYOND_FIGURES  # checked as a PNG above
    with (reproduced / "metrics_constraints.csv").open() as fh:
        rows = {r["controller"]: r for r in csv.DictReader(fh)}
    assert list(rows) == list(CONSTRAINT_VARIANTS)
    for r in rows.values():
        assert tuple(r) == CONSTRAINT_COLUMNS and r["scenario"] == "step"
        nums = {col: _csv_number(r[col]) for col in CONSTRAINT_COLUMNS[2:]}
        assert [col for col, v in nums.items() if v is None] == ["max_deviation"]  # no disturbance
        finite = all(
            math.isfinite(v)
            for col, v in nums.items()
            if v is not None and col != "settling_time_s"
        )
        assert finite and float(r["settled"]) == float(math.isfinite(nums["settling_time_s"]))
    assert rows["dmpc_fast"]["settling_time_s"] == "inf"  # the unclamped law never settles
    c = rows["dmpc_fast_constrained"]
    assert 0.0 <= float(c["u_min_V"]) <= float(c["u_max_V"]) <= 24.0
    assert float(c["settled"]) == 1 and abs(float(c["steady_state_error"])) < 0.08
    assert float(c["qp_solved"]) == float(c["samples"])  # no failed or inaccurate QP
    a = rows["dmpc_fast"]
    assert float(a["u_max_V"]) > 24.0 and float(a["u_applied_max_V"]) <= 24.0
    text = (reproduced / "report.md").read_text()
    assert f"]({CONSTRAINT_FIGURE})" in text and "**Verdict:**" in text
    section = text[text.index("### Why the constrained DMPC exists") :]
    assert "QP solver ran on 0 of" in section  # the paper's design never needs the QP


def test_report_holds_the_loop_margins_of_the_run(reproduced, plant):
    """The margins table and the modes' sentence are filled from pavedesign.analysis.loop
    (recomputed here on the same plant), not written into the prose."""
    from pavedesign.analysis import loop
    from pavedesign.defaults import default_controller
    from pavedesign.report.loops import LOOPS, LOOPS_FIGURE

    text = (reproduced / "report.md").read_text(encoding="utf-8")
    assert "### Loop margins" in text and f"]({LOOPS_FIGURE})" in text
    assert (reproduced / LOOPS_FIGURE).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    for name, dt in LOOPS:
        a = loop(plant, default_controller(name, plant, dt=dt))
        m = a.margins
        label = f"| {name}{'' if dt is None else ' (non-default dt)'} | {a.dt:g} |"
        row = next(line for line in text.splitlines() if line.startswith(label))
        assert f"| {m.Ms:.3f} @ " in row and f"| {m.phase_margin_deg:.1f} @ " in row
        assert f"| {m.delay_margin_s:.3g} |" in row
    dmpc = loop(plant, default_controller("dmpc", plant))
    line = next(x for x in text.splitlines() if x.startswith("- `dmpc` (dt = 0.1 s)"))
    assert "folded to 21.5 rad/s" in line and f"Ms = {dmpc.margins.Ms:.2f}" in line
