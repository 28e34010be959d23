"""Optuna, imported once for the tuning modules.

Optuna's progress bar imports ``tqdm.auto``, which warns inside a Jupyter kernel without
ipywidgets; pavedesign draws its own (plain tqdm) bar, so that warning is not news.
"""

from __future__ import annotations

import warnings

with warnings.catch_warnings():
    warnings.filterwarnings("ignore", message="IProgress not found")
    import optuna
    from optuna.trial import FrozenTrial, TrialState

__all__ = ["FrozenTrial", "TrialState", "optuna"]
