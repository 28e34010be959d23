"""The design review (pavedesign.review): data, no print, same numbers as reproduce."""

import io
import math

import numpy as np
import pytest

from pavedesign.dmpc import DMPCController, design_dmpc, design_for_plant
from pavedesign.metrics import RECORD_DT, overshoot_pct, settling_time
from pavedesign.report.runs import run_scenario, scenario_metrics
from pavedesign.review import design_checks, design_review, recorded_step, step_response
from pavedesign.scenarios import step_scenario


@pytest.fixture(scope="module")
def table_ii(plant):
    return design_for_plant(plant)  # a = 0.5, N = 5, Np = 120, dt = 0.1 s


def test_review_and_reproduce_agree_on_the_table_ii_step(plant, table_ii):
    """One grid for both: the continuous load every RECORD_DT (docs/simulation.md)."""
    rev = design_checks(table_ii, 0.5, 4.0)
    res = run_scenario(plant, DMPCController(table_ii), step_scenario(), 0.0)
    row = scenario_metrics(plant, res)
    assert rev.grid == "record" and rev.grid_dt == pytest.approx(RECORD_DT, rel=1e-12)
    # Eq. 6 is affine and simulate() steps it by the same exact ZOH: the two runs agree
    # to rounding (2e-12 s and 3e-11 % seen); 1e-9 bounds that with room to spare
    assert rev.settling_time == pytest.approx(row["settling_time_s"], abs=1e-9)
    assert rev.overshoot_pct == pytest.approx(row["overshoot_pct"], abs=1e-9)
    # and these are not the numbers on the 0.1 s samples (which miss the intersample peak)
    resp = step_response(table_ii, 0.5, 4.0)
    ts_samples = settling_time(resp.t, resp.y, y_final=4.0, y_initial=0.5)
    os_samples = overshoot_pct(resp.y, y_final=4.0, y_initial=0.5)
    assert rev.settling_time - ts_samples > 0.3 and rev.overshoot_pct - os_samples > 0.5


def test_recorded_step_equals_the_samples_at_the_sampling_instants(table_ii):
    resp = step_response(table_ii, 0.5, 4.0, n_samples=300)
    t, y, grid = recorded_step(table_ii, resp, table_ii.equilibrium_input(0.5))
    M = round(table_ii.dt / RECORD_DT)
    assert grid == "record" and t.size == (resp.t.size - 1) * M + 1
    np.testing.assert_allclose(t[::M], resp.t, atol=1e-12)
    # ZOH over M record steps composes to the design's own ZOH: equal to rounding
    np.testing.assert_allclose(y[::M], resp.y, atol=1e-9)


def test_review_returns_data_and_prints_only_when_asked(table_ii, capsys):
    rev = design_review(table_ii)
    assert capsys.readouterr().out == ""
    rev2 = design_review(table_ii)
    assert capsys.readouterr().out == "" and rev2 == rev
    buf = io.StringIO()
    design_review(table_ii, file=buf)
    assert buf.getvalue().strip() == str(rev)
    assert "every 0.01 s" in str(rev)


def test_design_without_a_continuous_model_reviews_its_samples(table_ii):
    d = design_dmpc(table_ii.Ad, table_ii.Bd, table_ii.Cd, a=0.5, N=5, Np=120, r_w=1.0, dt=0.1,
                    y_offset=table_ii.y_offset)  # fmt: skip
    rev = design_checks(d)
    resp = step_response(d, 0.5, 4.0)
    assert rev.grid == "samples" and "controller's samples" in str(rev)
    assert rev.settling_time == settling_time(resp.t, resp.y, y_final=4.0, y_initial=0.5)
    assert math.isfinite(rev.settling_time)
