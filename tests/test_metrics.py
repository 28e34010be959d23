import math
from types import SimpleNamespace

import numpy as np
import pytest

from pavedesign.errors import SettingsError
from pavedesign.metrics import (
    detect_events,
    iae,
    iae_batch,
    ise,
    ise_batch,
    overshoot_pct,
    overshoot_pct_batch,
    qp_failures,
    reference_period,
    relief_valve_energy,
    relief_valve_energy_batch,
    relief_valve_flow,
    rise_time,
    saturated_share,
    settling_time,
    settling_time_batch,
    steady_state_error,
    steady_state_error_batch,
    summarize,
    total_variation,
    total_variation_batch,
    tracking_lag,
)

TAU = 2.0


def first_order_run(T=40.0, dt=1e-3, r0=0.5, r1=4.0, t_step=1.0):
    t = np.arange(0, T + dt / 2, dt)
    r = np.where(t >= t_step, r1, r0)
    y = r0 + (r1 - r0) * np.where(t >= t_step, 1 - np.exp(-(t - t_step) / TAU), 0.0)
    x = np.zeros((t.size, 5))
    x[:, 2] = 1e-3
    x[:, 4] = 1e7
    return SimpleNamespace(
        t=t,
        r=r,
        y=y,
        u=np.full_like(t, 12.0),
        u_applied=None,
        x=x,
        d=np.zeros((t.size, 2)),
        telemetry={},
        y_model=None,
        valve_range=(0.0, 24.0),
    )


def test_first_order_rise_settling_iae_ise_known_answers():
    res = first_order_run()
    row = summarize(res, k_q=0.07, k_c1=8e-9)
    assert row["rise_time_s"] == pytest.approx(TAU * math.log(9), abs=1e-3)
    assert row["settling_time_s"] == pytest.approx(TAU * math.log(50), abs=1e-3)
    assert row["overshoot_pct"] == 0.0
    step = 3.5
    decay = 1 - math.exp(-39.0 / TAU)
    # the trapezoid sees the set-point jump over the half sample before it: + dt/2 * e
    dt = 1e-3
    assert row["iae"] == pytest.approx(step * TAU * decay + dt / 2 * step, rel=1e-6)
    assert row["ise"] == pytest.approx(step**2 * TAU / 2 + dt / 2 * step**2, rel=1e-6)
    assert row["steady_state_error"] == pytest.approx(0.0, abs=1e-6)
    assert row["settled"] == 1.0 and row["qp_failures"] == 0
    # constant p and spool position: E = p (k_q y + k_c1 p) T
    assert row["energy_kJ"] == pytest.approx(1e7 * (0.07e-3 + 0.08) * 40.0 / 1e3, rel=1e-9)
    assert math.isnan(row["iae_model"])
    # against a reference model equal to the response the model error vanishes
    row2 = summarize(res, k_q=0.07, k_c1=8e-9, y_model=res.y)
    assert row2["iae_model"] == 0.0 and row2["ise_model"] == 0.0
    # energy above the ideal: static power equal to the actual one gives zero
    row3 = summarize(res, k_q=0.07, k_c1=8e-9, static_power=lambda r: np.full_like(r, 0.8007e6))
    assert row3["energy_excess_kJ"] == pytest.approx(0.0, abs=1e-6)


def test_second_order_overshoot_known_answer():
    zeta, wn = 0.3, 2.0
    t = np.linspace(0, 20, 200001)
    wd = wn * math.sqrt(1 - zeta**2)
    y = 1 - np.exp(-zeta * wn * t) * (
        np.cos(wd * t) + zeta / math.sqrt(1 - zeta**2) * np.sin(wd * t)
    )
    expected = 100 * math.exp(-zeta * math.pi / math.sqrt(1 - zeta**2))
    assert overshoot_pct(y, y_final=1.0, y_initial=0.0) == pytest.approx(expected, rel=1e-6)
    # falling step: the same overshoot below the final value
    assert overshoot_pct(1 - y, y_final=0.0, y_initial=1.0) == pytest.approx(expected, rel=1e-6)
    assert rise_time(t, 1 - y, y_final=0.0, y_initial=1.0) == pytest.approx(
        rise_time(t, y, y_final=1.0, y_initial=0.0), rel=1e-9
    )


def test_settling_time_of_a_first_order_step_in_the_old_api():
    t = np.linspace(0, 30, 30001)
    assert settling_time(t, 1 - np.exp(-t / TAU), y_final=1.0, y_initial=0.0) == pytest.approx(
        TAU * math.log(50), abs=1e-5
    )


def test_settling_time_counts_from_the_step():
    """A step at 1 s: t_step measures from it (the report's metrics), t[0] from 0 s."""
    t = np.linspace(0, 40, 40001)
    y = np.where(t < 1.0, 0.0, 1 - np.exp(-(t - 1.0) / TAU))
    from_step = settling_time(t, y, y_final=1.0, y_initial=0.0, t_step=1.0)
    # 1e-5 s: the last exit from the band is interpolated linearly on a 1 ms grid
    assert from_step == pytest.approx(TAU * math.log(50), abs=1e-5)
    assert settling_time(t, y, y_final=1.0, y_initial=0.0) == pytest.approx(from_step + 1.0)
    # a step between two samples: measured from the step, not from the next sample
    off = settling_time(t, y, y_final=1.0, y_initial=0.0, t_step=0.9995)
    assert off == pytest.approx(from_step + 0.0005, abs=1e-9)
    with pytest.raises(SettingsError, match="t_step"):
        settling_time(t, y, t_step=41.0)


def test_rise_time_never_reached_is_inf():
    t = np.linspace(0, 1, 11)
    assert rise_time(t, 0.5 * t, y_final=1.0, y_initial=0.0) == math.inf


def test_steady_state_error_and_ise():
    t = np.linspace(0, 10, 1001)
    assert steady_state_error(t, np.where(t > 8, 0.3, 1.0), window_s=1.0) == pytest.approx(0.3)
    assert ise(t, np.full_like(t, 2.0)) == pytest.approx(40.0)


def test_saturation_share_and_total_variation():
    u = np.array([0.0, 5.0, 24.0, 24.0, 12.0, 30.0, -1.0, 6.0])
    assert saturated_share(u, 0.0, 24.0) == pytest.approx(5 / 8)
    t = np.linspace(0, 2 * np.pi, 100001)
    assert total_variation(3.0 * np.sin(t)) == pytest.approx(12.0, rel=1e-6)
    with pytest.raises(SettingsError, match="finite"):
        total_variation(np.array([1.0, np.nan]))


def test_relief_flow_and_energy():
    x = np.zeros((3, 5))
    x[:, 2] = [0.0, 0.1, 0.2]
    x[:, 4] = 2.0
    np.testing.assert_allclose(relief_valve_flow(x, 3.0, 0.5), [1.0, 1.3, 1.6])
    # trapezoid of p Q_S = [2, 2.6, 3.2] over t = 0, 1, 2: 2.3 + 2.9
    assert relief_valve_energy(np.array([0.0, 1.0, 2.0]), x, 3.0, 0.5) == pytest.approx(5.2)
    with pytest.raises(SettingsError, match="shape"):
        relief_valve_flow(np.zeros((3, 4)), 1.0, 1.0)


def test_events_of_block_disturbance_and_wheel_pass():
    t = np.arange(0, 80.01, 0.1)
    r = np.where((t >= 1) & (t < 41), 4.0, 0.5)
    ev = detect_events(t, r)
    assert [(e.t0, e.r_before, e.r_after, e.kind) for e in ev] == [
        (pytest.approx(1.0), 0.5, 4.0, "reference"),
        (pytest.approx(41.0), 4.0, 0.5, "reference"),
    ]
    assert ev[0].t1 == pytest.approx(41.0) and ev[1].t1 == pytest.approx(80.0)
    d = np.zeros((t.size, 2))
    d[t >= 30, 1] = 2500.0
    ev = detect_events(t, np.full_like(t, 4.0), d)
    assert len(ev) == 1 and ev[0].kind == "disturbance" and ev[0].t0 == pytest.approx(30.0)
    assert detect_events(t, np.sin(t)) == []


def test_disturbance_settling_uses_a_band_around_the_set_point():
    t = np.arange(0, 60.0001, 1e-3)
    d = np.zeros((t.size, 2))
    d[t >= 30, 1] = 1.0
    dev = np.where(t >= 30, 0.4 * np.exp(-(t - 30) / TAU), 0.0)
    res = first_order_run(T=60.0)
    res.t, res.r, res.y, res.d = t, np.full_like(t, 4.0), 4.0 - dev, d
    res.u = np.full_like(t, 12.0)
    res.x = np.zeros((t.size, 5))
    row = summarize(res, k_q=0.07, k_c1=8e-9)
    # |y - r| = 0.4 e^{-t/tau} <= 0.02 * 4  ->  t = tau ln 5
    assert row["settling_time_s"] == pytest.approx(TAU * math.log(5), abs=1e-3)
    assert row["max_deviation"] == pytest.approx(0.4, abs=1e-6)
    assert math.isnan(row["rise_time_s"])


def test_qp_failures_from_telemetry():
    # QPStatus codes: 0 not run, 1 solved, 2 inaccurate (usable); 3.. failures
    assert qp_failures({"qp_status": np.array([0, 1, 2, 3, np.nan, 4, 8, 1])}) == 3
    assert qp_failures({"qp_ok": np.array([1, 0, 1, 0])}) == 2
    assert qp_failures({"y_m": np.zeros(3)}) == 0


def test_unsettled_run_is_flagged():
    res = first_order_run(T=5.0)
    row = summarize(res, k_q=0.07, k_c1=8e-9)
    assert row["settling_time_s"] == math.inf and row["settled"] == 0.0


def test_unsettled_run_has_no_lower_bound():
    row = summarize(first_order_run(T=5.0), k_q=0.07, k_c1=8e-9)
    assert "settling_lower_bound_s" not in row and row["settling_time_s"] == math.inf


def test_settling_needs_the_record_to_go_on_inside_the_band():
    """t_s = tau ln 50 = 7.82 s; it counts only with max(2 s, 10 % of the window) after it."""
    t_s = TAU * math.log(50)
    dt = 1e-3
    for length, settled in ((t_s + 1.0, False), (t_s + 2.5, True), (30.0, True), (79.0, False)):
        t = np.arange(0.0, length + dt / 2, dt)
        y = 1 - np.exp(-t / TAU)
        if length == 79.0:  # tail 71 s is enough, but a late excursion leaves the band
            y[t > 78.0] = 0.9
        got = settling_time(t, y, y_final=1.0, y_initial=0.0)
        # the band entry is interpolated between 1 ms samples: 1e-5 s covers it
        assert got == (pytest.approx(t_s, abs=1e-5) if settled else math.inf), length
    # 10 % of a long window: settling at 7.82 s of a 80 s record needs 8 s after it
    t = np.arange(0.0, 80.0 + dt / 2, dt)
    late = np.where(t < 73.0, 0.5, 1.0)  # enters the band at 73 s, 7 s before the end
    assert settling_time(t, late, y_final=1.0, y_initial=0.0) == math.inf
    late = np.where(t < 71.0, 0.5, 1.0)  # 9 s before the end: settled
    assert settling_time(t, late, y_final=1.0, y_initial=0.0) == pytest.approx(71.0, abs=dt)


def test_batch_metrics_equal_the_single_run_ones():
    t = np.linspace(0.0, 30.0, 3001)
    taus = np.array([0.5, 2.0, 9.0])  # the last does not settle within the record
    Y = 1 - np.exp(-t[None, :] / taus[:, None])
    Y[1] += 0.1 * np.exp(-t / 3.0) * np.sin(2 * t)  # an overshooting run
    ts = settling_time_batch(t, Y, y_final=1.0, y_initial=0.0)
    os_ = overshoot_pct_batch(Y, y_final=1.0, y_initial=0.0)
    E = 1.0 - Y
    for i, y in enumerate(Y):
        assert ts[i] == settling_time(t, y, y_final=1.0, y_initial=0.0)
        assert os_[i] == overshoot_pct(y, y_final=1.0, y_initial=0.0)
        # same sums in another order: equal to rounding
        assert iae_batch(t, E)[i] == pytest.approx(iae(t, E[i]), rel=1e-14)
        assert ise_batch(t, E)[i] == pytest.approx(ise(t, E[i]), rel=1e-14)
        assert steady_state_error_batch(t, E)[i] == pytest.approx(
            steady_state_error(t, E[i]), rel=1e-12
        )
        assert total_variation_batch(Y)[i] == pytest.approx(total_variation(y), rel=1e-14)
    assert ts[2] == math.inf and np.all(np.isfinite(ts[:2]))
    # a diverged run is unsettled (the single-run form raises on it instead)
    bad = Y.copy()
    bad[0, -1] = np.nan  # its last sample: outside the band
    assert settling_time_batch(t, bad, y_final=1.0, y_initial=0.0)[0] == math.inf
    with pytest.raises(SettingsError, match="finite"):
        settling_time(t, bad[0], y_final=1.0, y_initial=0.0)
    x = np.zeros((2, t.size, 5))
    x[:, :, 2], x[:, :, 4] = 1e-3, 1e7
    e_b = relief_valve_energy_batch(t, x, 0.07, 8e-9)
    # the single form multiplies p by Q_S first: rounding of ~3000 terms, 1e-12
    assert e_b[1] == pytest.approx(relief_valve_energy(t, x[1], 0.07, 8e-9), rel=1e-12)


def test_periodic_reference_gets_tracking_metrics_and_no_step_metrics():
    """A sine reference followed with a 0.3 s delay: lag 0.3 s, RMS and peak known."""
    dt, delay, amp = 0.01, 0.3, 1.5
    t = np.arange(0.0, 60.0 + dt / 2, dt)
    w = 2 * math.pi / 10.0
    res = first_order_run(T=60.0, dt=dt)
    res.t, res.d = t, np.zeros((t.size, 2))
    res.r = 2.0 + amp * np.sin(w * t)
    res.y = 2.0 + amp * np.sin(w * (t - delay))
    res.u, res.x = np.full_like(t, 12.0), np.zeros((t.size, 5))
    row = summarize(res, k_q=0.07, k_c1=8e-9)
    assert detect_events(t, res.r) == []
    assert row["lag_s"] == pytest.approx(delay, abs=dt / 2)  # resolved to the record step
    # y - r = -2 A sin(w d / 2) cos(w (t - d/2)): peak 2 A sin(w d/2), RMS peak / sqrt(2)
    peak = 2 * amp * math.sin(w * delay / 2)
    assert row["peak_error"] == pytest.approx(peak, rel=1e-4)  # sampled every 0.01 s
    assert row["rms_error"] == pytest.approx(peak / math.sqrt(2), rel=1e-3)  # 6 periods
    for key in ("settling_time_s", "overshoot_pct", "rise_time_s", "steady_state_error",
                "max_deviation", "settled"):  # fmt: skip
        assert math.isnan(row[key]), key
    # the period only bounds the lag search (P/2): the flat top of the autocorrelation
    # of six periods places it within 1 %
    assert reference_period(t, res.r) == pytest.approx(10.0, rel=0.01)
    # a lead is a negative lag; a delay of one period more reads the same (modulo P)
    lead = 2.0 + amp * np.sin(w * (t + 0.2))
    assert tracking_lag(t, res.r, lead) == pytest.approx(-0.2, abs=dt / 2)
    assert tracking_lag(t, res.r, 2.0 + amp * np.sin(w * (t - 10.3))) == pytest.approx(
        delay, abs=dt / 2
    )
    # a step run: no lag, the step metrics apply
    step_row = summarize(first_order_run(), k_q=0.07, k_c1=8e-9)
    assert math.isnan(step_row["lag_s"]) and step_row["settled"] == 1.0
