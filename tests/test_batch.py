import warnings

import numpy as np
import pytest

from pavedesign.errors import SettingsError
from pavedesign.review import step_response
from pavedesign.scenarios import disturbance_scenario, perturbed_plants, step_scenario
from pavedesign.sim import simulate
from pavedesign.sim.batch import (
    discrete_models,
    simulate_batch,
    simulate_batch_scenario,
    simulate_pid_batch,
)


def test_one_run_equals_the_simulator(plant, incremental_controller):
    for sc in (step_scenario(duration_s=20.0), disturbance_scenario(duration_s=40.0)):
        ref = simulate(plant, incremental_controller(), sc)
        b = simulate_batch_scenario(plant, incremental_controller().K, sc, 0.1)
        np.testing.assert_allclose(b.y[0], ref.y, rtol=1e-11, atol=1e-12)
        np.testing.assert_allclose(b.u[0], ref.u, rtol=1e-11, atol=1e-12)
        np.testing.assert_allclose(b.t, ref.t)


def test_many_gains_and_many_plants_equal_separate_runs(plant, incremental_controller):
    sc = step_scenario(duration_s=15.0)
    K0 = incremental_controller().K
    Ks = np.stack([K0 * s for s in (0.5, 1.0, 3.0)])
    b = simulate_batch_scenario(plant, Ks, sc, 0.1)
    for i in range(3):
        ref = simulate(plant, incremental_controller(K=Ks[i]), sc)
        np.testing.assert_allclose(b.y[i], ref.y, rtol=1e-10, atol=1e-12)
    plants = perturbed_plants(plant, 3, rel_spread=0.2, seed=1)
    b = simulate_batch_scenario(plants, K0, disturbance_scenario(duration_s=40.0), 0.1)
    for i, p in enumerate(plants):
        ref = simulate(p, incremental_controller(), disturbance_scenario(duration_s=40.0))
        np.testing.assert_allclose(b.y[i], ref.y, rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(b.u[i], ref.u, rtol=1e-10, atol=1e-12)


def test_unclamped_law_equals_the_augmented_closed_loop(plant_d01, incremental_lqr_gain):
    """Without clamp the loop is z(k+1) = (A_e - B_e K) z(k) + B_e K [0; r] (Wang, Eq. 40)."""
    A, B, C = plant_d01.A, plant_d01.B, plant_d01.C
    K = incremental_lqr_gain
    n = 5
    Ae = np.block([[A, np.zeros((n, 1))], [C @ A, np.eye(1)]])
    Be = np.vstack([B, C @ B])
    T = 200
    r = np.full(T, 2.0)
    x0 = np.zeros(n)  # start at rest with y = 0, u = 0 (no disturbance)
    b = simulate_batch(A, B, C, K, r, x0=x0, u0=0.0)
    z = np.zeros(n + 1)
    u = 0.0
    ys = []
    for k in range(T):
        ys.append(z[n])
        du = -(K @ (z - np.r_[np.zeros(n), r[k]]))[0]
        u += du
        z = Ae @ z + Be[:, 0] * du
    np.testing.assert_allclose(b.y[0], ys, rtol=1e-9, atol=1e-12)
    assert b.y[0, -1] == pytest.approx(2.0, abs=1e-3)  # offset free
    assert b.n_clamped[0] == 0


def test_clamp_keeps_u_in_the_valve_range(plant, incremental_lqr_gain):
    sc = step_scenario(0.5, 7.5, duration_s=20.0)
    K = incremental_lqr_gain * np.array([[1.0], [20.0], [100.0]])
    b = simulate_batch_scenario(plant, K, sc, 0.1)
    assert b.u.min() >= 0.0 and b.u.max() <= 24.0
    assert b.n_clamped[0] == 0 and b.n_clamped[2] > 0
    free = simulate_batch_scenario(plant, K, sc, 0.1, clamp=False)
    assert free.u.max() > 24.0 or free.u.min() < 0.0
    assert free.n_clamped.sum() == 0


def test_diverging_runs_are_flagged_without_warnings(plant, incremental_lqr_gain):
    K = np.stack([incremental_lqr_gain[0], -50 * incremental_lqr_gain[0]])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        b = simulate_batch_scenario(plant, K, step_scenario(duration_s=60.0), 0.1, clamp=False)
    np.testing.assert_array_equal(b.diverged, [False, True])


def test_record_states(plant, incremental_lqr_gain):
    b = simulate_batch_scenario(
        plant, incremental_lqr_gain, step_scenario(duration_s=5.0), 0.1, record_states=True
    )
    assert b.x.shape == (1, 51, 5)
    c = plant.linearize("load_t").C[0]
    np.testing.assert_allclose(b.x[0] @ c, b.y[0], rtol=1e-12)


def test_shape_errors(plant, incremental_lqr_gain):
    Ad, Bd, Cd, Ed = discrete_models(plant, 0.1)
    r = np.ones(10)
    K = incremental_lqr_gain
    with pytest.raises(SettingsError, match="K has shape"):
        simulate_batch(Ad[0], Bd[0], Cd[0], np.ones(4), r, x0=np.zeros(5), u0=0.0)
    with pytest.raises(SettingsError, match="disagree on the number of runs"):
        simulate_batch(Ad[0], Bd[0], Cd[0], np.ones((3, 6)), np.ones((2, 10)), x0=np.zeros(5), u0=0)
    with pytest.raises(SettingsError, match="both Ed and d"):
        simulate_batch(Ad[0], Bd[0], Cd[0], K, r, x0=np.zeros(5), u0=0.0, Ed=Ed[0])
    with pytest.raises(SettingsError, match="u_min"):
        simulate_batch(Ad[0], Bd[0], Cd[0], K, r, x0=np.zeros(5), u0=0.0, u_min=5, u_max=1)
    with pytest.raises(SettingsError, match="NaN"):
        simulate_batch(Ad[0], Bd[0], Cd[0], K, r * np.nan, x0=np.zeros(5), u0=0.0)


def test_pid_batch_equals_the_pid_on_perturbed_plants(plant):
    from pavedesign.pid import DEFAULT_GAINS, PID, PIDGains
    from pavedesign.sim.batch import simulate_pid_batch

    plants = perturbed_plants(plant, 3, rel_spread=0.1, seed=2)
    sc = step_scenario(duration_s=8.0)
    Ad, Bd, Cd, _ = discrete_models(plants, 0.01)
    t = np.arange(801) * 0.01
    r = sc.signals(t)[0]
    u0 = np.array([p.voltage_for_load(0.5) for p in plants])
    for gains in (DEFAULT_GAINS, PIDGains(0.05, 0.5, 0.004)):
        b = simulate_pid_batch(Ad, Bd, Cd, gains, r, dt=0.01, u0=u0, y0=0.5)
        assert b.n_clamped.sum() == 0
        for i, p in enumerate(plants):
            ref = simulate(p, PID(gains), sc)
            np.testing.assert_allclose(b.y[i], ref.y, rtol=1e-9, atol=1e-10)
            np.testing.assert_allclose(b.u[i], ref.u, rtol=1e-9, atol=1e-10)


def test_linear_simulator_equals_simulate_where_both_apply(plant):
    """Unsaturated DMPC and PID runs: the vectorised linear simulator (batch.simulate_loops,
    behind simulate_batch_scenario and simulate_pid_batch) against simulate()'s per-sample
    loop with the controller objects, on the same exact ZOH model.  Tolerance 1e-12 (t and
    V): both evaluate the same law on the same matrices, only in another order (the law's
    C z + D w against the controller's increments, deviation variables for the PID), so the
    difference is rounding, about 1e-14 here."""
    from pavedesign.dmpc import DMPCController, design_for_plant
    from pavedesign.pid import PID
    from pavedesign.sim.batch import simulate_pid_batch

    design = design_for_plant(plant)
    for sc in (step_scenario(), disturbance_scenario()):
        ref = simulate(plant, DMPCController(design), sc)
        assert 0.0 < ref.u.min() and ref.u.max() < 24.0  # the valve never clips: linear
        b = simulate_batch_scenario(plant, design.K[0], sc, 0.1, clamp=False)
        assert b.n_clamped[0] == 0
        np.testing.assert_allclose(b.y[0], ref.y, rtol=0, atol=1e-12)
        np.testing.assert_allclose(b.u[0], ref.u, rtol=0, atol=1e-12)
    pid = PID()
    ref = simulate(plant, pid, step_scenario(duration_s=20.0))
    assert not np.any(ref.telemetry["saturated"])
    Ad, Bd, Cd, _ = discrete_models(plant, pid.dt)
    b = simulate_pid_batch(Ad, Bd, Cd, pid.gains, ref.r, dt=pid.dt, u0=ref.u[0], y0=float(ref.y[0]))
    assert b.n_clamped[0] == 0
    np.testing.assert_allclose(b.y[0], ref.y, rtol=0, atol=1e-12)
    np.testing.assert_allclose(b.u[0], ref.u, rtol=0, atol=1e-12)


def test_closed_loop_state_space_runs_like_the_simulator(plant):
    """DMPCDesign.closed_loop() iterated by hand equals step_response (the simulator):
    xi(k+1) = A xi + B r, [y; u] = C xi + D r.  1e-12: same matrices, rounding only."""
    from pavedesign.dmpc import design_for_plant

    d = design_for_plant(plant)
    cl = d.closed_loop()
    resp = step_response(d, 0.5, 4.0, n_samples=150)
    u0 = d.equilibrium_input(0.5)
    x = np.linalg.solve(np.eye(5) - d.Ad, d.Bd @ u0)
    xi = np.concatenate([x, x, u0])
    r = 4.0 - d.y_offset  # the loop's y is C x; the plant's affine part shifts r
    for k in range(150):
        yu = cl.C @ xi + cl.D[:, 0] * r
        assert abs(yu[0] + d.y_offset - resp.y[k]) < 1e-12
        assert abs(yu[1] - resp.u[k]) < 1e-12
        xi = cl.A @ xi + cl.B[:, 0] * r


def test_between_samples_is_the_zoh_over_each_part_of_the_sample(plant, incremental_controller):
    """x(t_k + j h) from the sample's state by the ZOH model over j h, input and
    disturbance held: the recursion at h against the discretisation at j h itself, on
    the samples of a step run.  Tolerance: two exact ZOH maps that differ by rounding,
    1e-12 relative; the velocities at rest (1e-11 m/s) are rounding of the pressure
    terms (1.5e6 Pa) alone, hence an absolute floor of 1e-9."""
    from pavedesign.sim.record import between_samples, hold_index

    dt, s = 0.1, 5
    run = simulate(plant, incremental_controller(), step_scenario(duration_s=3.0))
    x, u, d = run.x[None], run.u_applied[None], run.d[None]
    lin = plant.linearize("load_t")
    fine = lin.discretize(dt / s, warn=False)
    X = between_samples(fine.A, fine.B[:, 0], x, u, s, Eh=fine.E, d=d)
    T = run.t.size
    assert X.shape == (1, (T - 1) * s + 1, 5)
    # the fine record holds the sample states themselves (copies, no arithmetic): exact
    np.testing.assert_array_equal(X[:, ::s], x)
    for j in range(1, s):
        part = lin.discretize(j * dt / s, warn=False)
        want = x[:, :-1] @ part.A.T + u[:, :-1, None] * part.B[:, 0] + d[:, :-1] @ part.E.T
        np.testing.assert_allclose(X[:, j::s], want, rtol=1e-12, atol=1e-9)
    np.testing.assert_array_equal(between_samples(fine.A, fine.B[:, 0], x, u, 1), x)
    np.testing.assert_array_equal(hold_index(4, s), np.minimum(np.arange(16) // s, 3))
    with pytest.raises(SettingsError, match="both Eh and d"):
        between_samples(fine.A, fine.B[:, 0], x, u, s, Eh=fine.E)


def test_pid_batch_records_its_states_from_the_equilibrium(plant):
    """With x0 the linear PID batch records the plant states, x0 plus its deviation: the
    states of the per-sample loop (rounding: measured 2e-14 relative on the pressure,
    3e-12 m/s on velocities of 9 m/s; 1e-9 as for the load)."""
    from pavedesign.pid import PID
    from pavedesign.scenarios import LoopStart

    sc = step_scenario(duration_s=10.0)
    pid = PID()
    start = LoopStart.of(plant, sc, pid.dt)
    Ad, Bd, Cd, _ = discrete_models(plant, pid.dt)
    y0 = float(Cd[0] @ start.x0)
    kw = {"dt": pid.dt, "u0": start.u0, "y0": y0, "b": pid.b}
    res = simulate_pid_batch(Ad, Bd, Cd, pid.gains, start.r, x0=start.x0, **kw)
    ref = simulate(plant, PID(), sc)
    np.testing.assert_allclose(res.x[0], ref.x, rtol=1e-9, atol=1e-9)
    assert simulate_pid_batch(Ad, Bd, Cd, pid.gains, start.r, **kw).x is None
