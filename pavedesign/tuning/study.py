"""Optuna studies: storage, samplers, workers, resumption after a kill.

Storage
    Any SQLAlchemy URL (:func:`make_storage`); the default is the embedded SQLite
    file ``sqlite:///tuning.db`` (:data:`DEFAULT_STORAGE`).  Several workers -- the
    ``jobs`` processes of :func:`run_study`, or ``pavedesign tune`` started on several
    machines against one PostgreSQL/MySQL URL -- share one study by name
    (``load_if_exists``).

Constraints
    Each trial stores its constraint values (``c <= 0`` feasible) in the user
    attribute ``"constraints"``; the constraint-aware samplers (TPE, NSGA-II) read them
    through ``constraints_func`` (:class:`StoredConstraints`), and the CSV, the Pareto
    front and the plots read the same attribute, whatever the sampler.

Resumption
    A killed worker leaves its trial ``RUNNING``.  Two mechanisms fail such a trial
    and re-enqueue its parameters as a ``WAITING`` trial (Optuna's
    ``RetryHeartbeatStaleTrialCallback``, which records ``failed_trial`` and
    ``retry_history`` in the new trial's system attributes), which the next worker
    runs before sampling anything new:

    1. every trial records its worker ``host:pid`` (user attribute ``"worker"``); at
       start a worker fails the ``RUNNING`` trials of *dead* processes on its own host
       at once (:func:`recover_interrupted_trials`);
    2. for workers on other machines, Optuna's heartbeat (``heartbeat_interval``,
       ``grace_period``): a trial whose heartbeat is older than the grace period is
       failed and retried by any live worker.

    The number of trials asked for is stored in the study (``target_trials``), so
    ``run_study(..., resume=True)`` (``pavedesign tune ... --resume``) runs exactly the
    trials a killed run still owed; finished trials are never repeated and an
    interrupted one is run again, so no trial is lost.  Trials that failed because of
    a design error (:class:`~pavedesign.errors.PavedesignError`, recorded in the user
    attribute ``"error"``) count as done; interrupted ones do not.
"""

from __future__ import annotations

import math
import multiprocessing
import os
import socket
import time
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, cast

from ..errors import PavedesignError, SettingsError
from ._optuna import FrozenTrial, TrialState, optuna
from .config import DEFAULT_STORAGE, StudyConfig
from .evaluate import make_evaluator

try:  # Optuna >= 4.9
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
    "recover_interrupted_trials",
    "run_study",
    "run_worker",
]

#: Seconds between two heartbeats of a running trial.
DEFAULT_HEARTBEAT_S = 10
#: Seconds without heartbeat after which another worker fails and retries a trial.
DEFAULT_GRACE_S = 30
#: How often an interrupted trial is re-run at most.
MAX_RETRY = 3
_HAS_SET_CONSTRAINT = hasattr(optuna.trial.Trial, "set_constraint")
_CONFIG_KEY = "pavedesign_config"
_TARGET_KEY = "target_trials"
_CONSTRAINTS_KEY = "constraint_names"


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
        engine_kwargs["connect_args"] = {"timeout": 120}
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
            return optuna.storages.RDBStorage(url, engine_kwargs=engine_kwargs, **kwargs)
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


def _interrupted_numbers(trials: Sequence[FrozenTrial]) -> set[int]:
    return {int(n) for t in trials for n in t.system_attrs.get("retry_history", [])}


def count_done(study: optuna.Study) -> int:
    """Finished trials that count towards the target: complete, or failed by a design
    error -- not the interrupted ones, whose retry counts instead."""
    trials = study.get_trials(deepcopy=False)
    retried = _interrupted_numbers(trials)
    return sum(
        1
        for t in trials
        if t.state == TrialState.COMPLETE
        or (t.state == TrialState.FAIL and t.number not in retried)
    )


def _process_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    try:  # a killed child that was not reaped yet is a zombie: dead
        with open(f"/proc/{pid}/stat", encoding="ascii") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except (OSError, IndexError):
        return True


def recover_interrupted_trials(study: optuna.Study) -> list[int]:
    """Fail and re-enqueue the trials of dead workers (see the module docstring).

    Returns
    -------
    list of int
        Numbers of the trials that were failed and re-enqueued by this call
        (heartbeat-stale trials of other hosts included).
    """
    storage = study._storage
    host = socket.gethostname()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        retry = _RetryCallback(max_retry=MAX_RETRY)
    recovered = []
    for t in study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)):
        worker = str(t.user_attrs.get("worker", ""))
        w_host, _, w_pid = worker.rpartition(":")
        if w_host != host or not w_pid.isdigit() or int(w_pid) == os.getpid():
            continue
        if _process_alive(int(w_pid)):
            continue
        try:
            if not storage.set_trial_state_values(t._trial_id, state=TrialState.FAIL):
                continue
        except optuna.exceptions.UpdateFinishedTrialError:
            continue  # another worker got there first
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
            retry(study, storage.get_trial(t._trial_id))
        recovered.append(t.number)
    before = {t.number for t in study.get_trials(deepcopy=False, states=(TrialState.FAIL,))}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        optuna.storages.fail_stale_trials(study)
    after = {t.number for t in study.get_trials(deepcopy=False, states=(TrialState.FAIL,))}
    recovered.extend(sorted(after - before))
    return recovered


# --------------------------------------------------------------------------- objective
class TrialObjective:
    """The Optuna objective: suggest, evaluate, store constraints and figures.

    Parameters
    ----------
    config
        Study configuration (its search space suggests the parameters).
    evaluator
        An :class:`~pavedesign.tuning.evaluate.Evaluator`.
    """

    def __init__(self, config: StudyConfig, evaluator: Any) -> None:
        self.config = config
        self.evaluator = evaluator
        self.worker = _worker_id()

    def __call__(self, trial: optuna.Trial) -> tuple[float, ...]:
        trial.set_user_attr("worker", self.worker)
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
        trial.set_user_attr("constraints", cons)
        if _HAS_SET_CONSTRAINT:
            for cname, value in zip(self.evaluator.constraint_names, cons, strict=True):
                trial.set_constraint(cname, value)
        trial.set_user_attr("info", {k: v for k, v in info.items() if math.isfinite(v)})
        return values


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
    """Run ``n_trials`` trials of a study in this process (one worker).

    Parameters
    ----------
    config
        Study configuration.
    n_trials
        Trials to run (waiting, re-enqueued trials first).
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
        Number of trials this worker finished.
    """
    if not isinstance(storage, optuna.storages.BaseStorage):
        storage = make_storage(
            storage, heartbeat_interval=heartbeat_interval, grace_period=grace_period
        )
    evaluator = make_evaluator(config) if evaluator is None else evaluator
    names = tuple(evaluator.constraint_names)
    sampler = make_sampler(config, len(names), seed)
    study = open_study(config, storage, study_name, constraint_names=names, sampler=sampler)
    recover_interrupted_trials(study)
    finished = [0]

    def count(study: optuna.Study, trial: FrozenTrial) -> None:
        finished[0] += 1

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        study.optimize(
            TrialObjective(config, evaluator),
            n_trials=int(n_trials),
            catch=(PavedesignError,),
            callbacks=[count, *callbacks],
        )
    return finished[0]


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
        Trials done before the run, after it, and the target of the run.
    recovered
        Interrupted trials that were failed and re-enqueued at the start.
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
    recovered: tuple[int, ...] = ()
    elapsed_s: float = 0.0
    exit_codes: tuple[int, ...] = field(default_factory=tuple)

    @property
    def n_run(self) -> int:
        """Trials finished by this run."""
        return self.n_done - self.n_before

    @property
    def complete(self) -> bool:
        """Whether the study reached its target (a grid may end earlier: exhausted)."""
        return self.n_done >= self.target


def _split(n: int, jobs: int) -> list[int]:
    return [s for s in (n // jobs + (1 if i < n % jobs else 0) for i in range(jobs)) if s > 0]


def _seed(base: int | None, worker: int, done: int) -> int | None:
    # A resumed run must not replay the random sequence of the first one.
    return None if base is None else int(base) + 7919 * worker + done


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
    """Run a tuning study: ``n_trials`` more trials, or the rest of an interrupted run.

    Parameters
    ----------
    config
        What to tune and how (:class:`~pavedesign.tuning.config.StudyConfig`).
    n_trials
        Trials to add (required unless ``resume``).
    storage
        SQLAlchemy URL (default ``sqlite:///tuning.db``) or ``None`` (memory, one job).
    study_name
        Default: the controller's name.
    jobs
        Worker processes (``1``: this process).  Each loads the study from the storage
        and runs its share of the trials.
    resume
        Run the trials the last run still owed (its stored target), after failing and
        re-enqueuing the trials it left running.
    progress
        Show a progress bar (tqdm, on stderr).
    evaluator
        Custom evaluator (default from ``config``); with ``jobs > 1`` it must pickle.
    heartbeat_interval, grace_period
        See :func:`make_storage`.

    Returns
    -------
    TuningResult

    Raises
    ------
    SettingsError
        For bad arguments, a study with other settings, nothing to resume, or a worker
        process that ended abnormally (its trial is retried by ``resume=True``).
    """
    from tqdm import tqdm

    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
        raise SettingsError(f"jobs = {jobs!r} must be an integer >= 1 (worker processes)")
    if not resume and (
        n_trials is None
        or isinstance(n_trials, bool)
        or not isinstance(n_trials, int)
        or n_trials < 1
    ):
        raise SettingsError(f"n_trials = {n_trials!r} must be an integer >= 1")
    if storage is None and jobs > 1:
        raise SettingsError("an in-memory study cannot be shared by jobs > 1; give a storage URL")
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
        recovered = tuple(recover_interrupted_trials(study))
        done = count_done(study)
        if resume:
            target = study.user_attrs.get(_TARGET_KEY)
            if target is None:
                raise SettingsError(
                    f"study {name!r} has no interrupted run to resume; give n_trials"
                )
            target = int(target) + (0 if n_trials is None else int(n_trials))
        else:
            target = done + int(cast(int, n_trials))  # an int >= 1: checked above
        study.set_user_attr(_TARGET_KEY, int(target))
        todo = max(int(target) - done, 0)
        shares = _split(todo, jobs)
        bar = tqdm(total=todo, desc=f"tune {config.controller}", unit="trial", disable=not progress)

        def tick(study: optuna.Study, trial: FrozenTrial) -> None:
            bar.update(1)

        if len(shares) == 1 or (shares and storage is None):
            run_worker(
                config,
                sum(shares),
                store,
                name,
                seed=_seed(config.seed, 0, done),
                evaluator=ev,
                callbacks=[tick],
            )
        elif shares:
            ctx = multiprocessing.get_context("spawn")
            procs = [
                ctx.Process(
                    target=_worker_main,
                    args=(
                        config,
                        share,
                        storage,
                        name,
                        _seed(config.seed, i, done),
                        evaluator,
                        heartbeat_interval,
                        grace_period,
                    ),
                    daemon=False,
                )
                for i, share in enumerate(shares)
            ]
            for p in procs:
                p.start()
            try:
                while any(p.is_alive() for p in procs):
                    time.sleep(0.5)
                    bar.n = min(max(count_done(study) - done, 0), todo)
                    bar.refresh()
            except BaseException:
                for p in procs:
                    p.terminate()
                raise
            finally:
                for p in procs:
                    p.join()
            exit_codes = [int(p.exitcode or 0) for p in procs]
        study = optuna.load_study(study_name=name, storage=store)
        n_done = count_done(study)
        bar.n = min(max(n_done - done, 0), todo)
        bar.close()
    finally:
        optuna.logging.set_verbosity(verbosity)
    if any(code != 0 for code in exit_codes):
        recover_interrupted_trials(study)
        raise SettingsError(
            f"worker processes ended with exit codes {exit_codes} (see their messages above); "
            f"{n_done} of {target} trials are done. Run again with --resume "
            "(run_study(..., resume=True)) to finish them; interrupted trials are retried"
        )
    return TuningResult(
        study=study,
        config=config,
        storage=storage if isinstance(storage, str) or storage is None else None,
        n_before=done,
        n_done=n_done,
        target=int(target),
        recovered=recovered,
        elapsed_s=time.perf_counter() - t0,
        exit_codes=tuple(exit_codes),
    )
