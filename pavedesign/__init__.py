"""pavedesign: control design for the load-application system of an accelerated
pavement testing machine (after Reyes Ortiz et al.).

The top level shows the pipeline; the submodules keep the detail::

    import pavedesign as pd

    plant = pd.load_model()                          # model file -> CasADi plant (Eq. 1-6)
    design = pd.design_for_plant(plant)              # Laguerre DMPC, Table II (Eq. 26-39)
    run = pd.simulate(plant, pd.DMPCController(design), pd.step_scenario())
    pd.metrics.settling_time(run.t, run.y)           # every metric: pavedesign.metrics

- model: :func:`load_model`, :class:`Plant`, :class:`StateSpace` (exact ZOH);
- design: :func:`design_dmpc`, :func:`design_for_plant`;
- controllers: :class:`DMPCController`, :class:`ConstrainedDMPC`, :class:`MRAC`,
  :class:`StateSpaceMRAC`, :class:`PID`, and the defaults of every tool
  (:func:`default_controller`, :mod:`pavedesign.defaults`);
- simulation: :func:`simulate`, :class:`SimResult` and the scenarios
  (:func:`step_scenario`, :func:`block_scenario`, :func:`disturbance_scenario`,
  :func:`wheel_pass_scenario`, :func:`paper_scenarios`, :func:`perturbed_plants`);
- analysis: :mod:`pavedesign.metrics` (also :func:`settling_time`),
  :mod:`pavedesign.analysis`;
- output: :mod:`pavedesign.report`, :mod:`pavedesign.codegen`, :mod:`pavedesign.tuning`
  and the ``pavedesign`` command (:mod:`pavedesign.cli`).

The designs and controllers are imported on first use (they pull in
``scipy.optimize``); ``import pavedesign`` never imports matplotlib or Optuna.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from . import metrics
from .errors import (
    CodegenError,
    DesignError,
    ModelFileError,
    PavedesignError,
    SettingsError,
    UnitDimensionError,
)
from .lti import StateSpace
from .metrics import settling_time
from .plant import Plant, load_model
from .scenarios import (
    Scenario,
    block_scenario,
    disturbance_scenario,
    paper_scenarios,
    perturbed_plants,
    step_scenario,
    wheel_pass_scenario,
)
from .sim import SimResult, simulate
from .version import __version__ as __version__

if TYPE_CHECKING:  # pragma: no cover - the lazy names, for type checkers
    from .defaults import default_controller
    from .dmpc import ConstrainedDMPC, DMPCController, design_dmpc, design_for_plant
    from .mrac import MRAC, StateSpaceMRAC
    from .pid import PID


#: Names imported on first access: ``name -> module``.
_LAZY: dict[str, str] = {
    "ConstrainedDMPC": "pavedesign.dmpc",
    "DMPCController": "pavedesign.dmpc",
    "design_dmpc": "pavedesign.dmpc",
    "design_for_plant": "pavedesign.dmpc",
    "MRAC": "pavedesign.mrac",
    "StateSpaceMRAC": "pavedesign.mrac",
    "PID": "pavedesign.pid",
    "default_controller": "pavedesign.defaults",
}

__all__ = [
    "MRAC",
    "PID",
    "CodegenError",
    "ConstrainedDMPC",
    "DMPCController",
    "DesignError",
    "ModelFileError",
    "PavedesignError",
    "Plant",
    "Scenario",
    "SettingsError",
    "SimResult",
    "StateSpace",
    "StateSpaceMRAC",
    "UnitDimensionError",
    "block_scenario",
    "default_controller",
    "design_dmpc",
    "design_for_plant",
    "disturbance_scenario",
    "load_model",
    "metrics",
    "paper_scenarios",
    "perturbed_plants",
    "settling_time",
    "simulate",
    "step_scenario",
    "wheel_pass_scenario",
]


def __getattr__(name: str) -> Any:
    """Import a design or controller name of :data:`_LAZY` on first access (PEP 562)."""
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'pavedesign' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
