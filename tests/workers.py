"""Helpers of the kill tests (tests/test_tuning.py on SQLite,
tests/test_tuning_distributed.py on PostgreSQL): catch a worker inside a trial, and check
what the study holds after the kill."""

from __future__ import annotations

import time

import optuna
from optuna.trial import TrialState

#: The slow evaluator of the kill tests, as source for a worker script: after each
#: evaluation it writes ``<script>.evaluating`` (the trial's parameters), sleeps, and removes
#: it, so that a test kills the worker while the file exists: inside a trial, whatever the
#: machine's load (no guess at how long sampling or a poll takes).
SLOW_EVALUATOR = """
import json, time
from pathlib import Path

MARK = Path(__file__).with_suffix(".evaluating")

class Slow:  # test only: the kill lands inside this sleep
    def __init__(self, inner, sleep_s):
        self.inner = inner
        self.sleep_s = sleep_s
        self.controller = inner.controller
        self.objectives = inner.objectives
        self.constraint_names = inner.constraint_names
    def evaluate(self, params):
        out = self.inner.evaluate(params)
        MARK.write_text(json.dumps(dict(params), sort_keys=True), encoding="utf-8")
        time.sleep(self.sleep_s)
        MARK.unlink()
        return out
"""


def kill_inside_a_trial(proc, script, storage, study_name, *, min_complete=0, timeout=240):
    """SIGKILL ``proc`` (running ``script``, built on :data:`SLOW_EVALUATOR`) while it sleeps
    inside a trial, once the study holds ``min_complete`` complete trials; return the trial
    it left RUNNING (``None`` when ``proc`` ended or ``timeout`` s passed first)."""
    import json
    import signal
    import socket
    from pathlib import Path

    mark = Path(script).with_suffix(".evaluating")
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and proc.poll() is None:
        if mark.exists():
            try:
                study = optuna.load_study(study_name=study_name, storage=storage)
                done = len(study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)))
            except KeyError:
                done = -1
            if done >= min_complete and mark.exists():
                try:
                    params = json.loads(mark.read_text(encoding="utf-8"))
                except (OSError, ValueError):  # removed or half written just now: next round
                    continue
                proc.send_signal(signal.SIGKILL)
                proc.wait(timeout=60)
                worker = f"{socket.gethostname()}:{proc.pid}"
                study = optuna.load_study(study_name=study_name, storage=storage)
                left = [
                    t for t in study.get_trials(deepcopy=False, states=(TrialState.RUNNING,))
                    if t.user_attrs.get("worker") == worker
                ]  # fmt: skip
                assert len(left) == 1, f"the killed worker left {len(left)} running trials"
                # the trial it was evaluating: its searched parameters are those the
                # evaluator received (which also holds the space's fixed ones); JSON keeps
                # floats exactly (repr round trip) and ints as ints
                searched = left[0].params
                assert {k: params[k] for k in searched} == searched, (searched, params)
                return left[0]
        time.sleep(0.02)
    return None


def assert_killed_trial_retried_once(study, killed_number, target, workers):
    """Between ``target`` and ``target + workers - 1`` complete trials; the killed one FAIL
    and re-run once, with the same parameters, by a complete trial; no parameters run twice
    by way of a retry; nothing pruned, running or waiting; the trials beyond the target
    reported (:func:`assert_surplus_reported`)."""
    complete = study.get_trials(states=(TrialState.COMPLETE,))
    assert target <= len(complete) <= target + workers - 1, (len(complete), target, workers)
    killed = study.trials[killed_number]
    assert killed.state == TrialState.FAIL
    retries = [t for t in study.trials if t.system_attrs.get("failed_trial") == killed_number]
    assert len(retries) == 1 and retries[0].state == TrialState.COMPLETE
    assert retries[0].params == killed.params  # the interrupted trial ran again
    # none counted twice: each complete trial re-runs at most one interrupted trial, and no
    # interrupted trial is re-run by two complete ones
    origins = [t.system_attrs["failed_trial"] for t in complete if "failed_trial" in t.system_attrs]
    assert len(origins) == len(set(origins)) and killed_number not in {t.number for t in complete}
    # every trial but the killed one completed: none lost, none pruned or left running
    assert {t.number for t in study.trials} == {t.number for t in complete} | {killed_number}
    assert_surplus_reported(study, target)


def assert_surplus_reported(study, target):
    """The complete trials beyond ``target`` are named by the count line of the summary and
    marked in the CSV's ``surplus`` column; no other trial is."""
    from pavedesign.tuning.results import beyond_target, count_text, trial_rows

    n_complete = len(study.get_trials(states=(TrialState.COMPLETE,)))
    last, beyond = beyond_target(study, target)
    assert last is not None and len(beyond) == n_complete - target
    text = count_text(study, target)
    assert text.startswith(f"{n_complete} complete: the target of {target}"), text
    if beyond:
        numbers = ", ".join(str(t.number) for t in beyond)
        assert f"{numbers}) that other workers were running when trial {last.number}" in text
    marked = {r["number"] for r in trial_rows(study) if r["surplus"]}
    assert marked == {t.number for t in beyond}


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
