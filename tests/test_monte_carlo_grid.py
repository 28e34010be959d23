"""One record grid for every metric of the report: the Monte Carlo's runs are recorded on
the grid of metrics.csv, so the Monte Carlo on the nominal plant gives metrics.csv's step
row for every controller."""

from __future__ import annotations

import pytest

from pavedesign.metrics import RECORD_DT, iae
from pavedesign.report.monte_carlo import monte_carlo_step
from pavedesign.report.runs import run_scenario, scenario_metrics
from pavedesign.report.study import CONTROLLERS, controller_factories
from pavedesign.scenarios import step_scenario

# metrics.csv's runs are the per-sample Python loop; the Monte Carlo runs the linear
# batch for the DMPCs and the PID, whose plant model at dt and at dt/substeps agree to
# rounding: measured 3e-11 (overshoot, %) and 2e-11 (IAE, t s) apart; 1e-9 leaves a
# factor 30.
TOL = 1e-9


@pytest.fixture(scope="module")
def factories(plant):
    return controller_factories(plant)[0]


@pytest.mark.parametrize("name", CONTROLLERS)
def test_the_monte_carlo_on_the_nominal_plant_gives_the_metrics_row(plant, factories, name):
    row, runs = monte_carlo_step(plant, [plant], name, factories[name])
    assert runs is not None
    assert float(runs.t[1] - runs.t[0]) == pytest.approx(RECORD_DT, rel=1e-12)
    sc = step_scenario()
    m = scenario_metrics(plant, run_scenario(plant, factories[name](), sc, 0.0))
    assert row["settled_runs"] == row["runs"] == 1.0
    pairs = {
        "settling": (row["settling_median_s"], m["settling_time_s"]),
        "settling p95": (row["settling_p95_s"], m["settling_time_s"]),
        "overshoot": (row["overshoot_max_pct"], m["overshoot_pct"]),
        "|e_ss|": (row["steady_state_error_max_t"], abs(m["steady_state_error"])),
        "u max": (row["u_max_V"], m["u_max_V"]),
        "u min": (row["u_min_V"], m["u_min_V"]),
        "IAE": (iae(runs.t, runs.y[0] - runs.r), m["iae"]),
    }
    off = {k: (a, b) for k, (a, b) in pairs.items() if not abs(a - b) <= TOL}
    assert off == {}
