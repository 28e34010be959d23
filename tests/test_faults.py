"""Measurement plausibility and reachable references (issue 20), one guard for every
controller: pavedesign.checks.MeasurementGuard, the model file's [sensors.load]."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pavedesign.checks import DEFAULT_FAULT_AFTER, MeasurementGuard, SignalLimits
from pavedesign.defaults import CONTROLLERS, default_controller
from pavedesign.errors import ModelFileError, SettingsError
from pavedesign.loop import with_faults
from pavedesign.metrics import recovery_time
from pavedesign.modelfile import read_model_file
from pavedesign.mrac import StateSpaceMRAC
from pavedesign.scenarios import step_scenario
from pavedesign.sim import simulate

LIMITS = SignalLimits(-2.0, 10.0, 0.0, 8.0, rate_max=50.0, fault_after=3)


# --------------------------------------------------------------------------- the guard
def test_guard_passes_plausible_and_rejects_the_rest():
    g = MeasurementGuard(LIMITS, dt=0.1)
    assert g.measurement(4.0) == 4.0
    for bad in (math.nan, math.inf, -math.inf, 1e308, -1e308, 20.0, -2.5):
        assert math.isnan(g.measurement(bad))
        g.measurement(4.0)
    assert g.bad_samples == 7 and not g.fault


def test_guard_rate_limit_widens_with_the_gap():
    g = MeasurementGuard(LIMITS, dt=0.1)  # 50 t/s: 5 t per sample
    g.reset(1.0)
    assert math.isnan(g.measurement(6.5))  # 5.5 t in one sample
    assert g.measurement(6.0) == 6.0  # 5 t in two samples since the last plausible one
    assert g.bad_samples == 1


def test_guard_reports_a_fault_after_k_bad_samples_and_clears_it():
    g = MeasurementGuard(LIMITS, dt=0.1)
    flags = []
    for _ in range(4):
        g.measurement(30.0)
        flags.append(g.telemetry()["sensor_fault"])
    assert flags == [0.0, 0.0, 1.0, 1.0]  # fault_after = 3
    assert g.measurement(4.0) == 4.0 and g.telemetry()["sensor_fault"] == 0.0
    assert g.bad_samples == 4


def test_guard_limits_the_reference():
    g = MeasurementGuard(LIMITS, dt=0.1)
    assert g.reference(10.0) == 8.0 and g.r_limited
    assert g.reference(-1.0) == 0.0 and g.r_limited
    assert g.reference(3.0) == 3.0 and not g.r_limited
    assert math.isnan(g.reference(math.nan))  # the controller's own fallback handles it


def test_guard_without_limits_rejects_only_non_finite():
    g = MeasurementGuard(None, dt=0.1)
    assert g.measurement(1e308) == 1e308 and g.reference(1e308) == 1e308
    assert math.isnan(g.measurement(math.inf)) and g.fault_after == DEFAULT_FAULT_AFTER


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"y_min": 5.0, "y_max": 1.0}, "y_min"),
        ({"y_min": -math.inf, "y_max": 1.0}, "y_min, y_max"),
        ({"y_min": 0.0, "y_max": 1.0, "r_min": 2.0, "r_max": 1.0}, "r_min"),
        ({"y_min": 0.0, "y_max": 1.0, "rate_max": 0.0}, "rate_max"),
        ({"y_min": 0.0, "y_max": 1.0, "fault_after": 0}, "fault_after"),
    ],
)
def test_signal_limits_name_the_bad_field(kwargs, field):
    with pytest.raises(SettingsError, match=field):
        SignalLimits(**kwargs)


# --------------------------------------------------------------------------- model file
def test_plant_limits_are_the_reachable_range_widened_by_the_margin(plant):
    lim = plant.signal_limits()
    lo, hi = plant.static_load(0.0), plant.static_load(24.0)  # the valve limits
    margin = plant.spec.sensor_load.margin
    assert margin == 0.25  # models/apt_load_system.toml
    # same arithmetic as the definition: exact up to one rounding
    assert (lim.r_min, lim.r_max) == pytest.approx((lo, hi), rel=1e-15)
    assert lim.y_min == pytest.approx(lo - margin * (hi - lo), rel=1e-14)
    assert lim.y_max == pytest.approx(hi + margin * (hi - lo), rel=1e-14)
    assert math.isinf(lim.rate_max)


def _model_with_sensors(tmp_path, text: str):
    src = read_model_file("apt_load_system").path.read_text(encoding="utf-8")
    start = src.index("[sensors.load]")
    end = src.index("[corrections.K_l]")
    path = tmp_path / "m.toml"
    path.write_text(src[:start] + text + "\n" + src[end:], encoding="utf-8")
    return path


def test_explicit_sensor_range_and_rate(tmp_path):
    from pavedesign.plant import load_model

    path = _model_with_sensors(
        tmp_path,
        '[sensors.load]\nmin = -1\nmax = 12\nunit = "force_metric_ton"\n'
        'rate_max = 40\nrate_unit = "force_metric_ton/s"\n',
    )
    lim = load_model(path).signal_limits()
    # pint's tonne-force -> N -> t round trip: a few ulps
    assert (lim.y_min, lim.y_max, lim.rate_max) == pytest.approx((-1.0, 12.0, 40.0), rel=1e-12)


@pytest.mark.parametrize(
    ("text", "field"),
    [
        ('[sensors.load]\nmargin = 0.2\nmin = 0\nmax = 9\nunit = "kN"\n', "sensors.load.margin"),
        ("[sensors.load]\nmargin = -0.1\n", "sensors.load.margin"),
        ("[sensors.load]\nmin = 0\nmax = 9\n", "sensors.load.unit"),
        ('[sensors.load]\nmin = 9\nmax = 0\nunit = "kN"\n', "sensors.load"),
        ('[sensors.load]\nmin = 0\nmax = 9\nunit = "V"\n', "sensors.load.unit"),
        ("[sensors.load]\nrate_max = 5\n", "sensors.load.rate_max"),
        ("[sensors.load]\nspan = 5\n", "sensors.load.span"),
        ("[sensors.pressure]\nmargin = 0.1\n", "sensors.pressure"),
    ],
)
def test_bad_sensor_tables_raise_naming_the_field(tmp_path, text, field):
    with pytest.raises(ModelFileError, match=field.replace(".", r"\.")):
        read_model_file(_model_with_sensors(tmp_path, text))


# --------------------------------------------------------------------------- controllers
T_FAULT = 30.0


def _runs(plant, name, **faults):
    sc = step_scenario(0.5, 4.0, 1.0, 60.0)
    nominal = simulate(plant, default_controller(name, plant), sc)
    c = default_controller(name, plant)
    k = int(round(T_FAULT / c.dt))
    fault = {key: {k + i: v for i in range(n)} for key, (v, n) in faults.items()}
    return nominal, simulate(plant, with_faults(c, **fault), sc), k


@pytest.mark.parametrize("name", CONTROLLERS)
@pytest.mark.parametrize("value", [1e308, -1e308, 20.0])
def test_one_implausible_sample_is_held_and_counted(plant, name, value):
    nominal, run, k = _runs(plant, name, y=(value, 1))
    dt = run.dt
    i = int(round(k * dt / (run.t[1] - run.t[0])))
    tele = run.telemetry
    assert tele["bad_samples"][i] == 1.0 and tele["bad_samples"][-1] == 1.0
    assert tele["sensor_fault"].max() == 0.0
    if "skipped_corrections" in tele:
        # the observer-based DMPC (issue 15): the bad sample skips the observer's
        # correction and the law runs on the prediction (no hold)
        assert tele["measurement_ok"][i] == 0.0 and tele["measurement_ok"][i - 1] == 1.0
        assert tele["skipped_corrections"][i] == 1.0 and tele["skipped_corrections"][-1] == 1.0
    else:
        assert run.u[i] == run.u[i - 1]  # the last voltage held
    # held for one sample: the load stays within 2 % of the set-point of the clean run
    assert recovery_time(run.t, run.y, nominal.y, t_fault=T_FAULT, band=0.08) == 0.0


@pytest.mark.parametrize("name", CONTROLLERS)
def test_k_bad_samples_report_a_fault(plant, name):
    _, run, k = _runs(plant, name, y=(20.0, DEFAULT_FAULT_AFTER + 2))
    step = int(round(run.dt / (run.t[1] - run.t[0])))
    flags = run.telemetry["sensor_fault"][::step]
    expected = np.zeros(flags.size)
    expected[k + DEFAULT_FAULT_AFTER - 1 : k + DEFAULT_FAULT_AFTER + 2] = 1.0
    np.testing.assert_array_equal(flags, expected)


@pytest.mark.parametrize("name", CONTROLLERS)
def test_unreachable_reference_is_limited_and_flagged(plant, name):
    c = default_controller(name, plant)
    sc = step_scenario(0.5, 10.0, 1.0, 10.0)
    run = simulate(plant, c, sc)
    hi = plant.static_load(24.0)
    assert run.telemetry["r_limited"][0] == 0.0 and run.telemetry["r_limited"][-1] == 1.0
    if "y_m" in run.telemetry:  # the MRAC's reference model stays in the reachable range
        assert run.telemetry["y_m"].max() <= hi


def test_state_space_mrac_uses_the_same_guard(plant):
    m = StateSpaceMRAC(limits=plant.signal_limits())
    m.reset(None, 5.0)
    m.step(2.0, 2.0)
    theta = m.K.copy()
    assert m.step(1e308, 1e308) == m._u and np.array_equal(m.K, theta)
    tele = m.telemetry()
    assert tele["bad_samples"] == 1.0 and tele["fallback"] == 1.0


def test_recovery_time_definition():
    t = np.arange(0.0, 10.0, 1.0)
    ref = np.zeros_like(t)
    y = np.where((t >= 3) & (t <= 5), 1.0, 0.0)
    assert recovery_time(t, y, ref, t_fault=2.0, band=0.5) == 4.0  # back at t = 6
    assert recovery_time(t, ref, ref, t_fault=2.0, band=0.5) == 0.0
    assert recovery_time(t, np.ones_like(t), ref, t_fault=2.0, band=0.5) == math.inf
    with pytest.raises(SettingsError, match="band"):
        recovery_time(t, y, ref, t_fault=0.0, band=0.0)


# --------------------------------------------------------------------------- the MRAC recovers
def _mrac_recovery(plant, limits, **faults):
    """Recovery of the MRAC to within 2 % (0.08 t) of its reference model after the fault
    ends, on the step 0.5 -> 4 t with the fault at 100 s."""
    from pavedesign.mrac import MRAC

    m = MRAC(limits=limits)
    k = 1000  # 100 s at dt = 0.1 s
    fault = {key: {k + i: v for i in range(n)} for key, (v, n) in faults.items()}
    n_max = max(n for _, n in faults.values())
    run = simulate(plant, with_faults(m, **fault), step_scenario(0.5, 4.0, 1.0, 400.0))
    t_end = 100.0 + 0.1 * n_max
    return recovery_time(run.t, run.y, run.telemetry["y_m"], t_fault=t_end, band=0.08), run


@pytest.mark.parametrize(
    ("guarded", "faults", "measured_s"),
    [
        # (issue 20: the previous law never recovered from any of these; inf)
        (False, {"y": (20.0, 1)}, 162.0),  # the law alone, the spike taken at face value
        (True, {"y": (20.0, 1)}, 0.0),  # the default: the spike is a bad sample
        (False, {"r": (10.0, 100)}, 27.7),  # r = 10 t held 10 s, then 4 t
        (True, {"r": (10.0, 100)}, 25.2),  # the same, r limited to 7.87 t
        (True, {"r": (1e308, 1)}, 15.2),  # one r = 1e308, limited to 7.87 t
    ],
)
def test_mrac_recovers_within_2_percent_of_its_model(plant, guarded, faults, measured_s):
    rec, run = _mrac_recovery(plant, plant.signal_limits() if guarded else None, **faults)
    # measured (benchmarks/fault_recovery.py); margin 25 % + 5 s for other platforms' rounding
    assert rec <= 1.25 * measured_s + 5.0, rec
    # theta back inside the box, off its bound of 10 V/t
    assert abs(run.telemetry["theta_2"][-1]) < 1.0
    assert run.u.min() >= 0.0 and run.u.max() <= 24.0


def test_mrac_adaptation_freezes_while_saturated(plant):
    """Held at an unreachable 10 t without the reference limit, the valve saturates at
    24 V and the gradient stops (anti-windup for theta): theta moves only by leakage."""
    from pavedesign.mrac import MRAC

    m = MRAC(limits=None)
    run = simulate(plant, m, step_scenario(0.5, 10.0, 1.0, 120.0))
    tele = run.telemetry
    sat = (tele["saturated"] == 1.0) & (run.t > 60.0)
    assert sat.sum() > 500  # the valve sits at 24 V for the last 60 s (600 samples)
    frozen = tele["frozen"][sat]
    assert frozen.mean() > 0.99
    # theta_1 inside its M0 = 4 V/t: no leakage, so frozen means constant
    th1 = tele["theta_1"][sat]
    assert np.ptp(th1) == 0.0 or abs(th1[0]) > 4.0
