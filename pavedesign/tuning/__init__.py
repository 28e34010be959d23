"""Constraint-aware tuning studies on Optuna (the last stage: it calls design and simulation).

- :mod:`.spaces`: search spaces as dataclasses (:class:`DMPCSpace`, :class:`MRACSpace`,
  :class:`PIDSpace`, :class:`ConstrainedDMPCSpace`) of :class:`FloatRange`,
  :class:`IntRange`, :class:`Choice` or fixed values;
- :mod:`.config`: :class:`StudyConfig` (controller, objectives, scenario, plant set,
  sampler);
- :mod:`.evaluate`: one trial -> objectives and constraints (:class:`Evaluation`); the
  unconstrained DMPC through the vectorised closed loop of :mod:`pavedesign.batch`;
- :mod:`.study`: storages (SQLite by default, PostgreSQL for several machines), samplers
  with ``constraints_func``, workers sharing one total target (Optuna's
  ``MaxTrialsCallback``), killed workers retried by Optuna's heartbeat (:func:`run_study`);
- :mod:`.results`: CSV of trials, feasible Pareto front, PED-ANOVA importances, the MRAC's
  stable region.

Figures are in :mod:`pavedesign.tuning.plots` (matplotlib; imported on first use of a
``plot_*`` name of this package) and
:mod:`pavedesign.tuning.outputs` writes the CSV and the figures of a study.
See ``docs/tuning.md``.
"""

from __future__ import annotations

import importlib
from typing import Any

# The names are loaded on first use (PEP 562), so that ``pavedesign --help`` and the
# other commands do not import Optuna.
_SUBMODULE = {
    "CONTROLLERS": "config",
    "Choice": "spaces",
    "ConstrainedDMPCEvaluator": "evaluate",
    "ConstrainedDMPCObserverSpace": "spaces",
    "ConstrainedDMPCSpace": "spaces",
    "DEFAULT_OBJECTIVES": "config",
    "DEFAULT_STORAGE": "config",
    "DMPCEvaluator": "evaluate",
    "DMPCObserverSpace": "spaces",
    "DMPCSpace": "spaces",
    "Evaluation": "evaluate",
    "Evaluator": "evaluate",
    "FloatRange": "spaces",
    "IntRange": "spaces",
    "MRACEvaluator": "evaluate",
    "MRACSpace": "spaces",
    "OBJECTIVES": "config",
    "PIDEvaluator": "evaluate",
    "PIDSpace": "spaces",
    "ROBUST": "config",
    "SAMPLERS": "config",
    "SCENARIOS": "config",
    "SearchSpace": "spaces",
    "StudyConfig": "config",
    "TuningResult": "study",
    "aggregation": "results",
    "best_trial": "results",
    "count_done": "study",
    "format_summary": "results",
    "is_feasible": "results",
    "load_config": "study",
    "make_evaluator": "evaluate",
    "make_storage": "study",
    "map_at_trials": "results",
    "open_study": "study",
    "param_importances": "results",
    "pareto_front": "results",
    "plot_param_importances": "plots",
    "plot_pareto_front": "plots",
    "plot_stability_region": "plots",
    "parse_spec": "spaces",
    "run_metrics": "evaluate",
    "run_study": "study",
    "run_worker": "study",
    "stability_region": "results",
    "study_config": "results",
    "trial_rows": "results",
    "write_trials_csv": "results",
}

__all__ = sorted(_SUBMODULE)


def __getattr__(name: str) -> Any:
    if name in _SUBMODULE:
        module = importlib.import_module(f".{_SUBMODULE[name]}", __name__)
        value = getattr(module, name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
