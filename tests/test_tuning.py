"""Tuning studies: search spaces, evaluations, Optuna studies on SQLite, resume after a kill.

The same studies on PostgreSQL, with several workers through the CLI:
tests/test_tuning_distributed.py."""

from __future__ import annotations

import dataclasses
import math
import os
import subprocess
import sys
import textwrap
import time
import warnings
from pathlib import Path

import numpy as np
import optuna
import pytest
from optuna.trial import TrialState
from workers import (
    SLOW_EVALUATOR,
    DieInEvaluation,
    assert_killed_trial_retried_once,
    assert_surplus_reported,
    kill_inside_a_trial,
)

from pavedesign.analysis import stability_map
from pavedesign.dmpc import DMPCController, design_for_plant
from pavedesign.errors import PavedesignError, SettingsError, TuningError
from pavedesign.lti import DiscretizationWarning
from pavedesign.metrics import iae, run_metrics, total_variation
from pavedesign.mrac import MRAC, reference_model
from pavedesign.sim import simulate
from pavedesign.tuning import (
    Choice,
    DMPCSpace,
    FloatRange,
    IntRange,
    MRACSpace,
    StudyConfig,
    make_evaluator,
    pareto_front,
    run_study,
    write_trials_csv,
)
from pavedesign.tuning.results import count_text, param_importances, trial_rows
from pavedesign.tuning.spaces import parse_spec
from pavedesign.tuning.study import count_done, make_storage

# A cheap study: 15 s runs at dt = 0.1 s (150 steps), three searched parameters.
FAST_SPACE = DMPCSpace(dt=0.1, Np=IntRange(40, 120, step=20))


def fast_config(**kw) -> StudyConfig:
    kw.setdefault("space", FAST_SPACE)
    return StudyConfig("dmpc", duration_s=15.0, window_s=5.0, **kw)


@pytest.fixture(scope="module")
def dmpc_eval():
    return make_evaluator(StudyConfig("dmpc", duration_s=20.0))


# --------------------------------------------------------------------------- spaces
def test_parse_spec_forms():
    assert parse_spec("0.01:10:log", integer=False) == FloatRange(0.01, 10.0, log=True)
    assert parse_spec("2:8:2", integer=True) == IntRange(2, 8, step=2)
    assert parse_spec("0.05,0.1", integer=False) == Choice(0.05, 0.1)
    assert parse_spec("5", integer=True) == 5
    with pytest.raises(SettingsError, match="cannot read N = '2.5'"):
        parse_spec("2.5", integer=True, name="N")


def test_space_domains_are_checked_at_once():
    # the design's own message (pavedesign.checks.check_laguerre_parameters)
    with pytest.raises(SettingsError, match=r"a = 1.0 is outside 0 <= a < 1.*change the search"):
        DMPCSpace().with_overrides({"a": "0:1"})
    with pytest.raises(SettingsError, match="r_w = 0.0"):
        DMPCSpace(r_w=0.0)
    with pytest.raises(SettingsError, match="unknown parameter 'gamma'"):
        MRACSpace().with_overrides({"gamma": "1"})
    with pytest.raises(SettingsError, match="integer"):
        DMPCSpace(N=FloatRange(1.0, 5.0))


def test_space_suggests_searched_and_fixed_values():
    space = DMPCSpace(dt=0.1, a=Choice(0.3, 0.5), N=IntRange(2, 6, step=2))
    assert space.fixed() == {"dt": 0.1}
    trial = optuna.trial.FixedTrial({"a": 0.5, "N": 4, "Np": 60, "r_w": 0.5})
    assert space.suggest(trial) == {"a": 0.5, "N": 4, "Np": 60, "r_w": 0.5, "dt": 0.1}
    grid = space.grid(3)
    assert grid["a"] == [0.3, 0.5] and grid["N"] == [2, 4, 6]
    assert grid["r_w"] == pytest.approx([1e-3, 0.1, 10.0])
    assert space.grid_size(3) == 2 * 3 * 3 * 3


def test_space_distributions_are_what_optuna_draws_from():
    """The space's fields are Optuna's distributions (built here by hand); every trial of a
    study, drawn through suggest() or through study.ask(distributions()), stores exactly
    them, and the fixed fields are passed to the design but not to Optuna."""
    space = DMPCSpace(dt=0.1, a=Choice(0.3, 0.5), N=IntRange(2, 6, step=2))
    expected = {
        "a": optuna.distributions.CategoricalDistribution([0.3, 0.5]),
        "N": optuna.distributions.IntDistribution(2, 6, step=2),
        "Np": optuna.distributions.IntDistribution(20, 200, step=10),
        "r_w": optuna.distributions.FloatDistribution(1e-3, 10.0, log=True),
    }
    assert space.distributions() == expected
    study = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=0))
    points = []
    study.optimize(lambda t: points.append(space.suggest(t)) or 0.0, n_trials=6)
    for t, p in zip(study.trials, points, strict=True):
        assert t.distributions == expected and p == {**t.params, "dt": 0.1}
        assert p["a"] in (0.3, 0.5) and p["N"] in (2, 4, 6) and p["Np"] in range(20, 201, 10)
        assert 1e-3 <= p["r_w"] <= 10.0
    asked = study.ask(space.distributions())  # the same draw by the other public route
    assert space.suggest(asked) == {**asked.params, "dt": 0.1}
    assert asked.distributions == expected


def test_grid_sampler_sweeps_the_grid_inside_the_distributions():
    """GridSampler on space.grid(3) proposes every grid point once, each inside the
    distribution the trial records (Optuna warns for a grid value outside it)."""
    space = DMPCSpace(dt=0.1, Np=60, a=Choice(0.3, 0.5), N=IntRange(2, 6, step=2))
    sampler = optuna.samplers.GridSampler(space.grid(3), seed=0)
    study = optuna.create_study(sampler=sampler)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a grid value out of its distribution would warn
        study.optimize(lambda t: space.suggest(t) and 0.0, n_trials=space.grid_size(3))
    seen = sorted((t.params["a"], t.params["N"], t.params["r_w"]) for t in study.trials)
    # 3 points: geometric on 1e-3..10 (1e-3, 0.1, 10), even on 2..6 step 2 (2, 4, 6)
    expected = [(a, n, r) for a in (0.3, 0.5) for n in (2, 4, 6) for r in (1e-3, 0.1, 10.0)]
    np.testing.assert_allclose(seen, expected, rtol=1e-12)  # geomspace's rounding only
    assert all(t.distributions == space.distributions() for t in study.trials)


def test_bad_specifications_name_the_value_and_the_fix():
    with pytest.raises(SettingsError, match=r"FloatRange\(low=1.0, high=0.5.*give low < high"):
        FloatRange(1.0, 0.5)
    with pytest.raises(SettingsError, match=r"low=0.0.*log=True.*low > 0 with log=True"):
        FloatRange(0.0, 1.0, log=True)
    with pytest.raises(SettingsError, match=r"step=0, log=False\).*step >= 1"):
        IntRange(2, 8, step=0)
    with pytest.raises(SettingsError, match=r"IntRange\(low=3, high=3.*single value.*plain number"):
        IntRange(3, 3)
    with (
        pytest.warns(UserWarning, match="not divisible"),
        pytest.raises(SettingsError, match="single"),
    ):
        IntRange(1, 3, step=3)  # Optuna lowers high to 1: one value
    with pytest.raises(SettingsError, match=r"Choice\(0.1, 0.1\).*two different values"):
        Choice(0.1, 0.1)
    # from text, the field's name comes first
    with pytest.raises(SettingsError, match=r"r_w = '1:0.5': FloatRange\(low=1.0, high=0.5"):
        DMPCSpace().with_overrides({"r_w": "1:0.5"})
    with pytest.raises(
        SettingsError,
        match=r"N = FloatRange\(low=2.0, high=5.0, log=False\) is an integer.*use IntRange",
    ):
        DMPCSpace(N=FloatRange(2.0, 5.0))


def test_config_round_trip_and_checks():
    cfg = fast_config(objectives=("iae", "energy"), n_plants=3)
    back = StudyConfig.from_dict(cfg.to_dict())
    assert back == cfg
    assert cfg.mismatch(cfg.to_dict()) == []
    other = dataclasses.replace(cfg, scenario="block", duration_s=50.0)
    assert [d.split(":")[0] for d in cfg.mismatch(other.to_dict())] == ["scenario", "duration_s"]
    with pytest.raises(SettingsError, match="objectives"):
        StudyConfig("dmpc", objectives=("iae", "speed"))
    with pytest.raises(SettingsError, match="controller"):
        StudyConfig("lqr")
    with pytest.raises(SettingsError, match="window_s"):
        StudyConfig("dmpc", duration_s=5.0, window_s=10.0)
    with pytest.raises(SettingsError, match="does not fit"):
        StudyConfig("mrac", space=DMPCSpace())


# --------------------------------------------------------------------------- evaluation
def test_dmpc_batch_evaluation_equals_simulate(plant, dmpc_eval):
    """The vectorised evaluation reproduces simulate() with the controller (unclamped)."""
    params = {"a": 0.5, "N": 5, "Np": 120, "r_w": 1.0, "dt": 0.1}
    ev = dmpc_eval.evaluate(params)
    design = design_for_plant(plant, **params)
    res = simulate(plant, DMPCController(design), dmpc_eval.scenario)
    assert ev.objectives["iae"] == pytest.approx(iae(res.t, res.y - res.r), rel=1e-9)
    assert ev.objectives["tv"] == pytest.approx(total_variation(res.u), rel=1e-9)
    assert ev.info["u_peak_V"] == pytest.approx(res.u.max(), rel=1e-9)
    assert ev.info["spectral_radius"] == pytest.approx(design.spectral_radius, rel=1e-12)
    excess = max(res.u.max() - 24.0, 0.0 - res.u.min()) / 24.0  # the nearer limit: 0 V
    assert ev.constraints["voltage"] == pytest.approx(excess, rel=1e-9) and excess < 0
    assert ev.feasible


def test_voltage_constraint_of_a_fast_unconstrained_design(dmpc_eval):
    """dt = 0.01 s with r_w = 1e-3: the unclamped law asks for about 52 V (docs/dmpc.md)."""
    ev = dmpc_eval.evaluate({"a": 0.5, "N": 5, "Np": 120, "r_w": 1e-3, "dt": 0.01})
    assert 50.0 < ev.info["u_peak_V"] < 55.0
    assert ev.constraints["voltage"] == pytest.approx((ev.info["u_peak_V"] - 24.0) / 24.0)
    assert not ev.feasible


def test_evaluate_gains_runs_many_gains_at_once(dmpc_eval):
    designs = [
        dmpc_eval.design({"a": a, "N": 5, "Np": 120, "r_w": 1.0, "dt": 0.1})
        for a in (0.2, 0.5, 0.8)
    ]
    K = np.vstack([d.K for d in designs])
    batch = dmpc_eval.evaluate_gains(K, 0.1)
    for i, d in enumerate(designs):
        one = dmpc_eval.evaluate_gains(d.K[0], 0.1)
        assert batch["iae"][i] == pytest.approx(one["iae"][0], rel=1e-12)
        assert batch["tv"][i] == pytest.approx(one["tv"][0], rel=1e-12)


def test_unstable_gain_gives_finite_infeasible_values(dmpc_eval):
    d = dmpc_eval.design({"a": 0.5, "N": 5, "Np": 120, "r_w": 1.0, "dt": 0.1})
    m = dmpc_eval.evaluate_gains(-20.0 * d.K[0], 0.1)  # wrong sign: diverges
    assert m["diverged"][0] == 1.0 or m["tracking"][0] > 1.0
    for key in ("iae", "tv", "voltage", "tracking"):
        assert np.isfinite(m[key][0])
    assert m["voltage"][0] > 0


def test_run_metrics_caps_non_finite_runs():
    t = np.arange(5) * 0.1
    r = np.ones((2, 5))
    y = np.array([[1.0, 1.0, 1.0, 1.0, 1.0], [1.0, np.nan, np.inf, -np.inf, 1.0]])
    u = np.array([[1.0, 2.0, 3.0, 4.0, 5.0], [1.0, np.inf, 2.0, np.nan, 1.0]])
    m = run_metrics(t, r, y, u, valve_range=(0.0, 24.0), window_s=0.2)
    assert all(np.all(np.isfinite(v)) for v in m.values())
    assert m["diverged"].tolist() == [0.0, 1.0]
    assert m["iae"][0] == 0.0 and m["tv"][0] == pytest.approx(4.0)  # y = r exactly: IAE 0
    assert m["iae"][1] > 0 and m["tracking"][1] == 10.0  # exact: the cap's literal


def test_mrac_constraint_matches_the_stability_map(plant):
    cfg = StudyConfig("mrac", duration_s=40.0)
    ev = make_evaluator(cfg)
    g = [(0.05, 0.01), (5.0, 1.0)]  # docs/mrac.md: the default is stable, Table II's is not
    smap = stability_map(
        plant, [g[0][0], g[1][0]], [g[0][1], g[1][1]], scenario=cfg.make_scenario(),
        tol=cfg.tol, window_s=cfg.window_s,
    )  # fmt: skip
    for i, (g1, g2) in enumerate(g):
        res = ev.evaluate({"gamma_1": g1, "gamma_2": g2, "t_s": 20.0, "rho": 1.0,
                           "gamma_0": 0.2, "dt": 0.1})  # fmt: skip
        assert ev_feasible(res) == bool(smap.stable[i, i])
        capped = min(smap.tracking_error[i, i], 10.0)  # diverged runs are capped at 10 steps
        assert res.info["tracking"] == pytest.approx(capped, abs=1e-9)
    assert bool(smap.stable[0, 0]) and not bool(smap.stable[1, 1])


def ev_feasible(ev) -> bool:
    return all(v <= 0 for v in ev.constraints.values())


def test_pid_evaluation_migo_is_robust_aggressive_is_not():
    ev = make_evaluator(StudyConfig("pid", duration_s=15.0, window_s=5.0))
    from pavedesign.pid import DEFAULT_GAINS

    g = DEFAULT_GAINS
    migo = ev.evaluate({"Kp": g.Kp, "Ki": g.Ki, "Kd": g.Kd, "Tf": g.Tf, "dt": 0.01})
    # the MIGO gains rounded to 2 digits: Ms within 2e-3 of the constraint 1.4
    assert migo.info["ms"] == pytest.approx(1.4, abs=2e-3)
    assert migo.info["spectral_radius"] < 1.0
    hot = ev.evaluate({"Kp": 0.5, "Ki": 3.0, "Kd": 0.0, "Tf": 0.05, "dt": 0.01})
    assert hot.constraints["robustness"] > 1.0 and hot.constraints["instability"] > 0
    assert migo.objectives["tv"] < hot.objectives["tv"]  # the unstable loop chatters


def test_pid_vectorised_evaluation_equals_simulate(plant):
    from pavedesign.pid import PID, PIDGains

    ev = make_evaluator(StudyConfig("pid", duration_s=15.0, window_s=5.0))
    out = ev.evaluate({"Kp": 0.0, "Ki": 0.525, "Kd": 0.0038, "Tf": 0.05, "dt": 0.01})
    assert out.info["vectorised"] == 1.0  # inside the valve range: the linear loop is exact
    res = simulate(plant, PID(PIDGains(0.0, 0.525, 0.0038, 0.05), 0.01), ev.scenario)
    assert out.objectives["iae"] == pytest.approx(iae(res.t, res.y - res.r), rel=1e-9)
    assert out.objectives["tv"] == pytest.approx(total_variation(res.u), rel=1e-9)
    hot = ev.evaluate({"Kp": 0.5, "Ki": 3.0, "Kd": 0.0, "Tf": 0.05, "dt": 0.01})
    assert hot.info["vectorised"] == 0.0  # unstable: simulated with the clamp


def test_constrained_dmpc_evaluation_keeps_the_valve_range():
    ev = make_evaluator(StudyConfig("dmpc_constrained", duration_s=8.0, window_s=3.0))
    res = ev.evaluate({"a": 0.5, "N": 5, "Np": 120, "r_w": 1e-3, "dt": 0.01, "window": 10})
    assert res.info["u_unconstrained_peak_V"] > 24.0  # the law it replaced leaves the range
    assert 0.0 <= res.info["u_low_V"] and res.info["u_peak_V"] <= 24.0
    assert res.info["qp_active_share"] > 0
    assert res.constraints["qp_failures"] == 0.0 and res.feasible


# --------------------------------------------------------------------------- studies
def test_study_twice_on_one_sqlite_file_keeps_both_runs(tmp_path):
    """--trials is the study's total: a second run with a larger target adds the rest."""
    url = f"sqlite:///{tmp_path / 'tuning.db'}"
    cfg = fast_config()
    first = run_study(cfg, 3, storage=url, progress=False)
    first_params = {t.number: t.params for t in first.study.trials}  # by number, not order
    second = run_study(cfg, 5, storage=url, progress=False)
    assert (first.n_before, first.n_done, first.target) == (0, 3, 3)
    assert (second.n_before, second.n_done, second.target) == (3, 5, 5)
    study = optuna.load_study(study_name="dmpc", storage=url)
    trials = study.get_trials(states=(TrialState.COMPLETE,))
    assert sorted(t.number for t in trials) == [0, 1, 2, 3, 4]
    assert len(study.trials) == 5  # one worker: no surplus trial
    workers = {t.user_attrs["worker"] for t in trials}
    assert len(workers) == 1 and workers.pop().endswith(f":{os.getpid()}")
    for t in trials:  # constraints stored for the samplers and for the CSV
        assert set(t.constraints) == {"voltage", "instability"}
        assert set(t.params) == {"a", "N", "Np", "r_w"}
    # the first run's trials are unchanged by the second
    assert first_params == {t.number: t.params for t in trials if t.number < 3}
    # a target the study already holds runs nothing; --resume runs to the stored target, 5
    again = run_study(cfg, 4, storage=url, progress=False)
    assert again.reached_before and (again.n_before, again.n_done, again.target) == (5, 5, 4)
    resumed = run_study(cfg, storage=url, resume=True, progress=False)
    assert resumed.reached_before and resumed.target == 5
    assert len(optuna.load_study(study_name="dmpc", storage=url).trials) == 5
    with pytest.raises(SettingsError, match="other settings"):
        run_study(dataclasses.replace(cfg, scenario="block", duration_s=50.0), 6, storage=url,
                  progress=False)  # fmt: skip


def test_grid_sweep_covers_the_grid_and_stops(tmp_path):
    space = dataclasses.replace(FAST_SPACE, a=Choice(0.3, 0.6), r_w=Choice(0.1, 1.0), N=5, Np=80)
    cfg = fast_config(space=space, sampler="grid")
    res = run_study(cfg, 10, storage=f"sqlite:///{tmp_path / 'g.db'}", progress=False)
    assert res.n_done == 4 and not res.complete
    seen = sorted((t.params["a"], t.params["r_w"]) for t in res.study.trials)
    assert seen == [(0.3, 0.1), (0.3, 1.0), (0.6, 0.1), (0.6, 1.0)]


def test_two_worker_processes_share_one_study(tmp_path):
    """--jobs 2: two processes run optimize on one storage up to one shared target; each
    stops through MaxTrialsCallback after the trial with which it sees the target, so the
    study ends with 6 or 7 complete trials (7: the other worker's trial running when the
    sixth completed), and the count line and the CSV say which trial is beyond it."""
    url = f"sqlite:///{tmp_path / 'jobs.db'}"
    res = run_study(fast_config(), 6, storage=url, jobs=2, progress=False)
    assert res.exit_codes == (0, 0) and res.target == 6
    complete = res.study.get_trials(states=(TrialState.COMPLETE,))
    assert 6 <= len(complete) <= 7 and res.n_done == len(complete)  # not 6 per worker
    assert len(res.study.trials) == len(complete)  # nothing pruned, failed or running
    assert res.ran == len(complete)  # both workers are this run's
    assert_surplus_reported(res.study, 6)
    workers = {t.user_attrs["worker"] for t in complete}
    assert 1 <= len(workers) <= 2 and all(not w.endswith(f":{os.getpid()}") for w in workers)
    print(f"\njobs 2, target 6: {count_text(res.study)}")  # the figure of the report (-s)


def test_count_line_names_the_trials_beyond_the_target():
    """beyond_target orders the done trials by completion: 5 complete, target 3, trials 3
    and 4 completed after trial 1 (the third to complete), so they are the surplus."""
    import datetime as dt

    from optuna.trial import FrozenTrial

    from pavedesign.tuning.results import beyond_target

    study = optuna.create_study()
    dist = {"a": optuna.distributions.FloatDistribution(0.0, 0.9)}
    t0 = dt.datetime(2026, 1, 1)
    ends = {0: 1, 1: 3, 2: 2, 3: 5, 4: 4}  # trial number -> second it completed
    for number, end in ends.items():
        study.add_trial(FrozenTrial(
            number=number, state=TrialState.COMPLETE, value=1.0, values=None,
            datetime_start=t0, datetime_complete=t0 + dt.timedelta(seconds=end),
            params={"a": 0.1 * number}, distributions=dist, user_attrs={}, system_attrs={},
            intermediate_values={}, trial_id=number))  # fmt: skip
    last, beyond = beyond_target(study, 3)
    assert last.number == 1 and [t.number for t in beyond] == [4, 3]
    assert count_text(study, 3) == (
        "5 complete: the target of 3, and 2 (trials 4, 3) that other workers were running "
        "when trial 1 reached it"
    )
    assert count_text(study, 5) == "5 complete: the target of 5"
    assert count_text(study, 6) == "5 complete, below the target of 6"
    assert beyond_target(study, 6) == (None, [])


KILL_SCRIPT = (
    SLOW_EVALUATOR
    + """
import sys
from pavedesign.tuning import StudyConfig, DMPCSpace, IntRange, make_evaluator, run_study

cfg = StudyConfig("dmpc", duration_s=15.0, window_s=5.0,
                  space=DMPCSpace(dt=0.1, Np=IntRange(40, 120, step=20)))
run_study(cfg, 8, storage=sys.argv[1], study_name="kill", progress=False,
          evaluator=Slow(make_evaluator(cfg), 1.0), heartbeat_interval=1, grace_period=2)
"""
)


def test_killed_worker_resumes_without_losing_a_trial(tmp_path):
    url = f"sqlite:///{tmp_path / 'kill.db'}"
    script = tmp_path / "worker.py"
    script.write_text(textwrap.dedent(KILL_SCRIPT), encoding="utf-8")
    proc = subprocess.Popen([sys.executable, str(script), url])
    storage = make_storage(url, heartbeat_interval=None)
    try:  # killed inside its evaluation, after two complete trials
        running = kill_inside_a_trial(proc, script, storage, "kill", min_complete=2)
        assert running is not None, "the worker never reached a running trial"
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.wait()
    study = optuna.load_study(study_name="kill", storage=storage)
    left = study.get_trials(states=(TrialState.RUNNING,))
    assert [t.number for t in left] == [running.number]
    n_complete = len(study.get_trials(states=(TrialState.COMPLETE,)))
    assert count_done(study) == n_complete < 8

    # the same study again, to the stored target (--resume), once the killed trial's
    # heartbeat is older than the grace period (2 s; its last beat was before the kill):
    # Optuna fails it and enqueues its retry, which the next trial runs first
    time.sleep(2.5)
    res = run_study(fast_config(), storage=url, study_name="kill", resume=True, progress=False,
                    heartbeat_interval=1, grace_period=2)  # fmt: skip
    assert res.n_before == n_complete and res.n_done == res.target == 8
    assert res.ran == 8 - n_complete  # this run's worker, the retry included
    assert [pair[0] for pair in res.retried] == [running.number]
    assert_killed_trial_retried_once(res.study, running.number, 8, workers=1)
    print(  # the figures of the report (pytest -s)
        f"\nsqlite kill test: {len(res.study.trials)} trials, {res.n_done} complete, killed "
        f"{running.number} after {n_complete} complete, retried by {res.retried}, states "
        f"{''.join(t.state.name[0] for t in res.study.trials)}"
    )


def test_a_worker_process_that_dies_is_a_tuning_error(tmp_path):
    """--jobs 2 whose processes die inside a trial: TuningError (exit 2 on the command
    line); the same call again, with a working evaluator, retries their trials."""
    url = f"sqlite:///{tmp_path / 'dead.db'}"
    cfg = fast_config()
    with pytest.raises(TuningError, match=r"exit codes \[3, 3\].*Run the same command again"):
        run_study(cfg, 3, storage=url, jobs=2, evaluator=DieInEvaluation(make_evaluator(cfg)),
                  progress=False, heartbeat_interval=1, grace_period=1)  # fmt: skip
    assert issubclass(TuningError, RuntimeError) and issubclass(TuningError, PavedesignError)
    left = optuna.load_study(study_name="dmpc", storage=url).get_trials(
        states=(TrialState.RUNNING,)
    )
    assert 1 <= len(left) <= 2  # the trials the dead processes were evaluating
    time.sleep(1.5)  # their heartbeats are then older than the grace period (1 s)
    res = run_study(cfg, 3, storage=url, progress=False, heartbeat_interval=1, grace_period=1)
    assert res.n_done == 3 and {pair[0] for pair in res.retried} == {t.number for t in left}
    assert not res.study.get_trials(states=(TrialState.RUNNING, TrialState.WAITING))


def test_resume_without_a_run_and_bad_arguments(tmp_path):
    url = f"sqlite:///{tmp_path / 'r.db'}"
    with pytest.raises(SettingsError, match="no stored target"):
        run_study(fast_config(), storage=url, resume=True, progress=False)
    with pytest.raises(SettingsError, match="n_trials is missing"):
        run_study(fast_config(), storage=url, progress=False)
    with pytest.raises(SettingsError, match="jobs"):
        run_study(fast_config(), 1, storage=url, jobs=0, progress=False)
    with pytest.raises(SettingsError, match="SQLAlchemy URL"):
        run_study(fast_config(), 1, storage="tuning.db", progress=False)
    with pytest.raises(SettingsError, match="cannot open storage"):
        make_storage("nosuchdialect://x/y")


# --------------------------------------------------------------------------- results
def _synthetic_study(points, constraints):
    study = optuna.create_study(directions=["minimize", "minimize"])
    study.set_user_attr("pavedesign_config", fast_config().to_dict())
    study.set_user_attr("constraint_names", ["voltage"])
    dist = {"a": optuna.distributions.FloatDistribution(0, 100)}
    for k, (p, c) in enumerate(zip(points, constraints, strict=True)):
        study.add_trial(optuna.trial.create_trial(
            params={"a": float(k)}, distributions=dist, values=list(p),
            constraints={"voltage": c},
        ))  # fmt: skip
    return study


def test_pareto_front_is_the_feasible_non_dominated_set():
    rng = np.random.default_rng(3)
    pts = rng.uniform(0, 1, (30, 2))
    cons = rng.uniform(-1, 0.5, 30)
    study = _synthetic_study(pts, cons)
    front = {t.number for t in pareto_front(study)}
    brute = set()
    for i in range(30):
        if cons[i] > 0:
            continue
        dominated = any(
            cons[j] <= 0 and np.all(pts[j] <= pts[i]) and np.any(pts[j] < pts[i]) for j in range(30)
        )
        if not dominated:
            brute.add(i)
    assert front == brute and front


def test_csv_and_importances_of_a_study(tmp_path):
    res = run_study(fast_config(), 6, storage=f"sqlite:///{tmp_path / 'c.db'}", progress=False)
    path = write_trials_csv(res.study, tmp_path / "trials.csv")
    lines = path.read_text(encoding="utf-8").splitlines()
    header = lines[0].split(",")
    for col in ("number", "iae", "tv", "param_a", "param_r_w", "c_voltage", "c_instability",
                "feasible", "pareto", "info_u_peak_V"):  # fmt: skip
        assert col in header
    assert len(lines) == 7
    rows = trial_rows(res.study)
    assert sum(r["pareto"] for r in rows) == len(pareto_front(res.study)) >= 1
    imp = param_importances(res.study)
    assert set(imp) == {"iae", "tv"}
    for values in imp.values():
        assert set(values) <= {"a", "N", "Np", "r_w"}
        assert sum(values.values()) == pytest.approx(1.0)


# --------------------------------------------------------------------------- plots and CLI
def test_plots_are_labelled(tmp_path):
    from pavedesign.tuning.plots import (
        plot_param_importances,
        plot_pareto_front,
        plot_stability_region,
    )
    from pavedesign.tuning.results import stability_region

    study = _synthetic_study([(1.0, 3.0), (2.0, 1.0), (3.0, 3.5)], [-1.0, -0.5, 0.2])
    ax = plot_pareto_front(study).axes[0]
    assert ax.get_xlabel() == "IAE of y - r (t s)"
    assert ax.get_ylabel() == "total variation of u (V)"
    assert "Pareto front" in ax.get_title()
    labels = ax.get_legend_handles_labels()[1]
    assert "Pareto front (2)" in labels and "infeasible (1)" in labels

    ax = plot_param_importances({"iae": {"a": 0.7, "r_w": 0.3}, "tv": {"a": 0.1, "r_w": 0.9}}).axes[
        0
    ]
    assert "importance" in ax.get_xlabel() and ax.get_ylabel() == "parameter"
    assert [t.get_text() for t in ax.get_yticklabels()] == ["a", "r_w"]

    space = MRACSpace(
        gamma_1=FloatRange(0.01, 5.0, log=True), gamma_2=FloatRange(0.005, 1.0, log=True)
    )
    cfg = StudyConfig("mrac", space=space)  # the paper's 60 s step
    smap = stability_region(cfg, points=2)
    assert smap.stable.shape == (2, 2) and smap.stable[0, 0] and not smap.stable[1, 1]
    ax = plot_stability_region(smap).axes[0]
    assert ax.get_xlabel().startswith("gamma_2") and ax.get_ylabel().startswith("gamma_1")
    assert ax.get_xscale() == "log" and "stable region" in ax.get_title()


def test_cli_tune_writes_csv_and_figures(tmp_path, capsys):
    from pavedesign.cli import main

    url = f"sqlite:///{tmp_path / 'cli.db'}"
    out = tmp_path / "out"
    args = ["tune", "dmpc", "--trials", "3", "--storage", url, "--out", str(out), "--duration",
            "15", "--space", "dt=0.1", "--space", "Np=40:120:20", "--no-progress"]  # fmt: skip
    assert main(args) == 0
    text = capsys.readouterr().out
    assert "ran 3 trials" in text and "feasible" in text
    assert (out / "trials.csv").exists() and (out / "pareto.png").exists()
    assert (out / "importance.png").exists()
    # the target is reached: --resume (to the stored target) and the same command run
    # nothing and say so in one line, without rewriting the outputs
    (out / "trials.csv").unlink()
    assert main(["tune", "dmpc", "--resume", "--storage", url, "--out", str(out),
                 "--no-progress"]) == 0  # fmt: skip
    text = capsys.readouterr().out
    assert text.strip() == (
        "study 'dmpc' already has 3 complete trials (target 3): nothing to run; give a "
        "larger --trials to extend it"
    )
    assert not (out / "trials.csv").exists()
    assert main(args) == 0 and "already has 3 complete trials" in capsys.readouterr().out
    assert main(["tune", "dmpc", "--trials", "1", "--storage", url, "--space", "a=2"]) == 2
    assert "a = 2.0 is outside 0 <= a < 1" in capsys.readouterr().err  # the design's check
    assert main(["tune", "pid", "--storage", url]) == 2
    assert "--trials" in capsys.readouterr().err


def test_discretisation_warning_silenced_in_evaluation():
    with warnings.catch_warnings():
        warnings.simplefilter("error", DiscretizationWarning)
        ev = make_evaluator(fast_config())
        assert math.isfinite(ev.evaluate({"a": 0.5, "N": 5, "Np": 60, "r_w": 1.0, "dt": 0.1})
                             .objectives["iae"])  # fmt: skip


def test_mrac_controller_of_a_trial_uses_the_reference_model():
    ev = make_evaluator(StudyConfig("mrac"))
    c = ev.make_controller({"gamma_1": 0.1, "gamma_2": 0.02, "t_s": 10.0, "rho": 0.8,
                            "gamma_0": 0.2, "dt": 0.1})  # fmt: skip
    ref = reference_model(10.0, 0.8)
    assert isinstance(c, MRAC) and c.reference == ref
    assert c.Gamma.tolist() == [0.1, 0.02, 0.2]


def test_an_mrac_trial_whose_load_never_reaches_the_set_point_is_infeasible():
    """Issue 17: an MRAC trial that tracks its slow reference model but never brings the
    load to the set-point within the run must not enter the Pareto front."""
    from pavedesign.metrics import SETTLING_BAND, reference_gap

    ev = make_evaluator(StudyConfig("mrac", duration_s=40.0))
    base = {"gamma_1": 0.05, "gamma_2": 0.01, "t_s": 20.0, "rho": 1.0, "gamma_0": 0.2, "dt": 0.1}
    ok = ev.evaluate(base)
    assert ok.constraints["reach"] <= 0 and ok.info["reference_gap"] <= SETTLING_BAND
    # a reference model of t_s = 200 s: the load is still far from 4 t after 40 s
    slow = ev.evaluate({**base, "t_s": 200.0})
    assert slow.constraints["reach"] > 0 and not ev_feasible(slow)
    assert "reach" in ev.constraint_names
    # the gap by hand: a run that stops halfway is 0.5 steps away
    r, half = np.array([0.5, 4.0, 4.0]), np.array([0.5, 1.5, 2.25])
    assert reference_gap(r, half) == pytest.approx(0.5)  # (4 - 2.25) / 3.5, exact in binary
    # the worst of the runs; a run with no finite sample never reaches (capped at 10 steps)
    assert reference_gap(np.stack([r, r]), np.stack([half, [np.nan] * 3])) == 10.0


def test_pareto_plot_is_scaled_to_the_feasible_points_with_readable_labels():
    """Issue 17: an infeasible point far out must not squash the front into a blob, and
    the labels of nearby front points must not overlap."""
    import matplotlib.pyplot as plt

    from pavedesign.tuning.plots import plot_pareto_front

    pts = [(1.0, 3.0), (1.001, 2.999), (1.002, 2.998), (2.0, 1.0), (900.0, 800.0)]
    study = _synthetic_study(pts, [-1.0, -1.0, -1.0, -1.0, 0.5])
    fig = plot_pareto_front(study)
    ax = fig.axes[0]
    assert ax.get_xlim()[1] < 3.0 and ax.get_ylim()[1] < 4.0  # the feasible points set them
    assert ax.get_xlim()[0] < 1.0 and ax.get_ylim()[0] < 1.0
    texts = [a for a in ax.texts if a.get_text().isdigit()]
    assert len(texts) == 4  # every front point labelled
    fig.canvas.draw()
    boxes = [a.get_window_extent() for a in texts]
    for k, b in enumerate(boxes):
        for c in boxes[k + 1 :]:
            assert not b.overlaps(c), "front labels overlap"
    plt.close(fig)


def test_stability_map_draws_only_the_trials_of_its_reference_model():
    import matplotlib.pyplot as plt

    from pavedesign.analysis import StabilityMap
    from pavedesign.tuning.plots import plot_stability_region

    study = optuna.create_study(directions=["minimize", "minimize"])
    study.set_user_attr("pavedesign_config", StudyConfig("mrac").to_dict())
    study.set_user_attr("constraint_names", ["instability"])
    dist = {k: optuna.distributions.FloatDistribution(1e-3, 100.0) for k in
            ("gamma_1", "gamma_2", "t_s", "rho", "gamma_0", "dt")}  # fmt: skip
    for t_s in (20.0, 20.0, 5.0):
        params = {"gamma_1": 0.05, "gamma_2": 0.01, "t_s": t_s, "rho": 1.0, "gamma_0": 0.2,
                  "dt": 0.1}  # fmt: skip
        study.add_trial(optuna.trial.create_trial(
            params=params, distributions=dist, values=[1.0, 1.0],
            constraints={"instability": -1.0},
        ))  # fmt: skip
    g = np.array([0.01, 0.1])
    smap = StabilityMap(g, g, np.ones((2, 2), bool), np.zeros((2, 2)), np.zeros((2, 2)),
                        np.zeros((2, 2)), 0.05, 10.0, "mrac", "step")  # fmt: skip
    at = {"t_s": 20.0, "rho": 1.0, "gamma_0": 0.2, "dt": 0.1}
    ax = plot_stability_region(smap, study, at=at).axes[0]
    drawn = [ln for ln in ax.get_lines() if ln.get_label() == "trial, feasible"]
    assert len(drawn) == 1 and len(drawn[0].get_xdata()) == 2  # the t_s = 5 s trial is not
    labels = ax.get_legend_handles_labels()[1]
    assert "1 trials with another reference model (not shown)" in labels
    plt.close(ax.figure)


def test_map_agrees_with_the_trials_of_notebook_06(tmp_path):
    """Notebook 06's MRAC study: the map at each trial's own (gamma_1, gamma_2) (same
    model, dt = 0.1 s, gamma_0, scenario, tol and window as the evaluator) classifies it
    as the trial's instability constraint does.  The contradictions issue 19 saw came
    from the 4 x 4 grid's nearest node (e.g. gamma_1 = 1.19 between the nodes 0.5 and 5),
    not from a different model, dt or criterion; the plot now draws nodes, not cells."""
    from pavedesign.tuning.results import is_feasible, map_at_trials, stability_region

    space = MRACSpace(
        gamma_1=FloatRange(0.005, 5.0, log=True),
        gamma_2=FloatRange(0.001, 1.0, log=True),
        t_s=20.0,
        rho=1.0,
    )
    # A 3 x 3 grid, not the notebook's TPE: on a stored study each worker's sampler seed
    # mixes in the host and process id (tuning.study._seed), so 8 TPE trials may all land on
    # one side (CI of stop 21 drew 8 stable ones).  The grid's nine points are the same on
    # every machine and Optuna release, and (0.158, *) is stable while gamma_1 = 0.005 or 5
    # is not, so both sides are sampled.
    cfg = StudyConfig("mrac", space=space, sampler="grid", grid_points=3)
    res = run_study(cfg, 9, storage=f"sqlite:///{tmp_path / 'm.db'}", study_name="m",
                    progress=False)  # fmt: skip
    trials = res.study.get_trials(deepcopy=False)
    verdicts = map_at_trials(res.study)
    assert set(verdicts) == {t.number for t in trials}
    feasible = {t.number: is_feasible(t) for t in trials}
    assert verdicts == feasible
    assert sum(feasible.values()) == 3  # gamma_1 = 0.158 with each gamma_2 (see above)
    # the grid of the notebook's figure uses the same settings as the trials
    node = stability_region(res.study, points=2)
    assert node.window_s == cfg.window_s and node.tol == cfg.tol and node.scenario == "step"


def test_a_legacy_trial_is_judged_by_its_stored_constraints():
    """A trial of a study run by an earlier pavedesign on Optuna < 5.1 has no
    FrozenTrial.constraints, only the user attribute "constraints" (a list): it is judged
    by that list, not taken as feasible for want of constraints; a trial with
    set_constraint's values is judged by those."""
    from pavedesign.tuning.results import is_feasible, trial_constraints

    dist = {"a": optuna.distributions.FloatDistribution(0.0, 0.9)}

    def trial(**user_attrs):
        return optuna.trial.create_trial(
            params={"a": 0.5}, distributions=dist, values=[1.0], user_attrs=user_attrs
        )

    infeasible = trial(constraints=[0.25, -1.0])  # voltage violated by 0.25 V
    feasible = trial(constraints=[-0.5, -1.0])
    names = ("voltage", "instability")
    assert trial_constraints(infeasible, names) == {"voltage": 0.25, "instability": -1.0}
    assert trial_constraints(infeasible) == {"c0": 0.25, "c1": -1.0}
    assert not is_feasible(infeasible) and is_feasible(feasible)
    assert trial_constraints(trial()) == {} and is_feasible(trial())  # none stored at all
    study = optuna.create_study()
    study.enqueue_trial({"a": 0.5})

    def objective(t):
        t.suggest_float("a", 0.0, 0.9)
        t.set_constraint("voltage", 0.1)
        return 1.0

    study.optimize(objective, n_trials=1)
    (current,) = study.trials
    assert trial_constraints(current) == {"voltage": 0.1} and not is_feasible(current)


def test_jobs_beyond_the_cpu_count_are_refused(tmp_path):
    from pavedesign.cli import main
    from pavedesign.tuning.study import cpu_count

    n = cpu_count()
    with pytest.raises(SettingsError, match=f"jobs = {n + 1} is more than the {n} CPUs"):
        run_study(fast_config(), 2, storage=f"sqlite:///{tmp_path / 'j.db'}", jobs=n + 1,
                  progress=False)  # fmt: skip
    assert not (tmp_path / "j.db").exists()  # refused before the storage is opened
    assert main(["tune", "dmpc", "--trials", "2", "--jobs", str(n + 1), "--storage",
                 f"sqlite:///{tmp_path / 'j.db'}"]) == 2  # fmt: skip


def _children(pid: int) -> set[int]:
    """The live (not zombie) processes whose parent is ``pid`` (from /proc)."""
    out = set()
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid and fields[0] != "Z":
            out.add(int(stat.parent.name))
    return out


def _alive(pids: set[int]) -> set[int]:
    """The processes of ``pids`` that still run (a zombie does not)."""
    left = set()
    for pid in pids:
        try:
            state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
        except OSError:
            continue
        if state != "Z":
            left.add(pid)
    return left


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads /proc (Linux)")
@pytest.mark.parametrize("sig", ["SIGINT", "SIGTERM", "SIGKILL"])
def test_a_stopped_parent_leaves_no_worker_and_no_running_trial(tmp_path, sig):
    """--jobs 2, the signal to the parent alone, in the middle of the study: SIGINT and
    SIGTERM stop the workers, mark their running trials FAIL, print the summary so far and
    exit 130 / 143 with one line; after SIGKILL the workers see their parent gone and stop
    too. No worker process is left, no trial RUNNING."""
    import signal

    url = f"sqlite:///{tmp_path / 'sig.db'}"
    cmd = [sys.executable, "-m", "pavedesign.cli", "tune", "dmpc", "--trials", "1000",
           "--jobs", "2", "--storage", url, "--duration", "15", "--space", "dt=0.1",
           "--no-progress", "--map-points", "0"]  # fmt: skip
    # output to files, not pipes: a full pipe would block a writer that must stop
    out_f, err_f = (open(tmp_path / n, "w+", encoding="utf-8") for n in ("out", "err"))  # noqa: SIM115
    proc = subprocess.Popen(cmd, cwd=tmp_path, stdout=out_f, stderr=err_f, text=True)
    storage = make_storage(url, heartbeat_interval=None)
    try:
        deadline = time.monotonic() + 240
        while time.monotonic() < deadline and proc.poll() is None:  # two complete trials
            try:
                study = optuna.load_study(study_name="dmpc", storage=storage)
                if len(study.get_trials(states=(TrialState.COMPLETE,))) >= 2:
                    break
            except KeyError:
                pass
            time.sleep(0.2)
        workers = _children(proc.pid) - {proc.pid}
        assert len(workers) >= 2, workers  # the two spawned workers (and a resource tracker)
        proc.send_signal(getattr(signal, sig))
        proc.wait(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        out_f.close()
        err_f.close()
    out, err = ((tmp_path / n).read_text(encoding="utf-8") for n in ("out", "err"))
    deadline = time.monotonic() + 30  # after SIGKILL each worker notices within a second
    while _alive(workers) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert not _alive(workers), (sig, _alive(workers), err)
    study = optuna.load_study(study_name="dmpc", storage=storage)
    assert not study.get_trials(states=(TrialState.RUNNING,)), sig
    if sig == "SIGKILL":
        assert proc.returncode == -signal.SIGKILL
        return
    assert proc.returncode == {"SIGINT": 130, "SIGTERM": 143}[sig], (out, err)
    assert "Traceback" not in err, err
    done = len(study.get_trials(states=(TrialState.COMPLETE,)))
    assert err.strip().endswith(
        f"pavedesign tune: interrupted by {sig}: {done} of 1000 trials done; the running "
        "trials were marked FAIL; run the same command again to continue"
    ), err
    assert f"study 'dmpc': {len(study.trials)} trials" in out  # the summary so far
    assert not (tmp_path / "tuning_dmpc").exists()  # no empty output directory left
