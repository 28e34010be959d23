"""pavedesign.estimation: the output-feedback DMPC (issue 15)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pavedesign.analysis import loop
from pavedesign.defaults import default_controller, default_design
from pavedesign.dmpc import ConstrainedDMPC, DMPCController
from pavedesign.equations import STANDARD_GRAVITY
from pavedesign.errors import DesignError, SettingsError
from pavedesign.estimation import (
    DEFAULT_PROCESS_NOISE,
    PRESSURE_FULL_SCALE,
    SENSOR_ACCURACY,
    KalmanDesign,
    _detectable,
    default_sensor_noise,
    design_kalman,
    design_observer,
)
from pavedesign.loop import Measurement
from pavedesign.review import observer_monte_carlo
from pavedesign.scenarios import disturbance_scenario, perturbed_plants, step_scenario
from pavedesign.sim import simulate


@pytest.fixture(scope="module")
def design(plant):
    return default_design(plant)


@pytest.fixture(scope="module")
def kd(plant, design):
    return design_kalman(plant, design)


def _match(a: np.ndarray, b: np.ndarray) -> float:
    """Largest distance between the eigenvalues of two equal-sized sets, paired greedily."""
    b = list(b)
    worst = 0.0
    for ev in a:
        j = int(np.argmin([abs(ev - x) for x in b]))
        worst = max(worst, abs(ev - b.pop(j)))
    assert not b
    return worst


# --------------------------------------------------------------------------- design
def test_kalman_gain_solves_the_riccati_equation_and_matches_python_control(kd):
    control = pytest.importorskip("control")
    A, C, W, V, P = kd.A, kd.C, kd.W, kd.V, kd.P
    S = C @ P @ C.T + V
    resid = A @ P @ A.T - A @ P @ C.T @ np.linalg.solve(S, C @ P @ A.T) + W - P
    # the DARE holds to rounding relative to the size of P
    assert np.abs(resid).max() <= 1e-9 * np.abs(P).max()
    np.testing.assert_allclose(kd.L, P @ C.T @ np.linalg.inv(S), rtol=1e-12)
    # python-control's dlqe (predictor form) gives the same estimator poles
    # The noise enters through B; dlqe is given G = I and Q = q B B^T (np.outer, exactly
    # symmetric): with G = B it forms G Q G^T itself, whose rounding is not always
    # symmetric to its check's absolute 2.2e-16 (entries ~1e5 here; "QN must be a
    # symmetric matrix" in CI of 2026-12-21).
    Bo = np.asarray(kd.B).reshape(-1)
    Qn = kd.process_noise * np.outer(Bo, Bo)
    _, _, E = control.dlqe(A, np.eye(A.shape[0]), C, Qn, V)
    # eigenvalues of a 6x6 matrix with entries up to 1e7: 1e-9 absolute is rounding
    assert _match(np.asarray(E), kd.eigenvalues) < 1e-9
    assert kd.process_noise == DEFAULT_PROCESS_NOISE == 1e-4
    assert kd.measured == ("load_t",) and kd.units == ("tf",)
    assert kd.spectral_radius < 1.0


def test_load_only_observer_model_is_the_dmpc_augmented_model(kd, design):
    np.testing.assert_array_equal(kd.A, design.Ae)
    np.testing.assert_array_equal(kd.B, design.Be)
    np.testing.assert_array_equal(kd.C, design.Ce)
    np.testing.assert_allclose(kd.M, [[1.0]], rtol=1e-12)
    np.testing.assert_allclose(kd.predictor_gain, kd.A @ kd.L, rtol=0, atol=0)


@pytest.mark.parametrize("measured", [("load_t",), ("pressure",), ("load_t", "piston_stroke")])
def test_separation_principle(plant, design, measured):
    kd = design_kalman(plant, design, measured=measured)
    union = np.concatenate([design.eigenvalues, kd.eigenvalues])
    cl = np.linalg.eigvals(kd.closed_loop().A)
    assert cl.size == union.size
    # the closed loop is block triangular in (state, error) coordinates: equal to 1e-9
    assert _match(cl, union) < 1e-9
    assert _match(kd.closed_loop_eigenvalues, union) < 1e-9


def test_pole_placement_places_the_poles_and_separates(plant, design):
    poles = [0.0, 0.5, 0.6, 0.7, 0.8, 0.9]
    ob = design_observer(plant, design, poles=poles)
    # placement is ill-conditioned here (eigenvector matrix of a model whose states span
    # ten orders of magnitude): the achieved poles are within 1e-7, design_observer
    # itself rejects worse than 1e-6
    assert _match(ob.eigenvalues, np.array(poles, dtype=complex)) < 1e-7
    union = np.concatenate([design.eigenvalues, ob.eigenvalues])
    # the same ill-conditioning moves the closed loop's eigenvalues by BLAS rounding:
    # 1.5e-9 was measured in one CI run under load (below 1e-9 on an idle machine), so
    # 1e-8 is that rounding with a margin (the Kalman filter's loop holds 1e-9, above)
    assert _match(ob.closed_loop_eigenvalues, union) < 1e-8


def test_default_sensor_noise_is_the_pressure_transducer(plant):
    P = plant.params
    sigma_p = SENSOR_ACCURACY * PRESSURE_FULL_SCALE
    assert sigma_p == 40e3  # 0.1 % of 40 MPa
    expected_t = P["n_cylinders"] * P["A_2"] * sigma_p / (1000.0 * STANDARD_GRAVITY)
    s = default_sensor_noise(plant, ("load_t", "pressure"))
    np.testing.assert_allclose(s, [expected_t, sigma_p], rtol=1e-12)
    assert abs(s[0] - 0.0127) < 5e-5  # the sigma = 0.0127 t


def test_multi_output_linearize_stacks_the_rows(plant):
    names = ("load_t", "pressure", "piston_stroke", "spool_position")
    sys = plant.linearize(names)
    for i, name in enumerate(names):
        np.testing.assert_array_equal(sys.C[i], plant.linearize(name).C[0])
    assert sys.output_names == names and sys.output_units == ("tf", "Pa", "m", "m")
    np.testing.assert_array_equal(sys.C[2], np.eye(5)[0])  # piston stroke is state x
    np.testing.assert_array_equal(sys.C[3], np.eye(5)[2])  # spool position is state y


# --------------------------------------------------------------------------- errors
def test_named_errors(plant, design):
    with pytest.raises(DesignError, match="'load_cell' is not an output.*load_t"):
        design_kalman(plant, design, measured=("load_cell",))
    with pytest.raises(DesignError, match="measurement_noise is not positive definite"):
        design_kalman(plant, design, measurement_noise=0.0)
    with pytest.raises(DesignError, match="process_noise is not positive semi-definite"):
        design_kalman(plant, design, process_noise=-np.eye(6))
    with pytest.raises(DesignError, match="process_noise = -1.*positive variance"):
        design_kalman(plant, design, process_noise=-1.0)
    with pytest.raises(DesignError, match="outside the unit disc"):
        design_observer(plant, design, poles=[0.5, 0.6, 0.7, 0.8, 0.9, 1.2])
    with pytest.raises(DesignError, match="give 6 observer poles"):
        design_observer(plant, design, poles=[0.5])
    with pytest.raises(DesignError, match="does not determine the controlled output"):
        design_kalman(plant, design, measured=("piston_stroke",))
    # a mode on the unit circle that the measurement does not see
    A = np.diag([1.0, 0.5])
    with pytest.raises(DesignError, match="not detectable"):
        _detectable(A, np.array([[0.0, 1.0]]), ("s",))
    _detectable(A, np.array([[1.0, 0.0]]), ("s",))  # the unstable mode is seen


def test_controller_checks_the_observer(plant, design):
    other = design_kalman(plant, default_design(plant, dt=0.2))
    with pytest.raises(SettingsError, match="not designed for this design"):
        DMPCController(design, observer=other)
    with pytest.raises(SettingsError, match="not designed for this design"):
        ConstrainedDMPC(design, observer=other)


# --------------------------------------------------------------------------- controllers
def test_controller_protocol_nan_and_telemetry(plant, design, kd):
    c = DMPCController(design, observer=kd)
    assert c.feedback == "output" and c.measured == ("load_t",) and c.clamp
    assert DMPCController(design).feedback == "state"  # without an observer: as before
    for ctrl in (c, ConstrainedDMPC(design, observer=kd)):  # one message for both
        with pytest.raises(SettingsError, match=r"give the 1 measured signals \('load_t',\)"):
            ctrl.reset("four tonnes", u0=1.55)
    c.reset(0.5, u0=1.55)
    u1 = c.step(0.5, 4.0)
    u2 = c.step(np.array([0.6]), 4.0)
    tele = c.telemetry()
    assert tele["measurement_ok"] == 1.0 and tele["skipped_corrections"] == 0.0
    # y_hat = M z_hat with M = 1 from a least-squares fit (exact up to one rounding)
    assert tele["z_hat[load_t]"] == pytest.approx(tele["y_hat"], rel=1e-14)
    assert 0.0 <= u1 <= 24.0 and 0.0 <= u2 <= 24.0
    # NaN: the correction is skipped, the law runs on the prediction
    chi_bar = c._obs.chi_bar.copy()  # the prediction the NaN sample falls back on
    u3 = c.step(math.nan, 4.0)
    tele = c.telemetry()
    assert tele["measurement_ok"] == 0.0 and tele["skipped_corrections"] == 1.0
    np.testing.assert_array_equal(c.estimate, chi_bar)
    # the prediction-only law: u = u_prev - K_o chi_bar + K_y r (exact up to rounding)
    Ko = np.hstack([design.Kx, design.Ky @ kd.M])[0]
    expect = u2 - Ko @ chi_bar + float(design.Ky[0, 0]) * 4.0
    assert u3 == pytest.approx(float(np.clip(expect, 0, 24)), abs=1e-9)
    # garbage never raises, the voltage stays in range
    for bad in (None, "x", [1.0, 2.0], math.inf, 1e308):
        assert 0.0 <= c.step(bad, 4.0) <= 24.0  # type: ignore[arg-type]
    assert 0.0 <= c.step(4.0, math.nan) <= 24.0
    c.reset(Measurement(0.0, plant.steady_state(1.55), 0.5), 1.55)
    assert c.estimate[-1] == 0.5


def test_nominal_output_feedback_equals_full_state_without_noise(plant, design, kd):
    # consistent initial estimate + exact model: the estimation error stays zero
    sc = step_scenario()
    a = simulate(plant, DMPCController(design, observer=kd), sc)
    b = simulate(plant, DMPCController(design), sc)
    np.testing.assert_allclose(a.y, b.y, rtol=0, atol=1e-9)  # t; rounding of two paths
    np.testing.assert_allclose(a.telemetry["y_hat"], a.y, rtol=0, atol=1e-9)


def test_constrained_with_observer_equals_unconstrained_when_inactive(plant, design, kd):
    sc = step_scenario(duration_s=20.0)
    noise = dict(sensor_noise=kd.measurement_noise, seed=7)
    a = simulate(plant, DMPCController(design, observer=kd), sc, **noise)
    cd = ConstrainedDMPC(design, observer=kd, u_min=0.0, u_max=24.0)
    b = simulate(plant, cd, sc, **noise)
    assert b.controller == "dmpc_constrained_observer"
    assert np.all(b.telemetry["qp_skipped"] == 1.0)  # the QP never binds on this design
    np.testing.assert_allclose(a.u, b.u, rtol=0, atol=1e-9)  # V; the same law, two paths


def test_a_bad_reference_holds_the_input_and_still_corrects_in_both_controllers(design, kd):
    """One rule for both observer-based controllers: a NaN reference holds u(k-1) and the
    observer still corrects with the valid measurement (no skipped correction), so the
    unconstrained and the constrained controller (its QP inactive on this design) keep
    the same estimate and input; a NaN measurement instead skips the correction."""
    a = DMPCController(design, observer=kd)
    b = ConstrainedDMPC(design, observer=kd, u_min=0.0, u_max=24.0)
    runs = {}
    for ctrl in (a, b):
        ctrl.reset(0.5, u0=1.55)
        us, est = [], []
        for y, r in ((0.5, 4.0), (0.62, 4.0), (0.70, math.nan), (0.75, 4.0)):
            us.append(float(ctrl.step(y, r)))
            tele = ctrl.telemetry()
            est.append([tele[f"dx_hat[{i}]"] for i in range(5)] + [tele["z_hat[load_t]"]])
        assert tele["skipped_corrections"] == 0.0 and tele["measurement_ok"] == 1.0
        runs[ctrl.name] = (np.array(us), np.array(est))
    (ua, ea), (ub, eb) = runs["dmpc_observer"], runs["dmpc_constrained_observer"]
    assert ua[2] == ua[1] and ub[2] == ub[1]  # the bad reference holds the input
    np.testing.assert_allclose(ua, ub, rtol=0, atol=1e-9)  # V; the same law, two paths
    np.testing.assert_allclose(ea, eb, rtol=1e-9, atol=1e-12)  # the states span m to Pa
    # the estimate of the NaN-reference sample is the corrected one: it moved towards
    # the measured 0.70 t, unlike a prediction-only step on a missing measurement
    a.reset(0.5, u0=1.55)
    a.step(0.5, 4.0)
    a.step(0.62, 4.0)
    a.step(math.nan, 4.0)
    z_pred = a.telemetry()["z_hat[load_t]"]
    assert a.telemetry()["skipped_corrections"] == 1.0
    assert abs(ea[2, -1] - 0.70) < abs(z_pred - 0.70)


def test_constrained_observer_respects_the_valve_with_nan_bursts(plant):
    fast = default_design(plant, fast=True)  # asks for 52 V unconstrained
    kf = design_kalman(plant, fast)
    cd = ConstrainedDMPC(fast, observer=kf, u_min=0.0, u_max=24.0)
    cd.reset(0.5, 1.55)
    rng = np.random.default_rng(3)
    us = []
    for k in range(3000):
        y = math.nan if 200 <= k < 260 else 0.5 + 3.5 * (k > 10) + rng.normal(0, 0.0127)
        us.append(cd.step(y, 4.0))
    assert min(us) >= 0.0 and max(us) <= 24.0
    assert cd.telemetry()["skipped_corrections"] == 60.0


# --------------------------------------------------------------------------- simulation
def test_sensor_noise_is_seeded_and_stays_in_range(plant):
    c = default_controller("dmpc_observer", plant)
    kd = c.observer
    sc = step_scenario()
    a = simulate(plant, c, sc, sensor_noise=kd.measurement_noise, seed=11)
    b = simulate(plant, c, sc, sensor_noise={"load_t": kd.measurement_noise[0]}, seed=11)
    np.testing.assert_array_equal(a.u, b.u)  # same seed, same draws
    assert 0.0 <= a.u.min() and a.u.max() <= 24.0
    # the measured load carries the 0.0127 t noise: its sample std over the last 30 s
    e = a.y_measured[-300:] - a.y[-300:]
    assert 0.8 * kd.measurement_noise[0] < e.std() < 1.2 * kd.measurement_noise[0]
    # offset-free on average: white noise of 0.0127 t averaged over 50 samples
    assert abs(a.y[-50:].mean() - 4.0) < 4 * 0.0127 / math.sqrt(50) + 4e-3
    with pytest.raises(SettingsError, match="does not measure"):
        simulate(plant, c, sc, sensor_noise={"pressure": 1.0})


def test_pump_flow_drop_is_rejected_offset_free(plant, design, kd):
    sc = disturbance_scenario()
    res = simulate(plant, DMPCController(design, observer=kd), sc)
    assert abs(res.y[-50:].mean() - 4.0) <= 1e-3 * 4.0  # 0.1 % of the set-point
    assert 0.0 <= res.u.min() and res.u.max() <= 24.0


def test_monte_carlo_robust_offset_free_and_in_range(plant, kd):
    """20 of the 100 seeded +-10 % plants (the 100-plant figures:
    benchmarks/observer_monte_carlo.py)."""
    plants = perturbed_plants(plant, 20, seed=0)
    mc = observer_monte_carlo(plants, kd)
    assert mc.worst_spectral_radius < 1.0  # robustly stable on every plant
    assert np.all(np.abs(mc.steady_state_error) <= 1e-3 * 4.0)  # within 0.1 %
    assert 0.0 <= mc.u_min and mc.u_max <= 24.0
    # the price of measuring the load only: never better than the full state by more
    # than rounding on these plants, and finite
    assert np.all(np.isfinite(mc.iae_ratio)) and mc.iae_ratio.mean() > 1.0
    # the batch run is the controller: the per-sample simulation of the worst plant
    i = int(np.argmax(mc.spectral_radius))
    res = simulate(plants[i], DMPCController(kd.design, observer=kd), step_scenario())
    from pavedesign.metrics import iae

    assert iae(res.t, res.error) == pytest.approx(mc.iae[i], rel=1e-9)
    # review() reports the same margin
    rev = kd.review(plants)
    assert rev["worst_spectral_radius"] == pytest.approx(mc.worst_spectral_radius, rel=1e-12)
    assert rev["margin"] > 0 and rev["n_unstable"] == 0.0


def test_analysis_loop_takes_the_observer_dmpc(plant, design, kd):
    la = loop(plant, DMPCController(design, observer=kd))
    assert la.controller == "dmpc_observer"
    assert _match(np.linalg.eigvals(la.closed_loop.A), kd.closed_loop_eigenvalues) < 1e-9
    assert la.margins.gain_margin_db > 6.0  # a usable loop (the full state has 11 dB)
    assert isinstance(kd, KalmanDesign)


def test_two_measured_signals_in_the_loop(plant, design):
    names = ("load_t", "piston_stroke")
    kd = design_kalman(plant, design, measured=names)
    sigma = default_sensor_noise(plant, names)
    np.testing.assert_allclose(kd.measurement_noise, sigma, rtol=0)
    c = DMPCController(design, observer=kd)
    res = simulate(plant, c, step_scenario(), sensor_noise=list(sigma), seed=5)
    assert 0.0 <= res.u.min() and res.u.max() <= 24.0
    assert "z_hat[piston_stroke]" in res.telemetry
    # the averaged load over the last 5 s: offset-free within the noise of the mean
    assert abs(res.y[-50:].mean() - 4.0) < 4 * sigma[0] / math.sqrt(50) + 4e-3
    with pytest.raises(SettingsError, match="one standard deviation per measured signal"):
        simulate(plant, c, step_scenario(), sensor_noise=[0.01])
    # the law reads both signals: [z (2); r; u_applied]
    assert kd.law().input_names[:2] == names and kd.law().n_inputs == 4
