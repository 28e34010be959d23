import csv
import math
import re
from types import SimpleNamespace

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
from pavedesign.sim import simulate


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
    assert len(rows) == 15  # 5 controllers (dmpc_observer since issue 15) x 3 scenarios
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
    header = "| section | paper's claim | what is measured | measured here | test | verdict |"
    assert header in text
    for key in ("settles in about 12 s", "18 s", "24 V", "disturbance", "smooth tracking", "power"):
        assert key in text, key
    for name in FIGURES:
        assert f"]({name})" in text, name
    assert "Monte Carlo" in text and "Wheel passes" in text
    # the open-loop claim is measured and found not to hold (42 s on the model)
    line = next(ln for ln in text.splitlines() if "| Open loop" in ln)
    measured = f"2 % settling {OPEN_LOOP_SETTLING_TIME_S.value:.1f} s"  # 42.4 s
    assert measured in line and line.endswith("**does not hold** |")


def _claim_row(text, words):
    return next(ln for ln in text.splitlines() if ln.startswith("|") and words in ln)


def _csv_rows(path):
    with path.open() as fh:
        return {(r["controller"], r["scenario"]): r for r in csv.DictReader(fh)}


def test_the_qp_row_reads_what_the_constraint_study_exercised(reproduced):
    """The paper's design never calls OSQP (the unconstrained optimum is admissible); the
    constraint study does, so the verdict reads its QP calls and failures."""
    text = (reproduced / "report.md").read_text()
    row = _claim_row(text, "solves its QP on every sample where it runs")
    assert "OSQP ran on 0 of" in row  # the paper's design: the QP skipped on every sample
    fast = _csv_rows(reproduced / "metrics_constraints.csv")[("dmpc_fast_constrained", "step")]
    calls, failures = int(float(fast["qp_solver_calls"])), int(float(fast["qp_failures"]))
    assert calls > 0  # where the QP does run: the dt = 0.01 s constraint study
    samples = int(float(fast["samples"]))
    assert f"OSQP ran on {calls} of {samples} samples, {failures} failures" in row
    assert row.endswith("| holds |" if failures == 0 else "| **does not hold** |")
    assert row.startswith("| beyond the paper |")  # and so not counted among the paper's claims


def test_report_names_the_mrac_gains_and_runs_table_ii(reproduced):
    from pavedesign.mrac import DEFAULT_GAMMA, TABLE_II_RATES

    text = (reproduced / "report.md").read_text()
    g1, g2, g0 = DEFAULT_GAMMA
    assert f"this report runs gamma_1 = {g1:g}, gamma_2 = {g2:g} and a bias rate" in text
    assert f"gamma_0 = {g0:g}; Table II gives gamma_1/b = {TABLE_II_RATES[0]:g}" in text
    row = _claim_row(text, "adaptation gains of Table II")
    # with Table II's gains the valve sits at a limit most of the time (measured ~94 %)
    sat = float(re.search(r"step: load from [-\d.]+ to [-\d.]+ t, valve at a limit ([\d.]+) %",
                          row).group(1))  # fmt: skip
    assert sat > 50.0 and row.endswith("**does not hold** |")
    # the report's MRAC row of metrics.csv is the run with the default gains
    mrac = _csv_rows(reproduced / "metrics.csv")[("mrac", "step")]
    assert f"at a limit {float(mrac['saturated_pct']):.1f} %" in row


def test_report_names_the_mrac_undershoot_and_its_cause(reproduced):
    text = (reproduced / "report.md").read_text()
    why = next(ln for ln in text.splitlines() if ln.startswith("- **Same response"))
    m = re.search(r"drives the load to (-?[\d.]+) t", why)
    assert m and float(m.group(1)) < 0.5  # below the block's lower set-point
    assert "Its undershoot" in why and "excites the lightly damped cylinder mode" in why


def test_report_states_the_sampling_time_and_the_mode_above_nyquist(reproduced, plant):
    text = (reproduced / "report.md").read_text()
    # independent: the fastest oscillatory mode of Eq. 6 and the Nyquist frequency of 0.1 s
    ev = np.linalg.eigvals(plant.linearize().A)
    w = np.abs(ev[ev.imag > 1e-6])
    assert f"Nyquist frequency,\n{math.pi / 0.1:.1f} rad/s" in text
    assert f"the model's {w.max():.1f} rad/s mode" in text and w.max() > math.pi / 0.1
    assert "0.1 s is this project's choice" in text
    for c in CONTROLLERS:
        assert f"| {c} | step, dt = 0.01 s |" in text, c


def test_report_has_the_leakage_sensitivity(reproduced, static_output_by_hand, plant):
    text = (reproduced / "report.md").read_text()
    assert "cannot be identified from the paper" in text
    for k in (0.0, 8.3e-13, 8.3e-11, 8.3e-9):
        load = static_output_by_hand({**plant.params, "K_l": k}, 24.0)  # Eq. 6 by hand
        assert f"| {k:.3g} | {load:.4f} |" in text, k


def test_power_row_states_the_non_physical_flows(reproduced, plant):
    text = (reproduced / "report.md").read_text()
    row = _claim_row(text, "lowers the power consumption")
    P = plant.params
    x = plant.steady_state(plant.voltage_for_load(4.0))
    q_s = P["k_q"] * x[2] + P["k_c1"] * x[4]  # Eq. 5 at the 4 t equilibrium
    assert f"Q_S = {q_s * 1e3:.0f} L/s against the pump's {P['Q_B'] * 1e3:.2f} L/s" in row
    assert f"{x[0]:.1f} m of cylinder travel" in row
    dmpc = _csv_rows(reproduced / "metrics.csv")[("dmpc", "step")]
    assert f"{float(dmpc['energy_kJ']) / 1e3:.0f} MJ in the DMPC's step run" in row


def test_report_has_a_row_for_every_claim_of_section_iii_and_the_conclusion(reproduced):
    from pavedesign.report.claims import VERDICTS
    from pavedesign.report.text import claim_texts

    text = (reproduced / "report.md").read_text()
    for words in ("feedback of all system state variables", "valve opening system",
                  "transient shows no peaks", "heavy load vehicle", "computational cost",
                  "PLC", "robust without a full model"):  # fmt: skip
        row = _claim_row(text, words)
        assert any(row.endswith(f"| {v} |") or row.endswith(f"| **{v}** |") for v in VERDICTS)
    assert _claim_row(text, "PLC").endswith("**not testable here** |")
    assert len([ln for ln in text.splitlines() if ln.startswith("| ")]) > len(claim_texts())
    # the Laguerre cost ratio from the design: Np / N
    from pavedesign.defaults import default_parameters

    d = default_parameters("dmpc")
    why = next(ln for ln in text.splitlines() if ln.startswith("- **The Laguerre functions"))
    assert f"{d['Np'] / d['N']:.0f} times fewer" in why


def test_laguerre_cost_is_compared_at_the_same_number_of_decision_variables(reproduced, plant):
    """The classical DMPC with Nc = N (the same 5 x 5 Hessian), designed here by hand."""
    from pavedesign.defaults import default_design

    d = default_design(plant)
    N, Np = d.Omega.shape[0], d.Np
    row = _claim_row((reproduced / "report.md").read_text(), "computational cost")
    Phi = np.zeros((Np, N))  # Wang (2009) Eq. 1.8: Markov parameters C A^j B, Toeplitz
    h = [(d.Ce @ np.linalg.matrix_power(d.Ae, j) @ d.Be).item() for j in range(Np)]
    for j in range(N):
        Phi[j:, j] = h[: Np - j]
    F = np.vstack([d.Ce @ np.linalg.matrix_power(d.Ae, m) for m in range(1, Np + 1)])
    K = np.linalg.solve(Phi.T @ Phi + d.r_w_i[0] * np.eye(N), Phi.T @ F)[:1]
    rho = max(abs(np.linalg.eigvals(d.Ae - d.Be @ K)))
    assert f"classical, Nc = {N}: {rho:.4f}" in row
    assert f"Laguerre, N = {N}: spectral radius {d.spectral_radius:.4f}" in row
    assert row.endswith("| holds |" if rho > d.spectral_radius else "| **does not hold** |")


def test_report_lists_the_paper_defects_by_check_name(reproduced):
    text = (reproduced / "report.md").read_text()
    for name in ("eq4_5.literal_sign", "mrac1.eq9_plus.consistent", "mrac1.eq20_gamma_over_b",
                 "mrac2.ideal_trivial", "mrac2.eq17_a_m"):  # fmt: skip
        assert f"`{name}`" in text, name


def test_report_says_why_the_pid_has_no_proportional_gain(reproduced):
    from pavedesign.pid import DEFAULT_GAINS

    text = (reproduced / "report.md").read_text()
    assert DEFAULT_GAINS.Kp == 0.0
    assert "The PID baseline has Kp = 0 V/t: it is an integral controller" in text


def test_no_number_is_written_into_the_report_templates():
    """Every number of report.md comes from a placeholder: the templates carry none."""
    import tomllib

    from pavedesign.report.text import claim_texts, literal_numbers, read_template

    for name in ("report.md", "constraints.md"):
        assert literal_numbers(read_template(name)) == [], name
    for cid, fields in tomllib.loads(read_template("defects.toml")).items():
        for key, text in fields.items():
            assert literal_numbers(text) == [], (cid, key)
    for cid, fields in claim_texts().items():
        for key, text in fields.items():
            assert literal_numbers(text) == [], (cid, key)
    # the check can fail: a number in prose is found, a reference is not
    assert literal_numbers("settles in about 42 s (Fig. 3, Eq. 4-5, k_c1)") == ["42"]
    assert literal_numbers("pole at -4536 1/s") == ["-4536"]


def test_a_missing_placeholder_raises():
    from pavedesign.report.text import render, render_text

    with pytest.raises(SettingsError, match="report.md' needs a value for 'model'"):
        render("report.md")
    with pytest.raises(SettingsError, match="'x'"):
        render_text("at ${x} s", {}, "test")


def _md_table_after(text, heading):
    block = text.split(heading, 1)[1].split("\n\n", 2)[1]
    lines = [ln for ln in block.splitlines() if ln.startswith("|")]
    header = [c.strip() for c in lines[0].strip("|").split("|")]
    return header, [[c.strip() for c in ln.strip("|").split("|")] for ln in lines[2:]]


def test_every_number_of_the_metrics_table_traces_to_metrics_csv(reproduced):
    """The report's metrics table is metrics.csv rounded: each cell within half a unit of
    its last printed digit of the CSV value (itself 6 significant digits)."""
    from pavedesign.report.writer import _SHOWN_METRICS

    text = (reproduced / "report.md").read_text()
    header, rows = _md_table_after(text, "## Metrics (metrics.csv)")
    csv_rows = _csv_rows(reproduced / "metrics.csv")
    assert len(rows) == len(csv_rows)
    for row in rows:
        ref = csv_rows[(row[0], row[1])]
        for (key, _, _), cell in zip(_SHOWN_METRICS, row[2:], strict=True):
            if cell in ("n/a", "not settled"):
                assert ref[key] in ("n/a", "inf"), (row[:2], key)
                continue
            decimals = len(cell.split(".")[1]) if "." in cell else 0
            tol = 0.5 * 10.0**-decimals + 1e-6 * abs(float(ref[key]))  # print + CSV rounding
            assert float(cell) == pytest.approx(float(ref[key]), abs=tol), (row[:2], key)


def test_report_numbers_follow_a_model_parameter(model_file, eq6_by_hand):
    """A copy of the model with another B_c: the open-loop claim's pole, mode, damping
    and settling time follow the model (Eq. 6 by hand), and differ from the nominal."""
    from pavedesign.openloop import open_loop_step
    from pavedesign.plant import load_model
    from pavedesign.report.claims import evaluate_claim
    from pavedesign.report.study import Study

    def claim(path):
        plant = load_model(path)
        ol = open_loop_step(plant)
        study = Study(plant, ReproduceSettings(model=str(path)), ol, {}, {})
        return plant, ol, evaluate_claim(study, "open_loop")

    nominal = claim(model_file())[2]
    path = model_file((r"(\[parameters\.B_c\][^\[]*?value = )0\.45", r"\g<1>2.0"))
    plant, ol, c = claim(path)
    assert plant.params["B_c"] == 2.0
    A, _, _ = eq6_by_hand(plant.params)
    ev = np.linalg.eigvals(A)
    pole = ev[np.abs(ev.imag) < 1e-9].real.min()
    cyl = sorted((abs(v), -v.real / abs(v)) for v in ev if v.imag > 1e-6)[0]
    assert f"pressure pole at {pole:.0f} 1/s" in c.why
    assert f"cylinder mode at {cyl[0]:.1f} rad/s with damping ratio {cyl[1]:.2g}" in c.why
    assert f"settling {ol.settling_time_s:.1f} s" in c.measured
    for key in ("mode_zeta", "settling_s"):
        assert c.values[key] != nominal.values[key], key  # the numbers moved with B_c


def test_monte_carlo_csv(reproduced):
    with (reproduced / "monte_carlo.csv").open() as fh:
        rows = {r["controller"]: r for r in csv.DictReader(fh)}
    assert set(rows) == set(CONTROLLERS)
    for r in rows.values():
        assert float(r["runs"]) == 4
        assert 0 <= float(r["u_min_V"]) and float(r["u_max_V"]) <= 24


def test_the_monte_carlo_section_says_its_grid_from_its_runs(reproduced):
    """The section reads the grid off the runs (t[1] - t[0]): the record of metrics.csv."""
    from pavedesign.metrics import RECORD_DT

    text = (reproduced / "report.md").read_text(encoding="utf-8")
    section = text[text.index("### Monte Carlo") :].split("\n## ")[0]
    said = f"Every run above is recorded every {RECORD_DT:g} s, the record of metrics.csv"
    assert said in section
    assert "sampling time" not in section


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


def _legend_texts(fig):
    legends = list(fig.legends) + [ax.get_legend() for ax in fig.axes if ax.get_legend()]
    return [t.get_text() for lg in legends for t in lg.get_texts()]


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
        assert _legend_texts(fig) and ax.get_title()
        plt.close(fig)
    fig = plot_controls([res], title="u")
    ax = fig.axes[0]
    # the legend sits outside the axes: it covers neither valve limit (Fig. 7)
    assert ax.get_legend() is None and len(fig.legends) == 1
    labels = _legend_texts(fig)
    assert "valve range 0-24 V" in labels and "PID (assumed baseline, MIGO tuning)" in labels
    lo, hi = ax.get_ylim()
    assert lo < 0 and hi > 24  # the whole band is visible
    plt.close(fig)
    with pytest.raises(ValueError, match="against"):
        plot_errors([res], title="e", against="nothing")


def test_figures_say_what_ran_and_keep_coinciding_curves_apart(plant):
    import matplotlib.pyplot as plt

    from pavedesign.defaults import default_controller
    from pavedesign.openloop import open_loop_step
    from pavedesign.plots import CONTROLLER_STYLE, plot_open_loop, plot_responses
    from pavedesign.scenarios import step_scenario

    sc = step_scenario(duration_s=3.0)
    runs = [simulate(plant, default_controller(c, plant), sc) for c in ("dmpc", "dmpc_constrained")]
    label = "DMPC (constrained; QP never active)"
    fig = plot_responses(runs, title="s", labels={"dmpc_constrained": label})
    assert label in _legend_texts(fig)
    lines = {ln.get_label(): ln for ln in fig.axes[0].get_lines()}
    a, b = lines["DMPC (unconstrained)"], lines[label]
    np.testing.assert_allclose(a.get_ydata(), b.get_ydata(), atol=1e-9)  # they coincide
    assert (a.get_linestyle(), a.get_linewidth()) != (b.get_linestyle(), b.get_linewidth())
    assert CONTROLLER_STYLE["dmpc"]["lw"] > 2 * 1.4  # wide under the dashed one
    plt.close(fig)
    fig = plot_open_loop(open_loop_step(plant))
    assert fig.axes[0].get_ylabel() == "total load (t)"  # "t" as in every other figure
    plt.close(fig)


def test_fig14_shows_every_controller_where_its_transient_is(reproduced):
    """One panel per controller, each zoomed on its own transient (Fig. 14)."""
    import matplotlib.image as mpimg

    img = mpimg.imread(reproduced / "fig14_monte_carlo.png")
    assert img.shape[1] > 2.5 * img.shape[0]  # a row of panels, not one axis
    from pavedesign.report.figures import monte_carlo_window
    from pavedesign.report.monte_carlo import MonteCarloRuns
    from pavedesign.report.study import Study

    t = np.arange(0.0, 40.0, 0.1)
    runs = MonteCarloRuns(t, np.ones((2, t.size)), np.where(t >= 1.0, 4.0, 0.5))
    study = Study(None, ReproduceSettings(), None, {}, {}, monte_carlo={"dmpc": {
        "settling_p95_s": 2.0}}, monte_carlo_runs={"dmpc": runs})  # fmt: skip
    lo, hi = monte_carlo_window(study, "dmpc")
    assert lo == pytest.approx(0.8) and hi == pytest.approx(4.0)  # 1 s - 0.1 x 2, 1 + 1.5 x 2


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


def _why(text, words):
    return next(ln for ln in text.splitlines() if ln.startswith("- **") and words in ln)


def test_the_mrac_fall_is_explained_from_its_run(reproduced, plant):
    """Issue 27: after the block's fall the load sits above y_m (50-80 s), theta_1 is frozen
    (its regressor r - y_0 is zero at 0.5 t) and the bias theta_0 winds up; the report's
    text carries the numbers of the run, not written ones."""
    from pavedesign.defaults import default_controller
    from pavedesign.report.claims import mrac_fall
    from pavedesign.report.runs import run_scenario

    res = run_scenario(plant, default_controller("mrac", plant), paper_scenarios()["block"], 0.0)
    v = mrac_fall(res)
    ym = res.telemetry["y_m"]
    for t_at in (50.0, 60.0, 80.0):
        k = int(np.searchsorted(res.t, t_at))
        assert res.y[k] > ym[k], t_at  # the load above its model, not "from below"
    assert v["side_end"] == "above" and float(v["e_end"]) == pytest.approx(
        res.y[-1] - ym[-1], abs=5e-4)  # fmt: skip  # printed to 3 decimals
    k0 = int(np.flatnonzero(np.diff(res.r) < 0)[0]) + 1
    th1 = res.telemetry["theta_1"][k0:]
    assert np.ptp(th1) == 0.0 and float(v["dtheta1"]) == 0.0  # regressor zero: frozen
    assert float(v["regressor"]) == 0.0 and float(v["y0"]) == res.r[k0]
    th0 = res.telemetry["theta_0"][k0:]
    assert float(v["theta0_peak"]) == pytest.approx(th0.max(), abs=5e-3)
    assert th0.max() > th0[0] + 1.0  # the bias winds up by more than a volt
    mrac = _csv_rows(reproduced / "metrics.csv")[("mrac", "block")]
    assert v["sse"] == f"{float(mrac['steady_state_error']):+.3f}"  # metrics.csv's -0.343 t
    why = _why((reproduced / "report.md").read_text(), "Same response")
    assert "tracks the slow y_m from below" not in why
    assert f"the load is above y_m from {v['side_from_s']} s after the edge" in why
    assert f"the final error r - y is {v['sse']} t" in why
    assert f"winds up from {v['theta0_fall']} V at the edge to {v['theta0_peak']} V" in why


def test_the_count_of_claims_names_its_denominator(reproduced, capsys):
    """Only the paper's testable claims are counted: not the beyond-the-paper row, not
    the rows that cannot be tested here."""
    from pavedesign.report.claims import BEYOND_THE_PAPER, tally
    from pavedesign.report.text import claim_texts

    text = (reproduced / "report.md").read_text()
    rows = [ln for ln in text.splitlines() if ln.startswith("| ") and ln.count(" | ") >= 5]
    rows = [r for r in rows if r.split(" | ")[-1].strip(" |*") in
            ("holds", "does not hold", "not exercised", "not testable here")]  # fmt: skip
    assert len(rows) == len(claim_texts())
    paper = [r for r in rows if not r.startswith(f"| {BEYOND_THE_PAPER} |")]
    testable = [r for r in paper if not r.endswith("**not testable here** |")]
    held = sum(r.endswith("| holds |") for r in testable)
    failed = sum(r.endswith("**does not hold** |") for r in testable)
    d = len(testable)
    assert f"Of the {d} claims of the paper testable here, {held} of {d} hold, {failed} of {d} " \
           "do not hold" in text  # fmt: skip
    assert d < len(rows)  # the denominator is not the number of rows
    fake = [SimpleNamespace(section="III", verdict=v) for v in ("holds", "not testable here")]
    fake.append(SimpleNamespace(section=BEYOND_THE_PAPER, verdict="holds"))
    n = tally(fake)
    assert (n["testable"], n["holds"], n["untestable"], n["beyond"]) == (1, 1, 1, 1)


def test_every_pid_verdict_says_the_pid_is_assumed(reproduced):
    """The PID is MIGO-tuned here (Kp = 0); the paper's gains are unknown."""
    text = (reproduced / "report.md").read_text()
    rows = [ln for ln in text.splitlines() if ln.startswith("| ") and ln.count(" | ") >= 5
            and "pid" in ln.split(" | ")[3]]  # fmt: skip
    assert len(rows) >= 10
    for row in rows:
        paper = row.split(" | ")[1]
        assert "The PID is an assumed one (MIGO tuning" in _why(text, f"**{paper}**"), paper


def test_rows_of_section_iii_and_the_conclusion_that_issue_27_found_missing(reproduced):
    text = (reproduced / "report.md").read_text()
    for words, verdict in (
        ("control signal of a reference-model controller", None),
        ("volume of the oil", "**not exercised**"),
        ("more extensive mathematical development", "**not testable here**"),
        ("open-loop behaviour of the system", "**not testable here**"),
        ("handles low error signals", None),
        ("feasibility", None),
    ):
        row = _claim_row(text, words)
        if verdict:
            assert row.endswith(f"| {verdict} |"), words
    assert "R^2 = 0.50" in _claim_row(text, "open-loop behaviour of the system")
    # "for the three cases": the PID passes the closed-loop test, and the row says so
    row = _claim_row(text, "For the three cases")
    assert "passes: pid" in row and row.endswith("**does not hold** |")
    # the MPC's overshoot: the margin and the grid are in the row's explanation
    why = _why(text, "transient shows no peaks")
    assert "The verdict rests on 0.07 points" in why and "0.1 s samples" in why


def test_the_defects_section_gathers_every_defect(reproduced, plant):
    text = (reproduced / "report.md").read_text()
    sec = text[text.index("## Defects of the paper") : text.index("## The leakage constant")]
    for name in plant.spec.corrections:  # K_l, k_c1, K_Q, the spool sign
        assert f"`corrections.{name}` (model file): printed `" in sec, name
    for name in ("k_c1", "K_Q", "spool_input_sign"):
        assert name in plant.spec.corrections
    assert "`notes.pump_flow_sign` (model file)" in sec  # the Q_B sign of Eq. 6
    m = re.search(r"`eq29_a2_beta`.*identity ([\d.e-]+), against ([\d.e-]+) with Wang's", sec)
    assert m and float(m.group(1)) > 0.01 > float(m.group(2))  # printed: not orthonormal
    assert "`eq34_r_l`" in sec and "R_L = r_w I_N" in sec


def test_the_frozen_mrac_loop_is_named_positive_feedback_at_dc(reproduced):
    text = (reproduced / "report.md").read_text()
    line = next(ln for ln in text.splitlines() if ln.startswith("- `mrac`: L at 0 rad/s"))
    l0 = float(re.search(r"L at 0 rad/s is (-[\d.]+)", line).group(1))
    assert l0 < 0 and "a positive feedback at DC" in line and "theta_2 = -0.2" in line
    row = _claim_row(text, "| mrac | 0.1 |")
    gm = float(re.search(r"\| ([\d.]+) @ 0 \|", row).group(1))
    assert gm == pytest.approx(-20 * math.log10(-l0), abs=0.05)  # GM @ 0 rad/s is 1/|L(0)|
    assert not any(ln.startswith("- `pid`: L at 0") for ln in text.splitlines())


def test_the_constraint_verdict_says_the_clamp_settles_too(reproduced):
    text = (reproduced / "report.md").read_text()
    rows = _csv_rows(reproduced / "metrics_constraints.csv")
    b, c = rows[("dmpc_fast_clamped", "step")], rows[("dmpc_fast_constrained", "step")]
    verdict = next(ln for ln in text.splitlines() if ln.startswith("**Verdict:**"))
    assert float(b["settled"]) == 1 and "A plain clamp of the law settles too" in verdict
    assert f"({float(b['iae']):.3f} against {float(c['iae']):.3f} t s)" in verdict
    ratio = float(c["overshoot_pct"]) / float(b["overshoot_pct"])
    assert f"({ratio:.2f} times the clamp's)" in verdict and ratio < 0.6  # the QP halves it


def test_the_mrac_rate_units_come_from_the_registry():
    """gamma_1, gamma_2 in V/(t^3 s) (theta in V/t, regressor and error in t); the docs,
    the MRAC's docstring and the stability map say the same."""
    from pathlib import Path

    from pavedesign.audit import mrac_rate_units
    from pavedesign.mrac import MRAC
    from pavedesign.units import ureg

    units = mrac_rate_units()
    assert units == {"gamma_1": "V/(t^3 s)", "gamma_2": "V/(t^3 s)", "gamma_0": "V/(t s)"}
    g1 = 1 * ureg.volt / (ureg.force_metric_ton**3 * ureg.second)
    dtheta = g1 * ureg.force_metric_ton * ureg.force_metric_ton  # gamma (r - y0) e
    assert dtheta.to(ureg.volt / ureg.force_metric_ton / ureg.second).magnitude == 1.0
    root = Path(__file__).resolve().parent.parent
    mrac_md = (root / "docs" / "mrac.md").read_text()
    assert f"`gamma_2 = 0.01` ({units['gamma_2']})" in mrac_md and "t^2 s" not in mrac_md
    assert f"in {units['gamma_1']}." in (MRAC.__doc__ or "")
