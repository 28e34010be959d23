"""Constraint-aware tuning studies on Optuna (the last stage: it calls design and simulation).

The package exports what a study needs from start to report (eleven names) and its public
submodules; everything else is imported from its submodule:

- :mod:`.spaces`: search spaces (:class:`DMPCSpace`, :class:`MRACSpace`, ``PIDSpace``,
  ``ConstrainedDMPCSpace``, the observer variants) of :class:`FloatRange`,
  :class:`IntRange`, :class:`Choice` or fixed values;
- :mod:`.config`: :class:`StudyConfig` (controller, objectives, scenario, plant set,
  sampler);
- :mod:`.evaluate`: one trial -> objectives and constraints (:func:`make_evaluator`);
- :mod:`.study`: storages, samplers, workers on Optuna's own mechanisms
  (:func:`run_study`, ``run_worker``, ``make_storage``, ``load_config``, ``count_done``);
- :mod:`.results`: :func:`pareto_front` (``study.best_trials``, feasible),
  :func:`format_summary`, :func:`write_trials_csv`, ``param_importances``,
  ``is_feasible``, the MRAC's ``stability_region`` and ``map_at_trials``;
- :mod:`.plots` (matplotlib) and :mod:`.outputs` (the files of ``pavedesign tune``).

See ``docs/tuning.md``.
"""

from __future__ import annotations

import importlib
from typing import Any

# Loaded on first use (PEP 562), so that ``pavedesign --help`` does not import Optuna.
_SUBMODULE = {
    "Choice": "spaces",
    "DMPCSpace": "spaces",
    "FloatRange": "spaces",
    "IntRange": "spaces",
    "MRACSpace": "spaces",
    "StudyConfig": "config",
    "format_summary": "results",
    "make_evaluator": "evaluate",
    "pareto_front": "results",
    "run_study": "study",
    "write_trials_csv": "results",
}

#: The public submodules, imported on first use too.
_MODULES = ("config", "evaluate", "plots", "results", "spaces", "study")

__all__ = sorted(_SUBMODULE) + list(_MODULES)


def __getattr__(name: str) -> Any:
    if name in _MODULES:
        return importlib.import_module(f".{name}", __name__)
    if name in _SUBMODULE:
        value = getattr(importlib.import_module(f".{_SUBMODULE[name]}", __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
