"""Optuna studies: storage, samplers, workers, the shared target, killed workers.

Storage
    Any SQLAlchemy URL (:func:`make_storage`); the default is the embedded SQLite
    file ``sqlite:///tuning.db`` (:data:`DEFAULT_STORAGE`).  Several workers -- the
    ``jobs`` processes of :func:`run_study`, or ``pavedesign tune`` started on several
    machines against one PostgreSQL URL (``postgresql+psycopg://user:pw@host/db``, driver
    from ``pip install "pavedesign[postgres]"``) -- share one study by name
    (``load_if_exists``); each of them runs :meth:`optuna.study.Study.optimize`.

Constraints
    Each trial stores its constraint values (``c <= 0`` feasible) in the user
    attribute ``"constraints"``; the constraint-aware samplers (TPE, NSGA-II) read them
    through ``constraints_func`` (:class:`StoredConstraints`), and the CSV, the Pareto
    front and the plots read the same attribute, whatever the sampler.

The target
    ``n_trials`` is the study's *total*: the number of ``COMPLETE`` trials, shared by
    every worker that joins, whatever machine it runs on.  Each worker stops through
    Optuna's :class:`optuna.study.MaxTrialsCallback` (``states=(COMPLETE,)``) once the
    study holds that many; a worker that finds it reached runs nothing.  The same call
    with a larger ``n_trials`` extends the study to the new total.  The largest target
    given so far is stored with the study (user attribute ``"target_trials"``), which
    ``resume=True`` (``pavedesign tune ... --resume``) runs to.

    ``MaxTrialsCallback`` only stops a worker after its trial; workers that started a
    trial meanwhile would overshoot.  So that a study ends with exactly ``n_trials``
    complete trials, a trial first checks that the trials ahead of it -- complete ones,
    trials waiting to be retried, and running ones with a smaller number -- leave room
    for it (:class:`TrialObjective`).  If they do not, it waits while only running trials
    stand in the way (one of them may be killed: the heartbeat then fails it and its
    retry takes its place), and otherwise ends ``PRUNED`` at once, before any parameter
    is sampled, with the reason in the user attribute ``"surplus"``.  Pruned trials do
    not count towards the target.  A trial the heartbeat has just failed keeps its place
    until its retry is enqueued (:data:`RETRY_ENQUEUE_WINDOW_S`).

Killed workers
    Optuna's heartbeat: every running trial records one every ``heartbeat_interval`` s;
    a trial whose last heartbeat is older than ``grace_period`` s is failed by
    :func:`optuna.storages.fail_stale_trials` (Optuna calls it before each trial of a
    worker; :func:`run_study` and a waiting trial call it too) and re-enqueued with the
    same parameters by ``RetryFailedTrialCallback`` (``RetryHeartbeatStaleTrialCallback``
    since Optuna 4.9; at most :data:`MAX_RETRY` times; the retry records
    ``failed_trial`` and ``retry_history`` in its system attributes), which the next
    worker runs before sampling anything new.  The failed trial does not count; its
    retry does, once.  Trials that failed because of a design error
    (:class:`~pavedesign.errors.PavedesignError`, message in the user attribute
    ``"error"``) do not count either; a worker gives up (:class:`SettingsError`) when
    the study holds as many of them as its target (at least 10).  A worker *process* that ends
    abnormally is a :class:`~pavedesign.errors.TuningError`.
"""

from __future__ import annotations

import datetime
import math
import multiprocessing
import os
import socket
import time
import warnings
import zlib
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import sqlalchemy.exc

from ..errors import PavedesignError, SettingsError, TuningError
from ._optuna import FrozenTrial, TrialState, optuna
from .config import DEFAULT_GRACE_S, DEFAULT_HEARTBEAT_S, DEFAULT_STORAGE, StudyConfig
from .evaluate import make_evaluator

try:  # Optuna >= 4.9: RetryFailedTrialCallback renamed, the storage argument too
    from optuna.storages import RetryHeartbeatStaleTrialCallback as _RetryCallback

    _CALLBACK_KW = "heartbeat_stale_trial_callback"
except ImportError:  # pragma: no cover - Optuna 3.6 - 4.8
    from optuna.storages import RetryFailedTrialCallback as _RetryCallback

    _CALLBACK_KW = "failed_trial_callback"

__all__ = [
    "DEFAULT_STORAGE",
    "StoredConstraints",
    "TrialObjective",
    "TuningResult",
    "count_done",
    "load_config",
    "make_sampler",
    "make_storage",
    "open_study",
    "run_study",
    "run_worker",
]

#: How often an interrupted trial is re-run at most.
MAX_RETRY = 3

#: Seconds a SQLite storage waits for the write lock when several processes share it.
SQLITE_TIMEOUT_S = 120

_HAS_SET_CONSTRAINT = hasattr(optuna.trial.Trial, "set_constraint")
_CONFIG_KEY = "pavedesign_config"
_TARGET_KEY = "target_trials"
_CONSTRAINTS_KEY = "constraint_names"
#: Attempts at opening a storage whose tables other workers are creating at that moment.
_SCHEMA_ATTEMPTS = 5


def _worker_id() -> str:
    return f"{socket.gethostname()}:{os.getpid()}"


# --------------------------------------------------------------------------- storage
def make_storage(
    url: str | None = DEFAULT_STORAGE,
    *,
    heartbeat_interval: int | None = DEFAULT_HEARTBEAT_S,
    grace_period: int | None = DEFAULT_GRACE_S,
) -> optuna.storages.BaseStorage:
    """Open an Optuna storage by SQLAlchemy URL (``None``: in memory, one process).

    Parameters
    ----------
    url
        ``sqlite:///tuning.db`` (default), ``postgresql://user:pw@host/db``, ... or
        ``None`` for :class:`optuna.storages.InMemoryStorage`.
    heartbeat_interval, grace_period
        Heartbeat of running trials (s, integers; ``None`` disables it).

    Returns
    -------
    optuna.storages.BaseStorage

    Raises
    ------
    SettingsError
        For a URL SQLAlchemy cannot open.
    """
    if url is None:
        return optuna.storages.InMemoryStorage()
    if not isinstance(url, str) or "://" not in url:
        raise SettingsError(
            f"storage = {url!r} is not an SQLAlchemy URL; use e.g. {DEFAULT_STORAGE!r} or "
            "'postgresql://user:password@host/db'"
        )
    for name, v in (("heartbeat_interval", heartbeat_interval), ("grace_period", grace_period)):
        if v is not None and (isinstance(v, bool) or not isinstance(v, int) or v < 1):
            raise SettingsError(f"{name} = {v!r} must be a whole number of seconds >= 1 or None")
    engine_kwargs: dict[str, Any] = {}
    memory = url.startswith("sqlite") and (":memory:" in url or url.rstrip("/") == "sqlite:")
    if url.startswith("sqlite"):
        # Several processes write one SQLite file: wait for the lock instead of failing.
        engine_kwargs["connect_args"] = {"timeout": SQLITE_TIMEOUT_S}
    kwargs: dict[str, Any] = {}
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
            if heartbeat_interval is not None and not memory:
                kwargs = {
                    "heartbeat_interval": heartbeat_interval,
                    "grace_period": grace_period,
                    _CALLBACK_KW: _RetryCallback(max_retry=MAX_RETRY),
                }
            for attempt in range(_SCHEMA_ATTEMPTS):
                try:
                    return optuna.storages.RDBStorage(url, engine_kwargs=engine_kwargs, **kwargs)
                except (sqlalchemy.exc.IntegrityError, sqlalchemy.exc.ProgrammingError):
                    # Workers started at once on an empty PostgreSQL database all create
                    # Optuna's tables; all but one fail on "already exists".  The tables
                    # are there after the winner's commit: open the storage again.
                    if attempt == _SCHEMA_ATTEMPTS - 1:
                        raise
                    time.sleep(0.5 * (attempt + 1))
            raise AssertionError("unreachable: the last attempt returns or raises")
    except Exception as e:  # SQLAlchemy ArgumentError, OperationalError, missing driver ...
        raise SettingsError(
            f"cannot open storage {url!r}: {type(e).__name__}: {e}. Use an SQLAlchemy URL such "
            f"as {DEFAULT_STORAGE!r} (file in the working directory) or "
            "'postgresql://user:password@host/db' with its driver installed"
        ) from e


def _storage_url(storage: Any) -> str | None:
    return getattr(storage, "url", None)


# --------------------------------------------------------------------------- samplers
class StoredConstraints:
    """``constraints_func`` of the samplers: the trial's user attribute ``"constraints"``.

    Parameters
    ----------
    n
        Number of constraints (a trial without them counts as infeasible).
    """

    def __init__(self, n: int) -> None:
        self.n = int(n)

    def __call__(self, trial: FrozenTrial) -> list[float]:
        values = trial.user_attrs.get("constraints")
        if not isinstance(values, list) or len(values) != self.n:
            return [1.0] * self.n
        return [float(v) for v in values]


def make_sampler(
    config: StudyConfig, n_constraints: int, seed: int | None = None
) -> optuna.samplers.BaseSampler:
    """The sampler of ``config.sampler``, constraint-aware where Optuna allows it.

    ``tpe``: :class:`optuna.samplers.TPESampler` (multivariate, constant liar for
    parallel workers, ``constraints_func``); ``nsga2``:
    :class:`optuna.samplers.NSGAIISampler` with ``constraints_func``; ``random``;
    ``grid``: :class:`optuna.samplers.GridSampler` over
    :meth:`~pavedesign.tuning.spaces.SearchSpace.grid` (the study stops when the grid
    is exhausted).
    """
    # Optuna >= 5 reads the constraints set by Trial.set_constraint (TrialObjective does);
    # older versions need constraints_func.
    cons = None if _HAS_SET_CONSTRAINT else StoredConstraints(n_constraints)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        if config.sampler == "tpe":
            return optuna.samplers.TPESampler(
                seed=seed, multivariate=True, constant_liar=True, constraints_func=cons
            )
        if config.sampler == "nsga2":
            return optuna.samplers.NSGAIISampler(
                seed=seed, population_size=config.population_size, constraints_func=cons
            )
        if config.sampler == "random":
            return optuna.samplers.RandomSampler(seed=seed)
        return optuna.samplers.GridSampler(config.search_space.grid(config.grid_points), seed=seed)


# --------------------------------------------------------------------------- studies
def open_study(
    config: StudyConfig,
    storage: optuna.storages.BaseStorage,
    study_name: str | None = None,
    *,
    constraint_names: Sequence[str] = (),
    sampler: optuna.samplers.BaseSampler | None = None,
) -> optuna.Study:
    """Create the study, or load it and check that it holds comparable trials.

    Raises
    ------
    SettingsError
        When the stored study was run with other evaluation settings (controller,
        objectives, scenario, plant set ...) or another search (space, sampler): their
        trials would not be comparable; use another ``study_name``.
    """
    name = study_name or config.controller
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        study = optuna.create_study(
            storage=storage,
            study_name=name,
            directions=config.directions,
            sampler=sampler,
            load_if_exists=True,
        )
    stored = study.user_attrs.get(_CONFIG_KEY)
    if stored is None:
        study.set_user_attr(_CONFIG_KEY, config.to_dict())
        study.set_user_attr(_CONSTRAINTS_KEY, list(constraint_names))
    else:
        diff = config.mismatch(stored)
        if diff:
            raise SettingsError(
                f"study {name!r} in {_storage_url(storage) or 'memory'} was run with other "
                f"settings ({'; '.join(diff)}); its trials would not be comparable. Use the "
                "same settings, --resume to continue with the stored ones, or start a new "
                "study with --study NAME"
            )
    if [d.name for d in study.directions] != ["MINIMIZE"] * len(config.objectives):
        raise SettingsError(
            f"study {name!r} has directions {[d.name for d in study.directions]}, not one "
            f"'minimize' per objective {list(config.objectives)}; use a new --study NAME"
        )
    return study


def load_config(storage: optuna.storages.BaseStorage, study_name: str) -> StudyConfig:
    """The configuration stored with a study (for ``--resume``).

    Raises
    ------
    SettingsError
        When the study does not exist or was not created by pavedesign.
    """
    try:
        study = optuna.load_study(study_name=study_name, storage=storage)
    except KeyError as e:
        names = optuna.get_all_study_names(storage)
        raise SettingsError(
            f"no study {study_name!r} in {_storage_url(storage)}; studies there: {names}"
        ) from e
    stored = study.user_attrs.get(_CONFIG_KEY)
    if stored is None:
        raise SettingsError(f"study {study_name!r} was not created by pavedesign tune")
    return StudyConfig.from_dict(stored)


def count_done(study: optuna.Study) -> int:
    """Trials that count towards the target: the ``COMPLETE`` ones (what
    :class:`optuna.study.MaxTrialsCallback` counts).  Interrupted trials (``FAIL``, their
    retry counts instead), design errors (``FAIL``) and surplus trials (``PRUNED``) do not."""
    return len(study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)))


def _fail_stale_trials(study: optuna.Study) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        optuna.storages.fail_stale_trials(study)


# --------------------------------------------------------------------------- objective
class TrialObjective:
    """The Optuna objective: admit, suggest, evaluate, store constraints and figures.

    Parameters
    ----------
    config
        Study configuration (its search space suggests the parameters).
    evaluator
        An :class:`~pavedesign.tuning.evaluate.Evaluator`.
    target
        The study's target of complete trials; ``None``: no admission check (every trial
        is evaluated, e.g. when the caller runs ``study.optimize(n_trials=...)`` itself).
    poll_s
        Seconds between two looks at the study while a trial waits for running ones;
        ``None`` when the storage has no heartbeat (a killed worker's trial would never
        end, so a trial does not wait for running ones but ends as surplus).
    """

    def __init__(
        self,
        config: StudyConfig,
        evaluator: Any,
        target: int | None = None,
        poll_s: float | None = 1.0,
    ) -> None:
        self.config = config
        self.evaluator = evaluator
        self.target = None if target is None else int(target)
        self.poll_s = None if poll_s is None else float(poll_s)
        self.worker = _worker_id()

    def admit(self, trial: optuna.Trial) -> bool:
        """Whether this trial has a place below the target (see the module docstring).

        Trials ahead of it: the complete ones, those waiting to be retried, and the running
        ones that are admitted or came first (retries before new trials, then by number).
        While only running trials stand in the way it waits, failing stale ones
        (:func:`optuna.storages.fail_stale_trials`); otherwise it records the reason in
        the user attribute ``"surplus"`` and returns ``False``.
        """
        if self.target is None:
            return True
        study = trial.study
        retry = False  # set from the stored copy of this trial in the loop below

        def ahead(t: FrozenTrial) -> bool:
            # A running trial stands ahead when it is evaluating (admitted), or when it came
            # first: for a retry, a retry with a smaller number; for a new trial, any trial
            # with a smaller number or any retry.  Retries go first, so a killed trial is
            # re-run even when new trials wait for the last places (no deadlock: a retry
            # never waits for a new trial that is itself waiting).
            if t.state != TrialState.RUNNING or t.number == trial.number:
                return False
            if t.user_attrs.get("admitted"):
                return True
            t_retry = "failed_trial" in t.system_attrs
            if retry:
                return t_retry and t.number < trial.number
            return t_retry or t.number < trial.number

        while True:
            trials = study.get_trials(deepcopy=False)
            retry = any(
                t.number == trial.number and "failed_trial" in t.system_attrs for t in trials
            )
            complete = sum(t.state == TrialState.COMPLETE for t in trials)
            waiting = sum(t.state == TrialState.WAITING for t in trials)
            # a trial the heartbeat failed a moment ago whose retry is not enqueued yet
            # keeps its place as a running one would (see _awaits_retry)
            running = sum(ahead(t) for t in trials) + _awaiting_retry(trials)
            if complete >= self.target:
                reason = f"the study reached its target of {self.target} complete trials"
            elif complete + waiting + running < self.target:
                trial.set_user_attr("admitted", True)
                return True
            elif waiting:
                reason = f"{waiting} waiting (retried) trial(s) take the last places"
            elif self.poll_s is not None:
                time.sleep(self.poll_s)
                _fail_stale_trials(study)
                continue
            else:
                reason = "running trials of other workers take the last places (no heartbeat)"
                study.stop()
            trial.set_user_attr("surplus", reason)
            return False

    def __call__(self, trial: optuna.Trial) -> tuple[float, ...]:
        trial.set_user_attr("worker", self.worker)
        if not self.admit(trial):
            raise optuna.TrialPruned(trial.user_attrs["surplus"])
        params = self.config.search_space.suggest(trial)
        try:
            ev = self.evaluator.evaluate(params)
            values = tuple(float(ev.objectives[o]) for o in self.config.objectives)
            cons = [float(ev.constraints[c]) for c in self.evaluator.constraint_names]
            info = {k: float(v) for k, v in ev.info.items()}
            bad = [
                k
                for k, v in [
                    *zip(self.config.objectives, values, strict=True),
                    *ev.constraints.items(),
                ]
                if not math.isfinite(float(v))
            ]
            if bad:
                raise SettingsError(f"the evaluation of {params} gave non-finite {bad}")
        except PavedesignError as e:
            trial.set_user_attr("error", f"{type(e).__name__}: {e}")
            raise
        except BaseException as e:  # a bug, Ctrl-C ...: Optuna fails the trial, no retry
            trial.set_user_attr("aborted", type(e).__name__)
            raise
        trial.set_user_attr("constraints", cons)
        if _HAS_SET_CONSTRAINT:
            for cname, value in zip(self.evaluator.constraint_names, cons, strict=True):
                trial.set_constraint(cname, value)
        trial.set_user_attr("info", {k: v for k, v in info.items() if math.isfinite(v)})
        return values


#: Seconds a trial failed by the heartbeat keeps its place while its retry is not yet
#: enqueued.  :func:`optuna.storages.fail_stale_trials` first sets the trial ``FAIL`` and
#: only then enqueues its retry (a few storage round trips later): in between, a new trial
#: would see a free place, take it, and leave the retry to be pruned as surplus (the
#: PostgreSQL kill test caught it in CI).  A retry that never comes (the failing worker
#: died in those milliseconds) frees the place after this many seconds.
RETRY_ENQUEUE_WINDOW_S = 30.0


def _awaiting_retry(trials: Sequence[FrozenTrial]) -> int:
    """How many admitted trials failed by the heartbeat have no retry enqueued yet.

    A trial the heartbeat failed is ``FAIL`` without the ``"error"`` (design error) and
    ``"aborted"`` (exception in the worker) user attributes; its retry, once enqueued,
    lists its number in ``retry_history``.  Trials beyond :data:`MAX_RETRY` get no retry,
    and one failed more than :data:`RETRY_ENQUEUE_WINDOW_S` ago no longer waits for it.
    """
    retried = {n for t in trials for n in t.system_attrs.get("retry_history") or ()}
    now = datetime.datetime.now()  # Optuna's datetime_complete: naive local time
    return sum(
        t.state == TrialState.FAIL
        and bool(t.user_attrs.get("admitted"))
        and "error" not in t.user_attrs
        and "aborted" not in t.user_attrs
        and t.number not in retried
        and len(t.system_attrs.get("retry_history") or ()) < MAX_RETRY
        and t.datetime_complete is not None
        and (now - t.datetime_complete).total_seconds() < RETRY_ENQUEUE_WINDOW_S
        for t in trials
    )


class _DesignErrorLimit:
    """Stop a worker once the study holds ``n`` trials failed by a design error."""

    def __init__(self, n: int) -> None:
        self.n = int(n)
        self.last: str | None = None

    def __call__(self, study: optuna.Study, trial: FrozenTrial) -> None:
        if trial.state != TrialState.FAIL or "error" not in trial.user_attrs:
            return
        failed = study.get_trials(deepcopy=False, states=(TrialState.FAIL,))
        if sum("error" in t.user_attrs for t in failed) >= self.n:
            self.last = str(trial.user_attrs["error"])
            study.stop()


# --------------------------------------------------------------------------- workers
def run_worker(
    config: StudyConfig,
    n_trials: int,
    storage: str | None | optuna.storages.BaseStorage = DEFAULT_STORAGE,
    study_name: str | None = None,
    *,
    seed: int | None = None,
    evaluator: Any = None,
    heartbeat_interval: int | None = DEFAULT_HEARTBEAT_S,
    grace_period: int | None = DEFAULT_GRACE_S,
    callbacks: Sequence[Callable[[optuna.Study, FrozenTrial], None]] = (),
) -> int:
    """Run one worker of a study in this process, until it holds ``n_trials`` complete trials.

    :meth:`optuna.study.Study.optimize` with :class:`optuna.study.MaxTrialsCallback`
    (``states=(COMPLETE,)``); waiting (retried) trials run first.  Other workers, in other
    processes or on other machines, may run on the same study at the same time.

    Parameters
    ----------
    config
        Study configuration.
    n_trials
        The study's target: complete trials in total, counting those of every worker.
    storage
        URL, ``None`` (memory) or an open storage.
    study_name
        Default ``config.controller``.
    seed
        Sampler seed of this worker.
    evaluator
        Default :func:`~pavedesign.tuning.evaluate.make_evaluator` of ``config``.
    heartbeat_interval, grace_period
        See :func:`make_storage`.
    callbacks
        Optuna callbacks after each trial.

    Returns
    -------
    int
        Number of trials this worker completed (0 when the target was already reached).

    Raises
    ------
    SettingsError
        When the study holds as many trials failed by a design error as its target (at
        least 10): the search space proposes designs that cannot be built.
    """
    if isinstance(n_trials, bool) or not isinstance(n_trials, int) or n_trials < 1:
        raise SettingsError(f"n_trials = {n_trials!r} must be an integer >= 1 (total target)")
    if not isinstance(storage, optuna.storages.BaseStorage):
        storage = make_storage(
            storage, heartbeat_interval=heartbeat_interval, grace_period=grace_period
        )
    evaluator = make_evaluator(config) if evaluator is None else evaluator
    names = tuple(evaluator.constraint_names)
    sampler = make_sampler(config, len(names), seed)
    study = open_study(config, storage, study_name, constraint_names=names, sampler=sampler)
    if count_done(study) >= n_trials:
        return 0
    heartbeat = getattr(storage, "get_heartbeat_interval", lambda: None)()  # RDBStorage's
    # a waiting trial looks at the study twice a second: running trials end at that pace
    poll_s = None if heartbeat is None else 0.5
    completed = [0]

    def count(study: optuna.Study, trial: FrozenTrial) -> None:
        completed[0] += trial.state == TrialState.COMPLETE

    limit = _DesignErrorLimit(max(n_trials, 10))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        study.optimize(
            TrialObjective(config, evaluator, target=n_trials, poll_s=poll_s),
            n_trials=None,
            catch=(PavedesignError,),
            callbacks=[
                optuna.study.MaxTrialsCallback(n_trials, states=(TrialState.COMPLETE,)),
                count,
                limit,
                *callbacks,
            ],
        )
    if limit.last is not None:
        raise SettingsError(
            f"study {study.study_name!r}: {limit.n} trials failed on a design error (the "
            f"last: {limit.last}); narrow the search space with --space NAME=SPEC"
        )
    return completed[0]


def _worker_main(
    config: StudyConfig,
    n_trials: int,
    url: str,
    study_name: str,
    seed: int | None,
    evaluator: Any,
    heartbeat_interval: int | None,
    grace_period: int | None,
) -> None:
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    run_worker(
        config,
        n_trials,
        url,
        study_name,
        seed=seed,
        evaluator=evaluator,
        heartbeat_interval=heartbeat_interval,
        grace_period=grace_period,
    )


@dataclass(frozen=True)
class TuningResult:
    """What :func:`run_study` did.

    Attributes
    ----------
    study
        The Optuna study (reloaded after the workers finished).
    config
        Its configuration.
    storage
        Storage URL (``None``: in memory).
    n_before, n_done, target
        Complete trials before the run and after it, and the study's target.
    retried
        ``(interrupted, retry)`` trial numbers of the whole study: trials failed by
        the heartbeat and the trials that re-ran their parameters.
    elapsed_s
        Wall-clock time of the run (s).
    exit_codes
        Exit code of each worker process (empty when run in this process).
    """

    study: optuna.Study
    config: StudyConfig
    storage: str | None
    n_before: int
    n_done: int
    target: int
    retried: tuple[tuple[int, int], ...] = ()
    elapsed_s: float = 0.0
    exit_codes: tuple[int, ...] = field(default_factory=tuple)

    @property
    def n_run(self) -> int:
        """Complete trials added by this run (by every worker of the study meanwhile)."""
        return self.n_done - self.n_before

    @property
    def complete(self) -> bool:
        """Whether the study reached its target (a grid may end earlier: exhausted)."""
        return self.n_done >= self.target

    @property
    def reached_before(self) -> bool:
        """Whether the target was reached before the run started (nothing was run)."""
        return self.n_before >= self.target


def _retried(study: optuna.Study) -> tuple[tuple[int, int], ...]:
    pairs = []
    for t in study.get_trials(deepcopy=False):
        history = t.system_attrs.get("retry_history") or []
        if history:
            pairs.append((int(history[-1]), t.number))
    return tuple(sorted(pairs))


def _seed(base: int | None, worker: int, done: int, shared: bool) -> int | None:
    # A second run must not replay the random sequence of the first one, and workers
    # started at once on several machines (each worker 0 of its command) must not
    # propose the same trials: on a shared storage the host and process id are mixed in.
    if base is None:
        return None
    salt = zlib.crc32(_worker_id().encode()) if shared else 0
    return (int(base) + 7919 * worker + done + salt) % 2**32


def _check_run_arguments(
    n_trials: int | None, *, jobs: int, resume: bool, storage: str | None
) -> None:
    """Raise :class:`SettingsError` for the arguments :func:`run_study` cannot run."""
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
        raise SettingsError(f"jobs = {jobs!r} must be an integer >= 1 (worker processes)")
    if n_trials is not None and (
        isinstance(n_trials, bool) or not isinstance(n_trials, int) or n_trials < 1
    ):
        raise SettingsError(f"n_trials = {n_trials!r} must be an integer >= 1 (total target)")
    if n_trials is None and not resume:
        raise SettingsError("n_trials is missing: give the study's target of complete trials")
    if storage is None and jobs > 1:
        raise SettingsError("an in-memory study cannot be shared by jobs > 1; give a storage URL")


def _study_target(study: optuna.Study, n_trials: int | None) -> int:
    """The study's target of complete trials: ``n_trials``, or the stored one to resume;
    a larger target than the stored one is stored."""
    stored = study.user_attrs.get(_TARGET_KEY)
    if n_trials is None:
        if stored is None:
            raise SettingsError(
                f"study {study.study_name!r} has no stored target to resume; give n_trials "
                "(--trials N)"
            )
        target = int(stored)
    else:
        target = int(n_trials)
    if stored is None or target > int(stored):
        study.set_user_attr(_TARGET_KEY, target)
    return target


def _run_processes(worker_args: list[tuple], poll: Callable[[], None]) -> list[int]:
    """Run :func:`_worker_main` once per argument tuple in spawned processes, calling
    ``poll`` every 0.5 s until all have ended (all are terminated if this is
    interrupted); their exit codes."""
    ctx = multiprocessing.get_context("spawn")
    procs = [ctx.Process(target=_worker_main, args=args, daemon=False) for args in worker_args]
    for p in procs:
        p.start()
    try:
        while any(p.is_alive() for p in procs):
            time.sleep(0.5)
            poll()
    except BaseException:
        for p in procs:
            p.terminate()
        raise
    finally:
        for p in procs:
            p.join()
    return [int(p.exitcode or 0) for p in procs]


def run_study(
    config: StudyConfig,
    n_trials: int | None = None,
    *,
    storage: str | None = DEFAULT_STORAGE,
    study_name: str | None = None,
    jobs: int = 1,
    resume: bool = False,
    progress: bool = True,
    evaluator: Any = None,
    heartbeat_interval: int | None = DEFAULT_HEARTBEAT_S,
    grace_period: int | None = DEFAULT_GRACE_S,
) -> TuningResult:
    """Run a tuning study up to ``n_trials`` complete trials in total.

    ``n_trials`` is the study's target, shared with every other worker on the same
    study (other calls, other machines): this call runs only what is missing, and nothing
    when the study already holds that many.  The same call with a larger ``n_trials``
    extends the study to the new total.

    Parameters
    ----------
    config
        What to tune and how (:class:`~pavedesign.tuning.config.StudyConfig`).
    n_trials
        The target: complete trials in total (required unless ``resume``).
    storage
        SQLAlchemy URL (default ``sqlite:///tuning.db``) or ``None`` (memory, one job).
    study_name
        Default: the controller's name.
    jobs
        Worker processes (``1``: this process).  Each loads the study from the storage
        and runs :meth:`optuna.study.Study.optimize` until the target is reached.
    resume
        Without ``n_trials``: run to the target stored with the study (the largest one
        given so far).
    progress
        Show a progress bar of the complete trials (tqdm, on stderr).
    evaluator
        Custom evaluator (default from ``config``); with ``jobs > 1`` it must pickle.
    heartbeat_interval, grace_period
        See :func:`make_storage`: a trial left running by a killed worker is failed and
        retried once its heartbeat is ``grace_period`` s old.

    Returns
    -------
    TuningResult

    Raises
    ------
    SettingsError
        For bad arguments, a study with other settings, or no stored target to resume.
    TuningError
        When a worker process ended abnormally (its trial is retried by the next worker:
        run the same command again).
    """
    from tqdm import tqdm

    _check_run_arguments(n_trials, jobs=jobs, resume=resume, storage=storage)
    t0 = time.perf_counter()
    name = study_name or config.controller
    verbosity = optuna.logging.get_verbosity()
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    exit_codes: list[int] = []
    try:
        store = make_storage(
            storage, heartbeat_interval=heartbeat_interval, grace_period=grace_period
        )
        ev = make_evaluator(config) if evaluator is None else evaluator
        names = tuple(ev.constraint_names)
        study = open_study(config, store, name, constraint_names=names)
        target = _study_target(study, n_trials)
        done = count_done(study)
        if done < target:
            _fail_stale_trials(study)
            bar = tqdm(
                total=target, initial=done, desc=f"tune {config.controller}", unit="trial",
                disable=not progress,
            )  # fmt: skip

            def show(study: optuna.Study, trial: FrozenTrial) -> None:
                bar.n = min(count_done(study), target)
                bar.refresh()

            if jobs == 1:
                seed = _seed(config.seed, 0, done, storage is not None)
                run_worker(config, target, store, name, seed=seed, evaluator=ev, callbacks=[show])
            else:
                worker_args = [
                    (config, target, storage, name, _seed(config.seed, i, done, False),
                     evaluator, heartbeat_interval, grace_period)
                    for i in range(jobs)
                ]  # fmt: skip
                exit_codes = _run_processes(worker_args, lambda: show(study, None))  # type: ignore[arg-type]
            study = optuna.load_study(study_name=name, storage=store)
            show(study, None)  # type: ignore[arg-type]
            bar.close()
        n_done = count_done(study)
    finally:
        optuna.logging.set_verbosity(verbosity)
    if any(code != 0 for code in exit_codes):
        raise TuningError(
            f"worker processes of study {name!r} ended with exit codes {exit_codes} (see "
            f"their messages above); {n_done} of {target} trials are complete. Run the same "
            "command again to finish them: the trial of a killed worker is retried once its "
            f"heartbeat is {grace_period} s old"
        )
    return TuningResult(
        study=study,
        config=config,
        storage=storage if isinstance(storage, str) or storage is None else None,
        n_before=done,
        n_done=n_done,
        target=target,
        retried=_retried(study),
        elapsed_s=time.perf_counter() - t0,
        exit_codes=tuple(exit_codes),
    )
