"""Results of a study as data: trial table and CSV, feasible Pareto front, importances,
and the MRAC's stable region over the adaptation gains.

No plotting here (see :mod:`pavedesign.tuning.plots`).
"""

from __future__ import annotations

import csv
import dataclasses
import inspect
import math
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from ..analysis import StabilityMap, stability_map
from ..defaults import default_parameters
from ..errors import SettingsError
from ..mrac import reference_model
from ..plant import load_model
from ._optuna import FrozenTrial, TrialState, optuna
from .config import StudyConfig, aggregation_text
from .spaces import Choice, FloatRange, IntRange, MRACSpace, ParamSpec

__all__ = [
    "aggregation",
    "best_trial",
    "constraint_names",
    "format_summary",
    "is_feasible",
    "map_at_trials",
    "map_parameters",
    "objective_names",
    "param_importances",
    "pareto_front",
    "stability_region",
    "study_config",
    "summary_rows",
    "trial_rows",
    "write_trials_csv",
]


def study_config(study: optuna.Study) -> StudyConfig:
    """The :class:`~pavedesign.tuning.config.StudyConfig` stored with a study."""
    stored = study.user_attrs.get("pavedesign_config")
    if stored is None:
        raise SettingsError(f"study {study.study_name!r} was not created by pavedesign tune")
    return StudyConfig.from_dict(stored)


def objective_names(study: optuna.Study) -> list[str]:
    """Names of the objectives, in the order of ``trial.values``."""
    stored = study.user_attrs.get("pavedesign_config", {})
    names = list(stored.get("objectives", []))
    return (
        names
        if len(names) == len(study.directions)
        else [f"objective_{i}" for i in range(len(study.directions))]
    )


def aggregation(study: optuna.Study) -> dict[str, Any]:
    """How a study's objectives are aggregated over its plants, from its stored settings.

    Returns
    -------
    dict
        ``n_plants``, ``robust`` (``"mean"`` or ``"worst"``; a study stored before the
        setting existed ran ``"mean"``) and ``text`` (:func:`aggregation_text`).
    """
    stored = study.user_attrs.get("pavedesign_config") or {}
    defaults = {f.name: f.default for f in dataclasses.fields(StudyConfig)}
    get = lambda name: stored.get(name, defaults[name])  # noqa: E731
    n, robust = int(get("n_plants")), str(get("robust"))
    text = aggregation_text(n, robust, float(get("rel_spread")), int(get("plant_seed")))
    return {"n_plants": n, "robust": robust, "text": text}


def constraint_names(study: optuna.Study) -> list[str]:
    """Names of the constraints stored with each trial."""
    return list(study.user_attrs.get("constraint_names", []))


def is_feasible(trial: FrozenTrial) -> bool:
    """A complete trial whose stored constraints are all ``<= 0``."""
    cons = trial.user_attrs.get("constraints")
    return (
        trial.state == TrialState.COMPLETE
        and isinstance(cons, list)
        and all(float(c) <= 0.0 for c in cons)
    )


def _complete(study: optuna.Study) -> list[FrozenTrial]:
    return list(study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)))


def pareto_front(study: optuna.Study, *, feasible_only: bool = True) -> list[FrozenTrial]:
    """Non-dominated trials (all objectives minimised), sorted by the first objective.

    Trial ``a`` dominates ``b`` when :math:`f_i(a) \\le f_i(b)` for every objective
    and :math:`f_j(a) < f_j(b)` for one.  With ``feasible_only`` only trials whose
    constraints hold take part (constraint-dominance as in NSGA-II: a feasible trial
    beats every infeasible one).
    """
    trials = [t for t in _complete(study) if (is_feasible(t) or not feasible_only)]
    if not trials:
        return []
    F = np.array([t.values for t in trials], dtype=float)
    le = np.all(F[:, None, :] <= F[None, :, :], axis=2)
    lt = np.any(F[:, None, :] < F[None, :, :], axis=2)
    dominated = np.any(le & lt, axis=0)  # column j dominated by some row i
    front = [t for t, d in zip(trials, dominated, strict=True) if not d]
    return sorted(front, key=lambda t: (t.values[0], t.number))


def best_trial(study: optuna.Study, objective: int | str = 0) -> FrozenTrial | None:
    """The feasible trial with the smallest value of one objective (``None`` if none)."""
    names = objective_names(study)
    i = names.index(objective) if isinstance(objective, str) else int(objective)
    feas = [t for t in _complete(study) if is_feasible(t)]
    return min(feas, key=lambda t: (t.values[i], t.number)) if feas else None


def trial_rows(study: optuna.Study) -> list[dict[str, Any]]:
    """One dict per trial: number, state, objectives, parameters, constraints, figures.

    Columns: ``number``, ``state``, ``<objective>``, ``n_plants`` and ``robust`` (the
    objectives are the ``mean`` or the ``worst`` over that many plants; the constraints
    the worst plant), ``param_<name>``, ``c_<constraint>``, ``feasible``, ``pareto``,
    ``info_<name>`` (with ``info_<objective>_mean`` and ``_worst``), ``duration_s``,
    ``worker``, ``retry_of`` (the interrupted trial it re-runs), ``error``, ``surplus`` (why a
    ``PRUNED`` trial was not run: the study's target was covered).
    """
    objs = objective_names(study)
    cons = constraint_names(study)
    front = {t.number for t in pareto_front(study)}
    agg = aggregation(study)
    rows = []
    for t in study.get_trials(deepcopy=False):
        row: dict[str, Any] = {"number": t.number, "state": t.state.name}
        for i, name in enumerate(objs):
            row[name] = t.values[i] if t.values is not None else ""
        row["n_plants"] = agg["n_plants"]
        row["robust"] = agg["robust"]
        for k, v in t.params.items():
            row[f"param_{k}"] = v
        stored = t.user_attrs.get("constraints") or []
        for i, name in enumerate(cons):
            row[f"c_{name}"] = stored[i] if i < len(stored) else ""
        row["feasible"] = int(is_feasible(t))
        row["pareto"] = int(t.number in front)
        for k, v in (t.user_attrs.get("info") or {}).items():
            row[f"info_{k}"] = v
        dur = t.duration
        row["duration_s"] = "" if dur is None else dur.total_seconds()
        row["worker"] = t.user_attrs.get("worker", "")
        row["retry_of"] = t.system_attrs.get("failed_trial", "")
        row["error"] = t.user_attrs.get("error", "")
        row["surplus"] = t.user_attrs.get("surplus", "")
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


def _ped_anova(quantile: float) -> optuna.importance.BaseImportanceEvaluator:
    cls = optuna.importance.PedAnovaImportanceEvaluator
    params = inspect.signature(cls).parameters
    for key in ("target_quantile", "baseline_quantile"):  # Optuna >= 4 / 3.6
        if key in params:
            kwargs: dict[str, Any] = {key: quantile}  # the name depends on the version
            return cls(**kwargs)
    return cls()  # pragma: no cover


def param_importances(
    study: optuna.Study, *, quantile: float = 0.25
) -> dict[str, dict[str, float]]:
    """PED-ANOVA importance of each searched parameter for each objective.

    Uses :class:`optuna.importance.PedAnovaImportanceEvaluator` (Watanabe et al.,
    IJCAI 2023; no scikit-learn needed) on the complete trials: how much each
    parameter's distribution among the best ``quantile`` of the trials differs from its
    distribution over all of them, normalised to sum to one.

    Parameters
    ----------
    study
        The study.
    quantile
        Share of the best trials that defines "good" (0.25: the best quarter; the
        method wants at least about 5 trials there).

    Returns
    -------
    dict
        Objective name -> {parameter -> importance}.

    Raises
    ------
    SettingsError
        With fewer than two complete trials or no parameter that varies.
    """
    if not (isinstance(quantile, float | int) and 0 < quantile <= 1):
        raise SettingsError(f"quantile = {quantile!r} must lie in (0, 1], e.g. 0.25")
    trials = _complete(study)
    if len(trials) < 2:
        raise SettingsError(
            f"study {study.study_name!r} has {len(trials)} complete trial(s); parameter "
            "importances need at least 2 (run more trials)"
        )
    varying = sorted(
        {k for t in trials for k in t.params if len({u.params.get(k) for u in trials}) > 1}
    )
    if not varying:
        raise SettingsError("no parameter varies across the complete trials; nothing to rank")
    out: dict[str, dict[str, float]] = {}
    for i, name in enumerate(objective_names(study)):
        evaluator = _ped_anova(quantile)

        def target(t: FrozenTrial, i: int = i) -> float:
            return t.values[i]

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


def _axis(spec: ParamSpec, points: int) -> np.ndarray:
    if isinstance(spec, FloatRange):
        return np.asarray(spec.grid(points))
    if isinstance(spec, IntRange | Choice):
        return np.asarray(spec.grid(points), dtype=float)
    return np.array([float(spec)])


def map_parameters(
    study_or_config: optuna.Study | StudyConfig, *, at: dict[str, float] | None = None
) -> dict[str, float]:
    """The MRAC parameters other than the gains at which :func:`stability_region` maps:
    ``at``, else the feasible trial with the smallest first objective, else the search
    space's fixed values and the defaults of :func:`pavedesign.defaults.default_parameters`
    (Table II: t_s = 20 s, rho = 1; dt = 0.1 s, gamma_0 = 0.2)."""
    if isinstance(study_or_config, StudyConfig):
        config, study = study_or_config, None
    else:
        study, config = study_or_config, study_config(study_or_config)
    defaults = default_parameters("mrac")
    base: dict[str, float] = {k: float(defaults[k]) for k in ("t_s", "rho", "dt", "gamma_0")}
    base.update({k: float(v) for k, v in config.search_space.fixed().items()})
    best = best_trial(study) if study is not None else None
    if best is not None:
        base.update({k: float(v) for k, v in best.params.items()})
        base["trial"] = float(best.number)
    if at:
        base.update({k: float(v) for k, v in at.items()})
    return base


def stability_region(
    study_or_config: optuna.Study | StudyConfig,
    points: int = 7,
    *,
    at: dict[str, float] | None = None,
) -> StabilityMap:
    """The MRAC's stable region over ``(gamma_1, gamma_2)`` for a study's search space.

    Calls :func:`pavedesign.analysis.stability_map` on a ``points x points`` grid
    spanning the search space of ``gamma_1`` and ``gamma_2`` (geometric for log ranges),
    with the study's scenario, ``tol`` and ``window_s``, and the other MRAC parameters
    (``t_s``, ``rho``, ``gamma_0``, ``dt``) of ``at`` -- by default those of the
    feasible trial with the smallest first objective, else the space's fixed values or
    Table II (t_s = 20 s, rho = 1).

    Raises
    ------
    SettingsError
        For a study that is not an MRAC study.
    """
    config = (
        study_or_config
        if isinstance(study_or_config, StudyConfig)
        else study_config(study_or_config)
    )
    if config.controller != "mrac":
        raise SettingsError(
            f"the stable region over (gamma_1, gamma_2) is an MRAC map; this study tunes "
            f"{config.controller!r}"
        )
    if isinstance(points, bool) or not isinstance(points, int) or points < 2:
        raise SettingsError(f"points = {points!r} must be an integer >= 2")
    space = config.search_space
    if not isinstance(space, MRACSpace):  # StudyConfig ties the space to the controller
        raise SettingsError(f"an MRAC study needs an MRACSpace, got {type(space).__name__}")
    base = map_parameters(study_or_config, at=at)
    plant = load_model(config.model)
    return stability_map(
        plant,
        _axis(space.gamma_1, points).tolist(),
        _axis(space.gamma_2, points).tolist(),
        scenario=config.make_scenario(),
        tol=config.tol,
        window_s=config.window_s,
        reference=reference_model(base["t_s"], base["rho"]),
        dt=base["dt"],
        gamma_0=base["gamma_0"],
    )


def map_at_trials(study: optuna.Study) -> dict[int, bool]:
    """The map's classification at each complete trial's own ``(gamma_1, gamma_2)``.

    :func:`pavedesign.analysis.stability_map` on a one-point grid at the trial's own
    parameters (its ``dt``, ``gamma_0``, ``t_s``, ``rho`` where the space varies them,
    else those of :func:`map_parameters`), with the study's scenario, ``tol`` and
    ``window_s``: the same model, sampling time and criterion as the trial's
    ``instability`` constraint, so it equals :func:`is_feasible` of the trial.  A
    :func:`stability_region` grid shows the verdict of its *nodes*; a trial between
    nodes across the boundary can differ from its nearest node.

    Returns
    -------
    dict
        ``trial number -> stable``.
    """
    config = study_config(study)
    if config.controller != "mrac":
        raise SettingsError(
            f"the map over (gamma_1, gamma_2) is an MRAC map; this study tunes "
            f"{config.controller!r}"
        )
    base = map_parameters(study)
    plant = load_model(config.model)
    scenario = config.make_scenario()
    out: dict[int, bool] = {}
    for t in study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)):
        p = {**base, **{k: float(v) for k, v in t.params.items()}}
        m = stability_map(
            plant,
            [p["gamma_1"]],
            [p["gamma_2"]],
            scenario=scenario,
            tol=config.tol,
            window_s=config.window_s,
            reference=reference_model(p["t_s"], p["rho"]),
            dt=p["dt"],
            gamma_0=p["gamma_0"],
        )
        out[t.number] = bool(m.stable[0, 0])
    return out


def summary_rows(study: optuna.Study, limit: int = 10) -> list[dict[str, Any]]:
    """The Pareto-front rows of :func:`trial_rows` (at most ``limit``), for printing."""
    front = [t.number for t in pareto_front(study)][:limit]
    rows = {r["number"]: r for r in trial_rows(study)}
    return [rows[n] for n in front]


def format_summary(study: optuna.Study, limit: int = 10) -> str:
    """A short text report: counts and the feasible Pareto front."""
    trials = study.get_trials(deepcopy=False)
    complete = [t for t in trials if t.state == TrialState.COMPLETE]
    feas = [t for t in complete if is_feasible(t)]
    objs = objective_names(study)
    lines = [
        f"study {study.study_name!r}: {len(trials)} trials, {len(complete)} complete, "
        f"{len(feas)} feasible, "
        f"{sum(t.state == TrialState.FAIL for t in trials)} failed or interrupted"
        + (
            f", {n_surplus} surplus (pruned unrun)"
            if (n_surplus := sum(t.state == TrialState.PRUNED for t in trials))
            else ""
        ),
        aggregation(study)["text"],
    ]
    front = summary_rows(study, limit)
    if not front:
        lines.append("no feasible trial yet: widen the search space or relax the constraints")
        return "\n".join(lines)
    params = [k for k in front[0] if k.startswith("param_")]
    header = ["trial", *objs, *(p[len("param_") :] for p in params)]
    n_front = len(pareto_front(study))
    shown = f", the first {len(front)} shown" if len(front) < n_front else ""
    lines.append(f"feasible Pareto front ({n_front} trials{shown}):")
    lines.append("  " + "  ".join(f"{h:>10}" for h in header))
    for row in front:
        cells = [str(row["number"]), *(_fmt(row[o]) for o in objs), *(_fmt(row[p]) for p in params)]
        lines.append("  " + "  ".join(f"{c:>10}" for c in cells))
    return "\n".join(lines)


def _fmt(v: object) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)
