"""Results of a study as data: trial table and CSV, feasible Pareto front, importances,
and the MRAC's stable region over the adaptation gains.

No plotting here (see :mod:`pavedesign.tuning.plots`).
"""

from __future__ import annotations

import csv
import math
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from ..analysis import StabilityMap, stability_map
from ..checks import check_fraction, check_positive_int
from ..defaults import default_parameters
from ..errors import SettingsError
from ..mrac import reference_model
from ..plant import load_model
from ._optuna import FrozenTrial, TrialState, optuna
from .config import StudyConfig
from .study import DONE_STATES, constraint_names, retry_history, stored_target, study_config

__all__ = [
    "beyond_target",
    "best_trial",
    "count_text",
    "format_summary",
    "is_feasible",
    "map_at_trials",
    "map_parameters",
    "objective_names",
    "param_importances",
    "pareto_front",
    "stability_region",
    "summary_rows",
    "trial_constraints",
    "trial_rows",
    "write_trials_csv",
]


def objective_names(study: optuna.Study) -> list[str]:
    """Names of the objectives, in the order of ``trial.values``."""
    return list(study_config(study).objectives)


def trial_constraints(trial: FrozenTrial, names: Sequence[str] = ()) -> dict[str, float]:
    """A trial's constraint values (``c <= 0`` feasible) by name.

    :attr:`FrozenTrial.constraints`, set by :meth:`optuna.trial.Trial.set_constraint`.  A
    trial of a study that an earlier pavedesign ran on Optuna < 5.1 has none there, only
    its user attribute ``"constraints"`` (a list in the order of ``names``, the study's
    :func:`~pavedesign.tuning.study.constraint_names`): those are read instead, so that
    such a trial is not taken as feasible for want of constraints (unnamed ones are
    ``c0``, ``c1``, ...).
    """
    if trial.constraints:
        return {k: float(v) for k, v in trial.constraints.items()}
    legacy = trial.user_attrs.get("constraints")
    if not isinstance(legacy, list):
        return {}
    keys = list(names) + [f"c{i}" for i in range(len(names), len(legacy))]
    return {k: float(v) for k, v in zip(keys, legacy, strict=False)}


def is_feasible(trial: FrozenTrial) -> bool:
    """A complete trial whose constraints (:func:`trial_constraints`) are all ``<= 0``."""
    if trial.state != TrialState.COMPLETE:
        return False
    return all(v <= 0.0 for v in trial_constraints(trial).values())


def pareto_front(study: optuna.Study) -> list[FrozenTrial]:
    """The feasible non-dominated trials (all objectives minimised), by the first objective.

    :attr:`optuna.study.Study.best_trials`: with constraints (set by
    :meth:`optuna.trial.Trial.set_constraint`) the front of the feasible trials; the
    filter by :func:`is_feasible` only drops trials of a study without any.
    """
    front = [t for t in study.best_trials if is_feasible(t)]
    return sorted(front, key=lambda t: (t.values[0], t.number))


def best_trial(study: optuna.Study, objective: int | str = 0) -> FrozenTrial | None:
    """The feasible trial with the smallest value of one objective (``None`` if none)."""
    names = objective_names(study)
    i = names.index(objective) if isinstance(objective, str) else int(objective)
    feas = [t for t in study.get_trials(deepcopy=False) if is_feasible(t)]
    return min(feas, key=lambda t: (t.values[i], t.number)) if feas else None


def beyond_target(
    study: optuna.Study, target: int | None = None
) -> tuple[FrozenTrial | None, list[FrozenTrial]]:
    """``(last, beyond)``: the trial that brought the study to its target and the trials
    done after it (other workers were running them then).

    The trials counted are those of :data:`~pavedesign.tuning.study.DONE_STATES`, in the
    order they ended; ``target`` defaults to the stored one.  ``(None, [])`` while the study
    is below its target.
    """
    target = stored_target(study) if target is None else int(target)
    trials = study.get_trials(deepcopy=False, states=DONE_STATES)
    done = sorted(trials, key=lambda t: (t.datetime_complete, t.number))
    if target is None or len(done) < target:
        return None, []
    return done[target - 1], done[target:]


def count_text(study: optuna.Study, target: int | None = None) -> str:
    """How many trials are complete, and why: ``"32 complete: the target of 30, and 2
    (trials 31, 33) that other workers were running when trial 29 reached it"``.

    ``target`` defaults to the stored one; trials still running or waiting for their
    retry are named too.
    """
    target = stored_target(study) if target is None else int(target)
    n = {s: len(study.get_trials(deepcopy=False, states=(s,))) for s in TrialState}
    text = f"{n[TrialState.COMPLETE]} complete"
    if n[TrialState.PRUNED]:
        text += f" and {n[TrialState.PRUNED]} pruned (they count towards the target)"
    last, beyond = beyond_target(study, target)
    if last is None:
        text += "" if target is None else f", below the target of {target}"
    else:
        text += f": the target of {target}"
    if last is not None and beyond:
        numbers = ", ".join(str(t.number) for t in beyond)
        text += (f", and {len(beyond)} (trial{'s' * (len(beyond) > 1)} {numbers}) that other "
                 f"workers were running when trial {last.number} reached it")  # fmt: skip
    if n[TrialState.RUNNING]:
        text += (
            f"; {n[TrialState.RUNNING]} running (in other workers, or left by a killed "
            "worker: retried by the first trial started once its heartbeat is stale)"
        )
    if n[TrialState.WAITING]:
        text += f"; {n[TrialState.WAITING]} waiting (retries: the next trial of any worker)"
    return text


def trial_rows(study: optuna.Study) -> list[dict[str, Any]]:
    """One dict per trial: number, state, objectives, parameters, constraints, figures.

    Columns: ``number``, ``state``, ``<objective>``, ``n_plants`` and ``robust`` (the
    objectives are the ``mean`` or the ``worst`` over that many plants; the constraints
    the worst plant), ``param_<name>``, ``c_<constraint>``, ``feasible``, ``pareto``,
    ``info_<name>`` (with ``info_<objective>_mean`` and ``_worst``), ``duration_s``,
    ``worker``, ``retry_of`` (the interrupted trial it re-runs), ``error``, ``surplus`` (why a
    trial is beyond the study's target: :func:`beyond_target`; for a legacy ``PRUNED`` trial,
    why it was not run).
    """
    objs = objective_names(study)
    cons = constraint_names(study)
    front = {t.number for t in pareto_front(study)}
    config = study_config(study)
    last, beyond = beyond_target(study)
    why = (
        ""
        if last is None
        else (
            f"beyond the target of {stored_target(study)}: running when trial {last.number} "
            "reached it"
        )
    )
    surplus = {t.number: why for t in beyond}
    rows = []
    for t in study.get_trials(deepcopy=False):
        row: dict[str, Any] = {"number": t.number, "state": t.state.name}
        for i, name in enumerate(objs):
            row[name] = t.values[i] if t.values is not None else ""
        row["n_plants"] = config.n_plants
        row["robust"] = config.robust
        for k, v in t.params.items():
            row[f"param_{k}"] = v
        c = trial_constraints(t, cons)
        for name in cons:
            row[f"c_{name}"] = c.get(name, "")
        row["feasible"] = int(is_feasible(t))
        row["pareto"] = int(t.number in front)
        for k, v in (t.user_attrs.get("info") or {}).items():
            row[f"info_{k}"] = v
        dur = t.duration
        row["duration_s"] = "" if dur is None else dur.total_seconds()
        row["worker"] = t.user_attrs.get("worker", "")
        history = retry_history(t)
        row["retry_of"] = history[0] if history else ""
        row["error"] = t.user_attrs.get("error", "")
        row["surplus"] = surplus.get(t.number) or t.user_attrs.get("surplus", "")
        rows.append(row)
    return rows


def write_trials_csv(study: optuna.Study, path: str | Path) -> Path:
    """Write :func:`trial_rows` as CSV (columns: the union over trials, in order)."""
    rows = trial_rows(study)
    columns: list[str] = []
    for row in rows:
        columns.extend(k for k in row if k not in columns)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="", encoding="utf-8") as f:
        writer = csv.DictWriter(f, fieldnames=columns, restval="")
        writer.writeheader()
        writer.writerows(rows)
    return path


def param_importances(
    study: optuna.Study, *, quantile: float = 0.25
) -> dict[str, dict[str, float]]:
    """PED-ANOVA importance of each searched parameter for each objective.

    :class:`optuna.importance.PedAnovaImportanceEvaluator` (Watanabe et al., IJCAI 2023;
    no scikit-learn needed) on the complete trials: how much each parameter's
    distribution among the best ``quantile`` of the trials differs from its distribution
    over all of them, normalised to sum to one.

    Parameters
    ----------
    study
        The study.
    quantile
        Share of the best trials that defines "good" (0.25: the best quarter; the
        method wants at least about 5 trials there), in ``(0, 1)``.

    Returns
    -------
    dict
        Objective name -> {parameter -> importance}.

    Raises
    ------
    SettingsError
        With fewer than two complete trials or no parameter that varies.
    """
    quantile = check_fraction("quantile", quantile, what="e.g. 0.25")
    trials = study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))
    if len(trials) < 2:
        raise SettingsError(
            f"study {study.study_name!r} has {len(trials)} complete trial(s); parameter "
            "importances need at least 2 (run more trials)"
        )
    if not any(len({str(t.params.get(k)) for t in trials}) > 1 for k in trials[0].params):
        raise SettingsError("no parameter varies across the complete trials; nothing to rank")
    evaluator = optuna.importance.PedAnovaImportanceEvaluator(target_quantile=quantile)
    out: dict[str, dict[str, float]] = {}
    for i, name in enumerate(objective_names(study)):

        def target(t: FrozenTrial, i: int = i) -> float:
            return float(t.values[i])

        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            try:
                imp = optuna.importance.get_param_importances(
                    study, evaluator=evaluator, target=target
                )
            except (ValueError, RuntimeError) as e:
                raise SettingsError(f"importance of {name!r} failed: {e}") from e
        out[name] = {k: (float(v) if math.isfinite(v) else 0.0) for k, v in imp.items()}
    return out


def map_parameters(
    study_or_config: optuna.Study | StudyConfig, *, at: dict[str, float] | None = None
) -> dict[str, float]:
    """The MRAC parameters other than the gains at which :func:`stability_region` maps:
    ``at``, else the feasible trial with the smallest first objective, else the search
    space's fixed values and the defaults of :func:`pavedesign.defaults.default_parameters`
    (Table II: t_s = 20 s, rho = 1; dt = 0.1 s, gamma_0 = 0.2)."""
    study = None if isinstance(study_or_config, StudyConfig) else study_or_config
    config = _mrac_config(study_or_config)
    defaults = default_parameters("mrac")
    base: dict[str, float] = {k: float(defaults[k]) for k in ("t_s", "rho", "dt", "gamma_0")}
    base.update({k: float(v) for k, v in config.search_space.fixed().items()})
    best = best_trial(study) if study is not None else None
    if best is not None:
        base.update({k: float(v) for k, v in best.params.items()})
        base["trial"] = float(best.number)
    base.update({k: float(v) for k, v in (at or {}).items()})
    return base


def _mrac_config(study_or_config: optuna.Study | StudyConfig) -> StudyConfig:
    config = (
        study_or_config
        if isinstance(study_or_config, StudyConfig)
        else study_config(study_or_config)
    )
    if config.controller != "mrac":
        raise SettingsError(
            f"the map over (gamma_1, gamma_2) is an MRAC map; this study tunes "
            f"{config.controller!r}"
        )
    return config


def _mrac_map(config: StudyConfig, g1: list, g2: list, p: dict[str, float]) -> StabilityMap:
    """:func:`pavedesign.analysis.stability_map` with the study's model, scenario, ``tol``
    and ``window_s`` and the parameters ``p`` (``t_s``, ``rho``, ``dt``, ``gamma_0``)."""
    return stability_map(
        load_model(config.model),
        [float(g) for g in g1],
        [float(g) for g in g2],
        scenario=config.make_scenario(),
        tol=config.tol,
        window_s=config.window_s,
        reference=reference_model(p["t_s"], p["rho"]),
        dt=p["dt"],
        gamma_0=p["gamma_0"],
    )


def stability_region(
    study_or_config: optuna.Study | StudyConfig,
    points: int = 7,
    *,
    at: dict[str, float] | None = None,
) -> StabilityMap:
    """The MRAC's stable region over ``(gamma_1, gamma_2)`` for a study's search space.

    :func:`pavedesign.analysis.stability_map` on a ``points x points`` grid spanning the
    search space of ``gamma_1`` and ``gamma_2`` (geometric for log ranges), with the
    study's scenario, ``tol`` and ``window_s``, and the other MRAC parameters of
    :func:`map_parameters` (``at``, by default the best feasible trial's).

    Raises
    ------
    SettingsError
        For a study that is not an MRAC study, or ``points < 2``.
    """
    config = _mrac_config(study_or_config)
    check_positive_int("points", points, minimum=2)
    space = config.search_space
    grid = space.grid(points)
    g1, g2 = (list(grid.get(k, [getattr(space, k)])) for k in ("gamma_1", "gamma_2"))
    return _mrac_map(config, g1, g2, map_parameters(study_or_config, at=at))


def map_at_trials(study: optuna.Study) -> dict[int, bool]:
    """The map's classification at each complete trial's own ``(gamma_1, gamma_2)``.

    :func:`pavedesign.analysis.stability_map` on a one-point grid at the trial's own
    parameters (those of :func:`map_parameters` where the space fixes them): the same
    model, sampling time and criterion as the trial's ``instability`` constraint, so it
    equals :func:`is_feasible` of the trial.  A :func:`stability_region` grid shows the
    verdict of its *nodes*; a trial between nodes can differ from its nearest node.

    Returns
    -------
    dict
        ``trial number -> stable``.
    """
    config = _mrac_config(study)
    base = map_parameters(study)
    out: dict[int, bool] = {}
    for t in study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)):
        p = {**base, **{k: float(v) for k, v in t.params.items()}}
        out[t.number] = bool(_mrac_map(config, [p["gamma_1"]], [p["gamma_2"]], p).stable[0, 0])
    return out


def summary_rows(study: optuna.Study, limit: int = 10) -> list[dict[str, Any]]:
    """The Pareto-front rows of :func:`trial_rows` (at most ``limit``), for printing."""
    rows = {r["number"]: r for r in trial_rows(study)}
    return [rows[t.number] for t in pareto_front(study)[:limit]]


def format_summary(study: optuna.Study, limit: int = 10) -> str:
    """A short text report: counts (:func:`count_text`) and the feasible Pareto front."""
    trials = study.get_trials(deepcopy=False)
    n_fail = sum(t.state == TrialState.FAIL for t in trials)
    lines = [
        f"study {study.study_name!r}: {len(trials)} trials, {sum(map(is_feasible, trials))} "
        f"feasible, {n_fail} failed or interrupted",
        count_text(study),
        study_config(study).aggregation,
    ]
    n_front = len(pareto_front(study))
    front = summary_rows(study, limit)
    if not front:
        lines.append("no feasible trial yet: widen the search space or relax the constraints")
        return "\n".join(lines)
    columns = ["number", *objective_names(study), *(k for k in front[0] if k.startswith("param_"))]
    shown = f", the first {len(front)} shown" if len(front) < n_front else ""
    lines.append(f"feasible Pareto front ({n_front} trials{shown}):")
    header = ["trial", *(c.removeprefix("param_") for c in columns[1:])]
    for cells in [header, *([_fmt(row[c]) for c in columns] for row in front)]:
        lines.append("  " + "  ".join(f"{c:>10}" for c in cells))
    return "\n".join(lines)


def _fmt(v: object) -> str:
    return f"{v:.4g}" if isinstance(v, float) else str(v)
