"""The physical nonlinear plant (models/apt_physical.toml): its equations, steady states,
linearisation and integrator against independent references."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
import scipy.integrate

import pavedesign
from pavedesign.audit import _with_params
from pavedesign.dmpc import design_for_plant
from pavedesign.estimation import design_kalman

G = 9.80665


@pytest.fixture(scope="module")
def phys() -> pavedesign.Plant:
    return pavedesign.load_model("apt_physical")


def _fd_jacobian(plant, x, u, d, rel=1e-4):
    """Central finite differences of the right-hand side in each state (step rel x scale:
    1e-4 of the state's range; below 1e-5 the rounding of the spool's 1e3 m/s^2 terms
    dominates, above 1e-3 the curvature of the orifice law)."""
    scale = plant._range_scale()
    cols = []
    for i in range(x.size):
        h = rel * scale[i]
        xp, xm = x.copy(), x.copy()
        xp[i] += h
        xm[i] -= h
        cols.append((np.array(plant.f(xp, u, d)) - np.array(plant.f(xm, u, d))).ravel() / (2 * h))
    return np.column_stack(cols)


def test_jacobian_equals_finite_differences_and_linearize_returns_it(phys):
    v = phys.voltage_for_load(4.0)
    x = phys.steady_state(v)
    d = phys.nominal_disturbance
    A = phys.linearize(at_load_t=4.0).A
    np.testing.assert_array_equal(A, phys.linearize(x0=x, u0=[v]).A)
    fd = _fd_jacobian(phys, x, v, d)
    # central differences are exact to O(h^2) and rounding (measured: 8.7e-10); 1e-6
    # relative to the largest entry of each row (the rows span 1 .. 1e12 1/s)
    err = np.abs(A - fd).max(axis=1) / np.abs(A).max(axis=1)
    assert err.max() < 1e-6, err
    # the pump flow enters the chamber: more pump flow raises the pressure (+beta_e/V_b)
    P = phys.params
    E = phys.linearize(at_load_t=4.0).E
    assert E[4, 0] == pytest.approx(P["beta_e"] / P["V_b"], rel=1e-12)


def test_steady_states_balance_the_flows_and_hold_the_set_pressure(phys):
    P = phys.params
    for v in (0.0, 1.0, 9.0, 24.0):
        x = phys.steady_state(v)
        f = np.array(phys.f(x, v, phys.nominal_disturbance)).ravel()
        # Newton's residual: 1e-9 of each equation's largest term (the pump's 2e8 Pa/s in
        # dp/dt, the pressure force's 1e3 m/s^2 in the accelerations)
        assert abs(f[4]) < 1e-9 * P["beta_e"] * P["Q_B"] / P["V_b"]
        np.testing.assert_allclose(f[:4], 0.0, atol=1e-6)
        q = phys.flow_terms(x, v)
        # pump = relief + leakage: the Newton residual is 1e-12 of the state scales
        assert q["pump_flow"] == pytest.approx(q["relief_flow"] + q["leakage_flow"], rel=1e-9)
        assert abs(q["piston_flow"]) < 1e-12
        if v > 0:  # the spool regulates: p = k_v v + k_s y / A (Eq. 2-3 at rest), to the
            # seat's regularised force: about k_stop_y eps_y^2 / (8 y) (6 Pa at 1 V)
            p_set = P["k_v"] * v + P["k_s"] * x[2] / P["A"]
            bound = P["k_stop_y"] * P["eps_y"] ** 2 / (4 * x[2] * P["A"])
            assert abs(x[4] - p_set) < bound
            assert 0 < x[2] < P["y_max"]
    # the wheel carries the load: n A_2 p = k_c (x - x_c), to the smooth max's 0.5 um
    x = phys.steady_state(9.0)
    force = P["n_cylinders"] * P["A_2"] * x[4]
    assert x[0] - P["x_c"] == pytest.approx(force / P["k_c"], abs=1e-6)


def test_voltage_for_load_inverts_the_nonlinear_static_map(phys):
    for load in (0.5, 4.0, 7.0):
        v = phys.voltage_for_load(load)
        assert phys.static_load(v) == pytest.approx(load, rel=1e-9)
    lo, hi = phys.reachable_range()
    assert lo == pytest.approx(phys.static_load(0.0)) and hi == pytest.approx(10.69, abs=0.01)


def test_every_steady_state_is_stable_and_tables_spool_damping_is_not(phys):
    """The model file's reason for B_s = 350 N s/m: with Table I's 0.38 the regulating
    valve's linearisation is unstable (+70 to +103 1/s), with 350 every steady state from
    0 to 24 V is stable (its slowest mode decays at 6 1/s or faster), with 150 not."""
    volts = (0.0, 0.5, 1.0, 2.0, 5.0, 12.0, 24.0)
    worst = [np.linalg.eigvals(phys.linearize(u0=[v]).A).real.max() for v in volts]
    assert max(worst) < -5.5
    soft = _with_params(phys, B_s=150.0)
    assert max(np.linalg.eigvals(soft.linearize(x0=phys.steady_state(v), u0=[v]).A).real.max()
               for v in volts) > 0  # fmt: skip
    chatter = _with_params(phys, B_s=0.38)  # B_s does not move a steady state (v_y = 0)
    lam = [np.linalg.eigvals(chatter.linearize(x0=phys.steady_state(v), u0=[v]).A).real.max()
           for v in (1.0, 24.0)]  # fmt: skip
    assert min(lam) > 50


def _profile():
    """Open-loop voltage profile: 0 V (spool on its end stop), a step to 12 V (the spool
    slams onto its seat), 24 V, back to 0 V; held over samples of 10 ms."""
    v = np.concatenate([np.zeros(3), np.full(12, 12.0), np.full(10, 24.0), np.zeros(15)])
    return 0.01, v


def _casadi_run(plant, dt, volts):
    F = plant.integrator(dt)
    d = plant.nominal_disturbance
    x = plant.steady_state(0.0)
    out = [x]
    for v in volts:
        x = np.array(F(x, v, d)).ravel()
        out.append(x)
    return np.array(out)


def test_integrator_agrees_with_scipy_radau_through_the_stops(phys):
    dt, volts = _profile()
    X = _casadi_run(phys, dt, volts)
    d = phys.nominal_disturbance
    jac = ca.Function("J", [phys.x, phys.u], [ca.jacobian(phys.f(phys.x, phys.u, d), phys.x)])
    scale = phys._range_scale()
    x = phys.steady_state(0.0)
    ref = [x]
    for v in volts:
        sol = scipy.integrate.solve_ivp(
            lambda t, z, v=v: np.array(phys.f(z, v, d)).ravel(), (0.0, dt), x,
            method="Radau", rtol=1e-10, atol=1e-12 * scale,
            jac=lambda t, z, v=v: np.array(jac(z, v)),
        )  # fmt: skip
        x = sol.y[:, -1]
        ref.append(x)
    ref = np.array(ref)
    peak = np.abs(ref).max(axis=0)
    err = (np.abs(X - ref) / peak).max(axis=0)
    # each state relative to its peak over the run (measured: 2e-9, the spool's velocity)
    assert err.max() < 1e-6, err
    # the run went through both stops of the spool: onto its seat after the step to 12 V
    # (it crosses it by its static penetration, < 10.5 um), back to its end stop at 0 V
    P = phys.params
    assert ref[3:15, 2].min() < 0 and ref[-5:, 2].min() > 0.99 * P["y_max"]


@pytest.mark.parametrize("volts", [np.zeros(100), np.full(100, 24.0), _profile()[1]])
def test_open_loop_runs_stay_inside_the_stops_with_a_nonnegative_pressure(phys, volts):
    X = _casadi_run(phys, 0.01, volts)
    P = phys.params
    pen_y = 1.05 * P["k_v"] * 24.0 * P["A"] / P["k_stop_y"]  # largest seat force / stiffness
    assert X[:, 2].min() > -pen_y and X[:, 2].max() < P["y_max"] + pen_y
    assert X[:, 0].min() >= 0.0 and X[:, 0].max() <= P["x_max"]
    assert X[:, 4].min() >= 0.0


def test_dmpc_and_observer_designed_on_the_linearisation_at_4t_are_stable(phys):
    at4 = phys.at_load(4.0)
    lin = at4.linearize()
    np.testing.assert_array_equal(lin.A, phys.linearize(at_load_t=4.0).A)
    design = design_for_plant(at4)
    assert np.abs(design.closed_loop().poles).max() < 1.0
    obs = design_kalman(at4, design)
    assert np.abs(obs.closed_loop_eigenvalues).max() < 1.0


def test_table_i_linearisation_is_the_same_at_every_load(plant):
    """Eq. 6 is affine: linearize(at_load_t=...) returns the matrices of linearize()."""
    a, b = plant.linearize(), plant.linearize(at_load_t=4.0)
    np.testing.assert_array_equal(a.A, b.A)
    np.testing.assert_array_equal(a.B, b.B)
    assert plant.affine and not pavedesign.load_model("apt_physical").affine
