"""Helpers of the kill tests (tests/test_tuning.py on SQLite,
tests/test_tuning_distributed.py on PostgreSQL): catch a worker inside a trial, and check
what the study holds after the kill."""

from __future__ import annotations

import time
from datetime import datetime

import optuna
from optuna.trial import TrialState


def wait_for_running_trial(
    proc,
    storage,
    study_name,
    *,
    worker=None,
    names=None,
    min_complete=2,
    fresh_s=0.5,
    timeout=120,
):
    """The trial ``proc`` is evaluating, once ``min_complete`` trials are complete: fully
    sampled (every parameter of ``names`` suggested; default: those of the first complete
    trial) and started less than ``fresh_s`` ago, so that a kill lands inside its
    evaluation (the workers' evaluators sleep 1-2 s after evaluating).
    ``worker``: only trials of that ``host:pid``.
    ``None`` when ``proc`` ended or ``timeout`` s passed first."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and proc.poll() is None:
        try:
            study = optuna.load_study(study_name=study_name, storage=storage)
        except KeyError:
            time.sleep(0.1)
            continue
        trials = study.get_trials(deepcopy=False)
        done = [t for t in trials if t.state == TrialState.COMPLETE]
        wanted = set(names) if names is not None else set(done[0].params) if done else None
        fresh = [
            t
            for t in trials
            if t.state == TrialState.RUNNING
            and "worker" in t.user_attrs
            and (worker is None or t.user_attrs["worker"] == worker)
            and set(t.params) == wanted
            and (datetime.now() - t.datetime_start).total_seconds() < fresh_s
        ]
        if len(done) >= min_complete and fresh:
            return fresh[0]
        time.sleep(0.05)
    return None


def assert_killed_trial_retried_once(study, killed_number, target):
    """Exactly ``target`` complete trials; the killed one FAIL and re-run once, with the
    same parameters, by a complete trial; no parameters run twice by way of a retry."""
    complete = study.get_trials(states=(TrialState.COMPLETE,))
    assert len(complete) == target
    killed = study.trials[killed_number]
    assert killed.state == TrialState.FAIL
    retries = [t for t in study.trials if t.system_attrs.get("failed_trial") == killed_number]
    assert len(retries) == 1 and retries[0].state == TrialState.COMPLETE
    assert retries[0].params == killed.params  # the interrupted trial ran again
    # none counted twice: each complete trial re-runs at most one interrupted trial, and no
    # interrupted trial is re-run by two complete ones
    origins = [t.system_attrs["failed_trial"] for t in complete if "failed_trial" in t.system_attrs]
    assert len(origins) == len(set(origins)) and killed_number not in {t.number for t in complete}
    # what is neither complete nor the killed trial is a surplus trial, stopped unsampled
    for t in study.trials:
        if t.state not in (TrialState.COMPLETE,) and t.number != killed_number:
            assert t.state == TrialState.PRUNED and not t.params and "surplus" in t.user_attrs
    assert not study.get_trials(states=(TrialState.RUNNING, TrialState.WAITING))


class DieInEvaluation:
    """Test only: an evaluator whose process dies (exit 3) inside its first evaluation,
    as a worker killed by the machine would; it pickles, for ``run_study(jobs=K)``."""

    def __init__(self, inner):
        self.controller = inner.controller
        self.objectives = inner.objectives
        self.constraint_names = inner.constraint_names

    def evaluate(self, params):
        import os

        os._exit(3)
