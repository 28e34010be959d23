"""The one entry point pavedesign.sim.run: the engine it chooses, and that every engine it
chooses gives the controller's own closed loop."""

from __future__ import annotations

import numpy as np
import pytest

from pavedesign.dmpc import ConstrainedDMPC, DMPCController, design_for_plant
from pavedesign.errors import SettingsError
from pavedesign.mrac import MRAC
from pavedesign.pid import PID
from pavedesign.scenarios import LoopStart, disturbance_scenario, perturbed_plants, step_scenario
from pavedesign.sim import BatchResult, SimResult, run, simulate

# The linear batch and the per-sample loop compute the same recursion in another order
# (BLAS products of all runs against one product per sample): rounding, measured below
# 1e-12 t on these runs; 1e-9 t leaves three orders of margin.
TOL = 1e-9


@pytest.fixture(scope="module")
def plants(plant):
    return [plant, *perturbed_plants(plant, 3, rel_spread=0.1, seed=3)]


def test_one_plant_runs_the_python_loop_and_says_so(plant):
    sc = step_scenario(duration_s=10.0)
    design = design_for_plant(plant)
    res = run(DMPCController(design), sc, plants=plant)
    assert isinstance(res, SimResult) and res.engine == "python"
    ref = simulate(plant, DMPCController(design), sc)
    np.testing.assert_array_equal(res.y, ref.y)
    np.testing.assert_array_equal(res.u, ref.u)


def test_many_plants_run_the_batch_equal_to_the_python_loop(plant, plants):
    """The clamped DMPC on the batch: every run equals simulate() on its plant."""
    sc = disturbance_scenario(t_force=10.0, duration_s=20.0)
    design = design_for_plant(plant)
    res = run(lambda: DMPCController(design, clamp=True), sc, plants=plants)
    assert isinstance(res, BatchResult) and res.engines == ("batch",) * 4
    assert res.engine == "batch" and bool(np.all(res.exact))
    for i, p in enumerate(plants):
        ref = simulate(p, DMPCController(design, clamp=True), sc)
        assert float(np.max(np.abs(res.y[i] - ref.y))) <= TOL
        assert float(np.max(np.abs(res.u[i] - ref.u))) <= TOL
        # states in SI (pressure ~1e7 Pa, velocities ~1e-11 m/s at rest): relative, with
        # an absolute floor for the velocities that rounding alone moves
        np.testing.assert_allclose(res.x[i], ref.x, rtol=TOL, atol=TOL)


def test_auto_reruns_the_runs_the_batch_does_not_cover(plant, plants):
    """The fast unclamped design asks for about 52 V: the batch's linear law is not the
    controller there (the valve clips), so auto runs those plants again in Python."""
    sc = step_scenario(duration_s=3.0)
    design = design_for_plant(plant, dt=0.01, r_w=1e-3)
    raw = run(lambda: DMPCController(design), sc, plants=plants, engine="batch")
    assert raw.engines == ("batch",) * 4 and not np.any(raw.exact)
    assert float(np.max(raw.u)) > 24.0  # the linear law, unclipped
    res = run(lambda: DMPCController(design), sc, plants=plants)
    assert res.engines == ("python",) * 4 and res.engine == "python"
    for i, p in enumerate(plants):
        np.testing.assert_array_equal(res.y[i], simulate(p, DMPCController(design), sc).y)


def test_pid_batch_is_exact_only_without_saturation_and_disturbance(plant, plants):
    pid = PID()
    step = run(pid, step_scenario(duration_s=20.0), plants=plants, engine="batch")
    assert step.x is None and bool(np.all(step.exact))
    ref = simulate(plants[2], PID(), step_scenario(duration_s=20.0))
    assert float(np.max(np.abs(step.y[2] - ref.y))) <= TOL
    dist = run(
        pid, disturbance_scenario(t_force=10.0, duration_s=20.0), plants=plants, engine="batch"
    )
    assert not np.any(dist.exact)  # the linear PID loop has no disturbance input


def test_constrained_dmpc_on_one_plant_takes_the_compiled_loop(plant, c_compiler):
    sc = step_scenario(duration_s=2.0)
    design = design_for_plant(plant, dt=0.01, r_w=1e-3)
    res = run(lambda: ConstrainedDMPC(design, 0.0, 24.0), sc, plants=plant)
    assert res.engine == "compiled"
    many = run(lambda: ConstrainedDMPC(design, 0.0, 24.0), sc, plants=[plant, plant])
    assert many.engines == ("compiled", "compiled")  # the batch law leaves the valve range
    np.testing.assert_array_equal(many.y[1], res.y)


def test_options_and_nonlinear_controllers_take_the_python_loop(plant, plants):
    sc = step_scenario(duration_s=5.0)
    noisy = run(PID(), sc, plants=plant, noise_std=0.01, seed=4)
    assert noisy.engine == "python"
    np.testing.assert_array_equal(noisy.y, simulate(plant, PID(), sc, noise_std=0.01, seed=4).y)
    mrac = run(MRAC, sc, plants=plants[:2])
    assert mrac.engines == ("python", "python") and "y_m" in mrac.telemetry
    assert mrac.telemetry["y_m"].shape == mrac.y.shape == (2, mrac.t.size)


@pytest.mark.parametrize(
    ("make", "kwargs", "match"),
    [
        (PID, {"engine": "fast"}, "engine = 'fast'"),
        (PID, {"engine": "compiled"}, "engine = 'compiled' runs a ConstrainedDMPC"),
        (MRAC, {"engine": "batch"}, "engine = 'batch' needs a controller with a linear law"),
        (PID, {"engine": "batch", "noise_std": 0.1}, "engine = 'batch' takes no options"),
        (lambda: 3.0, {}, "controller_or_factory"),
    ],
)
def test_an_engine_that_does_not_apply_raises(plant, make, kwargs, match):
    with pytest.raises(SettingsError, match=match):
        run(make() if make is not PID else make, step_scenario(duration_s=2.0), plants=plant,
            **kwargs)  # fmt: skip


def test_every_engine_starts_from_the_loop_start(plant, plants):
    sc = disturbance_scenario(t_pump=2.0, t_force=5.0, duration_s=8.0)
    design = design_for_plant(plant)
    batch = run(lambda: DMPCController(design, clamp=True), sc, plants=plants)
    for i, p in enumerate(plants):
        start = LoopStart.of(p, sc, design.dt)
        np.testing.assert_array_equal(batch.x[i, 0], start.x0)
        np.testing.assert_array_equal(batch.t, start.t)
    one = run(DMPCController(design), sc, plants=plant)
    start = LoopStart.of(plant, sc, design.dt)
    np.testing.assert_array_equal(one.x[0], start.x0)
    np.testing.assert_array_equal(one.d, start.d)
    assert one.u[0] == pytest.approx(start.u0, abs=1e-9)  # bumpless: the first u is u0


# The batch and compiled engines run on the samples with the plant's ZOH model at dt and
# record between them with the model at dt/substeps; the Python loop steps the model at
# dt/substeps throughout.  The two models agree to rounding, which the loop carries:
# measured 8e-12 t on the load and 3e-10 of the state (relative, with a floor of 1 SI
# unit for the velocities near zero) over these runs; 1e-9 leaves an order of margin.
TOL_FINE = 1e-9


def _pump_and_force():
    return disturbance_scenario(t_pump=2.0, t_force=5.0, duration_s=10.0)


@pytest.mark.parametrize(
    ("name", "substeps", "scenario"),
    [
        ("pid", 5, lambda: step_scenario(duration_s=20.0)),  # exact: no disturbance
        ("dmpc", 10, _pump_and_force),
        ("dmpc_constrained", 10, _pump_and_force),
        ("dmpc_observer", 10, _pump_and_force),
    ],
)
def test_the_batch_records_between_samples_as_the_python_loop(plant, plants, name, substeps,
                                                              scenario):  # fmt: skip
    """Every record of the batch on the grid of dt/substeps equals the Python loop's
    substeps record of the same controller on the same plant (module pavedesign.sim.record)."""
    from pavedesign.defaults import default_controller

    sc = scenario()
    make = lambda: default_controller(name, plant)  # noqa: E731
    res = run(make, sc, plants=plants, substeps=substeps)
    assert res.engines == ("batch",) * len(plants) and bool(np.all(res.exact))
    dt = float(make().dt)
    assert res.t.size == round(sc.duration_s / dt) * substeps + 1
    for i, p in enumerate(plants):
        ref = simulate(p, make(), sc, substeps=substeps)
        np.testing.assert_array_equal(res.t, ref.t)
        np.testing.assert_array_equal(res.r[i], ref.r)
        assert float(np.max(np.abs(res.y[i] - ref.y))) <= TOL_FINE
        assert float(np.max(np.abs(res.u[i] - ref.u))) <= TOL_FINE
        np.testing.assert_allclose(res.x[i], ref.x, rtol=TOL_FINE, atol=TOL_FINE)
    # on its samples the fine record is the sampled run
    coarse = run(make, sc, plants=plants)
    # (k substeps) h against k dt: the rounding of the two products, below 1e-15 s
    np.testing.assert_allclose(res.t[::substeps], coarse.t, rtol=0.0, atol=1e-12)
    assert float(np.max(np.abs(res.y[:, ::substeps] - coarse.y))) <= TOL_FINE


def test_substeps_records_every_engine_and_chooses_none(plant, plants, c_compiler):
    """The engine of a run with substeps is the one it has without; a substeps record of the
    MRAC (the Python loop) holds its telemetry over the sample."""
    sc = step_scenario(duration_s=4.0)
    design = design_for_plant(plant)
    one = run(DMPCController(design), sc, plants=plant, substeps=10)
    assert one.engine == "python" and one.substeps == 10 and one.t.size == 401
    np.testing.assert_array_equal(one.y, simulate(plant, DMPCController(design), sc,
                                                  substeps=10).y)  # fmt: skip
    qp = run(lambda: ConstrainedDMPC(design, 0.0, 24.0), sc, plants=plant, substeps=10)
    assert qp.engine == "compiled" and qp.substeps == 10 and qp.t.size == 401
    many = run(lambda: ConstrainedDMPC(design, 0.0, 24.0), sc, plants=plants, substeps=10)
    assert many.engines == ("batch",) * len(plants) and many.t.size == 401
    mrac = run(MRAC, sc, plants=plants[:2], substeps=10)
    assert mrac.engines == ("python", "python") and mrac.y.shape == (2, 401)
    y_m = mrac.telemetry["y_m"]
    np.testing.assert_array_equal(y_m[:, 10:20], np.repeat(y_m[:, 10:11], 10, axis=1))
    with pytest.raises(SettingsError, match="substeps = 0"):
        run(PID(), sc, plants=plant, substeps=0)
