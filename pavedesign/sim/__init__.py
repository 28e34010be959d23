"""Closed-loop simulation: every engine and the one entry point :func:`run`.

- :func:`simulate` (:mod:`pavedesign.sim.python`): the per-sample loop of any controller;
- :mod:`pavedesign.sim.batch`: the vectorised linear simulator, many runs at once;
- :mod:`pavedesign.sim.compiled`: the constrained DMPC's loop in compiled C;
- :mod:`pavedesign.sim.record`: the plant between the samples, the one record grid of
  every engine;
- :func:`run`: chooses one of them (its docstring gives the rule) and says which ran.

Every engine starts its runs from :class:`pavedesign.scenarios.LoopStart`.
"""

from __future__ import annotations

from .batch import (
    discrete_models,
    simulate_batch,
    simulate_batch_scenario,
    simulate_loops,
    simulate_pid_batch,
)
from .python import simulate
from .result import BatchResult, SimResult
from .run import ENGINES, run

__all__ = [
    "ENGINES",
    "BatchResult",
    "SimResult",
    "discrete_models",
    "run",
    "simulate",
    "simulate_batch",
    "simulate_batch_scenario",
    "simulate_loops",
    "simulate_pid_batch",
]
