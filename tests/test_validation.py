"""The validation studies (pavedesign.validation): designs on linear models, runs on the
physical nonlinear plant."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

import pavedesign
from pavedesign import metrics
from pavedesign.validation import (
    CONTROLLERS,
    DESIGN_LOAD_T,
    HOLD_IAE_RATIO,
    HOLD_OVERSHOOT_PP,
    LOADS_T,
    START_T,
    T_STEP_S,
    validate,
)

#: The seat's regularised penetration bound (docs/physical_plant.md): 10.5 um.
SEAT_PENETRATION_M = 10.5e-6


@pytest.fixture(scope="module")
def validation():
    return validate()


def test_every_run_is_there_linear_then_nonlinear(validation):
    keys = {(r.study, r.controller, r.r1_t, r.model) for r in validation.rows}
    for name in CONTROLLERS:
        for r1 in LOADS_T:
            assert {("at_4t", name, r1, "linear"), ("at_4t", name, r1, "nonlinear")} <= keys
    for name in ("pid", "mrac", "dmpc_observer"):
        assert ("table_i", name, DESIGN_LOAD_T, "nonlinear") in keys
    assert len(keys) == len(validation.rows) == 2 * (3 + len(CONTROLLERS) * len(LOADS_T))
    row = validation.rows[0]
    with pytest.raises(dataclasses.FrozenInstanceError):
        row.iae = 0.0  # type: ignore[misc]


def test_rows_are_the_metrics_of_their_runs(validation):
    """Each row's numbers are pavedesign.metrics read on its run (the one home)."""
    for key, res in validation.runs.items():
        row = validation.row(*key)
        r1 = key[2]
        ts = metrics.settling_time(res.t, res.y, y_final=r1, y_initial=START_T, t_step=T_STEP_S)
        assert row.settling_time_s == ts
        assert row.iae == metrics.iae(res.t, res.y - res.r)
        assert row.u_max_V == float(np.max(res.u))


def test_nonlinear_runs_keep_the_stops_and_a_positive_pressure(validation):
    """Spool and stroke never cross their stops beyond the stated penetration, p >= 0."""
    P = pavedesign.load_model("apt_physical").params
    for row in validation.rows:
        if row.model != "nonlinear":
            continue
        assert row.spool_min_mm >= -1e3 * SEAT_PENETRATION_M, row
        assert row.spool_max_mm <= 1e3 * (P["y_max"] + SEAT_PENETRATION_M), row
        assert 0.0 <= row.stroke_min_m and row.stroke_max_m <= P["x_max"], row
        assert row.p_min_MPa >= 0.0, row
        assert 0.0 <= row.u_min_V and row.u_max_V <= 24.0, row


def test_the_linear_models_start_at_their_own_equilibrium(validation):
    """Every run, linear or nonlinear, starts at 0.5 t in equilibrium and ends within 10 %
    of the step from its set-point (the slowest, the MRAC at 1 t, within 9 %)."""
    for (_, name, r1, _), res in validation.runs.items():
        assert res.y[0] == pytest.approx(START_T, abs=1e-9)
        assert abs(res.y[1] - START_T) < 1e-9  # no bump before the step at 1 s
        assert res.y[-1] == pytest.approx(r1, abs=0.1 * (r1 - START_T)), (name, r1)


def test_table_i_model_is_not_the_plant_the_controllers_run_on(validation):
    """On Table I the piston travels 20 m at 4 t; on the physical plant centimetres."""
    lin = validation.row("table_i", "pid", DESIGN_LOAD_T, "linear")
    non = validation.row("table_i", "pid", DESIGN_LOAD_T, "nonlinear")
    assert lin.stroke_max_m > 19.0 and non.stroke_max_m < 0.2


def test_holds_is_read_from_the_rows(validation):
    for name in CONTROLLERS:
        for r1 in LOADS_T:
            lin = validation.row("at_4t", name, r1, "linear")
            non = validation.row("at_4t", name, r1, "nonlinear")
            expect = (
                (math.isfinite(non.settling_time_s) or not math.isfinite(lin.settling_time_s))
                and non.iae <= HOLD_IAE_RATIO * lin.iae
                and non.overshoot_pct <= lin.overshoot_pct + HOLD_OVERSHOOT_PP
            )
            assert validation.holds(name, r1) == expect
    # at the design point every design holds: the linearisation is exact there to first order
    assert all(validation.holds(name, DESIGN_LOAD_T) for name in CONTROLLERS)
    assert set(validation.failures()) == {
        (n, r) for n in CONTROLLERS for r in LOADS_T if not validation.holds(n, r)
    }


def test_the_report_section_says_where_the_design_does_not_hold(validation):
    from pavedesign.report.validation import validation_text
    from pavedesign.report.writer import md_table

    text = validation_text(validation, md_table)
    fails = validation.failures()
    assert ("does **not** hold" in text) == bool(fails)
    for name, r1 in fails:
        assert f"`{name}` at {r1:g} t" in text
    assert text.count("| **no** |") == len(fails) + sum(
        not validation.holds(n, DESIGN_LOAD_T, "table_i") for n in ("pid", "mrac", "dmpc_observer")
    )
    assert validation_text(None, md_table) == "(not run)"
