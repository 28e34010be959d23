"""Optuna studies: storage, sampler, workers on one shared target, killed workers retried.

Every worker -- a ``jobs`` process of :func:`run_study`, or ``pavedesign tune`` on another
machine against the same storage URL -- runs :meth:`optuna.study.Study.optimize` on one
study (``load_if_exists``).  The objective sets the constraints with
:meth:`optuna.trial.Trial.set_constraint` (``c <= 0`` feasible), which the samplers and
``study.best_trials`` read.  ``n_trials`` is the study's target of complete trials:
:class:`optuna.study.MaxTrialsCallback` stops each worker after the trial with which it
sees the target reached, so the trials other workers were running then complete too (at
most ``workers - 1`` beyond the target; :func:`~pavedesign.tuning.results.count_text` says
which).  Killed workers: Optuna's heartbeat, :func:`optuna.storages.fail_stale_trials` and
:class:`optuna.storages.RetryHeartbeatStaleTrialCallback` re-run their trials; a worker
*process* that ends abnormally is a :class:`~pavedesign.errors.TuningError`.  The whole
story, with the user attributes each trial records: ``docs/tuning.md``.
"""

from __future__ import annotations

import contextlib
import math
import multiprocessing
import os
import re
import signal
import socket
import sys
import threading
import time
import urllib.parse
import warnings
import zlib
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any

import sqlalchemy.exc

from ..checks import check_positive_int
from ..errors import PavedesignError, SettingsError, TuningError
from ._optuna import FrozenTrial, TrialState, optuna
from .config import DEFAULT_GRACE_S, DEFAULT_HEARTBEAT_S, DEFAULT_STORAGE, StudyConfig
from .evaluate import make_evaluator

__all__ = [
    "DEFAULT_STORAGE",
    "DONE_STATES",
    "MAX_RETRY",
    "SQLITE_TIMEOUT_S",
    "StudyInterrupted",
    "TrialObjective",
    "TuningResult",
    "constraint_names",
    "count_done",
    "load_config",
    "make_sampler",
    "make_storage",
    "masked_url",
    "open_study",
    "retry_history",
    "run_study",
    "run_worker",
    "stored_target",
    "study_config",
]

#: How often an interrupted trial is re-run at most.
MAX_RETRY = 3

#: Seconds a SQLite storage waits for the write lock when several processes share it.
SQLITE_TIMEOUT_S = 120

#: The trial states that count towards a study's target (:class:`optuna.study.MaxTrialsCallback`):
#: the objective never prunes, so only a legacy study holds ``PRUNED`` trials.
DONE_STATES: tuple[TrialState, ...] = (TrialState.COMPLETE, TrialState.PRUNED)

_CONFIG_KEY = "pavedesign_config"
_TARGET_KEY = "target_trials"
_CONSTRAINTS_KEY = "constraint_names"
_Retry = optuna.storages.RetryHeartbeatStaleTrialCallback
#: Attempts at opening a storage whose tables other workers are creating at that moment.
_SCHEMA_ATTEMPTS = 5


def _worker_id() -> str:
    return f"{socket.gethostname()}:{os.getpid()}"


@contextlib.contextmanager
def _quiet() -> Iterator[None]:
    """Optuna's mechanisms used here without their ``ExperimentalWarning``."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        yield


def retry_history(trial: FrozenTrial) -> list[int]:
    """:meth:`optuna.storages.RetryHeartbeatStaleTrialCallback.retry_history` (without its
    ``ExperimentalWarning``): the trials a retry re-runs, the first failed one first; empty
    for a trial that is not a retry."""
    with _quiet():
        return list(_Retry.retry_history(trial))


# --------------------------------------------------------------------------- storage
_PASSWORD = re.compile(r"^([\w+.-]+://[^:/@]*:)(.*)@")


def masked_url(url: str | None) -> str | None:
    """``url`` with its password, if any, replaced by ``***``: how a storage URL is shown
    in every message, in ``--json`` and in the summary."""
    return None if url is None else _PASSWORD.sub(r"\1***@", url, count=1)


def _hide_password(text: str, url: str) -> str:
    """``text`` (a driver's message about ``url``) with the URL's password masked."""
    m = _PASSWORD.match(url)
    for secret in {m.group(2), urllib.parse.unquote(m.group(2))} if m else ():
        if secret:
            text = text.replace(secret, "***")
    return text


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
        ``sqlite:///tuning.db`` (default), ``postgresql+psycopg://user:pw@host/db``, ...
        or ``None`` for :class:`optuna.storages.InMemoryStorage`.
    heartbeat_interval, grace_period
        Heartbeat of running trials (s, integers; ``None`` disables it), with
        :class:`optuna.storages.RetryHeartbeatStaleTrialCallback`.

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
    shown = masked_url(url)
    for name, v in (("heartbeat_interval", heartbeat_interval), ("grace_period", grace_period)):
        if v is not None:
            check_positive_int(name, v, what="seconds, or None")
    sqlite = url.startswith("sqlite")
    memory = sqlite and (":memory:" in url or url.rstrip("/") == "sqlite:")
    # several processes write one SQLite file: wait for the lock instead of failing
    engine = {"connect_args": {"timeout": SQLITE_TIMEOUT_S}} if sqlite else {}
    try:
        with _quiet():
            beat: dict[str, Any] = {}
            if heartbeat_interval is not None and not memory:
                beat = {"heartbeat_interval": heartbeat_interval, "grace_period": grace_period,
                        "heartbeat_stale_trial_callback": _Retry(max_retry=MAX_RETRY)}  # fmt: skip
            for attempt in range(_SCHEMA_ATTEMPTS):
                try:
                    return optuna.storages.RDBStorage(url, engine_kwargs=engine, **beat)
                except (sqlalchemy.exc.IntegrityError, sqlalchemy.exc.ProgrammingError):
                    # workers started at once on an empty PostgreSQL database all create
                    # Optuna's tables and all but one fail on "already exists": try again
                    if attempt == _SCHEMA_ATTEMPTS - 1:
                        raise
                    time.sleep(0.5 * (attempt + 1))
            raise AssertionError("unreachable: the last attempt returns or raises")
    except Exception as e:  # SQLAlchemy ArgumentError, OperationalError, missing driver ...
        why = _hide_password(f"{type(e).__name__}: {e}", url)
        fix = (
            "Check the host, port, user and password, and that the server accepts this machine"
            if isinstance(e, sqlalchemy.exc.OperationalError)
            else f"Use an SQLAlchemy URL such as {DEFAULT_STORAGE!r} (file in the working "
            "directory) or 'postgresql://user:password@host/db' with its driver installed"
        )
        # from None: the driver's exception may hold the password in its text or arguments
        raise SettingsError(f"cannot open storage {shown!r}: {why}. {fix}") from None


def make_sampler(config: StudyConfig, seed: int | None = None) -> optuna.samplers.BaseSampler:
    """The sampler of ``config.sampler``.

    ``tpe``: :class:`optuna.samplers.TPESampler` (multivariate, constant liar for parallel
    workers); ``nsga2``: :class:`optuna.samplers.NSGAIISampler`; both read the constraints
    of :meth:`optuna.trial.Trial.set_constraint`.  ``random``; ``grid``:
    :class:`optuna.samplers.GridSampler` over ``config.search_space.grid(grid_points)``.
    """
    with _quiet():
        if config.sampler == "tpe":
            return optuna.samplers.TPESampler(seed=seed, multivariate=True, constant_liar=True)
        if config.sampler == "nsga2":
            return optuna.samplers.NSGAIISampler(seed=seed, population_size=config.population_size)
        if config.sampler == "random":
            return optuna.samplers.RandomSampler(seed=seed)
        return optuna.samplers.GridSampler(config.search_space.grid(config.grid_points), seed=seed)


# --------------------------------------------------------------------------- studies
def study_config(study: optuna.Study) -> StudyConfig:
    """The :class:`~pavedesign.tuning.config.StudyConfig` stored with a study.

    Raises
    ------
    SettingsError
        When the study was not created by pavedesign.
    """
    stored = study.user_attrs.get(_CONFIG_KEY)
    if stored is None:
        raise SettingsError(f"study {study.study_name!r} was not created by pavedesign tune")
    return StudyConfig.from_dict(stored)


def stored_target(study: optuna.Study) -> int | None:
    """The study's target of complete trials, as :func:`run_study` stored it (the largest
    given so far; ``None`` before the first run)."""
    stored = study.user_attrs.get(_TARGET_KEY)
    return None if stored is None else int(stored)


def constraint_names(study: optuna.Study) -> list[str]:
    """Names of the constraints of each trial (:attr:`FrozenTrial.constraints`), in order, as
    :func:`open_study` stored them."""
    return list(study.user_attrs.get(_CONSTRAINTS_KEY, []))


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
        objectives, scenario, plant set ...) or another search (space, sampler); use
        another ``study_name``.
    """
    name = study_name or config.controller
    study = optuna.create_study(storage=storage, study_name=name, directions=config.directions,
                                sampler=sampler, load_if_exists=True)  # fmt: skip
    stored = study.user_attrs.get(_CONFIG_KEY)
    if stored is None:
        study.set_user_attr(_CONFIG_KEY, config.to_dict())
        study.set_user_attr(_CONSTRAINTS_KEY, list(constraint_names))
    elif diff := config.mismatch(stored):
        where = masked_url(getattr(storage, "url", None)) or "memory"
        raise SettingsError(
            f"study {name!r} in {where} was run with other "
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
            f"no study {study_name!r} in {masked_url(getattr(storage, 'url', None))}; studies "
            f"there: {names}"
        ) from e
    return study_config(study)


def count_done(study: optuna.Study) -> int:
    """Trials that count towards the target: those in :data:`DONE_STATES`, as
    :class:`optuna.study.MaxTrialsCallback` counts them; interrupted trials (their retry
    counts instead) and design errors (``FAIL``) do not."""
    return len(study.get_trials(deepcopy=False, states=DONE_STATES))


def _fail_stale_trials(study: optuna.Study) -> None:
    with _quiet():
        optuna.storages.fail_stale_trials(study)


# --------------------------------------------------------------------------- signals
class StudyInterrupted(KeyboardInterrupt):
    """SIGINT or SIGTERM during :func:`run_study`: its workers are stopped and their running
    trials marked ``FAIL``.

    Attributes
    ----------
    signal
        ``"SIGINT"`` or ``"SIGTERM"``.
    exit_code
        ``128 +`` the signal number: 130 or 143.
    study
        The study as the workers left it (``None`` if it was not open yet).
    """

    def __init__(self, signum: int, study: optuna.Study | None = None) -> None:
        self.signal = signal.Signals(signum).name
        self.exit_code = 128 + int(signum)
        self.study = study
        super().__init__(self.signal)


class _SignalGate:
    """Where SIGINT and SIGTERM raise :class:`StudyInterrupted`: only inside
    :meth:`opened` (an evaluation, the parent's wait for its workers).

    Elsewhere -- in a storage call of Optuna or of this module -- a signal waits for the
    next :meth:`opened` (or the end of :func:`_signals_interrupt`), so that it never breaks
    a database transaction half way.
    """

    def __init__(self) -> None:
        self.closed = False
        self.pending: int | None = None

    def handler(self, signum: int, _frame: object) -> None:
        # the process is stopping: no warning with a traceback for the trial it fails
        optuna.logging.set_verbosity(optuna.logging.ERROR)
        if not self.closed:
            self.closed = True
            raise StudyInterrupted(signum)
        self.pending = self.pending or signum

    def raise_pending(self) -> None:
        """Raise the signal that came while the gate was closed, if one did."""
        if self.pending is not None:
            signum, self.pending = self.pending, None
            raise StudyInterrupted(signum)

    @contextlib.contextmanager
    def opened(self) -> Iterator[None]:
        """Let signals raise in this block (a waiting one at once)."""
        self.raise_pending()
        self.closed = False
        try:
            yield
        finally:
            self.closed = True


_GATE = _SignalGate()


@contextlib.contextmanager
def _signals_interrupt() -> Iterator[None]:
    """SIGINT and SIGTERM raise :class:`StudyInterrupted` inside :meth:`_SignalGate.opened`
    blocks, or at the end (installed in the main thread only)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = {s: signal.signal(s, _GATE.handler) for s in (signal.SIGINT, signal.SIGTERM)}
    _GATE.closed, _GATE.pending = True, None
    try:
        yield
    finally:
        for s, handler in old.items():
            signal.signal(s, handler)
        _GATE.closed = False
        _GATE.raise_pending()


# --------------------------------------------------------------------------- objective
class TrialObjective:
    """The Optuna objective: suggest, evaluate, set the constraints and figures.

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
            with _GATE.opened():  # SIGINT and SIGTERM stop a trial here (Optuna fails it)
                ev = self.evaluator.evaluate(params)
            values = tuple(float(ev.objectives[o]) for o in self.config.objectives)
            cons = {c: float(ev.constraints[c]) for c in self.evaluator.constraint_names}
            bad = [k for k, v in [*zip(self.config.objectives, values, strict=True),
                                  *cons.items()] if not math.isfinite(v)]  # fmt: skip
            if bad:
                raise SettingsError(f"the evaluation of {params} gave non-finite {bad}")
        except PavedesignError as e:
            trial.set_user_attr("error", f"{type(e).__name__}: {e}")
            raise
        except BaseException as e:  # a bug, Ctrl-C ...: Optuna fails the trial, no retry
            trial.set_user_attr("aborted", type(e).__name__)
            raise
        for name, value in cons.items():
            trial.set_constraint(name, value)
        info = {k: float(v) for k, v in ev.info.items()}
        trial.set_user_attr("info", {k: v for k, v in info.items() if math.isfinite(v)})
        return values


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
) -> None:
    """One worker of a study in this process, until it holds ``n_trials`` complete trials.

    :meth:`optuna.study.Study.optimize` with :class:`optuna.study.MaxTrialsCallback`
    (``states=DONE_STATES``) and :class:`TrialObjective`: the worker stops after the trial
    with which it sees the target reached, so a study with ``W`` workers ends with
    ``n_trials`` to ``n_trials + W - 1`` complete trials (the trials other workers were
    running when the target was reached complete too).  Other workers, in other processes
    or on other machines, may run on the same study at the same time.  The arguments are
    those of :func:`run_study`, with ``storage`` also an open storage, the sampler ``seed``
    of this worker and Optuna ``callbacks`` after each trial.

    Raises
    ------
    SettingsError
        When the study holds as many trials failed by a design error as its target (at
        least 10): the search space proposes designs that cannot be built.
    """
    check_positive_int("n_trials", n_trials, what="total target")
    if not isinstance(storage, optuna.storages.BaseStorage):
        storage = make_storage(
            storage, heartbeat_interval=heartbeat_interval, grace_period=grace_period
        )
    evaluator = make_evaluator(config) if evaluator is None else evaluator
    study = open_study(config, storage, study_name, sampler=make_sampler(config, seed),
                       constraint_names=tuple(evaluator.constraint_names))  # fmt: skip
    if count_done(study) >= n_trials:
        return
    limit = _DesignErrorLimit(max(n_trials, 10))
    study.optimize(
        TrialObjective(config, evaluator),
        catch=(PavedesignError,),
        callbacks=[optuna.study.MaxTrialsCallback(n_trials, states=DONE_STATES), limit,
                   *callbacks],
    )  # fmt: skip
    if limit.last is not None:
        raise SettingsError(
            f"study {study.study_name!r}: {limit.n} trials failed on a design error (the "
            f"last: {limit.last}); narrow the search space with --space NAME=SPEC"
        )


def _watch_parent(parent: int) -> None:
    """SIGTERM to this process once its parent ``parent`` is gone (a killed parent)."""
    while os.getppid() == parent:
        time.sleep(0.5)
    os.kill(os.getpid(), signal.SIGTERM)


def _worker_main(
    config: StudyConfig, n_trials: int, url: str, study_name: str, kw: dict, parent: int
) -> None:
    """A worker process: :func:`run_worker`; SIGINT, SIGTERM or the parent's death fail its
    running trial and end it with exit code 130 or 143, without a traceback."""
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    threading.Thread(target=_watch_parent, args=(parent,), daemon=True).start()
    try:
        with _signals_interrupt():
            run_worker(config, n_trials, url, study_name, **kw)
    except StudyInterrupted as e:
        sys.exit(e.exit_code)


def _fail_running(store: optuna.storages.BaseStorage, name: str, workers: list[str]) -> Any:
    """Mark the trials the ``workers`` left ``RUNNING`` as ``FAIL``; the study."""
    study = optuna.load_study(study_name=name, storage=store)
    for t in study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)):
        if t.user_attrs.get("worker") in workers:
            study.tell(t.number, state=TrialState.FAIL, skip_if_finished=True)
    return study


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
    ran
        Trials this run's own workers completed (:attr:`n_run` counts every worker's).
    """

    study: optuna.Study
    config: StudyConfig
    storage: str | None
    n_before: int
    n_done: int
    target: int
    retried: tuple[tuple[int, int], ...] = ()
    elapsed_s: float = 0.0
    exit_codes: tuple[int, ...] = ()
    ran: int = 0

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
    pairs = ((retry_history(t), t.number) for t in study.get_trials(deepcopy=False))
    return tuple(sorted((int(h[-1]), n) for h, n in pairs if h))


def _seed(base: int | None, worker: int, done: int, shared: bool) -> int | None:
    # A second run must not replay the random sequence of the first one, and workers
    # started at once on several machines (each worker 0 of its command) must not
    # propose the same trials: on a shared storage the host and process id are mixed in.
    if base is None:
        return None
    salt = zlib.crc32(_worker_id().encode()) if shared else 0
    return (int(base) + 7919 * worker + done + salt) % 2**32


def cpu_count() -> int:
    """The CPUs this process may run on: the upper bound of ``jobs``."""
    if hasattr(os, "sched_getaffinity"):
        return len(os.sched_getaffinity(0))
    return os.cpu_count() or 1


def _check_run_arguments(
    n_trials: int | None, *, jobs: int, resume: bool, storage: str | None
) -> None:
    """Raise :class:`SettingsError` for the arguments :func:`run_study` cannot run."""
    check_positive_int("jobs", jobs, what="worker processes")
    if jobs > cpu_count():
        raise SettingsError(
            f"jobs = {jobs} is more than the {cpu_count()} CPUs this process may use; give "
            f"--jobs {cpu_count()} or fewer (more machines: the same command on each)"
        )
    if n_trials is not None:
        check_positive_int("n_trials", n_trials, what="total target")
    elif not resume:
        raise SettingsError("n_trials is missing: give the study's target of complete trials")
    if storage is None and jobs > 1:
        raise SettingsError("an in-memory study cannot be shared by jobs > 1; give a storage URL")


def _study_target(study: optuna.Study, n_trials: int | None) -> int:
    """The study's target of complete trials: ``n_trials``, or the stored one to resume;
    a larger target than the stored one is stored."""
    stored = stored_target(study)
    if n_trials is None:
        if stored is None:
            raise SettingsError(
                f"study {study.study_name!r} has no stored target to resume; give n_trials "
                "(--trials N)"
            )
        n_trials = stored
    target = int(n_trials)
    if stored is None or target > stored:
        study.set_user_attr(_TARGET_KEY, target)
    return target


#: Seconds a worker process is given to stop after SIGTERM before it is killed.
WORKER_STOP_S = 20.0


def _run_processes(
    worker_args: list[tuple], poll: Callable[[], None], workers: list[str]
) -> list[int]:
    """Run :func:`_worker_main` once per argument tuple in spawned processes, calling
    ``poll`` every 0.5 s until all have ended (if this is interrupted, all get SIGTERM, and
    SIGKILL after :data:`WORKER_STOP_S`); their exit codes.  Their worker ids are appended
    to ``workers``."""
    ctx = multiprocessing.get_context("spawn")
    parent = os.getpid()
    procs = [ctx.Process(target=_worker_main, args=(*args, parent)) for args in worker_args]
    try:
        for p in procs:
            p.start()
            workers.append(f"{socket.gethostname()}:{p.pid}")
        while any(p.is_alive() for p in procs):
            with _GATE.opened():  # SIGINT and SIGTERM stop the workers while this waits
                time.sleep(0.5)
            poll()
    except BaseException:
        for p in procs:
            p.terminate()
        raise
    finally:
        for p in procs:
            if p.pid is not None:
                p.join(timeout=WORKER_STOP_S)
                if p.is_alive():  # it did not stop on SIGTERM within the time: SIGKILL
                    p.kill()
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

    ``n_trials`` is the study's target, shared with every other worker on the study (other
    calls, other machines): this call runs only what is missing (nothing when the study
    holds that many); a larger ``n_trials`` extends the study.

    Parameters
    ----------
    config
        What to tune and how (:class:`~pavedesign.tuning.config.StudyConfig`).
    n_trials, resume
        The target of complete trials; without it, ``resume`` runs to the target stored
        with the study (the largest one given so far).
    storage, study_name
        SQLAlchemy URL (default ``sqlite:///tuning.db``) or ``None`` (memory, one job);
        default name: the controller's.
    jobs, progress
        Worker processes (``1``: this process; at most :func:`cpu_count`), each a
        :func:`run_worker` that ends when this process does; a progress bar of the
        complete trials (tqdm, on stderr).
    evaluator
        Custom evaluator (default from ``config``); with ``jobs > 1`` it must pickle.
    heartbeat_interval, grace_period
        See :func:`make_storage`: a killed worker's trial is failed and retried once its
        heartbeat is ``grace_period`` s old.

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
    StudyInterrupted
        On SIGINT or SIGTERM (a :class:`KeyboardInterrupt`): the worker processes are
        stopped and the trials they left running marked ``FAIL``.
    """
    _check_run_arguments(n_trials, jobs=jobs, resume=resume, storage=storage)
    t0 = time.perf_counter()
    name = study_name or config.controller
    verbosity = optuna.logging.get_verbosity()
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    beat = {"heartbeat_interval": heartbeat_interval, "grace_period": grace_period}
    store: optuna.storages.BaseStorage | None = None
    workers: list[str] = []
    try:
        with _signals_interrupt():
            store = make_storage(storage, **beat)
            ev = make_evaluator(config) if evaluator is None else evaluator
            study = open_study(config, store, name, constraint_names=tuple(ev.constraint_names))
            target = _study_target(study, n_trials)
            done = count_done(study)
            exit_codes: list[int] = []
            if done < target:
                _fail_stale_trials(study)
                kw = {**beat, "evaluator": evaluator}  # a worker process makes its own
                exit_codes = _run_workers(study, config, target, storage, store, ev, jobs=jobs,
                                          progress=progress, kw=kw, workers=workers)  # fmt: skip
                study = optuna.load_study(study_name=name, storage=store)
    except KeyboardInterrupt as e:  # Ctrl-C outside the handler (another thread), or ours
        signum = signal.SIGTERM if getattr(e, "exit_code", 130) == 143 else signal.SIGINT
        left = None if store is None else _fail_running(store, name, workers)
        raise StudyInterrupted(signum, left) from None
    finally:
        optuna.logging.set_verbosity(verbosity)
    n_done = count_done(study)
    complete = study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))
    ran = sum(t.user_attrs.get("worker") in workers for t in complete)
    if any(exit_codes):
        raise TuningError(
            f"worker processes of study {name!r} ended with exit codes {exit_codes} (see "
            f"their messages above); {n_done} of {target} trials are complete. Run the same "
            "command again to finish them: the trial of a killed worker is retried once its "
            f"heartbeat is {grace_period} s old"
        )
    return TuningResult(study, config, storage, done, n_done, target, _retried(study),
                        time.perf_counter() - t0, tuple(exit_codes), ran)  # fmt: skip


def _run_workers(
    study: optuna.Study,
    config: StudyConfig,
    target: int,
    url: str | None,
    store: optuna.storages.BaseStorage,
    evaluator: Any,
    *,
    jobs: int,
    progress: bool,
    kw: dict[str, Any],
    workers: list[str],
) -> list[int]:
    """The workers of :func:`run_study`: this process (``jobs == 1``) or ``jobs`` spawned
    ones on the storage ``url``, with one progress bar of the complete trials; the
    processes' exit codes.  The workers' ids are appended to ``workers``."""
    from tqdm import tqdm

    done = count_done(study)
    bar = tqdm(total=target, initial=done, desc=f"tune {config.controller}", unit="trial",
               disable=not progress)  # fmt: skip

    def show(*_: Any) -> None:
        bar.n = min(count_done(study), target)
        bar.refresh()

    exit_codes: list[int] = []
    with bar:
        if jobs == 1:
            workers.append(_worker_id())
            seed = _seed(config.seed, 0, done, url is not None)
            run_worker(config, target, store, study.study_name, seed=seed, evaluator=evaluator,
                       callbacks=[show])  # fmt: skip
        else:
            name = study.study_name
            args = [(config, target, url, name, {**kw, "seed": _seed(config.seed, i, done, False)})
                    for i in range(jobs)]  # fmt: skip
            exit_codes = _run_processes(args, show, workers)
        show()
    return exit_codes
